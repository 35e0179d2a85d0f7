"""
The CLI tests' private planning method, ``fake``.

Cubic Hermite segments at rest at every waypoint (Niku's cubic for two points).

Kept in its own small module, like ``dwell_method``: a method registered in the test process
is imported by every planning worker the later node tests start, so the module that registers
it must import nothing heavier than the planner core.
"""

import numpy as np
from traj_node.core import Capabilities, register_method, Trajectory
from traj_node.core.methods.cubic import SplineOptions


@register_method('fake', summary='rest at every waypoint (tests)', options=SplineOptions,
                 capabilities=Capabilities(needs_times=True, accepts_vias=True,
                                           given_via_velocities=False, continuity='C1',
                                           honours_jerk=False, moving_start=False))
def fake_rest_to_rest(request):
    SplineOptions.parse(request)
    times = request.require_times()
    positions = request.positions
    return Trajectory.from_hermite(times, positions, np.zeros_like(positions), None,
                                   joint_names=request.joint_names, method=request.method)
