"""The trajectory type: sampling contract, transformations, exact limit check."""

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from traj_node.core import InvalidInputError, Limits, LimitViolationError, Trajectory
from traj_node.core.limits import check_limits, extrema, stretch_to_limits
from traj_node.core.polynomials import hermite_coefficients


def niku_cubic():
    # Niku ex. 7.1: 30° -> 75° in 5 s at rest: q = 30 + 5.4 t² - 0.72 t³.
    return Trajectory([0.0, 5.0], hermite_coefficients(5.0, [[30.0]], [[0.0]], [[75.0]],
                                                       [[0.0]]), ['j1'], method='cubic')


def test_niku_cubic_values_at_whole_seconds():
    s = niku_cubic().sample([1, 2, 3, 4])
    assert_allclose(s.positions[:, 0], [34.68, 45.84, 59.16, 70.32], atol=1e-9)
    assert_allclose(s.velocities[:, 0], 10.8 * np.arange(1, 5) - 2.16 * np.arange(1, 5) ** 2,
                    atol=1e-9)
    assert_allclose(s.jerks[:, 0], -4.32, atol=1e-12)


def test_outside_the_time_range_holds_the_boundary_state_with_zero_jerk():
    s = niku_cubic().sample([-1.0, 0.0, 5.0, 7.0])
    assert_allclose(s.positions[:, 0], [30, 30, 75, 75], atol=1e-12)
    assert_allclose(s.velocities[:, 0], 0, atol=1e-12)
    assert_allclose(s.accelerations[:, 0], [10.8, 10.8, -10.8, -10.8], atol=1e-12)
    assert_allclose(s.jerks[:, 0], [0, -4.32, -4.32, 0], atol=1e-12)


def test_time_scaling_divides_derivatives_by_powers_of_the_factor():
    base, slow = niku_cubic(), niku_cubic().time_scaled(2.0)
    assert slow.duration == pytest.approx(10.0)
    a, b = base.sample([1.25]), slow.sample([2.5])
    assert_allclose(b.positions, a.positions, atol=1e-12)
    assert_allclose(b.velocities, a.velocities / 2, atol=1e-12)
    assert_allclose(b.accelerations, a.accelerations / 4, atol=1e-12)
    assert_allclose(b.jerks, a.jerks / 8, atol=1e-12)


def test_concatenate_and_shift_keep_samples():
    first = niku_cubic()
    second = Trajectory([0.0, 2.0], hermite_coefficients(2.0, [[75.0]], [[0.0]], [[60.0]],
                                                         [[0.0]]), ['j1']).shifted(5.0)
    joined = Trajectory.concatenate([first, second])
    assert_allclose(joined.breaks, [0, 5, 7])
    assert_allclose(joined(6.0), second(6.0))
    assert_allclose(joined(2.5), first(2.5))


def test_a_trajectory_pickles_without_its_caches_and_samples_the_same():
    import pickle

    rng = np.random.default_rng(5)
    breaks = np.concatenate([[0.0], rng.uniform(0.1, 0.5, 200).cumsum()])
    traj = Trajectory(breaks, rng.normal(0, 1, (200, 6, 6)), [f'j{i}' for i in range(6)],
                      limits_hold_from=np.full(6, 0.05))
    fresh = len(pickle.dumps(traj, protocol=pickle.HIGHEST_PROTOCOL))
    times = np.sort(rng.uniform(breaks[0], breaks[-1], 500))
    before = traj.sample(times)
    extrema(traj, 'velocity')           # the limit checks' and sampling's cached tables
    traj.at_time(float(times[7]))
    assert len(pickle.dumps(traj, protocol=pickle.HIGHEST_PROTOCOL)) == fresh
    copy = pickle.loads(pickle.dumps(traj, protocol=pickle.HIGHEST_PROTOCOL))
    after = copy.sample(times)
    for field in ('positions', 'velocities', 'accelerations', 'jerks'):
        assert_array_equal(getattr(after, field), getattr(before, field))
    assert_array_equal(copy.limits_hold_from, traj.limits_hold_from)
    assert copy.joint_names == traj.joint_names
    assert_array_equal(extrema(copy, 'velocity')[2], extrema(traj, 'velocity')[2])


def test_exact_extrema_and_limit_check():
    traj = niku_cubic()
    lows, _, highs, t_high = extrema(traj, 'velocity')
    assert highs[0] == pytest.approx(1.5 * 45 / 5, abs=1e-12)  # peak 1.5 Δ/T at T/2
    assert t_high[0] == pytest.approx(2.5, abs=1e-12)
    limits = Limits.create(['j1'], max_velocity=13.0)
    with pytest.raises(LimitViolationError, match=r"velocity of joint 'j1' reaches 13.5 at "
                                                  r't = 2.5 s: limit is 13'):
        check_limits(traj, limits)
    stretched = stretch_to_limits(traj, limits)
    check_limits(stretched, limits)
    assert stretched.duration == pytest.approx(5 * 13.5 / 13, rel=1e-9)


def test_bad_construction_names_the_field():
    with pytest.raises(InvalidInputError, match=r'breaks\[1\] = 0.0 is not after'):
        Trajectory([0.0, 0.0], np.zeros((1, 1, 2)), ['a'])
    with pytest.raises(InvalidInputError, match='coefficients must have shape'):
        Trajectory([0.0, 1.0], np.zeros((1, 2, 2)), ['a'])
    with pytest.raises(InvalidInputError, match="names joint 'a' twice"):
        Trajectory([0.0, 1.0], np.zeros((1, 2, 2)), ['a', 'a'])


def test_limits_hold_from_is_carried_through_shift_scale_and_concatenation():
    base = Trajectory([0.0, 1.0, 2.0], np.zeros((2, 1, 4)), ['j1'], limits_hold_from=1.0)
    assert base.shifted(3.0).limits_hold_from == pytest.approx(4.0)
    assert base.time_scaled(2.0).limits_hold_from == pytest.approx(2.0)
    tail = Trajectory([2.0, 3.0], np.zeros((1, 1, 4)), ['j1'])
    assert Trajectory.concatenate([base, tail]).limits_hold_from == pytest.approx(1.0)
    assert Trajectory([0.0, 1.0], np.zeros((1, 1, 2)), ['j1']).limits_hold_from is None


def long_plan(segments=1000, seed=5):
    rng = np.random.default_rng(seed)
    breaks = np.concatenate(([0.0], np.cumsum(rng.uniform(0.001, 0.01, segments))))
    return Trajectory(breaks, rng.normal(size=(segments, 3, 6)), ['a', 'b', 'c'], method='x')


def test_a_shifted_plan_samples_the_same_and_shares_what_the_shift_leaves_unchanged():
    base = long_plan()
    times = np.linspace(base.start_time, base.end_time, 777)
    before = base.sample(times)
    check_limits(base, Limits.create(['a', 'b', 'c'], max_velocity=[1e9] * 3))  # caches
    shifted = base.shifted(12.5)
    assert shifted.coefficients is base.coefficients  # shared, not checked or copied again
    assert shifted._cache['derivatives'] is base._cache['derivatives']
    assert [k for k in shifted._cache if isinstance(k, tuple)] == [
        k for k in base._cache if isinstance(k, tuple)]
    assert 'violations' not in shifted._cache  # its times are the unshifted ones
    assert_array_equal(shifted.breaks, base.breaks + 12.5)
    assert_array_equal(shifted.waypoint_times, base.waypoint_times + 12.5)
    after = shifted.sample(times + 12.5)
    for name in ('positions', 'velocities', 'accelerations', 'jerks'):
        assert_allclose(getattr(after, name), getattr(before, name), rtol=0, atol=1e-9)
    # One instant of a long plan (its segment found in the breaks array) against the
    # vectorised sampling of the original.
    for t in (base.start_time, times[300], base.breaks[500], base.end_time):
        reference = base.sample([t])
        for got, name in zip(shifted.at_time(t + 12.5),
                             ('positions', 'velocities', 'accelerations', 'jerks')):
            assert_allclose(got, getattr(reference, name)[0], rtol=0, atol=1e-9)


def test_a_shift_that_merges_breaks_or_is_not_finite_is_refused_by_the_constructor():
    base = Trajectory([0.0, 1e-6, 1.0], np.zeros((2, 1, 2)), ['j1'])
    with pytest.raises(InvalidInputError, match='breaks'):
        base.shifted(1e12)  # 1e12 + 1e-6 rounds onto 1e12
    with pytest.raises(InvalidInputError, match='breaks'):
        base.shifted(float('nan'))


def test_per_joint_limits_hold_from_is_carried_exactly():
    base = Trajectory([0.0, 1.0, 2.0], np.zeros((2, 2, 4)), ['a', 'b'],
                      limits_hold_from=[1.0, 0.0])
    assert_array_equal(base.limits_hold_from, [1.0, 0.0])
    assert_array_equal(base.shifted(3.0).limits_hold_from, [4.0, 3.0])
    assert_array_equal(base.time_scaled(2.0).limits_hold_from, [2.0, 0.0])
    # Scaling is about the start: 3 + (h - 3) * 2 for the shifted copy.
    assert_array_equal(base.shifted(3.0).time_scaled(2.0).limits_hold_from, [5.0, 3.0])
    tail = Trajectory([2.0, 3.0], np.zeros((1, 2, 4)), ['a', 'b'], limits_hold_from=[2.5, 2.5])
    assert_array_equal(Trajectory.concatenate([base, tail]).limits_hold_from, [1.0, 0.0])
    # Only the first part's holds count: a later part is within the limits by contract.
    first = Trajectory([-1.0, 0.0], np.zeros((1, 2, 4)), ['a', 'b'])
    assert Trajectory.concatenate([first, base]).limits_hold_from is None
    # A scalar is every joint's hold; the stored array is a read-only copy.
    times = np.array([1.0, 0.0])
    held = Trajectory([0.0, 1.0, 2.0], np.zeros((2, 2, 4)), ['a', 'b'], limits_hold_from=times)
    times[0] = 7.0
    assert_array_equal(held.limits_hold_from, [1.0, 0.0])
    with pytest.raises(ValueError, match='read-only'):
        held.limits_hold_from[0] = 0.5
    scalar = Trajectory([0.0, 1.0], np.zeros((1, 2, 2)), ['a', 'b'], limits_hold_from=0.25)
    assert scalar.limits_hold_from.dtype == float
    assert_array_equal(scalar.limits_hold_from, [0.25, 0.25])


@pytest.mark.parametrize('value, message', [
    ([1.0, 2.0, 3.0], r'limits_hold_from has shape \(3,\): expected a scalar or \(2,\), one '
                      r"time per joint of \['a', 'b'\]"),
    ([[1.0, 2.0]], r'limits_hold_from has shape \(1, 2\)'),
    ([0.0, np.nan], r"limits_hold_from of joint 'b' is nan: must be a finite time \(s\)"),
    (np.inf, r"limits_hold_from of joint 'a' is inf: must be a finite time"),
    ('soon', r"limits_hold_from must be a time or one time per joint \(s\), got 'soon'"),
])
def test_bad_limits_hold_from_names_the_field(value, message):
    with pytest.raises(InvalidInputError, match=message):
        Trajectory([0.0, 1.0], np.zeros((1, 2, 2)), ['a', 'b'], limits_hold_from=value)
    traj = Trajectory([0.0, 1.0], np.zeros((1, 2, 2)), ['a', 'b'])
    with pytest.raises(InvalidInputError, match=message):
        traj.limits_hold_from = value                  # the setter validates as well
    assert traj.limits_hold_from is None
