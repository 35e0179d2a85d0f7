"""
QoS: the defaults, a late subscriber and qos_overrides.

The documented defaults as the graph sees them, a late subscriber getting the latest plan and
status, and qos_overrides changing an endpoint.
"""

from conftest import joint_goal, JOINTS
from numpy.testing import assert_allclose
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy


def endpoint_qos(ros, topic, publishers=True):
    name = ros.namespace + '/' + topic
    get = (ros.client.get_publishers_info_by_topic if publishers
           else ros.client.get_subscriptions_info_by_topic)
    ros.spin_until(lambda: len(get(name)) > 0, what=f'an endpoint on {name}')
    return get(name)[0].qos_profile


def test_defaults_setpoint_volatile_plan_and_status_transient_local(ros):
    node = ros.start_node()
    setpoint = endpoint_qos(ros, 'traj_node/setpoint')
    assert setpoint.reliability == ReliabilityPolicy.RELIABLE
    assert setpoint.durability == DurabilityPolicy.VOLATILE
    for topic in ('traj_node/joint_trajectory', 'traj_node/status'):
        profile = endpoint_qos(ros, topic)
        assert profile.reliability == ReliabilityPolicy.RELIABLE, topic
        assert profile.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic
    states = endpoint_qos(ros, 'joint_states', publishers=False)
    assert states.reliability == ReliabilityPolicy.BEST_EFFORT
    # The depths, as rclpy's QoS override parameters read them back.
    depth = f'qos_overrides.{ros.namespace}/traj_node/setpoint.publisher.depth'
    assert node.get_parameter(depth).value == 5
    assert node.get_parameter(
        f'qos_overrides.{ros.namespace}/traj_node/status.publisher.depth').value == 1000


def test_a_late_transient_local_subscriber_gets_the_latest_plan_and_status(ros):
    from diagnostic_msgs.msg import DiagnosticStatus
    from traj_node.ros.conversions import status_values
    from trajectory_msgs.msg import JointTrajectory

    ros.start_node()
    accepted = ros.next_status(ros.send(joint_goal(JOINTS, [[0.2, 0.1, 0.0]])))
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=4)
    late = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
    plans, statuses = [], []
    ros.client.create_subscription(JointTrajectory, 'traj_node/joint_trajectory',
                                   plans.append, late)
    ros.client.create_subscription(DiagnosticStatus, 'traj_node/status',
                                   lambda msg: statuses.append(status_values(msg)), late)
    ros.spin_until(lambda: plans and statuses and statuses[-1]['state'] == 'succeeded',
                   what='the plan and statuses published before subscribing')
    assert len(plans) == 1
    assert_allclose(plans[0].points[-1].positions, [0.2, 0.1, 0.0], atol=1e-9)
    assert [s['state'] for s in statuses if s['goal_id'] == accepted['goal_id']] == [
        'accepted', 'executing', 'succeeded']


def test_qos_overrides_change_an_endpoint(ros):
    prefix = f'qos_overrides.{ros.namespace}/traj_node/setpoint.publisher.'
    node = ros.start_node(**{prefix + 'durability': 'transient_local', prefix + 'depth': 1,
                             f'qos_overrides.{ros.namespace}/joint_states.subscription.'
                             'reliability': 'reliable'})
    assert endpoint_qos(ros, 'traj_node/setpoint').durability == \
        DurabilityPolicy.TRANSIENT_LOCAL
    assert node.get_parameter(prefix + 'depth').value == 1
    assert endpoint_qos(ros, 'joint_states', publishers=False).reliability == \
        ReliabilityPolicy.RELIABLE
    ros.spin_until(lambda: len(ros.setpoints) > 10, what='setpoints')


def test_one_nodes_override_leaves_the_defaults_of_the_next_node_in_the_process(ros):
    # rclpy applies an override by setting it on the profile it was given: each endpoint
    # must get a profile of its own, or the next node would inherit the override.
    from conftest import LIMITS
    from rclpy.parameter import Parameter
    from traj_node.ros.node import TrajNode

    depth = 'qos_overrides.{}/traj_node/setpoint.publisher.depth'
    ros.start_node(**{depth.format(ros.namespace): 1000})
    other = ros.namespace + '_other'
    values = {'joint_names': JOINTS, 'initial_positions': [0.0, 0.0, 0.0], **LIMITS}
    second = ros.add(TrajNode(context=ros.context, namespace=other, parameter_overrides=[
        Parameter(k, value=v) for k, v in values.items()]))
    assert ros.node.get_parameter(depth.format(ros.namespace)).value == 1000
    assert second.get_parameter(depth.format(other)).value == 5
