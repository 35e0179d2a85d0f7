"""
The ruckig method's fast paths pinned to their plain references: same numbers, same verdicts.

The phase table, the merge of switch times and the phase lookup of the conversion against
the per-DoF rules; the cubic limit screen and the per-joint hold test against the exact
check (the screen passes only plans the exact check passes, and check_limits reports the
same violation with and without it, to 1e-12), on random ruckig plans and on hand-built
trajectories that break a limit between their knots; the reused ruckig problem against a
fresh one.
"""

import threading

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
from planning_helpers import random_ruckig, ruckig_reference_conversion
import pytest
from traj_node.core import limits as limits_module
from traj_node.core import ruckig_convert as rc
from traj_node.core import ruckig_method
from traj_node.core.errors import LimitViolationError
from traj_node.core.limits import (
    BREAK_TOLERANCE,
    check_limits,
    checked_segments,
    exact_violations,
    violations,
    within_limits_cubic,
)
from traj_node.core.planner import plan
from traj_node.core.request import Limits, PlanRequest
from traj_node.core.trajectory import Trajectory

TOLERANCE = 1e-12
SYNCHRONIZATIONS = ('time', 'phase', 'none')


def assert_close(actual, expected):
    scale = 1.0 + np.max(np.abs(expected), initial=0.0)
    assert_allclose(actual, expected, rtol=TOLERANCE, atol=TOLERANCE * scale)


def outcome(trajectory, limits):
    """Return what check_limits reports: None, or the violation's message and fields."""
    try:
        check_limits(trajectory, limits)
    except LimitViolationError as error:
        return str(error), error.quantity, error.joint, error.time, error.value, error.limit
    return None


def general_outcome(trajectory, limits, monkeypatch):
    """:func:`outcome` by the general check alone (the cubic screen decides nothing)."""
    with monkeypatch.context() as patch:
        patch.setattr(limits_module, 'within_limits_cubic', lambda *args, **kwargs: None)
        fresh = Trajectory(trajectory.breaks, trajectory.coefficients, trajectory.joint_names,
                           limits_hold_from=trajectory.limits_hold_from)
        return outcome(fresh, limits)


def assert_same_outcome(fast, general):
    if general is None:
        assert fast is None
        return
    assert fast is not None
    assert fast[:3] == general[:3]                      # message, quantity, joint
    assert_allclose(fast[3:], general[3:], rtol=TOLERANCE, atol=TOLERANCE)


# -- the conversion ---------------------------------------------------------------------------
@pytest.mark.parametrize('seed', range(20))
def test_phase_table_without_brakes_is_the_ten_phase_table_less_its_brake_phases(seed):
    rng = np.random.default_rng(seed)
    joints = int(rng.integers(1, 8))
    result = random_ruckig(rng, joints, synchronization=SYNCHRONIZATIONS[seed % 3])
    profiles = result.profiles[0]
    assert all(profile.brake.duration <= 0 for profile in profiles)
    table, brakes = rc._phase_table(profiles)
    general, general_brakes = rc._braking_phase_table(profiles)
    assert brakes is None and not general_brakes.any()
    assert table.shape == (rc.TABLE_ROWS, joints, rc.PROFILE_PHASES)
    # Bit for bit: the running sums of the durations are the general table's starts.
    assert_array_equal(table, general[:, :, 2:])
    assert (general[0, :, :2] == -np.inf).all()
    # The rows read from ruckig, and those derived from them.
    for profile, rows in zip(profiles, table.transpose(1, 0, 2)):
        assert_array_equal(rows[0], np.concatenate([[0.0], np.cumsum(profile.t)]))
        assert_array_equal(rows[1:4], [profile.p, profile.v, profile.a])
        assert_array_equal(rows[4], profile.j + [0.0])
        assert_array_equal(rows[6:], [rows[3] / 2, rows[4] / 2, rows[4] / 6])
    assert not table[5].any()                # the screen's row, filled by the screen


@pytest.mark.parametrize('start_time', [0.0, 12.5, 3.6e4])
def test_merge_of_switches_with_repeats_equals_the_sequential_rule(start_time):
    rng = np.random.default_rng(8)
    tolerance = rc.MERGE_TOLERANCE_S
    for _ in range(400):
        # Exact repeats (zero-duration phases, joints ending together), near ones, and
        # chains of near ones longer than the tolerance (the sequential fallback).
        gaps = rng.choice([0.0, 0.3 * tolerance, 0.7 * tolerance, 2 * tolerance, 1e-3, 0.2],
                          rng.integers(1, 16))
        switches = np.concatenate([[0.0], np.cumsum(gaps)])
        fast = rc._distinct_switches(switches, start_time)
        slow = rc._distinct_switches_sequential(switches, start_time)
        for a, b in zip(fast, slow):
            assert_array_equal(a, b)


@pytest.mark.parametrize('seed', range(60))
def test_conversion_equals_the_per_dof_rules(seed):
    rng = np.random.default_rng(100 + seed)
    joints = int(rng.integers(1, 8))
    result = random_ruckig(rng, joints, outside=seed % 4 == 0,
                           synchronization=SYNCHRONIZATIONS[seed % 3])
    start_time = (0.0, 0.0, 12.5, 3.6e4)[seed % 4]
    names = [f'j{i}' for i in range(joints)]
    fast = rc.to_trajectory(result, names, start_time=start_time)
    breaks, coefficients, hold = ruckig_reference_conversion(result, start_time)
    assert_array_equal(fast.breaks, breaks)
    assert_array_equal(fast.limits_hold_from, hold)
    assert_array_equal(fast.waypoint_times, [breaks[0], breaks[-1]])
    assert fast.coefficients.flags.c_contiguous
    for i in range(4):
        assert_close(fast.coefficients[..., i], coefficients[..., i])


# -- the cubic screen against the exact check --------------------------------------------------
def peaks(trajectory, mask=None):
    """Per quantity, each joint's largest |value| (1e-3 at least)."""
    found = {}
    for quantity in ('velocity', 'acceleration', 'jerk'):
        lows, _, highs, _ = limits_module.extrema(trajectory, quantity, mask)
        found[quantity] = np.maximum(
            np.nan_to_num(np.maximum(np.abs(lows), np.abs(highs))), 1e-3)
    return found


FACTORS = (0.5, 1 - 1e-8, 1 - 1e-11, 1 + 1e-10, 1 + 2e-9, 2.0)


def limits_around_peaks(rng, names, found):
    """
    Yield ``(factor, asymmetric, limits)``: limits around a plan's own peaks ``found``.

    Each factor of FACTORS (some pass, some fail by a hair), symmetric and with lower bounds
    of their own.
    """
    for factor in FACTORS:
        for asymmetric in (False, True):
            low = rng.uniform(1.0, 1.5, len(names)) if asymmetric else 1.0
            yield factor, asymmetric, Limits.create(
                names, max_velocity=found['velocity'] * factor,
                max_acceleration=found['acceleration'] * factor,
                max_jerk=found['jerk'] * factor,
                min_velocity=-found['velocity'] * factor * low if asymmetric else None,
                min_acceleration=(-found['acceleration'] * factor * low if asymmetric
                                  else None))


@pytest.mark.parametrize('seed', range(40))
def test_on_random_ruckig_plans_the_fast_check_reports_what_the_general_one_does(
        seed, monkeypatch):
    rng = np.random.default_rng(200 + seed)
    joints = int(rng.integers(1, 8))
    result = random_ruckig(rng, joints, outside=seed % 5 == 0,
                           synchronization=SYNCHRONIZATIONS[seed % 3])
    names = [f'j{i}' for i in range(joints)]
    trajectory = rc.to_trajectory(result, names, start_time=(0.0, 7.25)[seed % 2])
    mask = checked_segments(trajectory)
    found = peaks(trajectory, mask)
    for factor, asymmetric, limits in limits_around_peaks(rng, names, found):
        screened = within_limits_cubic(trajectory, limits, mask)
        if screened:
            assert exact_violations(trajectory, limits) == []
        if factor < 1 - 1e-9 and not asymmetric:
            assert not screened              # every joint's peaks break their limits
        if factor == 2.0:
            assert screened                  # comfortably inside: the screen decides
        trajectory._cache.clear()
        assert_same_outcome(outcome(trajectory, limits),
                            general_outcome(trajectory, limits, monkeypatch))


@pytest.mark.parametrize('seed', range(30))
def test_the_screen_run_by_the_conversion_gives_the_verdict_of_the_general_check(
        seed, monkeypatch):
    rng = np.random.default_rng(700 + seed)
    joints = int(rng.integers(1, 8))
    outside = seed % 5 == 0
    result = random_ruckig(rng, joints, outside=outside,
                           synchronization=SYNCHRONIZATIONS[seed % 3])
    names = [f'j{i}' for i in range(joints)]
    # Far along the clock too, where the pieces' widths round by an ulp of the time.
    start_time = (0.0, 7.25, 1e7, 1e8)[seed % 4]
    plain = rc.to_trajectory(result, names, start_time=start_time)
    braking = any(profile.brake.duration > 0 for profile in result.profiles[0])
    found = peaks(plain, checked_segments(plain))
    for factor, _, limits in limits_around_peaks(rng, names, found):
        screened = rc.to_trajectory(result, names, start_time=start_time, limits=limits)
        assert_array_equal(screened.coefficients, plain.coefficients)
        assert_array_equal(screened.breaks, plain.breaks)
        recorded = 'violations' in screened._cache
        # Recorded exactly when the screen of check_limits passes the finished plan (never
        # for a plan that brakes: its joints are checked from their own hold times), on
        # these limits away from the tolerance's edge; far along the clock, where a
        # piece's width rounds by an ulp of the time, never: the exact check judges it.
        near = abs(start_time) <= 1e3
        assert recorded == (near and not braking and bool(within_limits_cubic(plain, limits)))
        if recorded:
            assert exact_violations(plain, limits) == []
        if factor == 2.0 and not braking and near:
            assert recorded
        assert_same_outcome(outcome(screened, limits),
                            general_outcome(plain, limits, monkeypatch))


# -- the phase screen against the exact check, on random moving states ------------------------
def random_moving_problem(rng, joints):
    """
    Return ``(bounds, start, target, settings)`` of a random ruckig problem from a moving state.

    Limits (sometimes asymmetric, over several orders of magnitude) and a start inside them,
    on their boundary (the velocity or acceleration at a limit, or the velocity ruckig
    reaches when the acceleration is ramped away at a limit), or beyond them (ruckig
    brakes first).
    """
    scale = 10.0 ** rng.uniform(-2, 2)
    vmax = rng.uniform(0.5, 2, joints) * scale
    amax = rng.uniform(1, 6, joints) * scale * 10.0 ** rng.uniform(-1, 1)
    jmax = rng.uniform(5, 50, joints) * amax * 10.0 ** rng.uniform(-1, 1)
    asymmetric = rng.random() < 0.3
    vmin = -vmax * 10.0 ** rng.uniform(-1, 1, joints) if asymmetric else -vmax
    amin = -amax * 10.0 ** rng.uniform(-1, 1, joints) if asymmetric else -amax
    kind = rng.choice(['inside', 'boundary', 'outside'], p=[0.5, 0.35, 0.15])
    a0 = rng.uniform(amin, amax) * (0.5 if kind == 'inside' else 1.0)
    v0 = rng.uniform(vmin, vmax) * 0.5
    if kind == 'boundary':
        side = rng.choice([-1.0, 1.0], joints)
        edge = rng.choice(['velocity', 'acceleration', 'ramp'], joints)
        near = 1.0 + rng.choice([0.0, -1e-12, 1e-12, -1e-10], joints)
        a0 = np.where(edge == 'acceleration', np.where(side > 0, amax, amin) * near, a0)
        a0 = np.where(edge == 'velocity', 0.0, a0)
        v_edge = np.where(side > 0, vmax, vmin) * near
        ramp = a0 * np.abs(a0) / (2 * jmax)
        v0 = np.where(edge == 'velocity', v_edge, v0)
        v0 = np.where(edge == 'ramp', v_edge - ramp, v0)
    elif kind == 'outside':
        v0 = rng.uniform(vmin, vmax) * 1.6
        a0 = rng.uniform(amin, amax) * 1.6
    start = (rng.uniform(-2, 2, joints) * scale, v0, a0)
    target_v = (rng.uniform(vmin, vmax) * 0.3 if rng.random() < 0.4 else np.zeros(joints))
    target = (rng.uniform(-2, 2, joints) * scale, target_v, np.zeros(joints))
    settings = {'synchronization': str(rng.choice(SYNCHRONIZATIONS))}
    if rng.random() < 0.15:
        settings['minimum_duration'] = float(rng.uniform(0, 3))
    return (vmax, vmin, amax, amin, jmax), start, target, settings, asymmetric


def test_the_phase_screen_passes_only_plans_the_exact_check_passes(monkeypatch):
    """
    Check the conversion's phase screen against the exact check, on 3000 random plans.

    Random moving states inside, on and beyond the limits (asymmetric by up to 10x), every
    synchronisation, a third of the plans far along the clock (to 2e4 s); each plan judged
    under its own limits (ruckig plans at them) and, for a share, under limits at its own
    peaks and just around them (the tolerance's edge). A plan the screen records has no
    violation (the exact extrema) and passes the cubic screen of check_limits on the
    finished plan; and under its own limits, from 0, the screen decides nearly every plan the
    cubic screen passes (not all: its bounds are narrowed by the drift of pieces beyond their
    phases, which the cubic screen judges exactly).
    """
    rng = np.random.default_rng(2024)
    recorded_count = passed_count = 0
    edges = (1.0, 1 - 1e-13, 1 + 1e-13, 1 / (1 + 1e-9), 1 / (1 + 1e-9 - 2e-12), 1 + 1e-9)
    for k in range(3000):
        joints = int(rng.integers(1, 8))
        names = [f'j{i}' for i in range(joints)]
        bounds, start, target, settings, asymmetric = random_moving_problem(rng, joints)
        problem = rc.RuckigProblem(names, bounds, **settings)
        try:
            result = problem.calculate(start, target)
        except (rc.InfeasibleError, rc.InvalidInputError):
            continue
        vmax, vmin, amax, amin, jmax = bounds
        own = Limits.create(names, max_velocity=vmax, max_acceleration=amax, max_jerk=jmax,
                            min_velocity=vmin if asymmetric else None,
                            min_acceleration=amin if asymmetric else None)
        judged = [(own, problem.screen())]
        if k % 4 == 0:
            plain = rc.to_trajectory(result, names)
            found = peaks(plain, checked_segments(plain))
            for factor in edges:
                judged.append((Limits.create(
                    names, max_velocity=found['velocity'] * factor,
                    max_acceleration=found['acceleration'] * factor,
                    max_jerk=found['jerk'] * factor), None))
        # A third of the plans far along the clock (to 2e4 s: beyond 16384 s none is screened).
        start_time = float(rng.uniform(0, 2e4)) if k % 3 == 1 else 0.0
        for limits, layout in judged:
            screened = rc.to_trajectory(result, names, limits=limits, screen=layout,
                                        start_time=start_time)
            recorded = 'violations' in screened._cache
            fresh = Trajectory(screened.breaks, screened.coefficients, names,
                               limits_hold_from=screened.limits_hold_from)
            cubic = bool(within_limits_cubic(fresh, limits, checked_segments(fresh)))
            if recorded:
                assert exact_violations(fresh, limits) == [], k
                assert cubic, k
                assert_same_outcome(outcome(screened, limits),
                                    general_outcome(fresh, limits, monkeypatch))
            braking = any(profile.brake.duration > 0 for profile in result.profiles[0])
            if limits is own and not braking and not start_time:
                recorded_count += recorded
                passed_count += cubic
    assert passed_count > 1000
    assert recorded_count >= 0.99 * passed_count, (recorded_count, passed_count)


def test_limits_pickle_without_the_bounds_their_checks_derived():
    import pickle

    names = ['a', 'b']
    limits = Limits.create(names, max_velocity=2.0, max_acceleration=[3.0, 4.0],
                           max_jerk=30.0)
    trajectory = vertex_trajectory()
    for pieces in range(1, 3):
        within_limits_cubic(Trajectory(trajectory.breaks[:pieces + 1],
                                       trajectory.coefficients[:pieces], names), limits)
    assert limits.derived()
    copy = pickle.loads(pickle.dumps(limits))
    assert copy.derived() == {}
    assert copy.checked_for_joints(2)
    for name in ('max_velocity', 'max_acceleration', 'max_jerk'):
        assert_array_equal(getattr(copy, name), getattr(limits, name))
    assert len(pickle.dumps(limits)) == len(pickle.dumps(Limits.create(
        names, max_velocity=2.0, max_acceleration=[3.0, 4.0], max_jerk=30.0)))


def test_a_limits_object_keeps_a_bounded_number_of_screen_layouts(monkeypatch):
    rng = np.random.default_rng(5)
    names = ['a', 'b', 'c']
    limits = Limits.create(names, max_velocity=3.0, max_acceleration=1e3, max_jerk=1e5)
    kept = limits_module.RECIPROCALS_KEPT_PIECES
    for pieces in list(range(1, 2 * limits_module.RECIPROCALS_KEPT + 2)) + [kept, kept + 1,
                                                                            3 * kept]:
        breaks = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 0.2, pieces))])
        coefficients = rng.normal(0, 0.2, (pieces, 3, 4))
        breaking = pieces % 2 == 1
        if breaking:
            # One joint's velocity, 0 at the knots of one piece, peaks at 4 between them.
            k = int(rng.integers(pieces))
            middle = (breaks[k + 1] - breaks[k]) / 2
            curvature = 4.0 / middle ** 2
            coefficients[k, 1] = [0.0, 0.0, curvature * middle, -curvature / 3.0]
        trajectory = Trajectory(breaks, coefficients, names)
        found = exact_violations(trajectory, limits)
        assert (found != []) == breaking
        assert within_limits_cubic(trajectory, limits) is (None if breaking else True)
        assert len(limits.derived()['screen_reciprocals'][1]) <= limits_module.RECIPROCALS_KEPT
    # Laid out for a few dozen piece counts, never for the longest plans.
    assert all(count <= kept for count in limits.derived()['screen_reciprocals'][1])


@pytest.mark.parametrize('seed', range(30))
def test_ruckig_plans_pass_the_fast_check_exactly_when_the_exact_check_passes(seed):
    rng = np.random.default_rng(300 + seed)
    problem_limits = {'max_velocity': rng.uniform(1, 2, 7),
                      'max_acceleration': rng.uniform(2, 6, 7),
                      'max_jerk': rng.uniform(10, 40, 7)}
    a0 = rng.uniform(-0.8, 0.8, 7) * problem_limits['max_acceleration']
    v0 = rng.uniform(-0.9, 0.9, 7) * (problem_limits['max_velocity']
                                      - a0 ** 2 / (2 * problem_limits['max_jerk']))
    names = [f'j{i}' for i in range(7)]
    request = PlanRequest.create(
        'ruckig', names, [{'positions': rng.uniform(-2, 2, 7), 'velocities': v0,
                           'accelerations': a0}, {'positions': rng.uniform(-2, 2, 7)}],
        problem_limits, {'synchronization': SYNCHRONIZATIONS[seed % 3]})
    trajectory = plan(request)                  # the method's own limits: passed
    assert violations(trajectory, request.limits) == []
    assert exact_violations(trajectory, request.limits) == []


def vertex_trajectory():
    """
    Two joints, two pieces; joint a's velocity peaks between the knots of its first piece.

    a: q = t + t^2 - t^3 / 3 on [0, 2]: v = 1 + 2t - t^2 (1 at both knots 0 and 2, the
    peak 2 at t = 1), acceleration 2 - 2t, jerk -2; then at rest. b: q = t / 2 throughout.
    """
    coefficients = np.array([
        [[0.0, 1.0, 1.0, -1.0 / 3.0], [0.0, 0.5, 0.0, 0.0]],
        [[2.0 / 3.0 + 2.0, 0.0, 0.0, 0.0], [1.0, 0.5, 0.0, 0.0]],
    ])
    return Trajectory([0.0, 2.0, 3.0], coefficients, ['a', 'b'])


def test_a_velocity_peak_between_knots_is_caught_at_its_time_and_value(monkeypatch):
    trajectory = vertex_trajectory()
    # At the knots every quantity is within these limits; only the interior peak is not.
    limits = Limits.create(['a', 'b'], max_velocity=1.5, max_acceleration=2.5, max_jerk=3.0)
    samples = trajectory.sample(trajectory.breaks)
    assert np.abs(samples.velocities).max() <= 1.0
    assert within_limits_cubic(trajectory, limits) is None
    found = outcome(trajectory, limits)
    assert found[1:3] == ('velocity', 'a')
    assert_allclose(found[3:], [1.0, 2.0, 1.5], rtol=0, atol=TOLERANCE)   # t, value, limit
    assert_same_outcome(found, general_outcome(trajectory, limits, monkeypatch))
    # Just above the peak it passes, by the screen alone.
    loose = Limits.create(['a', 'b'], max_velocity=2.0 * (1 + 1e-6), max_acceleration=2.5,
                          max_jerk=3.0)
    assert within_limits_cubic(trajectory, loose) is True
    assert outcome(trajectory, loose) is None
    # A floor of its own: the negated plan breaks min_velocity at the same time.
    negated = Trajectory(trajectory.breaks, -trajectory.coefficients, trajectory.joint_names)
    floor = Limits.create(['a', 'b'], max_velocity=3.0, min_velocity=-1.5,
                          max_acceleration=2.5, max_jerk=3.0)
    assert within_limits_cubic(negated, floor) is None
    found = outcome(negated, floor)
    assert found[1:3] == ('velocity', 'a')
    assert_allclose(found[3:], [1.0, -2.0, -1.5], rtol=0, atol=TOLERANCE)
    assert_same_outcome(found, general_outcome(negated, floor, monkeypatch))


def test_a_peak_inside_a_held_segment_is_skipped_and_after_it_caught(monkeypatch):
    trajectory = vertex_trajectory()
    limits = Limits.create(['a', 'b'], max_velocity=1.5, max_acceleration=2.5, max_jerk=3.0)
    trajectory.limits_hold_from = [2.0, 0.0]       # joint a's first piece is its brake
    mask = checked_segments(trajectory)
    assert within_limits_cubic(trajectory, limits, mask) is True
    assert outcome(trajectory, limits) is None
    trajectory.limits_hold_from = [1.0, 0.0]       # a hold inside the piece keeps it checked
    mask = checked_segments(trajectory)
    assert within_limits_cubic(trajectory, limits, mask) is None
    found = outcome(trajectory, limits)
    assert found[1:3] == ('velocity', 'a')
    assert_same_outcome(found, general_outcome(trajectory, limits, monkeypatch))


@pytest.mark.parametrize('seed', range(30))
def test_hand_built_violations_between_knots_are_caught(seed, monkeypatch):
    rng = np.random.default_rng(400 + seed)
    segments, joints = int(rng.integers(1, 12)), int(rng.integers(1, 5))
    names = [f'j{i}' for i in range(joints)]
    widths = rng.uniform(0.2, 1.5, segments)
    breaks = np.concatenate([[rng.uniform(-2, 2)], widths]).cumsum()
    # Per piece a velocity parabola with its vertex strictly inside: v = peak - k (tau - m)^2.
    middle = widths[:, None] * rng.uniform(0.2, 0.8, (segments, joints))
    peak = rng.uniform(-2, 2, (segments, joints))
    curvature = rng.uniform(0.5, 3, (segments, joints)) * np.sign(peak)
    coefficients = np.zeros((segments, joints, 4))
    coefficients[..., 0] = rng.normal(0, 1, (segments, joints))
    coefficients[..., 1] = peak - curvature * middle ** 2
    coefficients[..., 2] = curvature * middle
    coefficients[..., 3] = -curvature / 3
    trajectory = Trajectory(breaks, coefficients, names)
    knots = np.maximum(np.abs(coefficients[..., 1]),
                       np.abs(peak - curvature * (widths[:, None] - middle) ** 2))
    # At least the largest knot velocity, below the largest peak for some joints: their
    # interiors break it, the knots never do.
    limit = np.maximum(knots.max(axis=0),
                       rng.uniform(0.6, 0.95, joints) * np.abs(peak).max(axis=0))
    limits = Limits.create(names, max_velocity=limit, max_acceleration=1e3, max_jerk=1e3)
    ratio = np.abs(peak) / limit
    breaking = (ratio > 1 + 1e-9).any()
    assert within_limits_cubic(trajectory, limits) is (None if breaking else True)
    found = outcome(trajectory, limits)
    assert (found is not None) == breaking
    assert_same_outcome(found, general_outcome(trajectory, limits, monkeypatch))
    if breaking:
        k, j = np.unravel_index(np.argmax(ratio), peak.shape)
        assert found[1:3] == ('velocity', names[j])
        assert_allclose(found[3:5], [breaks[k] + middle[k, j], peak[k, j]], rtol=0,
                        atol=1e-9)


@pytest.mark.parametrize('degree', [1, 2])
def test_lower_degrees_are_screened_as_cubics_with_zero_terms(degree, monkeypatch):
    rng = np.random.default_rng(degree)
    coefficients = rng.normal(0, 1, (6, 3, degree + 1))
    trajectory = Trajectory(np.arange(7.0) * 0.5, coefficients, ['a', 'b', 'c'])
    for scale in (0.5, 3.0):
        limits = Limits.create(['a', 'b', 'c'], max_velocity=scale, max_acceleration=scale,
                               max_jerk=scale)
        screened = within_limits_cubic(trajectory, limits)
        if screened:
            assert exact_violations(trajectory, limits) == []
        trajectory._cache.clear()
        assert_same_outcome(outcome(trajectory, limits),
                            general_outcome(trajectory, limits, monkeypatch))


def test_unlimited_quantities_and_non_finite_values_are_handled():
    trajectory = vertex_trajectory()
    assert within_limits_cubic(trajectory, Limits.create(['a', 'b'], max_velocity=3.0)) is True
    assert within_limits_cubic(trajectory, Limits.create(['a', 'b'], max_jerk=1.0)) is None
    huge = Trajectory(trajectory.breaks, trajectory.coefficients * 1e300, ['a', 'b'])
    with np.errstate(over='ignore', invalid='ignore'):  # the squares overflow to inf
        assert within_limits_cubic(huge, Limits.create(['a', 'b'], max_velocity=1.0)) is None


def test_hold_test_equals_the_elementwise_rule():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        first = float(rng.choice([0.0, -5.0, 1e-3, 3.6e4, -3.6e4, 1e9]))
        scale = max(1.0, abs(first))
        breaks = first + scale * np.concatenate([[0.0], np.cumsum(rng.uniform(1e-13, 1, 3))])
        hold = breaks[0] + rng.choice([-1.0, 0.0, 1.0], 4) * rng.choice(
            [0.0, 1e-13, 1e-12, 1e-11, 0.3], 4) * scale
        near = breaks[1] - rng.choice([0.0, 1e-15, 1e-12, 2e-12], 4) * scale
        hold = np.where(rng.random(4) < 0.3, near, hold)
        trajectory = Trajectory(breaks, np.zeros((3, 4, 1)), ['a', 'b', 'c', 'd'],
                                limits_hold_from=hold)
        slack = BREAK_TOLERANCE * np.maximum(1.0, np.abs(hold))
        elementwise = float(np.max(hold + slack)) < float(breaks[1])
        assert limits_module._all_held_before_first_break(trajectory) == elementwise
        assert (checked_segments(trajectory).all() or not elementwise)


# -- the reused ruckig problem --------------------------------------------------------------------
def moving_request(rng, names, problem_limits, options=None, times=None):
    n = len(names)
    a0 = rng.uniform(-0.5, 0.5, n) * problem_limits['max_acceleration']
    v0 = rng.uniform(-0.5, 0.5, n) * (problem_limits['max_velocity']
                                      - a0 ** 2 / (2 * problem_limits['max_jerk']))
    start = {'positions': rng.uniform(-1, 1, n), 'velocities': v0, 'accelerations': a0}
    goal = {'positions': rng.uniform(-1, 1, n)}
    if times is not None:
        start['time'], goal['time'] = times
    return PlanRequest.create('ruckig', names, [start, goal], problem_limits, options or {})


def fresh_plan(request, monkeypatch):
    """Plan ``request`` with a new RuckigProblem (nothing reused)."""
    with monkeypatch.context() as patch:
        patch.setattr(ruckig_method, '_PROBLEMS', threading.local())
        return plan(request)


def assert_same_plan(a, b):
    assert_array_equal(a.breaks, b.breaks)
    assert_array_equal(a.coefficients, b.coefficients)
    assert_array_equal(a.limits_hold_from, b.limits_hold_from)


def test_a_reused_problem_plans_what_a_fresh_one_plans(monkeypatch):
    rng = np.random.default_rng(11)
    requests = []
    for n in (7, 7, 3):
        names = [f'j{i}' for i in range(n)]
        problem_limits = {'max_velocity': rng.uniform(1, 2, n),
                          'max_acceleration': rng.uniform(2, 6, n),
                          'max_jerk': rng.uniform(10, 40, n)}
        requests += [moving_request(rng, names, problem_limits),
                     moving_request(rng, names, problem_limits,
                                    {'synchronization': 'phase'}),
                     moving_request(rng, names, problem_limits, times=(0.0, 5.0)),
                     moving_request(rng, names, problem_limits, {'control_period': 0.01})]
    renamed = requests[0]
    requests.append(PlanRequest.create('ruckig', [f'k{i}' for i in range(7)],
                                       [{'positions': w.positions, 'velocities': w.velocities,
                                         'accelerations': w.accelerations}
                                        for w in renamed.waypoints], renamed.limits))
    for _ in range(2):
        for request in requests:
            reused = plan(request)
            assert reused.joint_names == request.joint_names
            assert_same_plan(reused, fresh_plan(request, monkeypatch))


def test_limit_values_cannot_change_in_place_and_new_limits_are_planned_with(monkeypatch):
    # The checks derive their bounds once per Limits (Limits.derived): its arrays are its own
    # and read-only, so that what they derived stays true. New values are a new Limits.
    import dataclasses

    rng = np.random.default_rng(12)
    names = [f'j{i}' for i in range(4)]
    velocity = np.full(4, 2.0)
    request = moving_request(rng, names, {'max_velocity': velocity,
                                          'max_acceleration': np.full(4, 4.0),
                                          'max_jerk': np.full(4, 30.0)})
    before = plan(request)
    with pytest.raises(ValueError, match='read-only'):
        request.limits.max_velocity[:] = 1.0
    velocity[:] = 1.0                      # the caller's array is not the Limits' own
    assert_array_equal(request.limits.max_velocity, 2.0)
    assert_same_plan(plan(request), before)
    slower = dataclasses.replace(request, limits=Limits.create(
        names, max_velocity=1.0, max_acceleration=4.0, max_jerk=30.0))
    after = plan(slower)
    assert after.duration > before.duration
    assert_same_plan(after, fresh_plan(slower, monkeypatch))


def test_threads_plan_with_problems_of_their_own():
    rng = np.random.default_rng(13)
    names = [f'j{i}' for i in range(7)]
    problem_limits = {'max_velocity': rng.uniform(1, 2, 7),
                      'max_acceleration': rng.uniform(2, 6, 7),
                      'max_jerk': rng.uniform(10, 40, 7)}
    requests = [moving_request(rng, names, problem_limits) for _ in range(4)]
    expected = [plan(request) for request in requests]
    failures = []

    def work(offset):
        try:
            for i in range(200):
                k = (i + offset) % len(requests)
                assert_same_plan(plan(requests[k]), expected[k])
        except Exception as error:  # reported below, from the main thread
            failures.append(error)

    threads = [threading.Thread(target=work, args=(offset,)) for offset in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert failures == []


def test_a_plan_far_along_the_clock_is_left_to_the_exact_check(monkeypatch):
    # ruckig plans at their own limits, started at 1e7 and 1e8 s: the pieces' widths there
    # round by an ulp of the time, which can take an acceleration 1e-8 beyond its limit. The
    # conversion does not screen such plans; check_limits judges the pieces the plan has.
    from traj_node.core.ruckig_method import plan_ruckig

    rng = np.random.default_rng(1)
    names = ['a', 'b', 'c']
    for k in range(80):
        start_time = (1e7, 1e8)[k % 2]
        vmax, amax = rng.uniform(0.5, 3, 3), rng.uniform(0.5, 5, 3)
        limits = Limits.create(names, max_velocity=vmax, max_acceleration=amax,
                               max_jerk=rng.uniform(1, 50, 3))
        request = PlanRequest.create('ruckig', names, [
            {'positions': rng.uniform(-1, 1, 3), 'velocities': rng.uniform(-0.9, 0.9, 3) * vmax,
             'time': start_time},
            {'positions': rng.uniform(-1, 1, 3), 'time': start_time + 1e-3}], limits)
        trajectory = plan_ruckig(request)
        assert 'violations' not in trajectory._cache
        assert_same_outcome(outcome(trajectory, limits),
                            general_outcome(trajectory, limits, monkeypatch))


def test_a_bound_the_screen_narrows_past_zero_passes_nothing_and_numpy_does_not_warn():
    # max_velocity 5e-13 against max_acceleration 10: over the 1e-13 s by which pieces may run
    # beyond their phases the velocity can move by 1e-12, more than the limit. The screen's
    # bound is narrowed past 0 (an infinite reciprocal, whose product with a zero velocity is
    # NaN): nothing passes it, the exact check judges the plan, and no RuntimeWarning is
    # printed on the way.
    import warnings

    request = PlanRequest.create('ruckig', ['j'], [{'positions': [0.0]}, {'positions': [1e-13]}],
                                 {'max_velocity': [5e-13], 'max_acceleration': [10.0],
                                  'max_jerk': [100.0]})
    screen = rc._screen_of(request.limits)
    assert screen.passes(np.zeros((4, 1, rc.PROFILE_PHASES)), 1e-13) is None
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        trajectory = plan(request)
    assert exact_violations(trajectory, request.limits) == []
    assert trajectory.duration > 0.2  # 1e-13 rad at 5e-13 rad/s at most
    assert trajectory(trajectory.end_time) == pytest.approx([1e-13], abs=1e-16)


def test_a_piece_pulled_back_by_the_sequential_merge_is_left_to_the_exact_check():
    """
    Check the screen's extension where the sequential merge gives a piece a later phase.

    Three joints' switches at b, b + 5e-14 (merged with it) and b + 1.04e-12, where joint c
    starts ramping its acceleration down from the limit: the last is a new break (more than
    1e-12 after b) but within the tolerance of the run's last switch, so the piece from b
    follows c's ramp 1.04e-12 s before it starts and reaches 1 + 9.4e-9 times
    max_acceleration there (jerk 9000). The run itself is 5e-14 wide; the screen must judge
    the plan by the pull-back instead (and leave it to the exact check, which refuses it).
    """
    from types import SimpleNamespace

    def profile(durations, jerks):
        p, v, a = [0.0], [0.0], [0.0]
        for t, j in zip(durations, jerks):   # ruckig's integration of each phase
            p.append(p[-1] + t * (v[-1] + t * (a[-1] / 2 + t * j / 6)))
            v.append(v[-1] + t * (a[-1] + t * j / 2))
            a.append(a[-1] + t * j)
        return SimpleNamespace(t=list(durations), j=list(jerks), p=p, v=v, a=a,
                               brake=SimpleNamespace(duration=0.0))

    amax, jmax, end = 1.0, 9000.0, 2.0
    ramp = amax / jmax
    ramping = [1.0 - ramp, ramp, ramp, end - 1.0 - ramp, 0.0, 0.0, 0.0]
    c = profile(ramping, [0.0, jmax, -jmax, 0.0, 0.0, 0.0, 0.0])
    b = 1.0 - 1.04e-12           # 1.04e-12 before c's ramp down starts
    a_ = profile([b, end - b, 0, 0, 0, 0, 0], [0.0] * 7)
    b_ = profile([b + 5e-14, end - b - 5e-14, 0, 0, 0, 0, 0], [0.0] * 7)
    names = ['a', 'b', 'c']
    limits = Limits.create(names, max_velocity=1.0, max_acceleration=amax, max_jerk=jmax)
    table, brakes = rc._phase_table([a_, b_, c])
    trajectory = rc.trajectory_from_phases(table, brakes, end, names, limits=limits,
                                           screen=rc._screen_of(limits))
    fresh = Trajectory(trajectory.breaks, trajectory.coefficients, names)
    (worst,) = [ratio for ratio, _, _ in exact_violations(fresh, limits)]
    assert 1 + 5e-9 < worst < 1 + 2e-8
    assert 'violations' not in trajectory._cache    # not recorded as within the limits
    with pytest.raises(LimitViolationError, match="^acceleration of joint 'c' reaches 1 at"):
        check_limits(trajectory, limits)
