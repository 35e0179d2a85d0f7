"""
The node under load, through its topics and services.

A burst of goals is absorbed with one first and one final status for every goal, a long plan
in the worker process is cancelled by a stop at once, and implausible joint_states never
become the start state.
"""

from conftest import joint_goal, JOINTS, publish_reading
import numpy as np
import pytest
from test_node import assert_continuous, stream

FIRST_STATES = {'accepted', 'rejected', 'superseded'}
FINAL_STATES = {'succeeded', 'preempted', 'stopped', 'rejected', 'superseded'}


def burst_publisher(ros):
    """Return a goal publisher deep enough for a burst (the harness's keeps 10)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory

    publisher = ros.client.create_publisher(
        JointTrajectory, 'traj_node/joint_goal',
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, what='goal subscriber')
    return publisher


def goal_statuses(ros):
    """{goal id: [states]} of the goals (not the joint_states reports)."""
    result = {}
    for status in ros.statuses:
        if status['goal_id'].isdigit():
            result.setdefault(status['goal_id'], []).append(status['state'])
    return result


def test_a_burst_of_goals_gives_every_goal_one_first_and_one_final_status(ros):
    ros.start_node(setpoint_type='joint_trajectory')
    publisher = burst_publisher(ros)
    start = len(ros.setpoints)
    rng = np.random.default_rng(9)
    targets = rng.uniform(-0.8, 0.8, (100, 3))
    for target in targets:
        publisher.publish(joint_goal(JOINTS, [target]))
    ros.spin_until(lambda: len(goal_statuses(ros)) == 100 and all(
        FINAL_STATES & set(states) for states in goal_statuses(ros).values()), timeout=30,
        what='a final status for each of the 100 goals')
    statuses = goal_statuses(ros)
    assert sorted(statuses, key=int) == [str(k) for k in range(1, 101)]  # none lost
    for goal_id, states in statuses.items():
        assert states[0] in FIRST_STATES, (goal_id, states)
        assert sum(state in FINAL_STATES for state in states) == 1, (goal_id, states)
        assert states[-1] in FINAL_STATES, (goal_id, states)
    # Goals overtaken before they were planned are superseded, never planned; the newest
    # goal runs to its target.
    superseded = [g for g, states in statuses.items() if states == ['superseded']]
    assert superseded and statuses['100'] == ['accepted', 'executing', 'succeeded']
    reasons = {s['goal_id']: s['reason'] for s in ros.statuses if s['state'] == 'superseded'}
    first = superseded[0]
    assert reasons[first].startswith('goal ') and reasons[first].endswith(
        'arrived before it was planned')
    ros.wait_final(targets[-1])
    assert_continuous(*stream(ros, start))


def test_a_stop_during_a_long_plan_in_the_worker_cancels_it_at_once(ros):
    from std_srvs.srv import Trigger

    ros.start_node(setpoint_type='joint_trajectory')
    rng = np.random.default_rng(4)
    points = np.clip(np.cumsum(rng.uniform(-0.2, 0.2, (3000, 3)), axis=0), -2.0, 2.0)
    big = ros.send(joint_goal(JOINTS, points))  # seconds of ruckig planning in the worker
    ros.spin_until(lambda: '1' in goal_statuses(ros) or ros.node.runner._plans,
                   what='the long plan to begin')
    response = ros.call(Trigger, 'traj_node/stop', Trigger.Request())
    assert response.success and response.message == 'goal 1 was being planned: cancelled'
    # The worker's plan was interrupted: the next goal is planned at once, not after the
    # seconds the cancelled plan needed.
    verdict = ros.next_status(ros.send(joint_goal(JOINTS, [[0.2, -0.1, 0.3]])), timeout=1.5)
    assert verdict['goal_id'] == '2' and verdict['state'] == 'accepted', verdict
    ros.wait_state('2', 'succeeded')
    assert goal_statuses(ros)['1'] == ['stopped']
    cancelled = ros.statuses[big]
    assert cancelled['reason'] == 'stop requested while it was being planned: not started'


@pytest.mark.parametrize('absurd', [1e300, 1e9, float('nan')], ids=['1e300', '1e9', 'nan'])
def test_absurd_joint_states_are_reported_and_never_become_the_start_state(ros, absurd):
    from sensor_msgs.msg import JointState

    ros.start_node(setpoint_type='joint_trajectory')
    driver = ros.client.create_publisher(JointState, 'joint_states', 10)
    ros.spin_until(lambda: driver.get_subscription_count() > 0, what='joint_states subscriber')
    reading = JointState(name=JOINTS, position=[0.0, absurd, 0.0])

    def refused():
        return [s for s in ros.statuses if s['goal_id'] == 'joint_states']

    ros.spin_until(lambda: (driver.publish(reading), refused())[1], what='the refusal')
    report = refused()[0]
    assert report['state'] == 'refused'
    rule = 'not finite' if absurd != absurd else 'outside [-10000, 10000]'
    assert report['reason'] == (f"joint_states position of joint 'j2' is {absurd:.6g}: {rule}; "
                                'not used as a start state')
    # The next goal starts from the commanded state, and the stream never shows the reading.
    start = len(ros.setpoints)
    verdict = ros.next_status(ros.send(joint_goal(JOINTS, [[0.1, 0.2, 0.1]])))
    assert verdict['state'] == 'accepted', verdict
    ros.wait_state(verdict['goal_id'], 'succeeded')
    positions, *_ = stream(ros, start)
    assert np.isfinite(positions).all() and np.abs(positions).max() <= 0.2 + 1e-9
    # A plausible reading is taken again, and said so.
    ros.spin_until(lambda: (driver.publish(JointState(name=JOINTS, position=[0.1, 0.2, 0.1])),
                            [s for s in refused() if s['state'] == 'plausible'])[1],
                   what='the plausible report')


def test_joint_states_beyond_max_resync_distance_refuse_the_goal_and_the_command_holds(ros):
    from sensor_msgs.msg import JointState

    ros.start_node(setpoint_type='joint_trajectory', max_resync_distance=0.05)
    driver = ros.client.create_publisher(JointState, 'joint_states', 10)

    def feed(positions):
        publish_reading(ros, driver, JOINTS, positions)

    feed([0.0, 0.3, 0.0])   # within the limits, 0.3 rad off
    verdict = ros.next_status(ros.send(joint_goal(JOINTS, [[0.1, 0.1, 0.1]])))
    assert verdict['state'] == 'rejected'
    assert verdict['reason'] == (
        "joint_states position of joint 'j2' is 0.3, 0.3 from the commanded 0: more than "
        'max_resync_distance = 0.05, so the robot is not where it was commanded; no motion '
        'starts (the stream holds the commanded state)')
    ros.spin_for(0.1)
    assert np.allclose(ros.last_positions(), [0.0, 0.0, 0.0], atol=0)
    # Within the distance the measured state is the start (the robot is where it says).
    feed([0.0, 0.04, 0.0])
    published = len(ros.trajectories)
    verdict = ros.next_status(ros.send(joint_goal(JOINTS, [[0.1, 0.1, 0.1]])))
    assert verdict['state'] == 'accepted', verdict
    ros.wait_state(verdict['goal_id'], 'succeeded')
    ros.spin_until(lambda: len(ros.trajectories) > published, what='the plan')
    assert ros.trajectories[-1].points[0].positions.tolist() == [0.0, 0.04, 0.0]


def test_joint_states_stamped_long_ago_are_stale_whenever_they_arrive(ros):
    from sensor_msgs.msg import JointState
    from traj_node.ros.conversions import seconds_to_time

    ros.start_node(setpoint_type='joint_trajectory', initial_positions=None)
    driver = ros.client.create_publisher(JointState, 'joint_states', 10)
    ros.spin_until(lambda: driver.get_subscription_count() > 0, what='joint_states subscriber')
    old = JointState(name=JOINTS, position=[0.1, 0.2, 0.3])
    old.header.stamp = seconds_to_time(ros.client.get_clock().now().nanoseconds * 1e-9 - 5.0)
    ros.spin_until(lambda: (driver.publish(old), ros.node.runner.measured_positions)[1]
                   is not None, what='the reading')
    verdict = ros.next_status(ros.send(joint_goal(JOINTS, [[0.0, 0.0, 0.0]])))
    assert verdict['state'] == 'rejected'
    age = float(verdict['reason'].split('the last message is ')[1].split(' s old')[0])
    assert 5.0 <= age < 7.0, verdict['reason']
