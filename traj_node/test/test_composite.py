"""4-3-4 / 3-5-3 composite polynomials and the single polynomial through all waypoints."""

import numpy as np
from numpy.testing import assert_allclose
from planning_helpers import join_jumps, request
import pytest
from traj_node.core import InvalidInputError, plan
from traj_node.core.composite import composite_system


# -- exact cases -----------------------------------------------------------------------------
def test_poly434_reproduces_a_hand_built_c2_composite():
    # q1 = t⁴ on [0, 1] (ends 1, 4, 12); q2 = 1 + 4τ + 6τ² - 4τ³ on [1, 2] (ends 7, 4, -12);
    # q3 = 8 - (1 - τ)⁴ on [2, 3] (ends 8, 0, 0). C2 and at rest at both ends, of degrees
    # 4-3-4, so it is the unique solution through 0, 1, 7, 8 at t = 0, 1, 2, 3.
    trajectory = plan(request('poly434', [0.0, 1.0, 7.0, 8.0], [0, 1, 2, 3]))
    expected = [[0, 0, 0, 0, 1], [1, 4, 6, -4, 0], [7, 4, -6, 4, -1]]
    assert_allclose(trajectory.coefficients[:, 0], expected, atol=1e-12)


def test_poly353_reproduces_a_hand_built_c2_composite():
    # q1 = t³ (ends 1, 3, 6); middle quintic 1 + 3τ + 3τ² + c3 τ³ + c4 τ⁴ + c5 τ⁵ to 9 with
    # velocity 3 and acceleration -6: c3 + c4 + c5 = 2, 3c3 + 4c4 + 5c5 = -6,
    # 6c3 + 12c4 + 20c5 = -12 give c = 38, -60, 24; q3 = 10 - (1 - τ)³.
    trajectory = plan(request('poly353', [0.0, 1.0, 9.0, 10.0], [0, 1, 2, 3]))
    expected = [[0, 0, 0, 1, 0, 0], [1, 3, 3, 38, -60, 24], [9, 3, -3, 1, 0, 0]]
    assert_allclose(trajectory.coefficients[:, 0], expected, atol=1e-10)


def test_composite_system_is_14_by_14():
    for degrees in ((4, 3, 4), (3, 5, 3)):
        matrix = composite_system(degrees, [1.0, 2.0, 0.5])
        assert matrix.shape == (14, 14)
        assert np.linalg.matrix_rank(matrix) == 14


def test_polynomial_two_points_is_the_niku_quintic():
    # N = 2 gives degree 5: the Niku quintic 30° -> 75° in 5 s, accelerations 5 and -5 °/s².
    trajectory = plan(request('polynomial', [30.0, 75.0], [0.0, 5.0],
                              accelerations=[[5.0], [-5.0]]))
    assert_allclose(trajectory.coefficients[0, 0], [30, 0, 2.5, 1.6, -0.58, 0.0464], atol=1e-9)


def test_polynomial_three_points_recovers_a_sextic():
    # q(t) = (t/2)³ (1 - t/2)³ passes 0, 1/64, 0 at t = 0, 1, 2 at rest (q' = q'' = 0) at both
    # ends: degree 6 = N + 3, so it is the answer; ascending coefficients (0,0,0,1,-3,3,-1)/2^i.
    trajectory = plan(request('polynomial', [0.0, 1 / 64, 0.0], [0.0, 1.0, 2.0]))
    expected = np.array([0, 0, 0, 1, -3, 3, -1]) / 2.0 ** np.arange(7)
    assert_allclose(trajectory.coefficients[0, 0], expected, atol=1e-13)
    assert_allclose(trajectory.waypoint_times, [0, 1, 2])
    assert_allclose(trajectory.breaks, [0, 2])


# -- seeded properties -----------------------------------------------------------------------
@pytest.mark.parametrize('method,degrees', [('poly434', (4, 3, 4)), ('poly353', (3, 5, 3))])
def test_random_composites_are_c2_with_the_boundary_conditions(method, degrees):
    rng = np.random.default_rng(34 if method == 'poly434' else 35)
    for _ in range(50):
        joints = int(rng.integers(1, 5))
        times = np.concatenate([[rng.uniform(-1, 1)], rng.uniform(0.2, 3.0, 3)]).cumsum()
        positions = rng.normal(0, 2, (4, joints))
        v = rng.normal(size=(2, joints))
        a = rng.normal(size=(2, joints))
        trajectory = plan(request(method, positions, times, velocities=[v[0], None, None, v[1]],
                                  accelerations=[a[0], None, None, a[1]]))
        s = trajectory.sample(times)
        assert_allclose(s.positions, positions, atol=1e-9)
        assert_allclose(s.velocities[[0, -1]], v, atol=1e-9)
        assert_allclose(s.accelerations[[0, -1]], a, atol=1e-8)
        for order in (0, 1, 2):
            assert_allclose(join_jumps(trajectory, order), 0.0, atol=1e-8)
        # Each segment has its own degree: the higher coefficients are zero.
        for segment, degree in enumerate(degrees):
            assert not trajectory.coefficients[segment, :, degree + 1:].any()
        assert_allclose(trajectory.waypoint_times, times)
        assert trajectory.method == method


def test_random_polynomials_pass_every_waypoint_with_end_conditions():
    rng = np.random.default_rng(2024)
    for _ in range(40):
        count, joints = int(rng.integers(2, 9)), int(rng.integers(1, 4))
        times = np.concatenate([[0.0], rng.uniform(0.5, 1.5, count - 1)]).cumsum()
        positions = rng.normal(0, 1, (count, joints))
        v = rng.normal(size=(2, joints))
        a = rng.normal(size=(2, joints))
        velocities = [v[0]] + [None] * (count - 2) + [v[1]]
        accelerations = [a[0]] + [None] * (count - 2) + [a[1]]
        trajectory = plan(request('polynomial', positions, times, velocities=velocities,
                                  accelerations=accelerations))
        assert trajectory.coefficients.shape == (1, joints, count + 4)
        s = trajectory.sample(times)
        assert_allclose(s.positions, positions, atol=1e-8)
        assert_allclose(s.velocities[[0, -1]], v, atol=1e-8)
        assert_allclose(s.accelerations[[0, -1]], a, atol=1e-7)


# -- errors ----------------------------------------------------------------------------------
@pytest.mark.parametrize('method', ['poly434', 'poly353'])
def test_error_composite_needs_exactly_four_waypoints(method):
    with pytest.raises(InvalidInputError, match=f'waypoints has 3 point\\(s\\): method '
                                                f"'{method}' needs exactly 4"):
        plan(request(method, [0.0, 1.0, 2.0], [0, 1, 2]))


@pytest.mark.parametrize('method', ['poly434', 'poly353', 'polynomial'])
def test_error_missing_times(method):
    with pytest.raises(InvalidInputError, match=f'waypoints\\[\\*\\].time is missing: method '
                                                f"'{method}' needs waypoint times"):
        plan(request(method, [0.0, 1.0, 2.0, 3.0]))


def test_error_via_velocity_given_to_a_composite():
    with pytest.raises(InvalidInputError, match=r'waypoints\[1\].velocities is given: method '
                                                "'poly434' passes via points"):
        plan(request('poly434', [0.0, 1.0, 2.0, 3.0], [0, 1, 2, 3],
                     velocities=[None, [1.0], None, None]))


def test_error_composite_rejects_options():
    with pytest.raises(InvalidInputError, match=r'options.via_velocity is not an option of '
                                                r"method 'poly353' \(known: none\)"):
        plan(request('poly353', [0.0, 1.0, 2.0, 3.0], [0, 1, 2, 3], via_velocity='zero'))


def test_error_polynomial_too_many_points_names_runge():
    with pytest.raises(InvalidInputError, match="waypoints has 11 points: method 'polynomial' "
                                                r'takes at most 10 .*\(Runge\)'):
        plan(request('polynomial', np.arange(11.0), np.arange(11.0)))


def test_error_polynomial_clustered_times_ill_conditioned():
    times = [0.0, 1e-4, 2e-4, 3e-4, 4e-4, 5e-4, 1.0]
    with pytest.raises(InvalidInputError, match='condition number .* waypoints too close in '
                                                'time'):
        plan(request('polynomial', np.arange(7.0), times))


def test_error_nan_in_composite():
    with pytest.raises(InvalidInputError, match=r'waypoints\[2\].positions\[0\] is nan'):
        plan(request('poly434', [0.0, 1.0, np.nan, 3.0], [0, 1, 2, 3]))
