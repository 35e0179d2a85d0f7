"""Method ``lspb_via``: linear segments with parabolic blends through vias (Craig §7.3)."""

from dataclasses import dataclass

from . import Capabilities, register_method
from .options import MethodOptions, option, Passed


@dataclass(frozen=True)
class LspbViaOptions(MethodOptions):
    acceleration: object = option(
        None, Passed('number > 0: scalar, per joint (n,) or per waypoint and joint (N, n)'),
        'blend acceleration magnitude (default limits.max_acceleration)')


@register_method(
    'lspb_via', implementation='traj_node.core.lspb_via',
    summary='straight segments blended by parabolas near each via (passes near '
    'them); needs times', options=LspbViaOptions,
    capabilities=Capabilities(needs_times=True, accepts_vias=True, given_via_velocities=False,
                              continuity='C1', honours_jerk=False, moving_start=False))
def plan(request):
    from ..lspb_via import plan_lspb_via

    return plan_lspb_via(request)
