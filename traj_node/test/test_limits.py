"""core/limits.py: analytic extrema against dense sampling, messages, shortest stretch."""

import re

import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core import plan
from traj_node.core.errors import InvalidInputError, LimitViolationError
from traj_node.core.limits import (
    check_limits,
    checked_part,
    checked_segments,
    extrema,
    required_time_scale,
    stretch_to_limits,
    violations,
)
from traj_node.core.request import Limits
from traj_node.core.trajectory import Trajectory

QUANTITIES = ('position', 'velocity', 'acceleration', 'jerk')


def random_trajectory(rng, n=None, degree=None):
    n = int(rng.integers(1, 4)) if n is None else n
    degree = int(rng.integers(1, 6)) if degree is None else degree
    segments = int(rng.integers(1, 5))
    breaks = np.concatenate([[rng.uniform(-1, 1)], rng.uniform(0.3, 2.0, segments)]).cumsum()
    coefficients = rng.normal(0, 1, (segments, n, degree + 1))
    return Trajectory(breaks, coefficients, [f'j{k + 1}' for k in range(n)])


def dense(trajectory, quantity, points=4001):
    """Dense per-segment samples (both ends of every segment) of one quantity: (T, n)."""
    values = []
    for k in range(len(trajectory.breaks) - 1):
        a, b = trajectory.breaks[k], trajectory.breaks[k + 1]
        tau = np.linspace(0, b - a, points)
        order = QUANTITIES.index(quantity)
        c = trajectory._derivatives[order][k]                  # (n, d+1) of this segment
        values.append(np.polynomial.polynomial.polyval(tau, c.T).T)
    return np.concatenate(values)


@pytest.mark.parametrize('seed', range(12))
def test_extrema_equal_dense_sampled_extrema_on_random_polynomials(seed):
    rng = np.random.default_rng(seed)
    traj = random_trajectory(rng)
    for quantity in QUANTITIES:
        lows, low_times, highs, high_times = extrema(traj, quantity)
        samples = dense(traj, quantity)
        # Analytic extrema bound the samples and the grid gets within its resolution.
        scale = 1 + np.abs(samples).max()
        assert (samples.max(0) <= highs + 1e-9 * scale).all()
        assert (samples.min(0) >= lows - 1e-9 * scale).all()
        assert_allclose(highs, samples.max(0), rtol=0, atol=1e-4 * scale)
        assert_allclose(lows, samples.min(0), rtol=0, atol=1e-4 * scale)
        # The reported times are where the reported values occur. Random pieces need not join
        # continuously, so at a break the value may be either side's limit.
        assert ((low_times >= traj.start_time) & (low_times <= traj.end_time)).all()
        coefficients = traj._derivatives[QUANTITIES.index(quantity)]
        for times, values in ((low_times, lows), (high_times, highs)):
            for j, t in enumerate(times):
                sides = []
                for k in range(len(traj.breaks) - 1):
                    if traj.breaks[k] - 1e-12 <= t <= traj.breaks[k + 1] + 1e-12:
                        sides.append(np.polynomial.polynomial.polyval(
                            t - traj.breaks[k], coefficients[k, j]))
                assert np.isclose(sides, values[j], rtol=1e-9, atol=1e-12).any()


def test_extrema_of_a_known_cubic():
    # q = t³ - 3t on [0, 2]: q min -2 at t = 1, max 2 at t = 2; v = 3t² - 3 in [-3, 9].
    traj = Trajectory([0.0, 2.0], [[[0.0, -3.0, 0.0, 1.0]]], ['j1'])
    assert_allclose(np.concatenate(extrema(traj, 'position')), [-2, 1, 2, 2], atol=1e-14)
    assert_allclose(np.concatenate(extrema(traj, 'velocity')), [-3, 0, 9, 2], atol=1e-14)
    assert_allclose(np.concatenate(extrema(traj, 'acceleration')), [0, 0, 12, 2], atol=1e-14)
    assert_allclose(np.concatenate(extrema(traj, 'jerk')), [6, 0, 6, 0], atol=1e-14)


def test_check_limits_message_names_quantity_joint_time_value_and_limit():
    traj = Trajectory([0.0, 2.0], [[[0.0, -3.0, 0.0, 1.0], [0.0, 0.5, 0.0, 0.0]]], ['a', 'b'])
    limits = Limits.create(['a', 'b'], max_velocity=[10.0, 0.25])
    with pytest.raises(LimitViolationError, match=re.escape(
            "velocity of joint 'b' reaches 0.5 at t = 0 s: limit is 0.25")) as info:
        check_limits(traj, limits)
    error = info.value
    assert (error.quantity, error.joint, error.time, error.value, error.limit) == (
        'velocity', 'b', 0.0, 0.5, 0.25)
    # Worst ratio first: a's 9 against 4 (2.25×) beats b's 0.5 against 0.25 (2×).
    limits = Limits.create(['a', 'b'], max_velocity=[4.0, 0.25])
    with pytest.raises(LimitViolationError, match=re.escape(
            "velocity of joint 'a' reaches 9 at t = 2 s: limit is 4")):
        check_limits(traj, limits)
    ratios = [ratio for ratio, _, _ in violations(traj, limits)]
    assert_allclose(ratios, [2.25, 2.0])


def test_lower_bounds_use_min_velocity_and_tolerate_exact_limit():
    traj = Trajectory([0.0, 2.0], [[[0.0, -3.0, 0.0, 1.0]]], ['j1'])
    check_limits(traj, Limits.create(['j1'], max_velocity=9.0, max_acceleration=12.0,
                                     max_jerk=6.0))
    with pytest.raises(LimitViolationError, match=re.escape(
            "velocity of joint 'j1' reaches -3 at t = 0 s: limit is -2")):
        check_limits(traj, Limits.create(['j1'], max_velocity=9.0, min_velocity=-2.0))
    with pytest.raises(LimitViolationError, match="jerk of joint 'j1' reaches 6"):
        check_limits(traj, Limits.create(['j1'], max_jerk=5.99))


def test_required_time_scale_is_ratio_sqrt_and_cbrt():
    traj = Trajectory([0.0, 2.0], [[[0.0, -3.0, 0.0, 1.0]]], ['j1'])
    names = ['j1']
    assert required_time_scale(traj, Limits.create(names, max_velocity=100)) == 1.0
    assert_allclose(required_time_scale(traj, Limits.create(names, max_velocity=4.5)), 2.0)
    assert_allclose(required_time_scale(traj, Limits.create(names, max_acceleration=3)), 2.0)
    assert_allclose(required_time_scale(traj, Limits.create(names, max_jerk=6 / 27)), 3.0)
    both = Limits.create(names, max_velocity=4.5, max_jerk=6 / 27)
    assert_allclose(required_time_scale(traj, both), 3.0)


@pytest.mark.parametrize('seed', range(10))
def test_stretch_to_limits_is_the_shortest_feasible_uniform_scale(seed):
    rng = np.random.default_rng(1000 + seed)
    traj = random_trajectory(rng, degree=int(rng.integers(2, 6)))
    n = traj.n_joints
    scale = {q: np.abs(np.concatenate(extrema(traj, q)[::2])).max() for q in
             ('velocity', 'acceleration', 'jerk')}
    limits = Limits.create(traj.joint_names,
                           max_velocity=rng.uniform(0.1, 1.0, n) * scale['velocity'],
                           max_acceleration=rng.uniform(0.1, 1.0, n) * scale['acceleration'],
                           max_jerk=rng.uniform(0.1, 1.0, n) * (scale['jerk'] + 1e-9))
    stretched = stretch_to_limits(traj, limits)
    check_limits(stretched, limits)
    factor = stretched.duration / traj.duration
    assert factor > 1
    assert_allclose(factor, required_time_scale(traj, limits), rtol=1e-11)
    # A hair shorter fails.
    assert violations(traj.time_scaled(factor * (1 - 1e-6)), limits)
    # Same path: positions at corresponding times agree.
    s = np.linspace(0, 1, 7)
    assert_allclose(stretched(stretched.start_time + s * stretched.duration),
                    traj(traj.start_time + s * traj.duration), rtol=1e-9, atol=1e-9)


def test_stretch_leaves_a_feasible_trajectory_alone():
    traj = Trajectory([0.0, 2.0], [[[0.0, -3.0, 0.0, 1.0]]], ['j1'])
    assert stretch_to_limits(traj, Limits.create(['j1'], max_velocity=9.0)) is traj
    assert stretch_to_limits(traj, Limits()) is traj


def test_quadratic_velocity_extrema_in_closed_form_including_a_tiny_leading_coefficient():
    # v = 0.5 - t + 1e-9 t^2 on [0, 1]: the root of v' = -1 + 2e-9 t (the linear branch) lies
    # far outside (t = 5e8), so the extrema are the ends.
    tiny = Trajectory([0.0, 1.0], [[[0.0, 0.5, -0.5, 1e-9 / 3]]], ['j'])
    lows, low_times, highs, high_times = extrema(tiny, 'velocity')
    assert lows[0] == pytest.approx(-0.5 + 1e-9, abs=1e-15) and low_times[0] == 1.0
    assert highs[0] == pytest.approx(0.5, abs=1e-15) and high_times[0] == 0.0
    # v = (t - 0.3)^2 on [0, 1]: an interior minimum of exactly 0 at t = 0.3.
    bowl = Trajectory([0.0, 1.0], [[[0.0, 0.09, -0.3, 1.0 / 3]]], ['j'])
    lows, low_times, highs, high_times = extrema(bowl, 'velocity')
    assert lows[0] == pytest.approx(0.0, abs=1e-15)
    assert low_times[0] == pytest.approx(0.3, abs=1e-12)
    assert highs[0] == pytest.approx(0.49, abs=1e-15) and high_times[0] == 1.0
    # v = t (t - 1/2)(t - 1) (quartic position): v' = 3t^2 - 3t + 1/2 (the quadratic branch)
    # has roots 1/2 -+ 1/(2 sqrt 3), where v = +-1 / (12 sqrt 3).
    wave = Trajectory([0.0, 1.0], [[[0.0, 0.0, 0.25, -0.5, 0.25]]], ['j'])   # q = t^2 (t-1)^2 / 4
    lows, low_times, highs, high_times = extrema(wave, 'velocity')
    assert highs[0] == pytest.approx(1 / (12 * np.sqrt(3)), abs=1e-15)
    assert high_times[0] == pytest.approx(0.5 - 1 / (2 * np.sqrt(3)), abs=1e-12)
    assert lows[0] == pytest.approx(-1 / (12 * np.sqrt(3)), abs=1e-15)
    assert low_times[0] == pytest.approx(0.5 + 1 / (2 * np.sqrt(3)), abs=1e-12)


# -- limits_hold_from: the checks start where a brake back into the limits ends -------------
def three_speed_trajectory(last_speed):
    """Constant velocities 2, 0.5, ``last_speed`` on [0, 1], [1, 2], [2, 3] (one joint)."""
    coefficients = np.array([[[0.0, 2.0]], [[2.0, 0.5]], [[2.5, last_speed]]])
    return Trajectory([0.0, 1.0, 2.0, 3.0], coefficients, ['j1'])


def test_limits_hold_from_skips_exactly_the_segments_that_end_by_then():
    limits = Limits.create(['j1'], max_velocity=1.0)
    braking = three_speed_trajectory(0.5)
    with pytest.raises(LimitViolationError, match='reaches 2 at t = 0 s'):
        check_limits(braking, limits)            # no attribute: every segment is checked
    braking.limits_hold_from = 1.0
    check_limits(braking, limits)                # the first segment ends at 1.0: skipped
    assert violations(braking, limits) == []
    assert required_time_scale(braking, limits) == 1.0
    # A violation after the hold time still fails, named at its own time and value.
    late = three_speed_trajectory(3.0)
    late.limits_hold_from = 1.0
    with pytest.raises(LimitViolationError, match='reaches 3 at t = 2 s: limit is 1') as error:
        check_limits(late, limits)
    assert (error.value.time, error.value.value) == (2.0, 3.0)
    assert_allclose(required_time_scale(late, limits), 3.0, rtol=1e-15)
    # A hold time inside a segment keeps that segment checked; at the end nothing is left.
    braking.limits_hold_from = 0.5
    with pytest.raises(LimitViolationError, match='reaches 2 at t = 0 s'):
        check_limits(braking, limits)
    late.limits_hold_from = 3.0
    assert violations(late, limits) == []


# -- per-joint limits_hold_from: a braking joint does not hide the others --------------------
HOLD_LIMITS = {'max_velocity': 1.0, 'max_acceleration': 1.0, 'max_jerk': 10.0}


def brake_and_surge():
    """
    Joint a brakes from v = 2 (twice its limit) on [0, 1]; b starts at rest and surges.

    a: q = 2t - t²/2 (v = 2 - t, acceleration -1) on [0, 1], v = 1 - (t - 1) on [1, 2].
    b: q = t³ - t⁴/2: v = 3t² - 2t³, acceleration 6t(1 - t) peaks at 1.5 at t = 1/2 (jerk
    6 - 12t, within 10), v(1) = 1; then v = 1, acceleration 0 on [1, 2].
    """
    coefficients = np.array([
        [[0.0, 2.0, -0.5, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, -0.5]],
        [[1.5, 1.0, -0.5, 0.0, 0.0], [0.5, 1.0, 0.0, 0.0, 0.0]],
    ])
    return Trajectory([0.0, 1.0, 2.0], coefficients, ['a', 'b'])


def test_a_joint_within_its_limits_is_checked_while_another_brakes():
    limits = Limits.create(['a', 'b'], **HOLD_LIMITS)
    traj = brake_and_surge()
    # Unheld, the worst is a's starting velocity 2 (ratio 2 > b's 1.5).
    with pytest.raises(LimitViolationError, match="velocity of joint 'a' reaches 2 at t = 0 s"):
        check_limits(traj, limits)
    # Per joint: a from the end of its brake (t = 1), b from the start (it needs no brake).
    traj.limits_hold_from = [1.0, 0.0]
    with pytest.raises(LimitViolationError, match=r"acceleration of joint 'b' reaches 1.5 at "
                                                  r't = 0.5 s: limit is 1') as error:
        check_limits(traj, limits)
    assert error.value.joint == 'b' and error.value.quantity == 'acceleration'
    assert_allclose([error.value.time, error.value.value], [0.5, 1.5], rtol=0, atol=1e-15)
    assert 0.0 < error.value.time < traj.limits_hold_from[0]        # inside a's brake
    assert [(e.joint, e.quantity) for _, e, _ in violations(traj, limits)] == [
        ('b', 'acceleration')]                                      # a's brake is not checked
    assert_allclose(required_time_scale(traj, limits), np.sqrt(1.5), rtol=1e-15)
    stretched = stretch_to_limits(traj, limits)                     # the holds scale along
    check_limits(stretched, limits)
    assert_allclose(stretched.limits_hold_from, [np.sqrt(1.5), 0.0], rtol=1e-11)
    # One hold time for every joint (the longest brake's end) would miss the violation:
    # b's surge is over by t = 1.
    traj.limits_hold_from = 1.0
    assert_allclose(traj.limits_hold_from, [1.0, 1.0], rtol=0, atol=0)
    assert violations(traj, limits) == []
    check_limits(traj, limits)


def test_extrema_mask_ignores_excluded_pieces_and_empty_joints_are_nan():
    traj = brake_and_surge()
    lows, low_times, highs, high_times = extrema(traj, 'acceleration',
                                                 mask=[[False, True], [True, True]])
    assert_allclose([lows, low_times, highs, high_times],
                    [[-1.0, 0.0], [1.0, 0.0], [-1.0, 1.5], [1.0, 0.5]], rtol=0, atol=1e-15)
    lows, low_times, highs, high_times = extrema(traj, 'velocity',
                                                 mask=[[True, False], [False, False]])
    assert_allclose([lows[0], low_times[0], highs[0], high_times[0]], [1.0, 1.0, 2.0, 0.0],
                    rtol=0, atol=1e-15)
    assert np.isnan([lows[1], low_times[1], highs[1], high_times[1]]).all()
    assert np.isnan(extrema(traj, 'jerk', mask=np.zeros((2, 1), bool))).all()  # broadcast
    with pytest.raises(InvalidInputError, match=r'mask has shape \(3,\): expected \(2, 2\)'):
        extrema(traj, 'velocity', mask=[True, True, True])


def test_checked_segments_and_checked_part_follow_each_joints_hold():
    traj = brake_and_surge()
    assert checked_segments(traj) is None and checked_part(traj) is traj
    traj.limits_hold_from = [1.0, 0.0]
    assert checked_segments(traj).tolist() == [[False, True], [True, True]]
    assert checked_part(traj) is traj                 # b is checked from the start
    traj.limits_hold_from = [1.0 + 1e-13, 2.0]        # within the break tolerance of t = 1
    assert checked_segments(traj).tolist() == [[False, False], [True, False]]
    rest = checked_part(traj)
    assert_allclose(rest.breaks, [1.0, 2.0], rtol=0, atol=0)
    assert_allclose(rest.limits_hold_from, [1.0 + 1e-13, 2.0], rtol=0, atol=0)
    limits = Limits.create(['a', 'b'], **HOLD_LIMITS)
    assert violations(rest, limits) == violations(traj, limits) == []
    traj.limits_hold_from = [2.0, 5.0]
    assert checked_part(traj) is None and violations(traj, limits) == []


def test_a_one_dimensional_mask_is_refused_even_when_segments_equal_joints():
    """(K,) would broadcast along the joints when K == n: refused, (K, 1) is the way."""
    traj = Trajectory([0.0, 1.0, 2.0], np.zeros((2, 2, 2)), ['a', 'b'])
    with pytest.raises(InvalidInputError, match=r'mask has shape \(2,\): expected \(2, 2\)'):
        extrema(traj, 'velocity', mask=[True, False])
    lows = extrema(traj, 'velocity', mask=[[True], [False]])[0]
    assert_allclose(lows, [0.0, 0.0])


# -- position limits: one check_limits for every quantity -----------------------------------
def _overshoot():
    """
    Return a one-joint trajectory that overshoots its end position.

    q = 2t - t^3 on [0, 1]: from 0 at 2/s to 1 at -1/s, peaking at t = sqrt(2/3) with
    q = (4/3) sqrt(2/3) = 1.0886621...
    """
    from traj_node.core import Trajectory

    return Trajectory.from_hermite([0.0, 1.0], [[0.0], [1.0]], [[2.0], [-1.0]], None,
                                   joint_names=['j'], method='test')


def test_a_position_beyond_its_bound_is_found_at_the_exact_peak():
    from traj_node.core import check_limits, Limits, LimitViolationError

    peak_time, peak = np.sqrt(2.0 / 3.0), 4.0 / 3.0 * np.sqrt(2.0 / 3.0)
    with pytest.raises(LimitViolationError) as raised:
        check_limits(_overshoot(), Limits.create(['j'], max_position=1.05))
    error = raised.value
    assert (error.quantity, error.joint, error.limit) == ('position', 'j', 1.05)
    assert error.value == pytest.approx(peak, abs=1e-12)
    assert error.time == pytest.approx(peak_time, abs=1e-9)
    assert str(error) == ("planned position of joint 'j' reaches 1.08866 at t = 0.816 s: "
                          'beyond its position limit 1.05')
    # At the peak (within the position tolerance) is within; the lower bound is checked too.
    check_limits(_overshoot(), Limits.create(['j'], max_position=peak - 0.5e-9))
    with pytest.raises(LimitViolationError, match='reaches 1.08866 at t = 0.816 s: beyond its '
                                                  'position limit 1.08866'):
        check_limits(_overshoot(), Limits.create(['j'], max_position=peak - 2e-9))
    with pytest.raises(LimitViolationError, match=r'reaches 0 at t = 0.000 s: beyond its '
                                                  r'position limit 0.1'):
        check_limits(_overshoot(), Limits.create(['j'], min_position=0.1))


def test_the_position_screen_passes_only_plans_the_exact_check_passes(monkeypatch):
    """
    Check the position screen against the exact extrema.

    Random pieces of degree 1 to 7, some about positions of 1e5 and 1e8, bounds placed around
    each joint's exact extremes from 2e-9 inside to 1e6 outside: whenever the screen passes a
    plan, the exact check finds no position beyond a bound (with its tolerance); well clear of
    the bounds it passes them all.
    """
    from traj_node.core import limits as limits_module
    from traj_node.core.limits import position_violation, within_position_bounds

    rng = np.random.default_rng(17)
    passed = 0
    for _ in range(400):
        traj = random_trajectory(rng, degree=int(rng.integers(1, 8)))
        shift = rng.choice([0.0, 0.0, 1e5, 1e8])  # large positions round coarser
        if shift:
            coefficients = traj.coefficients.copy()
            coefficients[:, :, 0] += shift
            traj = Trajectory(traj.breaks, coefficients, traj.joint_names)
        lows, _, highs, _ = extrema(traj, 'position')
        choices = [-2e-9, 0.0, 4e-10, 1e-6, 1e-3, 1.0, 1e2, 1e4, 1e6]
        offsets = np.full((2, traj.n_joints), rng.choice(choices))
        offsets[rng.integers(2), rng.integers(traj.n_joints)] = rng.choice(choices)
        limits = Limits.create(traj.joint_names, min_position=lows - offsets[0],
                               max_position=highs + offsets[1])
        if within_position_bounds(traj, limits):
            passed += 1
            assert position_violation(traj, limits) is None
            # The screen's interval holds every position, the exact extremes among them: a
            # bound 2e-9 inside an extreme never passes.
            assert (offsets > -2e-9).all()
    assert 50 < passed < 400
    # Far from the bounds the screen decides alone: the exact extrema are never computed.
    monkeypatch.setattr(limits_module, 'extrema', lambda *args: pytest.fail('exact extrema'))
    traj = random_trajectory(rng, n=3, degree=5)
    span = np.abs(traj.coefficients).sum(axis=(0, 2)) * 10.0 * (traj.duration + 1) ** 5
    check_limits(traj, Limits.create(traj.joint_names, min_position=-span, max_position=span))


def test_the_position_screen_leaves_a_plan_near_its_bound_to_the_exact_check():
    from traj_node.core.limits import within_position_bounds

    peak = 4.0 / 3.0 * np.sqrt(2.0 / 3.0)
    # The bound of q = 2t - t^3 over [0, 1] is |c1| + |c3| = 3: a bound below it is undecided
    # (the exact check then finds the peak, 1.0887, within it), one above it passes.
    assert within_position_bounds(_overshoot(), Limits.create(['j'], max_position=2.0)) is None
    check_limits(_overshoot(), Limits.create(['j'], max_position=2.0))
    assert within_position_bounds(_overshoot(), Limits.create(['j'], max_position=3.0 + 1e-6))
    assert within_position_bounds(_overshoot(), Limits.create(['j'], max_position=peak)) is None
    assert within_position_bounds(_overshoot(), Limits.create(['j'], max_velocity=1.0))


def test_position_bounds_are_validated_and_checked_on_points():
    from traj_node.core import InvalidInputError, Limits

    names = ['a', 'b']
    limits = Limits.create(names, min_position=[-1.0, -np.inf], max_position=[1.0, 2.0])
    assert_allclose(limits.max_position, [1.0, 2.0])
    assert limits.has_positions and not Limits.create(names).has_positions
    for kwargs, message in (
            ({'min_position': [0.0, 3.0], 'max_position': [1.0, 2.0]},
             "min_position of joint 'b' is 3: above its max_position 2"),
            ({'max_position': [1.0, np.nan]}, "max_position of joint 'b' is NaN"),
            ({'min_position': [1.0, 2.0, 3.0]}, 'min_position has 3 values: expected 2')):
        with pytest.raises(InvalidInputError, match=re.escape(message)):
            Limits.create(names, **kwargs)
    limits.check_positions([[0.0, -5.0], [1.0 + 1e-10, 2.0]], 'points', names)  # b: no floor
    with pytest.raises(InvalidInputError, match=re.escape(
            "points[1] position of joint 'b' is 2.1: beyond its position limits [-inf, 2]")):
        limits.check_positions([[0.0, 0.0], [0.0, 2.1]], 'points', names)


def test_stretching_never_hides_a_position_overshoot():
    from traj_node.core import LimitViolationError, plan

    # A timed cubic through a via overshoots the last point; slower timing keeps the shape.
    request = {'method': 'cubic', 'joint_names': ['j'],
               'waypoints': [{'positions': [0.0], 'time': 0.0},
                             {'positions': [1.0], 'time': 1.0},
                             {'positions': [1.0], 'time': 2.0}],
               'limits': {'max_velocity': [0.1], 'max_position': [1.0]},
               'options': {'via_velocity': 'continuous'}}
    with pytest.raises(LimitViolationError) as raised:
        plan(request, stretch=True)
    assert raised.value.quantity == 'position' and raised.value.limit == 1.0


def test_a_polynomial_over_a_minute_keeps_its_top_coefficients_in_the_exact_check():
    """
    Check extrema of one long polynomial piece, whose top coefficients are tiny in seconds.

    The ``polynomial`` method through 10 waypoints over 60 s is one piece of degree 9:
    c_9 is about 1e-16 of c_0, yet its term over the piece, c_9 60^9, is of the order of the
    others. The velocity's minimum (-0.2046 at 48.42 s, by 200 001 samples) is found, and a
    plan with min_velocity -0.1 is refused for it.
    """
    times = np.linspace(0.0, 60.0, 10)
    positions = np.sin(1.3 * np.arange(10))
    request = {'method': 'polynomial', 'joint_names': ['j1'],
               'waypoints': [{'positions': [p], 'time': t} for p, t in zip(positions, times)]}
    trajectory = plan(request)
    lows, low_times, _, _ = extrema(trajectory, 'velocity')
    samples = np.linspace(0.0, 60.0, 200001)
    sampled = trajectory.sample(samples).velocities[:, 0]
    assert lows[0] == pytest.approx(sampled.min(), abs=1e-6)
    assert lows[0] == pytest.approx(-0.2046, abs=1e-4)
    assert low_times[0] == pytest.approx(48.42, abs=0.01)
    request['limits'] = {'max_velocity': [0.3], 'min_velocity': [-0.1],
                         'max_acceleration': [1.0]}
    with pytest.raises(LimitViolationError, match=r"velocity of joint 'j1' reaches -0\.2046"):
        plan(request)


def test_a_nearly_quartic_quintic_has_its_velocity_peak_found():
    """
    Check a cubic acceleration whose cubic term is tiny: the closed form would lose a root.

    A quintic through the states of the quartic with acceleration -30 (t - 0.2)(t - 0.8),
    its end position raised by 1e-9 (so c_5 is about 1e-7 of the others): the velocity peaks
    at 1.64 at t = 0.8, which a plan with max_velocity 1.3 must be refused for.
    """
    acceleration = -30.0 * np.polynomial.polynomial.polymul([-0.2, 1.0], [-0.8, 1.0])
    velocity = np.concatenate([[1.0], acceleration / np.arange(1, 4)])
    position = np.concatenate([[0.0], velocity / np.arange(1, 5)])
    at = np.polynomial.polynomial.polyval
    request = {'method': 'quintic', 'joint_names': ['j'], 'options': {'via_velocity': 'given'},
               'waypoints': [{'positions': [0.0], 'velocities': [1.0],
                              'accelerations': [acceleration[0]], 'time': 0.0},
                             {'positions': [at(1.0, position) + 1e-9],
                              'velocities': [at(1.0, velocity)],
                              'accelerations': [at(1.0, acceleration)], 'time': 1.0}]}
    trajectory = plan(request)
    _, _, highs, high_times = extrema(trajectory, 'velocity')
    assert highs[0] == pytest.approx(1.64, abs=1e-6)
    assert high_times[0] == pytest.approx(0.8, abs=1e-6)
    request['limits'] = {'max_velocity': [1.3], 'max_acceleration': [100.0]}
    with pytest.raises(LimitViolationError, match=r"velocity of joint 'j' reaches 1\.64 at "
                                                  r't = 0\.8 s'):
        plan(request)
