"""Cubic and quintic splines through waypoints: textbook values, strategies, timing, errors."""

import warnings

import numpy as np
from numpy.testing import assert_allclose
from planning_helpers import join_jumps, request
import pytest
from scipy.interpolate import CubicSpline
from traj_node.core import (
    check_limits,
    InfeasibleError,
    InvalidInputError,
    LimitViolationError,
    plan,
)
from traj_node.core.splines import rest_to_rest_durations
from traj_node.core.via_velocities import heuristic_velocities, spline_velocities

STRATEGIES = ('given', 'zero', 'heuristic', 'continuous')


def random_problem(rng, count, joints):
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.3, 2.0, count - 1))])
    positions = np.cumsum(rng.normal(0.0, 1.0, (count, joints)), axis=0)
    return times, positions


# -- exact textbook cases --------------------------------------------------------------------
def test_niku_cubic_30_to_75_degrees_in_5_s():
    # Niku ex. 7.1: q = 30 + 5.4 t² - 0.72 t³.
    trajectory = plan(request('cubic', [30.0, 75.0], [0.0, 5.0]))
    assert_allclose(trajectory([1.0, 2.0, 3.0, 4.0])[:, 0], [34.68, 45.84, 59.16, 70.32],
                    atol=1e-9)
    assert_allclose(trajectory.coefficients[0, 0], [30.0, 0.0, 5.4, -0.72], atol=1e-12)


def test_niku_quintic_with_end_accelerations():
    # Niku: 30° -> 75° in 5 s, accelerations 5 and -5 °/s² at the ends.
    trajectory = plan(request('quintic', [30.0, 75.0], [0.0, 5.0],
                              accelerations=[[5.0], [-5.0]]))
    assert_allclose(trajectory.coefficients[0, 0], [30, 0, 2.5, 1.6, -0.58, 0.0464], atol=1e-9)
    _, _, a, _ = trajectory.at_time(5.0)
    assert_allclose(a, [-5.0], atol=1e-9)


def test_spong_cubic_10_to_minus_20_degrees_in_1_s():
    # c2 = 3Δ/T² = -90, c3 = -2Δ/T³ = 60: q = 10 - 90 t² + 60 t³.
    trajectory = plan(request('cubic', [10.0, -20.0], [0.0, 1.0]))
    assert_allclose(trajectory.coefficients[0, 0], [10.0, 0.0, -90.0, 60.0], atol=1e-9)
    t = np.array([0.25, 0.5, 0.75])
    assert_allclose(trajectory(t)[:, 0], 10 - 90 * t**2 + 60 * t**3, atol=1e-9)
    assert_allclose(trajectory.sample(t).velocities[:, 0], -180 * t + 180 * t**2, atol=1e-9)


@pytest.mark.parametrize('strategy', ['zero', 'heuristic'])
def test_three_segment_cubic_10_40_30_90_stops_at_each_via(strategy):
    # Mehran lecture: 10° -> 40° -> 30° -> 90° at 0, 2, 4, 6 s, zero via velocities. The slopes
    # 15, -5, 30 °/s change sign at both vias, so the heuristic gives zero too. Per segment
    # (h = 2): c2 = 3Δ/4, c3 = -2Δ/8 with Δ = 30, -10, 60.
    trajectory = plan(request('cubic', [10.0, 40.0, 30.0, 90.0], [0, 2, 4, 6],
                              via_velocity=strategy))
    expected = [[10.0, 0.0, 22.5, -7.5], [40.0, 0.0, -7.5, 2.5], [30.0, 0.0, 45.0, -15.0]]
    assert_allclose(trajectory.coefficients[:, 0], expected, atol=1e-9)
    assert_allclose(trajectory.waypoint_times, [0, 2, 4, 6])


def test_mittal_example_7_3_heuristic_gives_zero_via_velocities():
    # Mittal & Nagrath ex. 7.3 (Table 7.1 as its equations 7.76-7.80 use it): q = 0, 3π/2,
    # -π/2, 2π rad at t = 0, 3, 8, 10 s, at rest at the ends. Slopes π/2, -2π/5, 5π/4 change
    # sign at both vias, so eq. 7.14 gives 0 there. The book prints the cubics in global t:
    # P1 = 1.57 t² - 0.35 t³, P2 = -4.79 + 7.24 t - 1.66 t² + 0.10 t³ (the OCR drops the
    # minus of -4.79), P3 = 1.38e3 - 471.2 t + 53.01 t² - 1.96 t³. Derived exactly:
    pi = np.pi
    exact_global = [
        (0.0, 3.0, [0.0, 0.0, pi / 2, -pi / 9]),
        (3.0, 8.0, [3 * pi / 2 - 378 * pi / 125, 288 * pi / 125, -66 * pi / 125, 4 * pi / 125]),
        (8.0, 10.0, [-pi / 2 + 440 * pi, -150 * pi, 16.875 * pi, -0.625 * pi]),
    ]
    printed = [[0, 0, 1.57, -0.35], [-4.79, 7.24, -1.66, 0.10], [1.38e3, -471.2, 53.01, -1.96]]
    trajectory = plan(request('cubic', [0.0, 3 * pi / 2, -pi / 2, 2 * pi], [0, 3, 8, 10],
                              via_velocity='heuristic'))
    assert_allclose(trajectory.sample([3.0, 8.0]).velocities, 0.0, atol=1e-12)
    for (t0, t1, coefficients), book in zip(exact_global, printed):
        t = np.linspace(t0, t1, 7)
        assert_allclose(trajectory(t)[:, 0], np.polynomial.polynomial.polyval(t, coefficients),
                        atol=1e-9)
        assert_allclose(coefficients, book, rtol=4e-3, atol=3e-3)  # the book's rounding


def test_mittal_example_7_1_scara_cubic_consistent_values():
    # Mittal & Nagrath ex. 7.1 prints "30° to 150°", then θf = 105°, and q = 30 + 6.0 t² -
    # 1.2 t³ with q' = 12 t - 3.6 t², q'' = 12 - 7.2 t. Only θf = 105° fits its c3 = -1.2
    # (c3 = -2Δ/T³ → Δ = 75); then c2 = 3Δ/T² = 9, not 6, so q' = 18 t - 3.6 t² and
    # q'' = 18 - 7.2 t. Peaks: velocity 1.5 Δ/T = 22.5 °/s at 2.5 s, acceleration 18 °/s².
    trajectory = plan(request('cubic', [30.0, 105.0], [0.0, 5.0]))
    assert_allclose(trajectory.coefficients[0, 0], [30.0, 0.0, 9.0, -1.2], atol=1e-12)
    t = np.linspace(0.0, 5.0, 11)
    s = trajectory.sample(t)
    assert_allclose(s.velocities[:, 0], 18 * t - 3.6 * t**2, atol=1e-9)
    assert_allclose(s.accelerations[:, 0], 18 - 7.2 * t, atol=1e-9)
    assert_allclose(trajectory.at_time(2.5)[1], [22.5], atol=1e-12)
    assert_allclose(np.abs(s.accelerations).max(), 18.0, atol=1e-12)


# -- via-velocity strategies -----------------------------------------------------------------
def test_heuristic_mean_of_slopes_or_zero():
    times = np.array([0.0, 1.0, 2.0, 4.0, 5.0, 6.0])
    positions = np.array([[0.0], [1.0], [3.0], [3.0], [1.0], [2.0]])
    # slopes 1, 2, 0, -2, 1: same sign -> mean 1.5; a zero slope -> 0; sign change -> 0.
    v = heuristic_velocities(times, positions, np.array([0.5]), np.array([-0.5]))
    assert_allclose(v[:, 0], [0.5, 1.5, 0.0, 0.0, 0.0, -0.5], atol=1e-15)


def test_continuous_matches_scipy_clamped_spline_and_is_c2():
    rng = np.random.default_rng(7)
    for _ in range(20):
        times, positions = random_problem(rng, int(rng.integers(2, 12)), 3)
        v0, v1 = rng.normal(size=3), rng.normal(size=3)
        velocities = [v0] + [None] * (len(times) - 2) + [v1]
        trajectory = plan(request('cubic', positions, times, velocities=velocities,
                                  via_velocity='continuous'))
        reference = CubicSpline(times, positions, bc_type=((1, v0), (1, v1)))
        t = np.linspace(times[0], times[-1], 97)
        s = trajectory.sample(t)
        assert_allclose(s.positions, reference(t), atol=1e-9)
        assert_allclose(s.accelerations, reference(t, 2), atol=1e-8)
        assert_allclose(trajectory.sample(times[[0, -1]]).velocities, [v0, v1], atol=1e-12)
        assert_allclose(join_jumps(trajectory, 2), 0.0, atol=1e-9)


def test_spline_velocities_solve_the_tridiagonal_system():
    # Three points, equal 1 s segments, ends at rest: 4 v1 = 3 (Δ0 + Δ1).
    v = spline_velocities(np.array([0.0, 1.0, 2.0]), np.array([[0.0], [1.0], [3.0]]),
                          np.zeros(1), np.zeros(1))
    assert_allclose(v[:, 0], [0.0, 2.25, 0.0], atol=1e-15)


def test_quintic_continuous_takes_spline_accelerations_at_vias():
    times = np.array([0.0, 1.0, 2.5, 3.0])
    positions = np.array([[0.0], [1.0], [-1.0], [2.0]])
    trajectory = plan(request('quintic', positions, times, via_velocity='continuous'))
    reference = CubicSpline(times, positions, bc_type=((1, [0.0]), (1, [0.0])))
    s = trajectory.sample(times[1:-1])
    assert_allclose(s.velocities, reference(times[1:-1], 1), atol=1e-12)
    assert_allclose(s.accelerations, reference(times[1:-1], 2), atol=1e-12)
    assert_allclose(trajectory.sample(times[[0, -1]]).accelerations, 0.0, atol=1e-12)


# -- seeded properties, every strategy -------------------------------------------------------
@pytest.mark.parametrize('method', ['cubic', 'quintic'])
@pytest.mark.parametrize('strategy', STRATEGIES)
def test_random_timed_plans_pass_waypoints_and_stay_smooth(method, strategy):
    rng = np.random.default_rng(STRATEGIES.index(strategy) + 10 * (method == 'quintic'))
    for _ in range(25):
        count, joints = int(rng.integers(2, 9)), int(rng.integers(1, 4))
        times, positions = random_problem(rng, count, joints)
        velocities = rng.normal(size=(count, joints))
        accelerations = rng.normal(size=(count, joints)) if method == 'quintic' else None
        if strategy != 'given':  # the ends only: the vias come from the strategy
            velocities = [velocities[0]] + [None] * (count - 2) + [velocities[-1]]
            if accelerations is not None:
                accelerations = [accelerations[0]] + [None] * (count - 2) + [accelerations[-1]]
        trajectory = plan(request(method, positions, times, velocities=velocities,
                                  accelerations=accelerations, via_velocity=strategy))
        s = trajectory.sample(times)
        assert_allclose(s.positions, positions, atol=1e-9)
        assert_allclose(s.velocities[[0, -1]], [velocities[0], velocities[-1]], atol=1e-9)
        if strategy == 'given':
            assert_allclose(s.velocities, velocities, atol=1e-9)
        if method == 'quintic':
            assert_allclose(s.accelerations[[0, -1]], [accelerations[0], accelerations[-1]],
                            atol=1e-8)
        assert_allclose(trajectory.waypoint_times, times)
        assert trajectory.method == method
        if count > 2:
            scale = np.abs(positions).max() + 1
            assert_allclose(join_jumps(trajectory, 0), 0.0, atol=1e-9 * scale)
            assert_allclose(join_jumps(trajectory, 1), 0.0, atol=1e-8 * scale)
            if method == 'quintic' or strategy == 'continuous':
                assert_allclose(join_jumps(trajectory, 2), 0.0, atol=1e-7 * scale)


@pytest.mark.parametrize('method', ['cubic', 'quintic'])
@pytest.mark.parametrize('strategy', STRATEGIES)
def test_random_auto_timed_plans_meet_limits_tightly(method, strategy):
    rng = np.random.default_rng(100 + STRATEGIES.index(strategy) + 10 * (method == 'quintic'))
    for _ in range(6):
        count, joints = int(rng.integers(2, 7)), int(rng.integers(1, 4))
        _, positions = random_problem(rng, count, joints)
        limits = {'max_velocity': rng.uniform(0.5, 2.0, joints),
                  'max_acceleration': rng.uniform(0.5, 3.0, joints)}
        if rng.random() < 0.5:
            limits['max_jerk'] = rng.uniform(1.0, 10.0, joints)
        # Moving ends (e.g. a new goal from the commanded state) half the time.
        velocities = rng.uniform(-0.4, 0.4, (count, joints)) * limits['max_velocity']
        velocities *= rng.random() < 0.5 or strategy == 'given'
        velocities = list(velocities)
        if strategy != 'given':
            velocities[1:-1] = [None] * (count - 2)
        trajectory = plan(request(method, positions, velocities=velocities, limits=limits,
                                  via_velocity=strategy))
        request_limits = request(method, positions, limits=limits).limits
        check_limits(trajectory, request_limits)
        assert_allclose(trajectory(trajectory.waypoint_times), positions, atol=1e-9)
        # Tight: 0.1 % faster breaks a limit, so the re-timing did not over-stretch.
        with pytest.raises(LimitViolationError):
            check_limits(trajectory.time_scaled(0.999), request_limits)


@pytest.mark.parametrize('method', ['cubic', 'quintic'])
def test_auto_timing_synchronises_joints_on_the_slowest(method):
    # With zero via velocities every segment is rest-to-rest, so its duration is the slowest
    # joint's own minimum: planning each joint alone and taking the maximum must agree.
    rng = np.random.default_rng(11)
    limits = {'max_velocity': [1.0, 0.3, 2.0], 'max_acceleration': [2.0, 1.0, 0.5],
              'max_jerk': [5.0, 9.0, 3.0]}
    _, positions = random_problem(rng, 5, 3)
    together = plan(request(method, positions, limits=limits, via_velocity='zero'))
    alone = [
        np.diff(plan(request(method, positions[:, [j]], via_velocity='zero',
                             limits={k: [v[j]] for k, v in limits.items()})).breaks)
        for j in range(3)
    ]
    assert_allclose(np.diff(together.breaks), np.max(alone, axis=0), rtol=1e-12)
    # Every joint that moves is still moving mid-segment: they start and stop together.
    middles = together.breaks[:-1] + np.diff(together.breaks) / 2
    moving = np.diff(positions, axis=0) != 0
    assert (np.abs(together.sample(middles).velocities)[moving] > 0).all()


def test_rest_to_rest_durations_from_peak_formulas():
    limits = request('cubic', [0.0, 1.0], limits={'max_velocity': 3.0,
                                                  'max_acceleration': 6.0,
                                                  'max_jerk': 1e9}).limits
    # Δ = 3: velocity needs 1.5·3/3 = 1.5 s, acceleration sqrt(6·3/6) = 1.732 s.
    assert_allclose(rest_to_rest_durations(np.array([[0.0], [3.0]]), limits, 'cubic'),
                    [np.sqrt(3.0)], rtol=1e-15)
    # quintic: velocity 15·3/(8·3) = 1.875 s; acceleration sqrt(10·3/(√3·6)) = 1.699 s.
    assert_allclose(rest_to_rest_durations(np.array([[0.0], [3.0]]), limits, 'quintic'),
                    [1.875], rtol=1e-15)


def test_many_waypoints_stay_vectorised():
    rng = np.random.default_rng(5)
    _, positions = random_problem(rng, 400, 6)
    limits = {'max_velocity': 1.0, 'max_acceleration': 2.0}
    trajectory = plan(request('cubic', positions, limits=limits, via_velocity='continuous'))
    assert trajectory.coefficients.shape == (399, 6, 4)
    assert_allclose(trajectory(trajectory.waypoint_times), positions, atol=1e-9)


def auto_timed(positions, limits, velocities, accelerations):
    """Plan an untimed quintic from a given start state; return the plan and a re-timer."""
    def at(times=None):
        return request('quintic', positions, times, velocities=velocities,
                       accelerations=accelerations, limits=limits)

    return plan(at()), at


def meets_limits(req):
    """Whether ``req`` has a plan that meets its limits (plan()'s own check)."""
    try:
        plan(req)
    except InfeasibleError:  # includes LimitViolationError
        return False
    return True


def test_auto_timing_with_a_start_acceleration_finds_a_timing_where_one_exists():
    # Given v0 and a0 the bracket used to grow without bound (coefficients NaN); uniform
    # scales 2.28 .. 2.45 of the rest-to-rest estimate meet every limit.
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # no overflow on the way
        trajectory, at = auto_timed(
            [[0.9189150067995453, 2.048274615139033], [0.7651098257505669, 2.681656966556184],
             [-1.7676602829542993, 1.5898872227224046]],
            {'max_velocity': 1.0, 'max_acceleration': 2.0, 'max_jerk': 4.0},
            [[-0.5654379969060361, -0.6053313427971313], None, None],
            [[-1.6115450331009478, 1.4159514802591837], None, None])
    check_limits(trajectory, at().limits)
    assert meets_limits(at(trajectory.waypoint_times))
    assert not meets_limits(at(trajectory.waypoint_times * (1 - 1e-5)))  # its window's edge


def test_auto_timing_with_a_start_acceleration_takes_the_first_feasible_window():
    # Valid durations are [1.755, 1.825) and [4.80, 8.26) s: the scan from below finds the
    # first window's lower edge (a bracket assuming slower never fails found 4.7985 s).
    trajectory, at = auto_timed(
        [[0.0], [-0.44349701839532474]],
        {'max_velocity': 1.0, 'max_acceleration': 2.5, 'max_jerk': 3.1315127651167387},
        [[0.199844963936452], None], [[-1.9646025030923817], None])
    check_limits(trajectory, at().limits)
    assert 1.75 < trajectory.duration < 1.76
    assert not meets_limits(at(trajectory.waypoint_times * (1 - 1e-5)))


def test_auto_timing_without_any_feasible_scale_raises_infeasible_naming_the_range():
    # A start acceleration of 1 with max_jerk 0.5 over a 0.1 move: no uniform timing fits.
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        with pytest.raises(InfeasibleError, match=r"^method 'quintic' found no timing within "
                                                  r'the limits: every uniform scale of the '
                                                  r'rest-to-rest timing from 0.218 to 1e\+03 '
                                                  r'\(in steps of 1%\) breaks one'):
            auto_timed([[0.0], [0.1]],
                       {'max_velocity': 0.2, 'max_acceleration': 2.0, 'max_jerk': 0.5},
                       None, [[1.0], None])


def test_auto_timing_accepts_a_plan_only_within_the_planners_exact_tolerance():
    # The usage sqrt(ratio) of an acceleration is within 1 + 1e-9 up to a ratio of
    # 1 + 2e-9: judged by the ratio itself, the method's own plan passes the exact check.
    from traj_node.core.methods import get_method
    from traj_node.core.limits import violations

    req = request('quintic', [[0.0], [-0.07191657774926997]],
                  velocities=[[-0.48826486959578774], None],
                  accelerations=[[-1.8914971502452174], None],
                  limits={'max_velocity': 1.0, 'max_acceleration': 2.5})
    assert violations(get_method('quintic').function(req), req.limits) == []
    trajectory = plan(req)
    check_limits(trajectory, req.limits)
    assert trajectory.duration < 0.74


def test_continuous_quintic_vias_are_continuous_in_acceleration_not_jerk():
    # The C2 cubic spline's knot accelerations: what the option text says, no more.
    from traj_node.core.methods.cubic import SplineOptions

    text = SplineOptions.declared()[0].description
    assert 'continuous acceleration' in text and 'jerk jumps at the vias' in text
    trajectory = plan(request('quintic', [0.0, 1.0, 0.5, 2.0], [0.0, 1.0, 2.0, 3.0],
                              via_velocity='continuous'))
    assert_allclose(join_jumps(trajectory, 2), 0.0, atol=1e-9)
    assert np.abs(join_jumps(trajectory, 3)).min() > 1.0


# -- errors ----------------------------------------------------------------------------------
def test_error_too_few_waypoints():
    with pytest.raises(InvalidInputError, match=r"waypoints has 1 point\(s\): method 'cubic' "
                                                r'needs at least 2'):
        plan(request('cubic', [[1.0]], [0.0]))


def test_error_no_times_and_no_limits():
    with pytest.raises(InvalidInputError, match='limits.max_velocity is missing: method '
                                                "'quintic' needs it"):
        plan(request('quintic', [0.0, 1.0]))


def test_error_unknown_via_velocity():
    with pytest.raises(InvalidInputError, match="options.via_velocity is 'smooth': must be one "
                                                'of given, zero, heuristic, continuous'):
        plan(request('cubic', [0.0, 1.0, 0.0], [0, 1, 2], via_velocity='smooth'))


def test_error_unknown_option():
    with pytest.raises(InvalidInputError, match=r'options.blend is not an option of method '
                                                r"'cubic' \(known: via_velocity\)"):
        plan(request('cubic', [0.0, 1.0], [0, 1], blend=0.2))


def test_error_given_via_velocity_missing():
    with pytest.raises(InvalidInputError, match=r'waypoints\[2\].velocities is missing: '
                                                "options.via_velocity 'given' needs"):
        plan(request('cubic', [0.0, 1.0, 2.0, 3.0], [0, 1, 2, 3],
                     velocities=[None, [1.0], None, None], via_velocity='given'))


def test_error_via_velocity_the_strategy_would_overwrite():
    with pytest.raises(InvalidInputError, match=r'waypoints\[1\].velocities is given but '
                                                "options.via_velocity is 'heuristic'"):
        plan(request('cubic', [0.0, 1.0, 2.0], [0, 1, 2], velocities=[None, [1.0], None]))


def test_error_nan_position():
    with pytest.raises(InvalidInputError, match=r'waypoints\[1\].positions\[0\] is nan: must '
                                                'be finite'):
        plan(request('cubic', [0.0, np.nan], [0, 1]))


def test_error_cubic_cannot_honour_accelerations():
    with pytest.raises(InvalidInputError, match=r'waypoints\[0\].accelerations is \[2.0\]: '
                                                "method 'cubic' cannot honour"):
        plan(request('cubic', [0.0, 1.0], [0, 1], accelerations=[[2.0], None]))


def test_error_duplicate_waypoint_without_times():
    with pytest.raises(InvalidInputError, match=r'waypoints\[2\].positions equal '
                                                r'waypoints\[1\].positions for every joint'):
        plan(request('cubic', [[0.0, 0.0], [1.0, 2.0], [1.0, 2.0]],
                     limits={'max_velocity': 1.0, 'max_acceleration': 1.0}))


def test_error_given_velocity_beyond_limit():
    with pytest.raises(InfeasibleError, match=r"waypoints\[1\].velocities of joint 'j1' is 3: "
                                              r'outside the limits \[-2, 2\]'):
        plan(request('cubic', [0.0, 1.0, 2.0], velocities=[None, [3.0], None],
                     limits={'max_velocity': 2.0, 'max_acceleration': 1.0},
                     via_velocity='given'))


def test_timed_plan_over_the_limit_raises_naming_the_joint():
    with pytest.raises(LimitViolationError, match="velocity of joint 'j2' reaches 3 at "
                                                  r't = 0.5 s: limit is 1'):
        plan(request('cubic', [[0.0, 0.0], [0.1, 2.0]], [0.0, 1.0],
                     limits={'max_velocity': 1.0}))
