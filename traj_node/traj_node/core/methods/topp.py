"""Method ``topp``: time-optimal timing along the spline through the waypoints (toppra)."""

from dataclasses import dataclass

from . import Capabilities, register_method
from .options import Integer, MethodOptions, Number, option


@dataclass(frozen=True)
class ToppOptions(MethodOptions):
    gridpoints: int = option(100, Integer(10, 100_000), 'path discretisation points')
    limit_margin: float = option(
        1.0, Number(0.0, strict=True, maximum=1.0), 'factor on the velocity and acceleration '
        'limits')


@register_method(
    'topp', implementation='traj_node.core.topp',
    summary='time-optimal along the spline through the waypoints, rest to rest; no '
    'times', options=ToppOptions,
    capabilities=Capabilities(needs_times=False, accepts_vias=True, given_via_velocities=False,
                              continuity='C1', honours_jerk=True, moving_start=False))
def plan(request):
    from ..topp import plan_topp

    return plan_topp(request)
