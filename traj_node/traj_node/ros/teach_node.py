"""
``traj-teach``: teach poses or record motions from the joint states, play them back.

Usage::

    traj-teach record --out taught.yaml [--auto] [--joint-states-topic joint_states]
                      [--joints j1,j2,...] [--method cubic]
                      [--max-velocity V] [--max-acceleration A] [--max-jerk J]
    traj-teach record --continuous --out motion.yaml|motion.csv [--joints j1,j2,...]
                      [--gap-threshold S] [--wait] [--max-velocity V ...]
    traj-teach play FILE [--namespace /traj_node] [--timeout 10] [--status-timeout 2]
                      [--speed 1] [--tolerance 0.001] [--state-topic TOPIC]
    traj-teach compare RECORDING REPLAY_FILE [--plot OUT.png] [--tolerance T]

``record`` subscribes to sensor_msgs/JointState and stores the current pose on every Enter
(``--auto``: whenever the arm has been still, see :mod:`traj_node.tools.teach`); Ctrl-D,
Ctrl-C or SIGTERM writes the file, a ``traj-plan`` request (``traj-plan plan taught.yaml`` plans
it offline when it has limits, ``--max-*`` written into it). An ``--out`` that is a directory
or cannot be written is refused before any pose is taught; when the write fails at the end,
the poses are saved in the working directory, else the temporary directory, and the path
printed. ``play``
publishes the taught poses as ONE trajectory_msgs/JointTrajectory goal on
``<namespace>/joint_goal`` with every ``time_from_start`` zero (the node times it from its limits,
starting from its current state),
after waiting for the node's subscription; it then prints the node's accepted/rejected status
if one comes within ``--status-timeout`` seconds (0: do not wait). ROS arguments
(``--ros-args -p use_sim_time:=true ...``) go to rclpy.

``record --continuous`` runs a :class:`TeachNode`: every joint-state message is kept with its
stamp (see :class:`~traj_node.core.recording.RecordingBuffer`) from the start (or from a
``~/record`` true with ``--wait``) until Ctrl-C, SIGTERM, Ctrl-D on a terminal, or
``~/record`` false, and saved (YAML, or CSV for a ``.csv`` name; YAML under the ``.yaml`` name
when CSV cannot hold the joint names) under the first free name (``motion.yaml``, else
``motion-2.yaml`` ...). A save that fails keeps the recording: the
service reports it and the next stop saves again; at exit it is saved in the working
directory, else the temporary directory, and the path printed. ``play`` of such a
recording reads the node's limits (its parameters; ``--max-*`` override them) and its current
state (``--state-topic``, default ``<namespace>/setpoint``), plans the replay
(:func:`traj_node.core.replay.plan_replay`: jerk-limited approach, the cleaned recording with
its own timing, slowed where the limits need it, ``--speed`` 0.1-2) and sends it as one timed
goal whose points carry positions, velocities and accelerations at the replay's breaks, which
the node's quintic ``timed_method`` reproduces. ``compare`` aligns a replay (a recording made
while it ran, or ``traj-plan`` output) with the recording, prints the maximum deviation and
plots both.

Exit status: 0 done (goal accepted, or no status awaited; deviation within ``--tolerance``);
1 no subscriber in time, no status within ``--status-timeout``, the node rejected the goal,
nothing recorded (or saved only to a fallback path), or the deviation beyond ``--tolerance``;
2 bad command line or file.
"""

import argparse
import os
import queue
import signal
import sys
import threading
import time

import numpy as np

from ..core import (
    check_speed,
    DEFAULT_GAP_THRESHOLD_S,
    DEFAULT_TOLERANCE,
    InvalidInputError,
    Recording,
    RecordingBuffer,
    TrajectoryError,
)
from ..tools.teach import (
    DEFAULT_MIN_SEPARATION,
    DEFAULT_STILL_TIME_S,
    DEFAULT_STILL_VELOCITY,
    joint_trajectory_dict,
    load_taught_request,
    TeachRecorder,
)

PROG = 'traj-teach'


def _values_argument(text):
    """``"1.5"`` or ``"1,1.2,1.5"``: one value for every joint, or one per joint."""
    try:
        values = [float(item) for item in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'got {text!r}: must be a number or comma-separated numbers') from None
    if not all(np.isfinite(values)) or min(values) <= 0:
        raise argparse.ArgumentTypeError(f'got {text!r}: every value must be finite and > 0')
    return values if len(values) > 1 else values[0]


def build_parser():
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='teach poses or record motions from the joint states, play them back')
    commands = parser.add_subparsers(dest='command', required=True)
    record = commands.add_parser('record', help='record taught poses (or, with --continuous, '
                                                'the whole motion) from joint_states')
    record.add_argument('--out', required=True,
                        help='file to write (YAML request; --continuous: YAML or .csv)')
    record.add_argument('--continuous', action='store_true',
                        help='record every joint state over time (until Ctrl-C or SIGTERM)')
    record.add_argument('--auto', action='store_true', help='store a pose whenever still')
    record.add_argument('--joint-states-topic', default='joint_states')
    record.add_argument('--joints', help="comma-separated joints (default: the first message's)")
    record.add_argument('--method', default='cubic', help='method written into the file')
    record.add_argument('--max-velocity', type=_values_argument,
                        help='limit for every joint (or one per joint), in the file')
    record.add_argument('--max-acceleration', type=_values_argument, help='as --max-velocity')
    record.add_argument('--max-jerk', type=_values_argument, help='as --max-velocity')
    record.add_argument('--still-velocity', type=float, default=DEFAULT_STILL_VELOCITY)
    record.add_argument('--still-time', type=float, default=DEFAULT_STILL_TIME_S)
    record.add_argument('--min-separation', type=float, default=DEFAULT_MIN_SEPARATION)
    record.add_argument('--gap-threshold', type=float,
                        help='--continuous: pauses longer than this (s) are marked as gaps '
                             f'(default: the larger of {DEFAULT_GAP_THRESHOLD_S:g} s and 4 '
                             'median sample spacings)')
    record.add_argument('--wait', action='store_true',
                        help='--continuous: start on a ~/record true, not at once')
    record.add_argument('--node-name', default='traj_teach',
                        help='--continuous: name of the recording node (its ~/record)')
    record.set_defaults(run=run_record)
    play = commands.add_parser('play', help='send a taught file or a recording to the node')
    play.add_argument('file')
    play.add_argument('--namespace', default='/traj_node', help="the node's namespace+name")
    play.add_argument('--timeout', type=float, default=10.0, help='s to wait for the node')
    play.add_argument('--status-timeout', type=float, default=2.0,
                      help="s to wait for the node's accepted/rejected status (0: none)")
    play.add_argument('--speed', type=float, default=1.0,
                      help='recording: 0.1-2; 1 plays as recorded at most (slower where the '
                           'limits need it), 2 up to twice as fast')
    play.add_argument('--tolerance', type=float,
                      help=f"recording: deviation bound of the cleaning (default: the file's, "
                           f'else {DEFAULT_TOLERANCE:g})')
    play.add_argument('--state-topic',
                      help='recording: sensor_msgs/JointState with the current state '
                           '(default <namespace>/setpoint)')
    for name in ('velocity', 'acceleration', 'jerk'):
        play.add_argument(f'--max-{name}', type=_values_argument,
                          help=f"recording: max_{name} instead of the node's")
    play.set_defaults(run=run_play)
    compare = commands.add_parser(
        'compare', help='align a replay with its recording, print the deviation, plot both')
    compare.add_argument('recording', help='the recording file')
    compare.add_argument('replay', help='a recording made while the replay ran, or traj-plan '
                                        'output (JSON or CSV)')
    compare.add_argument('--plot', metavar='OUT.png', help='write the picture')
    compare.add_argument('--tolerance', type=float,
                         help='exit 1 when a joint deviates more (also drawn)')
    compare.set_defaults(run=run_compare)
    return parser


class _Ros:
    """An own rclpy Context, one node and an executor; closed in :meth:`close`."""

    def __init__(self, node_name, ros_args=None):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(args=ros_args, context=self.context)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, condition, timeout_s):
        """Spin until ``condition()``; False when ``timeout_s`` passed first."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def close(self):
        self.node.destroy_node()
        self.executor.shutdown()
        self.rclpy.try_shutdown(context=self.context)


# -- play --------------------------------------------------------------------------------------
def goal_message(request):
    """Return the JointTrajectory goal (all times zero) of a validated taught PlanRequest."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    goal = joint_trajectory_dict(request.joint_names, request.positions)
    return JointTrajectory(joint_names=goal['joint_names'], points=[
        JointTrajectoryPoint(positions=point['positions']) for point in goal['points']])


def run_play(args):
    from ..tools.recording_files import is_recording_file

    if is_recording_file(args.file):
        return run_play_recording(args)
    request = load_taught_request(args.file)
    message = goal_message(request)
    namespace = '/' + args.namespace.strip('/')
    ros = _Ros('traj_teach_play', getattr(args, 'ros_args', None))
    try:
        return _send_goal(ros, namespace, message, args, 'taught poses')
    finally:
        ros.close()


def _send_goal(ros, namespace, message, args, what):
    """
    Publish ``message`` on ``<namespace>/joint_goal`` and report its verdict.

    The message is published once the node subscribes. Returns the exit status.
    """
    from diagnostic_msgs.msg import DiagnosticStatus
    from trajectory_msgs.msg import JointTrajectory

    from .conversions import status_values

    publisher = ros.node.create_publisher(JointTrajectory, f'{namespace}/joint_goal', 10)
    statuses = []
    ros.node.create_subscription(DiagnosticStatus, f'{namespace}/status',
                                 lambda msg: statuses.append(status_values(msg)), 100)
    if not ros.spin_until(lambda: publisher.get_subscription_count() > 0, args.timeout):
        print(f'{PROG}: error: nobody subscribes to {namespace}/joint_goal after '
              f'{args.timeout:g} s: is traj_node running in that namespace?',
              file=sys.stderr)
        return 1
    statuses.clear()
    publisher.publish(message)
    print(f'{PROG}: sent {len(message.points)} {what} to {namespace}/joint_goal', flush=True)
    if args.status_timeout <= 0:
        ros.spin_until(lambda: False, 0.2)   # let the reliable publisher deliver
        return 0

    def verdict():
        return next((s for s in statuses if s.get('state') in ('accepted', 'rejected')),
                    None)

    if not ros.spin_until(lambda: verdict() is not None, args.status_timeout):
        print(f'{PROG}: error: no accepted/rejected status from {namespace}/status within '
              f'--status-timeout {args.status_timeout:g} s: the goal was sent, but whether '
              'the node took it is unknown', file=sys.stderr)
        return 1
    status = verdict()
    print(f"{PROG}: goal {status.get('goal_id', '?')} {status['state']}"
          + (f" (duration {status['duration']} s)" if status.get('duration') else '')
          + (f": {status['reason']}" if status.get('reason') else ''), flush=True)
    return 0 if status['state'] == 'accepted' else 1


# -- play a continuous recording ---------------------------------------------------------------
# The replay is planned this far (relative) inside the node's limits: the node re-derives the
# pieces from the sent states and checks them against its limits to 1e-9, and the states'
# rounding (times are whole nanoseconds) must not tip a piece planned exactly at a limit over
# it. Rounding matters most on the shortest pieces (ruckig's phases can last microseconds):
# when the re-derived plan still breaks a limit, the next, wider margin is tried.
NODE_LIMIT_MARGINS = (1e-3, 1e-2, 5e-2)
NODE_LIMIT_MARGIN = NODE_LIMIT_MARGINS[0]


def node_configuration(ros, namespace, timeout_s):
    """
    Return the node's checked configuration, read through its parameter service.

    The configuration is a :class:`~traj_node.ros.parameters.NodeConfig`; None when no node
    answers within ``timeout_s``.
    """
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    from . import joint_limits
    from .parameters import make_config, PARAMETERS

    client = ros.node.create_client(GetParameters, f'{namespace}/get_parameters')
    if not ros.spin_until(client.service_is_ready, timeout_s):
        return None

    def ask(names):
        future = client.call_async(GetParameters.Request(names=names))
        if not ros.spin_until(future.done, timeout_s) or future.result() is None:
            return None
        return list(future.result().values)

    def get(names):
        """
        Return ``{name: value}`` of the node's parameters ``names``.

        The value is None for a parameter declared without a value (rclpy answers nothing for a
        whole request that names one: those are asked one by one).
        """
        answer = ask(names)
        if answer is None:
            return None
        if len(answer) == len(names):
            return {name: parameter_value_to_python(v) for name, v in zip(names, answer)}
        values = {}
        for name in names:
            single = ask([name])
            if single is None:
                return None
            values[name] = parameter_value_to_python(single[0]) if single else None
        return values

    values = get(list(PARAMETERS))
    if values is None:
        return None
    # The joint_limits.<joint>.* parameters, declared per joint of joint_names.
    per_joint = get(joint_limits.parameter_names(values.get('joint_names') or []))
    if per_joint is None:
        return None
    return make_config({**values, **per_joint})


def _replay_limits(config, joint_names, args):
    """
    Return the node's per-joint limits for ``joint_names``, overridden by the command line.

    The limits are a mapping.
    """
    index = [config.joint_names.index(j) for j in joint_names]
    limits = {}
    for quantity in ('velocity', 'acceleration', 'jerk'):
        override = getattr(args, f'max_{quantity}', None)
        if override is not None:
            values = np.atleast_1d(np.asarray(override, dtype=float))
            if len(values) not in (1, len(index)):
                raise InvalidInputError(
                    f'--max-{quantity} has {len(values)} values: expected 1 or {len(index)} '
                    f'(one per recorded joint of {list(joint_names)})')
            # An override is symmetric: the node's asymmetric floor no longer applies.
            limits[f'max_{quantity}'] = np.broadcast_to(values, (len(index),))
            continue
        for name in (f'max_{quantity}', f'min_{quantity}'):
            value = getattr(config.limits, name, None)
            if value is not None:
                limits[name] = np.asarray(value)[index]
    return {name: [float(x) for x in value] for name, value in limits.items()}


def _current_state(ros, topic, joint_names, timeout_s):
    """(positions, velocities) of ``joint_names`` from the next JointState on ``topic``."""
    from sensor_msgs.msg import JointState

    latest = []
    ros.node.create_subscription(JointState, topic, latest.append, 10)
    if not ros.spin_until(lambda: latest, timeout_s):
        raise _NoNode(f'no sensor_msgs/JointState on {topic} within {timeout_s:g} s: is the '
                      'node streaming setpoints (setpoint_type joint_state)? Else give '
                      '--state-topic')
    msg = latest[-1]
    names = list(msg.name)
    missing = [j for j in joint_names if j not in names]
    if missing:
        raise InvalidInputError(
            f"the state on {topic} has no joint '{missing[0]}' (it names {names})")
    index = [names.index(j) for j in joint_names]
    positions = np.array([msg.position[i] for i in index])
    velocities = (np.array([msg.velocity[i] for i in index])
                  if len(msg.velocity) == len(names) else np.zeros(len(index)))
    return positions, velocities


class _NoNode(Exception):
    """The node (or its state) did not answer: exit status 1."""


def _replay_within(recording, limits, state, speed, tolerance):
    """
    Plan the replay whose quintic re-derivation from ``state`` meets ``limits``.

    Returns (replay, goal points): planned NODE_LIMIT_MARGINS inside ``limits``, the first margin
    that suffices.
    """
    from ..core import (
        check_limits,
        goal_points,
        Limits,
        LimitViolationError,
        plan_replay,
        quintic_through_points,
    )

    names = recording.joint_names
    full = Limits.create(names, **limits)
    positions, velocities = state
    for margin in NODE_LIMIT_MARGINS:
        inside = {name: [x * (1 - margin) for x in value] for name, value in limits.items()}
        replay = plan_replay(recording, inside, start=(positions, velocities, None),
                             speed=speed, tolerance=tolerance)
        times, p, v, a = goal_points(replay.trajectory)
        rebuilt = quintic_through_points((positions, velocities, np.zeros(len(names))),
                                         times, p, v, a, names)
        try:
            check_limits(rebuilt, full)
        except LimitViolationError as error:
            failure = error
            continue
        return replay, (names, times, p, v, a)
    raise failure


def replay_message(points):
    """
    Build the timed JointTrajectory goal of replay goal points.

    The points are ``(joint_names, times, positions, velocities, accelerations)``
    (:func:`~traj_node.core.replay.goal_points`).
    """
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from .conversions import seconds_to_duration

    names, times, positions, velocities, accelerations = points
    return JointTrajectory(joint_names=list(names), points=[
        JointTrajectoryPoint(positions=positions[k].tolist(),
                             velocities=velocities[k].tolist(),
                             accelerations=accelerations[k].tolist(),
                             time_from_start=seconds_to_duration(times[k]))
        for k in range(len(times))])


def run_play_recording(args):
    from ..tools.recording_files import load_recording

    recording = load_recording(args.file)
    speed = check_speed(args.speed, '--speed')
    namespace = '/' + args.namespace.strip('/')
    ros = _Ros('traj_teach_play', getattr(args, 'ros_args', None))
    try:
        config = node_configuration(ros, namespace, args.timeout)
        if config is None:
            print(f'{PROG}: error: no parameter service at {namespace} after '
                  f'{args.timeout:g} s: is traj_node running in that namespace?',
                  file=sys.stderr)
            return 1
        unknown = [j for j in recording.joint_names if j not in config.joint_names]
        if unknown:
            raise InvalidInputError(
                f"recording joint '{unknown[0]}' is unknown to the node at {namespace} "
                f'(its joints: {config.joint_names})')
        if config.timed_method != 'quintic':
            raise InvalidInputError(
                f"the node's timed_method is '{config.timed_method}': a recording replays "
                "through 'quintic', which reproduces the sent position, velocity and "
                'acceleration at every point (set timed_method:=quintic)')
        limits = _replay_limits(config, recording.joint_names, args)
        topic = args.state_topic or f'{namespace}/setpoint'
        try:
            positions, velocities = _current_state(ros, topic, recording.joint_names,
                                                   args.timeout)
        except _NoNode as error:
            print(f'{PROG}: error: {error}', file=sys.stderr)
            return 1
        replay, points = _replay_within(recording, limits, (positions, velocities), speed,
                                        args.tolerance)
        message = replay_message(points)
        if len(message.points) > config.max_goal_points:
            raise InvalidInputError(
                f'the replay has {len(message.points)} points: the node takes at most '
                f'max_goal_points = {config.max_goal_points} (raise it, or the tolerance)')
        print(f'{PROG}: {replay.summary()}', flush=True)
        return _send_goal(ros, namespace, message, args, 'replay points')
    finally:
        ros.close()


# -- record ------------------------------------------------------------------------------------
def _read_commands(commands):
    """Stdin thread: every line is a record command; end of input ends the recording."""
    for _ in sys.stdin:
        commands.put('record')
    commands.put('end')


def run_record(args):
    if args.continuous:
        return run_record_continuous(args)
    from sensor_msgs.msg import JointState

    settings = {'still_velocity': args.still_velocity, 'still_time_s': args.still_time,
                'min_separation': args.min_separation, 'auto': args.auto}
    wanted = [j.strip() for j in args.joints.split(',')] if args.joints else None
    limits = {name: getattr(args, name) for name in ('max_velocity', 'max_acceleration',
                                                     'max_jerk')
              if getattr(args, name) is not None} or None
    # Everything that can refuse the file is checked before the poses are taught: the
    # settings, the limits (once the joints are known) and the output.
    if wanted is not None:
        TeachRecorder(wanted, **settings).limits_mapping(limits)
    _check_out(args.out, 'taught.yaml', replaced=True)
    ros = _Ros('traj_teach_record', getattr(args, 'ros_args', None))
    taught = {'recorder': None, 'warned': set(), 'limits': limits}

    def warn_once(key, text):
        if key not in taught['warned']:
            taught['warned'].add(key)
            ros.node.get_logger().warning(text)

    def on_joint_state(msg):
        names = list(msg.name)
        if taught['recorder'] is None:
            taught['recorder'] = TeachRecorder(wanted or names, **settings)
            try:
                taught['recorder'].limits_mapping(taught['limits'])
            except InvalidInputError as error:
                # The joints are known only now: the poses are still taught, and the file
                # is written without the limits.
                taught['limits'] = None
                print(f'{PROG}: the file will be written without --max-*: {error}',
                      file=sys.stderr, flush=True)
        recorder = taught['recorder']
        missing = [j for j in recorder.joint_names if j not in names]
        if missing or len(msg.position) != len(names):
            reason = f'missing joints {missing}' if missing else 'positions/names mismatch'
            warn_once(reason, f'joint state skipped: {reason}')
            return
        index = [names.index(j) for j in recorder.joint_names]
        velocities = ([msg.velocity[i] for i in index] if len(msg.velocity) == len(names)
                      else None)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        t = stamp or ros.node.get_clock().now().nanoseconds * 1e-9
        try:
            pose = recorder.add_state(t, [msg.position[i] for i in index], velocities)
        except TrajectoryError as error:
            ros.node.get_logger().warning(f'joint state skipped: {error}')
            return
        if recorder.velocity_problem is not None:
            warn_once('velocity', recorder.velocity_problem)
        if pose is not None:
            _report(recorder, 'auto')

    ros.node.create_subscription(JointState, args.joint_states_topic, on_joint_state, 100)
    commands = queue.Queue()
    threading.Thread(target=_read_commands, args=(commands,), daemon=True).start()
    # SIGINT and SIGTERM only set the flag: the loop ends within one wait and the poses are
    # saved outside any callback.
    stop = threading.Event()
    previous = {number: signal.signal(number, lambda *_: stop.set())
                for number in (signal.SIGINT, signal.SIGTERM)}
    print(f'{PROG}: listening on {args.joint_states_topic}; Enter records a pose'
          + (' (auto mode on)' if args.auto else '')
          + '; Ctrl-D, Ctrl-C or SIGTERM saves and quits', flush=True)
    try:
        while not stop.is_set():
            ros.executor.spin_once(timeout_sec=0.02)
            try:
                command = commands.get_nowait()
            except queue.Empty:
                continue
            if command == 'end':
                break
            if taught['recorder'] is None:
                print(f'{PROG}: no joint state on {args.joint_states_topic} yet')
                continue
            try:
                taught['recorder'].record()
                _report(taught['recorder'], 'manual')
            except TrajectoryError as error:
                print(f'{PROG}: {error}')
    finally:
        ros.close()
        for number, handler in previous.items():
            signal.signal(number, handler)
    recorder = taught['recorder']
    if recorder is None or not recorder.poses:
        print(f'{PROG}: no pose recorded; {args.out} not written', file=sys.stderr)
        return 1
    limits = taught['limits']
    if limits:
        try:
            recorder.to_request(args.method, limits=limits)
        except InvalidInputError as error:
            # The poses are never lost for their limits: written without them.
            limits = None
            print(f'{PROG}: written without --max-*: {error}', file=sys.stderr)

    def write(path):
        recorder.save(path, args.method, limits=limits)
        print(f'{PROG}: wrote {len(recorder.poses)} poses to {path}', flush=True)

    try:
        write(args.out)
    except OSError as error:
        return _save_poses_elsewhere(write, args.out, error)
    return 0


def _check_out(out, example, *, replaced):
    """
    Refuse an ``--out`` that cannot be written, before anything is recorded.

    ``replaced``: the file at ``out`` is written over (taught poses; it needs to be writable
    when it exists, else its directory); otherwise a new file is written beside it (a
    recording, under a free name: the directory must be writable). ``example`` is the file
    name suggested for a directory. The permissions are those of :func:`os.access` (for root
    every one passes: the write at the end can still fail, and the data is then saved
    elsewhere).
    """
    path = os.path.abspath(out)
    directory = os.path.dirname(path)
    if not os.path.isdir(directory):
        raise InvalidInputError(f"--out '{out}': directory '{directory}' does not exist")
    if os.path.isdir(path):
        raise InvalidInputError(
            f"--out '{out}' is a directory: give a file name, e.g. "
            f"'{os.path.join(out, example)}'")
    if replaced and os.path.exists(path):
        if not os.access(path, os.W_OK):
            raise InvalidInputError(f"--out '{out}' exists and is not writable")
    elif not os.access(directory, os.W_OK | os.X_OK):
        raise InvalidInputError(
            f"--out '{out}': directory '{directory}' is not writable")


def _fallback_paths(out, default_name):
    """
    Yield where to save what could not be written to ``out``.

    The first free name of ``out``'s file name in the working directory, then in the
    temporary directory (skipping ``out``'s own directory).
    """
    import tempfile

    from ..tools.recording_files import free_path

    name = os.path.basename(out) or default_name
    for directory in (os.getcwd(), tempfile.gettempdir()):
        if os.path.abspath(directory) != os.path.dirname(os.path.abspath(out)):
            yield free_path(os.path.join(directory, name))


def _save_poses_elsewhere(write, out, error):
    """
    Write the taught poses whose write to ``out`` failed; returns the exit status (1).

    ``write(path)`` writes them (raising OSError); the file goes to the first of
    :func:`_fallback_paths` that takes it, so that the poses are not lost when the
    process ends.
    """
    tried = [f'{out}: {error.strerror or error}']
    for path in _fallback_paths(out, 'taught.yaml'):
        try:
            write(path)
        except OSError as failure:
            tried.append(f'{path}: {failure.strerror or failure}')
            continue
        print(f'{PROG}: {out} could not be written ({error.strerror or error}): the poses are '
              f'saved to {path} instead', file=sys.stderr)
        return 1
    print(f'{PROG}: the taught poses could not be saved anywhere: ' + '; '.join(tried),
          file=sys.stderr)
    return 1


# -- continuous recording --------------------------------------------------------------------
def _make_teach_node_class():
    """
    Define and return :class:`TeachNode`.

    It is defined on first use so that importing this module (for its pure helpers) does not
    import rclpy.
    """
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool

    class TeachNode(Node):
        """
        Records ``joint_states`` continuously and saves recordings on ``~/record``.

        ``~/record`` (std_srvs/SetBool) true starts a recording, false stops it and saves it.

        Parameters (ROS): ``joint_names`` (the recording's order; empty: the first message's),
        ``joint_states_topic`` (``joint_states``), ``gap_threshold`` (s; 0, the default: the
        larger of 0.05 s and 4 median sample spacings), ``output`` (the file of the
        recording; when a file is there, the first free ``-2``, ``-3`` ... before the suffix,
        so none overwrites another), and optional ``max_velocity``, ``max_acceleration``,
        ``max_jerk`` (written into the file for an offline replay; checked at start, and
        against the joint count at the first message: limits that do not fit are left out
        of the file, with the reason, never the recording). A CSV ``output`` with
        ``joint_names`` that CSV cannot hold (a comma or a line break in a name) refuses
        the start; when such names come with the first message, a warning says so then, and
        the recording is saved as YAML under the ``.yaml`` name beside the output.

        A message stamped 0 is stamped with the node's clock when it arrives. The first
        message of each kind of refusal (and the first with non-finite velocities) is
        logged as a warning when it arrives, e.g. a clock that went back.
        """

        def __init__(self, node_name='traj_teach', **kwargs):
            super().__init__(node_name, **kwargs)
            declare = self.declare_parameter
            self.joint_names = list(declare('joint_names', Parameter.Type.STRING_ARRAY).value
                                    or []) or None
            self.topic = declare('joint_states_topic', 'joint_states').value
            # 0: the default threshold, from the recording's sample spacing.
            self.gap_threshold = declare('gap_threshold', 0.0).value or None
            self.output = declare('output', 'recording.yaml').value
            self.limit_values = {}
            for name in ('max_velocity', 'max_acceleration', 'max_jerk'):
                value = declare(name, Parameter.Type.DOUBLE_ARRAY).value
                if value:
                    self.limit_values[name] = list(value) if len(value) > 1 else value[0]
            RecordingBuffer(self.joint_names, gap_threshold=self.gap_threshold)  # check now
            # Why the max_* parameters cannot be a recording's limits, as far as known before
            # the first message (None: fine so far): start() refuses to record then.
            self.limits_error = self._limits_problem(self.joint_names)
            # Why the output cannot hold a recording of joint_names (CSV and a name with a
            # comma), None when fine or the joints come with the first message.
            problem = self._csv_problem(self.output, self.joint_names)
            self.format_error = problem and (f"output '{self.output}' is CSV, but {problem} "
                                             '(give a .yaml output)')
            self.buffer = None
            self.saved = []
            # The saved recordings written as YAML because CSV cannot hold their joint names.
            self.saved_as_yaml = []
            # The warnings logged for the current recording (the first message of each kind
            # of refusal, limits that will not be saved).
            self.warnings = []
            self._warned = set()
            self._limits_note = None
            self._limits_checked = False
            self._names_checked = False
            self.create_subscription(JointState, self.topic, self._on_joint_state, 1000)
            self.create_service(SetBool, '~/record', self._on_record)

        @property
        def recording(self):
            return self.buffer is not None

        @staticmethod
        def _csv_problem(path, joint_names):
            """Return why a recording of ``joint_names`` cannot be CSV at ``path``, or None."""
            from ..tools.recording_files import csv_name_problem, is_csv_path

            if joint_names is None or not is_csv_path(path):
                return None
            return csv_name_problem(joint_names)

        def _limits_problem(self, joint_names):
            """Return why the max_* parameters are no limits for ``joint_names``, or None."""
            if not self.limit_values:
                return None
            names = joint_names
            if names is None:
                # The joint count comes with the first message: check what can be checked.
                lengths = {key: len(value) for key, value in self.limit_values.items()
                           if isinstance(value, list)}
                if len(set(lengths.values())) > 1:
                    return ('max_* parameters of different lengths '
                            f'({", ".join(f"{k} {n}" for k, n in lengths.items())}): each '
                            'needs one value per recorded joint, or one for all')
                count = next(iter(lengths.values()), 1)
                names = [f'joint {k}' for k in range(count)]
            try:
                Recording.checked_limits(self.limit_values, names)
            except InvalidInputError as error:
                return str(error)
            return None

        def _warn(self, text):
            self.warnings.append(text)
            self.get_logger().warning(text)

        def start(self):
            """Start a recording; returns (started, message)."""
            if self.buffer is not None:
                return False, (f'already recording ({len(self.buffer)} samples): '
                               '~/record false stops and saves it')
            if self.limits_error:
                return False, f'not started: bad max_* limits: {self.limits_error}'
            if self.format_error:
                return False, f'not started: {self.format_error}'
            self.buffer = RecordingBuffer(self.joint_names, gap_threshold=self.gap_threshold,
                                          source_topic=self.resolve_topic_name(self.topic))
            self.warnings = []
            self._warned = set()
            self._limits_note = None
            self._limits_checked = not self.limit_values
            self._names_checked = self.joint_names is not None   # checked at construction
            return True, f'recording {self.resolve_topic_name(self.topic)}'

        def stop(self, path=None):
            """
            Stop the recording and save it; returns (path or None, message).

            The recording is kept until its file is written (to ``path``, default the next
            free name of ``output``): after a failed save it goes on, and the next stop
            saves again. Limits that do not fit the recorded joints are left out of the
            file, never the recording; a CSV name for joints that CSV cannot hold (a comma in
            a name) becomes the free ``.yaml`` name beside it, and the file YAML.
            """
            buffer = self.buffer
            if buffer is None:
                return None, 'not recording: ~/record true starts a recording'
            limits, note = None, self._limits_note
            if self.limit_values and buffer.joint_names is not None:
                problem = self._limits_problem(buffer.joint_names)
                if problem is None:
                    limits = Recording.checked_limits(self.limit_values,
                                                      buffer.joint_names)
                else:
                    note = problem
            try:
                recording = buffer.recording(limits=limits)
            except InvalidInputError as error:
                self.buffer = None
                return None, f'nothing saved: {error}'
            from ..tools.recording_files import free_path, save_recording, yaml_path

            planned = path or free_path(self.output)
            target, as_yaml = planned, self._csv_problem(planned, buffer.joint_names)
            if as_yaml:
                target = free_path(yaml_path(planned))
            failed = 'the recording is kept and goes on: ~/record false saves it again'
            try:
                save_recording(recording, target)
            except OSError as error:
                return None, (f'not saved: {target} cannot be written '
                              f'({error.strerror or error}); {failed}')
            except InvalidInputError as error:   # the writer refused what it was given
                return None, f'not saved: {target}: {error}; {failed}'
            self.buffer = None
            first = not self.saved
            self.saved.append(target)
            if as_yaml:
                self.saved_as_yaml.append(target)
            gaps = recording.gaps
            return target, (
                f'wrote {recording.n_samples} samples ({recording.duration:.4g} s) to {target}'
                + (f' ({self.output} exists)' if first and path is None
                   and planned != self.output else '')
                + f': {buffer.summary()}; {len(gaps)} gap'
                f"{'s' if len(gaps) != 1 else ''} longer than {recording.gap_threshold:g} s"
                + (f'; saved without limits: {note}' if note else '')
                + (f'; saved as YAML, not as {planned}: {as_yaml}' if as_yaml else ''))

        def _on_joint_state(self, msg):
            buffer = self.buffer
            if buffer is None:
                return
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if stamp == 0:
                stamp = self.get_clock().now().nanoseconds
            verdict = buffer.add(stamp, msg.name, msg.position, msg.velocity)
            if not self._names_checked and buffer.joint_names is not None:
                self._names_checked = True
                problem = self._csv_problem(self.output, buffer.joint_names)
                if problem:
                    from ..tools.recording_files import yaml_path

                    self._warn(f'the recording will be saved as YAML ({yaml_path(self.output)} '
                               f'or the next free name), not as CSV: {problem}')
            if not self._limits_checked and buffer.joint_names is not None:
                self._limits_checked = True
                problem = self._limits_problem(buffer.joint_names)
                if problem:
                    self._limits_note = problem
                    self._warn(f'the recording will be saved without its limits: {problem}')
            kind = verdict if verdict != 'kept' else (
                'non_finite_velocity' if buffer.counts['non_finite_velocity'] else None)
            if kind is not None and kind not in self._warned:   # the first of its kind
                self._warned.add(kind)
                self._warn(f"{kind.replace('_', ' ')}: {buffer.problems[kind]} (counted; the "
                           'summary at stop repeats it)')

        def _on_record(self, request, response):
            try:
                if request.data:
                    response.success, response.message = self.start()
                else:
                    path, response.message = self.stop()
                    response.success = path is not None
            except Exception as error:   # a service never takes the recorder down
                response.success, response.message = False, f'internal error: {error}'
            if response.success:
                self.get_logger().info(response.message)
            else:
                self.get_logger().warning(response.message)
            return response

    return TeachNode


_TEACH_NODE = []


def teach_node_class():
    """
    Return the rclpy node class of the continuous recorder.

    See :func:`_make_teach_node_class`.
    """
    if not _TEACH_NODE:
        _TEACH_NODE.append(_make_teach_node_class())
    return _TEACH_NODE[0]


def run_record_continuous(args):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    if args.gap_threshold is not None and not (np.isfinite(args.gap_threshold)
                                               and args.gap_threshold > 0):
        raise InvalidInputError(f'--gap-threshold is {args.gap_threshold}: must be > 0 (s)')
    overrides = [Parameter('joint_states_topic', value=args.joint_states_topic),
                 Parameter('gap_threshold', value=float(args.gap_threshold or 0.0)),
                 Parameter('output', value=args.out)]
    if args.joints:
        overrides.append(Parameter('joint_names',
                                   value=[j.strip() for j in args.joints.split(',')]))
    for name in ('max_velocity', 'max_acceleration', 'max_jerk'):
        value = getattr(args, name)
        if value is not None:
            overrides.append(Parameter(name, value=[float(x) for x in np.atleast_1d(value)]))
    _check_out(args.out, 'motion.yaml', replaced=False)
    stop = threading.Event()
    # SIGINT and SIGTERM only set the flag: the spin returns within one wait and the
    # recording is saved outside any callback; a second signal changes nothing.
    previous = {number: signal.signal(number, lambda *_: stop.set())
                for number in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    rclpy.init(args=getattr(args, 'ros_args', None), context=context)
    node = executor = None
    try:
        node = teach_node_class()(args.node_name, context=context,
                                  parameter_overrides=overrides)
        if node.limits_error:
            raise InvalidInputError(f'--max-*: {node.limits_error}')
        if node.format_error:
            raise InvalidInputError(f'--out: {node.format_error}')
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        if sys.stdin is not None and sys.stdin.isatty():
            threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
        if args.wait:
            print(f'{PROG}: waiting for {node.get_fully_qualified_name()}/record true',
                  flush=True)
        else:
            print(f'{PROG}: {node.start()[1]}', flush=True)
        print(f'{PROG}: Ctrl-C or SIGTERM stops and saves'
              f"{' (~/record false too)' if args.wait else ''}", flush=True)
        reported = -1    # whole seconds of recording reported so far (-1: none yet)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
            buffer = node.buffer
            if buffer is None or not len(buffer):
                reported = -1
                continue
            seconds = int(buffer.duration_ns // 1_000_000_000)
            if seconds > reported:   # a line per second recorded: the operator sees it runs
                print(f'{PROG}: {len(buffer)} samples, {seconds} s', flush=True)
                reported = seconds
        path, message = node.stop() if node.recording else (None, None)
        if message:
            print(f'{PROG}: {message}', flush=True)
        if node.recording:   # the save failed and the recording is kept: save it elsewhere
            return _save_elsewhere(node, args.out)
        if not node.saved:
            print(f'{PROG}: no recording saved', file=sys.stderr)
            return 1
        if node.saved_as_yaml:
            print(f'{PROG}: {args.out} could not be written (CSV cannot hold the joint names): '
                  f"the recording is saved as YAML to {', '.join(node.saved_as_yaml)} instead",
                  file=sys.stderr)
            return 1
        return 0
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        for number, handler in previous.items():
            signal.signal(number, handler)


def _save_elsewhere(node, out):
    """
    Save the node's recording whose save to ``out`` failed; returns the exit status (1).

    It goes to the first free name of ``out``'s file name in the working directory, else in
    the temporary directory, so that the recording is not lost when the process ends.
    """
    tried = []
    for target in _fallback_paths(out, 'recording.yaml'):
        path, message = node.stop(path=target)
        if path is not None:
            print(f'{PROG}: {message}', flush=True)
            print(f'{PROG}: {out} could not be written: the recording is saved to {path} '
                  'instead', file=sys.stderr)
            return 1
        tried.append(message)
    print(f'{PROG}: the recording could not be saved anywhere: ' + '; '.join(tried),
          file=sys.stderr)
    return 1


# -- compare -----------------------------------------------------------------------------------
def run_compare(args):
    from ..core import align
    from ..tools.recording_files import load_motion

    names, recorded_t, recorded_q, recorded_v, gap_threshold = load_motion(args.recording)
    replay_names, replay_t, replay_q, replay_v, _ = load_motion(args.replay)
    missing = [j for j in names if j not in replay_names]
    if missing:
        raise InvalidInputError(
            f"'{args.replay}' has no joint '{missing[0]}' (it names {replay_names})")
    columns = [replay_names.index(j) for j in names]
    replay_q = replay_q[:, columns]
    replay_v = None if replay_v is None else replay_v[:, columns]
    alignment = align(recorded_t, recorded_q, replay_t, replay_q, gap_threshold=gap_threshold,
                      recorded_velocities=recorded_v, replay_velocities=replay_v)
    worst = int(np.argmax(alignment.joint_deviation))
    played = alignment.span[1] - alignment.span[0]
    print(f'{PROG}: max deviation {alignment.joint_deviation.max():.4g} (joint '
          f"'{names[worst]}'; per joint "
          + ', '.join(f'{j} {d:.3g}' for j, d in zip(names, alignment.joint_deviation))
          + f'; {alignment.max_deviation:.4g} in joint space, at recording time '
          f'{alignment.worst_recording_time:.4g} s)')
    print(f"{PROG}: the recording's {recorded_t[-1] - recorded_t[0]:.4g} s were played in "
          f'{played:.4g} s (replay {alignment.span[0]:.4g} to {alignment.span[1]:.4g} s)')
    if args.plot:
        from ..tools.recording_plot import plot_comparison

        try:
            plot_comparison(args.plot, names, (recorded_t, recorded_q), (replay_t, replay_q),
                            alignment, tolerance=args.tolerance, gap=gap_threshold,
                            title=f'{os.path.basename(args.recording)} against '
                                  f'{os.path.basename(args.replay)}: max deviation '
                                  f'{alignment.joint_deviation.max():.3g}')
        except OSError as error:
            raise InvalidInputError(f"--plot '{args.plot}' cannot be written: "
                                    f'{error.strerror or error}') from None
        print(f'{PROG}: wrote {args.plot}')
    if args.tolerance is not None and alignment.joint_deviation.max() > args.tolerance:
        print(f'{PROG}: deviation beyond --tolerance {args.tolerance:g}', file=sys.stderr)
        return 1
    return 0


def _report(recorder, how):
    pose = recorder.poses[-1]
    values = ', '.join(f'{j}={x:.4f}' for j, x in zip(recorder.joint_names, pose.positions))
    print(f'{PROG}: pose {len(recorder.poses) - 1} ({how}): {values}', flush=True)


def split_ros_arguments(argv):
    """
    Return ``(argv without the ROS arguments, the arguments for rclpy.init)``.

    ``--ros-args ... [--]`` sections (``-p use_sim_time:=true``, remappings) are for rclpy:
    the command line parser never sees them, and rclpy gets the whole command line (it reads
    only those sections).
    """
    argv = list(argv)
    if '--ros-args' not in argv:
        return argv, [PROG] + argv
    from rclpy.utilities import remove_ros_args

    return remove_ros_args(args=[PROG] + argv)[1:], [PROG] + argv


def main(argv=None):
    own, ros_args = split_ros_arguments(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(own)
    args.ros_args = ros_args
    try:
        return args.run(args)
    except TrajectoryError as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    except OSError as error:   # e.g. --out in a missing directory
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
