"""
Reliability of the node under load (a script, not a test): bench/bench_reliability.py.

The node runs as the ``traj_node`` console script in its own process (6 joints, 500 Hz,
limits v 2, a 5, j 50, ruckig), in a namespace of its own. A recorder process
(:mod:`reliability_recorder`) records every setpoint (arrival time, header.stamp, DDS
publication sequence number) and every status; this process is the driver: it sends goals,
calls ~/stop and ~/pause, publishes joint_states where a scenario fakes the robot, signals the
node and samples its memory. With ``--robot process`` (the default) a simulated robot
(``traj_node sim``) runs in a third process and publishes joint_states; ``--robot node`` uses
the node's own ``simulate`` parameter instead (in-process: its callbacks share the node's
process and interpreter lock).

Scenarios (``--scenarios``, groups or single names):

- ``fuzz``: seeded goals, mostly malformed (NaN, inf, wrong lengths, unknown and duplicate
  joints, non-increasing times, nanosec >= 1e9, 1e5 and 1e300, empty and too many points),
  some valid, at a bounded rate;
- ``storm`` (``storm_100``, ``storm_200``, ``storm_cartesian``): untimed valid goals (uniform
  +-2 rad) at 100 and 200 goals/s, and Cartesian goals on the shipped 6-DoF arm;
- ``big`` (``big_joint``, ``big_cartesian``): an untimed 1000-point goal and a 2000-pose
  Cartesian goal, each sent while moving;
- ``faults``: joint_states that are stale, NaN, absurd (1e300, 1e9) or jumping, published by
  the driver (no simulated robot); ~/stop and ~/pause at 50 Hz; a stop while a big goal is
  planned; SIGTERM mid-motion; the recorder killed and restarted;
- ``soak``: mixed load for ``--soak-minutes``, the node's RSS sampled from /proc;
- ``memory`` (``cartesian_memory``): 400 one-pose Cartesian goals planned one after another,
  the node's RSS read after each.

Figures per scenario (a markdown table): setpoints recorded, published rate (count / window /
rate), largest gap between consecutive setpoints (header.stamp, and arrival), DDS sequence
numbers missed, the largest position step over v_max dt (dt the stamp difference, and the
nominal period T) and velocity step over a_max T, goals sent against goal ids with exactly one
first and one final status, node CPU. Then each target with its figure, met or NOT met. The
gaps above the target are also sorted into host pauses and the rest: on a virtual machine the
hypervisor can stop every CPU at once (steal time, sampled from /proc/stat by a thread of this
process), and a gap while it does is the host's, not the node's (:func:`gaps_in_host_pauses`);
the raw figure and its verdict stay as measured. The script makes no assertions and exits 0;
``test/test_reliability.py`` asserts the targets on the ``--quick`` version of a few scenarios
through the same functions.
"""

import argparse
import json
import math
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid

import numpy as np

BENCH_DIR = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH_DIR))
from reliability_recorder import read_setpoints, StatusTail  # noqa: E402

ROOT = BENCH_DIR.parent
JOINTS = [f'j{i}' for i in range(1, 7)]
RATE_HZ = 500.0
V_MAX, A_MAX, J_MAX = 2.0, 5.0, 50.0
# Parameters every node under test gets on top of the harness's (``--realtime-priority``).
NODE_PARAMETERS = {}
# Environment variables of the node's process alone (--node-env), e.g. its DDS transports.
NODE_ENV = {}
# The steal sampler of a run of main() (a HostSteal); empty when the functions run from tests.
HOST_STEAL = []
ARM_URDF = ROOT / 'urdf' / 'arm6.urdf'
ARM_JOINTS = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
              'wrist_2_joint', 'wrist_3_joint']
ARM_START = [0.0, -1.2, 1.5, -1.87, -1.5708, 0.0]

# A goal's life: its verdict (or, for one never planned, its only status), and its end.
FIRST_STATES = ('accepted', 'rejected')
FINAL_STATES = ('succeeded', 'preempted', 'stopped', 'rejected', 'superseded', 'aborted',
                'canceled')
NEVER_PLANNED_STATES = ('stopped', 'superseded', 'canceled', 'aborted')

# Targets.
STEP_TOLERANCE = 1e-6       # relative, on the step ratios (rounding of the stream's floats)
STAMP_SLACK_S = 1e-6        # added to a header.stamp difference (see stream_figures)
MIN_RATE_PCT = 99.0
MAX_GAP_PERIODS = 5.0
# A gap of 5 periods is within the target: header.stamp carries ROS time as float seconds on
# the node's side, so 10 ms between two stamps reads 10.000128 or 9.999872 ms here. The
# tolerance is STAMP_SLACK_S, in periods of the bench's rate.
GAP_TOLERANCE_PERIODS = STAMP_SLACK_S * RATE_HZ
GAP_LIMIT_PERIODS = MAX_GAP_PERIODS + GAP_TOLERANCE_PERIODS  # a gap above this misses it
# Host pauses: a gap counts as one when, from the setpoint before it to the one after, every
# CPU's steal time (/proc/stat) rose by at least one clock tick (10 ms at USER_HZ 100).
STEAL_SAMPLE_S = 0.005
STEAL_MARGIN_NS = 15_000_000    # the window of a gap, widened by this on each side
ABSURD_BOUND = 1e3          # no goal of the suite goes near this (rad)
MAX_RSS_SLOPE_MB_H = 5.0
MIN_SOAK_MINUTES = 5.0      # a shorter soak prints its slope but is not judged
# Cartesian goals one after another: the node's RSS grows less than this over the second half
# of them (it levels off); fewer goals than the minimum print the figure but are not judged.
MAX_RSS_GROWTH_MB_PER_100 = 5.0
MIN_MEMORY_GOALS = 100

# Safety nets (deadlines of the waits); the waits end as soon as their condition holds.
START_TIMEOUT_S = 60.0
VERDICT_TIMEOUT_S = 30.0
SETTLE_TIMEOUT_S = 20.0
QUIET_S = 1.0               # no new status for this long: the node has handled what it got
POLL_S = 0.02
# The unit of /proc's CPU times (user, system, steal): clock ticks per second (USER_HZ).
CLOCK_TICKS_PER_S = os.sysconf('SC_CLK_TCK')


def sleep_until(deadline):
    """Sleep to an absolute time.monotonic() deadline (no busy wait)."""
    delay = deadline - time.monotonic()
    if delay > 0:
        time.sleep(delay)


def wait_for(condition, timeout, poll=POLL_S):
    """Poll ``condition`` every ``poll`` s until it holds (True) or ``timeout`` s pass (False)."""
    deadline = time.monotonic() + timeout
    while True:
        if condition():
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(poll)


def console_script():
    """
    Return the traj_node console script beside this interpreter, else on PATH.

    None when absent.
    """
    beside = Path(sys.executable).parent / 'traj_node'
    return str(beside) if beside.is_file() else shutil.which('traj_node')


def _proc_stat(pid):
    """Return the fields of /proc/<pid>/stat after the command name, None when gone."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii', errors='replace') as handle:
            return handle.read().rsplit(')', 1)[1].split()
    except (OSError, IndexError):
        return None


def proc_tree(pid):
    """``pid`` and its live descendants (the node plans in worker processes of its own)."""
    children = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            fields = _proc_stat(entry)
            if fields is not None:
                children.setdefault(int(fields[1]), []).append(int(entry))
    tree, todo = [], [pid]
    while todo:
        current = todo.pop()
        tree.append(current)
        todo.extend(children.get(current, []))
    return tree


def proc_rss_mb(pid):
    """Resident set size (MB) of process ``pid`` from /proc/<pid>/status, None when gone."""
    try:
        with open(f'/proc/{pid}/status', encoding='ascii') as handle:
            for line in handle:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def proc_tree_rss_mb(pid):
    """
    Return the RSS (MB) summed over ``pid`` and its live descendants.

    Shared pages are counted in each; None when ``pid`` is gone.
    """
    if proc_rss_mb(pid) is None:
        return None
    return sum(proc_rss_mb(p) or 0.0 for p in proc_tree(pid))


def proc_cpu_s(pid, tree=False):
    """
    Return the user + system CPU seconds of process ``pid`` (all its threads), None when gone.

    With ``tree``: also its live descendants and the children they (and it) have reaped.
    """
    fields = _proc_stat(pid)
    if fields is None:
        return None
    if not tree:
        return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_PER_S
    total = 0
    for member in proc_tree(pid):
        fields = _proc_stat(member)
        if fields is not None:
            total += sum(int(x) for x in fields[11:15])
    return total / CLOCK_TICKS_PER_S


# -- the processes -----------------------------------------------------------------------------
class Harness:
    """
    One node under test with its recorder, optional simulated robot and the driver.

    ``robot``: "process" (``traj_node sim`` in its own process), "node" (the node's
    ``simulate`` parameter) or "none" (nothing publishes joint_states unless the scenario
    does). ``cartesian``: the node gets the shipped 6-DoF arm model and its joint names.
    Use as a context manager; :meth:`close` ends every process it started.
    """

    def __init__(self, workdir, robot='process', cartesian=False, rate=RATE_HZ, extra=None):
        self.workdir = Path(workdir)
        self.namespace = '/rel_' + uuid.uuid4().hex[:8]
        self.tag = self.namespace[1:]
        self.rate = float(rate)
        self.period = 1.0 / self.rate
        self.cartesian = cartesian
        self.joints = list(ARM_JOINTS if cartesian else JOINTS)
        self.initial = list(ARM_START if cartesian else [0.0] * 6)
        self.robot = robot
        self.v_max = np.full(6, V_MAX)
        self.a_max = np.full(6, A_MAX)
        self.processes = []
        self.recorders = []
        self.driver = None
        self.node = None
        self.notes = []
        params = {
            'joint_names': self.joints, 'control_rate': self.rate, 'max_velocity': [V_MAX],
            'max_acceleration': [A_MAX], 'max_jerk': [J_MAX],
            'initial_positions': [float(x) for x in self.initial],
            'setpoint_type': 'joint_state', 'method': 'ruckig',
            'simulate': robot == 'node', 'publish_trajectory': True,
        }
        if cartesian:
            # Stretched rather than refused: many close poses make time laws a little over
            # the jerk limit, and the Cartesian rows are about load, not about that refusal.
            params.update(robot_description=ARM_URDF.read_text(encoding='utf-8'),
                          base_link='base_link', tip_link='tool0',
                          scale_infeasible_timing=True)
        params.update(NODE_PARAMETERS)
        params.update(extra or {})
        sim = {'joint_names': self.joints, 'rate': 200.0,
               'initial_positions': [float(x) for x in self.initial]}
        self.params_file = self.workdir / f'{self.tag}.params.yaml'
        # JSON is YAML: every value keeps its type (floats stay DOUBLE, the URDF one string).
        self.params_file.write_text(
            f'{self.namespace}/traj_node:\n  ros__parameters:\n'
            + ''.join(f'    {key}: {json.dumps(value)}\n' for key, value in params.items())
            + f'{self.namespace}/traj_sim:\n  ros__parameters:\n'
            + ''.join(f'    {key}: {json.dumps(value)}\n' for key, value in sim.items()),
            encoding='utf-8')

    # -- lifecycle --------------------------------------------------------------------------
    def __enter__(self):
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()

    def _command(self, *args):
        script = console_script()
        base = [script] if script else [sys.executable, '-m', 'traj_node.ros.node']
        return base + list(args) + ['--ros-args', '-r', f'__ns:={self.namespace}',
                                    '--params-file', str(self.params_file)]

    def start(self):
        self.node_log = self.workdir / f'{self.tag}.node.log'
        self.node = subprocess.Popen(self._command(), stdout=open(self.node_log, 'w'),
                                     stderr=subprocess.STDOUT, cwd=self.workdir,
                                     env={**os.environ, **NODE_ENV})
        self.processes.append(self.node)
        if self.robot == 'process':
            log = open(self.workdir / f'{self.tag}.sim.log', 'w')
            self.processes.append(subprocess.Popen(self._command('sim'), stdout=log,
                                                   stderr=subprocess.STDOUT, cwd=self.workdir))
        self.start_recorder()
        self.driver = Driver(self.namespace, self.joints)
        streaming = f'streaming {len(self.joints)} joints'
        ok = wait_for(lambda: streaming in self.node_log.read_text(errors='replace')
                      or self.node.poll() is not None, START_TIMEOUT_S, poll=0.05)
        if not ok or self.node.poll() is not None:
            raise RuntimeError(f'the node did not start:\n{self.node_log.read_text()[-2000:]}')
        self.wait_recorder()
        if not self.driver.wait_matched(START_TIMEOUT_S):
            raise RuntimeError("the driver never matched the node's goal topics and services")
        if self.robot != 'none':
            # The simulated robot's joint_states have reached the node once the stream holds
            # still at its start: wait for the first setpoints.
            wait_for(lambda: len(self.setpoints()) > 10, START_TIMEOUT_S)

    def start_recorder(self):
        prefix = str(self.workdir / f'{self.tag}.rec{len(self.recorders)}')
        log = open(prefix + '.log', 'w')
        process = subprocess.Popen(
            [sys.executable, str(BENCH_DIR / 'reliability_recorder.py'), '--namespace',
             self.namespace, '--joints', str(len(self.joints)), '--out', prefix],
            stdout=log, stderr=subprocess.STDOUT, cwd=self.workdir)
        self.recorders.append((process, prefix, StatusTail(prefix)))
        return process

    def wait_recorder(self):
        process, prefix, _ = self.recorders[-1]
        if not wait_for(lambda: os.path.exists(prefix + '.ready') or process.poll() is not None,
                        START_TIMEOUT_S, poll=0.05) or process.poll() is not None:
            raise RuntimeError(f"the recorder did not start:\n{Path(prefix + '.log').read_text()}")

    def terminate_node(self, timeout=15.0):
        """SIGTERM the node; (seconds to exit, exit status or None if it had to be killed)."""
        if self.node.poll() is not None:
            return 0.0, self.node.returncode
        sent = time.monotonic()
        self.node.send_signal(signal.SIGTERM)
        try:
            code = self.node.wait(timeout)
        except subprocess.TimeoutExpired:
            self.node.kill()
            self.node.wait()
            code = None
        return time.monotonic() - sent, code

    def close(self):
        if self.driver is not None:
            self.driver.close()
            self.driver = None
        if self.node is not None and self.node.poll() is None:
            self.terminate_node()
        for process, _, _ in self.recorders:
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in self.processes + [p for p, _, _ in self.recorders]:
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()

    # -- what the recorder saw --------------------------------------------------------------
    def setpoints(self, recorder=-1):
        return read_setpoints(self.recorders[recorder][1], len(self.joints))

    def last_setpoint(self):
        """Return the last recorded setpoint record (None before any), read from the file's end."""
        prefix = self.recorders[-1][1]
        from reliability_recorder import setpoint_dtype

        size = setpoint_dtype(len(self.joints)).itemsize
        try:
            count = os.path.getsize(prefix + '.setpoints') // size
        except OSError:
            return None
        records = read_setpoints(prefix, len(self.joints), max(count - 1, 0))
        return records[-1] if len(records) else None

    def statuses(self):
        """Every status the current recorder has seen (polled now)."""
        tail = self.recorders[-1][2]
        tail.poll()
        return tail.statuses

    def max_goal_id(self):
        ids = [int(s['id']) for s in self.statuses() if s['id'].isdigit()]
        return max(ids, default=0)

    def status_of(self, goal_id, states):
        """Return the first status of ``goal_id`` in ``states``, or None."""
        return next((s for s in self.statuses() if s['id'] == str(goal_id)
                     and s['state'] in states), None)

    def wait_status(self, goal_id, states, timeout=VERDICT_TIMEOUT_S):
        found = []
        wait_for(lambda: found.append(self.status_of(goal_id, states)) or found[-1], timeout)
        return found[-1]

    def at_rest(self):
        last = self.last_setpoint()
        return last is not None and float(np.abs(last['velocity']).max()) == 0.0

    def wait_first_statuses(self, base_id, sent, timeout=SETTLE_TIMEOUT_S):
        """
        Wait until each of the ``sent`` ids above ``base_id`` has a status.

        Returns whether they all got one within ``timeout``.
        """
        def taken():
            return len({s['id'] for s in self.statuses() if is_goal_after(s, base_id)}) >= sent

        return wait_for(taken, timeout, poll=0.05)

    def settle(self, base_id, sent, timeout=SETTLE_TIMEOUT_S, stop_after=True):
        """
        Wait until the node has handled every goal it got.

        Handled: each id above ``base_id`` has a final status and either all ``sent`` ids are
        seen or nothing new came for :data:`QUIET_S`. If that takes longer than ``timeout``,
        call ~/stop and wait again (the long motions of 1e5-rad fuzz goals). Returns whether
        it settled by itself.
        """
        def settled():
            statuses = self.statuses()
            ids = {s['id'] for s in statuses if is_goal_after(s, base_id)}
            finals = {s['id'] for s in statuses if s['state'] in FINAL_STATES}
            quiet = not statuses or time.monotonic_ns() - statuses[-1]['t'] > QUIET_S * 1e9
            return ids <= finals and (len(ids) >= sent or quiet)

        if wait_for(settled, timeout, poll=0.05):
            return True
        if stop_after:
            self.driver.stop()
            wait_for(settled, 5.0, poll=0.05)
        return False


class Driver:
    """
    The driver's rclpy node (its own context).

    It has the goal publishers, the joint_states publisher, the ~/stop and ~/pause clients.
    Publishers are deep so that a goal lost is lost in the node.
    """

    def __init__(self, namespace, joints):
        from geometry_msgs.msg import PoseArray
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_srvs.srv import SetBool, Trigger
        from trajectory_msgs.msg import JointTrajectory

        self.rclpy = rclpy
        self.joints = joints
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('rel_driver', namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.goal_pub = self.node.create_publisher(JointTrajectory, 'traj_node/joint_goal', deep)
        self.cartesian_pub = self.node.create_publisher(PoseArray, 'traj_node/cartesian_goal',
                                                        deep)
        self.joint_states_pub = self.node.create_publisher(JointState, 'joint_states', 100)
        self.stop_client = self.node.create_client(Trigger, 'traj_node/stop')
        self.pause_client = self.node.create_client(SetBool, 'traj_node/pause')
        self.Trigger, self.SetBool = Trigger, SetBool

    def wait_matched(self, timeout):
        def matched():
            self.executor.spin_once(timeout_sec=0.01)
            return (self.goal_pub.get_subscription_count() > 0
                    and self.cartesian_pub.get_subscription_count() > 0
                    and self.stop_client.service_is_ready()
                    and self.pause_client.service_is_ready())

        return wait_for(matched, timeout, poll=0.0)

    def wait_joint_states_matched(self, timeout=10.0):
        return wait_for(lambda: self.joint_states_pub.get_subscription_count() > 0, timeout)

    def publish_goal(self, msg):
        self.goal_pub.publish(msg)
        return time.monotonic_ns()

    def publish_cartesian(self, msg):
        self.cartesian_pub.publish(msg)
        return time.monotonic_ns()

    def _call(self, client, request, timeout):
        """(response or None, monotonic ns sent, monotonic ns answered)."""
        sent = time.monotonic_ns()
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(deadline - time.monotonic(), 0)))
        answered = time.monotonic_ns()
        if not future.done():
            client.remove_pending_request(future)
            return None, sent, answered
        return future.result(), sent, answered

    def stop(self, timeout=2.0):
        return self._call(self.stop_client, self.Trigger.Request(), timeout)

    def pause(self, data, timeout=2.0):
        return self._call(self.pause_client, self.SetBool.Request(data=bool(data)), timeout)

    def publish_joint_states(self, positions, stamp_offset_s=0.0):
        from sensor_msgs.msg import JointState

        msg = JointState(name=list(self.joints), position=[float(p) for p in positions])
        ns = self.node.get_clock().now().nanoseconds + int(stamp_offset_s * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(max(ns, 0), 1_000_000_000)
        self.joint_states_pub.publish(msg)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


# -- messages ----------------------------------------------------------------------------------
def joint_goal(names, points, times=None, velocities=None, accelerations=None, stamp_ns=None):
    """
    Build a JointTrajectory from plain lists; ``times`` (s) per point, or None for all zero.

    Values are passed as they are (NaN and inf included): the fuzz needs them.
    """
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(names))
    for k, positions in enumerate(points):
        point = JointTrajectoryPoint(positions=[float(p) for p in positions])
        if velocities is not None:
            point.velocities = [float(v) for v in velocities[k]]
        if accelerations is not None:
            point.accelerations = [float(a) for a in accelerations[k]]
        if times is not None:
            t = times[k]
            if isinstance(t, tuple):  # (sec, nanosec) as given, unnormalised ones too
                point.time_from_start.sec, point.time_from_start.nanosec = t
            else:
                ns = int(round(t * 1e9))
                point.time_from_start.sec, point.time_from_start.nanosec = divmod(
                    ns, 1_000_000_000)
        msg.points.append(point)
    if stamp_ns is not None:
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_ns
    return msg


def random_goal(rng, names, spread=2.0):
    """Return an untimed one-point goal, every joint uniform in +-``spread`` rad."""
    return joint_goal(names, [rng.uniform(-spread, spread, len(names))])


def pose_array(positions, quaternion):
    """
    Build a PoseArray in base_link: one pose per row of ``positions`` (M, 3).

    Every pose has the one orientation ``quaternion``.
    """
    from geometry_msgs.msg import Pose, PoseArray

    msg = PoseArray()
    msg.header.frame_id = 'base_link'
    for p in positions:
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = (float(x) for x in p)
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = (float(x) for x in quaternion)
        msg.poses.append(pose)
    return msg


def arm_start_pose():
    """
    Return the tool position (3,) and quaternion (4,) of the arm at :data:`ARM_START`.

    By forward kinematics of the shipped model, through the package's own chain.
    """
    from traj_node.cartesian import poses
    from traj_node.cartesian.chain import KinematicChain

    chain = KinematicChain.from_urdf(str(ARM_URDF), 'base_link', 'tool0')
    position, quaternion = poses.pose(chain.forward(np.array(ARM_START)))
    return np.asarray(position), np.asarray(quaternion)


FUZZ_KINDS = {  # kind -> weight; about one goal in eight is valid
    'valid_untimed': 8, 'valid_timed': 3, 'valid_subset': 2,
    'nan_position': 4, 'inf_position': 4, 'nan_velocity': 3, 'inf_acceleration': 3,
    'short_positions': 4, 'long_positions': 4, 'short_velocities': 3,
    'unknown_joint': 4, 'duplicate_joint': 4, 'empty_names': 3, 'empty_points': 3,
    'empty_positions': 3, 'non_increasing_times': 5, 'far_start_point': 3, 'negative_time': 4,
    'nanosec_overflow': 4, 'stamp_nanosec_overflow': 3, 'huge_1e5': 3, 'huge_1e300': 4,
    'far_future_stamp': 2, 'too_many_points': 1, 'many_points_valid': 1,
}


def fuzz_goal(rng, names, max_points=10000, cache=None):
    """One seeded fuzz goal: ``(kind, JointTrajectory)`` (see :data:`FUZZ_KINDS`)."""
    kinds = list(FUZZ_KINDS)
    weights = np.array([FUZZ_KINDS[k] for k in kinds], dtype=float)
    kind = kinds[rng.choice(len(kinds), p=weights / weights.sum())]
    n = len(names)
    count = int(rng.integers(1, 4))
    points = rng.uniform(-2.0, 2.0, (count, n))
    times = list(np.cumsum(rng.uniform(2.0, 3.0, count)))
    if kind == 'valid_untimed':
        return kind, joint_goal(names, points)
    if kind == 'valid_timed':
        return kind, joint_goal(names, points, times)
    if kind == 'valid_subset':
        subset = sorted(rng.choice(n, int(rng.integers(1, n)), replace=False).tolist())
        return kind, joint_goal([names[j] for j in subset], points[:, subset])
    if kind in ('nan_position', 'inf_position', 'huge_1e5', 'huge_1e300'):
        value = {'nan_position': np.nan, 'inf_position': -np.inf, 'huge_1e5': 1e5,
                 'huge_1e300': 1e300}[kind]
        points[int(rng.integers(count)), int(rng.integers(n))] = value
        return kind, joint_goal(names, points)
    if kind == 'nan_velocity':
        velocities = np.zeros((count, n))
        velocities[-1, int(rng.integers(n))] = np.nan
        return kind, joint_goal(names, points, velocities=velocities)
    if kind == 'inf_acceleration':
        accelerations = np.zeros((count, n))
        accelerations[0, int(rng.integers(n))] = np.inf
        return kind, joint_goal(names, points, accelerations=accelerations)
    if kind == 'short_positions':
        return kind, joint_goal(names, points[:, :int(rng.integers(0, n))])
    if kind == 'long_positions':
        return kind, joint_goal(names, np.hstack([points, points[:, :2]]))
    if kind == 'short_velocities':
        return kind, joint_goal(names, points, velocities=np.zeros((count, n - 1)))
    if kind == 'unknown_joint':
        bad = list(names)
        bad[int(rng.integers(n))] = 'no_such_joint'
        return kind, joint_goal(bad, points)
    if kind == 'duplicate_joint':
        bad = list(names)
        bad[-1] = bad[0]
        return kind, joint_goal(bad, points)
    if kind == 'empty_names':
        return kind, joint_goal([], points)
    if kind == 'empty_points':
        return kind, joint_goal(names, [])
    if kind == 'empty_positions':
        return kind, joint_goal(names, [[]] * count)
    if kind == 'non_increasing_times':
        bad = [2.0] * max(count, 2)
        return kind, joint_goal(names, rng.uniform(-2, 2, (len(bad), n)), bad)
    if kind == 'far_start_point':  # a point at time_from_start 0 is the start state
        return kind, joint_goal(names, rng.uniform(-2, 2, (2, n)), [0.0, 2.0])
    if kind == 'negative_time':
        return kind, joint_goal(names, points, [(-1, 0)] + [(5 + k, 0) for k in range(count - 1)])
    if kind == 'nanosec_overflow':  # nanosec >= 1e9: not a normalised Duration
        return kind, joint_goal(names, points, [(2 * k + 2, 1_500_000_000)
                                                for k in range(count)])
    if kind == 'stamp_nanosec_overflow':
        return kind, joint_goal(names, points, stamp_ns=(1, 2_000_000_000))
    if kind == 'far_future_stamp':
        return kind, joint_goal(names, points, stamp_ns=(2_000_000_000, 0))
    cache = {} if cache is None else cache
    if kind == 'too_many_points':
        if 'too_many' not in cache:
            cache['too_many'] = joint_goal(names, np.zeros((max_points + 1, n)))
        return kind, cache['too_many']
    if 'many_valid' not in cache:  # 50 points near each other: a valid via goal
        cache['many_valid'] = joint_goal(names, np.cumsum(
            np.random.default_rng(7).uniform(-0.05, 0.05, (50, n)), axis=0))
    return kind, cache['many_valid']


# -- host pauses ---------------------------------------------------------------------------------
def read_steal():
    """
    Return every CPU's steal time from /proc/stat, ns (the 8th field after the CPU's name).

    Steal is the time the hypervisor ran something else while this CPU had work: the whole
    virtual machine stands still then, the node, the recorder and the kernel's timers alike.
    An empty array on a kernel without the field.
    """
    tick_ns = 1e9 / CLOCK_TICKS_PER_S
    values = []
    with open('/proc/stat', encoding='ascii') as handle:
        for line in handle:
            fields = line.split()
            if not fields or not fields[0].startswith('cpu'):
                break
            if fields[0] != 'cpu' and len(fields) > 8:
                values.append(int(fields[8]) * tick_ns)
    return np.array(values)


class HostSteal:
    """
    Every CPU's steal time sampled every :data:`STEAL_SAMPLE_S` by a thread of this process.

    :meth:`samples` returns ``(times_ns (S,), steal_ns (S, cpus))``, monotonic clock. On a
    machine that is not virtual (or not oversubscribed) the steal stays 0.
    """

    def __init__(self, period_s=STEAL_SAMPLE_S):
        self.period_s = period_s
        self._times, self._steal = [], []
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name='host_steal', daemon=True)

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._done.set()
        self._thread.join()

    def _run(self):
        while True:
            steal = read_steal()
            with self._lock:
                self._times.append(time.monotonic_ns())
                self._steal.append(steal)
            if self._done.wait(self.period_s):
                return

    def samples(self):
        with self._lock:
            return np.array(self._times, dtype=np.int64), np.array(self._steal)


def host_steal():
    """Return the samples of this run's steal sampler, None when none runs (tests)."""
    return HOST_STEAL[0].samples() if HOST_STEAL else None


def steal_between(steal, start_ns, end_ns):
    """
    Return every CPU's steal time during [start_ns, end_ns] (monotonic), ns: (cpus,).

    ``steal`` is :meth:`HostSteal.samples`; the steal from the last sample at or before
    ``start_ns`` to the first at or after ``end_ns``. None when the samples do not bracket
    the window.
    """
    times, values = steal
    if len(times) < 2 or values.ndim != 2 or values.shape[1] == 0:
        return None
    first = int(np.searchsorted(times, start_ns, side='right')) - 1
    last = int(np.searchsorted(times, end_ns, side='left'))
    if first < 0 or last >= len(times):
        return None
    return values[last] - values[first]


def paused_by_host(steal, start_ns, end_ns, tick_ns=None):
    """
    Return whether the host paused every CPU during [start_ns, end_ns] (monotonic ns).

    True when the steal time of every CPU (:func:`steal_between`) rose by at least one clock
    tick, the unit /proc/stat counts in; False too when the samples do not bracket the window.
    """
    tick_ns = 1e9 / CLOCK_TICKS_PER_S if tick_ns is None else tick_ns
    stolen = steal_between(steal, start_ns, end_ns)
    return stolen is not None and bool((stolen >= tick_ns - 1.0).all())


def gaps_in_host_pauses(records, period, steal, margin_ns=STEAL_MARGIN_NS):
    """
    Sort the gaps above :data:`MAX_GAP_PERIODS` of ``records`` into host pauses and the rest.

    A gap between setpoints k and k + 1, in stamps or in arrivals, is looked at from the
    arrival of setpoint k - 1 to that of k + 1, widened by ``margin_ns``: a setpoint held
    up after it was stamped arrives late (the gap is then in the arrivals of k - 1 and k),
    and the next one, stamped at its own time, shows it in the stamps of k and k + 1.

    Returns ``(count above, count in host pauses, largest stamp gap and largest arrival gap
    outside the pauses, periods)``.
    """
    arrival = records['arrival_ns']
    stamps = np.diff(records['stamp_ns']) * 1e-9 / period
    arrivals = np.diff(arrival) * 1e-9 / period
    over = np.flatnonzero((stamps > GAP_LIMIT_PERIODS) | (arrivals > GAP_LIMIT_PERIODS))
    paused = np.zeros(len(stamps), dtype=bool)
    for k in over:
        paused[k] = paused_by_host(steal, arrival[max(k - 1, 0)] - margin_ns,
                                   arrival[k + 1] + margin_ns)
    outside = ~paused
    return (len(over), int(paused.sum()),
            float(stamps[outside].max()) if outside.any() else 0.0,
            float(arrivals[outside].max()) if outside.any() else 0.0)


# -- figures -----------------------------------------------------------------------------------
def stream_figures(records, t0_ns, t1_ns, period, v_max, a_max, rate, steal=None):
    """
    Continuity and cadence of the setpoints that arrived in [t0_ns, t1_ns] (monotonic).

    Steps are between consecutive recorded setpoints: position step over v_max dt (dt their
    header.stamp difference, and the nominal period T), velocity step over a_max T (and over
    a_max dt). Gaps are in periods (stamps, and arrivals). ``seq_missing``: setpoints the node
    published (by DDS sequence number) that the recorder never got. With ``steal``
    (:meth:`HostSteal.samples`), the gaps above the target are also sorted into host pauses
    and the rest (:func:`gaps_in_host_pauses`).
    """
    inside = records[(records['arrival_ns'] >= t0_ns) & (records['arrival_ns'] <= t1_ns)]
    window_s = (t1_ns - t0_ns) * 1e-9
    result = {'setpoints': int(len(inside)), 'window_s': window_s,
              'rate_pct': 100.0 * len(inside) / (window_s * rate) if window_s > 0 else math.nan}
    position = inside['position']
    velocity = inside['velocity']
    finite = np.isfinite(position).all(axis=1) & np.isfinite(velocity).all(axis=1)
    result['nonfinite'] = int((~finite).sum())
    result['max_abs_position'] = float(np.nanmax(np.abs(np.where(
        np.isfinite(position), position, np.nan)))) if finite.any() else math.nan
    if len(inside) < 2:
        result.update(pos_step_stamp=math.nan, pos_step_nominal=math.nan,
                      vel_step_nominal=math.nan, vel_step_stamp=math.nan,
                      gap_stamp=math.nan, gap_arrival=math.nan, seq_missing=0, seq_gaps=0)
        return result
    dt = np.diff(inside['stamp_ns']) * 1e-9
    with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
        dp = np.abs(np.diff(position, axis=0))
        dv = np.abs(np.diff(velocity, axis=0))
        pos_nominal = (dp / (v_max * period)).max(axis=1)
        vel_nominal = (dv / (a_max * period)).max(axis=1)
        # Stamps carry ROS time as float seconds of the epoch on the node's side (a quantum of
        # 2**-22 s, 0.24 us): one microsecond of slack keeps that rounding from counting.
        safe_dt = np.where(dt > 0, dt + STAMP_SLACK_S, np.nan)[:, None]
        pos_stamp = (dp / (v_max * safe_dt)).max(axis=1)
        vel_stamp = (dv / (a_max * safe_dt)).max(axis=1)

    def worst(values):
        values = np.where(np.isnan(values), np.inf, values)  # a NaN step is the worst step
        return float(values.max())

    seq = inside['seq']
    known = seq >= 0
    jumps = np.diff(seq[known]) if known.sum() > 1 else np.zeros(0, dtype=np.int64)
    result.update(
        pos_step_nominal=worst(pos_nominal), vel_step_nominal=worst(vel_nominal),
        pos_step_stamp=worst(pos_stamp), vel_step_stamp=worst(vel_stamp),
        pos_step_count=int((np.nan_to_num(pos_nominal, nan=np.inf)
                            > 1 + STEP_TOLERANCE).sum()),
        vel_step_count=int((np.nan_to_num(vel_nominal, nan=np.inf)
                            > 1 + STEP_TOLERANCE).sum()),
        gap_stamp=float(dt.max() / period),
        gap_arrival=float(np.diff(inside['arrival_ns']).max() * 1e-9 / period),
        seq_missing=int(np.clip(jumps - 1, 0, None).sum()),
        seq_gaps=int((jumps > 1).sum()),
        seq_known=bool(known.any()),
    )
    if steal is not None:
        (result['gaps_over'], result['gaps_paused'], result['gap_stamp_unpaused'],
         result['gap_arrival_unpaused']) = gaps_in_host_pauses(inside, period, steal)
        stolen = steal_between(steal, t0_ns, t1_ns)
        result['steal_ms'] = None if stolen is None else float(stolen.max() * 1e-6)
    if result['pos_step_count']:
        k = int(np.argmax(np.nan_to_num(pos_nominal, nan=np.inf)))
        result['worst_step'] = {'from': position[k].round(6).tolist(),
                                'to': position[k + 1].round(6).tolist(),
                                'arrival_s': inside['arrival_ns'][k + 1] * 1e-9}
    return result


def is_goal_after(status, base_id):
    """Return whether ``status`` is of a goal numbered above ``base_id`` (ids not numbers: no)."""
    return status['id'].isdigit() and int(status['id']) > base_id


def goal_figures(statuses, base_id, sent):
    """
    Return the goal accounting for the ids above ``base_id``.

    ``sent`` against ids seen, ids with exactly one first status (accepted or rejected, or for
    a goal never planned its only status stopped/superseded) and ids with exactly one final
    status; ``status_seq_missing``: statuses published (DDS sequence number) that the
    recorder never got.
    """
    by_id = {}
    for status in statuses:
        if is_goal_after(status, base_id):
            by_id.setdefault(int(status['id']), []).append(status['state'])
    one_first = one_final = 0
    problems = []
    for goal_id, states in sorted(by_id.items()):
        firsts = sum(state in FIRST_STATES for state in states)
        if firsts == 0 and states[0] in NEVER_PLANNED_STATES:
            firsts = 1
        finals = sum(state in FINAL_STATES for state in states)
        one_first += firsts == 1
        one_final += finals == 1
        if firsts != 1 or finals != 1 or states[-1] not in FINAL_STATES:
            problems.append(f"{goal_id}: {' > '.join(states)}")
    seqs = np.array([s['seq'] for s in statuses if s['seq'] >= 0], dtype=np.int64)
    missing = int(np.clip(np.diff(seqs) - 1, 0, None).sum()) if len(seqs) > 1 else 0
    return {'sent': int(sent), 'seen': len(by_id), 'one_first': one_first,
            'one_final': one_final, 'problems': problems, 'status_seq_missing': missing,
            'max_id': max(by_id, default=base_id) - base_id}


class Scenario:
    """
    What one scenario measured.

    A name, stream figures (or several, per recorder), goal figures, extra figures and notes.
    Built by the ``run_*`` functions.
    """

    def __init__(self, name, harness):
        self.name = name
        self.harness = harness
        self.base_id = harness.max_goal_id() if harness is not None else 0
        self.sent = 0
        self.stream = None
        self.goals = None
        self.extra = {}
        self.notes = []
        self.cpu_pct = math.nan
        self._cpu = None

    def _helper_pids(self):
        """
        Return the pids of the measuring processes.

        The recorder, the simulated robot (if any) and this driver.
        """
        h = self.harness
        pids = {'recorder': h.recorders[-1][0].pid, 'driver': os.getpid()}
        if h.robot == 'process':
            pids['sim'] = h.processes[1].pid
        return pids

    def begin(self):
        """
        Start the loaded window.

        Returns its monotonic ns (and takes the CPU clocks of the node and of the measuring
        processes).
        """
        self._cpu = (proc_cpu_s(self.harness.node.pid, tree=True), time.monotonic(),
                     {name: proc_cpu_s(pid) for name, pid in self._helper_pids().items()})
        return time.monotonic_ns()

    def end_window(self, t0_ns, t1_ns=None, recorder=-1):
        """Stream figures of [t0_ns, t1_ns (now)] and the node's CPU over it."""
        h = self.harness
        t1_ns = t1_ns or time.monotonic_ns()
        if self._cpu is not None and self._cpu[0] is not None:
            wall = time.monotonic() - self._cpu[1]
            cpu = proc_cpu_s(h.node.pid, tree=True)
            if cpu is not None:
                self.cpu_pct = 100.0 * (cpu - self._cpu[0]) / wall
            helpers = {}
            for name, pid in self._helper_pids().items():
                now, before = proc_cpu_s(pid), self._cpu[2].get(name)
                if now is not None and before is not None:
                    helpers[name] = round(100.0 * (now - before) / wall)
            self.extra['helper_cpu_pct'] = helpers
        self.extra['load_average'] = os.getloadavg()[0]
        # Let the recorder flush what arrived up to t1.
        wait_for(lambda: (h.last_setpoint() is not None
                          and h.last_setpoint()['arrival_ns'] >= t1_ns), 1.0)
        self.stream = stream_figures(h.setpoints(recorder), t0_ns, t1_ns, h.period, h.v_max,
                                     h.a_max, h.rate, steal=host_steal())
        return self.stream

    def account(self):
        self.goals = goal_figures(self.harness.statuses(), self.base_id, self.sent)
        return self.goals


# -- scenarios ---------------------------------------------------------------------------------
def run_idle(workdir, duration=5.0, robot='process'):
    """No load: the stream at rest for ``duration`` s, the baseline of the other rows."""
    with Harness(workdir, robot=robot) as h:
        s = Scenario('idle', h)
        t0 = s.begin()
        time.sleep(duration)  # the window itself: nothing is awaited
        s.end_window(t0)
        return s


def run_fuzz(workdir, goals=10000, rate=100.0, seed=1, robot='process'):
    """``goals`` seeded fuzz goals at ``rate`` goals/s (see :func:`fuzz_goal`)."""
    rng = np.random.default_rng(seed)
    with Harness(workdir, robot=robot) as h:
        s = Scenario('fuzz', h)
        cache, kinds, kind_of = {}, {}, {}
        t0 = s.begin()
        start = time.monotonic()
        for k in range(goals):
            kind, msg = fuzz_goal(rng, h.joints, cache=cache)
            kinds[kind] = kinds.get(kind, 0) + 1
            kind_of[str(s.base_id + k + 1)] = kind  # the node numbers goals as they arrive
            sleep_until(start + k / rate)
            h.driver.publish_goal(msg)
            s.sent += 1
        s.end_window(t0)
        # Every goal is taken before the stop (one still in the intake at a stop ends stopped,
        # its message never read); then the stop ends whatever motion the last goals started.
        s.extra['all_taken'] = h.wait_first_statuses(s.base_id, s.sent)
        h.driver.stop()
        s.extra['settled'] = h.settle(s.base_id, s.sent)
        s.account()
        accepted = sum(st['state'] == 'accepted' for st in h.statuses())
        s.notes.append(f'{accepted} accepted of {s.sent} ({len(kinds)} kinds)')
        s.extra.update(kinds=kinds, kind_of=kind_of, node_alive=h.node.poll() is None)
        return s


def run_storm(workdir, rate=100.0, duration=60.0, seed=2, robot='process', cartesian=False):
    """
    Send untimed valid goals at ``rate`` goals/s for ``duration`` s.

    Joint goals uniform in +-2 rad, or (``cartesian``) one-pose Cartesian goals in a 12 cm box
    around the arm's start pose.
    """
    rng = np.random.default_rng(seed)
    name = 'storm_cartesian' if cartesian else f'storm_{rate:g}'
    with Harness(workdir, robot=robot, cartesian=cartesian) as h:
        s = Scenario(name, h)
        if cartesian:
            center, quaternion = arm_start_pose()
        count = int(round(rate * duration))
        t0 = s.begin()
        start = time.monotonic()
        for k in range(count):
            if cartesian:
                msg = pose_array([center + rng.uniform(-0.06, 0.06, 3)], quaternion)
            else:
                msg = random_goal(rng, h.joints)
            sleep_until(start + k / rate)
            (h.driver.publish_cartesian if cartesian else h.driver.publish_goal)(msg)
            s.sent += 1
        s.end_window(t0)
        s.extra['send_rate'] = s.sent / (time.monotonic() - start)
        s.extra['settled'] = h.settle(s.base_id, s.sent)
        s.account()
        return s


def start_long_motion(h, joint=None, amplitude=1.0, points=10):
    """
    Send an untimed long motion and wait until it executes.

    The goal goes through ``points`` waypoints alternating +-``amplitude`` (rad) around the
    start on ``joint`` (an index; None: every joint). Returns its goal id (or None if it never
    executed).
    """
    rows = []
    for k in range(points):
        row = np.array(h.initial, dtype=float)
        sign = 1 if k % 2 == 0 else -1
        if joint is None:
            row += sign * amplitude
        else:
            row[joint] += sign * amplitude
        rows.append(row)
    goal_id = h.max_goal_id() + 1
    h.driver.publish_goal(joint_goal(h.joints, rows))
    executing = h.wait_status(goal_id, ('executing',))
    return goal_id if executing else None


def run_big_plan(workdir, cartesian=False, points=None, robot='process', seed=3,
                 verdict_timeout=300.0):
    """
    Send a big goal while a long motion runs.

    The goal is an untimed ``points``-point joint goal (random walk, steps +-0.05 rad; default
    1000), or a Cartesian goal of ``points`` poses (default 2000) on a 5 cm circle, 1.6 mm
    apart. The window is from the send to its verdict (accepted or rejected).
    """
    rng = np.random.default_rng(seed)
    name = 'big_cartesian' if cartesian else 'big_joint'
    with Harness(workdir, robot=robot, cartesian=cartesian) as h:
        s = Scenario(name, h)
        if cartesian:
            points = points or 2000
            center, quaternion = arm_start_pose()
            angles = np.arange(1, points + 1) * 2 * np.pi / 200
            path = center + 0.05 * np.stack([np.cos(angles) - 1, np.sin(angles),
                                             np.zeros(points)], axis=1)
            msg = pose_array(path, quaternion)
            motion = start_long_motion(h, joint=5, amplitude=1.0, points=12)
        else:
            points = points or 1000
            walk = np.cumsum(rng.uniform(-0.05, 0.05, (points, 6)), axis=0)
            msg = joint_goal(h.joints, walk)
            motion = start_long_motion(h, amplitude=1.0, points=12)
        if motion is None:
            s.notes.append('the motion before the big goal never executed')
        goal_id = h.max_goal_id() + 1
        t0 = s.begin()
        (h.driver.publish_cartesian if cartesian else h.driver.publish_goal)(msg)
        s.sent = 1
        verdict = h.wait_status(goal_id, FIRST_STATES + NEVER_PLANNED_STATES, verdict_timeout)
        t1 = verdict['t'] if verdict else time.monotonic_ns()
        s.end_window(t0, t1)
        s.extra['verdict_s'] = (t1 - t0) * 1e-9
        s.extra['moving_at_send'] = motion is not None
        s.notes.append(f"{points}-{'pose' if cartesian else 'point'} goal: "
                       + (f"{verdict['state']} after {(t1 - t0) * 1e-9:.2f} s"
                          + (f" ({verdict['reason'][:90]})" if verdict['reason'] else '')
                          if verdict else f'no verdict within {verdict_timeout:g} s'))
        h.driver.stop()
        s.extra['settled'] = h.settle(goal_id - 2, 2)
        s.base_id = goal_id - 1  # the big goal alone is accounted (the motion before is not)
        s.account()
        return s


def run_joint_states_fault(workdir, kind, duration=6.0, seed=4):
    """
    Publish faulty joint_states of kind ``kind`` while goals alternate.

    joint_states from the driver (no simulated robot) at 100 Hz while goals alternate
    between +-0.3 rad every second (each starts at rest, where the node re-synchronises to the
    measured positions). The readings echo the last recorded setpoint (a robot that tracks
    within a recorder flush) with a fault:

    - ``stale``: 0.2 rad off on j1 and stamped 5 s in the past for the first half, then no
      joint_states at all;
    - ``nan``: j3 NaN (every other message +inf);
    - ``absurd``: j1 at 1e300 (every other message 1e9);
    - ``jumping``: j1 0.5 rad off in every other 100 ms.
    """
    del seed  # deterministic
    with Harness(workdir, robot='none') as h:
        s = Scenario(f'js_{kind}', h)
        if not h.driver.wait_joint_states_matched():
            s.notes.append('the node never subscribed joint_states')
        t0 = s.begin()
        start = time.monotonic()
        ticks = int(duration * 100)
        last = np.array(h.initial, dtype=float)
        for k in range(ticks):
            sleep_until(start + k / 100.0)
            if k % 100 == 55:  # mid-window of the jumping readings
                target = 0.3 if (k // 100) % 2 == 0 else -0.3
                h.driver.publish_goal(joint_goal(h.joints, [[target] * 6]))
                s.sent += 1
            if k % 10 == 0:
                record = h.last_setpoint()
                if record is not None and np.isfinite(record['position']).all() \
                        and np.abs(record['position']).max() < ABSURD_BOUND:
                    last = record['position'].copy()
            reading = last.copy()
            offset = 0.0
            if kind == 'stale':
                if k >= ticks // 2:
                    continue
                reading[0] += 0.2
                offset = -5.0
            elif kind == 'nan':
                reading[2] = np.nan if k % 2 == 0 else np.inf
            elif kind == 'absurd':
                reading[0] = 1e300 if k % 2 == 0 else 1e9
            elif kind == 'jumping':
                if (k // 10) % 2 == 1:
                    reading[0] += 0.5
            h.driver.publish_joint_states(reading, stamp_offset_s=offset)
        s.end_window(t0)
        s.extra['settled'] = h.settle(s.base_id, s.sent)
        s.account()
        if kind == 'absurd':
            s.extra['absurd_in_stream'] = bool(s.stream['max_abs_position'] >= ABSURD_BOUND
                                               or s.stream['nonfinite'] > 0)
        return s


def run_services(workdir, duration=20.0, call_rate=50.0, goal_rate=10.0, seed=5,
                 robot='process'):
    """
    Call ~/stop and ~/pause while valid goals come.

    ~/stop and ~/pause (true and false) at ``call_rate`` Hz, seeded order, while valid
    goals come at ``goal_rate`` goals/s; each call waits for its answer (at most one period of
    the call rate). Ends with a ~/stop so that a paused goal gets its final status.
    """
    rng = np.random.default_rng(seed)
    with Harness(workdir, robot=robot) as h:
        s = Scenario('stop_pause_50hz', h)
        latencies, failures, unanswered = [], 0, 0
        t0 = s.begin()
        start = time.monotonic()
        calls = int(duration * call_rate)
        goal_every = max(int(round(call_rate / goal_rate)), 1)
        for k in range(calls):
            sleep_until(start + k / call_rate)
            if k % goal_every == 0:
                h.driver.publish_goal(random_goal(rng, h.joints))
                s.sent += 1
            choice = rng.random()
            if choice < 0.4:
                response, sent, answered = h.driver.stop(timeout=1.0 / call_rate)
            else:
                response, sent, answered = h.driver.pause(choice < 0.7,
                                                          timeout=1.0 / call_rate)
            if response is None:
                unanswered += 1
            else:
                latencies.append((answered - sent) * 1e-6)
                failures += not response.success
        s.end_window(t0)
        h.driver.stop()
        s.extra['settled'] = h.settle(s.base_id, s.sent)
        s.account()
        latency = np.array(latencies)
        s.extra.update(calls=calls, unanswered=unanswered,
                       latency_ms_p99=float(np.percentile(latency, 99)) if latency.size else 0,
                       latency_ms_max=float(latency.max()) if latency.size else 0)
        s.notes.append(f'{calls} calls, {unanswered} unanswered within {1e3 / call_rate:.0f} ms, '
                       f"answer p99 {s.extra['latency_ms_p99']:.1f} ms, "
                       f"max {s.extra['latency_ms_max']:.1f} ms")
        return s


def run_stop_during_plan(workdir, trials=5, points=1000, robot='process', seed=6,
                         stop_after_s=0.3):
    """
    Measure how soon the planner is free again after a ~/stop during a big plan.

    ~/stop while a big goal is planned, then at once a small goal: how long after the stop's
    answer the planner is free again.

    First the latency of a one-point goal sent alone while moving (goal -> accepted, median of
    five). Then per trial, while a long motion runs: send the ``points``-point goal, call
    ~/stop ``stop_after_s`` later (that plan takes over a second on an idle machine, so the
    stop lands while it is planned; the big goal's reason "... being planned" confirms it),
    publish a one-point goal as soon as the stop answers, and take the time from the answer
    to that goal's ``accepted``, less the one-point goal's own latency: the time the planner
    stayed busy after the stop. Also the time from the answer to the big goal's own status.
    Target: that excess within one control period (over the trials where the stop landed in
    planning).
    """
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.uniform(-0.05, 0.05, (points, 6)), axis=0)
    with Harness(workdir, robot=robot) as h:
        s = Scenario('stop_during_plan', h)
        big = joint_goal(h.joints, walk)
        small = [joint_goal(h.joints, [rng.uniform(-1, 1, 6)]) for _ in range(trials + 5)]
        t0 = s.begin()
        baseline = []
        for k in range(5):  # a small goal's own latency while moving
            start_long_motion(h, amplitude=0.8, points=4)
            goal_id = h.max_goal_id() + 1
            sent = h.driver.publish_goal(small[k])
            s.sent += 2
            status = h.wait_status(goal_id, FIRST_STATES)
            if status:
                baseline.append((status['t'] - sent) * 1e-9)
        base = float(np.median(baseline)) if baseline else math.nan
        excess, own, in_planning = [], [], 0
        for k in range(trials):
            start_long_motion(h, amplitude=0.8, points=8)
            big_id = h.max_goal_id() + 1
            sent_ns = h.driver.publish_goal(big)
            sleep_until(sent_ns * 1e-9 + stop_after_s)
            response, _, answered = h.driver.stop()
            h.driver.publish_goal(small[5 + k])
            s.sent += 3
            next_status = h.wait_status(big_id + 1, FIRST_STATES, 120.0)
            big_status = h.wait_status(big_id, FINAL_STATES, 10.0)
            if big_status and 'being planned' in big_status['reason']:
                in_planning += 1
                if next_status:
                    excess.append((next_status['t'] - answered) * 1e-9 - base)
                own.append((big_status['t'] - answered) * 1e-9)
            h.driver.stop()
            h.wait_status(big_id + 1, FINAL_STATES, 10.0)
        s.end_window(t0)
        s.extra['settled'] = h.settle(s.base_id, s.sent)
        s.account()
        s.extra.update(stop_excess_s=max(excess) if excess else math.nan,
                       baseline_s=base, in_planning=in_planning, trials=trials,
                       big_status_after_s=max(own) if own else math.nan)
        s.notes.append(
            f'stop {stop_after_s:g} s after a {points}-point goal landed in its planning '
            f'{in_planning}/{trials} times; stop answer -> next one-point goal accepted, less '
            f"that goal's own latency ({base * 1e3:.1f} ms): max "
            f"{s.extra['stop_excess_s'] * 1e3:.1f} ms (trials "
            f"{', '.join(f'{e * 1e3:.1f}' for e in excess)}); stop answer -> big goal's status "
            f"{s.extra['big_status_after_s'] * 1e3:+.1f} ms")
        return s


def run_sigterm(workdir, robot='process'):
    """
    Send SIGTERM to the node while a long motion runs at speed.

    SIGTERM while a long motion runs at speed: time to process exit, exit status, and the
    last setpoint's speed (the node brakes to rest before it goes).
    """
    with Harness(workdir, robot=robot) as h:
        s = Scenario('sigterm', h)
        s.sent = 1
        h.driver.publish_goal(joint_goal(h.joints, [[2.0] * 6, [-2.0] * 6]))
        t0 = s.begin()
        wait_for(lambda: (h.last_setpoint() is not None
                          and np.abs(h.last_setpoint()['velocity']).max() > 0.5 * V_MAX), 10.0)
        speed = float(np.abs(h.last_setpoint()['velocity']).max())
        exit_s, code = h.terminate_node()
        t1 = time.monotonic_ns()
        process = h.recorders[-1][0]
        process.send_signal(signal.SIGTERM)  # the recorder flushes all it got, and ends
        process.wait(10)
        records = h.setpoints()
        # The window ends with the last setpoint: the rate and gaps are those of the brake.
        t1 = int(records['arrival_ns'][-1]) if len(records) else t1
        s.stream = stream_figures(records, t0, t1, h.period, h.v_max, h.a_max, h.rate,
                                  steal=host_steal())
        s.account()
        last = records[-1]
        log = h.node_log.read_text(errors='replace')
        s.extra.update(exit_s=exit_s, exit_code=code,
                       last_speed=float(np.abs(last['velocity']).max()),
                       traceback='Traceback' in log)
        s.notes.append(f'SIGTERM at {speed:.2f} rad/s: exit {code} after {exit_s:.2f} s, last '
                       f"setpoint speed {s.extra['last_speed']:.3g} rad/s"
                       + (', Traceback in the log' if s.extra['traceback'] else ''))
        return s


def run_recorder_restart(workdir, duration=6.0, seed=7, robot='process'):
    """
    Kill the recorder and start a new one halfway through a run of valid goals.

    Valid goals at 20 goals/s; halfway the recorder is killed (SIGKILL) and a new one
    started; once a probe goal's status reaches it, the second half of the goals is sent and
    accounted. Figures of the new recorder's stream; the DDS sequence numbers show whether the
    node published through the outage.
    """
    rng = np.random.default_rng(seed)
    with Harness(workdir, robot=robot) as h:
        s = Scenario('recorder_restart', h)
        start = time.monotonic()
        half = int(duration * 10)
        for k in range(half):
            sleep_until(start + k / 20.0)
            h.driver.publish_goal(random_goal(rng, h.joints))
        wait_for(lambda: h.max_goal_id() >= half, 5.0)
        old = h.setpoints()
        process = h.recorders[-1][0]
        killed = time.monotonic_ns()
        process.kill()
        process.wait()
        h.start_recorder()
        h.wait_recorder()
        restarted = time.monotonic_ns()
        # The new recorder has seen the node's status publisher, but the node may not have
        # matched its subscription yet (a missed discovery announcement is resent seconds
        # later), and statuses published before that never reach it: probe goals until one
        # shows in its file. The goals up to the probe are not accounted.
        probes = 0
        deadline = time.monotonic() + START_TIMEOUT_S
        while h.max_goal_id() == 0 and time.monotonic() < deadline:
            h.driver.publish_goal(random_goal(rng, h.joints))
            probes += 1
            wait_for(lambda: h.max_goal_id() > 0, 0.5)
        if probes > 1:
            s.notes.append(f'{probes} probe goals before the new recorder saw a status')
        s.base_id = max(half, h.max_goal_id())  # the goals sent before are not accounted
        t0 = s.begin()
        start = time.monotonic()
        for k in range(half):
            sleep_until(start + k / 20.0)
            h.driver.publish_goal(random_goal(rng, h.joints))
            s.sent += 1
        s.end_window(t0)
        s.extra['settled'] = h.settle(s.base_id, s.sent)
        s.account()
        new = h.setpoints()
        outage_s = (restarted - killed) * 1e-9
        if len(old) and len(new) and old['seq'][-1] >= 0:
            published = int(new['seq'][0] - old['seq'][-1])
            first_gap = (new['arrival_ns'][0] - old['arrival_ns'][-1]) * 1e-9
            s.extra.update(outage_s=outage_s, published_in_outage=published,
                           outage_rate_pct=100.0 * published / (first_gap * h.rate))
            s.notes.append(f'recorder down {outage_s:.2f} s; the node published {published} '
                           f"setpoints between the old recorder's last and the new one's first "
                           f"({s.extra['outage_rate_pct']:.1f} % of the nominal rate)")
        s.extra['node_alive'] = h.node.poll() is None
        return s


def run_soak(workdir, minutes=10.0, seed=8, robot='process', warmup_fraction=0.2):
    """
    Run a mixed load for ``minutes`` and fit the slope of the node's RSS.

    Mixed load for ``minutes``: per 30-s cycle 10 s of valid goals at 50 goals/s, 5 s of
    fuzz at 25 goals/s, a 100-point goal, 5 s for it to plan and run, then 10 s of ~/stop and
    ~/pause at 5 Hz with a goal a second. The node's RSS is sampled every second; the slope
    (MB/h) is fitted after the warm-up (the first ``warmup_fraction`` of the run, at least
    30 s when the run allows).
    """
    rng = np.random.default_rng(seed)
    with Harness(workdir, robot=robot) as h:
        s = Scenario('soak', h)
        samples = []
        cache = {}
        end = time.monotonic() + minutes * 60.0
        t0 = s.begin()
        next_sample = time.monotonic()
        tick = 0
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_sample:
                samples.append((now, proc_rss_mb(h.node.pid), proc_tree_rss_mb(h.node.pid)))
                next_sample += 1.0
            phase = tick % 1500  # 30 s of 20-ms ticks
            if phase < 500:
                h.driver.publish_goal(random_goal(rng, h.joints))
                s.sent += 1
            elif phase < 750:
                if phase % 2 == 0:
                    h.driver.publish_goal(fuzz_goal(rng, h.joints, cache=cache)[1])
                    s.sent += 1
            elif phase == 750:
                h.driver.publish_goal(joint_goal(h.joints, np.cumsum(
                    rng.uniform(-0.05, 0.05, (100, 6)), axis=0)))
                s.sent += 1
            elif phase >= 1000 and phase % 10 == 0:
                if phase % 50 == 0:
                    h.driver.publish_goal(random_goal(rng, h.joints))
                    s.sent += 1
                if rng.random() < 0.5:
                    h.driver.stop(timeout=0.02)
                else:
                    h.driver.pause(rng.random() < 0.5, timeout=0.02)
            tick += 1
            sleep_until(t0 * 1e-9 + tick * 0.02)
        s.end_window(t0)
        h.driver.stop()
        s.extra['settled'] = h.settle(s.base_id, s.sent)
        s.account()
        samples = np.array([row for row in samples if None not in row], dtype=float)
        np.savetxt(h.workdir / f'{h.tag}.rss.csv', samples, delimiter=',', fmt='%.3f',
                   header='monotonic_s,node_rss_mb,node_and_workers_rss_mb')
        times, rss, tree = samples[:, 0], samples[:, 1], samples[:, 2]
        span = times[-1] - times[0]
        keep = times >= times[0] + max(warmup_fraction * span, min(30.0, 0.5 * span))

        def slope(values):
            if keep.sum() < 3:
                return math.nan
            return float(np.polyfit((times[keep] - times[0]) / 3600.0, values[keep], 1)[0])

        s.extra.update(rss_start_mb=float(rss[0]), rss_end_mb=float(rss[-1]),
                       rss_slope_mb_h=slope(rss), tree_rss_slope_mb_h=slope(tree),
                       minutes=minutes)
        s.notes.append(f'node process RSS {rss[0]:.1f} -> {rss[-1]:.1f} MB over {minutes:g} min, '
                       f"slope after warm-up {s.extra['rss_slope_mb_h']:+.2f} MB/h; with its "
                       f'worker processes {tree[0]:.1f} -> {tree[-1]:.1f} MB, '
                       f"{s.extra['tree_rss_slope_mb_h']:+.2f} MB/h ({keep.sum()} samples)")
        return s


def rss_growth_per_100(rss):
    """
    Return the growth of ``rss`` (MB after 0, 1, ... goals) over its second half, per 100 goals.

    NaN with fewer than 10 goals in the second half, or a reading missing at either end of it.
    """
    done = len(rss) - 1
    half = done // 2
    if done - half < 10:
        return math.nan
    return float(100.0 * (rss[done] - rss[half]) / (done - half))


def run_cartesian_memory(workdir, goals=400, seed=10, robot='process'):
    """
    Plan ``goals`` Cartesian goals one after another and follow the node's RSS.

    Each is a one-pose goal in a 12 cm box around the arm's start pose, sent once the one
    before is accepted (so that every goal is planned and started, preempting the one before:
    none is superseded). The node's RSS (and with its workers) is read after every goal;
    ``rss_growth_mb_per_100`` is the growth over the second half of the goals per 100 goals
    (a node whose memory levels off grows no more there).
    """
    rng = np.random.default_rng(seed)
    with Harness(workdir, robot=robot, cartesian=True) as h:
        s = Scenario('cartesian_memory', h)
        center, quaternion = arm_start_pose()
        rss, tree = [proc_rss_mb(h.node.pid)], [proc_tree_rss_mb(h.node.pid)]
        t0 = s.begin()
        for _ in range(goals):
            goal_id = h.max_goal_id() + 1
            h.driver.publish_cartesian(pose_array([center + rng.uniform(-0.06, 0.06, 3)],
                                                  quaternion))
            s.sent += 1
            if h.wait_status(goal_id, FIRST_STATES) is None:
                s.notes.append(f'goal {goal_id} got no first status: stopped early')
                break
            rss.append(proc_rss_mb(h.node.pid))
            tree.append(proc_tree_rss_mb(h.node.pid))
        s.end_window(t0)
        h.driver.stop()
        s.extra['settled'] = h.settle(s.base_id, s.sent)
        s.account()
        rss = np.array([np.nan if v is None else v for v in rss], dtype=float)
        tree = np.array([np.nan if v is None else v for v in tree], dtype=float)
        done = len(rss) - 1
        growth = rss_growth_per_100(rss)
        quarters = ', '.join(f'{k * done // 4}: {rss[k * done // 4]:.1f}' for k in range(5))
        s.extra.update(rss_growth_mb_per_100=float(growth), cartesian_goals=done,
                       rss_start_mb=float(rss[0]), rss_end_mb=float(rss[done]))
        s.notes.append(
            f'node process RSS after N goals (MB) {quarters}; second half '
            f'{growth:+.2f} MB per 100 goals; with its workers {tree[0]:.1f} -> '
            f'{tree[done]:.1f} MB')
        return s


# -- the run -----------------------------------------------------------------------------------
SCENARIO_GROUPS = {
    'baseline': ['idle'],
    'fuzz': ['fuzz'],
    'storm': ['storm_100', 'storm_200', 'storm_cartesian'],
    'big': ['big_joint', 'big_cartesian'],
    'faults': ['js_stale', 'js_nan', 'js_absurd', 'js_jumping', 'stop_pause_50hz',
               'stop_during_plan', 'sigterm', 'recorder_restart'],
    'soak': ['soak'],
    'memory': ['cartesian_memory'],
}
ALL_SCENARIOS = [name for names in SCENARIO_GROUPS.values() for name in names]


def scenario_runner(name, options, workdir):
    """Return a zero-argument callable running scenario ``name`` with the options of a run."""
    quick, robot, seed = options.quick, options.robot, options.seed
    duration = options.duration or (5.0 if quick else 60.0)
    short = 3.0 if quick else 10.0
    runners = {
        'idle': lambda: run_idle(workdir, short, robot),
        'fuzz': lambda: run_fuzz(workdir, 300 if quick else 10000, seed=seed, robot=robot),
        'storm_100': lambda: run_storm(workdir, 100.0, duration, seed + 1, robot),
        'storm_200': lambda: run_storm(workdir, 200.0, duration, seed + 2, robot),
        'storm_cartesian': lambda: run_storm(workdir, 100.0, duration, seed + 3, robot,
                                             cartesian=True),
        'big_joint': lambda: run_big_plan(workdir, False, 1000, robot, seed + 4),
        'big_cartesian': lambda: run_big_plan(workdir, True, 200 if quick else 2000, robot,
                                              seed + 5),
        'js_stale': lambda: run_joint_states_fault(workdir, 'stale', short * 2),
        'js_nan': lambda: run_joint_states_fault(workdir, 'nan', short),
        'js_absurd': lambda: run_joint_states_fault(workdir, 'absurd', short),
        'js_jumping': lambda: run_joint_states_fault(workdir, 'jumping', short),
        'stop_pause_50hz': lambda: run_services(workdir, duration if quick else 30.0,
                                                seed=seed + 6, robot=robot),
        'stop_during_plan': lambda: run_stop_during_plan(workdir, 2 if quick else 5,
                                                         robot=robot, seed=seed + 7),
        'sigterm': lambda: run_sigterm(workdir, robot),
        'recorder_restart': lambda: run_recorder_restart(workdir, short, seed + 8, robot),
        'soak': lambda: run_soak(workdir, options.soak_minutes if options.soak_minutes
                                 else (0.5 if quick else 10.0), seed + 9, robot),
        'cartesian_memory': lambda: run_cartesian_memory(workdir, 40 if quick else 400,
                                                         seed + 10, robot),
    }
    return runners[name]


def _fmt(value, digits=2):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    if isinstance(value, float) and math.isinf(value):
        return 'inf'
    if isinstance(value, float) and abs(value) >= 1e4:
        return f'{value:.3g}'
    return f'{value:.{digits}f}' if isinstance(value, float) else str(value)


def figures_table(results):
    """Return the markdown table of every scenario's figures."""
    lines = ['| scenario | setpoints | rate % | max gap (stamp / arrival) periods | seq missed '
             '| pos step / v dt (/ v T) | vel step / a dt (/ a T) '
             '| goals sent / first / one final | node CPU % (with its workers) |',
             '|---|---|---|---|---|---|---|---|---|']
    for s in results:
        st, g = s.stream or {}, s.goals or {}
        lines.append(
            f"| {s.name} | {st.get('setpoints', '-')} | {_fmt(st.get('rate_pct'), 1)} "
            f"| {_fmt(st.get('gap_stamp'), 1)} / {_fmt(st.get('gap_arrival'), 1)} "
            f"| {st.get('seq_missing', '-') if st.get('seq_known') else '-'} "
            f"| {_fmt(st.get('pos_step_stamp'), 3)} ({_fmt(st.get('pos_step_nominal'), 3)}) "
            f"| {_fmt(st.get('vel_step_stamp'), 3)} ({_fmt(st.get('vel_step_nominal'), 3)}) "
            f"| {g.get('sent', '-')} / {g.get('one_first', '-')} / {g.get('one_final', '-')} "
            f'| {_fmt(s.cpu_pct, 0)} |')
    return '\n'.join(lines)


def verdicts(results):
    """
    Return ``[(target, scenario, figure text, met)]`` for every target a result speaks to.

    ``met`` None: the run was too short to judge it.
    """
    rows = []
    for s in results:
        st, g = s.stream, s.goals
        if st and st.get('setpoints', 0) > 1:
            pos, vel = st['pos_step_nominal'], st['vel_step_nominal']
            rows.append(('no position step above v_max T', s.name,
                         f"max {_fmt(pos, 3)} x v_max T ({st['pos_step_count']} above)",
                         pos <= 1 + STEP_TOLERANCE))
            rows.append(('no velocity step above a_max T', s.name,
                         f"max {_fmt(vel, 3)} x a_max T ({st['vel_step_count']} above)",
                         vel <= 1 + STEP_TOLERANCE))
            pos, vel = st['pos_step_stamp'], st['vel_step_stamp']
            rows.append(('(per stamp) no step above v_max dt / a_max dt', s.name,
                         f'max {_fmt(pos, 3)} x v_max dt, {_fmt(vel, 3)} x a_max dt',
                         pos <= 1 + STEP_TOLERANCE and vel <= 1 + STEP_TOLERANCE))
        if g and g['sent'] > 0 and s.name != 'sigterm':
            met = g['one_first'] == g['sent'] and g['one_final'] == g['sent'] \
                and g['seen'] == g['sent']
            rows.append(('every goal: one first, one final status', s.name,
                         f"{g['sent']} sent, {g['seen']} seen, {g['one_first']} one first, "
                         f"{g['one_final']} one final", met))
        if st and (s.name.startswith('storm') or s.name.startswith('big')):
            rows.append(('published rate >= 99 %', s.name, f"{_fmt(st['rate_pct'], 2)} %",
                         st['rate_pct'] >= MIN_RATE_PCT))
            rows.append(('no gap above 5 periods', s.name,
                         f"max {_fmt(st['gap_stamp'], 1)} periods (stamps; arrivals "
                         f"{_fmt(st['gap_arrival'], 1)})",
                         st['gap_stamp'] <= GAP_LIMIT_PERIODS))
            if 'gaps_paused' in st:
                stamps, arrivals = st['gap_stamp_unpaused'], st['gap_arrival_unpaused']
                rows.append(('(outside host pauses) no gap above 5 periods', s.name,
                             f'max {_fmt(stamps, 1)} periods (stamps; arrivals '
                             f"{_fmt(arrivals, 1)}); {st['gaps_paused']} of the "
                             f"{st['gaps_over']} gaps above 5 periods in host pauses",
                             stamps <= GAP_LIMIT_PERIODS))
        if 'absurd_in_stream' in s.extra:
            rows.append(('absurd joint_states never in the stream', s.name,
                         f"max |position| {_fmt(st['max_abs_position'], 3)}, "
                         f"{st['nonfinite']} non-finite", not s.extra['absurd_in_stream']))
        if 'stop_excess_s' in s.extra:
            excess = s.extra['stop_excess_s']
            period = s.harness.period
            rows.append(('stop ends planning within a control period', s.name,
                         f'{_fmt(excess * 1e3, 1)} ms (period {period * 1e3:g} ms)',
                         not math.isnan(excess) and excess <= period))
        if 'rss_growth_mb_per_100' in s.extra:
            growth = s.extra['rss_growth_mb_per_100']
            judged = s.extra['cartesian_goals'] >= MIN_MEMORY_GOALS and not math.isnan(growth)
            rows.append(('Cartesian goals: RSS levels off (second half < 5 MB per 100 goals)',
                         s.name, f'{_fmt(growth, 2)} MB per 100 goals over '
                         f"{s.extra['cartesian_goals']} goals",
                         growth < MAX_RSS_GROWTH_MB_PER_100 if judged else None))
        if 'rss_slope_mb_h' in s.extra:
            slope = s.extra['rss_slope_mb_h']
            judged = s.extra['minutes'] >= MIN_SOAK_MINUTES and not math.isnan(slope)
            rows.append(('soak RSS slope < 5 MB/h', s.name,
                         f"{_fmt(slope, 2)} MB/h over {s.extra['minutes']:g} min",
                         slope < MAX_RSS_SLOPE_MB_H if judged else None))
    return rows


def report(results, out=sys.stdout):
    print(figures_table(results), file=out)
    print('', file=out)
    print('| target | scenario | figure | verdict |', file=out)
    print('|---|---|---|---|', file=out)
    for target, name, figure, met in verdicts(results):
        verdict = ('met' if met else 'NOT met') if met is not None else \
            'not judged (run too short)'
        print(f'| {target} | {name} | {figure} | {verdict} |', file=out)
    print('', file=out)
    for s in results:
        notes = list(s.notes)
        if s.goals and s.goals['problems']:
            notes.append(f"{len(s.goals['problems'])} goal(s) off the one-first-one-final "
                         f"rule, e.g. {'; '.join(s.goals['problems'][:4])}")
        if s.goals and s.goals['status_seq_missing']:
            notes.append(f"{s.goals['status_seq_missing']} status message(s) missed by the "
                         'recorder (sequence numbers)')
        if s.stream and s.stream.get('worst_step'):
            w = s.stream['worst_step']
            notes.append(f"worst position step {w['from']} -> {w['to']}")
        if s.extra.get('helper_cpu_pct'):
            notes.append('CPU % of the measuring processes ' + ', '.join(
                f'{name} {value}' for name, value in s.extra['helper_cpu_pct'].items())
                + f" (machine load average {s.extra['load_average']:.1f})")
        if s.stream and s.stream.get('steal_ms') is not None:
            notes.append(f"host steal over the window {s.stream['steal_ms']:.0f} ms "
                         '(the most of any CPU)')
        if s.extra.get('settled') is False:
            notes.append('did not settle by itself: ~/stop called to end it')
        if notes:
            print(f'- {s.name}: ' + '; '.join(notes), file=out)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--quick', action='store_true',
                        help='the short CI version: a few seconds per scenario')
    parser.add_argument('--scenarios', default='all',
                        help='comma-separated groups (' + ', '.join(SCENARIO_GROUPS)
                        + ') or scenario names (' + ', '.join(ALL_SCENARIOS) + ')')
    parser.add_argument('--duration', type=float, default=None,
                        help='storm duration, s (default 60; --quick 5)')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--soak-minutes', type=float, default=None,
                        help='soak duration, min (default 10; --quick 0.5)')
    parser.add_argument('--robot', choices=('process', 'node', 'none'), default='process',
                        help='joint_states source: traj_node sim in its own process, the '
                        "node's simulate parameter, or none")
    parser.add_argument('--realtime-priority', type=int, default=0,
                        help="the node's realtime_priority: SCHED_FIFO for its streaming "
                        'thread, 1..99 (default 0: normal scheduling)')
    parser.add_argument('--keep', action='store_true', help='keep the recorded files')
    parser.add_argument('--node-source', default=None,
                        help='a directory holding the traj_node package to run the node from '
                        "(put first on the node's PYTHONPATH), e.g. an exported commit")
    parser.add_argument('--node-env', action='append', default=[], metavar='NAME=VALUE',
                        help="an environment variable of the node's process only (repeat "
                        'it), e.g. FASTDDS_BUILTIN_TRANSPORTS=UDPv4 with '
                        'ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: the node without shared memory')
    options = parser.parse_args(argv)
    NODE_PARAMETERS['realtime_priority'] = options.realtime_priority
    for item in options.node_env:
        name, equals, value = item.partition('=')
        if not name or not equals:
            parser.error(f"--node-env '{item}': expected NAME=VALUE")
        NODE_ENV[name] = value
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.Random().randint(1, 100)))
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    if options.node_source:
        os.environ['PYTHONPATH'] = os.pathsep.join(
            [os.path.abspath(options.node_source)] + [p for p in os.environ.get(
                'PYTHONPATH', '').split(os.pathsep) if p])
    names = []
    for item in options.scenarios.split(','):
        item = item.strip()
        for name in (ALL_SCENARIOS if item == 'all' else SCENARIO_GROUPS.get(item, [item])):
            if name not in ALL_SCENARIOS:
                parser.error(f"unknown scenario '{name}'")
            if name not in names:
                names.append(name)
    workdir = tempfile.mkdtemp(prefix='bench_reliability_')
    results = []
    HOST_STEAL.append(HostSteal().start())
    try:
        for name in names:
            began = time.monotonic()
            try:
                result = scenario_runner(name, options, workdir)()
            except Exception as error:  # report it and go on with the other scenarios
                print(f'- {name}: FAILED to run: {type(error).__name__}: {error}', flush=True)
                continue
            results.append(result)
            print(f'- {name}: done in {time.monotonic() - began:.0f} s', flush=True)
        print('')
        print(f'6 joints at {RATE_HZ:g} Hz, limits v {V_MAX:g}, a {A_MAX:g}, j {J_MAX:g}; '
              f'robot: {options.robot}; seed {options.seed}; streaming '
              + (f'SCHED_FIFO {options.realtime_priority}' if options.realtime_priority
                 else 'normal scheduling')
              + ('; --quick' if options.quick else '')
              + ''.join(f'; node {name}={value}' for name, value in NODE_ENV.items()))
        print('')
        report(results)
    finally:
        HOST_STEAL.pop().stop()
        if options.keep:
            print(f'recorded files in {workdir}')
        else:
            shutil.rmtree(workdir, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
