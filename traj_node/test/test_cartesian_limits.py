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


def motion_rates(chain, trajectory, dt):
    """:func:`fk_rates` over the whole motion, every ``dt`` from its start."""
    return fk_rates(chain, trajectory, np.arange(0, trajectory.duration, dt), dt)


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
    _, acceleration, jerk = motion_rates(arm6, result.trajectory, 5e-4)
    # ruckig was at 1.91 m/s^3: the curvature terms 3 p'' s' s'' + p''' s'^3 were unbounded.
    assert jerk.max() <= limits['max_linear_jerk'] * (1 + 2e-3)
    assert jerk.max() > 0.9 * limits['max_linear_jerk']     # and it is used
    assert acceleration.max() <= limits['max_linear_acceleration']


@pytest.mark.parametrize('law, radius', [('ruckig', 0.005), ('quintic', 0.001)])
def test_the_jerk_limit_holds_through_a_blend(arm6, law, radius):
    limits = dict(LIMITS, max_linear_jerk=10.0, max_angular_jerk=40.0)
    _, segments = corner(arm6, 0.15, radius)
    result = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=limits,
                                 time_law=law)
    _, acceleration, jerk = motion_rates(arm6, result.trajectory, 2e-4)
    assert jerk.max() <= limits['max_linear_jerk'] * (1 + 2e-3)
    assert acceleration.max() <= limits['max_linear_acceleration'] * (1 + 1e-3)
    # Inside the Hermite pieces (quintic, 1 mm: 1.029 x the limit, between the points the
    # commanded rates were checked at).
    linear, _ = piece_jerks(arm6, result.trajectory)
    assert linear <= limits['max_linear_jerk'] * (1 + 2e-3)


@pytest.mark.parametrize('chunk', [1, 7, 5000])
def test_the_commanded_rates_checked_in_chunks_give_the_same_factor(arm6, monkeypatch, chunk):
    """
    Check that checking the pieces a chunk at a time finds the factor of checking them at once.

    On a 1 mm blend's plan run 25 % fast (every rate above its limit somewhere), with chunks
    of one piece, of a few and of more than the plan has (about 3400), against one chunk of
    every piece.
    """
    from traj_node.cartesian import goal

    limits = goal.cartesian_limit_values(dict(LIMITS, max_linear_jerk=10.0,
                                              max_angular_jerk=40.0))
    _, segments = corner(arm6, 0.15, 0.001)
    fast = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=limits,
                               time_law='quintic').trajectory.time_scaled(0.8)
    monkeypatch.setattr(goal, 'RATE_CHUNK', len(fast.breaks))
    whole = goal._commanded_time_scale(arm6, fast, limits, True, True)
    monkeypatch.setattr(goal, 'RATE_CHUNK', chunk)
    assert 7 < len(fast.breaks) - 1 < 5000   # the chunks: within the plan, and beyond it
    assert goal._commanded_time_scale(arm6, fast, limits, True, True) == whole
    assert whole > 1.2   # the jerk, 1 / 0.8^3 = 1.95 x as high: 1.25 x slower at least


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


def piece_jerks(chain, trajectory, dt=1e-4, count=33):
    r"""
    Return the peak linear and angular tool jerk by FK differences inside every Hermite piece.

    The joint trajectory's jerk jumps at its knots: a stencil across a knot averages the two
    sides (5 % below the peak at 2e-4 s). Here each stencil lies within one piece: four FK
    poses :math:`c + (-1.5, -0.5, 0.5, 1.5) \, dt` give three velocities (the rotation
    vector of :math:`R_{k+1} R_k^T` over dt, in the base frame) and their second difference,
    at ``count`` centres c from one end of the piece to the other. Against the chain rule on
    the pieces' polynomials, a peak inside a piece reads within 1e-3 below (the centres
    1/32 of a piece apart) and 2e-4 above (the FK's rounding over dt^3; at 2.5e-5 s it is
    1.6e-3).
    """
    from scipy.spatial.transform import Rotation

    start, end = trajectory.breaks[:-1], trajectory.breaks[1:]
    step = np.minimum(dt, (end - start) / 8)[:, None, None]
    fractions = np.linspace(0.0, 1.0, count)[None, :, None]
    centres = start[:, None, None] + 1.5 * step + (end - start)[:, None, None] * fractions \
        - 3 * step * fractions
    tips = chain.forward(trajectory((centres + step * np.array([-1.5, -0.5, 0.5, 1.5])).ravel()))
    tips = tips.reshape(len(start), count, 4, 4, 4)
    linear = np.diff(tips[..., :3, 3], 1, axis=2) / step[..., None]
    rotations = tips[..., :3, :3]
    relative = np.einsum('...kij,...klj->...kil', rotations[:, :, 1:], rotations[:, :, :-1])
    angular = Rotation.from_matrix(relative.reshape(-1, 3, 3)).as_rotvec()
    angular = angular.reshape(linear.shape) / step[..., None]
    return [float(np.max(np.linalg.norm(np.diff(v, 2, axis=2)[:, :, 0], axis=-1)
                         / step[..., 0] ** 2)) for v in (linear, angular)]


def turning_blend(arm6, radius):
    """Two 0.15 m lines, the tool turning 0.3 rad about z on the first, blended by radius."""
    from scipy.spatial.transform import Rotation

    start = arm6.forward(Q_START)
    p0, r0 = start[:3, 3], start[:3, :3]
    turned = Rotation.from_matrix(Rotation.from_euler('z', 0.3).as_matrix() @ r0).as_quat()
    return [{'position': (p0 + [0, 0.15, 0]).tolist(), 'orientation': turned.tolist(),
             'blend_radius': radius},
            {'position': (p0 + [0.15, 0.15, 0]).tolist(),
             'orientation': Rotation.from_matrix(r0).as_quat().tolist()}]


@pytest.mark.parametrize('law', ['ruckig', 'quintic'])
@pytest.mark.parametrize('radius', [0.002, 0.005])
def test_the_angular_jerk_limit_holds_through_a_blend_that_turns_the_tool(arm6, law, radius):
    # The angular jerk peaks at the window's edges, where a difference stencil reaching out
    # of the window read half of it (the tool reached 1.023-1.025 x the limit by FK). With
    # 2 mm and quintic, a Hermite piece across the window's far edge, where the path's jerk
    # jumps, peaked at 1.0088 x the limit between the points the commanded rates were checked
    # at.
    limits = dict(LIMITS, max_linear_jerk=1000.0, max_angular_jerk=20.0)
    result = plan_cartesian_path(arm6, Q_START, turning_blend(arm6, radius),
                                 cartesian_limits=limits, time_law=law)
    _, angular = piece_jerks(arm6, result.trajectory)
    # The commanded rates may exceed a limit by goal.RATE_TOLERANCE (1e-3); the measurement
    # reads at most 2e-4 high.
    assert angular <= 20.0 * (1 + 2e-3)
    assert angular > 0.95 * 20.0     # and it is used


@pytest.mark.parametrize('law', ['ruckig', 'quintic'])
def test_a_blend_is_followed_without_slowing_its_time_law(arm6, law):
    # The tool jerk jumps at each edge of a blend window; a quintic Hermite piece across an
    # edge overshot the path's jerk by several per cent, and the whole motion was slowed for
    # it (8 % longer with ruckig: 14.00 s for 12.90 s) and left the path by 6e-9 m. With a
    # knot at each edge the pieces follow the time law as planned.
    from traj_node.cartesian.goal import _jerk_limited, _path_limits
    from traj_node.cartesian.timelaw import plan_time_law

    limits = dict(LIMITS, max_linear_jerk=1000.0, max_angular_jerk=20.0)
    segments = turning_blend(arm6, 0.002)
    path = build_paths(arm6.forward(Q_START), segments, 0.25)[0]
    v, a, j = _path_limits(path, limits)
    planned = _jerk_limited(path, plan_time_law(path.length, max_velocity=v,
                                                max_acceleration=a, max_jerk=j, law=law),
                            limits)
    result = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=limits,
                                 time_law=law)
    assert result.trajectory.duration == pytest.approx(planned.duration, rel=1e-9)
    assert result.max_position_deviation < 1e-10
    assert result.max_orientation_deviation < 2e-9


def test_the_commanded_jerk_check_finds_a_peak_between_its_points(arm6):
    # One 10 ms quintic piece turning the last joint only: the tool's angular jerk is the
    # joint's, 20 (1 - 4 (x - 3/8)^2) rad/s^3 at the fraction x, 20 at x = 3/8 and 18.75 at
    # the checked points 1/4 and 1/2 (the check read 18.75 against the 19 limit: no slowing).
    from numpy.polynomial import Polynomial
    from traj_node.cartesian.goal import _commanded_time_scale, cartesian_limit_values
    from traj_node.core import Trajectory

    h, peak, limit = 0.01, 20.0, 19.0
    jerk = peak * (1 - 4 * (Polynomial([0.0, 1.0 / h]) - 0.375) ** 2)
    angle = jerk.integ(3)
    q = np.tile(Q_START, (2, 1))
    qd, qdd = np.zeros((2, 6)), np.zeros((2, 6))
    q[1, 5] += angle(h)
    qd[1, 5], qdd[1, 5] = angle.deriv(1)(h), angle.deriv(2)(h)
    trajectory = Trajectory.from_hermite([0.0, h], q, qd, qdd, joint_names=arm6.joint_names)
    limits = cartesian_limit_values(dict(LIMITS, max_linear_jerk=1000.0,
                                         max_angular_jerk=limit))
    factor = _commanded_time_scale(arm6, trajectory, limits, True, True)
    # Slowed by the cube root of the peak's excess (and the 1e-3 margin): then at the limit.
    assert factor == pytest.approx(np.cbrt(peak / limit * (1 + 1e-3)), rel=1e-6)


def test_a_blend_too_small_for_the_path_parameter_is_refused(arm6):
    # 1e-12 m between two 1 m lines (a 2 m path: 2e-9 m at least): its difference steps
    # would round to nothing (the angular bound came out NaN and was dropped).
    start, segments = corner(arm6, 1.0, 1e-12)
    with pytest.raises(InvalidInputError, match=r'^segments\[0\]\.blend_radius is 1e-12 m: '
                                                r'below 2e-09 m, a corner this sharp'):
        build_paths(start, segments, 0.25)
