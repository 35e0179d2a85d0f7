"""
The lifecycle node driven by a lifecycle client (lifecycle_msgs services).

Configure reads the limits, activate streams, deactivate stops jerk-limited and ends every
goal, cleanup releases everything, and a bad parameter fails configure with the node left
unconfigured.
"""

from conftest import joint_goal, JOINTS, LIMITS
import numpy as np
from numpy.testing import assert_allclose

PERIOD = 1.0 / 200.0


def start_lifecycle(ros, **parameters):
    from rclpy.parameter import Parameter
    from traj_node.ros.lifecycle_node import LifecycleTrajNode

    values = {'joint_names': JOINTS, 'initial_positions': [0.0, 0.0, 0.0],
              'control_rate': 200.0, 'setpoint_type': 'joint_trajectory', **LIMITS}
    values.update(parameters)
    node = LifecycleTrajNode(context=ros.context, namespace=ros.namespace, parameter_overrides=[
        Parameter(name, value=value) for name, value in values.items() if value is not None])
    ros.node = ros.add(node)
    record(ros)
    return node


def record(ros):
    """
    Set up the harness's recorders of setpoints and statuses.

    They do not wait for the node's subscriptions (an unconfigured node has none).
    """
    import time

    from diagnostic_msgs.msg import DiagnosticStatus
    from traj_node.ros.conversions import status_values
    from trajectory_msgs.msg import JointTrajectory

    ros.setpoints, ros.arrivals, ros.statuses, ros.trajectories = [], [], [], []

    def on_setpoint(msg):
        ros.setpoints.append(msg)
        ros.arrivals.append(time.monotonic())

    ros.client.create_subscription(JointTrajectory, 'traj_node/setpoint', on_setpoint, 1000)
    ros.client.create_subscription(DiagnosticStatus, 'traj_node/status',
                                   lambda msg: ros.statuses.append(status_values(msg)), 1000)
    ros.goal_pub = ros.client.create_publisher(JointTrajectory, 'traj_node/joint_goal', 10)


def change(ros, transition):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    request = ChangeState.Request(transition=Transition(id=transition))
    return ros.call(ChangeState, 'traj_node/change_state', request, timeout=10).success


def state(ros):
    from lifecycle_msgs.srv import GetState

    return ros.call(GetState, 'traj_node/get_state', GetState.Request()).current_state.label


def count_for(ros, seconds):
    before = len(ros.setpoints)
    ros.spin_for(seconds)
    return len(ros.setpoints) - before


def test_configure_activate_deactivate_cleanup_shutdown(ros):
    from lifecycle_msgs.msg import Transition

    start_lifecycle(ros)
    assert state(ros) == 'unconfigured'
    assert count_for(ros, 0.3) == 0

    assert change(ros, Transition.TRANSITION_CONFIGURE)
    assert state(ros) == 'inactive'
    ros.spin_until(lambda: ros.goal_pub.get_subscription_count() > 0, what='goal subscriber')
    assert count_for(ros, 0.3) == 0  # configured, not streaming
    refused = ros.next_status(ros.send(joint_goal(JOINTS, [[0.5, 0.5, 0.5]])))
    assert refused['state'] == 'rejected'
    assert refused['reason'] == 'the node is not active: goals are taken in the active state only'

    assert change(ros, Transition.TRANSITION_ACTIVATE)
    assert state(ros) == 'active'
    ros.spin_until(lambda: len(ros.setpoints) > 20, what='the stream')
    start = len(ros.setpoints)
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[3.0, -3.0, 4.0]])), timeout=15)
    assert goal['state'] == 'accepted', goal
    ros.wait_state(goal['goal_id'], 'executing')
    ros.spin_for(0.3)
    moving = np.abs(ros.setpoints[-1].points[0].velocities).max()
    assert moving > 0.3

    assert change(ros, Transition.TRANSITION_DEACTIVATE)
    ended = ros.node.get_clock().now().nanoseconds * 1e-9
    assert state(ros) == 'inactive'
    ros.wait_state(goal['goal_id'], 'stopped')
    ros.spin_for(0.5)
    # The stream ended before deactivate answered: nothing is stamped after it.
    last = ros.setpoints[-1].header.stamp
    assert last.sec + last.nanosec * 1e-9 <= ended
    points = [m.points[0] for m in ros.setpoints[start:]]
    positions = np.array([p.positions for p in points])
    velocities = np.array([p.velocities for p in points])
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                       for m in ros.setpoints[start:]])
    assert_allclose(velocities[-1], 0.0, atol=1e-9)      # at rest when the stream ended
    assert (np.abs(positions[-1]) < [3.0, 3.0, 4.0]).all()  # short of the goal
    periods = np.maximum(np.round(np.diff(stamps) / PERIOD), 1.0)[:, None]
    for values, limit in ((positions, LIMITS['max_velocity']),
                          (velocities, LIMITS['max_acceleration'])):
        assert (np.abs(np.diff(values, axis=0)) <= np.array(limit) * PERIOD * periods * 1.02
                + 1e-9).all()
    held = positions[-1]

    # Active again: the stream resumes where it stopped.
    assert change(ros, Transition.TRANSITION_ACTIVATE)
    ros.spin_until(lambda: len(ros.setpoints) > len(points) + start + 5, what='the stream')
    assert_allclose(ros.setpoints[-1].points[0].positions, held, atol=1e-9)

    assert change(ros, Transition.TRANSITION_DEACTIVATE)
    assert change(ros, Transition.TRANSITION_CLEANUP)
    assert state(ros) == 'unconfigured'
    name = ros.namespace + '/traj_node/setpoint'
    ros.spin_until(lambda: ros.client.count_publishers(name) == 0, what='the publisher gone')
    assert ros.client.count_subscribers(ros.namespace + '/traj_node/joint_goal') == 0

    assert change(ros, Transition.TRANSITION_CONFIGURE)  # configurable again
    assert change(ros, Transition.TRANSITION_INACTIVE_SHUTDOWN)
    assert state(ros) == 'finalized'


def test_bad_parameters_fail_configure_and_leave_it_unconfigured(ros):
    from lifecycle_msgs.msg import Transition
    from rclpy.parameter import Parameter

    node = start_lifecycle(ros, max_jerk=None)
    assert not change(ros, Transition.TRANSITION_CONFIGURE)
    assert state(ros) == 'unconfigured'
    assert ros.client.count_publishers(ros.namespace + '/traj_node/setpoint') == 0
    # Parameters are free to set while unconfigured; configure checks them.
    assert node.set_parameters([Parameter('max_jerk', value=[30.0])])[0].successful
    assert change(ros, Transition.TRANSITION_CONFIGURE)
    assert change(ros, Transition.TRANSITION_ACTIVATE)
    ros.spin_until(lambda: ros.goal_pub.get_subscription_count() > 0 and ros.setpoints,
                   what='goal subscriber and stream')
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[0.2, 0.2, 0.2]])))
    assert goal['state'] == 'accepted', goal
    ros.wait_state(goal['goal_id'], 'succeeded', timeout=5)
    ros.wait_final([0.2, 0.2, 0.2])


def test_configure_reads_the_values_set_while_unconfigured(ros):
    """
    Check that configure builds on the parameters as they are, not on values set earlier.

    velocity_scaling set while configured, then again after cleanup (when no set callback
    runs), then configure: the limits are scaled by the later value. So for a second round.
    """
    from lifecycle_msgs.msg import Transition
    from traj_node.ros import parameters

    node = start_lifecycle(ros)
    velocity = np.array(LIMITS['max_velocity'])
    assert change(ros, Transition.TRANSITION_CONFIGURE)
    for configured, unconfigured in ((0.5, 0.3), (0.8, 0.6)):
        assert ros.set_parameters(velocity_scaling=configured)[0].successful
        assert_allclose(node.config.limits.max_velocity, velocity * configured)
        assert change(ros, Transition.TRANSITION_CLEANUP)
        assert ros.set_parameters(velocity_scaling=unconfigured)[0].successful
        assert change(ros, Transition.TRANSITION_CONFIGURE)
        assert_allclose(node.config.limits.max_velocity, velocity * unconfigured)
        assert parameters.values(node)['velocity_scaling'] == unconfigured


def test_read_only_parameters_are_refused_while_unconfigured_and_the_docs_list_them(ros):
    from pathlib import Path

    from lifecycle_msgs.msg import Transition
    from traj_node.ros import schema

    node = start_lifecycle(ros, max_jerk=None)
    assert not change(ros, Transition.TRANSITION_CONFIGURE)
    assert state(ros) == 'unconfigured'
    control_rate, joint_names = ros.set_parameters(control_rate=50.0, joint_names=['a'])
    assert not control_rate.successful and 'read-only' in control_rate.reason
    assert not joint_names.successful and 'read-only' in joint_names.reason
    assert node.get_parameter('control_rate').value == 200.0
    # docs/ros2_control.md's unconfigured row names every one of them.
    docs = Path(__file__).resolve().parents[2] / 'docs' / 'ros2_control.md'
    row = next(line for line in docs.read_text().splitlines()
               if line.startswith('| (unconfigured) |'))
    read_only = [spec.name for spec in schema.SCHEMA if spec.read_only]
    assert [name for name in read_only if f'`{name}`' not in row] == []
    assert 'restarting the node' in row


def test_configure_reads_a_description_latched_before_it(ros):
    from lifecycle_msgs.msg import Transition
    from std_msgs.msg import String
    from traj_node.ros.qos import ROBOT_DESCRIPTION_QOS

    urdf = ''.join(
        f'<joint name="{j}" type="revolute"><parent link="l{k}"/><child link="l{k + 1}"/>'
        f'<axis xyz="0 0 1"/><limit lower="-0.5" upper="0.5" velocity="0.8" effort="1"/>'
        '</joint>' for k, j in enumerate(JOINTS))
    urdf = '<robot name="r">' + ''.join(f'<link name="l{k}"/>' for k in range(4)) + urdf + \
        '</robot>'
    publisher = ros.client.create_publisher(String, 'robot_description', ROBOT_DESCRIPTION_QOS)
    publisher.publish(String(data=urdf))
    start_lifecycle(ros, max_velocity=None)  # velocity from the URDF
    ros.spin_for(0.5)  # the latched description arrives
    assert change(ros, Transition.TRANSITION_CONFIGURE)
    assert change(ros, Transition.TRANSITION_ACTIVATE)
    ros.spin_until(lambda: ros.goal_pub.get_subscription_count() > 0 and ros.setpoints,
                   what='goal subscriber and stream')
    beyond = ros.next_status(ros.send(joint_goal(JOINTS, [[0.6, 0.0, 0.0]])))
    assert beyond['state'] == 'rejected' and 'j1' in beyond['reason'], beyond
    start = len(ros.setpoints)
    within = ros.next_status(ros.send(joint_goal(JOINTS, [[0.45, -0.45, 0.45]])))
    assert within['state'] == 'accepted', within
    ros.wait_state(within['goal_id'], 'succeeded', timeout=5)
    peak = np.abs([m.points[0].velocities for m in ros.setpoints[start:]]).max()
    assert 0.5 < peak <= 0.8 * (1 + 1e-6)


def test_traj_node_with_lifecycle_true_is_the_managed_node(ros):
    """
    Check that ``traj_node`` with ``lifecycle:=true`` is the managed node.

    ``traj_node --ros-args -p lifecycle:=true`` starts unconfigured (its lifecycle
    services answer, nothing streams), then configures and activates like
    traj_node_lifecycle; with ``simulate:=true`` its simulated robot starts at configure.
    """
    import subprocess

    from lifecycle_msgs.msg import Transition
    from test_node_exit import console_script

    script = console_script()
    if script is None:
        import pytest

        pytest.skip('the traj_node console script is not installed')
    command = [script, '--ros-args', '-r', f'__ns:={ros.namespace}',
               '-p', 'joint_names:=[j1, j2, j3]', '-p', 'initial_positions:=[0.0, 0.0, 0.0]',
               '-p', 'max_velocity:=[1.0]', '-p', 'max_acceleration:=[4.0]',
               '-p', 'max_jerk:=[40.0]', '-p', 'setpoint_type:=joint_trajectory',
               '-p', 'lifecycle:=true', '-p', 'simulate:=true']
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    joint_states = f'{ros.namespace}/joint_states'
    try:
        record(ros)
        assert state(ros) == 'unconfigured'
        assert count_for(ros, 0.3) == 0
        assert ros.client.count_publishers(joint_states) == 0  # no robot before configure
        assert change(ros, Transition.TRANSITION_CONFIGURE)
        ros.spin_until(lambda: ros.client.count_publishers(joint_states) == 1,
                       what='the simulated robot')
        assert change(ros, Transition.TRANSITION_ACTIVATE)
        assert state(ros) == 'active'
        ros.spin_until(lambda: len(ros.setpoints) > 10, what='the stream once active')
    finally:
        process.terminate()
        process.wait(10)
    assert process.returncode == 0


def test_action_goals_are_refused_with_the_reason_while_the_node_is_not_active(ros):
    """
    Check that the action servers refuse goals while the node is not active.

    Configured but not yet active, and deactivated again, FollowJointTrajectory and
    ExecuteCartesian goals are REJECTED with the reason on ~/status, as topic goals are;
    active, they are taken.
    """
    import pytest

    pytest.importorskip('control_msgs.action')
    pytest.importorskip('traj_node_interfaces.action')
    from action_msgs.msg import GoalStatus
    from lifecycle_msgs.msg import Transition
    from rclpy.action import ActionClient
    from test_cartesian_action import ExecuteCartesian, goal, PLANAR, segment, tip
    from test_follow_trajectory import FollowJointTrajectory, trajectory_goal

    start_lifecycle(ros, **PLANAR)
    assert change(ros, Transition.TRANSITION_CONFIGURE)
    joint = ActionClient(ros.client, FollowJointTrajectory, 'traj_node/follow_joint_trajectory')
    cartesian = ActionClient(ros.client, ExecuteCartesian, 'traj_node/execute_cartesian')
    ros.spin_until(lambda: joint.server_is_ready() and cartesian.server_is_ready(),
                   what='the action servers')
    names = PLANAR['joint_names']
    x, y, _ = tip(0.4, 1.1)

    def send(client, msg):
        before = len(ros.statuses)
        future = client.send_goal_async(msg)
        ros.spin_until(future.done, what='the goal response')
        return future.result(), before

    def refused_while_inactive():
        for client, msg, action in (
                (joint, trajectory_goal([[0.4, 1.1]], names=names), 'FollowJointTrajectory'),
                (cartesian, goal([segment(0, x, y)]), 'ExecuteCartesian')):
            handle, before = send(client, msg)
            assert not handle.accepted
            refused = ros.next_status(before)
            assert (refused['state'], refused['reason']) == (
                'rejected', f'{action} goal: the node is not active: goals are taken in the '
                'active state only')

    refused_while_inactive()
    assert change(ros, Transition.TRANSITION_ACTIVATE)
    handle, _ = send(joint, trajectory_goal([[0.4, 1.1]], names=names))
    assert handle.accepted
    result = handle.get_result_async()
    ros.spin_until(result.done, what='the result')
    assert result.result().status == GoalStatus.STATUS_SUCCEEDED
    assert change(ros, Transition.TRANSITION_DEACTIVATE)
    refused_while_inactive()
    # Cleanup takes both action servers and ~/plan_cartesian down; configure builds them
    # once again.
    plan_cartesian = ros.namespace + '/traj_node/plan_cartesian'

    def services():
        return {name for name, _ in ros.client.get_service_names_and_types()}

    assert change(ros, Transition.TRANSITION_CLEANUP)
    ros.spin_until(lambda: not (joint.server_is_ready() or cartesian.server_is_ready()
                                or plan_cartesian in services()), what='the servers gone')
    assert change(ros, Transition.TRANSITION_CONFIGURE)
    ros.spin_until(lambda: joint.server_is_ready() and cartesian.server_is_ready()
                   and plan_cartesian in services(), what='the servers back')
    refused_while_inactive()


def test_servo_targets_are_refused_while_inactive_and_a_deactivate_ends_at_rest(ros):
    """
    Check servo targets against the lifecycle.

    A target sent while the node is configured but inactive is refused with the reason and
    never taken, also not at activate. A client streaming targets through a deactivate gets
    them refused from then on: the stop brakes to rest and the stream ends at a standstill.
    """
    import threading

    from lifecycle_msgs.msg import Transition
    from trajectory_msgs.msg import JointTrajectory

    start_lifecycle(ros)
    assert change(ros, Transition.TRANSITION_CONFIGURE)
    servo = ros.client.create_publisher(JointTrajectory, 'traj_node/servo_goal', 10)
    ros.spin_until(lambda: servo.get_subscription_count() > 0, what='servo subscriber')
    servo.publish(joint_goal(JOINTS, [[0.8, -0.8, 0.8]]))

    def refused():
        return [s for s in ros.statuses if s['goal_id'] == 'servo' and s['state'] == 'refused']

    ros.spin_until(refused, what='the refusal')
    assert refused()[0]['reason'] == ('servo target refused: the node is not active: goals are '
                                      'taken in the active state only')
    assert change(ros, Transition.TRANSITION_ACTIVATE)
    ros.spin_until(lambda: len(ros.setpoints) > 40, what='the stream')
    assert_allclose(ros.setpoints[-1].points[0].positions, [0.0, 0.0, 0.0], atol=1e-12)

    done = threading.Event()

    def client():  # a servo client at 200 Hz, through the deactivate
        while not done.is_set():
            servo.publish(joint_goal(JOINTS, [[2.0, -2.0, 2.0]]))
            done.wait(PERIOD)

    thread = threading.Thread(target=client, daemon=True)
    thread.start()
    try:
        ros.spin_until(lambda: np.abs(ros.setpoints[-1].points[0].velocities).max() > 0.5,
                       what='servoing')
        assert change(ros, Transition.TRANSITION_DEACTIVATE)
        ros.spin_for(0.3)
    finally:
        done.set()
        thread.join(2.0)
    last = ros.setpoints[-1].points[0]
    assert_allclose(last.velocities, 0.0, atol=1e-9)  # the stream ended at rest
    assert (np.abs(last.positions) < 2.0).all()        # braked short of the target
