"""
The robot_description topic.

A latched URDF replaces the model between goals (limits and Cartesian chain re-read), waits
while a goal moves, and a bad one is refused by name.
"""

import math
from pathlib import Path

PLANAR = (Path(__file__).parent.parent / 'urdf' / 'planar_2r.urdf').read_text()
NAMES = ['alpha', 'beta']


def planar(upper):
    """Return the planar 2R fixture with both joints limited to +-upper rad."""
    return PLANAR.replace('lower="-3.14159" upper="3.14159"', f'lower="{-upper}" upper="{upper}"')


def start(ros, **parameters):
    values = {'joint_names': NAMES, 'initial_positions': [0.3, 1.2], 'max_velocity': [2.0],
              'max_acceleration': [8.0], 'max_jerk': [80.0], 'base_link': 'base_link',
              'tip_link': 'tool'}
    values.update(parameters)
    return ros.start_node(**values)


def publish_description(ros, text):
    from std_msgs.msg import String
    from traj_node.ros.qos import ROBOT_DESCRIPTION_QOS

    publisher = ros.client.create_publisher(String, 'robot_description', ROBOT_DESCRIPTION_QOS)
    publisher.publish(String(data=text))
    return publisher


def description_states(ros):
    return [(s['state'], s['reason']) for s in ros.statuses
            if s['goal_id'] == 'robot_description']


def goal(ros, positions):
    from conftest import joint_goal

    return ros.next_status(ros.send(joint_goal(NAMES, [positions])), timeout=10)


def cartesian(ros, alpha, beta):
    """Send a Cartesian goal to the planar tip pose of (alpha, beta) and return its verdict."""
    from geometry_msgs.msg import Pose, PoseArray

    if not hasattr(ros, 'cartesian_pub'):
        ros.cartesian_pub = ros.client.create_publisher(PoseArray, 'traj_node/cartesian_goal',
                                                        10)
        ros.spin_until(lambda: ros.cartesian_pub.get_subscription_count() > 0,
                       what='cartesian subscriber')
    pose = Pose()
    pose.position.x = 0.5 * math.cos(alpha) + 0.5 * math.cos(alpha + beta)
    pose.position.y = 0.5 * math.sin(alpha) + 0.5 * math.sin(alpha + beta)
    pose.orientation.z, pose.orientation.w = math.sin((alpha + beta) / 2), math.cos(
        (alpha + beta) / 2)
    msg = PoseArray(poses=[pose])
    msg.header.frame_id = 'base_link'
    before = len(ros.statuses)
    ros.cartesian_pub.publish(msg)
    return ros.next_status(before, timeout=10)


def test_a_latched_description_sets_the_limits_and_the_chain(ros):
    start(ros)
    # No model yet: no Cartesian goals, no position limits.
    refused = cartesian(ros, 0.5, 1.0)
    assert refused['state'] == 'rejected'
    assert 'cartesian goals need the parameters robot_description' in refused['reason']
    # Published before anyone listens? Transient local: it arrives all the same.
    publisher = publish_description(ros, planar(2.0))
    ros.spin_until(lambda: any(state == 'applied' for state, _ in description_states(ros)),
                   what='the description applied')
    beyond = goal(ros, [0.3, 2.5])
    assert beyond['state'] == 'rejected', beyond
    assert 'beta' in beyond['reason'] and '2' in beyond['reason'], beyond
    reached = cartesian(ros, 0.5, 1.0)
    assert reached['state'] == 'accepted', reached
    ros.wait_state(reached['goal_id'], 'succeeded', timeout=10)
    ros.client.destroy_publisher(publisher)


def test_a_description_arriving_in_motion_waits_for_rest(ros):
    start(ros, robot_description=planar(3.0))
    first = goal(ros, [-1.2, -1.4])
    assert first['state'] == 'accepted', first
    ros.wait_state(first['goal_id'], 'executing')
    publish_description(ros, planar(1.5))
    ros.spin_until(lambda: description_states(ros), timeout=5, what='the deferral')
    assert description_states(ros)[0][0] == 'deferred'
    ros.wait_state(first['goal_id'], 'succeeded', timeout=10)
    ros.spin_until(lambda: len(description_states(ros)) == 2, timeout=5, what='applied')
    assert description_states(ros)[1][0] == 'applied'
    # Applied after the goal ended; the new model bounds what comes next.
    order = [(s['goal_id'], s['state']) for s in ros.statuses]
    assert order.index((first['goal_id'], 'succeeded')) < order.index(
        ('robot_description', 'applied'))
    back = goal(ros, [1.4, -1.4])
    assert back['state'] == 'accepted', back
    ros.wait_state(back['goal_id'], 'succeeded', timeout=10)
    beyond = goal(ros, [1.6, 0.0])
    assert beyond['state'] == 'rejected' and 'alpha' in beyond['reason'], beyond


def test_a_bad_description_is_refused_and_the_model_stays(ros):
    start(ros, robot_description=planar(1.5))
    publish_description(ros, PLANAR.replace('name="beta"', 'name="gamma"'))
    ros.spin_until(lambda: description_states(ros), timeout=5, what='a verdict')
    state, reason = description_states(ros)[0]
    assert state == 'refused'
    assert "joint_names[1] 'beta' is not a joint of robot_description" in reason
    assert reason.endswith('; the model in use stays')
    beyond = goal(ros, [1.6, 0.0])
    assert beyond['state'] == 'rejected' and 'alpha' in beyond['reason'], beyond


def test_a_description_that_fails_to_apply_is_refused_the_node_stays_up(ros, tmp_path,
                                                                        monkeypatch):
    """
    Check that no description on the topic takes the node down.

    A path to a file that is not UTF-8 is refused naming it; an unexpected error in building
    the configuration (a bug) is refused with its name. The model in use stays either way.
    """
    from traj_node.ros import parameters

    start(ros, robot_description=planar(1.5))
    binary = tmp_path / 'robot.urdf'
    binary.write_bytes(b'<robot name="x">\xff\xfe</robot>')
    publisher = publish_description(ros, str(binary))
    ros.spin_until(lambda: description_states(ros), timeout=5, what='a verdict')
    assert description_states(ros) == [('refused', (
        f"robot_description is '{binary}': the file is not UTF-8 text (byte 16: invalid start "
        'byte); the model in use stays'))]

    def broken(params):
        raise ZeroDivisionError('float division by zero')

    monkeypatch.setattr(parameters, 'make_config', broken)
    from std_msgs.msg import String

    publisher.publish(String(data=planar(1.0)))
    ros.spin_until(lambda: len(description_states(ros)) == 2, timeout=5, what='a verdict')
    assert description_states(ros)[1] == ('refused', 'internal error: ZeroDivisionError: float '
                                          'division by zero; the model in use stays')
    monkeypatch.undo()
    beyond = goal(ros, [1.6, 0.0])
    assert beyond['state'] == 'rejected' and 'alpha' in beyond['reason'], beyond
    within = goal(ros, [1.4, 0.0])
    assert within['state'] == 'accepted', within


def test_a_parameter_change_built_before_a_description_keeps_both(ros):
    """
    A parameter change that read the description in use before a new one was applied.

    Its config, built on the old model, is applied after the new description: the new one is
    then applied again, over the new parameters, and the node ends with both.
    """
    import threading

    from rclpy.parameter import Parameter

    node = start(ros, robot_description=planar(3.0))
    topic = node.robot_description
    overrides = topic.overrides
    read, description_applied = threading.Event(), threading.Event()

    def overrides_then_wait():
        values = overrides()
        if threading.current_thread().name == 'parameters' and not read.is_set():
            read.set()
            description_applied.wait(10.0)  # the description is applied meanwhile
        return values

    topic.overrides = overrides_then_wait
    results = []
    thread = threading.Thread(name='parameters', target=lambda: results.extend(
        node.set_parameters([Parameter('velocity_scaling', value=0.5)])))
    thread.start()
    ros.spin_until(read.is_set, what='the parameter change reading the model')
    publish_description(ros, planar(1.5))
    ros.spin_until(lambda: ('applied' in [state for state, _ in description_states(ros)]),
                   what='the description applied')
    description_applied.set()
    ros.spin_until(lambda: results, what='the parameter change')
    thread.join()
    assert results[0].successful

    def both():
        limits = node.runner.config.limits
        return limits.max_velocity.tolist() == [1.0, 1.0] and limits.max_position.tolist() == [
            1.5, 1.5]

    ros.spin_until(both, what='the new model and the new scaling in the runner')
    assert node.config is node.runner.config
    beyond = goal(ros, [1.6, 0.0])
    assert beyond['state'] == 'rejected' and 'alpha' in beyond['reason'], beyond
