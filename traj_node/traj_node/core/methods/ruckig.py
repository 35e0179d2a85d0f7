"""Method ``ruckig``: jerk-limited, time-optimal motion from any state (Berscheid & Kröger)."""

from dataclasses import dataclass

from . import Capabilities, register_method
from .options import Boolean, Choice, MethodOptions, Number, option

# Wall-clock budget of the via search (s), when the request gives none.
DEFAULT_VIA_TIME_BUDGET_S = 0.017


@dataclass(frozen=True)
class RuckigOptions(MethodOptions):
    synchronization: str = option(
        'time', Choice('time', 'phase', 'none'),
        'time: all joints end together; phase: on a straight line when ruckig can; none: '
        'each joint on its own')
    minimum_duration: float = option(
        None, Number(0.0), 'the motion lasts at least this long, s (two waypoints only)')
    control_period: float = option(
        None, Number(0.0, strict=True), 'the duration is rounded up to a multiple of it, s')
    via_optimisation: bool = option(
        True, Boolean(), 'optimise the via states (more than two waypoints)')
    via_time_budget: float = option(
        DEFAULT_VIA_TIME_BUDGET_S, Number(0.0, unit='seconds'),
        'wall-clock budget of the via search, s (more than two waypoints)')


@register_method(
    'ruckig', implementation='traj_node.core.ruckig_method',
    summary='jerk-limited time-optimal from any state; waypoint times are minimum '
    'durations', options=RuckigOptions,
    capabilities=Capabilities(needs_times=False, accepts_vias=True, given_via_velocities=True,
                              continuity='C2', honours_jerk=True, moving_start=True))
def plan(request):
    from ..ruckig_method import plan_ruckig

    return plan_ruckig(request)
