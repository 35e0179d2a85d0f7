"""The Cartesian limits on narrow blends, arcs and per-joint URDF limits, measured by FK."""

import os

import numpy as np
import pytest
from traj_node.cartesian.goal import build_paths, plan_cartesian_path
from traj_node.cartesian.robot_model import RobotModel
from traj_node.cartesian.speed_profile import velocity_profile
from traj_node.core.errors import InvalidInputError, LimitViolationError

URDF = os.path.join(os.path.dirname(__file__), os.pardir, 'urdf', 'arm6.urdf')
LIMITS = {'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
          'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0}
Q_START = np.array([0.0, -1.2, 1.5, -1.87, -1.5708, 0.0])


def corner(arm6, length, radius):
    """Two lines of ``length`` at a right angle, the corner blended with ``radius``."""
    start = arm6.forward(Q_START)
    p0 = start[:3, 3]
    return start, [{'position': (p0 + [0, length, 0]).tolist(), 'blend_radius': radius},
                   {'position': (p0 + [length, length, 0]).tolist()}]


def fk_rates(chain, trajectory, t, dt):
    """Tool positions by FK at t, their speed, acceleration and jerk by finite differences."""
    p = chain.forward(trajectory(t))[:, :3, 3]
    return [np.linalg.norm(np.diff(p, k, axis=0), axis=1) / dt ** k for k in (1, 2, 3)]


def test_a_blend_narrower_than_the_grid_is_sampled(arm6):
    # 0.1 mm window on 0.2 m segments: the 400-point grid per segment (0.5 mm apart) falls
    # outside it, so only the window's own points see its curvature.
    start, segments = corner(arm6, 0.2, 1e-4)
    path = build_paths(start, segments, 0.25)[0]
    _, curvature, _, _ = path.rate_bounds()
    # |e2 - e1| max r'' = sqrt(2) * 3 / (4 w), at the window's centre.
    assert curvature == pytest.approx(np.sqrt(2) * 0.75 / 1e-4, rel=1e-9)
    linear_third, angular_third = path.jerk_bounds()
    # |e2 - e1| max |r'''| = sqrt(2) * 3 / (2 w^2), just inside the window's edges.
    assert linear_third == pytest.approx(np.sqrt(2) * 1.5 / 1e-8, rel=1e-6)
    assert angular_third == 0.0


def test_the_default_law_keeps_the_acceleration_limit_through_a_narrow_blend(arm6):
    start, segments = corner(arm6, 0.2, 1e-4)
    result = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=LIMITS)
    dt = 1e-4
    t = np.arange(result.pose_times[0] - 0.3, result.pose_times[0] + 0.3, dt)
    speed, acceleration, _ = fk_rates(arm6, result.trajectory, t, dt)
    # Without the window's own samples the corner ran at full speed: 300 m/s^2.
    assert acceleration.max() <= LIMITS['max_linear_acceleration'] * (1 + 1e-3)
    # One speed for the motion: sqrt(a / (2 k1)) (half the acceleration for the curvature).
    assert speed.max() == pytest.approx(np.sqrt(1.0 / (2 * np.sqrt(2) * 0.75 / 1e-4)), rel=1e-2)
    # The tool stays within the blend radius of the corner plus the reported deviation.
    corner_point = start[:3, 3] + [0, 0.2, 0]
    tips = arm6.forward(result.trajectory(t))[:, :3, 3]
    off_lines = np.minimum(np.abs(tips[:, 0] - corner_point[0]),
                           np.abs(tips[:, 1] - corner_point[1]))
    near = off_lines > 2 * result.max_position_deviation + 1e-9
    assert np.linalg.norm(tips[near] - corner_point, axis=1).max() <= \
        1e-4 + result.max_position_deviation
    assert result.max_position_deviation < 1e-6


@pytest.mark.parametrize('lengths, radius', [((0.2017, 0.1301), 5e-5), ((0.2017, 0.1301), 1e-4),
                                             ((0.2, 0.2), 5e-5)])
def test_the_velocity_profile_keeps_the_acceleration_limit_through_a_narrow_blend(
        arm6, lengths, radius):
    start = arm6.forward(Q_START)
    p0 = start[:3, 3]
    segments = [{'position': (p0 + [0, lengths[0], 0]).tolist(), 'blend_radius': radius},
                {'position': (p0 + [lengths[1], lengths[0], 0]).tolist()}]
    path = build_paths(start, segments, 0.25)[0]
    law = velocity_profile(path, LIMITS, 0.25 * 0.01)
    sample = law.sample(np.linspace(0, law.duration, 200001))
    s, v, a = (x[:, 0] for x in (sample.positions, sample.velocities, sample.accelerations))
    state = path.state(s)
    ideal = np.linalg.norm(state.curvatures * (v ** 2)[:, None] + state.tangents * a[:, None],
                           axis=1)
    # Was 1.14 m/s^2 with a 50 um blend: the window fell between the interval samples.
    assert ideal.max() <= LIMITS['max_linear_acceleration'] * (1 + 1e-9)
    result = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=LIMITS,
                                 time_law='velocity_profile')
    dt = 1e-4
    t = np.arange(result.pose_times[0] - 0.2, result.pose_times[0] + 0.2, dt)
    _, acceleration, _ = fk_rates(arm6, result.trajectory, t, dt)
    assert acceleration.max() <= LIMITS['max_linear_acceleration'] * (1 + 1e-3)


@pytest.mark.parametrize('law', ['ruckig', 'quintic'])
def test_the_jerk_limit_holds_on_an_arc(arm6, law):
    p0 = arm6.forward(Q_START)[:3, 3]
    limits = dict(LIMITS, max_linear_jerk=1.0, max_angular_jerk=40.0)
    radius = 0.05
    segments = [{'type': 'circle', 'centre': (p0 + [radius, 0, 0]).tolist(), 'axis': [0, 0, 1],
                 'position': (p0 + [radius, radius, 0]).tolist()}]
    result = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=limits,
                                 time_law=law)
    dt = 5e-4
    t = np.arange(0, result.trajectory.duration, dt)
    _, acceleration, jerk = fk_rates(arm6, result.trajectory, t, dt)
    # ruckig was at 1.91 m/s^3: the curvature terms 3 p'' s' s'' + p''' s'^3 were unbounded.
    assert jerk.max() <= limits['max_linear_jerk'] * (1 + 2e-3)
    assert jerk.max() > 0.9 * limits['max_linear_jerk']     # and it is used
    assert acceleration.max() <= limits['max_linear_acceleration']


def test_the_jerk_limit_holds_through_a_blend(arm6):
    limits = dict(LIMITS, max_linear_jerk=10.0, max_angular_jerk=40.0)
    _, segments = corner(arm6, 0.15, 0.005)
    result = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=limits,
                                 time_law='ruckig')
    dt = 2e-4
    t = np.arange(0, result.trajectory.duration, dt)
    _, acceleration, jerk = fk_rates(arm6, result.trajectory, t, dt)
    assert jerk.max() <= limits['max_linear_jerk'] * (1 + 2e-3)
    assert acceleration.max() <= limits['max_linear_acceleration'] * (1 + 1e-3)


def slow_arm(continuous_wrist):
    """arm6 with every URDF velocity limit 0.05 rad/s, wrist 3 continuous without <limit>."""
    text = open(URDF, encoding='utf-8').read().replace('velocity="3.1416"', 'velocity="0.05"')
    if continuous_wrist:
        i = text.index('<joint name="wrist_3_joint" type="revolute">')
        j = text.index('</joint>', i)
        block = text[i:j].replace('type="revolute"', 'type="continuous"')
        k = block.index('<limit')
        block = block[:k] + block[block.index('/>', k) + 2:]
        text = text[:i] + block + text[j:]
    return RobotModel.from_urdf(text).chain('base_link', 'tool0')


def test_joints_with_urdf_limits_keep_them_beside_one_without(arm6):
    chain = slow_arm(continuous_wrist=True)
    assert np.isinf(chain.velocity_limits[-1])
    p0 = arm6.forward(Q_START)[:3, 3]
    goal = [{'position': (p0 + [0.1, -0.1, -0.05]).tolist()}]
    # The limited joints' 0.05 rad/s still holds (it was dropped for every joint).
    with pytest.raises(LimitViolationError, match="joint 'elbow_joint'.*limit is 0.05"):
        plan_cartesian_path(chain, Q_START, goal, cartesian_limits=LIMITS)
    result = plan_cartesian_path(chain, Q_START, goal, cartesian_limits=LIMITS,
                                 scale_infeasible_timing=True)
    peaks = np.abs(result.trajectory.sample(
        np.linspace(0, result.trajectory.duration, 4001)).velocities).max(axis=0)
    assert peaks[:5].max() <= 0.05 * (1 + 1e-6)
    assert peaks[:5].max() > 0.04


@pytest.mark.parametrize('value, message', [
    (np.nan, 'singularity_threshold is nan: must be finite and >= 0'),
    (-1.0, 'singularity_threshold is -1.0: must be finite and >= 0'),
    ('0.001', "singularity_threshold is '0.001': must be a number"),
])
def test_a_singularity_threshold_that_disables_the_check_is_refused(arm6, value, message):
    p0 = arm6.forward(Q_START)[:3, 3]
    with pytest.raises(InvalidInputError, match=message):
        plan_cartesian_path(arm6, Q_START, [{'position': (p0 + [0, 0.05, 0]).tolist()}],
                            cartesian_limits=LIMITS, singularity_threshold=value)


@pytest.mark.parametrize('value', ['false', 'no', 1, None])
def test_track_orientation_must_be_a_boolean(arm6, value):
    p0 = arm6.forward(Q_START)[:3, 3]
    segments = [{'position': (p0 + [0, 0.05, 0]).tolist()}]
    if value is None:       # the default: six joints follow the orientation
        plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=LIMITS,
                            track_orientation=value)
        return
    with pytest.raises(InvalidInputError, match=f'track_orientation is {value!r}: must be '
                                                'true or false'):
        plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=LIMITS,
                            track_orientation=value)


@pytest.mark.parametrize('law', ['ruckig', 'quintic'])
def test_the_angular_jerk_limit_holds_through_a_blend_that_turns_the_tool(arm6, law):
    # Two 0.15 m lines, the tool turning 0.3 rad about z on the first, a 5 mm blend between:
    # the angular jerk peaks at the window's edges, where a difference stencil reaching out
    # of the window read half of it (the tool reached 1.023-1.025 x the limit by FK).
    from scipy.spatial.transform import Rotation

    start = arm6.forward(Q_START)
    p0, r0 = start[:3, 3], start[:3, :3]
    turned = Rotation.from_matrix(Rotation.from_euler('z', 0.3).as_matrix() @ r0).as_quat()
    segments = [{'position': (p0 + [0, 0.15, 0]).tolist(), 'orientation': turned.tolist(),
                 'blend_radius': 0.005},
                {'position': (p0 + [0.15, 0.15, 0]).tolist(),
                 'orientation': Rotation.from_matrix(r0).as_quat().tolist()}]
    limits = dict(LIMITS, max_linear_jerk=1000.0, max_angular_jerk=20.0)
    result = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=limits,
                                 time_law=law)
    dt = 2e-4
    t = np.arange(0.0, result.trajectory.duration, dt)
    rotations = arm6.forward(result.trajectory(t))[:, :3, :3]
    omega = Rotation.from_matrix(np.einsum('kij,klj->kil', rotations[1:], rotations[:-1]))
    omega = omega.as_rotvec() / dt
    jerk = np.linalg.norm(np.diff(omega, 2, axis=0), axis=1) / dt ** 2
    assert jerk.max() <= 20.0 * 1.005  # within the finite differences' resolution


def test_a_blend_too_small_for_the_path_parameter_is_refused(arm6):
    # 1e-12 m between two 1 m lines (a 2 m path: 2e-9 m at least): its difference steps
    # would round to nothing (the angular bound came out NaN and was dropped).
    start, segments = corner(arm6, 1.0, 1e-12)
    with pytest.raises(InvalidInputError, match=r'^segments\[0\]\.blend_radius is 1e-12 m: '
                                                r'below 2e-09 m, a corner this sharp'):
        build_paths(start, segments, 0.25)
