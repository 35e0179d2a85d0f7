"""Method ``cubic``: cubic Hermite segments through every waypoint (C1; Spong eq. 5.9)."""

from dataclasses import dataclass

from . import Capabilities, register_method
from .options import Choice, MethodOptions, option

VIA_VELOCITY_STRATEGIES = ('given', 'zero', 'heuristic', 'continuous')


@dataclass(frozen=True)
class SplineOptions(MethodOptions):
    """Options of the ``cubic`` and ``quintic`` splines."""

    via_velocity: str = option(
        'heuristic', Choice(*VIA_VELOCITY_STRATEGIES),
        "velocities at the vias: the waypoints' (given), zero, Craig's heuristic, or "
        "the C2 cubic spline's, for continuous acceleration (quintic also takes its "
        'accelerations: continuous acceleration, jerk jumps at the vias)')

    @classmethod
    def for_via_velocities(cls, given):
        return {'via_velocity': 'given' if given else 'continuous'}


@register_method(
    'cubic', implementation='traj_node.core.splines',
    summary='cubic segments through every waypoint (C1); timed from the limits '
    'without times', options=SplineOptions,
    capabilities=Capabilities(needs_times=False, accepts_vias=True, given_via_velocities=True,
                              continuity='C1', honours_jerk=True, moving_start=True))
def plan(request):
    from ..splines import plan_cubic

    return plan_cubic(request)
