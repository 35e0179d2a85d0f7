"""Method ``quintic``: quintic Hermite segments through every waypoint (C2; Craig eq. 7.19)."""

from . import Capabilities, register_method
from .cubic import SplineOptions


@register_method(
    'quintic', implementation='traj_node.core.splines',
    summary='quintic segments through every waypoint (C2); timed from the limits '
    'without times', options=SplineOptions,
    capabilities=Capabilities(needs_times=False, accepts_vias=True, given_via_velocities=True,
                              continuity='C2', honours_jerk=True, moving_start=True))
def plan(request):
    from ..splines import plan_quintic

    return plan_quintic(request)
