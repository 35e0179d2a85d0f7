"""Method ``poly353``: 3-5-3 polynomials through start, lift-off, set-down, goal (Niku §7)."""

from . import register_method
from .poly434 import COMPOSITE


@register_method(
    'poly353', implementation='traj_node.core.composite',
    summary='degrees 3-5-3 through exactly four timed waypoints (C2)', capabilities=COMPOSITE)
def plan(request):
    from ..composite import plan_poly353

    return plan_poly353(request)
