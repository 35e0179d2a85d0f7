"""
``~/follow_joint_trajectory`` through a real rclpy ActionClient.

Success with feedback, every rejection and result code, cancel, preemption with a continuous
stream, and tolerance aborts against the lagging and the stuck simulated robot.
"""

import math
import re

from conftest import joint_goal, JOINTS, send_msg_examples
import numpy as np
import pytest

control_msgs = pytest.importorskip('control_msgs.action')
from control_msgs.action import FollowJointTrajectory  # noqa: E402, I100
from control_msgs.msg import JointComponentTolerance, JointTolerance  # noqa: E402

Result = FollowJointTrajectory.Result


def test_the_action_has_the_jazzy_fields_and_codes():
    """
    Check that the action has the Jazzy fields and codes.

    Interoperability depends on identical names and types (the stand-in is built from
    this list; a real control_msgs passes it too).
    """
    assert FollowJointTrajectory.Goal.get_fields_and_field_types() == {
        'trajectory': 'trajectory_msgs/JointTrajectory',
        'multi_dof_trajectory': 'trajectory_msgs/MultiDOFJointTrajectory',
        'path_tolerance': 'sequence<control_msgs/JointTolerance>',
        'component_path_tolerance': 'sequence<control_msgs/JointComponentTolerance>',
        'goal_tolerance': 'sequence<control_msgs/JointTolerance>',
        'component_goal_tolerance': 'sequence<control_msgs/JointComponentTolerance>',
        'goal_time_tolerance': 'builtin_interfaces/Duration'}
    assert Result.get_fields_and_field_types() == {'error_code': 'int32',
                                                   'error_string': 'string'}
    assert (Result.SUCCESSFUL, Result.INVALID_GOAL, Result.INVALID_JOINTS,
            Result.OLD_HEADER_TIMESTAMP, Result.PATH_TOLERANCE_VIOLATED,
            Result.GOAL_TOLERANCE_VIOLATED) == (0, -1, -2, -3, -4, -5)
    assert FollowJointTrajectory.Feedback.get_fields_and_field_types() == {
        'header': 'std_msgs/Header', 'joint_names': 'sequence<string>',
        'desired': 'trajectory_msgs/JointTrajectoryPoint',
        'actual': 'trajectory_msgs/JointTrajectoryPoint',
        'error': 'trajectory_msgs/JointTrajectoryPoint',
        'multi_dof_joint_names': 'sequence<string>',
        'multi_dof_desired': 'trajectory_msgs/MultiDOFJointTrajectoryPoint',
        'multi_dof_actual': 'trajectory_msgs/MultiDOFJointTrajectoryPoint',
        'multi_dof_error': 'trajectory_msgs/MultiDOFJointTrajectoryPoint'}
    assert JointTolerance.get_fields_and_field_types() == {
        'name': 'string', 'position': 'double', 'velocity': 'double', 'acceleration': 'double'}
    assert JointComponentTolerance.get_fields_and_field_types() == {
        'joint_name': 'string', 'component': 'uint16', 'position': 'double',
        'velocity': 'double', 'acceleration': 'double'}
    assert (JointComponentTolerance.X_AXIS, JointComponentTolerance.ROTATION) == (1, 5)


class ActionHarness:
    """The node with its simulated robot in the test's executor, and an ActionClient."""

    def __init__(self, ros, **parameters):
        from rclpy.action import ActionClient
        from traj_node.ros.sim import SimulatedRobot

        self.ros = ros
        node = ros.start_node(setpoint_type='joint_trajectory', **parameters)
        self.sim = ros.add(SimulatedRobot.for_node(node))
        self.client = ActionClient(ros.client, FollowJointTrajectory,
                                   'traj_node/follow_joint_trajectory')
        ros.spin_until(self.client.server_is_ready, what='the action server')
        ros.spin_until(lambda: ros.node.runner.commanded_and_measured()[1] is not None,
                       what='joint_states from the simulated robot')
        self.feedback = []

    def send(self, goal):
        future = self.client.send_goal_async(goal, feedback_callback=self.feedback.append)
        self.ros.spin_until(future.done, what='the goal response')
        return future.result()

    def result(self, handle, timeout=10.0):
        future = handle.get_result_async()
        self.ros.spin_until(future.done, timeout, what='the action result')
        return future.result()


def trajectory_goal(points, times=None, names=JOINTS, stamp=None, **fields):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint

    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = list(names)
    for k, positions in enumerate(points):
        t = 0.0 if times is None else times[k]
        goal.trajectory.points.append(JointTrajectoryPoint(
            positions=[float(x) for x in positions],
            time_from_start=Duration(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))))
    if stamp is not None:
        goal.trajectory.header.stamp = stamp
    for name, value in fields.items():
        setattr(goal, name, value)
    return goal


def path_tolerance(position, names=JOINTS):
    return [JointTolerance(name=n, position=position) for n in names]


def assert_continuous(ros):
    """Assert the stream never jumps, whatever ended the goals (test_node's per-stamp check)."""
    from test_node import assert_continuous as check
    from traj_node.ros.conversions import stamp_seconds

    stamps = np.array([stamp_seconds(m.header.stamp) for m in ros.setpoints])
    p, v, a = (np.array([getattr(m.points[0], field) for m in ros.setpoints])
               for field in ('positions', 'velocities', 'accelerations'))
    check(p, v, a, stamps)


def test_a_goal_succeeds_with_feedback_and_its_status_is_the_same_story(ros):
    from action_msgs.msg import GoalStatus

    h = ActionHarness(ros)
    handle = h.send(trajectory_goal([[0.4, -0.3, 0.2]], goal_tolerance=[
        JointTolerance(name=n, position=0.01) for n in JOINTS]))
    assert handle.accepted
    done = h.result(handle)
    assert done.status == GoalStatus.STATUS_SUCCEEDED
    assert (done.result.error_code, done.result.error_string) == (
        Result.SUCCESSFUL, 'succeeded')
    assert h.feedback, 'no feedback'
    last = h.feedback[-1].feedback
    assert list(last.joint_names) == JOINTS
    assert len(last.desired.positions) == len(last.actual.positions) == 3
    np.testing.assert_allclose(
        np.array(last.error.positions),
        np.array(last.desired.positions) - np.array(last.actual.positions))
    ros.wait_final([0.4, -0.3, 0.2])
    ros.spin_until(lambda: any(s['state'] == 'succeeded' for s in ros.statuses),
                   what='the final status')
    ids = {s['goal_id'] for s in ros.statuses}
    assert len(ids) == 1
    assert ros.states(ids.pop()) == ['accepted', 'executing', 'settling', 'succeeded']


@pytest.mark.parametrize('build, code, reason', [
    (lambda: trajectory_goal([[0.1, 0.2, 9.0]], names=['j1', 'j2', 'j9']), 'INVALID_JOINTS',
     "trajectory.joint_names[2] 'j9' is not a joint of this node (known: j1, j2, j3)"),
    (lambda: trajectory_goal([[0.1, 0.2]], names=['j1', 'j2']), 'INVALID_JOINTS',
     'trajectory.joint_names lacks j3: a goal must name every joint '
     '(allow_partial_joints_goal is false)'),
    (lambda: trajectory_goal([[0.1, 0.1, 0.1]], names=['j1', 'j1', 'j3']), 'INVALID_JOINTS',
     "trajectory.joint_names has 'j1' twice: names must be unique"),
    (lambda: trajectory_goal([]), 'INVALID_GOAL',
     'trajectory.points is empty: a goal needs at least one point'),
    (lambda: trajectory_goal([[0.1, math.nan, 0.1]]), 'INVALID_GOAL',
     'trajectory.points[0].positions[1] is nan: must be finite'),
    (lambda: trajectory_goal([[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]], times=[1.0, 0.5]),
     'INVALID_GOAL', 'trajectory.points[1].time_from_start is 0.5 s after 1 s: times must be '
     'strictly increasing'),
    (lambda: trajectory_goal([[0.1, 0.1, 0.1]], path_tolerance=[JointTolerance(name='j7')]),
     'INVALID_GOAL', "path_tolerance[0].name 'j7' is not a joint of this node (known: j1, j2, "
     'j3)'),
])
def test_bad_goals_are_rejected_at_the_goal_callback_with_the_reason_on_status(
        ros, build, code, reason):
    h = ActionHarness(ros)
    handle = h.send(build())
    assert not handle.accepted
    ros.spin_until(lambda: any(s['state'] == 'rejected' for s in ros.statuses),
                   what='the rejection on ~/status')
    rejected = next(s for s in ros.statuses if s['state'] == 'rejected')
    assert rejected['reason'] == f'FollowJointTrajectory goal: {code}: {reason}'
    assert ros.node.runner.generator.working is False  # nothing moved


def test_a_stamp_far_in_the_past_is_refused_a_recent_one_starts_now(ros):
    h = ActionHarness(ros)
    now = ros.node.get_clock().now()
    old = (now.nanoseconds - int(2e9))
    from builtin_interfaces.msg import Time
    handle = h.send(trajectory_goal([[0.1, 0.1, 0.1]], stamp=Time(
        sec=old // 10**9, nanosec=old % 10**9)))
    assert not handle.accepted
    ros.spin_until(lambda: any(s['state'] == 'rejected' for s in ros.statuses),
                   what='the rejection')
    reason = next(s for s in ros.statuses if s['state'] == 'rejected')['reason']
    assert reason.startswith('FollowJointTrajectory goal: OLD_HEADER_TIMESTAMP: '
                             'trajectory.header.stamp is 2')
    assert reason.endswith('s in the past: at most 0.5 s (goal_time_tolerance, '
                           'header_age_tolerance)')
    recent = now.nanoseconds - int(0.1e9)
    handle = h.send(trajectory_goal([[0.1, 0.1, 0.1]], stamp=Time(
        sec=recent // 10**9, nanosec=recent % 10**9)))
    assert handle.accepted
    assert h.result(handle).result.error_code == Result.SUCCESSFUL


def test_the_stamps_age_is_judged_at_acceptance_only(ros):
    # The execute callback checks the goal again (joint_states may have gone stale), but a
    # stamp that was young enough when the goal was accepted is not refused for the time the
    # goal then waited (the two callbacks run apart, on a loaded executor by milliseconds).
    ActionHarness(ros)
    from builtin_interfaces.msg import Time
    old = ros.node.get_clock().now().nanoseconds - int(2e9)
    goal = trajectory_goal([[0.1, 0.1, 0.1]], stamp=Time(sec=old // 10**9,
                                                         nanosec=old % 10**9))
    from traj_node.ros.follow_trajectory import _Refused

    server = ros.node.follow_trajectory
    with pytest.raises(_Refused, match=r'^trajectory.header.stamp is 2.* s in the past') as error:
        server._validate(goal)
    assert error.value.code == 'OLD_HEADER_TIMESTAMP'
    joint_goal, _ = server._validate(goal, accepting=False)
    assert joint_goal.start_stamp == pytest.approx(old * 1e-9)


@pytest.mark.parametrize('cancel', [False, True], ids=['alone', 'canceled-meanwhile'])
def test_a_goal_the_execute_callback_refuses_is_on_status_and_ends_by_its_cancel(ros, cancel):
    """
    Check a goal accepted with fresh joint_states but refused when it is executed.

    Its tolerances cannot be checked once joint_states went stale. The execute callback is
    held until they are stale (the simulated robot stops publishing) and, in the second case,
    until the client's cancel of the goal is pending. The goal is on ``~/status`` as rejected,
    and ends ABORTED, or CANCELED when its client had canceled it, the result saying why.
    """
    import time

    from action_msgs.msg import GoalStatus
    from conftest import spun_in_thread

    h = ActionHarness(ros)
    server = ros.node.follow_trajectory
    check = server.prepare

    def held_check(request, record):
        deadline = time.monotonic() + 10.0
        while (ros.node.runner.commanded_and_measured()[1] is not None
               or cancel and not record.handle.is_cancel_requested):
            assert time.monotonic() < deadline, 'joint_states stale and the cancel pending'
            time.sleep(0.005)
        return check(request, record)

    server.prepare = held_check
    with spun_in_thread(ros.node, ros.context, 2.0):
        handle = h.send(trajectory_goal([[0.3, 0.0, 0.0]], goal_tolerance=[
            JointTolerance(name='j1', position=0.01)]))
        assert handle.accepted
        ros.executor.remove_node(h.sim)  # no more joint_states
        if cancel:
            response = handle.cancel_goal_async()
            ros.spin_until(response.done, what='the cancel response')
            assert len(response.result().goals_canceling) == 1
        done = h.result(handle)
    assert done.status == (GoalStatus.STATUS_CANCELED if cancel else GoalStatus.STATUS_ABORTED)
    assert done.result.error_code == Result.INVALID_GOAL
    stale = ("position tolerances are to be checked (the goal's or the constraints.* "
             "defaults) but no fresh joint_states arrive on 'joint_states': they cannot be "
             'checked')
    assert done.result.error_string == f'rejected: {stale}'
    ros.spin_until(lambda: any(s['state'] == 'rejected' for s in ros.statuses),
                   what='the rejection on ~/status')
    assert [s['reason'] for s in ros.statuses if s['state'] == 'rejected'] == [
        f'FollowJointTrajectory goal: INVALID_GOAL: {stale}']
    assert not [s for s in ros.statuses if s['state'] == 'accepted']


def test_partial_goals_with_allow_partial_joints_goal(ros):
    h = ActionHarness(ros, allow_partial_joints_goal=True)
    handle = h.send(trajectory_goal([[0.3]], names=['j2']))
    assert handle.accepted
    assert h.result(handle).result.error_code == Result.SUCCESSFUL
    ros.wait_final([0.0, 0.3, 0.0])


def test_a_timed_goal_beyond_the_limits_ends_with_invalid_goal(ros):
    from action_msgs.msg import GoalStatus

    h = ActionHarness(ros)
    handle = h.send(trajectory_goal([[1.0, 0.0, 0.0]], times=[0.1]))  # 10 rad/s > 1
    assert handle.accepted
    done = h.result(handle)
    assert done.status == GoalStatus.STATUS_ABORTED
    assert done.result.error_code == Result.INVALID_GOAL
    assert done.result.error_string.startswith('rejected: ')
    assert 'j1' in done.result.error_string


def test_a_stuck_joint_aborts_with_path_tolerance_violated_and_the_stream_stops_smoothly(ros):
    from action_msgs.msg import GoalStatus

    h = ActionHarness(ros, simulate_stuck_joints='j2')
    handle = h.send(trajectory_goal([[0.5, -0.6, 0.4]], path_tolerance=path_tolerance(0.05)))
    assert handle.accepted
    done = h.result(handle)
    assert done.status == GoalStatus.STATUS_ABORTED
    assert done.result.error_code == Result.PATH_TOLERANCE_VIOLATED
    # Detected at the first tick whose reading is off by more than 0.05 (how far past 0.05
    # depends on how often the simulated robot publishes on a busy machine).
    assert re.fullmatch(r"aborted: path_tolerance: joint 'j2' position error ([0-9.]+) > 0\.05 "
                        r'\(desired -[0-9.]+, actual 0\)', done.result.error_string)
    ros.spin_until(lambda: not ros.node.runner.moving, what='the stop to come to rest')
    ros.spin_for(0.1)
    assert_continuous(ros)
    assert abs(ros.last_positions()[1]) < 0.45  # stopped early, not at -0.6


def test_a_lagging_robot_misses_the_goal_time_and_aborts_with_goal_tolerance_violated(ros):
    from builtin_interfaces.msg import Duration

    h = ActionHarness(ros, simulate_time_constant=1.0)  # a slow robot: 1 s lag
    handle = h.send(trajectory_goal(
        [[0.3, 0.0, 0.0]], goal_tolerance=[JointTolerance(name='j1', position=0.001)],
        goal_time_tolerance=Duration(sec=0, nanosec=100_000_000)))
    assert handle.accepted
    done = h.result(handle)
    assert done.result.error_code == Result.GOAL_TOLERANCE_VIOLATED
    assert done.result.error_string.startswith(
        "aborted: goal_tolerance: joint 'j1' position error ")
    assert done.result.error_string.endswith(
        "0.1 s after the trajectory's end (goal_time_tolerance)")


def cancel_once_moving(ros, h, handle):
    """Cancel the goal of ``handle`` once the motion runs with feedback; the cancel is taken."""
    ros.spin_until(lambda: ros.node.runner.moving and h.feedback, what='the motion')
    cancel = handle.cancel_goal_async()
    ros.spin_until(cancel.done, what='the cancel response')
    assert len(cancel.result().goals_canceling) == 1


def test_cancel_brings_the_robot_to_rest_then_ends_canceled(ros):
    from action_msgs.msg import GoalStatus
    from traj_node.ros.conversions import stamp_seconds

    h = ActionHarness(ros)
    handle = h.send(trajectory_goal([[0.9, -0.9, 0.9]]))
    cancel_once_moving(ros, h, handle)
    done = h.result(handle)
    ended = ros.node.get_clock().now().nanoseconds * 1e-9
    assert done.status == GoalStatus.STATUS_CANCELED
    assert not ros.node.runner.moving  # at rest when the result came

    def at_rest(msg):
        return np.abs(np.array(msg.points[0].velocities)).max() < 1e-12

    # the setpoints published before the result may still be on their way: wait for the
    # stream to pass the result's time, then every setpoint after it is at rest
    ros.spin_until(lambda: stamp_seconds(ros.setpoints[-1].header.stamp) > ended + 0.05,
                   timeout=2.0, what='setpoints after the result')
    after = [m for m in ros.setpoints if stamp_seconds(m.header.stamp) >= ended]
    assert after and all(at_rest(m) for m in after)
    assert_continuous(ros)


def test_a_new_goal_preempts_from_the_commanded_state_and_the_old_one_is_aborted(ros):
    from action_msgs.msg import GoalStatus

    h = ActionHarness(ros)
    # A slow timed goal: the switch to a new goal is planned a lead ahead that grows with the
    # recent planning times (the first plan also starts the worker), so give it room.
    first = h.send(trajectory_goal([[1.0, -1.0, 1.0]], times=[8.0]))
    ros.spin_until(lambda: ros.node.runner.moving and h.feedback, what='the first motion')
    second = h.send(trajectory_goal([[-0.2, 0.3, -0.1]]))
    assert second.accepted
    old = h.result(first)
    assert old.status == GoalStatus.STATUS_ABORTED
    assert old.result.error_code == Result.INVALID_GOAL
    assert old.result.error_string.startswith('preempted: goal ')
    assert old.result.error_string.endswith(' took over')
    assert h.result(second).result.error_code == Result.SUCCESSFUL
    ros.wait_final([-0.2, 0.3, -0.1])
    assert_continuous(ros)


def test_traj_send_sends_the_msg_examples_action_goal_and_plan_request(ros):
    """
    Check that traj-send sends the msg_examples action goal and plan request.

    msg_examples/follow_joint_trajectory_goal.yaml and plan_request.yaml, as traj-send
    sends them: the goal succeeds with feedback, the plan comes back.
    """
    ActionHarness(ros)
    outcome = send_msg_examples(ros, ['follow_joint_trajectory_goal.yaml', 'plan_request.yaml'])
    accepted, feedback, result = outcome['follow_joint_trajectory_goal.yaml']
    assert accepted and feedback > 0
    assert (result.error_code, result.error_string) == (Result.SUCCESSFUL, 'succeeded')
    response = outcome['plan_request.yaml']
    assert response.success, response.message
    assert response.duration == pytest.approx(2.5, abs=1e-12)


def test_a_canceled_goal_ends_when_a_newer_goal_takes_over_its_stop(ros):
    """
    Check that a canceled goal's result comes when a newer goal takes over its stop.

    The cancel's jerk-limited stop is over once a newer goal takes over the motion: the
    result comes then, not when the newer goal's motion ends.
    """
    from action_msgs.msg import GoalStatus

    h = ActionHarness(ros)
    first = h.send(trajectory_goal([[0.9, -0.9, 0.9]]))
    cancel_once_moving(ros, h, first)
    second = h.send(trajectory_goal([[-0.9, 0.9, -0.9]], times=[6.0]))
    assert second.accepted
    later = second.get_result_async()
    done = h.result(first, timeout=3.0)  # the second goal moves for 6 s
    assert done.status == GoalStatus.STATUS_CANCELED
    assert (done.result.error_code, done.result.error_string) == (
        Result.SUCCESSFUL, 'canceled: canceled by its client')
    assert not later.done()
    ros.spin_until(lambda: 'executing' in ros.states('2'), what='the second goal executing')
    assert ros.states('1') == ['accepted', 'executing', 'canceled']


def test_a_canceled_goal_ends_when_servo_targets_take_over_its_stop(ros):
    """
    Check that a canceled goal's result comes when servo targets take over its stop.

    Servo targets replace the cancel's stop with motions of no goal: the result comes then,
    while the targets keep the robot moving, not once they stop.
    """
    import time

    from action_msgs.msg import GoalStatus
    from trajectory_msgs.msg import JointTrajectory

    h = ActionHarness(ros)
    first = h.send(trajectory_goal([[0.9, -0.9, 0.9]]))
    publisher = ros.client.create_publisher(JointTrajectory, 'traj_node/servo_goal', 10)
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, what='servo subscriber')
    cancel_once_moving(ros, h, first)
    result = first.get_result_async()
    start = time.monotonic()

    def servo_until_result():
        phase = 2.0 * (time.monotonic() - start)  # a target circling at 1 rad/s
        publisher.publish(joint_goal(JOINTS, [[0.3 * math.sin(phase), 0.3 * math.cos(phase),
                                               0.0]]))
        return result.done()

    ros.spin_until(servo_until_result, timeout=3.0, what='the result while servo targets come')
    assert ros.node.runner.moving  # the targets still move the robot
    assert result.result().status == GoalStatus.STATUS_CANCELED
    assert result.result().result.error_string == 'canceled: canceled by its client'
    ros.spin_until(lambda: 'canceled' in ros.states('1'), what='the canceled status')
    assert ros.states('1') == ['accepted', 'executing', 'canceled']


def test_a_cancel_right_after_acceptance_is_accepted_and_ends_the_goal_canceled(ros):
    """
    Check that a cancel sent as soon as a goal is accepted always ends it CANCELED.

    The node spins on its own multi-threaded executor, as in main(): the cancel may come
    before the execute callback has handed the goal to the runner (a long goal is checked
    again there first), and the goal's end before rclpy has taken the cancel. As a
    joint_trajectory_controller does, the node accepts the cancel of any goal of its own.
    """
    from action_msgs.msg import GoalStatus
    from conftest import cancel_right_after_acceptance, spun_in_thread

    h = ActionHarness(ros)
    s = np.linspace(0.0, 1.0, 1000)
    ramp = 6 * s**5 - 15 * s**4 + 10 * s**3
    long_goal = trajectory_goal([[0.5 * x, 0.0, 0.0] for x in ramp], times=list(1.0 + 3.0 * s))
    with spun_in_thread(ros.node, ros.context, 2.0):
        for trial in range(12):
            sent = (long_goal if trial % 4 == 0
                    else trajectory_goal([[0.5, 0.0, 0.0]], times=[3.0]))
            outcome = (trial, *cancel_right_after_acceptance(ros, h, sent))
            assert outcome[1:4] == (1, GoalStatus.STATUS_CANCELED, Result.SUCCESSFUL), outcome
            assert outcome[4].startswith('canceled: canceled by its client'), outcome
