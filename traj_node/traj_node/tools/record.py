"""
``traj-record``: record the node's topics into a rosbag2 file, and read them back.

The node's setpoints, plans, statuses and joint_states are recorded into a rosbag2 file (mcap,
the Jazzy default), and read back into a :class:`~traj_node.core.Trajectory`.

    traj-record OUT [--namespace /traj_node] [--joint-states-topic joint_states]
        [--duration S] [--setpoint-type joint_state|joint_trajectory|float64_multi_array]
    traj-plan plot OUT [--out OUT.png] [--source setpoints|plan]

``OUT`` is a rosbag2 directory (``metadata.yaml`` and ``OUT_0.mcap``, as ``ros2 bag record -s
mcap`` writes it; ``ros2 bag play OUT`` replays it). The messages are stored as they came over
the wire (serialized CDR, no conversion), each with its arrival time on the recorder's clock.
Written and read with the ``rosbags`` library (pure Python), so reading needs no ROS install.

The topics: ``<ns>/setpoint``, ``<ns>/joint_trajectory`` (subscribed transient_local: the
plan in force when recording starts comes too), ``<ns>/status`` (transient_local) and
``joint_states`` (best effort). The setpoint type is read from the ROS graph unless given.

Read back: :func:`read_bag` gives every message per topic; :func:`setpoint_trajectory` the
stream as a Trajectory (quintic through the streamed p/v/a for ``joint_trajectory``, cubic
through p/v for ``joint_state``, cubic through positions with central-difference velocities
for ``float64_multi_array``), on the setpoints' own stamps (arrival times for
``float64_multi_array``, which has no header); :func:`plan_trajectory` the last plan.
"""

import argparse
from pathlib import Path
import sys
import time

import numpy as np

from ..core import InvalidInputError

PROG = 'traj-record'
SETPOINT_TYPES = {
    'joint_state': 'sensor_msgs/msg/JointState',
    'joint_trajectory': 'trajectory_msgs/msg/JointTrajectory',
    'float64_multi_array': 'std_msgs/msg/Float64MultiArray',
}
PLAN_TYPE = 'trajectory_msgs/msg/JointTrajectory'
STATUS_TYPE = 'diagnostic_msgs/msg/DiagnosticStatus'
JOINT_STATES_TYPE = 'sensor_msgs/msg/JointState'
# rosbag2 metadata version written (read by Jazzy's rosbag2 and later).
BAG_VERSION = 8


def _typestore():
    from rosbags.typesys import get_typestore, Stores

    return get_typestore(Stores.ROS2_JAZZY)


def topics(namespace='/traj_node', joint_states_topic='joint_states'):
    """``{kind: topic}`` recorded for a node in ``namespace``."""
    namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
    states = joint_states_topic if joint_states_topic.startswith('/') else '/' + \
        joint_states_topic
    return {'setpoints': f'{namespace}/setpoint', 'plans': f'{namespace}/joint_trajectory',
            'statuses': f'{namespace}/status', 'joint_states': states}


class BagWriter:
    """A rosbag2 (mcap) writer of raw CDR messages; thread-safe; :meth:`close` finishes it."""

    def __init__(self, path):
        import threading

        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        if self.path.exists():
            raise InvalidInputError(f'{self.path} exists: a bag is never written over')
        self._typestore = _typestore()
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self._lock = threading.Lock()
        self.counts = {}

    def add(self, topic, msgtype):
        with self._lock:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self._typestore)
            self.counts[topic] = 0

    def write(self, topic, timestamp_ns, data):
        with self._lock:
            if self._writer is None:
                return
            self._writer.write(self._connections[topic], int(timestamp_ns), bytes(data))
            self.counts[topic] += 1

    def close(self):
        with self._lock:
            if self._writer is not None:
                self._writer.close()
                self._writer = None


def make_recorder(path, namespace='/traj_node', joint_states_topic='joint_states',
                  setpoint_type=None, context=None, wait_s=5.0):
    """
    Make a node recording the topics of :func:`topics` into a new bag at ``path``.

    Returns ``(node, writer)``; spin the node, then ``writer.close()`` and destroy the node.
    ``setpoint_type`` None: read from the graph (waiting up to ``wait_s`` for the publisher).
    """
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    node = rclpy.create_node('traj_record', context=context)
    names = topics(namespace, joint_states_topic)
    if setpoint_type is None:
        deadline = time.monotonic() + wait_s
        found = None
        while found is None and time.monotonic() < deadline:
            found = next((types[0] for name, types in node.get_topic_names_and_types()
                          if name == names['setpoints'] and types), None)
            if found is None:
                time.sleep(0.05)
        if found is None:
            node.destroy_node()
            raise InvalidInputError(f"no publisher of {names['setpoints']} within {wait_s:g} s: "
                                    'is the node running (or give --setpoint-type)?')
        msgtype = found
    else:
        if setpoint_type not in SETPOINT_TYPES:
            node.destroy_node()
            raise InvalidInputError(f"setpoint type is '{setpoint_type}': must be one of "
                                    f"{', '.join(SETPOINT_TYPES)}")
        msgtype = SETPOINT_TYPES[setpoint_type]
    latched = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    qos = {'setpoints': QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
           'plans': latched, 'statuses': latched,
           'joint_states': QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)}
    types = {'setpoints': msgtype, 'plans': PLAN_TYPE, 'statuses': STATUS_TYPE,
             'joint_states': JOINT_STATES_TYPE}
    writer = BagWriter(path)
    for kind, topic in names.items():
        writer.add(topic, types[kind])

        def on_message(data, topic=topic):
            writer.write(topic, node.get_clock().now().nanoseconds, data)

        node.create_subscription(_message_class(types[kind]), topic, on_message, qos[kind],
                                 raw=True)
    return node, writer


def _message_class(msgtype):
    """Return the rclpy message class of ``package/msg/Name``."""
    import importlib

    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


# -- reading ---------------------------------------------------------------------------------
def read_bag(path):
    """
    Read the messages of a rosbag2 directory (or .mcap file), per topic, in order.

    Returns ``{topic: [(timestamp_ns, message), ...]}``; messages as rosbags dataclasses (the
    fields of the ROS message).
    """
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.exists():
        raise InvalidInputError(f"bag '{path}' does not exist")
    result = {}
    try:
        with AnyReader([path], default_typestore=_typestore()) as reader:
            for connection, timestamp, raw in reader.messages():
                result.setdefault(connection.topic, []).append(
                    (timestamp, _deserialize(reader, raw, connection.msgtype)))
            types = {c.topic: c.msgtype for c in reader.connections}
    except Exception as error:  # rosbags raises its own errors for unreadable files
        raise InvalidInputError(f"bag '{path}' cannot be read: {error}") from None
    for topic in types:
        result.setdefault(topic, [])
    return result


def _deserialize(reader, raw, msgtype):
    """
    Deserialize ``raw`` with rosbags, or with rclpy where rosbags refuses it.

    rclpy may end a message with alignment padding that rosbags' size check does not expect.
    """
    try:
        return reader.deserialize(raw, msgtype)
    except Exception:
        from rclpy.serialization import deserialize_message

        return deserialize_message(bytes(raw), _message_class(msgtype))


def _stamp(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _find(bag, suffix):
    found = [topic for topic in bag if topic.endswith(suffix)]
    if not found:
        raise InvalidInputError(f"the bag has no topic ending in '{suffix}' (topics: "
                                f"{', '.join(sorted(bag)) or 'none'})")
    return found[0]


def setpoint_samples(bag):
    """
    Return the samples of the setpoint stream in ``bag`` (:func:`read_bag`).

    They are ``(times (T,) s, positions (T, n), velocities (T, n) or None, accelerations or
    None, joint_names)``.
    """
    messages = bag[_find(bag, '/setpoint')]
    if not messages:
        raise InvalidInputError('the bag holds no setpoints')
    first = messages[0][1]
    if hasattr(first, 'points'):  # JointTrajectory, one point each
        times = [_stamp(m) for _, m in messages]
        points = [m.points[0] for _, m in messages]
        positions = np.array([p.positions for p in points], dtype=float)
        velocities = np.array([p.velocities for p in points], dtype=float)
        accelerations = np.array([p.accelerations for p in points], dtype=float)
        names = list(first.joint_names)
    elif hasattr(first, 'position'):  # JointState
        times = [_stamp(m) for _, m in messages]
        positions = np.array([m.position for _, m in messages], dtype=float)
        velocities = np.array([m.velocity for _, m in messages], dtype=float)
        accelerations = None
        names = list(first.name)
    else:  # Float64MultiArray: no header, arrival times
        times = [t * 1e-9 for t, _ in messages]
        positions = np.array([m.data for _, m in messages], dtype=float)
        velocities = accelerations = None
        names = [f'joint_{j}' for j in range(positions.shape[1])]
    times = np.asarray(times, dtype=float)
    if velocities is not None and velocities.shape != positions.shape:
        velocities = accelerations = None
    if accelerations is not None and accelerations.shape != positions.shape:
        accelerations = None
    return times, positions, velocities, accelerations, names


def setpoint_trajectory(path_or_bag):
    """
    Return the setpoint stream of a bag as ``(Trajectory, start)``.

    Time 0 of the Trajectory is the first setpoint's stamp ``start`` (s). Setpoints that repeat
    a stamp are dropped.
    """
    from ..core import Trajectory

    bag = read_bag(path_or_bag) if isinstance(path_or_bag, (str, Path)) else path_or_bag
    times, positions, velocities, accelerations, names = setpoint_samples(bag)
    keep = np.concatenate([[True], np.diff(times) > 0])
    times, positions = times[keep], positions[keep]
    if len(times) < 2:
        raise InvalidInputError('the bag holds fewer than 2 setpoints with distinct stamps')
    start = float(times[0])
    t = times - start
    if velocities is None:
        velocities = np.gradient(positions, t, axis=0)
    else:
        velocities = velocities[keep]
    if accelerations is not None:
        accelerations = accelerations[keep]
    trajectory = Trajectory.from_hermite(t, positions, velocities, accelerations,
                                         joint_names=names, method='recorded setpoints')
    return trajectory, start


def plan_trajectory(path_or_bag, index=-1):
    """
    Return plan ``index`` (default the last) of a bag's ``joint_trajectory`` topic.

    It is returned as ``(Trajectory, start)``, exact through its knots' p/v/a (``start``: its
    header stamp).
    """
    from ..core import Trajectory

    bag = read_bag(path_or_bag) if isinstance(path_or_bag, (str, Path)) else path_or_bag
    plans = bag[_find(bag, '/joint_trajectory')]
    if not plans:
        raise InvalidInputError('the bag holds no plans')
    msg = plans[index][1]
    times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points]
    accelerations = [p.accelerations for p in msg.points]
    if any(len(a) == 0 for a in accelerations):
        accelerations = None
    trajectory = Trajectory.from_hermite(
        times, [p.positions for p in msg.points], [p.velocities for p in msg.points],
        accelerations, joint_names=list(msg.joint_names), method='recorded plan')
    return trajectory, _stamp(msg)


def statuses(path_or_bag):
    """Return the ``~/status`` messages of a bag as dicts (goal_id, state, duration, reason)."""
    bag = read_bag(path_or_bag) if isinstance(path_or_bag, (str, Path)) else path_or_bag
    result = []
    for _, msg in bag[_find(bag, '/status')]:
        values = {kv.key: kv.value for kv in msg.values}
        values.setdefault('state', msg.message)
        result.append(values)
    return result


def plot_bag(path, out, source='setpoints'):
    """Write a PNG of a bag's setpoint stream (or its last plan) to ``out``."""
    from .plot import plot_trajectory

    if source == 'plan':
        trajectory, _ = plan_trajectory(path)
    else:
        trajectory, _ = setpoint_trajectory(path)
    return plot_trajectory(trajectory, out, title=f'{Path(path).name}: {source}')


# -- traj-record ------------------------------------------------------------------------------
def build_parser():
    parser = argparse.ArgumentParser(
        prog=PROG, description="Record the node's setpoints, plans, statuses and joint_states "
        'into a rosbag2 (mcap) directory.')
    parser.add_argument('out', metavar='OUT', help='bag directory to create')
    parser.add_argument('--namespace', default='/traj_node',
                        help="the node's topics prefix (default /traj_node)")
    parser.add_argument('--joint-states-topic', default='joint_states')
    parser.add_argument('--duration', type=float, default=None,
                        help='stop after this many seconds (default: at Ctrl-C)')
    parser.add_argument('--setpoint-type', choices=sorted(SETPOINT_TYPES), default=None,
                        help='the setpoint message type (default: read from the graph)')
    return parser


def main(argv=None):
    """Console script ``traj-record``; returns the exit status."""
    import signal

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    args, ros_args = build_parser().parse_known_args(argv)
    rclpy.init(args=[PROG] + ros_args)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    node = writer = None
    try:
        node, writer = make_recorder(args.out, args.namespace, args.joint_states_topic,
                                     args.setpoint_type)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        end = None if args.duration is None else time.monotonic() + args.duration
        while not stop and (end is None or time.monotonic() < end):
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    except InvalidInputError as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    finally:
        if writer is not None:
            writer.close()
            print(f'{PROG}: wrote {args.out}: ' + ', '.join(
                f'{topic} {count}' for topic, count in writer.counts.items()), file=sys.stderr)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
