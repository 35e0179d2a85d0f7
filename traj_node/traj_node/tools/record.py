"""
``traj-record``: record the node's topics into a rosbag2 file, and read them back.

The node's setpoints, plans, statuses and joint_states are recorded into a rosbag2 file (mcap,
the Jazzy default), and read back into a :class:`~traj_node.core.Trajectory`.

    traj-record OUT [--namespace /traj_node] [--joint-states-topic joint_states]
        [--duration S] [--setpoint-type joint_state|joint_trajectory|float64_multi_array]
    traj-plan plot OUT [--out OUT.png] [--source setpoints|plan]

``OUT`` is a rosbag2 directory holding ``metadata.yaml`` and ``OUT.mcap`` (the directory's
name), an mcap bag as ``ros2 bag record -s mcap`` writes one (``ros2 bag play OUT`` replays
it). The messages are stored as they came over the wire (serialized CDR, no conversion), each
with its arrival time on the recorder's clock. Written and read with the ``rosbags`` library
(pure Python), so reading needs no ROS install. Options before ``--ros-args`` are traj-record's
own (an unknown one is refused); from ``--ros-args`` on they go to rclpy. A recording that
holds no setpoints is an error (exit status 1) naming the likely cause.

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
import math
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
        self.msgtypes = {}

    def add(self, topic, msgtype):
        with self._lock:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self._typestore)
            self.counts[topic] = 0
            self.msgtypes[topic] = msgtype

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
    """Return a header stamp in seconds (a float: 0.2 us resolution at present-day stamps)."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _stamp_ns(msg):
    """Return a header stamp in integer nanoseconds (exact)."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _find(bag, suffix):
    found = [topic for topic in bag if topic.endswith(suffix)]
    if not found:
        raise InvalidInputError(f"the bag has no topic ending in '{suffix}' (topics: "
                                f"{', '.join(sorted(bag)) or 'none'})")
    return found[0]


def _setpoint_messages(bag):
    messages = bag[_find(bag, '/setpoint')]
    if not messages:
        raise InvalidInputError('the bag holds no setpoints')
    return messages


def setpoint_stamps_ns(bag):
    """
    Return the setpoints' stamps in ``bag`` (:func:`read_bag`) as (T,) integer nanoseconds.

    Header stamps, or the arrival times for ``float64_multi_array`` (no header). Exact, unlike
    seconds since the epoch in a float (steps of 2.4e-7 s at present-day stamps): differences
    of these are what time the stream.
    """
    messages = _setpoint_messages(bag)
    if hasattr(messages[0][1], 'header'):
        return np.array([_stamp_ns(m) for _, m in messages], dtype=np.int64)
    return np.array([t for t, _ in messages], dtype=np.int64)


def setpoint_samples(bag):
    """
    Return the samples of the setpoint stream in ``bag`` (:func:`read_bag`).

    They are ``(times (T,) s, positions (T, n), velocities (T, n) or None, accelerations or
    None, joint_names)``; the times are seconds since the epoch (floats: for their
    differences use :func:`setpoint_stamps_ns`).
    """
    messages = _setpoint_messages(bag)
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


def _without_waypoints(trajectory):
    """
    Mark only the start and end of a Trajectory read back as its waypoints.

    from_hermite takes every knot for a waypoint; the knots read from a bag are setpoints or
    a plan's points, and a bag carries no waypoints (a plot would draw a line per setpoint).
    """
    trajectory.waypoint_times = trajectory.breaks[[0, -1]].copy()
    return trajectory


def setpoint_trajectory(path_or_bag):
    """
    Return the setpoint stream of a bag as ``(Trajectory, start)``.

    Time 0 of the Trajectory is the first setpoint's stamp ``start`` (s since the epoch, the
    first of :func:`setpoint_samples`' times). Its knots are the stamps less the first one,
    taken in integer nanoseconds (:func:`setpoint_stamps_ns`) before they become seconds, so
    they keep the stamps' nanosecond resolution. Setpoints that repeat a stamp are dropped.
    Its waypoint times are its start and end only.
    """
    from ..core import Trajectory

    bag = read_bag(path_or_bag) if isinstance(path_or_bag, (str, Path)) else path_or_bag
    times, positions, velocities, accelerations, names = setpoint_samples(bag)
    stamps = setpoint_stamps_ns(bag)
    keep = np.concatenate([[True], np.diff(stamps) > 0])
    stamps, positions = stamps[keep], positions[keep]
    if len(stamps) < 2:
        raise InvalidInputError('the bag holds fewer than 2 setpoints with distinct stamps')
    start = float(times[0])
    t = (stamps - stamps[0]) * 1e-9
    if velocities is None:
        velocities = np.gradient(positions, t, axis=0)
    else:
        velocities = velocities[keep]
    if accelerations is not None:
        accelerations = accelerations[keep]
    trajectory = Trajectory.from_hermite(t, positions, velocities, accelerations,
                                         joint_names=names, method='recorded setpoints')
    return _without_waypoints(trajectory), start


def plan_trajectory(path_or_bag, index=-1):
    """
    Return plan ``index`` (default the last) of a bag's ``joint_trajectory`` topic.

    It is returned as ``(Trajectory, start)``, exact through its knots' p/v/a (``start``: its
    header stamp). The knots are the message's points (breaks or samples of the plan, not its
    waypoints): its waypoint times are its start and end only.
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
    return _without_waypoints(trajectory), _stamp(msg)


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
    return plot_trajectory(trajectory, out, title=f'{Path(path).name}: {source}',
                           option='--out')


# -- traj-record ------------------------------------------------------------------------------
def _duration_argument(text):
    """Parse ``--duration``: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'got {text!r}: must be a number of seconds > 0'
                                         ) from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'got {text}: must be a finite number of seconds > 0')
    return value


def build_parser():
    parser = argparse.ArgumentParser(
        prog=PROG, description="Record the node's setpoints, plans, statuses and joint_states "
        'into a rosbag2 (mcap) directory. ROS arguments go after --ros-args.')
    parser.add_argument('out', metavar='OUT', help='bag directory to create')
    parser.add_argument('--namespace', default='/traj_node',
                        help="the node's topics prefix (default /traj_node)")
    parser.add_argument('--joint-states-topic', default='joint_states')
    parser.add_argument('--duration', type=_duration_argument, default=None,
                        help='stop after this many seconds (default: at Ctrl-C or SIGTERM)')
    parser.add_argument('--setpoint-type', choices=sorted(SETPOINT_TYPES), default=None,
                        help='the setpoint message type (default: read from the graph)')
    return parser


def _no_setpoints_reason(node, topic, msgtype):
    """Why nothing came on ``topic``, as far as the ROS graph tells (for the error line)."""
    published = sorted({info.topic_type for info in node.get_publishers_info_by_topic(topic)})
    if not published:
        return (f'no publisher of {topic}: is the node running, in this namespace (--namespace) '
                'and ROS domain?')
    if msgtype not in published:
        kind = next((kind for kind, name in SETPOINT_TYPES.items() if name in published), None)
        hint = (f'give --setpoint-type {kind} or leave it out' if kind
                else 'leave --setpoint-type out')
        return f"{topic} carries {', '.join(published)}, not {msgtype}: {hint}"
    return f'{topic} has a publisher, but it published nothing while recording'


def main(argv=None):
    """
    Console script ``traj-record``; returns the exit status.

    0: the bag is written and holds setpoints (stopped by --duration, Ctrl-C or SIGTERM);
    1: it holds none (the error line names the likely cause); 2: a bad command line, or OUT
    exists, or the setpoint type cannot be found; 130: Ctrl-C before the bag was opened.
    Arguments from ``--ros-args`` on go to rclpy; an unknown option before it is refused.
    """
    import signal

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    argv = sys.argv[1:] if argv is None else list(argv)
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    args = build_parser().parse_args(argv[:split])
    # rclpy's own SIGINT handler would shut the context down under the executor (an
    # ExternalShutdownException out of spin_once); Ctrl-C and SIGTERM set the flag the loop
    # checks instead, and the bag is closed as at the end of --duration.
    rclpy.init(args=[PROG] + argv[split:], signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    node = writer = problem = None
    previous = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        node, writer = make_recorder(args.out, args.namespace, args.joint_states_topic,
                                     args.setpoint_type)
        for number in previous:
            signal.signal(number, lambda *_: stop.append(True))
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        end = None if args.duration is None else time.monotonic() + args.duration
        while not stop and (end is None or time.monotonic() < end):
            executor.spin_once(timeout_sec=0.1)
        setpoints = topics(args.namespace, args.joint_states_topic)['setpoints']
        if writer.counts[setpoints] == 0:
            problem = 'recorded no setpoints: ' + _no_setpoints_reason(
                node, setpoints, writer.msgtypes[setpoints])
    except KeyboardInterrupt:  # Ctrl-C while the recorder was being made (no flag handler yet)
        if writer is None:
            print(f'{PROG}: interrupted before recording started', file=sys.stderr)
            return 130
    except InvalidInputError as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    finally:
        # The handlers stay until the bag is closed: a second Ctrl-C while the file is being
        # finished must not leave it half written.
        if writer is not None:
            writer.close()
            print(f'{PROG}: wrote {args.out}: ' + ', '.join(
                f'{topic} {count}' for topic, count in writer.counts.items()), file=sys.stderr)
        for number, handler in previous.items():
            signal.signal(number, handler)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if problem is not None:
        print(f'{PROG}: error: {problem}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
