"""
Every fast path pinned to its plain reference: the same numbers to 1e-12.

Seeded random inputs; the times include the boundary cases of the sampling contract (exactly
on every break, before the start, after the end, repeated and unsorted times).
"""

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
from planning_helpers import random_ruckig, ruckig_reference_conversion
import pytest
from traj_node.core import InvalidInputError, Trajectory
from traj_node.core.trajectory import (
    GATHER_SEGMENTS,
    LOOP_SEGMENTS,
    LOOP_SEGMENTS_QUADRATIC,
    Sample,
    sample_reference,
)

TOLERANCE = 1e-12


def random_trajectory(rng, segments, joints, degree):
    breaks = np.concatenate([[rng.uniform(-3, 3)],
                             rng.uniform(0.05, 1.5, segments)]).cumsum()
    coefficients = rng.normal(0.0, 1.0, (segments, joints, degree + 1))
    return Trajectory(breaks, coefficients, [f'j{i}' for i in range(joints)])


def boundary_times(rng, trajectory, count):
    """Sorted times: random ones, every break, and some before the start and after the end."""
    start, end = trajectory.start_time, trajectory.end_time
    inside = rng.uniform(start, end, count)
    outside = [start - 1.0, start - 1e-9, end + 1e-9, end + 2.0]
    return np.sort(np.concatenate([inside, trajectory.breaks, outside]))


def assert_close(actual, expected):
    scale = 1.0 + np.max(np.abs(expected), initial=0.0)
    assert_allclose(actual, expected, rtol=TOLERANCE, atol=TOLERANCE * scale)


def assert_same_sample(sample, reference):
    assert_array_equal(sample.t, reference.t)
    for field in ('positions', 'velocities', 'accelerations', 'jerks'):
        actual, expected = getattr(sample, field), getattr(reference, field)
        assert actual.shape == expected.shape, field
        assert_close(actual, expected)


# Segment counts around every layout: one segment, a loop over few, padded blocks for many,
# and gathered coefficients for low degrees over many.
SHAPES = [(1, 1, 3), (1, 7, 5), (2, 3, 0), (3, 7, 1), (LOOP_SEGMENTS, 7, 3),
          (LOOP_SEGMENTS + 1, 7, 5), (GATHER_SEGMENTS, 7, 2), (GATHER_SEGMENTS + 1, 7, 2),
          (GATHER_SEGMENTS + 1, 3, 1), (GATHER_SEGMENTS + 1, 3, 0), (40, 2, 2), (130, 7, 5)]


@pytest.mark.parametrize('segments, joints, degree', SHAPES)
@pytest.mark.parametrize('order', ['sorted', 'unsorted', 'repeated'])
def test_sample_equals_the_horner_reference(segments, joints, degree, order):
    rng = np.random.default_rng(segments * 100 + joints * 10 + degree)
    trajectory = random_trajectory(rng, segments, joints, degree)
    t = boundary_times(rng, trajectory, 500)
    if order == 'unsorted':
        t = rng.permutation(t)
    elif order == 'repeated':
        t = rng.choice(t, 300)
    assert_same_sample(trajectory.sample(t), sample_reference(trajectory, t))


@pytest.mark.parametrize('segments, joints, degree', SHAPES)
def test_values_on_the_breaks_are_the_later_segments_coefficients_exactly(segments, joints,
                                                                          degree):
    rng = np.random.default_rng(7 + segments)
    trajectory = random_trajectory(rng, segments, joints, degree)
    sample = trajectory.sample(rng.permutation(trajectory.breaks[:-1]))
    reference = sample_reference(trajectory, sample.t)
    # At tau = 0 the powers are (1, 0, 0, ...): position c0, velocity c1, acceleration 2 c2.
    for field in ('positions', 'velocities', 'accelerations'):
        assert_array_equal(getattr(sample, field), getattr(reference, field))


def test_skewed_sampling_uses_several_blocks_per_segment_and_stays_exact():
    rng = np.random.default_rng(3)
    trajectory = random_trajectory(rng, 60, 4, 5)
    crowded = rng.uniform(trajectory.breaks[10], trajectory.breaks[11], 2000)
    t = np.concatenate([crowded, trajectory.breaks, [trajectory.end_time + 1.0]])
    for times in (np.sort(t), rng.permutation(t)):
        assert_same_sample(trajectory.sample(times), sample_reference(trajectory, times))


@pytest.mark.parametrize('occupied, degree', [
    (LOOP_SEGMENTS, 5), (LOOP_SEGMENTS + 1, 3), (LOOP_SEGMENTS_QUADRATIC, 2),
    (LOOP_SEGMENTS_QUADRATIC + 1, 2)])
def test_sorted_times_in_few_of_many_segments_stay_exact(occupied, degree):
    # 60 segments, the samples in only some of them (the first and last included, where the
    # times before the start and after the end clamp): a product per occupied segment up to
    # the loop's limit for the degree, padded blocks beyond.
    rng = np.random.default_rng(occupied)
    trajectory = random_trajectory(rng, 60, 7, degree)
    breaks = trajectory.breaks
    chosen = np.concatenate([[0, 59], rng.choice(np.arange(1, 59), occupied - 2, replace=False)])
    t = np.concatenate([rng.uniform(breaks[k], breaks[k + 1], 30) for k in chosen]
                       + [breaks[chosen], [breaks[0] - 1.0, breaks[-1] + 1.0]])
    t = np.sort(t)
    assert len(np.unique(np.searchsorted(breaks[1:-1], np.clip(t, breaks[0], breaks[-1]),
                                         side='right'))) == occupied
    assert_same_sample(trajectory.sample(t), sample_reference(trajectory, t))


@pytest.mark.parametrize('segments, joints, degree', SHAPES)
def test_at_time_equals_the_reference_at_every_kind_of_instant(segments, joints, degree):
    rng = np.random.default_rng(11 + segments)
    trajectory = random_trajectory(rng, segments, joints, degree)
    for t in boundary_times(rng, trajectory, 20):
        reference = sample_reference(trajectory, t)
        p, v, a, j = trajectory.at_time(t)
        for actual, expected in zip((p, v, a, j), (reference.positions, reference.velocities,
                                                   reference.accelerations, reference.jerks)):
            assert actual.shape == (joints,)
            assert_close(actual, expected[0])


def test_scalar_and_empty_times_keep_their_shapes():
    trajectory = random_trajectory(np.random.default_rng(1), 5, 3, 3)
    one = trajectory.sample(trajectory.breaks[2])
    assert one.positions.shape == (1, 3) and one.jerks.shape == (1, 3)
    assert trajectory(trajectory.breaks[2]).shape == (3,)
    empty = trajectory.sample([])
    assert empty.positions.shape == (0, 3) and empty.jerks.shape == (0, 3)


def test_jerk_is_computed_on_first_access_only_and_zero_outside():
    trajectory = random_trajectory(np.random.default_rng(2), 4, 2, 3)
    t = np.array([trajectory.start_time - 1, trajectory.breaks[1], trajectory.end_time + 1])
    sample = trajectory.sample(t)
    assert sample._jerks is None
    first = sample.jerks
    assert sample.jerks is first
    assert_array_equal(first[[0, 2]], 0.0)
    assert_close(first, sample_reference(trajectory, t).jerks)


def test_sample_is_read_only_and_takes_jerks_directly():
    sample = Sample(np.zeros(1), *(np.zeros((1, 2)) for _ in range(4)))
    assert_array_equal(sample.jerks, 0.0)
    with pytest.raises(AttributeError):
        sample.positions = np.ones((1, 2))


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_times_are_rejected_on_every_path(bad):
    trajectory = random_trajectory(np.random.default_rng(4), 3, 2, 3)
    for call in (trajectory.sample, trajectory.at_time, lambda t: trajectory.sample([0, t])):
        with pytest.raises(InvalidInputError, match='finite'):
            call(bad)


# -- Hermite segments: the batched product against the textbook formulas -------------------
@pytest.mark.parametrize('segments, joints', [(1, 1), (1, 7), (9, 7), (120, 3)])
@pytest.mark.parametrize('quintic', [False, True])
def test_batched_hermite_equals_the_formulas(segments, joints, quintic):
    from traj_node.core.polynomials import hermite_coefficients, hermite_coefficients_reference

    rng = np.random.default_rng(segments + joints + quintic)
    h = rng.uniform(0.01, 5.0, (segments, 1))
    states = [rng.normal(0.0, 2.0, (segments, joints)) for _ in range(6 if quintic else 4)]
    states[2] += 100.0  # p1 far from 0: the map works on the difference, as the formulas do
    states[0] += 100.0
    fast = hermite_coefficients(h, *states)
    slow = hermite_coefficients_reference(h, *states)
    assert fast.shape == slow.shape and fast.flags.c_contiguous
    for i in range(fast.shape[-1]):  # each power relative to its own magnitude
        assert_close(fast[..., i], slow[..., i])


def test_hermite_with_other_shapes_takes_the_formulas():
    from traj_node.core.polynomials import hermite_coefficients, hermite_coefficients_reference

    args = (5.0, [[30.0]], [[0.0]], [[75.0]], [[0.0]])
    assert_array_equal(hermite_coefficients(*args), hermite_coefficients_reference(*args))


# -- Request validation: the plain-list path against the field-by-field checks -------------
def _waypoint_dicts(rng, count, joints, fields):
    waypoints = []
    for k in range(count):
        w = {'positions': rng.normal(0, 1, joints).tolist()}
        if 'velocities' in fields:
            w['velocities'] = rng.normal(0, 1, joints)
        if 'accelerations' in fields:
            w['accelerations'] = list(rng.normal(0, 1, joints))
        if 'time' in fields:
            w['time'] = float(k) if k % 2 else k  # ints and floats
        waypoints.append(w)
    return waypoints


@pytest.mark.parametrize('count', [1, 2, 10, 100])
@pytest.mark.parametrize('fields', [(), ('time',), ('velocities', 'time'),
                                    ('velocities', 'accelerations')])
def test_plain_waypoints_equal_the_checked_ones(count, fields):
    from traj_node.core.request import _checked_waypoints, _plain_waypoints, PlanRequest

    rng = np.random.default_rng(count)
    names = ['a', 'b', 'c']
    waypoints = _waypoint_dicts(rng, count, 3, fields)
    plain = _plain_waypoints(waypoints, 3)
    checked = _checked_waypoints(waypoints, names)
    assert plain is not None and len(plain) == len(checked)
    for fast, slow in zip(plain, checked):
        for field in ('positions', 'velocities', 'accelerations'):
            a, b = getattr(fast, field), getattr(slow, field)
            assert (a is None) == (b is None)
            if a is not None:
                assert_array_equal(a, b)
        assert fast.time == slow.time and type(fast.time) is type(slow.time)
    request = PlanRequest.create('cubic', names, waypoints)
    assert_array_equal(request.positions, np.array([w.positions for w in checked]))


@pytest.mark.parametrize('waypoints', [
    [{'positions': [0.0, np.nan]}, {'positions': [1.0, 2.0]}],
    [{'positions': [0.0, 1.0], 'time': 0.0}, {'positions': [1.0, 2.0], 'time': np.inf}],
    [{'positions': [0.0, 1.0], 'time': 1.0}, {'positions': [1.0, 2.0], 'time': 1.0}],
    [{'positions': [0.0, 1.0]}, {'positions': [1.0, 2.0], 'time': 1.0}],
    [{'positions': [0.0, 1.0]}, {'positions': [1.0, 2.0, 3.0]}],
    [{'positions': [0.0, 2e9]}, {'positions': [1.0, 2.0]}],
    [{'positions': [0.0, 1.0], 'speed': 1}, {'positions': [1.0, 2.0]}],
    [{'positions': [0.0, 1.0], 'time': [0.0]}, {'positions': [1.0, 2.0], 'time': [1.0]}],
    [{'positions': None}, {'positions': [1.0, 2.0]}],
    [{'positions': [0.0, 1.0]}, {'positions': [True, 2.0]}],
    [{'positions': [0.0, 1.0], 'time': 0}, {'positions': [1.0, 2.0], 'time': True}],
    [{'positions': [0.0, 1.0], 'time': 0.0}, {'positions': [1.0, np.False_], 'time': 1.0}],
    [{'positions': np.zeros(2)}, {'positions': np.ones(2, dtype=bool)}],
])
def test_anything_unusual_leaves_the_plain_path_for_the_checks(waypoints):
    from traj_node.core.request import _checked_waypoints, _plain_waypoints, PlanRequest

    assert _plain_waypoints(waypoints, 2) is None
    try:
        _checked_waypoints(waypoints, ['a', 'b'])
        PlanRequest.create('cubic', ['a', 'b'], waypoints)
    except InvalidInputError:
        with pytest.raises(InvalidInputError):
            PlanRequest.create('cubic', ['a', 'b'], waypoints)


# -- Ruckig conversion: the vectorised pass against the per-DoF reference ------------------
def ruckig_case(seed):
    """Return a seeded random ruckig result, its joint names and a start time to convert at."""
    rng = np.random.default_rng(seed)
    joints = int(rng.integers(1, 8))
    result = random_ruckig(rng, joints, outside=seed % 3 == 0,
                           synchronization=('time', 'phase', 'none')[seed % 3])
    return result, [f'j{i}' for i in range(joints)], (0.0, 12.5, 3.6e4)[seed % 3]


@pytest.mark.parametrize('seed', range(40))
def test_vectorised_ruckig_conversion_equals_the_per_dof_reference(seed):
    from traj_node.core.ruckig_convert import to_trajectory

    result, names, start_time = ruckig_case(seed)
    fast = to_trajectory(result, names, start_time=start_time)
    breaks, coefficients, hold = ruckig_reference_conversion(result, start_time)
    assert_array_equal(fast.breaks, breaks)
    assert_array_equal(fast.limits_hold_from, hold)
    for i in range(4):
        assert_close(fast.coefficients[..., i], coefficients[..., i])


@pytest.mark.parametrize('seed', range(40))
def test_a_ruckig_motion_plays_what_its_exact_conversion_holds(seed):
    """
    Check that a RuckigMotion plays what its exact conversion holds.

    RuckigMotion samples with ruckig's own at_time and converts on demand: its samples
    equal the converted Trajectory (1e-12 plus the clock's ulps) at every break, between
    breaks and past the end, brakes and every synchronisation included.
    """
    from traj_node.core.ruckig_motion import RuckigMotion

    result, names, start_time = ruckig_case(seed)
    motion = RuckigMotion(result, names, start_time=start_time)
    trajectory = motion.trajectory
    assert motion.end_time == trajectory.end_time and motion.start_time == start_time
    breaks = trajectory.breaks
    middles = 0.5 * (breaks[1:] + breaks[:-1])
    times = np.concatenate([breaks, middles, [breaks[-1] + 0.5]])
    # Both read the local time off the absolute clock: a few ulps of it, times the largest
    # next derivative (either side of a break), on top of the rounding of the values.
    wanted = [trajectory.at_time(min(t, trajectory.end_time)) for t in times]
    rates = np.abs(np.array([w[1:] for w in wanted])).max(axis=(0, 2))   # v, a, j
    for t, want in zip(times, wanted):
        clock = 4 * np.spacing(abs(t))
        for actual, expected, rate in zip(motion.sample(t), want[:3], rates):
            scale = 1.0 + np.max(np.abs(expected))
            assert_allclose(actual, expected, rtol=0, atol=TOLERANCE * scale + clock * rate)


@pytest.mark.parametrize('start_time', [0.0, 3.6e4])
def test_vectorised_merge_of_switches_equals_the_sequential_rule(start_time):
    from traj_node.core.ruckig_convert import (
        _distinct_switches,
        _distinct_switches_sequential,
        MERGE_TOLERANCE_S,
    )

    rng = np.random.default_rng(5)
    for _ in range(300):
        gaps = rng.choice([0.3 * MERGE_TOLERANCE_S, 0.7 * MERGE_TOLERANCE_S,
                           2 * MERGE_TOLERANCE_S, 1e-3, 0.2], rng.integers(1, 12))
        switches = np.concatenate([[0.0], np.cumsum(gaps)])
        fast = _distinct_switches(switches, start_time)
        slow = _distinct_switches_sequential(switches, start_time)
        for a, b in zip(fast, slow):
            assert_array_equal(a, b)


# -- The cubic limit screen never passes what the full check flags --------------------------
@pytest.mark.parametrize('seed', range(30))
def test_cubic_screen_passes_only_plans_the_full_check_passes(seed):
    from traj_node.core import Limits
    from traj_node.core.limits import checked_segments, exact_violations, within_limits_cubic

    rng = np.random.default_rng(seed)
    joints = int(rng.integers(1, 6))
    names = [f'j{i}' for i in range(joints)]
    degree = int(rng.integers(1, 4))
    trajectory = random_trajectory(rng, int(rng.integers(1, 30)), joints, degree)
    if seed % 4 == 0:
        hold = int(rng.integers(0, 3)) % len(trajectory.breaks)
        trajectory.limits_hold_from = trajectory.breaks[hold]
    mask = checked_segments(trajectory)
    # Limits just around the plan's own peaks: some pass, some fail by a hair.
    peaks = {}
    for quantity in ('velocity', 'acceleration', 'jerk'):
        from traj_node.core.limits import extrema

        lows, _, highs, _ = extrema(trajectory, quantity, mask)
        peaks[quantity] = np.maximum(np.nan_to_num(np.maximum(np.abs(lows), np.abs(highs))),
                                     1e-3)
    for factor in (0.5, 1 - 1e-8, 1 + 1e-10, 1 + 2e-9, 2.0):
        limits = Limits.create(names, max_velocity=peaks['velocity'] * factor,
                               max_acceleration=peaks['acceleration'] * factor,
                               max_jerk=peaks['jerk'] * factor)
        screened = within_limits_cubic(trajectory, limits, mask)
        if screened:
            assert exact_violations(trajectory, limits) == []
        if factor < 1:
            assert not screened
        if factor == 2.0:
            assert screened  # comfortably inside: decided by the screen alone


# -- Closed-form cubic roots against the companion eigenvalues ------------------------------
def test_cubic_roots_find_every_real_root_the_eigenvalues_find():
    from traj_node.core.limits import companion_roots, cubic_roots

    rng = np.random.default_rng(9)
    c = rng.normal(0, 1, (5000, 4))
    # Some with repeated or clustered roots: (x - r)^2 (x - s) and (x - r)^3.
    r, s = rng.normal(0, 1, 200), rng.normal(0, 1, 200)
    c[:200] = np.stack([-r * r * s, r * r + 2 * r * s, -(2 * r + s), np.ones(200)], axis=1)
    c[200:300] = np.stack([-r[:100] ** 3, 3 * r[:100] ** 2, -3 * r[:100], np.ones(100)], axis=1)
    closed = cubic_roots(c)
    eigen, real = companion_roots(c, 3)
    for row in range(len(c)):
        found = closed[row][np.isfinite(closed[row])]
        # A triple root is only found to about the cube root of the rounding, by either.
        width = 3e-5 if 200 <= row < 300 else 1e-5  # a near-double pair: ~sqrt(eps)
        for root in eigen[row][real[row]]:
            # Every real eigenvalue is matched by a closed-form root (a cluster to its width).
            assert np.min(np.abs(found - root)) <= width * max(1.0, abs(root)), (row, found)


@pytest.mark.parametrize('seed', range(12))
def test_extrema_of_quintics_equal_those_from_the_eigenvalues(seed, monkeypatch):
    from traj_node.core import limits

    rng = np.random.default_rng(seed)
    trajectory = random_trajectory(rng, int(rng.integers(1, 120)), 7, 5)
    fast = [limits.extrema(trajectory, q) for q in ('velocity', 'acceleration', 'jerk')]

    def eigen_roots(c):
        roots, real = limits.companion_roots(c, 3)
        return np.where(real, roots, np.nan)

    monkeypatch.setattr(limits, 'cubic_roots', eigen_roots)
    slow = [limits.extrema(trajectory, q) for q in ('velocity', 'acceleration', 'jerk')]
    for (low, _, high, _), (low_ref, _, high_ref, _) in zip(fast, slow):
        assert_close(low, low_ref)
        assert_close(high, high_ref)


def test_the_violations_kept_on_a_trajectory_follow_its_limits_and_hold_times():
    from traj_node.core import Limits
    from traj_node.core.limits import exact_violations, violations

    rng = np.random.default_rng(4)
    trajectory = random_trajectory(rng, 6, 2, 3)
    tight = Limits.create(['j0', 'j1'], max_velocity=0.1)
    loose = Limits.create(['j0', 'j1'], max_velocity=1e6)
    assert violations(trajectory, tight) == exact_violations(trajectory, tight) != []
    assert violations(trajectory, tight) == exact_violations(trajectory, tight)  # kept
    assert violations(trajectory, loose) == []
    trajectory.limits_hold_from = trajectory.end_time  # nothing left to check
    assert violations(trajectory, tight) == exact_violations(trajectory, tight) == []


# -- Via search: the one-joint bound against the full segment calculations ------------------
def _via_request(rng, joints, count, half_width):
    from traj_node.core import PlanRequest

    limits = {'max_velocity': rng.uniform(1, 2, joints),
              'max_acceleration': rng.uniform(2, 6, joints),
              'max_jerk': rng.uniform(10, 40, joints)}
    waypoints = [{'positions': p}
                 for p in rng.uniform(-half_width, half_width, (count, joints))]
    return PlanRequest.create('ruckig', [f'j{i}' for i in range(joints)], waypoints, limits,
                              {'via_time_budget': 100.0})


def _chain(request):
    from traj_node.core import ruckig_via
    from traj_node.core.ruckig_convert import check_limits_for_ruckig
    from traj_node.core.ruckig_method import ruckig_settings

    settings = ruckig_settings(request)
    settings.pop('minimum_duration')
    return ruckig_via.ViaChain(request, check_limits_for_ruckig(request.limits,
                                                                request.joint_names), settings)


def test_one_joint_minima_are_the_full_calculations_independent_durations():
    rng = np.random.default_rng(12)
    for _ in range(40):
        request = _via_request(rng, int(rng.integers(1, 7)), 4, 1.0)
        chain = _chain(request)
        for i in chain.free:
            chain.sv[i] = rng.uniform(-1, 1, chain.n).tolist()
            chain.sa[i] = rng.uniform(-1, 1, chain.n).tolist()
            for j in range(chain.n):
                chain.apply(i, j)
        for k in range(len(chain.durations)):
            chain.segment(k)
            full = list(chain.latest[k])
            assert [chain.joint_minimum(k, j) for j in range(chain.n)] == full  # bit for bit
            if k + 1 in chain.free:   # via k + 1: both of its segments in one calculation
                chain.segment(k + 1)
                after = list(chain.latest[k + 1])
                for j in range(chain.n):
                    assert list(chain.via_minima(k + 1, j)) == [full[j], after[j]]


@pytest.mark.parametrize('seed', range(4))
def test_search_with_the_bound_makes_the_same_plan_as_without(seed, monkeypatch):
    from traj_node.core import ruckig_via
    from traj_node.core.ruckig_method import plan_ruckig

    rng = np.random.default_rng(100 + seed)
    request = _via_request(rng, 3, 4, 0.5)
    pruned = plan_ruckig(request)  # the budget is never reached: the search ends itself
    monkeypatch.setattr(ruckig_via, 'PRUNE', False)
    full = plan_ruckig(request)
    assert_array_equal(pruned.breaks, full.breaks)
    assert_array_equal(pruned.coefficients, full.coefficients)


def test_set_via_in_floats_equals_the_array_form():
    rng = np.random.default_rng(8)
    request = _via_request(rng, 6, 5, 1.0)
    chain = _chain(request)
    for _ in range(200):
        i = chain.free[int(rng.integers(len(chain.free)))]
        velocities = rng.uniform(-3, 3, chain.n)
        accelerations = rng.uniform(-8, 8, chain.n)
        chain.set_via(i, velocities, accelerations)
        # The array form of the same rule.
        aeff, half = np.array(chain.aeff), np.array(chain.half)
        sa = np.clip(accelerations / aeff, -1.0, 1.0)
        a = sa * aeff
        room = (half - a * a / (2 * np.array(chain.jmax))) * 0.999
        sv = np.clip((velocities - np.array(chain.centre)) / np.maximum(room, 1e-300), -1, 1)
        assert chain.sv[i] == sv.tolist() and chain.sa[i] == sa.tolist()


@pytest.mark.parametrize('seed', range(10))
def test_exact_violations_equal_those_from_the_extrema(seed):
    from traj_node.core import Limits
    from traj_node.core.limits import (
        checked_segments,
        exact_violations,
        extrema,
        RELATIVE_TOLERANCE,
    )

    rng = np.random.default_rng(50 + seed)
    joints = int(rng.integers(1, 6))
    trajectory = random_trajectory(rng, int(rng.integers(1, 40)), joints, int(rng.integers(2, 6)))
    if seed % 3 == 0:
        hold = int(rng.integers(0, 3)) % len(trajectory.breaks)
        trajectory.limits_hold_from = trajectory.breaks[hold]
    names = trajectory.joint_names
    limits = Limits.create(names, max_velocity=rng.uniform(0.5, 3, joints),
                           max_acceleration=rng.uniform(1, 10, joints),
                           max_jerk=rng.uniform(5, 50, joints))
    mask = checked_segments(trajectory)
    expected = []
    for quantity, upper in (('velocity', limits.max_velocity),
                            ('acceleration', limits.max_acceleration),
                            ('jerk', limits.max_jerk)):
        lows, low_times, highs, high_times = extrema(trajectory, quantity, mask)
        for j, name in enumerate(names):
            for value, time, bound in ((highs[j], high_times[j], upper[j]),
                                       (lows[j], low_times[j], -upper[j])):
                if value / bound > 1 + RELATIVE_TOLERANCE:
                    expected.append((value / bound, quantity, name, time, value))
    expected.sort(key=lambda item: -item[0])
    found = [(r, e.quantity, e.joint, e.time, e.value)
             for r, e, _ in exact_violations(trajectory, limits)]
    assert found == expected


@pytest.mark.parametrize('factor', [1.0 + 1e-12, 1.37, 0.61])
def test_critical_points_carried_through_time_scaling_give_the_fresh_extrema(factor):
    from traj_node.core.limits import extrema

    rng = np.random.default_rng(21)
    trajectory = random_trajectory(rng, 80, 7, 5)
    for quantity in ('velocity', 'acceleration', 'jerk'):
        extrema(trajectory, quantity)  # keeps the critical points on the trajectory
    scaled = trajectory.time_scaled(factor)
    assert ('critical', 1) in scaled._cache
    fresh = Trajectory(scaled.breaks, scaled.coefficients, scaled.joint_names)
    for quantity in ('velocity', 'acceleration', 'jerk'):
        carried, computed = extrema(scaled, quantity), extrema(fresh, quantity)
        for i in (0, 2):  # the minima and maxima
            assert_close(carried[i], computed[i])


def test_topp_plans_with_the_same_limits_share_toppra_constraints():
    from traj_node.core import plan, PlanRequest, topp

    rng = np.random.default_rng(2)
    positions = np.cumsum(rng.normal(0, 0.5, (5, 3)), axis=0)
    request = PlanRequest.create('topp', ['a', 'b', 'c'], [{'positions': p} for p in positions],
                                 limits={'max_velocity': [1, 2, 1.5],
                                         'max_acceleration': [3, 2, 4]})
    first = plan(request)
    cached = dict(topp._CONSTRAINTS)
    second = plan(request)
    assert topp._CONSTRAINTS.keys() == cached.keys()
    assert_array_equal(first.coefficients, second.coefficients)


def test_request_positions_from_the_stacked_rows_are_a_fresh_copy():
    from traj_node.core import PlanRequest, Waypoint

    waypoints = [{'positions': [0.0, 1.0]}, {'positions': [2.0, 3.0]}]
    plain = PlanRequest.create('cubic', ['a', 'b'], waypoints)
    objects = [Waypoint(np.array(w['positions'])) for w in waypoints]
    checked = PlanRequest.create('cubic', ['a', 'b'], objects)
    assert '_stacked_positions' in plain.__dict__
    assert '_stacked_positions' not in checked.__dict__
    assert_array_equal(plain.positions, checked.positions)
    copy = plain.positions
    copy[0, 0] = 99.0
    assert plain.positions[0, 0] == 0.0
