"""Method ``poly434``: 4-3-4 polynomials through start, lift-off, set-down, goal (Niku §7)."""

from . import Capabilities, register_method

COMPOSITE = Capabilities(needs_times=True, accepts_vias=True, given_via_velocities=False,
                         continuity='C2', honours_jerk=False, moving_start=True)


@register_method(
    'poly434', implementation='traj_node.core.composite',
    summary='degrees 4-3-4 through exactly four timed waypoints (C2)', capabilities=COMPOSITE)
def plan(request):
    from ..composite import plan_poly434

    return plan_poly434(request)
