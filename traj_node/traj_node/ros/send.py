"""
``traj-send FILE.yaml [--topic T] [--namespace NS]``: send one msg_examples goal.

``--timeout S`` bounds the wait for a subscriber, action server or service, ``--result-timeout
S`` the wait for an action's result or a service's response (an accepted goal without a result
by then: ``no result within S s``, exit status 1).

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
import math
import sys
import time

from geometry_msgs.msg import PoseArray
from rosidl_parser import definition
from trajectory_msgs.msg import JointTrajectory
import yaml

from ..tools.cli import yaml_error_text, yaml_loader

KINDS = {'points': (JointTrajectory, 'joint_goal'), 'poses': (PoseArray, 'cartesian_goal')}
# How long an action goal's result (or a service's response) is waited for by default, s.
RESULT_TIMEOUT_S = 300.0


def _message_class(slot_type):
    """Return the Python class of a rosidl NamespacedType (e.g. trajectory_msgs/msg/...Point)."""
    module = importlib.import_module('.'.join(slot_type.namespaces))
    return getattr(module, slot_type.name)


# The integer field types of rosidl and their ranges (the IDL names of the .msg types).
_INTEGER_BITS = {'int8': 8, 'int16': 16, 'int32': 32, 'int64': 64, 'short': 16, 'long': 32,
                 'long long': 64}
_INTEGER_RANGES = {
    **{name: (-2 ** (bits - 1), 2 ** (bits - 1) - 1) for name, bits in _INTEGER_BITS.items()},
    **{('u' if name.startswith('int') else 'unsigned ') + name: (0, 2 ** bits - 1)
       for name, bits in _INTEGER_BITS.items()},
}
# The largest finite float32 (the generated setters' bound for float fields).
_FLOAT32_MAX = 3.4028234663852886e38


def _wrong_type(where, value, expected):
    return TypeError(f'a field has a value of the wrong type: {where} is {value!r}: must be '
                     f'{expected}')


def _basic_value(value, typename, where):
    """
    Return ``value`` as a field of the rosidl basic type ``typename`` holds it.

    Integers must be ints within the type's range, floats numbers (ints are converted),
    booleans bools. The generated Python setters do not check (their asserts are off unless
    ROS_PYTHON_CHECK_FIELDS is set), and the C conversion behind serialisation wraps integers
    out of range silently, fails with a SystemError, or aborts the process.
    """
    if typename in _INTEGER_RANGES:
        low, high = _INTEGER_RANGES[typename]
        if not isinstance(value, int) or isinstance(value, bool):
            raise _wrong_type(where, value, f'an integer ({typename})')
        if not low <= value <= high:
            raise ValueError(f'a field has a value out of range: {where} is {value}: must be '
                             f'an integer in [{low}, {high}] ({typename})')
        return value
    if typename in ('double', 'float', 'long double'):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise _wrong_type(where, value, f'a number ({typename})')
        value = float(value)
        if typename == 'float' and abs(value) > _FLOAT32_MAX and value not in (
                float('inf'), float('-inf')):
            raise ValueError(f'a field has a value out of range: {where} is {value}: must be '
                             f'at most {_FLOAT32_MAX:.8g} in magnitude (float)')
        return value
    if typename == 'boolean':
        if not isinstance(value, bool):
            raise _wrong_type(where, value, 'true or false (boolean)')
        return value
    return value  # char, wchar, octet: left to the message's own conversion


def _field_value(value, slot, where):
    """Return ``value`` checked against (and converted for) the rosidl type ``slot``."""
    if isinstance(slot, definition.AbstractGenericString):
        if not isinstance(value, str):
            raise _wrong_type(where, value, "a string (quote it, e.g. '1')")
        if slot.has_maximum_size() and len(value) > slot.maximum_size:
            raise ValueError(f'{where} has {len(value)} characters: at most '
                             f'{slot.maximum_size}')
        return value
    if isinstance(slot, definition.AbstractNestedType):  # array or (bounded) sequence
        if not isinstance(value, (list, tuple)):
            raise _wrong_type(where, value, 'a list')
        if isinstance(slot, definition.Array) and len(value) != slot.size:
            raise ValueError(f'{where} has {len(value)} entries: must have {slot.size}')
        if isinstance(slot, definition.BoundedSequence) and len(value) > slot.maximum_size:
            raise ValueError(f'{where} has {len(value)} entries: at most {slot.maximum_size}')
        return [_field_value(item, slot.value_type, f'{where}[{i}]')
                for i, item in enumerate(value)]
    if isinstance(slot, definition.NamespacedType):
        return fill_message(_message_class(slot)(), value, where)
    if isinstance(slot, definition.BasicType):
        return _basic_value(value, slot.typename, where)
    return value


def fill_message(msg, values, path=''):
    """
    Set ``msg``'s fields from a mapping, recursively, checking each value against its type.

    This is rosidl_runtime_py.set_message_fields' job, which is not installed here. The types
    come from the message's type information (``SLOT_TYPES``). Unknown fields and values of
    the wrong type or out of their type's range raise ValueError or TypeError naming the
    field's path and the type expected; a message sequence given as null is empty.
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
        if isinstance(slot, definition.NamespacedType):  # a nested message: filled in place
            fill_message(getattr(msg, name), value, where)
            continue
        if (value is None and isinstance(slot, definition.AbstractNestedType)
                and isinstance(slot.value_type, definition.NamespacedType)):
            value = []
        setattr(msg, name, _field_value(value, slot, where))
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


def send_goal(goal, action_type, name, *, context=None, timeout=5.0,
              result_timeout=RESULT_TIMEOUT_S):
    """
    Send an action goal and wait for its result.

    Returns ``(accepted, feedback count, result or None)``: None when the goal was accepted
    but no result came within ``result_timeout`` s.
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
                 response_timeout=RESULT_TIMEOUT_S):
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
                                                   timeout=options.timeout,
                                                   result_timeout=options.result_timeout)
            if not accepted:
                print(f'traj-send: {name}: goal not accepted (rejected, or no server; the '
                      'reason is on traj_node/status)')
                return 1
            if result is None:
                print(f'traj-send: {name}: goal accepted, {feedback} feedback message(s); no '
                      f'result within {options.result_timeout:g} s')
                return 1
            print(f'traj-send: {name}: {feedback} feedback message(s); result error_code '
                  f'{result.error_code}: {result.error_string}')
            return 0 if result.error_code == 0 else 1
        response = call_service(message, interface, name, timeout=options.timeout,
                                response_timeout=options.result_timeout)
        if response is None:
            print(f'traj-send: {name}: no service answered (none within {options.timeout:g} '
                  f's, or no response within {options.result_timeout:g} s)')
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
    parser.add_argument('--timeout', type=float, default=5.0,
                        help='wait for a subscriber, action server or service, s')
    parser.add_argument('--result-timeout', type=float, default=RESULT_TIMEOUT_S,
                        help="wait for an action goal's result or a service's response, s "
                        '(default %(default)g)')
    options = parser.parse_args(args)
    for option, value in (('--timeout', options.timeout),
                          ('--result-timeout', options.result_timeout)):
        if not (math.isfinite(value) and value >= 0):
            print(f'traj-send: error: {option} is {value:g}: must be a finite number of '
                  'seconds >= 0', file=sys.stderr)
            return 2
    namespace = '/' + options.namespace.strip('/') if options.namespace.strip('/') else ''
    try:
        with open(options.file, encoding='utf-8') as stream:
            data = yaml.load(stream, Loader=yaml_loader())  # 1e-3 is a number too
        interface = interface_from_yaml(data)
        if interface is not None:
            msg = fill_message(interface[1].Goal() if interface[0] == 'action'
                               else interface[1].Request(), data)  # a bad file fails here
        else:
            msg, suffix = message_from_yaml(data)
        # fill_message checks every value against its field's type; serialising once now is
        # the last check that the message converts, so that a value it let through fails as
        # a bad file, not as a traceback later.
        from rclpy.serialization import serialize_message

        try:
            serialize_message(msg)
        except (TypeError, AssertionError, SystemError, OverflowError) as error:
            raise TypeError(f'a field has a value of the wrong type ({error})') from None
    except (OSError, ValueError, TypeError, AssertionError, SystemError, OverflowError,
            yaml.YAMLError) as error:
        if isinstance(error, yaml.YAMLError):  # where and why, as traj-plan says it
            text = 'not valid YAML' + yaml_error_text(error)
        else:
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
