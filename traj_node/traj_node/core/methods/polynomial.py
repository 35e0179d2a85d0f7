"""Method ``polynomial``: one polynomial of degree N + 3 through all N timed waypoints."""

from . import register_method
from .poly434 import COMPOSITE


@register_method(
    'polynomial', implementation='traj_node.core.composite',
    summary='one polynomial through all timed waypoints (at most 10; C2)',
    capabilities=COMPOSITE)
def plan(request):
    from ..composite import plan_polynomial

    return plan_polynomial(request)
