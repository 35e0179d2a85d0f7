"""
A planning method kept outside the package, for the extension test: ``dwell``.

Rest to rest through timed waypoints: each waypoint is reached at its time (shifted by the
dwells before it), held for ``options.dwell`` seconds, then left along a quintic that
starts and ends at rest (zero velocity and acceleration). This file is all a newcomer writes
to add a method: the registration below gives its name, options and capabilities.
"""

from dataclasses import dataclass

import numpy as np
from traj_node.core import (
    Capabilities,
    MethodOptions,
    Number,
    option,
    register_method,
    Trajectory,
)


@dataclass(frozen=True)
class DwellOptions(MethodOptions):
    dwell: float = option(0.0, Number(0.0, unit='seconds'), 'hold at every via, s')


@register_method(
    'dwell', summary='rest at every waypoint, held there for options.dwell s',
    options=DwellOptions,
    capabilities=Capabilities(needs_times=True, accepts_vias=True, given_via_velocities=False,
                              continuity='C2', honours_jerk=False, moving_start=False))
def plan(request):
    dwell = DwellOptions.parse(request).dwell
    times = request.require_times()
    positions = request.positions
    knots, points = [times[0]], [positions[0]]
    for k in range(1, len(times)):
        arrive = times[k] + (k - 1) * dwell
        knots.append(arrive)
        points.append(positions[k])
        if dwell > 0 and k < len(times) - 1:
            knots.append(arrive + dwell)
            points.append(positions[k])
    points = np.array(points)
    rest = np.zeros_like(points)
    return Trajectory.from_hermite(np.array(knots), points, rest, rest,
                                   joint_names=request.joint_names, method=request.method)
