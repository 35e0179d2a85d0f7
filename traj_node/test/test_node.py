"""
The node end to end, launch-free: goals in, trajectory + setpoint stream + statuses out.

Each test owns an rclpy Context and executor (fixture ``ros`` in conftest) and waits by
spinning until a condition holds, with a deadline.
"""

import time

from conftest import joint_goal, JOINTS, LIMITS
import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core.trajectory import Trajectory

PERIOD = 1.0 / 200.0


def positions_of(msg):
    """Setpoint positions of a JointState or one-point JointTrajectory."""
    return np.array(msg.position if hasattr(msg, 'position') else msg.points[0].positions)


def stream(ros, start=0):
    """
    Return the recorded one-point trajectories as arrays, with their stamps.

    (positions, velocities, accelerations) (T, n) of the recorded one-point trajectories,
    and their header stamps (T,), s.
    """
    points = [m.points[0] for m in ros.setpoints[start:]]
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
              for m in ros.setpoints[start:]]
    return (np.array([p.positions for p in points]), np.array([p.velocities for p in points]),
            np.array([p.accelerations for p in points]), np.array(stamps))


def feed_joint_states(ros, names, positions):
    """Publish one JointState on joint_states until the node under test has taken it in."""
    from sensor_msgs.msg import JointState

    driver = ros.client.create_publisher(JointState, 'joint_states', 10)
    ros.spin_until(lambda: driver.get_subscription_count() > 0, what='joint_states subscriber')
    measured = JointState(name=list(names), position=[float(p) for p in positions])
    ros.spin_until(lambda: (driver.publish(measured), ros.node.runner.measured_positions)[1]
                   is not None, what='measured state')
    return driver


def start_then_queue(ros, first_target, second_target, delay):
    """
    Start a goal, and while it runs send a successor stamped ``delay`` s ahead.

    Returns (node, first status, second status, the successor's stamp).
    """
    node = ros.start_node(setpoint_type='joint_trajectory')
    first = ros.next_status(ros.send(joint_goal(JOINTS, [first_target])))
    ros.wait_state(first['goal_id'], 'executing')
    stamp = node.get_clock().now().nanoseconds * 1e-9 + delay
    second = ros.next_status(ros.send(joint_goal(JOINTS, [second_target], stamp=stamp)))
    assert second['state'] == 'accepted', second
    return node, first, second, stamp


def assert_continuous(positions, velocities, accelerations, stamps, slack=1.02):
    """
    Assert that consecutive setpoints differ by at most limit x the time between them.

    Hence no jump in p, v or a. Each is stamped with the time it is for, a whole number of
    periods after the last one (more than one where the stream skipped deadlines).
    """
    periods = np.diff(stamps) / PERIOD
    assert np.abs(periods - np.round(periods)).max() < 0.05, 'stamps off the period grid'
    periods = np.maximum(np.round(periods), 1.0)[:, None]
    for values, limit, label in ((positions, LIMITS['max_velocity'], 'position'),
                                 (velocities, LIMITS['max_acceleration'], 'velocity'),
                                 (accelerations, LIMITS['max_jerk'], 'acceleration')):
        steps = np.abs(np.diff(values, axis=0))
        bound = np.array(limit) * PERIOD * periods * slack + 1e-9
        assert (steps <= bound).all(), f'{label} jumps by {steps.max(axis=0)} > {bound.min()}'


def test_goal_is_planned_published_and_streamed_to_the_goal(ros):
    ros.start_node()
    # A subset of the joints in another order: j1 holds.
    before = ros.send(joint_goal(['j3', 'j2'], [[0.3, -0.4]]))
    accepted = ros.next_status(before)
    assert accepted['state'] == 'accepted', accepted
    duration = float(accepted['duration'])
    assert 0.3 < duration < 2.0
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=duration + 3)
    assert ros.states(accepted['goal_id']) == ['accepted', 'executing', 'succeeded']
    ros.wait_final([0.0, -0.4, 0.3])

    plan = ros.trajectories[-1]
    assert list(plan.joint_names) == JOINTS
    last = plan.points[-1]
    assert_allclose(last.time_from_start.sec + last.time_from_start.nanosec * 1e-9, duration,
                    atol=1e-6)
    assert_allclose(last.positions, [0.0, -0.4, 0.3], atol=1e-9)
    assert len(plan.points[3].accelerations) == 3
    assert plan.header.stamp.sec > 0
    # The knots with p/v/a describe the plan exactly: the quintic Hermite through them (what a
    # joint_trajectory_controller interpolates) reproduces every streamed setpoint.
    knots = Trajectory.from_hermite(
        [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in plan.points],
        [p.positions for p in plan.points], [p.velocities for p in plan.points],
        [p.accelerations for p in plan.points], joint_names=JOINTS)
    start = plan.header.stamp.sec + plan.header.stamp.nanosec * 1e-9
    moving = [m for m in ros.setpoints
              if start <= m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 <= start + duration]
    assert len(moving) > 0.8 * duration / PERIOD
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in moving])
    # Setpoint stamps are the ROS time of each tick, the plan stamp its generator-clock start
    # mapped to ROS time: they agree to the ticks' wake-up jitter, allowed 3 periods here
    # (exactness of the knots themselves is proven in test_conversions).
    expected = knots.sample(stamps - start).positions
    streamed = np.array([positions_of(m) for m in moving])
    assert np.abs(streamed - expected).max() < 3 * PERIOD * max(LIMITS['max_velocity'])

    # Rate: the median inter-arrival time is the period (the client sees delivery jitter).
    gaps = np.diff(ros.arrivals[-100:])
    assert np.median(gaps) == pytest.approx(PERIOD, rel=0.25)
    # Idle: the hold setpoint keeps coming.
    count = len(ros.setpoints)
    ros.spin_for(0.1)
    assert len(ros.setpoints) > count + 5
    ros.wait_final([0.0, -0.4, 0.3])


def test_retarget_mid_motion_keeps_the_stream_continuous(ros):
    ros.start_node(setpoint_type='joint_trajectory')
    start = len(ros.setpoints)
    first = ros.next_status(ros.send(joint_goal(JOINTS, [[0.8, -0.5, 0.6]])))
    ros.spin_for(0.25)
    second = ros.next_status(ros.send(joint_goal(JOINTS, [[-0.3, 0.2, 0.1]])))
    assert second['state'] == 'accepted'
    ros.wait_state(first['goal_id'], 'preempted')
    ros.wait_state(second['goal_id'], 'succeeded', timeout=5)
    ros.wait_final([-0.3, 0.2, 0.1])
    positions, velocities, accelerations, stamps = stream(ros, start)
    assert np.abs(velocities).max() > 0.3  # it really moved fast when retargeted
    assert_continuous(positions, velocities, accelerations, stamps)
    assert_allclose(positions[-1], [-0.3, 0.2, 0.1], atol=1e-9)


def test_timed_goal_is_honoured_rejected_or_stretched(ros):
    from rclpy.parameter import Parameter

    node = ros.start_node()
    ok = ros.next_status(ros.send(joint_goal(JOINTS, [[0.1, 0.1, 0.1], [0.2, 0.0, 0.1]],
                                             times=[1.0, 2.0])))
    assert ok['state'] == 'accepted', ok
    assert float(ok['duration']) == pytest.approx(2.0, abs=1e-6)
    fast = ros.next_status(ros.send(joint_goal(JOINTS, [[1.0, 1.0, 1.0]], times=[0.2])))
    assert fast['state'] == 'rejected'
    assert 'limit' in fast['reason'] and 'joint' in fast['reason'], fast
    ros.wait_state(ok['goal_id'], 'succeeded', timeout=4)  # the rejected goal did not disturb it

    result = node.set_parameters([Parameter('scale_infeasible_timing', value=True)])[0]
    assert result.successful
    stretched = ros.next_status(ros.send(joint_goal(JOINTS, [[1.0, 1.0, 1.0]], times=[0.2])))
    assert stretched['state'] == 'accepted', stretched
    assert float(stretched['duration']) > 0.5


def test_a_first_point_at_time_zero_is_the_start_state(ros):
    # As MoveIt sends a trajectory: its first point, at time_from_start 0, is the robot's
    # current state. It is dropped, and the goal's other points are passed at their times.
    ros.start_node(setpoint_type='joint_trajectory')
    first = ros.next_status(ros.send(joint_goal(JOINTS, [[0.3, 0.3, 0.3]])))
    ros.wait_state(first['goal_id'], 'succeeded', timeout=4)
    start = len(ros.setpoints)
    ok = ros.next_status(ros.send(joint_goal(
        JOINTS, [[0.3, 0.3, 0.3], [0.4, 0.3, 0.2], [0.5, 0.2, 0.2]], times=[0.0, 1.0, 2.0])))
    assert ok['state'] == 'accepted', ok
    assert float(ok['duration']) == pytest.approx(2.0, abs=1e-6)
    ros.wait_state(ok['goal_id'], 'succeeded', timeout=4)
    positions, _, _, stamps = stream(ros, start)
    moving = np.flatnonzero(np.abs(positions - positions[0]).max(axis=1) > 0)
    began = stamps[moving[0] - 1]                    # the last setpoint at the start state
    at_one = np.argmin(np.abs(stamps - (began + 1.0)))
    assert_allclose(positions[at_one], [0.4, 0.3, 0.2], atol=0.01)
    assert_allclose(positions[-1], [0.5, 0.2, 0.2], atol=1e-9)
    # A point at 0 away from the commanded state cannot be the start state.
    far = ros.next_status(ros.send(joint_goal(
        JOINTS, [[0.5, 0.2, 0.6], [0.4, 0.3, 0.2]], times=[0.0, 1.0])))
    assert far['state'] == 'rejected'
    assert far['reason'] == (
        "points[0] is at time_from_start 0 (the start state), but joint 'j3' is at 0.6 "
        'there, 0.4 from the commanded 0.2: more than max_resync_distance = 0.1')


def test_stop_is_jerk_limited_and_holds(ros):
    ros.start_node(setpoint_type='joint_trajectory')
    start = len(ros.setpoints)
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[1.0, 1.0, 1.0]])))
    ros.spin_for(0.3)
    from std_srvs.srv import Trigger

    response = ros.call(Trigger, 'traj_node/stop', Trigger.Request())
    assert response.success and goal['goal_id'] in response.message
    ros.wait_state(goal['goal_id'], 'stopped')
    ros.spin_until(lambda: len(ros.setpoints) > start + 20 and np.allclose(
        [m.points[0].positions for m in ros.setpoints[-20:]],
        ros.setpoints[-1].points[0].positions, atol=1e-12, rtol=0),
        timeout=3, what='rest after stop')
    positions, velocities, accelerations, stamps = stream(ros, start)
    assert_continuous(positions, velocities, accelerations, stamps)
    assert_allclose(velocities[-1], 0.0, atol=1e-9)
    assert (positions[-1] < 0.9).all()       # stopped short of the goal
    assert_allclose(positions[-1], positions[-20], atol=1e-12)  # and holds
    assert 'succeeded' not in ros.states(goal['goal_id'])


def test_pause_then_resume_reaches_the_goal(ros):
    from std_srvs.srv import SetBool

    ros.start_node(setpoint_type='joint_trajectory')
    start = len(ros.setpoints)
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[0.9, -0.9, 0.5]])))
    ros.spin_for(0.25)
    assert ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=True)).success
    ros.wait_state(goal['goal_id'], 'paused')
    ros.spin_for(0.5)
    held = stream(ros, start)
    assert_allclose(held[1][-1], 0.0, atol=1e-9)
    assert not np.allclose(held[0][-1], [0.9, -0.9, 0.5])
    resumed = ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=False))
    assert resumed.success, resumed.message
    ros.wait_state(goal['goal_id'], 'succeeded', timeout=5)
    ros.wait_final([0.9, -0.9, 0.5])
    positions, velocities, accelerations, stamps = stream(ros, start)
    assert_continuous(positions, velocities, accelerations, stamps)
    assert_allclose(positions[-1], [0.9, -0.9, 0.5], atol=1e-9)
    assert ros.states(goal['goal_id']) == ['accepted', 'executing', 'paused', 'resumed',
                                           'executing', 'succeeded']
    # Nothing left to resume, nothing to pause.
    assert not ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=False)).success
    assert not ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=True)).success


def test_goal_with_a_future_stamp_starts_then(ros):
    node = ros.start_node()
    now = node.get_clock().now().nanoseconds * 1e-9
    sent = time.monotonic()
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[0.2, 0.2, 0.2]], stamp=now + 0.4)))
    assert goal['state'] == 'accepted', goal
    ros.wait_state(goal['goal_id'], 'executing')
    assert time.monotonic() - sent > 0.3
    ros.wait_state(goal['goal_id'], 'succeeded')


def test_future_stamped_goal_during_motion_takes_over_at_its_stamp(ros):
    node = ros.start_node(setpoint_type='joint_trajectory')
    start = len(ros.setpoints)
    first = ros.next_status(ros.send(joint_goal(JOINTS, [[0.9, -0.6, 0.7]])))
    assert first['state'] == 'accepted', first
    ros.spin_for(0.1)
    switch = node.get_clock().now().nanoseconds * 1e-9 + 0.35
    second = ros.next_status(ros.send(joint_goal(JOINTS, [[-0.2, 0.3, 0.0]], stamp=switch)))
    assert second['state'] == 'accepted', second
    ros.wait_state(second['goal_id'], 'executing', timeout=3)
    ros.wait_state(second['goal_id'], 'succeeded', timeout=5)
    ros.wait_final([-0.2, 0.3, 0.0])
    moving = ros.setpoints[start:]
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in moving])
    positions, velocities, accelerations, stamps = stream(ros, start)
    # Until the stamp the first motion went on as planned: the streamed setpoints follow the
    # first goal's published plan (to the ticks' timing jitter), j1 still rising.
    before = stamps < switch - 2 * PERIOD
    assert velocities[before][-1][0] > 0.1
    plan = ros.trajectories[0]
    knots = Trajectory.from_hermite(
        [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in plan.points],
        [p.positions for p in plan.points], [p.velocities for p in plan.points],
        [p.accelerations for p in plan.points], joint_names=JOINTS)
    plan_start = plan.header.stamp.sec + plan.header.stamp.nanosec * 1e-9
    expected = knots.sample(stamps[before] - plan_start).positions
    assert np.abs(positions[before] - expected).max() < 3 * PERIOD * max(LIMITS['max_velocity'])
    assert_continuous(positions, velocities, accelerations, stamps)
    assert_allclose(positions[-1], [-0.2, 0.3, 0.0], atol=1e-9)


@pytest.mark.parametrize('stamped', [False, True], ids=['now', 'future-stamp'])
def test_a_goal_naming_some_joints_during_motion_lets_the_others_stop_never_turn_back(
        ros, stamped):
    """
    Check that the joints a goal does not name hold where they come to rest.

    j1 moves toward 0.9 when a goal naming only j2 comes (now, or stamped 0.3 s ahead): from
    the switch j1 brakes to rest where its stop ends, and never turns back to where it was
    when the goal came.
    """
    node = ros.start_node(setpoint_type='joint_trajectory')
    start = len(ros.setpoints)
    first = ros.next_status(ros.send(joint_goal(JOINTS, [[0.9, 0.0, 0.0]])))
    assert first['state'] == 'accepted', first
    ros.spin_until(lambda: ros.setpoints[-1].points[0].velocities[0] > 0.5, what='j1 moving')
    stamp = node.get_clock().now().nanoseconds * 1e-9 + 0.3 if stamped else None
    second = ros.next_status(ros.send(joint_goal(['j2'], [[0.4]], stamp=stamp)))
    assert second['state'] == 'accepted', second
    ros.wait_state(second['goal_id'], 'succeeded', timeout=5)
    positions, velocities, accelerations, stamps = stream(ros, start)
    assert (np.diff(positions[:, 0]) >= -1e-12).all(), 'j1 turned back'
    assert positions[-1, 1] == pytest.approx(0.4, abs=1e-8)
    assert positions[-1, 0] < 0.9  # stopped short of the first goal's target, at rest
    assert abs(velocities[-1, 0]) < 1e-9
    assert_continuous(positions, velocities, accelerations, stamps)


def test_a_timed_goal_naming_some_joints_with_a_start_point_is_checked_on_those_joints(ros):
    """
    Check a start point at time 0 against the joints the goal names only.

    While j1 moves a timed goal for j2 starts with j2's own position at 0: accepted, though
    j1 is filled in where its stop ends, away from where it is; a j2 start point away from j2
    is refused naming j2.
    """
    # j1's stop (from about 0.2 rad/s) ends further than max_resync_distance from it
    ros.start_node(setpoint_type='joint_trajectory', max_resync_distance=0.002)
    first = ros.next_status(ros.send(joint_goal(JOINTS, [[0.9, 0.0, 0.0]], times=[4.0])))
    assert first['state'] == 'accepted', first
    ros.spin_until(lambda: ros.setpoints[-1].points[0].velocities[0] > 0.2, what='j1 moving')
    wrong = ros.next_status(ros.send(joint_goal(['j2'], [[0.3], [0.4]], times=[0.0, 2.0])))
    assert wrong['state'] == 'rejected', wrong
    assert wrong['reason'].startswith('points[0] is at time_from_start 0 (the start state), '
                                      "but joint 'j2' is at 0.3 there"), wrong
    second = ros.next_status(ros.send(joint_goal(['j2'], [[0.0], [0.4]], times=[0.0, 2.0])))
    assert second['state'] == 'accepted', second
    ros.wait_state(second['goal_id'], 'succeeded', timeout=5)
    assert ros.setpoints[-1].points[0].positions[1] == pytest.approx(0.4, abs=1e-8)


def test_multi_point_goal_timed_by_the_planner(ros):
    ros.start_node()
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[0.3, 0.0, 0.1], [0.0, 0.3, -0.1]])))
    assert goal['state'] == 'accepted', goal
    ros.wait_state(goal['goal_id'], 'succeeded', timeout=6)
    ros.wait_final([0.0, 0.3, -0.1])


def test_start_state_comes_from_joint_states(ros):
    ros.start_node(initial_positions=None)  # no initial positions: needs a driver
    blind = ros.next_status(ros.send(joint_goal(JOINTS, [[0.5, 0.5, 0.5]])))
    assert blind['state'] == 'rejected'
    assert "no start state: nothing received on 'joint_states'" in blind['reason']
    assert not ros.setpoints  # nothing to stream before a start state exists

    feed_joint_states(ros, ['j3', 'extra', 'j1', 'j2'], [0.3, 9.0, 0.1, 0.2])
    goal = ros.next_status(ros.send(joint_goal(['j1'], [[0.0]])))
    assert goal['state'] == 'accepted', goal
    ros.wait_state(goal['goal_id'], 'succeeded')
    assert_allclose(positions_of(ros.setpoints[0]), [0.1, 0.2, 0.3], atol=1e-3)
    ros.wait_final([0.0, 0.2, 0.3])


def test_a_stamped_goal_with_no_earlier_generator_starts_on_time(ros):
    # No initial_positions: the generator is created when the first goal arrives; its stamp
    # (a common client habit: now) must map onto that fresh clock, not be read as ~57 years.
    node = ros.start_node(initial_positions=None)
    feed_joint_states(ros, JOINTS, [0.0, 0.0, 0.0])
    now = node.get_clock().now().nanoseconds * 1e-9
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[0.2, 0.1, 0.0]], stamp=now + 0.2)))
    assert goal['state'] == 'accepted', goal
    ros.wait_state(goal['goal_id'], 'succeeded', timeout=4)
    far = ros.next_status(ros.send(joint_goal(JOINTS, [[0.0, 0.0, 0.0]], stamp=now + 7200)))
    assert far['state'] == 'rejected'
    assert 's in the future: at most 3600 s' in far['reason']


def test_stop_cancels_a_goal_waiting_for_its_stamp(ros):
    # The queued goal arrives mid-motion (spliced at its stamp); the first motion ends before
    # the stamp; a stop then must cancel what was still to come.
    from std_srvs.srv import Trigger

    node, first, queued, later = start_then_queue(ros, [0.6, 0.0, 0.0], [0.8, 0.8, 0.8], 2.0)
    assert ros.node.runner.generator.pending_switch_times  # spliced, not started at rest
    # The first motion has ended: the last 20 setpoints hold the target (to ruckig's rounding:
    # its profile ends within an ulp or two of the target).
    ros.spin_until(lambda: len(ros.setpoints) > 20 and all(
        np.allclose(positions_of(m), [0.6, 0.0, 0.0], rtol=0, atol=1e-12)
        for m in ros.setpoints[-20:]),
        timeout=3, what='the first motion to end')
    response = ros.call(Trigger, 'traj_node/stop', Trigger.Request())
    assert response.success, response.message
    ros.spin_until(lambda: node.get_clock().now().nanoseconds * 1e-9 > later + 0.3, timeout=4,
                   what="time past the queued goal's stamp")
    assert_allclose(positions_of(ros.setpoints[-1]), [0.6, 0.0, 0.0], atol=1e-9)
    assert 'stopped' in ros.states(queued['goal_id'])


def test_goals_are_taken_on_the_intake_node_under_the_nodes_remapped_topic_names(ros):
    # The high-rate inputs live on <name>_intake (its own executor thread), under the names
    # the node itself resolves: a remapping given to traj_node moves them too.
    from rclpy.parameter import Parameter
    from traj_node.ros.node import TrajNode
    from trajectory_msgs.msg import JointTrajectory

    values = {'joint_names': JOINTS, 'initial_positions': [0.0, 0.0, 0.0], **LIMITS}
    node = ros.add(TrajNode(
        context=ros.context, namespace=ros.namespace,
        cli_args=['--ros-args', '-r', '~/joint_goal:=goals_elsewhere',
                  '-r', 'joint_states:=measured'],
        parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))
    ros.node = node
    ros.record(node.writer.message_type, wait_goals=False)
    topic = f'{ros.namespace}/goals_elsewhere'
    publisher = ros.client.create_publisher(JointTrajectory, topic, 10)
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, what='the remapped topic')
    takers = ros.client.get_subscriptions_info_by_topic(topic)
    assert [(info.node_name, info.node_namespace) for info in takers] == [
        ('traj_node_intake', ros.namespace)]
    assert ros.goal_pub.get_subscription_count() == 0  # traj_node/joint_goal: remapped away
    servo = ros.client.get_subscriptions_info_by_topic(f'{ros.namespace}/traj_node/servo_goal')
    assert [info.node_name for info in servo] == ['traj_node_intake']
    ros.spin_until(lambda: ros.client.get_subscriptions_info_by_topic(f'{ros.namespace}/measured'),
                   what='the remapped joint_states')
    measured = ros.client.get_subscriptions_info_by_topic(f'{ros.namespace}/measured')
    assert [info.node_name for info in measured] == ['traj_node_intake']
    before = len(ros.statuses)
    publisher.publish(joint_goal(JOINTS, [[0.2, 0.0, -0.1]]))
    accepted = ros.next_status(before)
    assert accepted['state'] == 'accepted', accepted
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=4)
    ros.wait_final([0.2, 0.0, -0.1])


def test_stale_joint_states_do_not_make_the_stream_jump(ros):
    ros.start_node(setpoint_type='joint_trajectory')
    feed_joint_states(ros, JOINTS, [0.0, 0.0, 0.0])   # once: it goes stale
    start = len(ros.setpoints)
    first = ros.next_status(ros.send(joint_goal(JOINTS, [[0.5, 0.4, 0.3]])))
    ros.wait_state(first['goal_id'], 'succeeded', timeout=4)   # longer than the freshness
    second = ros.next_status(ros.send(joint_goal(['j1'], [[0.6]])))
    ros.wait_state(second['goal_id'], 'succeeded', timeout=4)
    ros.wait_final([0.6, 0.4, 0.3])
    assert_continuous(*stream(ros, start))


def test_parameters_are_validated_on_set(ros):
    from rclpy.parameter import Parameter

    node = ros.start_node()
    cases = [
        (Parameter('method', value='warp_drive'), "method is 'warp_drive': must be one of"),
        (Parameter('timed_method', value='nope'), "timed_method is 'nope'"),
        (Parameter('velocity_scaling', value=0.0),
         r'velocity_scaling is 0.0: must be in \(0, 1\]'),
        (Parameter('acceleration_scaling', value=1.5), 'out of range'),
        (Parameter('max_velocity', value=[1.0, 2.0]),
         'max_velocity has 2 values: expected 1 or 3'),
        (Parameter('max_jerk', value=[-1.0]), "max_jerk of joint 'j1' is -1.0"),
        (Parameter('control_rate', value=50.0), 'read-only'),
        (Parameter('joint_names', value=['a']), 'read-only'),
    ]
    import re

    for parameter, reason in cases:
        result = node.set_parameters([parameter])[0]
        assert not result.successful, parameter.name
        assert re.search(reason, result.reason), (parameter.name, result.reason)
    assert node.get_parameter('method').value == 'ruckig'
    assert node.set_parameters([Parameter('method', value='topp')])[0].successful
    assert node.config.method == 'topp'
    assert node.set_parameters([Parameter('velocity_scaling', value=0.5)])[0].successful
    assert_allclose(node.config.limits.max_velocity, np.array(LIMITS['max_velocity']) * 0.5)


def test_every_msg_example_is_accepted(ros):
    from pathlib import Path

    from geometry_msgs.msg import PoseArray
    from traj_node.ros.send import interface_from_yaml, message_from_yaml, send
    import yaml

    ros.start_node()
    folder = Path(__file__).resolve().parents[1] / 'msg_examples'
    # Action goals and service requests: test_follow_trajectory, test_plan_service and
    # test_cartesian_action send them.
    files = [path for path in sorted(folder.glob('*.yaml'))
             if interface_from_yaml(yaml.safe_load(path.read_text())) is None]
    assert len(files) >= 5
    for path in files:
        msg, suffix = message_from_yaml(yaml.safe_load(path.read_text()))
        if isinstance(msg, PoseArray):  # for the planar 2R fixture: checked by its fields
            assert suffix == 'cartesian_goal' and msg.header.frame_id == 'base_link'
            assert msg.poses[0].orientation.w == pytest.approx(0.7071067811865476)
            continue
        before = len(ros.statuses)
        assert send(msg, f'{ros.namespace}/traj_node/{suffix}', context=ros.context, timeout=3)
        verdict = ros.next_status(before)
        assert verdict['state'] == 'accepted', (path.name, verdict)
        ros.wait_state(verdict['goal_id'], 'succeeded', timeout=8)


def test_send_rejects_a_file_of_unknown_type(tmp_path, capsys):
    from traj_node.ros.send import main

    bad = tmp_path / 'bad.yaml'
    bad.write_text('joint_names: [j1]\nwaypoints: []\n')
    assert main([str(bad)]) == 2
    assert 'cannot tell the message type' in capsys.readouterr().err
    bad.write_text('points: [{positons: [1.0]}]\n')
    assert main([str(bad)]) == 2
    assert 'points[0].positons is not a field of JointTrajectoryPoint' in capsys.readouterr().err


@pytest.mark.parametrize('text', [
    'joint_names: [1, 2]\npoints:\n  - {positions: [0.1, 0.2]}\n',
    'joint_names: [a]\npoints:\n  - {positions: [0.1], time_from_start: {sec: 1.5}}\n',
])
def test_send_rejects_fields_of_the_wrong_type_in_one_line(tmp_path, capsys, text):
    from traj_node.ros.send import main

    bad = tmp_path / 'bad.yaml'
    bad.write_text(text)
    assert main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert 'a field has a value of the wrong type' in err and err.count('\n') == 1


def test_node_with_a_parameter_of_the_wrong_type_exits_2_with_one_line():
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, '-m', 'traj_node.ros.node', '--ros-args', '-p', 'joint_names:=[a]',
         '-p', 'control_rate:=500', '-p', 'max_acceleration:=[1.0]', '-p', 'max_jerk:=[1.0]'],
        capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().count('\n') == 0
    assert 'control_rate' in done.stderr and 'INTEGER' in done.stderr


def test_only_stale_joint_states_and_no_initial_positions_is_rejected_with_their_age(ros):
    ros.start_node(initial_positions=None)
    feed_joint_states(ros, JOINTS, [0.0] * 3)
    heard = time.monotonic()
    ros.spin_until(lambda: time.monotonic() - heard > 0.7, what='the reading to go stale')
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[0.1, 0.1, 0.1]])))
    assert goal['state'] == 'rejected'
    assert "s old (at most 0.5 s) on 'joint_states' and initial_positions is not set" \
        in goal['reason']


def test_a_goal_that_ends_before_its_successors_stamp_succeeds_and_is_not_preempted(ros):
    _, first, second, _ = start_then_queue(ros, [0.3, 0.0, 0.0], [0.0, 0.2, 0.0], 1.5)
    ros.wait_state(first['goal_id'], 'succeeded', timeout=3)
    ros.wait_state(second['goal_id'], 'succeeded', timeout=5)
    assert ros.states(first['goal_id']) == ['accepted', 'executing', 'succeeded']
    assert ros.states(second['goal_id']) == ['accepted', 'executing', 'succeeded']
    ros.wait_final([0.0, 0.2, 0.0])


def test_a_goal_still_running_at_its_successors_stamp_is_preempted_then(ros):
    node, first, second, switch = start_then_queue(ros, [0.9, -0.6, 0.7], [0.0, 0.0, 0.0], 0.4)
    assert 'preempted' not in ros.states(first['goal_id'])  # it goes on until the stamp
    ros.wait_state(first['goal_id'], 'preempted', timeout=3)
    preempted_at = node.get_clock().now().nanoseconds * 1e-9
    assert preempted_at >= switch - 0.05
    ros.wait_state(second['goal_id'], 'succeeded', timeout=5)
