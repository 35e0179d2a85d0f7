"""plan(stretch=True): the lowest uniform time scale that meets the limits, and its search."""

import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core import check_limits, InfeasibleError, LimitViolationError, plan
import traj_node.core.planner as planner
from traj_node.core.request import PlanRequest


def one_joint(method, points, limits, **fields):
    """Return a one-joint request dict: ``points`` (position, time) pairs, ``fields`` per point."""
    waypoints = []
    for k, (position, time) in enumerate(points):
        waypoint = {'positions': [position], 'time': time}
        for name, values in fields.items():
            if values[k] is not None:
                waypoint[name] = [values[k]]
        waypoints.append(waypoint)
    return {'method': method, 'joint_names': ['j'], 'waypoints': waypoints, 'limits': limits}


def scaled(request, factor):
    """``request`` with every waypoint time scaled by ``factor`` (the first is at 0)."""
    return dict(request, waypoints=[dict(w, time=w['time'] * factor)
                                    for w in request['waypoints']])


def breaks_a_limit(request):
    """Whether the timed ``request`` as given has no plan within its limits."""
    try:
        plan(request)
    except InfeasibleError:  # includes LimitViolationError
        return True
    return False


@pytest.fixture
def plan_count(monkeypatch):
    """Count the method plans one ``plan(..., stretch=True)`` makes: a one-item list."""
    count = [0]
    bounded = planner._bounded

    def counting(function, name):
        inner = bounded(function, name)

        def counted(request):
            count[0] += 1
            return inner(request)

        return counted

    monkeypatch.setattr(planner, '_bounded', counting)
    return count


def test_lspb_whose_blend_acceleration_stays_fixed_stretches_to_its_minimum_time():
    # 0 -> 3 in 1 s breaks max_velocity 2; the blends keep a = 13, so the cruise speed falls
    # faster than 1/s and the velocity ratio overshoots (2.3486 s). The shortest lspb with
    # |v| <= 2, |a| <= 13 over 3 cruises at 2: t_f = 3/2 + 2/13 s.
    request = one_joint('lspb', [(0.0, 0.0), (3.0, 1.0)],
                        {'max_velocity': 2.0, 'max_acceleration': 13.0})
    shortest = 3.0 / 2.0 + 2.0 / 13.0
    traj = plan(request, stretch=True)
    assert_allclose(traj.duration, shortest, rtol=1e-6)
    check_limits(traj, PlanRequest.from_dict(request).limits)
    assert breaks_a_limit(scaled(request, shortest * (1 - 1e-6)))
    assert not breaks_a_limit(scaled(request, traj.duration))


def test_lspb_via_stretches_to_the_lowest_scale_not_the_velocity_ratio():
    # The velocity ratio 2.5359 / 2 gives 2.5359 s; the blends stay at the acceleration
    # limit, and the shortest valid scaling is 7/6 (2.333333 s).
    request = one_joint('lspb_via', [(0.0, 0.0), (2.0, 1.0), (4.0, 2.0)],
                        {'max_velocity': 2.0, 'max_acceleration': 6.0})
    traj = plan(request, stretch=True)
    assert_allclose(traj.duration, 7.0 / 3.0, rtol=1e-6)
    assert breaks_a_limit(scaled(request, 7.0 / 6.0 * (1 - 1e-6)))
    assert not breaks_a_limit(scaled(request, traj.duration / 2.0))


def test_cubic_with_end_velocities_stretches_to_the_lowest_scale():
    # Given end velocities keep the profile from scaling exactly: the fast factor 1.7322
    # overshoots the lowest scale 1.5953 (a scan of 20 000 scales agrees to 1e-5).
    request = one_joint('cubic', [(0.3206908126103971, 0.0),
                                  (-0.3723553794579504, 0.7430887170363913)],
                        {'max_velocity': 1.0, 'max_acceleration': 2.0, 'max_jerk': 5.0},
                        velocities=[-0.11099940663723606, -0.34638841518141117])
    traj = plan(request, stretch=True)
    factor = traj.duration / 0.7430887170363913
    assert_allclose(factor, 1.59535, rtol=2e-5)
    assert breaks_a_limit(scaled(request, factor * (1 - 1e-6)))
    assert not breaks_a_limit(scaled(request, factor))


def test_an_exactly_scaling_profile_costs_one_plan_beyond_the_fast_factor(plan_count):
    # Rest-to-rest quintic, 0 -> 1 in 1 s: peak velocity 15/8, so the factor is exact; the
    # plan just below it fails at once, and nothing is bisected.
    request = one_joint('quintic', [(0.0, 0.0), (1.0, 1.0)],
                        {'max_velocity': 1.0, 'max_acceleration': 100.0})
    traj = plan(request, stretch=True)
    assert_allclose(traj.duration, 15.0 / 8.0, rtol=1e-8)
    assert plan_count[0] == 3                 # as given, at the factor, just below it


def test_a_quintic_whose_fast_factor_overshoots_every_valid_scale_is_scanned_from_1():
    # Given v0 and a0: the scales 1.293 .. 1.390 meet the limits, the fast factors and
    # every doubling above them do not (the jerk at t = 0 grows back with the duration).
    request = one_joint('quintic', [(0.6826671944017739, 0.0),
                                    (1.5396338991571357, 0.7580289426219684)],
                        {'max_velocity': 1.0, 'max_acceleration': 2.0, 'max_jerk': 5.0},
                        velocities=[0.7920704912974154, 0.7224170201100063],
                        accelerations=[0.8991641242975166, None])
    traj = plan(request, stretch=True)
    factor = traj.duration / 0.7580289426219684
    assert 1.29 < factor < 1.30
    assert breaks_a_limit(scaled(request, factor * (1 - 1e-6)))
    assert not breaks_a_limit(scaled(request, factor))


def test_a_stretch_that_cannot_succeed_names_the_scales_it_tried():
    # A start acceleration of 1 with max_jerk 0.5 over a 0.1 move: no timing meets the limits.
    request = one_joint('quintic', [(0.0, 0.0), (0.1, 1.0)],
                        {'max_velocity': 0.2, 'max_acceleration': 2.0, 'max_jerk': 0.5},
                        accelerations=[1.0, None])
    with pytest.raises(LimitViolationError):
        plan(request)
    with pytest.raises(InfeasibleError, match=r'stretch: still infeasible with every waypoint '
                                              r'time scaled by \S+; scales from 1 to \S+ tried: '
                                              r'scanned up to \S+, then doubling from '):
        plan(request, stretch=True)


def test_a_timing_the_method_refuses_is_still_doubled_then_bisected(plan_count):
    # lspb 0 -> 3 in 1 s with max_acceleration 1 needs t_f = sqrt(12) s (Mittal eq. 7.21).
    request = one_joint('lspb', [(0.0, 0.0), (3.0, 1.0)],
                        {'max_velocity': 10.0, 'max_acceleration': 1.0})
    traj = plan(request, stretch=True)
    assert_allclose(traj.duration, np.sqrt(12.0), rtol=1e-6)
    assert plan_count[0] < 40
