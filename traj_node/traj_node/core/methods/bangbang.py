"""Method ``bangbang``: minimum-time triangle velocity, rest to rest (Spong §5.5.4)."""

from dataclasses import dataclass

from . import Capabilities, register_method
from .options import MethodOptions, option, PerJoint


@dataclass(frozen=True)
class BangBangOptions(MethodOptions):
    acceleration: object = option(
        None, PerJoint(), 'acceleration without waypoint times (default limits.max_acceleration)')


@register_method(
    'bangbang', implementation='traj_node.core.lspb',
    summary='triangle velocity (accelerate, decelerate), rest to rest, two '
    'waypoints', options=BangBangOptions,
    capabilities=Capabilities(needs_times=False, accepts_vias=False, given_via_velocities=False,
                              continuity='C1', honours_jerk=False, moving_start=False))
def plan(request):
    from ..lspb import plan_bangbang

    return plan_bangbang(request)
