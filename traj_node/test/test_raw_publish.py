"""Publishing a serialized message with the GIL released: what arrives is what was sent."""

import threading

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from traj_node.ros import raw_publish
from traj_node.ros.raw_publish import publish_serialized
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def long_plan(points):
    msg = JointTrajectory()
    msg.joint_names = [f'j{i}' for i in range(6)]
    for k in range(points):
        point = JointTrajectoryPoint()
        point.positions = [0.001 * k + i for i in range(6)]
        point.velocities = [0.5] * 6
        point.accelerations = [-0.25] * 6
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(k * 2_000_000, 10**9)
        msg.points.append(point)
    return msg


def subscribed(ros, publisher_node, topic):
    """Return the list the raw messages on ``topic`` arrive in, once ``topic`` is matched."""
    received = []
    ros.client.create_subscription(JointTrajectory, topic, received.append, RELIABLE, raw=True)
    ros.spin_until(lambda: publisher_node.count_subscribers(topic) > 0, what='discovery')
    return received


def test_rcl_is_found_in_a_process_that_runs_rclpy(ros):
    found = raw_publish._rcl()
    assert found is not None
    assert found[1].allocate is not None and found[1].deallocate is not None


@pytest.mark.parametrize('points', [1, 20_000])
def test_a_serialized_plan_arrives_byte_for_byte(ros, points):
    publisher = ros.client.create_publisher(JointTrajectory, 'plan', RELIABLE)
    received = subscribed(ros, ros.client, 'plan')
    data = serialize_message(long_plan(points))
    publish_serialized(publisher, data)
    ros.spin_until(lambda: received, timeout=10.0, what='the plan')
    assert received == [data]
    msg = deserialize_message(received[0], JointTrajectory)
    assert len(msg.points) == points
    assert list(msg.points[-1].positions) == [0.001 * (points - 1) + i for i in range(6)]


def test_other_threads_run_while_a_long_plan_is_published(ros):
    publisher = ros.client.create_publisher(JointTrajectory, 'long', RELIABLE)
    received = subscribed(ros, ros.client, 'long')
    data = serialize_message(long_plan(150_000))  # 27 MB
    counted, publishing, done = [0], threading.Event(), threading.Event()

    def count():
        publishing.wait()
        while not done.is_set():
            counted[0] += 1

    counter = threading.Thread(target=count)
    counter.start()
    try:
        publishing.set()
        publish_serialized(publisher, data)
        during = counted[0]
    finally:
        done.set()
        counter.join()
    # Through rclpy's publish the counter would wait for the lock the whole call; here it
    # ran during it (the interpreter hands the GIL over at once to a waiting thread when
    # the foreign call releases it).
    assert during > 0
    ros.spin_until(lambda: received, timeout=20.0, what='the long plan')
    assert received[0] == data


def test_a_lifecycle_publisher_keeps_its_gate(ros):
    from rclpy.lifecycle import LifecycleNode

    node = ros.add(LifecycleNode('gated', context=ros.context, namespace=ros.namespace))
    publisher = node.create_lifecycle_publisher(JointTrajectory, 'gated_plan', RELIABLE)
    received = subscribed(ros, node, 'gated_plan')
    dropped, sent = serialize_message(long_plan(2)), serialize_message(long_plan(3))
    publish_serialized(publisher, dropped)   # inactive: the lifecycle publisher drops it
    publisher.on_activate(None)
    publish_serialized(publisher, sent)
    ros.spin_until(lambda: received, what='the message sent while active')
    ros.spin_for(0.1)
    assert received == [sent]  # in order from one writer: the first never went out


def test_a_message_object_is_published_as_rclpy_publishes_it(ros):
    publisher = ros.client.create_publisher(JointTrajectory, 'object', RELIABLE)
    received = subscribed(ros, ros.client, 'object')
    msg = long_plan(4)
    publish_serialized(publisher, msg)
    ros.spin_until(lambda: received, what='the message')
    assert len(received) == 1 and deserialize_message(received[0], JointTrajectory) == msg


def test_a_destroyed_publisher_raises_as_rclpy_does(ros):
    publisher = ros.client.create_publisher(JointTrajectory, 'gone', RELIABLE)
    ros.client.destroy_publisher(publisher)
    with pytest.raises(Exception, match='destruction was requested'):
        publish_serialized(publisher, serialize_message(long_plan(1)))
