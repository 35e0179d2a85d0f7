"""
``traj-demo [--out out/demo.png]``: the node and a simulated robot, three goals, one plot.

Runs in one process with its own rclpy context and an executor thread: the ``traj_node``
node (200 Hz, one-point JointTrajectory setpoints so accelerations are streamed too), the
simulated robot publishing ``joint_states``, and a recorder. It sends the goals of
``msg_examples/`` as a joint_trajectory_controller's clients do, through the
``~/follow_joint_trajectory`` action (control_msgs/action/FollowJointTrajectory), each with a
goal tolerance checked on the simulated robot's joint_states: a multi-point joint goal, a
timed goal, the multi-point goal again preempted half way by a retarget. Then it plots the
streamed setpoints (position, velocity, acceleration and the finite-difference jerk; goal times
dotted) and prints where the PNG is. Bounded: < 30 s.

``--bag DIR`` also records the run as ``traj-record`` does (:mod:`.record`): a rosbag2 mcap bag
of the setpoints, plans, statuses and joint_states, which ``traj-plan plot DIR`` draws and
:func:`.record.setpoint_trajectory` reads back. The setpoint publisher then keeps 1000
messages, so that the bag misses none on a busy machine.
"""

import argparse
import os
from pathlib import Path
import sys
import threading
import time
import uuid

import numpy as np
import yaml

from .cli import yaml_error_text, yaml_loader


def examples_folder():
    """msg_examples/ of the source tree, else of the installed package (share/traj_node)."""
    source = Path(__file__).resolve().parents[2] / 'msg_examples'
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('traj_node')) / 'msg_examples'
    except (ImportError, LookupError, ValueError):
        return source


EXAMPLES = examples_folder()
LIMITS = {'max_velocity': [1.0, 1.0, 1.5], 'max_acceleration': [4.0, 4.0, 6.0],
          'max_jerk': [40.0, 40.0, 60.0]}
RATE_HZ = 200.0
# Each demo goal succeeds once the simulated robot is this close to its end (rad).
GOAL_TOLERANCE = 0.01


# The msg_examples/ goals :meth:`Demo.run` sends.
GOALS = ('joint_goal_multi', 'joint_goal_timed', 'joint_goal_retarget')


def check_examples(folder):
    """
    Check ``folder`` holds the demo's goals (:data:`GOALS`), each a readable JointTrajectory.

    :raises ValueError: one line naming the folder or file and what is wrong with it.
    """
    from ..ros.send import message_from_yaml

    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"--examples '{folder}' is not a folder (it holds the demo's goals: "
                         f"{', '.join(f'{name}.yaml' for name in GOALS)})")
    for name in GOALS:
        path = folder / f'{name}.yaml'
        try:
            message_from_yaml(yaml.load(path.read_text(), Loader=yaml_loader()))
        except (OSError, UnicodeDecodeError, yaml.YAMLError, ValueError, TypeError) as error:
            if isinstance(error, yaml.YAMLError):  # where and why, as traj-plan says it
                reason = 'not valid YAML' + yaml_error_text(error)
            else:
                reason = getattr(error, 'strerror', None) or str(error) or type(error).__name__
                reason = reason.splitlines()[0]
            raise ValueError(f"--examples: '{path}' cannot be used: {reason}") from None


class Demo:
    """The in-process ROS world of the demo; :meth:`run` sends the goals and records."""

    def __init__(self, examples, bag=None):
        import rclpy
        from rclpy.context import Context
        from rclpy.parameter import Parameter

        from ..ros.node import make_executor, TrajNode
        from ..ros.sim import SimulatedRobot

        self.examples = Path(examples)
        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        namespace = '/demo_' + uuid.uuid4().hex[:6]
        values = {'joint_names': ['j1', 'j2', 'j3'], 'control_rate': RATE_HZ,
                  'setpoint_type': 'joint_trajectory', 'initial_positions': [0.0, 0.0, 0.0],
                  **LIMITS}
        if bag is not None:
            values[f'qos_overrides.{namespace}/traj_node/setpoint.publisher.depth'] = 1000
        self.node = TrajNode(context=self.context, namespace=namespace, parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()])
        self.sim = SimulatedRobot.for_node(self.node)
        self.recorder = rclpy.create_node('demo_recorder', context=self.context,
                                          namespace=namespace)
        self.samples, self.statuses, self.lock = [], [], threading.Lock()
        self._subscribe()
        self.bag_node = self.bag_writer = None
        if bag is not None:
            from .record import make_recorder

            self.bag_node, self.bag_writer = make_recorder(
                bag, namespace + '/traj_node',
                self.node.resolve_topic_name(self.node.config.joint_states_topic),
                setpoint_type='joint_trajectory', context=self.context)
        # The executor traj_node itself spins (multi-threaded, see traj_node.ros.node).
        self.executor = make_executor(context=self.context)
        for node in (self.node, self.sim, self.recorder, self.bag_node):
            if node is not None:
                self.executor.add_node(node)
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self.done.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _subscribe(self):
        from diagnostic_msgs.msg import DiagnosticStatus
        from trajectory_msgs.msg import JointTrajectory

        from ..ros.conversions import stamp_seconds, status_values

        def on_setpoint(msg):
            point = msg.points[0]
            with self.lock:
                self.samples.append((stamp_seconds(msg.header.stamp), list(point.positions),
                                     list(point.velocities), list(point.accelerations)))

        def on_status(msg):
            with self.lock:
                self.statuses.append(status_values(msg))

        self.recorder.create_subscription(JointTrajectory, 'traj_node/setpoint', on_setpoint,
                                          1000)
        self.recorder.create_subscription(DiagnosticStatus, 'traj_node/status', on_status, 100)
        from control_msgs.action import FollowJointTrajectory
        from rclpy.action import ActionClient

        self.action = FollowJointTrajectory
        self.client = ActionClient(self.recorder, FollowJointTrajectory,
                                   'traj_node/follow_joint_trajectory')
        self.results = {}  # goal file name -> result future, in sending order

    def wait(self, condition, timeout, what):
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f'traj-demo: timed out waiting for {what}')
            time.sleep(0.005)

    def send(self, name):
        """
        Send msg_examples/``name``.yaml as a FollowJointTrajectory goal and return its verdict.

        The verdict is the goal's status on ~/status (accepted, with its planned duration, or
        rejected).
        """
        from control_msgs.msg import JointTolerance

        from ..ros.send import message_from_yaml

        trajectory, _ = message_from_yaml(
            yaml.load((self.examples / f'{name}.yaml').read_text(), Loader=yaml_loader()))
        goal = self.action.Goal(trajectory=trajectory, goal_tolerance=[
            JointTolerance(name=joint, position=GOAL_TOLERANCE) for joint in
            trajectory.joint_names])
        with self.lock:
            before = len(self.statuses)
        sent = self.client.send_goal_async(goal)
        self.wait(sent.done, 15.0, f'the goal response for {name}')
        if not sent.result().accepted:
            raise RuntimeError(f'traj-demo: {name} was rejected: see traj_node/status')
        self.results[name] = sent.result().get_result_async()

        def verdict():
            with self.lock:
                found = [s for s in self.statuses[before:]
                         if s['state'] in ('accepted', 'rejected')]
            return found[0] if found else None

        # The first goal also starts the planning worker: generous on a busy machine.
        self.wait(verdict, 15.0, f'the verdict on {name}')
        status = verdict()
        print(f"traj-demo: {name}: goal {status['goal_id']} {status['state']}"
              + (f" ({float(status['duration']):.2f} s)" if status['duration'] else '')
              + (f": {status['reason']}" if status['reason'] else ''))
        return status

    def wait_done(self, name, timeout=15.0):
        """Wait for the action result of the goal sent from ``name``; print it."""
        future = self.results[name]
        self.wait(future.done, timeout, f'the result of {name}')
        result = future.result().result
        print(f'traj-demo: {name}: result {result.error_code} ({result.error_string})')
        return result

    def run(self):
        """Send the three goals; returns the goal send times (ROS time, s)."""
        self.wait(lambda: self.client.server_is_ready() and self.samples, 5.0, 'the node')
        if self.bag_writer is not None:  # every goal's motion in the bag
            setpoints = self.node.resolve_topic_name('~/setpoint')
            self.wait(lambda: self.bag_writer.counts[setpoints] > 0, 5.0, 'the bag recorder')
        marks = []
        for name, retarget_after in (('joint_goal_multi', None), ('joint_goal_timed', None),
                                     ('joint_goal_multi', 0.8)):
            marks.append(self.now())
            status = self.send(name)
            if status['state'] != 'accepted':
                raise RuntimeError(f"traj-demo: {name} was rejected: {status['reason']}")
            if retarget_after is not None:
                time.sleep(retarget_after)  # the demo owns wall-clock pacing, not a test
                marks.append(self.now())
                self.send('joint_goal_retarget')
                self.wait_done(name)  # preempted: ends with the reason
                name = 'joint_goal_retarget'
            self.wait_done(name)
        # A little of the hold setpoint at the end: wait for the setpoints stamped 0.3 s after
        # the last goal ended to arrive (on a busy machine the recorder falls seconds behind
        # the stream; a fixed sleep would cut the recording short).
        hold_until = self.now() + 0.3
        self.wait(lambda: self._last_stamp() >= hold_until, 20.0, 'the hold setpoints')
        return marks

    def _last_stamp(self):
        with self.lock:
            return self.samples[-1][0] if self.samples else float('-inf')

    def now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def close(self):
        self.done.set()
        self.thread.join(5.0)
        self.executor.shutdown()  # after the spinning ended: running callbacks finish first
        if self.bag_writer is not None:
            self.bag_writer.close()
        for node in (self.node, self.sim, self.recorder, self.bag_node):
            if node is not None:
                node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)

    def recording(self, marks):
        with self.lock:
            t, p, v, a = (np.array(x, dtype=float) for x in zip(*self.samples))
        t0 = t[0]
        # Each setpoint is stamped with the time it is for, on the period grid (a skipped
        # deadline leaves a gap of whole periods): that is the commanded time line.
        times = np.round((t - t0) * RATE_HZ) / RATE_HZ
        steps = np.maximum(np.diff(times), 1.0 / RATE_HZ)[:, None]
        jerks = np.vstack([np.diff(a, axis=0) / steps, np.zeros((1, a.shape[1]))])
        return {'t': times, 'joint_names': ['j1', 'j2', 'j3'], 'positions': p,
                'velocities': v, 'accelerations': a, 'jerks': jerks,
                'waypoint_times': [m - t0 for m in marks], 'method': 'traj_node stream',
                'start_stamp': float(t0)}


def main(args=None):
    parser = argparse.ArgumentParser(prog='traj-demo', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--out', default='out/demo.png', help='PNG to write')
    parser.add_argument('--examples', default=str(EXAMPLES), help='msg_examples folder')
    parser.add_argument('--bag', default=None,
                        help='also record the run into this new rosbag2 (mcap) directory')
    options = parser.parse_args(args)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    started = time.monotonic()
    if options.bag is not None and Path(options.bag).exists():
        print(f'traj-demo: {options.bag} exists: a bag is never written over', file=sys.stderr)
        return 2
    from .plot import check_plot_path
    from ..core import InvalidInputError

    out = Path(options.out)
    try:  # before the run, so that a bad --out or --examples costs nothing
        check_examples(options.examples)
        check_plot_path(out, '--out', folder=False)  # the format, before a folder is made
        out.parent.mkdir(parents=True, exist_ok=True)
        check_plot_path(out, '--out')
    except OSError as error:  # the folder of --out cannot be made
        print(f"traj-demo: error: --out '{out}': {error.strerror or error}", file=sys.stderr)
        return 2
    except ValueError as error:  # InvalidInputError included
        print(f'traj-demo: error: {error}', file=sys.stderr)
        return 2
    demo = Demo(options.examples, bag=options.bag)
    try:
        marks = demo.run()
        data = demo.recording(marks)
        overruns = demo.node.streamer.overruns
    except (TimeoutError, RuntimeError) as error:
        print(error, file=sys.stderr)
        return 1
    finally:
        demo.close()
    from .plot import plot_trajectory

    try:
        plot_trajectory(data, str(out), limits=LIMITS, option='--out',
                        title='traj-demo: multi-point, timed, retarget mid-motion (streamed '
                              f'setpoints at {RATE_HZ:g} Hz)')
    except InvalidInputError as error:  # e.g. no permission to write there
        print(f'traj-demo: error: {error}', file=sys.stderr)
        return 2
    print(f"traj-demo: {len(data['t'])} setpoints, {overruns} overruns, "
          f'{time.monotonic() - started:.1f} s; plot written to {out.resolve()}')
    if options.bag is not None:
        print(f'traj-demo: bag written to {Path(options.bag).resolve()} '
              f'(traj-plan plot {options.bag})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
