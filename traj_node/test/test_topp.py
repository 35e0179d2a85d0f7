"""Method topp: toppra timing of a C2 spline path, provably within the limits."""

import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core.errors import InvalidInputError
from traj_node.core.limits import check_limits, extrema
from traj_node.core.planner import plan
from traj_node.core.request import Limits, PlanRequest

NAMES = ['a', 'b', 'c']


def topp_request(rng, count=4, jerk=False, options=None):
    limits = {'max_velocity': rng.uniform(1, 2, 3), 'max_acceleration': rng.uniform(2, 6, 3)}
    if jerk:
        limits['max_jerk'] = rng.uniform(10, 40, 3)
    waypoints = [{'positions': p} for p in rng.uniform(-2, 2, (count, 3))]
    return PlanRequest.create('topp', NAMES, waypoints, limits, options or {})


def test_passes_waypoints_exactly_rest_to_rest_within_limits():
    rng = np.random.default_rng(1)
    for count in (2, 4):
        request = topp_request(rng, count, options={'gridpoints': 60})
        trajectory = plan(request)  # exact check inside plan()
        check_limits(trajectory, request.limits)
        assert trajectory.method == 'topp' and trajectory.degree == 5
        assert len(trajectory.waypoint_times) == count
        assert_allclose(trajectory(trajectory.waypoint_times), request.positions, atol=1e-9)
        ends = trajectory.sample([trajectory.start_time, trajectory.end_time])
        assert_allclose(ends.velocities, 0.0, atol=1e-12)


def test_near_time_optimal_some_limit_is_active():
    rng = np.random.default_rng(2)
    request = topp_request(rng, 3, options={'gridpoints': 60})
    trajectory = plan(request)
    ratios = []
    for quantity, limit in (('velocity', request.limits.max_velocity),
                            ('acceleration', request.limits.max_acceleration)):
        lows, _, highs, _ = extrema(trajectory, quantity)
        ratios.append(np.maximum(np.abs(lows), np.abs(highs)) / limit)
    assert max(r.max() for r in ratios) > 0.999  # the stretch lands exactly on a limit


def test_jerk_limit_is_honoured_by_smoothing_and_stretching():
    rng = np.random.default_rng(3)
    request = topp_request(rng, 3, jerk=True, options={'gridpoints': 40})
    trajectory = plan(request)
    check_limits(trajectory, request.limits)
    start = trajectory.sample(trajectory.start_time)
    assert_allclose(start.accelerations, 0.0, atol=1e-12)


def test_bad_inputs_are_rejected_with_the_reason():
    rng = np.random.default_rng(4)
    request = topp_request(rng, 3)
    with pytest.raises(InvalidInputError, match='limits.max_acceleration is missing'):
        plan(PlanRequest.create('topp', NAMES, list(request.waypoints),
                                {'max_velocity': 1.0}))
    timed = [{'positions': w.positions, 'time': float(i)} for i, w in enumerate(request.waypoints)]
    with pytest.raises(InvalidInputError, match="time is given: method 'topp'"):
        plan(PlanRequest.create('topp', NAMES, timed, request.limits))
    moving = [{'positions': request.waypoints[0].positions, 'velocities': [0.1, 0, 0]}] + [
        {'positions': w.positions} for w in request.waypoints[1:]]
    with pytest.raises(InvalidInputError, match=r'waypoints\[0\].velocities .* rest to rest'):
        plan(PlanRequest.create('topp', NAMES, moving, request.limits))
    repeated = [{'positions': request.waypoints[0].positions}] * 2
    with pytest.raises(InvalidInputError, match=r'waypoints\[1\].positions equal waypoints\[0\]'):
        plan(PlanRequest.create('topp', NAMES, repeated, request.limits))
    with pytest.raises(InvalidInputError, match='options.gridpoints is 3'):
        plan(topp_request(rng, 3, options={'gridpoints': 3}))
    with pytest.raises(InvalidInputError, match='options.limit_margin is 1.5'):
        plan(topp_request(rng, 3, options={'limit_margin': 1.5}))


def test_a_long_plan_stretched_for_jerk_passes_its_own_check_after_rounding():
    # 10001 waypoints, 1.1e5 s: late short pieces' widths round by an ulp of the clock once
    # scaled, which moved a quintic's end jerk 4e-9 beyond the limit (rejected by plan()'s own
    # check); the stretch checks again and scales on.
    rng = np.random.default_rng(0)
    for _ in range(3):
        positions = np.cumsum(rng.uniform(-0.3, 0.3, (10001, 2)), axis=0)
    limits = {'max_velocity': [2.0, 3.0], 'max_acceleration': [4.0, 5.0],
              'max_jerk': [20.0, 30.0]}
    request = {'method': 'topp', 'joint_names': ['a', 'b'],
               'waypoints': [{'positions': p.tolist()} for p in positions], 'limits': limits}
    trajectory = plan(request)
    check_limits(trajectory, Limits.create(['a', 'b'], **limits))
    end = trajectory.sample(np.array([trajectory.end_time]))
    assert_allclose(end.positions[0], positions[-1], atol=1e-9)
