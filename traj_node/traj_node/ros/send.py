"""``traj-send FILE.yaml [--topic T] [--namespace NS]``: publish one msg_examples goal.

The YAML holds the message fields exactly as ``ros2 topic pub <topic> <type> "$(cat FILE)"``
takes them on a real install (time_from_start as ``{sec, nanosec}``). The type follows from
the fields: ``points`` -> trajectory_msgs/JointTrajectory (to ``traj_node/joint_goal``),
``poses`` -> geometry_msgs/PoseArray (to ``traj_node/cartesian_goal``). There is no ros2 CLI in
a plain venv; this is its ``topic pub --once``.
"""

import argparse
import importlib
import sys
import time

import yaml
from geometry_msgs.msg import PoseArray
from trajectory_msgs.msg import JointTrajectory

KINDS = {"points": (JointTrajectory, "joint_goal"), "poses": (PoseArray, "cartesian_goal")}


def _message_class(slot_type):
    """The Python class of a rosidl NamespacedType (e.g. trajectory_msgs/msg/...Point)."""
    module = importlib.import_module(".".join(slot_type.namespaces))
    return getattr(module, slot_type.name)


def fill_message(msg, values, path=""):
    """Set ``msg``'s fields from a mapping, recursively (rosidl_runtime_py.set_message_fields'
    job, which is not installed here). Unknown fields raise ValueError naming the path."""
    if not isinstance(values, dict):
        raise ValueError(f"{path or 'message'} must be a mapping, got {values!r}")
    fields = msg.get_fields_and_field_types()
    slot_types = dict(zip(fields, type(msg).SLOT_TYPES))
    for name, value in values.items():
        where = f"{path}.{name}" if path else name
        if name not in fields:
            raise ValueError(f"{where} is not a field of {type(msg).__name__} "
                             f"(known: {', '.join(fields)})")
        slot = slot_types[name]
        current = getattr(msg, name)
        if hasattr(current, "get_fields_and_field_types"):  # a nested message
            fill_message(current, value, where)
        elif hasattr(slot, "value_type") and hasattr(slot.value_type, "namespaces"):
            cls = _message_class(slot.value_type)  # a sequence of messages
            items = []
            for i, item in enumerate(value or []):
                element = cls()
                fill_message(element, item, f"{where}[{i}]")
                items.append(element)
            setattr(msg, name, items)
        else:
            if isinstance(value, list) and fields[name].startswith(("sequence<double", "double[")):
                value = [float(v) for v in value]
            elif fields[name] in ("double", "float"):
                value = float(value)
            setattr(msg, name, value)
    return msg


def message_from_yaml(data):
    """``(message, default topic suffix)`` from a parsed msg_examples YAML mapping."""
    if not isinstance(data, dict):
        raise ValueError(f"the goal file must hold a mapping of message fields, got {data!r}")
    for key, (cls, suffix) in KINDS.items():
        if key in data:
            return fill_message(cls(), data), suffix
    raise ValueError("cannot tell the message type: expected a 'points' (JointTrajectory) or "
                     "'poses' (PoseArray) field")


def send(msg, topic, *, context=None, timeout=5.0):
    """Publish ``msg`` once on ``topic`` after a subscriber is matched (or ``timeout``).

    Returns True when a subscriber was there to receive it."""
    import rclpy

    node = rclpy.create_node("traj_send", context=context)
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
    parser = argparse.ArgumentParser(prog="traj-send", description=__doc__.splitlines()[0])
    parser.add_argument("file", help="a msg_examples/*.yaml goal")
    parser.add_argument("--topic", help="topic (default traj_node/joint_goal or "
                        "traj_node/cartesian_goal, by message type)")
    parser.add_argument("--namespace", default="", help="namespace of the traj_node node")
    parser.add_argument("--timeout", type=float, default=5.0, help="wait for a subscriber, s")
    options = parser.parse_args(args)
    try:
        with open(options.file) as stream:
            msg, suffix = message_from_yaml(yaml.safe_load(stream))
        # Serialise once now: field values of the wrong type (a number as a joint name, a
        # float in Duration.sec) only fail here, and must fail as a bad file, not a traceback.
        from rclpy.serialization import serialize_message

        try:
            serialize_message(msg)
        except (TypeError, AssertionError, SystemError, OverflowError) as error:
            raise TypeError(f"a field has a value of the wrong type ({error})") from None
    except (OSError, ValueError, TypeError, AssertionError, SystemError, OverflowError,
            yaml.YAMLError) as error:
        text = str(error).splitlines()[0] if str(error) else type(error).__name__
        print(f"traj-send: {options.file}: {text}", file=sys.stderr)
        return 2
    namespace = "/" + options.namespace.strip("/") if options.namespace.strip("/") else ""
    topic = options.topic or f"{namespace}/traj_node/{suffix}"
    import rclpy

    rclpy.init()
    try:
        matched = send(msg, topic, timeout=options.timeout)
    finally:
        rclpy.try_shutdown()
    print(f"traj-send: published {type(msg).__name__} on {topic}"
          + ("" if matched else " (no subscriber matched)"))
    return 0 if matched else 1


if __name__ == "__main__":
    sys.exit(main())
