"""
``traj-send FILE.yaml [--topic T] [--namespace NS]``: send one msg_examples goal.

The YAML holds the message fields exactly as ``ros2 topic pub``, ``ros2 action send_goal`` or
``ros2 service call`` take them on a real install (time_from_start as ``{sec, nanosec}``).
What it is follows from the fields:

- ``points`` -> trajectory_msgs/JointTrajectory published on ``traj_node/joint_goal``;
- ``poses`` -> geometry_msgs/PoseArray published on ``traj_node/cartesian_goal``;
- ``trajectory`` -> a control_msgs/action/FollowJointTrajectory goal to
  ``traj_node/follow_joint_trajectory``: prints the feedback count and the result;
- ``segments`` -> a traj_node_interfaces/action/ExecuteCartesian goal to
  ``traj_node/execute_cartesian`` (with a ``start`` field: a PlanCartesian request to
  ``traj_node/plan_cartesian``);
- ``goal`` -> a traj_node_interfaces/srv/PlanTrajectory request to ``traj_node/plan``.

There is no ros2 CLI in a plain venv; this is its ``topic pub --once``, ``action send_goal
--feedback`` and ``service call``.
"""

import argparse
import importlib
import sys
import time

from geometry_msgs.msg import PoseArray
from trajectory_msgs.msg import JointTrajectory
import yaml

KINDS = {'points': (JointTrajectory, 'joint_goal'), 'poses': (PoseArray, 'cartesian_goal')}


def _message_class(slot_type):
    """Return the Python class of a rosidl NamespacedType (e.g. trajectory_msgs/msg/...Point)."""
    module = importlib.import_module('.'.join(slot_type.namespaces))
    return getattr(module, slot_type.name)


def fill_message(msg, values, path=''):
    """
    Set ``msg``'s fields from a mapping, recursively.

    This is rosidl_runtime_py.set_message_fields' job, which is not installed here. Unknown
    fields raise ValueError naming the path.
    """
    if not isinstance(values, dict):
        raise ValueError(f"{path or 'message'} must be a mapping, got {values!r}")
    fields = msg.get_fields_and_field_types()
    slot_types = dict(zip(fields, type(msg).SLOT_TYPES))
    for name, value in values.items():
        where = f'{path}.{name}' if path else name
        if name not in fields:
            raise ValueError(f'{where} is not a field of {type(msg).__name__} '
                             f"(known: {', '.join(fields)})")
        slot = slot_types[name]
        current = getattr(msg, name)
        if hasattr(current, 'get_fields_and_field_types'):  # a nested message
            fill_message(current, value, where)
        elif hasattr(slot, 'value_type') and hasattr(slot.value_type, 'namespaces'):
            cls = _message_class(slot.value_type)  # a sequence of messages
            items = []
            for i, item in enumerate(value or []):
                element = cls()
                fill_message(element, item, f'{where}[{i}]')
                items.append(element)
            setattr(msg, name, items)
        else:
            if isinstance(value, list) and fields[name].startswith(('sequence<double', 'double[')):
                value = [float(v) for v in value]
            elif fields[name] in ('double', 'float'):
                value = float(value)
            setattr(msg, name, value)
    return msg


def message_from_yaml(data):
    """``(message, default topic suffix)`` from a parsed msg_examples YAML mapping."""
    if not isinstance(data, dict):
        raise ValueError(f'the goal file must hold a mapping of message fields, got {data!r}')
    for key, (cls, suffix) in KINDS.items():
        if key in data:
            return fill_message(cls(), data), suffix
    raise ValueError("cannot tell the message type: expected a 'points' (JointTrajectory) or "
                     "'poses' (PoseArray) field")


def interface_from_yaml(data):
    """
    Return the interface of a goal file that is an action goal or a service request.

    Returns ``(kind, interface type, name suffix)`` (kind "action" | "service"), or None for a
    topic message.
    """
    if not isinstance(data, dict):
        return None
    if 'trajectory' in data:
        from control_msgs.action import FollowJointTrajectory

        return 'action', FollowJointTrajectory, 'follow_joint_trajectory'
    if 'segments' in data:
        if 'start' in data:
            from traj_node_interfaces.srv import PlanCartesian

            return 'service', PlanCartesian, 'plan_cartesian'
        from traj_node_interfaces.action import ExecuteCartesian

        return 'action', ExecuteCartesian, 'execute_cartesian'
    if 'goal' in data:
        from traj_node_interfaces.srv import PlanTrajectory

        return 'service', PlanTrajectory, 'plan'
    return None


def send_goal(goal, action_type, name, *, context=None, timeout=5.0, result_timeout=300.0):
    """
    Send an action goal and wait for its result.

    Returns ``(accepted, feedback count, result or None)``.
    """
    import rclpy
    from rclpy.action import ActionClient
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node('traj_send', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    feedback = []
    try:
        client = ActionClient(node, action_type, name)
        if not client.wait_for_server(timeout_sec=timeout):
            return False, 0, None
        future = client.send_goal_async(goal, feedback_callback=feedback.append)
        executor.spin_until_future_complete(future, timeout_sec=timeout)
        handle = future.result()
        if handle is None or not handle.accepted:
            return False, 0, None
        result = handle.get_result_async()
        executor.spin_until_future_complete(result, timeout_sec=result_timeout)
        return True, len(feedback), None if result.result() is None else result.result().result
    finally:
        executor.shutdown()
        node.destroy_node()


def call_service(request, service_type, name, *, context=None, timeout=5.0,
                 response_timeout=300.0):
    """Call a service once: its response, or None when no server answered."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node('traj_send', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = node.create_client(service_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=response_timeout)
        return future.result()
    finally:
        executor.shutdown()
        node.destroy_node()


def _send_interface(data, kind, interface, suffix, options, namespace):
    """traj-send for an action goal or a service request; returns the exit status."""
    import rclpy

    name = options.topic or f'{namespace}/traj_node/{suffix}'
    message = fill_message(interface.Goal() if kind == 'action' else interface.Request(), data)
    rclpy.init()
    try:
        if kind == 'action':
            accepted, feedback, result = send_goal(message, interface, name,
                                                   timeout=options.timeout)
            if not accepted:
                print(f'traj-send: {name}: goal not accepted (rejected, or no server; the '
                      'reason is on traj_node/status)')
                return 1
            print(f'traj-send: {name}: {feedback} feedback message(s); result error_code '
                  f'{result.error_code}: {result.error_string}')
            return 0 if result.error_code == 0 else 1
        response = call_service(message, interface, name, timeout=options.timeout)
        if response is None:
            print(f'traj-send: {name}: no service answered')
            return 1
        points = len(response.trajectory.points)
        print(f'traj-send: {name}: success {response.success}: {response.message} '
              f'({points} point(s), {response.duration:.6g} s)')
        return 0 if response.success else 1
    finally:
        rclpy.try_shutdown()


def send(msg, topic, *, context=None, timeout=5.0):
    """
    Publish ``msg`` once on ``topic`` after a subscriber is matched (or ``timeout``).

    Returns True when a subscriber was there to receive it.
    """
    import rclpy

    node = rclpy.create_node('traj_send', context=context)
    try:
        publisher = node.create_publisher(type(msg), topic, 10)
        deadline = time.monotonic() + timeout
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        matched = publisher.get_subscription_count() > 0
        publisher.publish(msg)
        publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=timeout))
        return matched
    finally:
        node.destroy_node()


def main(args=None):
    parser = argparse.ArgumentParser(prog='traj-send', description=__doc__.strip().splitlines()[0])
    parser.add_argument('file', help='a msg_examples/*.yaml goal')
    parser.add_argument('--topic', help='topic, action or service name (default by the '
                        "file's fields: traj_node/joint_goal, cartesian_goal, "
                        'follow_joint_trajectory, execute_cartesian, plan, plan_cartesian)')
    parser.add_argument('--namespace', default='', help='namespace of the traj_node node')
    parser.add_argument('--timeout', type=float, default=5.0, help='wait for a subscriber, s')
    options = parser.parse_args(args)
    namespace = '/' + options.namespace.strip('/') if options.namespace.strip('/') else ''
    try:
        with open(options.file) as stream:
            data = yaml.safe_load(stream)
        interface = interface_from_yaml(data)
        if interface is not None:
            fill_message(interface[1].Goal() if interface[0] == 'action'
                         else interface[1].Request(), data)  # a bad file fails here
        else:
            msg, suffix = message_from_yaml(data)
        # Serialise once now: field values of the wrong type (a number as a joint name, a
        # float in Duration.sec) only fail here, and must fail as a bad file, not a traceback.
        from rclpy.serialization import serialize_message

        try:
            if interface is None:
                serialize_message(msg)
        except (TypeError, AssertionError, SystemError, OverflowError) as error:
            raise TypeError(f'a field has a value of the wrong type ({error})') from None
    except (OSError, ValueError, TypeError, AssertionError, SystemError, OverflowError,
            yaml.YAMLError) as error:
        text = str(error).splitlines()[0] if str(error) else type(error).__name__
        print(f'traj-send: {options.file}: {text}', file=sys.stderr)
        return 2
    if interface is not None:
        return _send_interface(data, *interface, options, namespace)
    topic = options.topic or f'{namespace}/traj_node/{suffix}'
    import rclpy

    rclpy.init()
    try:
        matched = send(msg, topic, timeout=options.timeout)
    finally:
        rclpy.try_shutdown()
    print(f'traj-send: published {type(msg).__name__} on {topic}'
          + ('' if matched else ' (no subscriber matched)'))
    return 0 if matched else 1


if __name__ == '__main__':
    sys.exit(main())
