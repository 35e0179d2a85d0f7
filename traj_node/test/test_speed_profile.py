"""The ``velocity_profile`` time law: full speed on straight parts, v²/ρ ≤ a on curves."""

import os

import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.cartesian import poses
from traj_node.cartesian.chain import KinematicChain
from traj_node.cartesian.goal import build_paths, plan_cartesian_goal
from traj_node.cartesian.ik_loop import Timing
from traj_node.cartesian.speed_profile import velocity_profile

FIXTURES = os.path.join(os.path.dirname(__file__), os.pardir, 'urdf')
LIMITS = {'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
          'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0,
          'max_linear_jerk': None, 'max_angular_jerk': None}
Q_START = np.array([0.0, -1.2, 1.5, -1.87, -1.5708, 0.0])


def cartesian_rates(path, law, dt=2e-4):
    """Exact |v|, |a|, |omega|, |alpha| of the hand along the path under the law s(t)."""
    timing = Timing([path], [law], np.array([0.0, law.duration]))
    t = np.arange(0.0, law.duration, dt)
    _, _, twist, twist_rate = timing.states(t, delta=1e-7)
    return (np.linalg.norm(twist[:, :3], axis=1), np.linalg.norm(twist_rate[:, :3], axis=1),
            np.linalg.norm(twist[:, 3:], axis=1), np.linalg.norm(twist_rate[:, 3:], axis=1))


def path_of(segments, start=np.eye(4)):
    scale = LIMITS['max_linear_velocity'] / LIMITS['max_angular_velocity']
    (path,) = build_paths(start, segments, scale)
    return path


def test_a_line_runs_the_exact_trapezoid():
    # S = 0.5 m > v^2 / a: accelerate at a to v, cruise, brake: T = S / v + v / a = 2.25 s.
    path = path_of([{'type': 'line', 'position': [0.5, 0.0, 0.0]}])
    law = velocity_profile(path, LIMITS, grid_step=1e-4)
    assert law.duration == pytest.approx(0.5 / 0.25 + 0.25 / 1.0, rel=1e-3)
    speed, acceleration, _, _ = cartesian_rates(path, law)
    assert speed.max() == pytest.approx(0.25, rel=1e-9)
    assert acceleration.max() == pytest.approx(1.0, rel=1e-6)
    # Three parabolas after merging (accelerate, cruise, brake), up to the grid's snapping.
    assert len(law.breaks) - 1 <= 5
    assert_allclose(law.at_time(law.end_time)[0], [0.5], atol=1e-12)


@pytest.mark.parametrize('radius', [0.02, 0.05, 0.2])
def test_an_arc_approaches_the_centripetal_limit(radius):
    # Half circle (S = pi rho, curvature k = 1 / rho) from rest to rest. Accelerating with
    # k x + x'/2 = a (x = s-dot^2) gives x(s) = (a / k)(1 - exp(-2 k s)): at the middle,
    # s = S / 2, the peak speed is sqrt(a rho (1 - exp(-pi))) unless v caps it first.
    start = np.eye(4)
    start[:3, 3] = [radius, 0.0, 0.0]
    path = path_of([{'type': 'circle', 'centre': [0.0, 0.0, 0.0], 'axis': [0, 0, 1],
                     'position': [-radius, 0.0, 0.0]}], start)
    law = velocity_profile(path, LIMITS, grid_step=2e-4)
    speed, acceleration, _, _ = cartesian_rates(path, law)
    expected = min(0.25, np.sqrt(1.0 * radius * (1 - np.exp(-np.pi))))
    assert speed.max() == pytest.approx(expected, rel=2e-3)
    assert speed.max() <= expected * (1 + 1e-9)
    assert acceleration.max() <= 1.0 * (1 + 1e-3)
    # Centripetal acceleration v^2 / rho alone never exceeds a.
    assert (speed ** 2 / radius).max() <= 1.0 * (1 + 1e-9)


def test_rotation_limits_hold_on_a_turning_line():
    goal = poses.rotation_about_axis([0.0, 1.0, 1.0], 1.2)
    path = path_of([{'type': 'line', 'position': [0.1, 0.0, 0.0],
                     'orientation': poses.quaternion(goal)}])
    law = velocity_profile(path, LIMITS, grid_step=1e-4)
    speed, acceleration, angular, angular_acceleration = cartesian_rates(path, law)
    assert angular.max() == pytest.approx(1.0, rel=1e-3)       # the angular limit binds
    assert speed.max() <= 0.25 * (1 + 1e-9)
    assert angular.max() <= 1.0 * (1 + 1e-9)
    assert acceleration.max() <= 1.0 * (1 + 1e-3)
    assert angular_acceleration.max() <= 4.0 * (1 + 1e-3)


@pytest.fixture(scope='module')
def blended():
    arm6 = KinematicChain.from_urdf(os.path.join(FIXTURES, 'arm6.urdf'), 'base_link', 'tool0')
    start, q = poses.pose(arm6.forward(Q_START))
    corners = [start + [0.1, 0.0, 0.0], start + [0.1, -0.17, 0.0]]
    goals = [(c, q) for c in corners] + [(start + [0.2, -0.17, -0.063], q)]
    limits = {k: v for k, v in LIMITS.items() if v is not None}

    def plan(law):
        return plan_cartesian_goal(arm6, Q_START, goals, cartesian_limits=limits,
                                   blend_radius=0.03, time_law=law)
    return arm6, plan('velocity_profile'), plan('quintic')


def test_blended_corners_run_straight_parts_at_full_speed(blended):
    arm6, profiled, quintic = blended
    assert profiled.trajectory.method == 'cartesian/velocity_profile'
    assert profiled.max_position_deviation < 1e-6
    assert profiled.max_orientation_deviation < 1e-6
    dt = 1e-3
    t = np.arange(0.0, profiled.trajectory.end_time, dt)
    tips = arm6.forward(profiled.trajectory(t))[:, :3, 3]
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) / dt
    assert speed.max() == pytest.approx(0.25, rel=1e-3)
    assert speed.max() <= 0.25 * (1 + 1e-4)
    # One speed for the whole motion (its tightest blend) is much slower.
    assert profiled.trajectory.duration < 0.75 * quintic.trajectory.duration
    # Still no stop inside the motion.
    assert speed[200:-200].min() > 0.05


def test_blended_profile_respects_the_cartesian_acceleration(blended):
    arm6, profiled, _ = blended
    start = arm6.forward(Q_START)
    corners = [start[:3, 3] + [0.1, 0.0, 0.0], start[:3, 3] + [0.1, -0.17, 0.0]]
    path = path_of([{'type': 'line', 'position': corners[0], 'blend_radius': 0.03},
                    {'type': 'line', 'position': corners[1], 'blend_radius': 0.03},
                    {'type': 'line', 'position': start[:3, 3] + [0.2, -0.17, -0.063]}], start)
    law = velocity_profile(path, LIMITS, grid_step=2.5e-3)
    assert_allclose(law.duration, profiled.trajectory.duration, rtol=1e-12)
    speed, acceleration, _, _ = cartesian_rates(path, law)
    assert speed.max() <= 0.25 * (1 + 1e-9)
    assert acceleration.max() <= 1.0 * (1 + 1e-3)
