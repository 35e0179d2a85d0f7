"""Cartesian goals with IK in the loop: lines, arcs, blends, time laws, failures."""

import importlib.util
import pickle
import re

import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.cartesian import poses
from traj_node.cartesian.goal import plan_cartesian_goal, plan_cartesian_path
from traj_node.cartesian.ik import planar_2r_ik
from traj_node.cartesian.timelaw import plan_time_law
from traj_node.core.errors import InvalidInputError, KinematicsError, LimitViolationError
from traj_node.core.limits import check_limits
from traj_node.core.request import Limits

LIMITS = {'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
          'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0}
Q_START = np.array([0.0, -1.2, 1.5, -1.87, -1.5708, 0.0])


def start_pose(chain, q):
    return poses.pose(chain.forward(q))


def tip_rates(chain, trajectory, dt=1e-3):
    """Linear and angular tip speed by finite differences of FK on a fine grid."""
    t = np.arange(trajectory.start_time, trajectory.end_time, dt)
    T = chain.forward(trajectory(t))
    linear = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1) / dt
    relative = np.einsum('tji,tjk->tik', T[:-1, :3, :3], T[1:, :3, :3])
    angular = np.array([poses.axis_angle(R)[1] for R in relative]) / dt
    return linear, angular


@pytest.fixture(scope='module')
def line_result(arm6):
    position, q = start_pose(arm6, Q_START)
    goal_rotation = poses.rotation_matrix(q) @ poses.rotation_about_axis([0.3, -0.2, 1.0], 0.4)
    goal = (position + [0.12, -0.15, -0.08], poses.quaternion(goal_rotation))
    return plan_cartesian_goal(arm6, Q_START, [goal], cartesian_limits=LIMITS), goal


def test_straight_line_on_the_six_axis_arm_stays_on_the_line(arm6, line_result):
    result, (goal_position, goal_orientation) = line_result
    assert result.max_position_deviation < 1e-6
    assert result.max_orientation_deviation < 1e-6
    # The IK samples themselves are on the line and turn about one axis.
    start, start_q = start_pose(arm6, Q_START)
    direction = (goal_position - start) / np.linalg.norm(goal_position - start)
    offsets = result.tip_positions - start
    off_line = offsets - np.outer(offsets @ direction, direction)
    assert np.abs(off_line).max() < 1e-9
    assert_allclose(result.tip_positions[-1], goal_position, atol=1e-9)
    assert poses.orientation_error(result.tip_orientations[-1], goal_orientation) < 1e-9
    # Starts at rest at the start positions, ends at rest.
    p, v, a, _ = result.trajectory.at_time(0.0)
    assert_allclose(p, Q_START, atol=0)
    assert_allclose(v, 0.0, atol=1e-12)
    _, v_end, _, _ = result.trajectory.at_time(result.trajectory.end_time)
    assert_allclose(v_end, 0.0, atol=1e-9)
    assert result.trajectory.joint_names == arm6.joint_names
    assert len(result.t) == len(result.tip_positions) == len(result.tip_orientations)
    assert_allclose(np.diff(result.t)[:-1], 0.01, rtol=1e-9)


def test_line_respects_the_cartesian_limits(arm6, line_result):
    result, _ = line_result
    linear, angular = tip_rates(arm6, result.trajectory)
    assert linear.max() <= LIMITS['max_linear_velocity'] * (1 + 1e-3)
    assert angular.max() <= LIMITS['max_angular_velocity'] * (1 + 1e-3)
    # The translation (0.21 m) dominates: the speed reaches the limit's quintic peak share.
    assert linear.max() > 0.9 * LIMITS['max_linear_velocity']
    linear_acceleration = np.abs(np.diff(linear)) / 1e-3
    assert linear_acceleration.max() <= LIMITS['max_linear_acceleration'] * 1.01


def test_mittal_rrp_line_reaches_the_final_joint_values(rrp):
    q_start = [np.radians(60), np.radians(45), 0.30]
    final = rrp.forward([np.radians(50), np.radians(25), 0.10])
    result = plan_cartesian_goal(rrp, q_start, [poses.pose(final)], cartesian_limits=LIMITS,
                                 time_law='cubic')
    q_end = result.trajectory.at_time(result.trajectory.end_time)[0]
    assert_allclose(q_end, [np.radians(50), np.radians(25), 0.10], atol=1e-9)
    assert result.max_position_deviation < 1e-6
    # Position only on a 3-DoF arm: the orientation is the arm's, not the interpolated one.
    assert result.max_orientation_deviation > 1e-3


def test_niku_two_link_line_matches_the_analytic_ik(planar):
    q_a = np.radians([20.0, 30.0])
    q_b = np.radians([40.0, 80.0])
    goal = poses.pose(planar.forward(q_b))
    result = plan_cartesian_goal(planar, q_a, [goal], cartesian_limits=LIMITS)
    samples = result.trajectory(result.t)
    analytic = planar_2r_ik(result.tip_positions[:, 0], result.tip_positions[:, 1], 0.5, 0.5)
    assert_allclose(samples, analytic, atol=1e-9)
    assert_allclose(samples[-1], q_b, atol=1e-9)
    assert result.max_position_deviation < 1e-6


def test_arc_samples_lie_on_the_circle(arm6):
    start, _ = start_pose(arm6, Q_START)
    interim = start + [0.08, -0.08, 0.0]
    end = start + [0.16, 0.0, 0.0]
    result = plan_cartesian_path(arm6, Q_START, [{'type': 'circle', 'interim': interim,
                                                  'position': end}], cartesian_limits=LIMITS)
    centre = start + [0.08, 0.0, 0.0]   # the circumcentre of the three points, radius 0.08 m
    assert_allclose(np.linalg.norm(result.tip_positions - centre, axis=1), 0.08, atol=1e-9)
    assert_allclose(result.tip_positions[:, 2], start[2], atol=1e-9)
    assert result.max_position_deviation < 5e-6
    assert result.path_length == pytest.approx(np.pi * 0.08)
    # Through the interim point: the farthest sample from the chord is at the interim.
    assert np.min(np.linalg.norm(result.tip_positions - interim, axis=1)) < 0.0025
    linear, _ = tip_rates(arm6, result.trajectory)
    assert linear.max() <= LIMITS['max_linear_velocity'] * (1 + 1e-3)


def test_full_circle_about_a_centre(arm6):
    start, _ = start_pose(arm6, Q_START)
    centre = start + [0.05, 0.0, 0.0]
    result = plan_cartesian_path(arm6, Q_START, [{'type': 'circle', 'centre': centre,
                                                  'axis': [0, 0, 1], 'position': start}],
                                 cartesian_limits=LIMITS, period_s=0.02)
    assert_allclose(np.linalg.norm(result.tip_positions - centre, axis=1), 0.05, atol=1e-9)
    assert result.path_length == pytest.approx(2 * np.pi * 0.05)
    assert_allclose(result.tip_positions[-1], start, atol=1e-9)


def test_blended_sequence_never_stops_and_stays_within_the_blend_radius(arm6):
    start, q = start_pose(arm6, Q_START)
    corners = [start + [0.1, 0.0, 0.0], start + [0.1, -0.12, 0.0]]
    goal = start + [0.2, -0.12, -0.05]
    radius = 0.03
    result = plan_cartesian_goal(arm6, Q_START, [(c, q) for c in corners] + [(goal, q)],
                                 cartesian_limits=LIMITS, blend_radius=radius)
    assert result.max_position_deviation < 1e-5
    dt = 1e-3
    t = np.arange(0, result.trajectory.end_time, dt)
    tips = arm6.forward(result.trajectory(t))[:, :3, 3]
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) / dt
    # One motion: no stop anywhere between the first and the last blend.
    near_corner = [np.argmin(np.linalg.norm(tips - c, axis=1)) for c in corners]
    assert speed[near_corner[0] - 100:near_corner[1] + 100].min() > 0.05
    assert len(result.trajectory.breaks) - 1 == len(result.t) - 1
    for corner in corners:
        distance = np.linalg.norm(tips - corner, axis=1)
        # The path cuts the corner inside its blend sphere (never through the corner).
        assert 0.2 * radius < distance.min() < radius
        near = distance < radius * 1.2
        off_polyline = np.linalg.norm(np.cross(tips[near] - corner, corners[1] - corners[0]),
                                      axis=1)
        assert off_polyline.max() > 1e-3
    linear, _ = tip_rates(arm6, result.trajectory)
    assert linear.max() <= LIMITS['max_linear_velocity'] * (1 + 1e-3)
    # The blend is C2 (smoothstep ramps): the joint jerk stays moderate through the corners.
    check_limits(result.trajectory, Limits.create(arm6.joint_names, max_jerk=30.0))


def test_unblended_corners_stop(arm6):
    start, q = start_pose(arm6, Q_START)
    result = plan_cartesian_goal(arm6, Q_START, [(start + [0.05, 0, 0], q),
                                                 (start + [0.05, -0.05, 0], q)],
                                 cartesian_limits=LIMITS)
    corner_time = result.t[np.argmin(np.linalg.norm(
        result.tip_positions - (start + [0.05, 0, 0]), axis=1))]
    _, v, _, _ = result.trajectory.at_time(corner_time)
    assert_allclose(v, 0.0, atol=1e-9)


@pytest.mark.parametrize('law', ['cubic', 'quintic', 'lspb', 'ruckig', 'velocity_profile',
                                 'jerk_limited_profile'])
def test_every_time_law_plans_the_line(arm6, law):
    if law == 'lspb' and importlib.util.find_spec('traj_node.core.lspb') is None:
        pytest.skip('core lspb method not installed yet')
    start, q = start_pose(arm6, Q_START)
    limits = dict(LIMITS, max_linear_jerk=8.0, max_angular_jerk=30.0)
    result = plan_cartesian_goal(arm6, Q_START, [(start + [0.1, 0.05, -0.05], q)],
                                 cartesian_limits=limits, time_law=law)
    assert result.trajectory.method == f'cartesian/{law}'
    assert result.max_position_deviation < 1e-5
    linear, _ = tip_rates(arm6, result.trajectory)
    assert linear.max() <= LIMITS['max_linear_velocity'] * (1 + 1e-3)


def test_time_law_from_a_moving_start():
    law = plan_time_law(0.3, max_velocity=0.25, max_acceleration=1.0, law='quintic',
                        start_velocity=0.2)
    s, v, a, _ = law.at_time(0.0)
    assert_allclose([s[0], v[0], a[0]], [0.0, 0.2, 0.0], atol=1e-15)
    assert_allclose(law.at_time(law.end_time)[:2], [[0.3], [0.0]], atol=1e-12)
    check_limits(law, Limits.create(['s'], max_velocity=0.25, max_acceleration=1.0))
    ruckig = plan_time_law(0.3, max_velocity=0.25, max_acceleration=1.0, max_jerk=10.0,
                           law='ruckig', start_velocity=0.2)
    assert_allclose(ruckig.at_time(0.0)[1], [0.2], atol=1e-12)
    with pytest.raises(InvalidInputError, match='start path velocity is 0.5: must be in'):
        plan_time_law(0.3, max_velocity=0.25, max_acceleration=1.0, start_velocity=0.5)


def test_quintic_time_law_is_the_shortest_within_the_limits():
    law = plan_time_law(0.5, max_velocity=0.25, max_acceleration=1.0, law='quintic')
    # T = max(15/8 * S / v, sqrt(10 / sqrt(3) * S / a)) = max(3.75, 1.699) s.
    assert law.duration == pytest.approx(3.75, rel=1e-9)


def test_unreachable_goal_names_the_sample_and_pose(arm6):
    start, q = start_pose(arm6, Q_START)
    with pytest.raises(KinematicsError, match=r'sample \d+ \(t = .* s\) is unreachable: '
                                              r'position \[.*\], orientation \[.*\]') as info:
        plan_cartesian_goal(arm6, Q_START, [(start + [-0.6, 0.0, 0.0], q)],
                            cartesian_limits=LIMITS)
    assert info.value.sample > 0 and info.value.kind == 'unreachable'
    position, orientation = info.value.pose
    assert np.linalg.norm(position) > 0.9   # beyond the 0.82 m reach along that line


def test_singular_goal_is_rejected(planar):
    # Stretching the 2R arm straight (distance = l1 + l2) ends in the elbow singularity.
    q_start = np.radians([0.0, 90.0])
    with pytest.raises(KinematicsError, match=r'sample \d+ .* is singular: .* smallest '
                                              r'singular value') as info:
        plan_cartesian_goal(planar, q_start, [([0.0, 1.0, 0.0], [0, 0, 0, 1])],
                            cartesian_limits=LIMITS)
    assert info.value.sample is not None and info.value.kind == 'singular'


def test_branch_flip_is_rejected(planar):
    q_a = np.radians([20.0, 30.0])
    goal = poses.pose(planar.forward(np.radians([40.0, 80.0])))

    def elbow_switching_ik(target, seed, sample):
        elbow = 'positive' if sample < 10 else 'negative'
        return planar_2r_ik(target[0, 3], target[1, 3], 0.5, 0.5, elbow=elbow)

    with pytest.raises(KinematicsError, match=r'sample 10 .* flips the IK branch: .* joint '
                                              r"'beta' jumps") as info:
        plan_cartesian_goal(planar, q_a, [goal], cartesian_limits=LIMITS, ik=elbow_switching_ik)
    # The kind survives the trip back from a planning worker (pickled with the attributes).
    copy = pickle.loads(pickle.dumps(info.value))
    assert (copy.kind, copy.sample, str(copy)) == ('branch_flip', 10, str(info.value))


def test_a_solver_that_answers_nan_is_an_unreachable_sample(planar):
    """A custom IK that returns NaN (no solution) stops the plan there, named unreachable."""
    q_a = np.radians([20.0, 30.0])
    goal = poses.pose(planar.forward(np.radians([40.0, 80.0])))

    def failing_ik(target, seed, sample):
        if sample < 5:
            return planar_2r_ik(target[0, 3], target[1, 3], 0.5, 0.5)
        return np.full(2, np.nan)

    with pytest.raises(KinematicsError, match=r'sample 5 .* is unreachable: .*IK residual '
                                              r'nan') as info:
        plan_cartesian_goal(planar, q_a, [goal], cartesian_limits=LIMITS, ik=failing_ik)
    assert (info.value.kind, info.value.sample) == ('unreachable', 5)


def test_joint_limits_reject_or_stretch(arm6):
    start, q = start_pose(arm6, Q_START)
    goal = [(start + [0.12, -0.15, -0.08], q)]
    slow = {'max_velocity': 0.2}
    with pytest.raises(LimitViolationError, match=r"velocity of joint '\w+' reaches .* limit "
                                                  r'is 0.2'):
        plan_cartesian_goal(arm6, Q_START, goal, cartesian_limits=LIMITS, joint_limits=slow)
    fast = plan_cartesian_goal(arm6, Q_START, goal, cartesian_limits=LIMITS)
    result = plan_cartesian_goal(arm6, Q_START, goal, cartesian_limits=LIMITS,
                                 joint_limits=slow, scale_infeasible_timing=True)
    check_limits(result.trajectory, Limits.create(arm6.joint_names, max_velocity=0.2))
    assert result.trajectory.duration > fast.trajectory.duration
    assert result.max_position_deviation < 1e-6
    with pytest.raises(InvalidInputError, match=r'^joint_limits\.bogus is not a limit \(known: '
                                                'max_acceleration, max_jerk, '):
        plan_cartesian_goal(arm6, Q_START, goal, cartesian_limits=LIMITS,
                            joint_limits={'bogus': 1.0})
    # Every keyword of Limits.create is one, the scalings too.
    scaled = plan_cartesian_goal(arm6, Q_START, goal, cartesian_limits=LIMITS,
                                 joint_limits=dict(slow, scaling_velocity=0.5),
                                 scale_infeasible_timing=True)
    assert scaled.trajectory.duration > result.trajectory.duration


def test_a_stretch_slows_the_solved_joint_path_without_solving_the_ik_again(arm6, monkeypatch):
    from traj_node.cartesian import goal as goal_module

    start, q = start_pose(arm6, Q_START)
    goal = [(start + [0.12, -0.15, -0.08], q)]
    fast = plan_cartesian_goal(arm6, Q_START, goal, cartesian_limits=LIMITS)
    calls = []
    solve = goal_module.solve_samples
    monkeypatch.setattr(goal_module, 'solve_samples',
                        lambda *args, **kwargs: calls.append(1) or solve(*args, **kwargs))
    slow = plan_cartesian_goal(arm6, Q_START, goal, cartesian_limits=LIMITS,
                               joint_limits={'max_velocity': 0.2},
                               scale_infeasible_timing=True)
    assert len(calls) == 1
    factor = slow.trajectory.duration / fast.trajectory.duration
    assert factor > 1.5
    # The same joint path at factor times the time, its rates divided by the factor.
    np.testing.assert_allclose(slow.trajectory.breaks, fast.trajectory.breaks * factor,
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(slow.t, fast.t * factor, rtol=1e-12, atol=1e-12)
    at_fast, at_slow = fast.trajectory.sample(fast.t), slow.trajectory.sample(slow.t)
    p_fast, v_fast, a_fast = at_fast.positions, at_fast.velocities, at_fast.accelerations
    p_slow, v_slow, a_slow = at_slow.positions, at_slow.velocities, at_slow.accelerations
    np.testing.assert_allclose(p_slow, p_fast, atol=1e-12)
    np.testing.assert_allclose(v_slow * factor, v_fast, atol=1e-11)
    np.testing.assert_allclose(a_slow * factor ** 2, a_fast, atol=1e-10)
    # The same curves in joint space: the path deviation is the fast plan's.
    assert slow.max_position_deviation == pytest.approx(fast.max_position_deviation,
                                                        rel=1e-6, abs=1e-12)
    np.testing.assert_allclose(slow.pose_times, fast.pose_times * factor, rtol=1e-9)
    check_limits(slow.trajectory, Limits.create(arm6.joint_names, max_velocity=0.2))


@pytest.mark.parametrize('limits, message', [
    ({k: v for k, v in LIMITS.items() if k != 'max_angular_velocity'},
     'limits.max_angular_velocity is missing'),
    (dict(LIMITS, max_linear_speed=1.0), 'limits.max_linear_speed is not a Cartesian limit'),
    (dict(LIMITS, max_linear_velocity=-1.0),
     r'^limits.max_linear_velocity is -1: must be in \[1e-09, 1e\+09\] \(m or rad, per '
     r's\^k\)$'),
    (dict(LIMITS, max_linear_velocity=1e300),
     r'^limits.max_linear_velocity is 1e\+300: must be in'),
    (dict(LIMITS, max_angular_velocity=1e-300),
     r'^limits.max_angular_velocity is 1e-300: must be'),
    (dict(LIMITS, max_linear_jerk=1e-12), r'^limits.max_linear_jerk is 1e-12: must be in'),
])
def test_bad_cartesian_limits(arm6, limits, message):
    start, q = start_pose(arm6, Q_START)
    with pytest.raises(InvalidInputError, match=message):
        plan_cartesian_goal(arm6, Q_START, [(start + [0.1, 0, 0], q)], cartesian_limits=limits)


def test_bad_requests_name_the_field(arm6):
    start, q = start_pose(arm6, Q_START)
    with pytest.raises(InvalidInputError, match=r'segments\[0\]: the pose .* equals the '
                                                'previous pose'):
        plan_cartesian_goal(arm6, Q_START, [(start, q)], cartesian_limits=LIMITS)
    with pytest.raises(InvalidInputError, match='period_s is 0.0: must be > 0'):
        plan_cartesian_goal(arm6, Q_START, [(start + 0.1, q)], cartesian_limits=LIMITS,
                            period_s=0.0)
    with pytest.raises(InvalidInputError, match="time_law is 'sine'"):
        plan_cartesian_goal(arm6, Q_START, [(start + 0.1, q)], cartesian_limits=LIMITS,
                            time_law='sine')
    with pytest.raises(InvalidInputError, match=r'start_positions has shape \(5,\)'):
        plan_cartesian_goal(arm6, Q_START[:5], [(start + 0.1, q)], cartesian_limits=LIMITS)
    beyond = np.array(Q_START, dtype=float)
    beyond[0] = 2 * np.pi + 1e-6  # the URDF's upper limit, plus more than the rounding slack
    with pytest.raises(InvalidInputError, match=(
            f"start_positions position of joint '{arm6.joint_names[0]}' is 6.28319: beyond "
            r'its position limits \[-6.28319, 6.28319\]')):
        plan_cartesian_goal(arm6, beyond, [(start + 0.1, q)], cartesian_limits=LIMITS)
    beyond[0] = 2 * np.pi + 1e-10  # within the slack: a start at the bound is accepted
    start_at_bound, _ = start_pose(arm6, beyond)
    plan_cartesian_goal(arm6, beyond, [(start_at_bound + [0.05, 0, 0], q)],
                        cartesian_limits=LIMITS)
    with pytest.raises(InvalidInputError, match=r'segments\[1\].blend_radius is 0.02: the '
                                                'last segment has no corner'):
        plan_cartesian_path(arm6, Q_START, [{'position': start + 0.05},
                                            {'position': start + 0.1, 'blend_radius': 0.02}],
                            cartesian_limits=LIMITS)
    with pytest.raises(InvalidInputError, match='blend zones of its corners .* overlap'):
        plan_cartesian_goal(arm6, Q_START, [(start + [0.05, 0, 0], q),
                                            (start + [0.05, 0.03, 0], q),
                                            (start + [0.0, 0.03, 0], q)],
                            cartesian_limits=LIMITS, blend_radius=0.02)


def test_pure_rotation_about_the_tool_point(arm6):
    position, q = start_pose(arm6, Q_START)
    turned = poses.rotation_matrix(q) @ poses.rotation_about_axis([1.0, 0.0, 0.0], 0.6)
    result = plan_cartesian_goal(arm6, Q_START, [(position, poses.quaternion(turned))],
                                 cartesian_limits=LIMITS)
    assert_allclose(result.tip_positions, np.tile(position, (len(result.t), 1)), atol=1e-9)
    assert result.max_orientation_deviation < 1e-6
    linear, angular = tip_rates(arm6, result.trajectory)
    assert angular.max() <= LIMITS['max_angular_velocity'] * (1 + 1e-3)
    # Rotation dominates the path parameter: the quintic peak uses the angular limit.
    assert angular.max() > 0.9 * LIMITS['max_angular_velocity']
    assert linear.max() < 1e-5


def test_goal_beyond_a_prismatic_limit_is_unreachable(rrp):
    q_start = [0.3, 0.4, 0.3]
    far = rrp.forward([0.3, 0.4, 0.3])[:3, 3] * (0.6 / 0.3)   # d3 would be 0.6 > 0.5
    with pytest.raises(KinematicsError, match=r'sample \d+ .* is unreachable: .*\(joint '
                                              r'limits respected\)'):
        plan_cartesian_goal(rrp, q_start, [(far, [0, 0, 0, 1])], cartesian_limits=LIMITS)


def test_cartesian_core_imports_neither_rclpy_nor_matplotlib():
    import subprocess
    import sys

    code = ('import sys, traj_node.cartesian.goal, traj_node.tools.cartesian_cli; '
            "print('rclpy' in sys.modules, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out.split() == ['False', 'False']


def test_ruckig_time_law_names_the_missing_cartesian_jerk_limit(arm6):
    start, q = start_pose(arm6, Q_START)
    turned = poses.quaternion(poses.rotation_matrix(q)
                              @ poses.rotation_about_axis([1.0, 0.0, 0.0], 0.3))
    with pytest.raises(InvalidInputError, match='^limits.max_linear_jerk is missing: time_law '
                                                "'ruckig' needs it"):
        plan_cartesian_goal(arm6, Q_START, [(start + [0.1, 0, 0], q)],
                            cartesian_limits=LIMITS, time_law='ruckig')
    # A translation alone needs no angular jerk; a rotation does.
    moved = plan_cartesian_goal(arm6, Q_START, [(start + [0.1, 0, 0], q)],
                                cartesian_limits=dict(LIMITS, max_linear_jerk=8.0),
                                time_law='ruckig')
    assert moved.trajectory.method == 'cartesian/ruckig'
    with pytest.raises(InvalidInputError, match='^limits.max_angular_jerk is missing: time_law '
                                                "'ruckig' needs it .*rotates"):
        plan_cartesian_goal(arm6, Q_START, [(start + [0.1, 0, 0], turned)],
                            cartesian_limits=dict(LIMITS, max_linear_jerk=8.0),
                            time_law='ruckig')
    with pytest.raises(InvalidInputError, match="^max_jerk is missing: time_law 'ruckig'"):
        plan_time_law(0.3, max_velocity=0.25, max_acceleration=1.0, law='ruckig')


@pytest.mark.parametrize('segments, message', [
    ([[0.1, 0.0, 0.0]], r'segments\[0\] must be a mapping of segment fields'),
    ([{'positon': [0.1, 0.0, 0.3]}], r'segments\[0\]\.positon is not a segment field'),
    ([{'type': 'spline', 'position': [0.1, 0.0, 0.3]}],
     r"segments\[0\]\.type is 'spline': must be 'line' or 'circle'"),
])
def test_malformed_segments_are_typed_errors_naming_the_field(arm6, segments, message):
    with pytest.raises(InvalidInputError, match=message):
        plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=LIMITS)


def test_malformed_poses_are_typed_errors(arm6):
    with pytest.raises(InvalidInputError, match=r'poses\[0\] must be \(position, orientation\)'):
        plan_cartesian_goal(arm6, Q_START, [5], cartesian_limits=LIMITS)


def test_a_resume_skips_a_reached_pose_and_refuses_a_circle_it_interrupted(planar):
    from traj_node.cartesian.goal import plan_cartesian_segments

    line = {'type': 'line', 'position': [0.65, 0.3, 0.0]}
    arc = {'type': 'circle', 'position': [0.35, 0.3, 0.0], 'interim': [0.5, 0.45, 0.0]}
    # Held off the arc (a pause on it): not continued from there.
    with pytest.raises(InvalidInputError, match=r'^segments\[0\] is a circle and the pause '
                                                r'came to rest on it, off its arc'):
        plan_cartesian_segments(planar, np.array([0.3, 1.2]), [arc], cartesian_limits=LIMITS,
                                resuming=True)
    # Held at the line's end, the arc's start: the line is skipped, the arc planned as given.
    q_held = planar_2r_ik(0.65, 0.3, 0.5, 0.5, elbow='positive')
    result = plan_cartesian_segments(planar, q_held, [line, arc], cartesian_limits=LIMITS,
                                     resuming=True)
    assert result.pose_times[0] == 0.0 and result.pose_times[1] == pytest.approx(
        result.trajectory.end_time)
    radius = np.hypot(result.tip_positions[:, 0] - 0.5, result.tip_positions[:, 1] - 0.3)
    assert_allclose(radius, 0.15, atol=1e-6)
    assert_allclose(result.tip_positions[-1], [0.35, 0.3, 0.0], atol=1e-6)


def test_tip_orientations_keep_their_sign_between_samples(arm6):
    # The start orientation has w = 0.0003: a 0.2 rad turn about the base x takes w through 0.
    start = arm6.forward(Q_START)
    goal = poses.rotation_about_axis([1, 0, 0], 0.2) @ start[:3, :3]
    result = plan_cartesian_path(
        arm6, Q_START, [{'position': (start[:3, 3] + [0, 0.05, 0]).tolist(),
                         'orientation': poses.quaternion(goal).tolist()}],
        cartesian_limits=LIMITS)
    q = result.tip_orientations
    # Neighbouring samples are 0.7 mrad apart at most: their quaternions too (was q -> -q).
    assert np.einsum('ij,ij->i', q[1:], q[:-1]).min() > 0.9999
    assert poses.orientation_error(q[-1], poses.quaternion(goal)) < 1e-9


def test_a_path_of_many_blended_segments_is_the_sum_of_its_segments():
    r"""
    Check :meth:`Path.state` against the path's definition, summed over every segment.

    :math:`p(s) = p_0 + \sum_k (P_k(u_k(s)) - P_k(0))`, :math:`R(s) = R_0 \prod_k
    \mathrm{Rot}(a_k, \theta_k u_k(s))` and their derivatives, at unsorted parameters that
    include the corners, the windows' edges and points beyond both ends (clipped). The path
    evaluates each segment only where it is partly travelled; the sum takes all of them
    everywhere.
    """
    from scipy.spatial.transform import Rotation
    from traj_node.cartesian.goal import build_paths
    from traj_node.cartesian.paths import _smooth_ramp
    from traj_node.cartesian.poses import rotation_about_axis

    rng = np.random.default_rng(4)
    start = np.eye(4)
    start[:3, 3] = [0.4, 0.1, 0.3]
    corner, specs = start[:3, 3], []
    for k in range(24):
        direction = rng.normal(size=3)
        step = rng.uniform(0.05, 0.1) * direction / np.linalg.norm(direction)
        corner = corner + step
        spec = {'position': corner.tolist(), 'blend_radius': rng.uniform(0.001, 0.02)}
        if k % 3 == 0:
            spec['orientation'] = Rotation.random(random_state=k).as_quat().tolist()
        if k % 5 == 4:
            spec.update(type='circle', interim=(corner - step / 2 + [0.0, 0.0, 0.02]).tolist())
        specs.append(spec)
    specs[-1]['blend_radius'] = 0.0
    (path,) = build_paths(start, specs, 0.2)
    assert len(path.segments) == 24 and (path.windows[1:-1] > 0).all()
    s = np.concatenate([rng.uniform(-0.01, path.length + 0.01, 2000), path.breaks,
                        path.breaks[1:-1] - path.windows[1:-1],
                        path.breaks[1:-1] + path.windows[1:-1]])
    rng.shuffle(s)
    state = path.state(s)

    clipped = np.clip(s, 0.0, path.length)
    positions = np.tile(path.start_position, (len(s), 1))
    rotation = np.tile(path.start_rotation, (len(s), 1, 1))
    tangents, curvatures, third, angular = (np.zeros((len(s), 3)) for _ in range(4))
    for k, seg in enumerate(path.segments):
        a = _smooth_ramp(clipped - path.breaks[k], path.windows[k])
        b = _smooth_ramp(clipped - path.breaks[k + 1], path.windows[k + 1],
                         right_continuous=k + 1 < len(path.segments))
        u, du, ddu, dddu = ((a[i] - b[i]) / path.lengths[k] for i in range(4))
        p, dp, ddp = seg.curve.point(u)
        positions += p - seg.curve.start
        tangents += dp * du[:, None]
        curvatures += ddp * du[:, None] ** 2 + dp * ddu[:, None]
        third += (seg.curve.third(u) * du[:, None] ** 3 + 3 * ddp * (du * ddu)[:, None]
                  + dp * dddu[:, None])
        if seg.rotation_angle > 0:
            angular += (rotation @ seg.rotation_axis) * (seg.rotation_angle * du)[:, None]
            rotation = rotation @ rotation_about_axis(seg.rotation_axis,
                                                      seg.rotation_angle * u)
    for got, want in [(state.positions, positions), (state.rotations, rotation),
                      (state.tangents, tangents), (state.curvatures, curvatures),
                      (state.third_derivatives, third), (state.angular_rates, angular)]:
        assert_allclose(got, want, atol=1e-12, rtol=0)
    assert_allclose(state.s, clipped, atol=0)
    # A NaN parameter (sorted after every other) gives NaN, as the sum does, not the path's end.
    unknown = path.state(np.array([0.1, np.nan, 0.2]))
    assert np.isnan(unknown.positions[1]).all() and np.isnan(unknown.rotations[1]).all()
    assert np.isfinite(unknown.positions[[0, 2]]).all()


def test_far_coordinates_are_refused_by_field_and_an_axis_of_any_length_is_its_direction():
    from traj_node.cartesian.goal import build_paths, MAX_COORDINATE_M

    start = np.eye(4)
    start[:3, 3] = [0.4, 0.1, 0.0]
    for spec, field in (({'position': [1e6, 0.0, 0.0]}, 'segments[0].pose.position.x'),
                        ({'position': [0.4, 1e155, 0.0]}, 'segments[0].pose.position.y'),
                        ({'type': 'circle', 'position': [0.5, 0.1, 0.0],
                          'interim': [0.0, 0.0, -1e200]}, 'segments[0].interim.z'),
                        ({'type': 'circle', 'position': [0.5, 0.1, 0.0],
                          'centre': [2e4, 0.0, 0.0], 'axis': [0, 0, 1]},
                         'segments[0].centre.x')):
        with pytest.raises(InvalidInputError, match=re.escape(field) + r' is .* m: must be '
                           'within 10000 m of the base frame'):
            build_paths(start, [spec], 0.2)
    (at_bound,) = build_paths(start, [{'position': [MAX_COORDINATE_M, 0.1, 0.0]}], 0.2)
    assert at_bound.length == pytest.approx(MAX_COORDINATE_M - 0.4, rel=1e-15)
    # A half circle about (0.5, 0.1, 0) and +z: the same arc whatever the axis's length.
    arcs = [build_paths(start, [{'type': 'circle', 'position': [0.6, 0.1, 0.0],
                                 'centre': [0.5, 0.1, 0.0], 'axis': [0.0, 0.0, scale]}],
                        0.2)[0] for scale in (1.0, 1e-160, 1e160)]
    s = np.linspace(0.0, arcs[0].length, 7)
    for arc in arcs[1:]:
        assert arc.length == arcs[0].length
        assert_allclose(arc.state(s).positions, arcs[0].state(s).positions, atol=1e-15)
    assert arcs[0].length == pytest.approx(np.pi * 0.1, rel=1e-12)
    with pytest.raises(InvalidInputError, match=re.escape('segments[0].axis is [0.0, 0.0, 0.0]:'
                                                          ' must be non-zero')):
        build_paths(start, [{'type': 'circle', 'position': [0.6, 0.1, 0.0],
                             'centre': [0.5, 0.1, 0.0], 'axis': [0.0, 0.0, 0.0]}], 0.2)
