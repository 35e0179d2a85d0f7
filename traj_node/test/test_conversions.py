"""Messages <-> core objects: exact plan messages, validated goals, setpoints, statuses."""

import re

import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core import InvalidInputError, plan
from traj_node.core.online import Setpoint
from traj_node.core.request import MAX_GOAL_POINTS, MAX_MAGNITUDE, PlanRequest
from traj_node.core.trajectory import Trajectory
from traj_node.ros.conversions import (
    joint_goal_from_bytes,
    joint_goal_from_msg,
    MAX_GOAL_POSITION,
    seconds_to_duration,
    serialized_point_count,
    setpoint_from_msg,
    SetpointWriter,
    stamp_seconds,
    status_to_msg,
    status_values,
    trajectory_to_msg,
)
from traj_node.ros.goal_runner import ERROR, GoalStatus
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

NAMES = [f'j{i}' for i in range(1, 8)]


def moving_ruckig_plan(seed=3):
    rng = np.random.default_rng(seed)
    return plan({'method': 'ruckig', 'joint_names': NAMES,
                 'waypoints': [{'positions': rng.uniform(-1, 1, 7),
                                'velocities': rng.uniform(-0.5, 0.5, 7),
                                'accelerations': rng.uniform(-1, 1, 7)},
                               {'positions': rng.uniform(-1, 1, 7)}],
                 'limits': {'max_velocity': 1.5, 'max_acceleration': 4.0, 'max_jerk': 30.0}})


def from_message(msg):
    """
    Return the quintic Hermite through the message's points.

    This is what a joint_trajectory_controller with spline interpolation plays.
    """
    return Trajectory.from_hermite(
        [stamp_seconds(p.time_from_start) for p in msg.points],
        [p.positions for p in msg.points], [p.velocities for p in msg.points],
        [p.accelerations for p in msg.points], joint_names=list(msg.joint_names))


@pytest.mark.parametrize('make', [
    moving_ruckig_plan,
    lambda: plan({'method': 'quintic', 'joint_names': ['a', 'b'],
                  'waypoints': [{'positions': [0, 1], 'time': 0},
                                {'positions': [2, -1], 'time': 1},
                                {'positions': [1, 0], 'time': 2.5}],
                  'options': {'via_velocity': 'continuous'}}),
], ids=['ruckig-cubic-pieces', 'quintic-spline'])
def test_knot_message_is_exact_for_a_quintic_interpolating_controller(make):
    trajectory = make()
    msg = trajectory_to_msg(trajectory, 0.0, 100.0, fallback_period_s=0.01)
    assert len(msg.points) == len(trajectory.breaks)
    assert stamp_seconds(msg.header.stamp) == pytest.approx(100.0)
    replay = from_message(msg)
    t = np.linspace(0.0, trajectory.duration, 3001)
    want = trajectory.sample(trajectory.start_time + t)
    got = replay.sample(t)
    # Knot values are taken at the nanosecond-rounded times the message carries, so what is
    # left is rounding: about 1e-10 in position, 1e-9 in velocity, 1e-8 in acceleration.
    assert_allclose(got.positions, want.positions, atol=1e-9)
    assert_allclose(got.velocities, want.velocities, atol=1e-8)
    assert_allclose(got.accelerations, want.accelerations, atol=1e-6)


def test_higher_degree_plan_falls_back_to_sampling_at_the_control_period():
    trajectory = plan({'method': 'polynomial', 'joint_names': ['a'],
                       'waypoints': [{'positions': [q], 'time': t} for q, t in
                                     ((0, 0), (1, 1), (0.5, 2), (2, 3))]})
    assert trajectory.degree > 5
    msg = trajectory_to_msg(trajectory, 0.0, 0.0, fallback_period_s=0.01)
    times = [stamp_seconds(p.time_from_start) for p in msg.points]
    assert len(times) == 301 and times[-1] == pytest.approx(3.0)
    assert_allclose(np.diff(times), 0.01, atol=1e-9)


def test_sampled_message_at_a_given_period():
    trajectory = moving_ruckig_plan()
    msg = trajectory_to_msg(trajectory, 0.05, 0.0)
    times = np.array([stamp_seconds(p.time_from_start) for p in msg.points])
    assert times[-1] == pytest.approx(trajectory.duration, abs=1e-9)
    assert_allclose(np.diff(times[:-1]), 0.05, atol=1e-9)
    assert_allclose([p.positions for p in msg.points],
                    trajectory.sample(trajectory.start_time + times).positions, atol=1e-12)


def test_seconds_to_duration_splits_seconds_and_nanoseconds():
    d = seconds_to_duration(2.75)
    assert (d.sec, d.nanosec) == (2, 750_000_000)
    assert stamp_seconds(seconds_to_duration(1e-9)) == pytest.approx(1e-9)


def goal_msg(names, points, times=None, velocities=None):
    msg = JointTrajectory()
    msg.joint_names = names
    for k, positions in enumerate(points):
        point = JointTrajectoryPoint(positions=[float(x) for x in positions])
        if times is not None:
            point.time_from_start = seconds_to_duration(times[k])
        if velocities is not None and velocities[k] is not None:
            point.velocities = [float(x) for x in velocities[k]]
        msg.points.append(point)
    return msg


def test_untimed_goal_keeps_names_and_has_no_times():
    goal = joint_goal_from_msg(goal_msg(['b', 'a'], [[1, 2], [3, 4]]), 100)
    assert goal.joint_names == ('b', 'a') and goal.times is None and goal.start_stamp is None
    assert_allclose(goal.positions, [[1, 2], [3, 4]])
    assert goal.velocities is None and goal.accelerations is None


def test_timed_goal_times_and_velocities():
    goal = joint_goal_from_msg(goal_msg(['a'], [[1], [2]], [0.5, 1.25], [[0.1], [0.0]]), 100)
    assert_allclose(goal.times, [0.5, 1.25])
    assert_allclose(goal.velocities, [[0.1], [0.0]])
    # A first point at 0 is the start state (a MoveIt trajectory): kept for the runner.
    goal = joint_goal_from_msg(goal_msg(['a'], [[0], [1], [2]], [0.0, 0.5, 1.25]), 100)
    assert_allclose(goal.times, [0.0, 0.5, 1.25])
    assert_allclose(goal.positions, [[0], [1], [2]])


@pytest.mark.parametrize('msg, message', [
    (goal_msg([], [[1]]), 'joint_names is empty'),
    (goal_msg(['a', 'a'], [[1, 2]]), "joint_names has 'a' twice"),
    (goal_msg(['a'], []), 'points is empty'),
    (goal_msg(['a'], [[1]] * 11), 'points has 11 points: at most max_goal_points = 10'),
    (goal_msg(['a', 'b'], [[1]]), r'points\[0\].positions has 1 values: expected 2'),
    (goal_msg(['a'], [[float('nan')]]), r'points\[0\].positions\[0\] is nan: must be finite'),
    (goal_msg(['a'], [[1], [2]], [1.0, 1.0]), r'points\[1\].time_from_start is 1 s after 1 s'),
    (goal_msg(['a'], [[1], [2], [3]], [0.0, 1.0, 1.0]),
     r'points\[2\].time_from_start is 1 s after 1 s'),
    (goal_msg(['a'], [[1], [2]], None, [[0.1], None]),
     r'points\[1\].velocities is empty: give velocities for every point or for none'),
])
def test_bad_goals_name_the_field_and_rule(msg, message):
    with pytest.raises(InvalidInputError, match=message):
        joint_goal_from_msg(msg, 10)


def exactly(message):
    """Return a pytest ``match`` pattern for exactly ``message``."""
    return f'^{re.escape(message)}$'


def test_a_goal_of_max_goal_points_points_is_accepted_one_more_is_rejected():
    goal = joint_goal_from_msg(goal_msg(['a'], [[0.5]] * MAX_GOAL_POINTS), MAX_GOAL_POINTS)
    assert goal.positions.shape == (MAX_GOAL_POINTS, 1)
    with pytest.raises(InvalidInputError, match=exactly(
            'points has 10001 points: at most max_goal_points = 10000')):
        joint_goal_from_msg(goal_msg(['a'], [[0.5]] * (MAX_GOAL_POINTS + 1)), MAX_GOAL_POINTS)
    # The goal the node plans (start state first) fits the core's bound too.
    request = PlanRequest.create(
        'cubic', ['a'], [{'positions': [0.0]}] + [{'positions': p} for p in goal.positions])
    assert len(request.waypoints) == MAX_GOAL_POINTS + 1


def timed_goal(count=4, **stamps):
    times = [0.5 * (k + 1) for k in range(count)]
    msg = goal_msg(['a'], [[0.1 * k] for k in range(count)], times)
    for name, (sec, nanosec) in stamps.items():
        stamp = msg.header.stamp if name == 'header' else msg.points[int(name[1:])].time_from_start
        stamp.sec, stamp.nanosec = sec, nanosec
    return msg


@pytest.mark.parametrize('msg, message', [
    (timed_goal(p3=(1, 1_000_000_000)),
     'points[3].time_from_start.nanosec is 1000000000: must be < 1000000000'),
    (timed_goal(p0=(0, 4_294_967_295)),
     'points[0].time_from_start.nanosec is 4294967295: must be < 1000000000'),
    (timed_goal(header=(5, 1_000_000_000)),
     'header.stamp.nanosec is 1000000000: must be < 1000000000'),
    # -1 s + 1e9 ns would add up to a zero time: rejected for its sec, not read as untimed.
    (timed_goal(p2=(-1, 999_999_999)), 'points[2].time_from_start.sec is -1: must be >= 0'),
    (timed_goal(p0=(-2_147_483_648, 0)),
     'points[0].time_from_start.sec is -2147483648: must be >= 0'),
    (timed_goal(p1=(2_000_000_000, 0)),
     'points[1].time_from_start is 2e+09 s: must be <= 1e+09 s'),
])
def test_stamps_out_of_their_range_are_rejected_naming_the_field(msg, message):
    with pytest.raises(InvalidInputError, match=exactly(message)):
        joint_goal_from_msg(msg, 10)


def test_stamps_at_the_edge_of_their_range_are_accepted():
    msg = timed_goal(2, p0=(0, 999_999_999), p1=(1, 999_999_999), header=(7, 999_999_999))
    goal = joint_goal_from_msg(msg, 10)
    assert goal.times.tolist() == [0.999999999, 1.999999999]
    assert goal.start_stamp == 7.999999999
    zero_sec = timed_goal(p0=(0, 1))
    assert joint_goal_from_msg(zero_sec, 10).times[0] == 1e-9


@pytest.mark.parametrize('field, value, message', [
    ('positions', 1e5, "points[1].positions[1] (joint 'b') is 100000: |value| must be <= 10000"),
    ('positions', -10000.5,
     "points[1].positions[1] (joint 'b') is -10000.5: |value| must be <= 10000"),
    ('velocities', 2e9,
     "points[1].velocities[1] (joint 'b') is 2e+09: |value| must be <= 1e+09"),
    ('accelerations', -1e12,
     "points[1].accelerations[1] (joint 'b') is -1e+12: |value| must be <= 1e+09"),
])
def test_huge_point_values_name_point_joint_and_bound(field, value, message):
    msg = goal_msg(['a', 'b'], [[0, 0], [1, 1]])
    for point in msg.points:
        setattr(point, field, [0.0, 0.0] if field != 'positions' else point.positions)
    getattr(msg.points[1], field)[1] = value
    with pytest.raises(InvalidInputError, match=exactly(message)):
        joint_goal_from_msg(msg, 10)


def test_point_values_at_their_bound_are_accepted():
    bound = MAX_GOAL_POSITION
    assert bound == 1e4
    msg = goal_msg(['a', 'b'], [[-bound, bound]])
    msg.points[0].velocities = [MAX_MAGNITUDE, -MAX_MAGNITUDE]
    msg.points[0].accelerations = [-MAX_MAGNITUDE, MAX_MAGNITUDE]
    goal = joint_goal_from_msg(msg, 10)
    assert goal.positions.tolist() == [[-1e4, 1e4]]
    assert goal.velocities.tolist() == [[1e9, -1e9]]


@pytest.mark.parametrize('setpoint_type', ['joint_state', 'joint_trajectory',
                                           'float64_multi_array'])
def test_setpoint_writer_round_trips_every_type(setpoint_type):
    writer = SetpointWriter(setpoint_type, ['a', 'b'])
    setpoint = Setpoint(np.array([0.1, 0.2]), np.array([1.0, -1.0]), np.array([3.0, 4.0]),
                        time=0.01, working=True)
    from builtin_interfaces.msg import Time
    positions, velocities, accelerations = setpoint_from_msg(writer.write(setpoint, Time(sec=5)))
    assert_allclose(positions, [0.1, 0.2])
    if setpoint_type != 'float64_multi_array':
        assert_allclose(velocities, [1.0, -1.0])
    if setpoint_type == 'joint_trajectory':
        assert_allclose(accelerations, [3.0, 4.0])


def test_unknown_setpoint_type_is_rejected():
    with pytest.raises(InvalidInputError, match="setpoint_type is 'torque': must be one of"):
        SetpointWriter('torque', ['a'])


def test_status_message_carries_state_reason_and_duration():
    msg = status_to_msg(GoalStatus('7', 'rejected', ERROR, duration=None, reason='no start'))
    assert msg.name == 'traj_node' and msg.message == 'rejected: no start'
    assert msg.level == bytes([2])
    assert status_values(msg) == {'goal_id': '7', 'state': 'rejected', 'duration': '',
                                  'reason': 'no start'}


@pytest.mark.parametrize('frame, names, count', [
    ('', [], 0), ('x', ['a'], 1), ('base_link', ['j1', 'jj2', 'j333'], 7),
    ('abcd', ['\u00e9\u00e9e', 'b'], 301)])
def test_the_point_count_is_read_from_the_serialized_bytes(frame, names, count):
    from rclpy.serialization import serialize_message

    msg = JointTrajectory(joint_names=names)
    msg.header.frame_id = frame
    msg.points = [JointTrajectoryPoint(positions=[0.5] * len(names)) for _ in range(count)]
    data = serialize_message(msg)
    assert serialized_point_count(data) == count
    assert serialized_point_count(data[:10]) is None  # cut inside the header: cannot say


def test_an_oversize_goal_is_refused_from_its_bytes_before_deserializing():
    from rclpy.serialization import serialize_message

    msg = JointTrajectory(joint_names=['j1'], points=[JointTrajectoryPoint(positions=[0.1])])
    data = bytearray(serialize_message(msg))
    # Claim a million points in bytes that hold one: only the count can have been read. The
    # count is at byte 32: encapsulation 4, stamp 8, frame_id 4 + 1 (padded to 20), one name
    # 4 + 4 + 3 ("j1" and its NUL, padded to 32).
    assert data[32:36] == (1).to_bytes(4, 'little')
    data[32:36] = (1_000_000).to_bytes(4, 'little')
    assert serialized_point_count(bytes(data)) == 1_000_000
    with pytest.raises(InvalidInputError, match=re.escape(
            'points has 1000000 points: at most max_goal_points = 10000')):
        joint_goal_from_bytes(bytes(data), 10000)
    goal = joint_goal_from_bytes(serialize_message(msg), 10000)  # the real message converts
    assert list(goal.joint_names) == ['j1']
    assert_allclose(goal.positions, [[0.1]])
