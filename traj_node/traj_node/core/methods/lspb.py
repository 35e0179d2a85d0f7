"""Method ``lspb``: linear segment with parabolic blends, rest to rest (Spong §5.5.3)."""

from dataclasses import dataclass

from . import Capabilities, register_method
from .options import MethodOptions, option, PerJoint


@dataclass(frozen=True)
class LspbOptions(MethodOptions):
    acceleration: object = option(
        None, PerJoint(), 'blend acceleration (with waypoint times; default '
        'limits.max_acceleration)')
    velocity: object = option(
        None, PerJoint(), 'cruise speed instead of the acceleration (with waypoint times)')


@register_method(
    'lspb', implementation='traj_node.core.lspb',
    summary='trapezoidal velocity, rest to rest, two waypoints; minimum time '
    'without times', options=LspbOptions,
    capabilities=Capabilities(needs_times=False, accepts_vias=False, given_via_velocities=False,
                              continuity='C1', honours_jerk=False, moving_start=False))
def plan(request):
    from ..lspb import plan_lspb

    return plan_lspb(request)
