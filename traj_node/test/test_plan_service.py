"""
``~/plan`` through a real service client.

The plan's knots are the core's plan (exact), from the commanded state or a given start, with
the method asked for; bad requests say which field; nothing moves.
"""

import math
import re

from conftest import joint_goal, JOINTS, LIMITS, publish_reading
import numpy as np
import pytest

srv = pytest.importorskip('traj_node_interfaces.srv')
from traj_node_interfaces.srv import PlanTrajectory  # noqa: E402


def request(goal, method='', start=None):
    from sensor_msgs.msg import JointState

    message = PlanTrajectory.Request()
    message.goal = goal
    message.method = method
    message.start = start or JointState()
    return message


def knots(response):
    from traj_node.ros.conversions import stamp_seconds

    points = response.trajectory.points
    t = np.array([stamp_seconds(p.time_from_start) for p in points])
    p, v, a = (np.array([getattr(point, f) for point in points])
               for f in ('positions', 'velocities', 'accelerations'))
    return t, p, v, a


def core_plan(method, start, points, times=None):
    from traj_node.core import plan
    from traj_node.core.request import PlanRequest

    waypoints = [{'positions': start, 'velocities': [0.0] * 3, 'accelerations': [0.0] * 3,
                  'time': 0.0 if times else None}]
    for k, positions in enumerate(points):
        waypoints.append({'positions': positions, 'time': times[k] if times else None})
    options = {'via_velocity': 'continuous'} if times and method in ('cubic', 'quintic') else {}
    return plan(PlanRequest.create(method, JOINTS, waypoints, LIMITS, options))


def test_an_untimed_goal_is_planned_from_the_commanded_state_and_nothing_moves(ros):
    ros.start_node()
    response = ros.call(PlanTrajectory, 'traj_node/plan', request(
        joint_goal(JOINTS, [[0.5, -0.2, 0.3]]), method='quintic'))
    assert response.success, response.message
    expected = core_plan('quintic', [0.0, 0.0, 0.0], [[0.5, -0.2, 0.3]])
    t, p, v, a = knots(response)
    assert response.duration == pytest.approx(expected.duration, abs=1e-9)
    assert t[-1] == pytest.approx(expected.duration, abs=1e-9)
    sample = expected.sample(t)
    np.testing.assert_allclose(p, sample.positions, atol=1e-9)
    np.testing.assert_allclose(v, sample.velocities, atol=1e-9)
    np.testing.assert_allclose(a, sample.accelerations, atol=1e-9)
    assert list(response.trajectory.joint_names) == JOINTS
    assert not ros.node.runner.moving
    ros.spin_for(0.1)
    np.testing.assert_allclose(ros.last_positions(), [0.0, 0.0, 0.0], atol=0)
    assert not any(s['state'] == 'accepted' for s in ros.statuses)


def test_a_timed_goal_from_a_given_start_with_the_default_timed_method(ros):
    from sensor_msgs.msg import JointState

    ros.start_node()
    start = JointState(name=['j2'], position=[0.1])
    response = ros.call(PlanTrajectory, 'traj_node/plan', request(
        joint_goal(JOINTS, [[0.2, 0.3, 0.1], [0.4, 0.0, 0.2]], times=[1.0, 2.5]),
        start=start))
    assert response.success, response.message
    expected = core_plan('quintic', [0.0, 0.1, 0.0], [[0.2, 0.3, 0.1], [0.4, 0.0, 0.2]],
                         times=[1.0, 2.5])
    t, p, _, _ = knots(response)
    assert response.duration == pytest.approx(2.5, abs=1e-12)
    np.testing.assert_allclose(p, expected.sample(t).positions, atol=1e-9)
    np.testing.assert_allclose(p[0], [0.0, 0.1, 0.0], atol=1e-12)


@pytest.mark.parametrize('build, message', [
    (lambda: request(joint_goal(JOINTS, [[0.1, math.inf, 0.0]])),
     'points[0].positions[1] is inf: must be finite'),
    (lambda: request(joint_goal(['j1', 'j7'], [[0.1, 0.2]])),
     "joint_names[1] 'j7' is not a joint of this node (known: j1, j2, j3)"),
    (lambda: request(joint_goal(JOINTS, [[0.1, 0.2, 0.3]]), method='warp_drive'), 'warp_drive'),
    (lambda: request(joint_goal(JOINTS, [[2.0, 0.0, 0.0]], times=[0.5])), 'j1'),
])
def test_a_bad_request_says_which_field_and_why(ros, build, message):
    ros.start_node()
    response = ros.call(PlanTrajectory, 'traj_node/plan', build())
    assert not response.success
    assert message in response.message, response.message
    assert len(response.trajectory.points) == 0


def test_a_bad_start_names_its_field(ros):
    from sensor_msgs.msg import JointState

    ros.start_node()
    response = ros.call(PlanTrajectory, 'traj_node/plan', request(
        joint_goal(JOINTS, [[0.1, 0.2, 0.3]]), start=JointState(name=['j1', 'j2'],
                                                                position=[0.1])))
    assert not response.success
    assert response.message == ('start.position has 1 values: expected 2 (one per start.name '
                                'entry) or none')


def test_a_start_naming_a_joint_twice_and_a_stamp_an_hour_ahead_are_refused_as_goals_are(ros):
    from sensor_msgs.msg import JointState

    node = ros.start_node()
    twice = ros.call(PlanTrajectory, 'traj_node/plan', request(
        joint_goal(JOINTS, [[0.1, 0.2, 0.3]]),
        start=JointState(name=['j1', 'j1'], position=[0.1, 0.3])))
    assert (twice.success, twice.message) == (
        False, "start.name has 'j1' twice: names must be unique")
    stamp = node.get_clock().now().nanoseconds * 1e-9 + 7200.0
    goal = joint_goal(JOINTS, [[0.1, 0.2, 0.3]], stamp=stamp)
    late = ros.call(PlanTrajectory, 'traj_node/plan', request(goal))
    assert not late.success
    # 7200 s less the milliseconds since the stamp was taken
    refusal = (r'header\.stamp is 7(200|199\.\d+) s in the future: at most 3600 s \(a stamp in '
               r'another clock\?\)')
    assert re.fullmatch(refusal, late.message), late.message
    executed = ros.next_status(ros.send(goal))  # the goal itself: the same refusal
    assert executed['state'] == 'rejected'
    assert re.fullmatch(refusal, executed['reason']), executed


def test_a_stamp_an_hour_ahead_is_refused_before_any_commanded_state_too(ros):
    from sensor_msgs.msg import JointState

    node = ros.start_node(initial_positions=None)
    stamp = node.get_clock().now().nanoseconds * 1e-9 + 7200.0
    start = JointState(name=JOINTS, position=[0.0, 0.0, 0.0])
    late = ros.call(PlanTrajectory, 'traj_node/plan', request(
        joint_goal(JOINTS, [[0.1, 0.2, 0.3]], stamp=stamp), start=start))
    assert not late.success
    assert re.fullmatch(r'header\.stamp is 7(200|199\.\d+) s in the future: at most 3600 s '
                        r'\(a stamp in another clock\?\)', late.message), late.message
    soon = ros.call(PlanTrajectory, 'traj_node/plan', request(
        joint_goal(JOINTS, [[0.1, 0.2, 0.3]], stamp=stamp - 7000.0), start=start))
    assert soon.success, soon.message


def test_a_plan_naming_some_joints_while_moving_holds_the_others_where_they_stop(ros):
    """The joints the goal does not name end where the stop of the start state ends."""
    from sensor_msgs.msg import JointState
    from traj_node.core import OnlineGenerator, State
    from traj_node.core.request import Limits

    ros.start_node()
    start = JointState(name=JOINTS, position=[0.2, 0.0, 0.0], velocity=[0.8, 0.0, 0.0])
    response = ros.call(PlanTrajectory, 'traj_node/plan', request(
        joint_goal(['j2'], [[0.4]]), method='ruckig', start=start))
    assert response.success, response.message
    stopper = OnlineGenerator(JOINTS, Limits.create(JOINTS, **LIMITS), 0.005, [0.2, 0, 0])
    stop = stopper.stopping_trajectory(State(np.array([0.2, 0.0, 0.0]),
                                             np.array([0.8, 0.0, 0.0]), np.zeros(3)))
    rest = stop.at_time(stop.end_time)[0]
    _, p, v, _ = knots(response)
    np.testing.assert_allclose(p[-1], [rest[0], 0.4, 0.0], atol=1e-8)
    assert (np.diff(p[:, 0]) >= -1e-12).all()  # j1 never turns back
    assert rest[0] > 0.25


def test_the_plan_starts_where_the_goal_would_from_fresh_joint_states(ros):
    """
    Check the start of an empty ``start`` against the topic's rule.

    At rest a goal starts from fresh joint_states within max_resync_distance (0.1) of the
    commanded state, and is refused beyond it: the plan does the same.
    """
    from sensor_msgs.msg import JointState

    ros.start_node()
    driver = ros.client.create_publisher(JointState, 'joint_states', 10)

    def reading(positions):
        publish_reading(ros, driver, JOINTS, positions)
        return ros.call(PlanTrajectory, 'traj_node/plan', request(
            joint_goal(JOINTS, [[0.5, -0.2, 0.3]]), method='quintic'))

    response = reading([0.08, 0.0, 0.0])
    assert response.success, response.message
    expected = core_plan('quintic', [0.08, 0.0, 0.0], [[0.5, -0.2, 0.3]])
    t, p, _, _ = knots(response)
    np.testing.assert_allclose(p[0], [0.08, 0.0, 0.0], atol=1e-12)
    assert response.duration == pytest.approx(expected.duration, abs=1e-9)
    response = reading([0.3, 0.0, 0.0])
    assert not response.success
    assert response.message == (
        "joint_states position of joint 'j1' is 0.3, 0.3 from the commanded 0: more than "
        'max_resync_distance = 0.1, so the robot is not where it was commanded; no motion '
        'starts (the stream holds the commanded state)')
    # A start that names j1 takes it from the request: the reading's gap on j1 does not count.
    named = ros.call(PlanTrajectory, 'traj_node/plan', request(
        joint_goal(JOINTS, [[0.5, -0.2, 0.3]]), method='quintic',
        start=JointState(name=['j1'], position=[0.2])))
    assert named.success, named.message
    np.testing.assert_allclose(knots(named)[1][0], [0.2, 0.0, 0.0], atol=1e-12)
