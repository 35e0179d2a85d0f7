"""LSPB (trapezoid), bang-bang and LSPB through via points: textbook numbers and properties."""

import re

import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core.errors import InfeasibleError, InvalidInputError, LimitViolationError
from traj_node.core.limits import check_limits, violations
from traj_node.core.lspb import (
    bangbang_profile,
    blend_time_from_acceleration,
    lspb_profile,
    minimum_acceleration,
    plan_bangbang,
    plan_lspb,
    switching_time,
)
from traj_node.core.lspb_via import lspb_via_profile, plan_lspb_via
from traj_node.core.planner import plan
from traj_node.core.request import Limits, PlanRequest


def request(method, positions, times=None, limits=None, options=None, names=None):
    positions = [np.atleast_1d(np.asarray(p, dtype=float)) for p in positions]
    names = names or [f'j{k + 1}' for k in range(len(positions[0]))]
    waypoints = [{'positions': p} if times is None else {'positions': p, 'time': t}
                 for p, t in zip(positions, times if times is not None else positions)]
    return PlanRequest.create(method, names, waypoints, limits, options)


def assert_c1(trajectory, atol=1e-11):
    """Position and velocity continuous at every interior break (value from both sides)."""
    c = trajectory.coefficients
    h = np.diff(trajectory.breaks)[:-1, None]
    left_position = c[:-1, :, 0] + c[:-1, :, 1] * h + c[:-1, :, 2] * h**2
    left_velocity = c[:-1, :, 1] + 2 * c[:-1, :, 2] * h
    scale = max(1.0, np.abs(c[..., :2]).max())
    assert_allclose(left_position, c[1:, :, 0], rtol=0, atol=atol * scale)
    assert_allclose(left_velocity, c[1:, :, 1], rtol=0, atol=atol * scale)


# -- Mittal & Nagrath Example 7.4: π rad in 10 s with 0.35 rad/s² -------------------------------
MITTAL_74_BLEND = 5 - np.sqrt(0.35**2 * 100 - 4 * 0.35 * np.pi) / (2 * 0.35)


def test_mittal_example_7_4_blend_time_is_0_997_not_the_printed_1_s():
    traj = plan_lspb(request('lspb', [0.0, np.pi], [0.0, 10.0], options={'acceleration': 0.35}))
    # The book rounds t_b to 1 s (and writes q = -0.175 + 0.35 t); the exact root is 0.99700 s.
    assert_allclose(MITTAL_74_BLEND, 0.9969985024055452, rtol=1e-15)
    assert_allclose(traj.breaks, [0.0, MITTAL_74_BLEND, 10 - MITTAL_74_BLEND, 10.0], rtol=1e-14)
    assert traj.degree == 2 and traj.method == 'lspb'
    assert_allclose(traj.waypoint_times, [0.0, 10.0])
    p, v, a, _ = traj.at_time(MITTAL_74_BLEND)
    assert_allclose(p, 0.5 * 0.35 * MITTAL_74_BLEND**2, rtol=1e-13)
    assert_allclose(v, 0.35 * MITTAL_74_BLEND, rtol=1e-13)
    assert_allclose(traj.at_time(5.0)[0], np.pi / 2, rtol=1e-14)        # symmetric about midway
    assert_allclose(traj.at_time(2.0)[2], 0.0, atol=1e-15)               # cruise: no acceleration
    assert_allclose(traj.at_time(9.5)[2], -0.35, rtol=1e-14)
    assert_allclose(traj.at_time(10.0)[:2], [[np.pi], [0.0]], atol=1e-14)
    check_limits(traj, Limits.create(['j1'], max_velocity=15, max_acceleration=0.35))
    assert_c1(traj)


def test_mittal_example_7_4_too_small_acceleration_names_the_minimum_4_pi_over_100():
    req = request('lspb', [0.0, np.pi], [0.0, 10.0], options={'acceleration': 0.1})
    minimum = 4 * np.pi / 100
    assert_allclose(minimum_acceleration(np.pi, 10.0), minimum, rtol=1e-15)
    with pytest.raises(InfeasibleError, match=re.escape(
            f"options.acceleration of joint 'j1' is 0.1: moving 3.14159 in 10 s needs at least "
            f'4|Δ|/t_f² = {minimum:.6g}')):
        plan_lspb(req)
    # Exactly the minimum is the triangle t_b = t_f / 2 (the square root turns rounding of
    # 4π/100 into a ~1e-7 s cruise sliver: t_b is that sensitive at the bound).
    traj = plan_lspb(request('lspb', [0.0, np.pi], [0.0, 10.0],
                             options={'acceleration': minimum}))
    assert_allclose(traj.breaks[[0, 1, -2, -1]], [0.0, 5.0, 5.0, 10.0], rtol=0, atol=1e-6)
    assert_allclose(traj.at_time(10.0)[0], np.pi, rtol=1e-12)


def test_timed_lspb_from_cruise_velocity_spong_5_24_and_its_bounds():
    # Δ = -4 in 4 s at |V| = 1.5: t_b = (q0 - qf + V t_f)/V with signed V = -1.5 → 4/3 s.
    traj = plan_lspb(request('lspb', [3.0, -1.0], [1.0, 5.0], options={'velocity': 1.5}))
    assert_allclose(traj.breaks, [1.0, 1 + 4 / 3, 5 - 4 / 3, 5.0], rtol=1e-14)
    assert_allclose(traj.at_time(3.0)[1], -1.5, rtol=1e-14)
    assert_allclose(traj.at_time(3.0)[0], 1.0, rtol=1e-14)
    assert_allclose(traj.at_time(5.0)[0], -1.0, rtol=1e-14)
    for speed in (1.0, 2.0 + 1e-6, 0.5):
        with pytest.raises(InfeasibleError, match=re.escape(
                'moving -4 in 4 s needs |Δ|/t_f = 1 < |V| <= 2|Δ|/t_f = 2')):
            plan_lspb(request('lspb', [3.0, -1.0], [1.0, 5.0], options={'velocity': speed}))
    profile = lspb_profile(request('lspb', [3.0, -1.0], [1.0, 5.0], options={'velocity': 1.5}))
    assert_allclose(profile.cruise_velocities, [-1.5], rtol=1e-14)
    assert_allclose(profile.accelerations, [-1.5 / (4 / 3)], rtol=1e-14)
    triangle = plan_lspb(request('lspb', [3.0, -1.0], [1.0, 5.0], options={'velocity': 2.0}))
    assert_allclose(triangle.breaks, [1.0, 3.0, 5.0])


def test_timed_lspb_uses_max_acceleration_when_no_option_and_names_the_limit():
    limits = {'max_acceleration': [1.0, 0.2]}
    traj = plan_lspb(request('lspb', [[0, 0], [2, 0.5]], [0, 4], limits=limits))
    assert_allclose(traj.at_time(0.1)[2], [1.0, 0.2], rtol=1e-14)
    assert_allclose(traj.at_time(4.0)[0], [2, 0.5], rtol=1e-13)
    # Joint 2 moving 1 in 4 s needs 4·1/16 = 0.25 > 0.2.
    with pytest.raises(InfeasibleError, match=re.escape(
            "limits.max_acceleration of joint 'j2' is 0.2: moving 1 in 4 s needs at least "
            '4|Δ|/t_f² = 0.25')):
        plan_lspb(request('lspb', [[0, 0], [2, 1.0]], [0, 4], limits=limits))


# -- Spong: minimum-time bang-bang ---------------------------------------------------------------
def test_spong_bangbang_switching_time_midpoint_and_peak_velocity():
    # q0 = 10, qf = 30, α = 5: t_s = sqrt(20 / 5) = 2 s, t_f = 4 s, peak α t_s = 10.
    req = request('bangbang', [10.0, 30.0], limits={'max_acceleration': 5.0})
    traj = plan_bangbang(req)
    t_s = switching_time(20.0, 5.0)
    assert t_s == 2.0
    assert_allclose(traj.breaks, [0.0, 2.0, 4.0], rtol=1e-15)
    p, v, a, _ = traj.at_time(t_s)
    assert_allclose(p, (10 + 30) / 2, rtol=1e-15)
    assert_allclose(v, 5.0 * t_s, rtol=1e-15)
    assert_allclose(traj.at_time(1.0)[2], 5.0)
    assert_allclose(traj.at_time(3.0)[2], -5.0)
    assert_allclose(traj.at_time(4.0)[:2], [[30.0], [0.0]], atol=1e-13)
    assert traj.method == 'bangbang'
    # 1% faster needs more than α: minimal.
    assert violations(traj.time_scaled(0.99), req.limits)


def test_bangbang_with_times_reports_acceleration_4_delta_over_tf_squared():
    profile = bangbang_profile(request('bangbang', [[0, 1], [3, -1]], [0, 2]))
    assert_allclose(profile.accelerations, [4 * 3 / 4, -4 * 2 / 4], rtol=1e-15)
    assert_allclose(profile.blend_times, [1.0, 1.0])
    with pytest.raises(InvalidInputError, match='options.acceleration is not used with waypoint'):
        plan_bangbang(request('bangbang', [0, 1], [0, 2], options={'acceleration': 1}))


def test_bangbang_synchronises_on_the_slowest_joint_with_smaller_accelerations():
    req = request('bangbang', [[0, 0, 5], [8, -1, 5]], limits={'max_acceleration': [2, 4, 1]})
    traj = plan_bangbang(req)
    # Slowest: joint 1, t_s = sqrt(8 / 2) = 2 → t_f = 4; joint 2 then needs 4·1/16 = 0.25.
    assert_allclose(traj.duration, 4.0, rtol=1e-15)
    assert_allclose(traj.at_time(1.0)[2], [2.0, -0.25, 0.0], rtol=1e-14)
    assert_allclose(traj.at_time(2.0)[0], [4.0, -0.5, 5.0], rtol=1e-14)
    assert_allclose(traj.at_time(4.0)[0], [8.0, -1.0, 5.0], rtol=1e-14)
    check_limits(traj, req.limits)


def test_bangbang_above_max_velocity_says_use_lspb():
    req = request('bangbang', [0.0, 20.0], limits={'max_acceleration': 5, 'max_velocity': 8})
    with pytest.raises(InfeasibleError, match=r"peak velocity of joint 'j1' is 10 .*above its "
                       r"velocity limit 8; bang-bang has no cruise phase.*use method 'lspb'"):
        plan_bangbang(req)


# -- minimum-time LSPB with synchronisation -------------------------------------------------------
def test_minimum_time_lspb_trapezoid_triangle_and_synchronised_durations():
    # j1: trapezoid, 3 at v=1, a=2: t_f = 3 + 0.5 = 3.5. j2: triangle, 0.5 at a=1: t_f = 1.414.
    limits = {'max_velocity': [1.0, 2.0, 1.0], 'max_acceleration': [2.0, 1.0, 1.0]}
    traj = plan_lspb(request('lspb', [[0, 0, 1], [3, -0.5, 1]], limits=limits))
    assert_allclose(traj.duration, 3.5, rtol=1e-15)
    t_b2 = blend_time_from_acceleration(0.5, 3.5, 1.0)
    assert_allclose(t_b2, 1.75 - np.sqrt(1.75**2 - 0.5), rtol=1e-14)
    assert_allclose(traj.breaks, [0, t_b2, 0.5, 3.0, 3.5 - t_b2, 3.5], rtol=1e-14)
    assert_allclose(traj.at_time(2.0)[1], [1.0, -1.0 * t_b2, 0.0], rtol=1e-14)
    assert_allclose(traj.at_time(3.5)[0], [3.0, -0.5, 1.0], rtol=1e-14)


def test_minimum_time_needs_both_limits_and_rejects_timing_options():
    with pytest.raises(InvalidInputError, match="limits.max_velocity is missing: method 'lspb'"):
        plan_lspb(request('lspb', [0, 1], limits={'max_acceleration': 1}))
    with pytest.raises(InvalidInputError, match='options.velocity needs waypoint times'):
        plan_lspb(request('lspb', [0, 1], options={'velocity': 1}))


@pytest.mark.parametrize('seed', range(6))
def test_minimum_time_lspb_random_is_feasible_minimal_and_synchronised(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    start, goal = rng.uniform(-3, 3, (2, n))
    holding = rng.random(n) < 0.15
    goal[holding] = start[holding]
    limits = {'max_velocity': rng.uniform(0.2, 3, n), 'max_acceleration': rng.uniform(0.2, 5, n)}
    req = request('lspb', [start, goal], limits=limits)
    traj = plan(req)
    t0, tf = traj.start_time, traj.end_time
    assert_allclose(traj.at_time(t0)[0], start, rtol=0, atol=1e-14)
    assert_allclose(traj.at_time(tf)[:2], [goal, np.zeros(n)], rtol=0, atol=1e-11)
    assert_c1(traj)
    check_limits(traj, req.limits)
    moving = np.abs(goal - start) > 0
    # All start and stop together: each moving joint still moves just inside both ends.
    eps = 1e-6 * traj.duration
    assert (np.abs(traj.at_time(t0 + eps)[1][moving]) > 0).all()
    assert (np.abs(traj.at_time(tf - eps)[1][moving]) > 0).all()
    # Accelerations are piecewise constant at exactly 0 or ± the joint's limit.
    accel = 2 * traj.coefficients[:, :, 2]
    on_limit = np.isclose(np.abs(accel), req.limits.max_acceleration, rtol=1e-12)
    assert (on_limit | (accel == 0)).all()
    # Minimal: 1% faster violates a limit, and so does any trapezoid of that duration.
    assert violations(traj.time_scaled(0.99), req.limits)
    faster = request('lspb', [start, goal], [0.0, 0.99 * traj.duration], limits=limits)
    with pytest.raises((InfeasibleError, LimitViolationError)):
        plan(faster)


def test_asymmetric_limits_use_the_direction_bounds():
    limits = Limits.create(['j1'], max_velocity=2.0, min_velocity=-1.0, max_acceleration=4.0,
                           min_acceleration=-1.0)
    req = PlanRequest.create('lspb', ['j1'], [{'positions': [0.0]}, {'positions': [-4.0]}],
                             limits)
    traj = plan(req)
    # Bounds 1 and 1: trapezoid t_f = 4/1 + 1/1 = 5.
    assert_allclose(traj.duration, 5.0, rtol=1e-15)
    assert_allclose(traj.at_time(2.5)[1], -1.0, rtol=1e-14)


def test_lspb_holds_equal_joints_and_zero_motion_goal_is_a_short_hold():
    traj = plan_lspb(request('lspb', [[1, 2], [1, 4]], [0, 4], options={'acceleration': 1}))
    assert_allclose(traj.sample([0, 1, 2, 4]).positions[:, 0], 1.0)
    hold = plan_lspb(request('lspb', [[1, 2], [1, 2]],
                             limits={'max_velocity': 1, 'max_acceleration': 1}))
    assert hold.duration > 0
    assert_allclose(hold.at_time(hold.end_time)[0], [1, 2])
    assert_allclose(hold.coefficients[..., 1:], 0.0)


@pytest.mark.parametrize('options, message', [
    ({'jerk': 1}, r"options.jerk is not an option of method 'lspb' \(known: acceleration, "
                  r'velocity\)'),
    ({'acceleration': 1, 'velocity': 1}, 'are both given'),
    ({'acceleration': [1, -1]}, "options.acceleration of joint 'j2' is -1.0: must be > 0"),
    ({'acceleration': [1, 1, 1]},
     r'options.acceleration has 3 values: expected 2 \(one per joint'),
])
def test_lspb_rejects_bad_options(options, message):
    with pytest.raises(InvalidInputError, match=message):
        plan_lspb(request('lspb', [[0, 0], [1, 1]], [0, 2], options=options))


def test_lspb_rejects_wrong_waypoint_count_and_moving_start():
    with pytest.raises(InvalidInputError, match='waypoints has 3 point.*needs exactly 2'):
        plan_lspb(request('lspb', [0, 1, 2], [0, 1, 2], options={'acceleration': 9}))
    req = PlanRequest.create('lspb', ['j1'], [{'positions': [0], 'velocities': [0.5]},
                                              {'positions': [1]}],
                             {'max_velocity': 1, 'max_acceleration': 1})
    with pytest.raises(InvalidInputError, match=r"waypoints\[0\].velocities of joint 'j1' is "
                                                r"0.5: method 'lspb' starts and ends at rest"):
        plan_lspb(req)


def test_planner_stretch_slows_a_timed_lspb_to_the_velocity_limit():
    req = request('lspb', [0.0, 4.0], [0.0, 2.0],
                  limits={'max_velocity': 1.0, 'max_acceleration': 100.0},
                  options={'acceleration': 4.0})
    with pytest.raises(LimitViolationError, match="velocity of joint 'j1'"):
        plan(req)
    traj = plan(req, stretch=True)
    check_limits(traj, req.limits)
    assert_allclose(traj.at_time(traj.end_time)[0], 4.0, rtol=1e-12)


# -- Mittal & Nagrath Example 7.5: LSPB through via points ---------------------------------------
# The OCR keeps the solution but not the statement; the printed steps pin it down as
# θ = 15°, 40°, 30°, 15° at t = 0, 3, 5, 8 s with |θ̈| = 55 °/s² at every point:
#   t_1 = 3 - sqrt(9 - 2·25/55) = 0.156 ✓, θ̇_23 = (30 - 40)/2 = -5.00 ✓ (Table 7.3's "3.00" is
#   an OCR/print error), t_3 = |-5.078 + 5.0|/55 = 0.00142 ✓ (0.001), t_4 = 0.092 ✓,
#   θ̇_34 = (15 - 30)/(3 - 0.092/2) = -5.078 ✓.
# The book's θ̇_12 = 13.0 is wrong: 25/(2 - 0.078) = 13.0 uses segment 2-3's 2 s instead of
# t_d12 = 3 s; exact θ̇_12 = 25/(3 - 0.078) = 8.555. Its t_2 = 18/55 = 0.330, t_12 = 2.68 and
# t_23 = 1.83 inherit that slip (exact 0.2465, 2.721, 1.876), and t_34 = 2.99 also forgets to
# subtract t_4 (exact 3 - 0.0923 - 0.0007 = 2.907).
MITTAL_75 = {'positions': [15.0, 40.0, 30.0, 15.0], 'times': [0.0, 3.0, 5.0, 8.0]}


def test_mittal_example_7_5_via_point_lspb_exact_values():
    req = request('lspb_via', MITTAL_75['positions'], MITTAL_75['times'],
                  options={'acceleration': 55.0})
    profile = lspb_via_profile(req)
    t1 = 3 - np.sqrt(9 - 2 * 25 / 55)
    v12 = 25 / (3 - t1 / 2)
    t4 = 3 - np.sqrt(9 - 2 * 15 / 55)
    v34 = -15 / (3 - t4 / 2)
    t2 = abs(-5 - v12) / 55
    t3 = abs(v34 + 5) / 55
    assert_allclose(profile.blend_times[:, 0], [t1, t2, t3, t4], rtol=1e-13)
    assert_allclose(profile.linear_velocities[:, 0], [v12, -5.0, v34], rtol=1e-13)
    assert_allclose(profile.linear_durations[:, 0],
                    [3 - t1 - t2 / 2, 2 - t2 / 2 - t3 / 2, 3 - t4 - t3 / 2], rtol=1e-13)
    assert_allclose(profile.blend_accelerations[:, 0], [55, -55, -55, 55])
    # The book's values that survive the derivation, at its print precision.
    assert_allclose(profile.blend_times[[0, 2, 3], 0], [0.156, 0.00142, 0.092], atol=6e-4)
    assert_allclose(profile.linear_velocities[[1, 2], 0], [-5.00, -5.08], atol=5e-3)
    # ... and the slip behind its 13.0 deg/s: 25 / (2 - 0.156/2) = 13.0 uses segment 2-3's
    # 2 s instead of t_d12 = 3 s (see the note above MITTAL_75); v12 below is the exact value.
    assert_allclose([v12, t2, *profile.linear_durations[:, 0]],
                    [8.55512, 0.24646, 2.72122, 1.87606, 2.90696], atol=1e-5)


def test_mittal_example_7_5_trajectory_lines_pass_the_via_points_and_blends_cut_corners():
    req = request('lspb_via', MITTAL_75['positions'], MITTAL_75['times'],
                  options={'acceleration': 55.0})
    traj = plan(req)
    profile = lspb_via_profile(req)
    assert traj.method == 'lspb_via' and traj.degree == 2
    assert_allclose(traj.waypoint_times, MITTAL_75['times'])
    assert_allclose(traj.at_time(0.0)[0], 15.0, rtol=1e-15)
    assert_allclose(traj.at_time(8.0)[:2], [[15.0], [0.0]], atol=1e-12)
    assert_c1(traj)
    # Breaks at every blend start and end: 0, t1 | 3 ± t2/2 | 5 ± t3/2 | 8 - t4, 8.
    b = profile.blend_times[:, 0]
    assert_allclose(traj.breaks, [0, b[0], 3 - b[1] / 2, 3 + b[1] / 2, 5 - b[2] / 2,
                                  5 + b[2] / 2, 8 - b[3], 8], rtol=1e-13)
    # Each straight line, extended, passes through its via points at their times.
    for k, (t_mid, v) in enumerate(zip([1.5, 4.0, 6.5], profile.linear_velocities[:, 0])):
        p, vel, a, _ = traj.at_time(t_mid)
        assert_allclose(vel, v, rtol=1e-12)
        assert_allclose(a, 0.0, atol=1e-12)
        # Only via points: the first and last lines miss start and goal (end blends inside).
        for point in {k, k + 1} - {0, 3}:
            t_via, q_via = MITTAL_75['times'][point], MITTAL_75['positions'][point]
            assert_allclose(p + v * (t_via - t_mid), q_via, rtol=1e-12)
    # The via point itself is missed (corner cut) by a small amount: |Δv| t_b / 8.
    miss = abs(traj.at_time(3.0)[0][0] - 40.0)
    assert_allclose(miss, abs(-5 - profile.linear_velocities[0, 0]) * b[1] / 8, rtol=1e-12)


def test_lspb_via_overlap_names_waypoint_and_minimum_acceleration():
    positions, times = [0.0, 10.0, -10.0, 0.0], [0.0, 1.0, 1.5, 3.0]
    req = request('lspb_via', positions, times, options={'acceleration': 50.0})
    with pytest.raises(InfeasibleError, match=r"blends of joint 'j1' at waypoints\[1\] and "
                       r'waypoints\[2\] overlap .*the minimum acceleration needed there is '
                       r'(\S+) ') as info:
        plan_lspb_via(req)
    minimum = float(re.search(r'needed there is (\S+) ', str(info.value)).group(1))
    ok = plan_lspb_via(request('lspb_via', positions, times,
                               options={'acceleration': minimum * 1.001}))
    assert_allclose(ok.at_time(3.0)[0], 0.0, atol=1e-10)
    with pytest.raises(InfeasibleError):
        plan_lspb_via(request('lspb_via', positions, times,
                              options={'acceleration': minimum * 0.999}))


def test_lspb_via_end_segment_needs_2_delta_over_td_squared():
    req = request('lspb_via', [0.0, 10.0, 12.0], [0.0, 1.0, 3.0], options={'acceleration': 15})
    with pytest.raises(InfeasibleError, match=re.escape(
            "options.acceleration at waypoints[0] of joint 'j1' is 15: moving 10 from "
            'waypoints[0] to waypoints[1] in 1 s needs at least 2|Δ|/t_d² = 20')):
        plan_lspb_via(req)


def test_lspb_via_two_points_is_the_symmetric_lspb_of_eq_7_21():
    via = plan_lspb_via(request('lspb_via', [0.0, np.pi], [0.0, 10.0],
                                options={'acceleration': 0.35}))
    assert_allclose(via.breaks, [0, MITTAL_74_BLEND, 10 - MITTAL_74_BLEND, 10], rtol=1e-14)
    with pytest.raises(InfeasibleError, match=re.escape(f'4|Δ|/t_d² = {4 * np.pi / 100:.6g}')):
        plan_lspb_via(request('lspb_via', [0.0, np.pi], [0.0, 10.0],
                              options={'acceleration': 0.1}))


def test_lspb_via_acceleration_per_point_from_limits_and_errors():
    positions, times = [[0, 0], [1, 2], [3, 2]], [0, 2, 4]
    per_point = [[2, 3], [4, 5], [6, 7]]
    profile = lspb_via_profile(request('lspb_via', positions, times,
                                       options={'acceleration': per_point}))
    assert_allclose(np.abs(profile.blend_accelerations[:, 0]), [2, 4, 6])
    from_limits = lspb_via_profile(request('lspb_via', positions, times,
                                           limits={'max_acceleration': [2, 3]}))
    assert_allclose(np.abs(from_limits.blend_accelerations[:, 1]), [3, 3, 0])
    with pytest.raises(InvalidInputError, match='options.acceleration is missing'):
        plan_lspb_via(request('lspb_via', positions, times))
    with pytest.raises(InvalidInputError, match=r'options.acceleration has shape \(2, 2\)'):
        plan_lspb_via(request('lspb_via', positions, times,
                              options={'acceleration': [[1, 1]] * 2}))
    with pytest.raises(InvalidInputError, match=r"at waypoints\[1\] of joint 'j2' is 0.0"):
        plan_lspb_via(request('lspb_via', positions, times,
                              options={'acceleration': [[1, 1], [1, 0], [1, 1]]}))
    with pytest.raises(InvalidInputError, match='needs waypoint times'):
        plan_lspb_via(request('lspb_via', positions, options={'acceleration': 1}))


@pytest.mark.parametrize('seed', range(8))
def test_lspb_via_random_boundaries_c1_and_piecewise_constant_bounded_acceleration(seed):
    rng = np.random.default_rng(100 + seed)
    count, n = int(rng.integers(2, 8)), int(rng.integers(1, 4))
    times = np.concatenate([[rng.uniform(-1, 1)], rng.uniform(0.5, 2.0, count - 1)]).cumsum()
    positions = rng.uniform(-2, 2, (count, n))
    positions[rng.random((count, n)) < 0.1] = 0.0
    accelerations = rng.uniform(20, 60, (count, n))
    req = request('lspb_via', positions, times, options={'acceleration': accelerations})
    traj = plan(req)
    assert_allclose(traj.at_time(times[0])[0], positions[0], rtol=0, atol=1e-13)
    assert_allclose(traj.at_time(times[-1])[:2], [positions[-1], np.zeros(n)], rtol=0,
                    atol=1e-10)
    assert_c1(traj)
    profile = lspb_via_profile(req)
    accel = 2 * traj.coefficients[:, :, 2]
    for j in range(n):
        allowed = np.concatenate([[0.0], profile.blend_accelerations[:, j]])
        assert np.isclose(accel[:, j, None], allowed[None, :], rtol=1e-12, atol=0).any(1).all()
        assert (np.abs(accel[:, j]) <= accelerations[:, j].max() * (1 + 1e-12)).all()
    check_limits(traj, Limits.create(req.joint_names, max_acceleration=accelerations.max(0)))
    assert (profile.linear_durations >= 0).all()


# -- plan(stretch=True) when the method itself finds the given times too short --------------
def test_stretch_retimes_an_lspb_that_is_infeasible_in_the_given_time():
    # 0 -> 3 in 1 s needs |a| >= 4|Δ|/t_f² = 12 (Mittal eq. 7.21); with max_acceleration 1
    # the shortest time is t_f = sqrt(4 * 3 / 1) = sqrt(12) s (a bang-bang triangle).
    req = request('lspb', [0.0, 3.0], [0.0, 1.0], {'max_velocity': 10, 'max_acceleration': 1})
    with pytest.raises(InfeasibleError, match='needs at least 4|Δ|/t_f² = 12'):
        plan(req)
    traj = plan(req, stretch=True)
    assert_allclose(traj.duration, np.sqrt(12.0), rtol=1e-5)
    assert traj.duration >= np.sqrt(12.0) * (1 - 1e-9)
    check_limits(traj, req.limits)
    assert_allclose(traj.at_time(traj.end_time)[0], [3.0], atol=1e-12)


def test_stretch_retimes_lspb_via_to_the_shortest_feasible_scale():
    # 0 -> 3 -> 4 at t = 0, 1, 2 s with max_acceleration 1: the blends fit from a common
    # acceleration of 6.5 on (the InfeasibleError says so); accelerations scale as 1/s², so
    # the shortest timing scales the times by s = sqrt(6.5): duration 2 sqrt(6.5) s.
    req = request('lspb_via', [0.0, 3.0, 4.0], [0.0, 1.0, 2.0],
                  {'max_velocity': 10, 'max_acceleration': 1})
    with pytest.raises(InfeasibleError, match='the minimum acceleration that fits every '
                                              'blend there is 6.5$'):
        plan(req)
    traj = plan(req, stretch=True)
    assert_allclose(traj.duration, 2 * np.sqrt(6.5), rtol=1e-5)
    check_limits(traj, req.limits)
    # Craig's blends cut the via corner; the ends are reached at the scaled times.
    assert_allclose(traj.waypoint_times, np.array([0.0, 1.0, 2.0]) * np.sqrt(6.5), rtol=1e-5)
    assert_allclose(traj([traj.start_time, traj.end_time]), [[0.0], [4.0]], atol=1e-9)
    # A hair shorter is infeasible: the scale is the shortest, not just a feasible one.
    shorter = request('lspb_via', [0.0, 3.0, 4.0], np.array([0.0, 1.0, 2.0]) * np.sqrt(6.5)
                      * (1 - 1e-5), {'max_velocity': 10, 'max_acceleration': 1})
    with pytest.raises(InfeasibleError):
        plan(shorter)


def test_stretch_does_not_hide_errors_it_cannot_fix():
    # No times: nothing to scale, the error stands; a bad option is not a timing problem.
    untimed = request('lspb_via', [0.0, 3.0], limits={'max_acceleration': 1})
    with pytest.raises(InvalidInputError, match='needs waypoint times'):
        plan(untimed, stretch=True)
    bad = request('lspb', [0.0, 3.0], [0.0, 1.0], options={'acceleration': -1})
    with pytest.raises(InvalidInputError, match='options.acceleration'):
        plan(bad, stretch=True)


def test_lspb_via_error_names_the_limit_when_the_acceleration_came_from_the_limits():
    positions, times = [0.0, 3.0, 4.0], [0.0, 1.0, 2.0]
    from_limits = request('lspb_via', positions, times, {'max_acceleration': 1})
    with pytest.raises(InfeasibleError, match=r'^limits.max_acceleration at waypoints\[0\] of '
                                              "joint 'j1' is 1: moving 3"):
        plan(from_limits)
    from_option = request('lspb_via', positions, times, options={'acceleration': 1})
    with pytest.raises(InfeasibleError, match=r'^options.acceleration at waypoints\[0\]'):
        plan(from_option)
    # The overlap message (blends that meet inside a segment) names the source too.
    overlap = request('lspb_via', [0.0, 1.0, -1.0, 0.0], [0.0, 1.0, 2.0, 3.0],
                      {'max_acceleration': 3.0})
    with pytest.raises(InfeasibleError, match='overlap .*: limits.max_acceleration at '
                                              r'waypoints\[1\] is 3, the minimum'):
        plan(overlap)


@pytest.mark.parametrize('offset, count', [(1e8, 4), (0.0, 10001)])
def test_lspb_via_ends_at_its_goal_on_a_late_clock_and_through_many_waypoints(offset, count):
    # Each piece starts from the state of the waypoint it belongs to, not from the sum of
    # every piece before it: that sum drifted by 1.3e-5 rad at a clock of 1e8 s (4 waypoints)
    # and by 1.1e-5 rad over 10001 waypoints 1 s apart.
    if count == 4:
        positions = [[0.0, 0.0], [0.2, 0.1], [0.8, 0.4], [1.0, 0.5]]
        times = offset + np.array([0.0, 1.0, 3.0, 4.0])
        limits = {'max_velocity': 10.0, 'max_acceleration': 1000.0}
    else:
        rng = np.random.default_rng(0)
        positions = np.cumsum(rng.uniform(-0.3, 0.3, (count, 2)), axis=0)
        times = np.arange(count, dtype=float)
        limits = {'max_velocity': 10.0, 'max_acceleration': 100.0}
    trajectory = plan(request('lspb_via', positions, times, limits))
    end = trajectory.sample(np.array([trajectory.end_time]))
    assert_allclose(end.positions[0], positions[-1], rtol=0, atol=1e-12)
    # At rest to within the acceleration times the clock's resolution (an ulp of 1e8 s is
    # 1.5e-8 s: 1.5e-5 rad/s at 1000 rad/s^2).
    resolution = np.spacing(times[-1]) * limits['max_acceleration']
    assert_allclose(end.velocities[0], 0.0, atol=4 * resolution + 1e-12)
    start = trajectory.sample(np.array([trajectory.start_time]))
    assert_allclose(start.positions[0], positions[0], rtol=0, atol=0)
    assert_c1(trajectory, atol=4 * resolution + 1e-11)
