"""
Setpoint stream benchmark (a script, not a test): ``python bench/bench_stream.py``.

The node (7 joints, JointState setpoints) runs in this process; a subscriber runs in a
separate process (multiprocessing, spawn) and measures, per control rate (100, 500, 1000 Hz):

- achieved rate (setpoints received / window) and its error against the asked rate,
- inter-arrival jitter at the subscriber (|gap - T|: mean, p99, max),
- publisher-side jitter (|tick interval - T| of the streaming thread: mean, p99, max),
- publisher CPU (process time / wall time of the node process, all its threads),
- latency from a goal published (by the subscriber process) to the first setpoint of the new
  motion arriving there (CLOCK_MONOTONIC is shared by processes): median, p99.

The peer row drives the same tick from an rclpy timer on a single-threaded executor instead
of the streaming thread. Each rate runs with normal scheduling and with the streaming thread at
SCHED_FIFO priority 80 (``--realtime-priority``; the node's ``realtime_priority`` parameter),
as on a robot PC. The node's rows spin it as ``traj_node`` does (``make_executor``: a
3-thread MultiThreadedExecutor, so that ~/stop is served while a goal plans); the ``single``
rows spin it on a SingleThreadedExecutor instead, for comparison (``--executors``).
Targets: 1000 Hz within 0.2 %, publisher p99 jitter <= 250 us, goal -> first setpoint median
<= 2 ms.
"""

import argparse
import os
import time
import uuid

from node_processes import ChildProcess, client_spinner, wait_for_node
import numpy as np

JOINTS = [f'joint_{i}' for i in range(1, 8)]


def subscriber(namespace, window_s, goals, queue):
    """Child process: record setpoint arrivals, then time ``goals`` goal->setpoint latencies."""
    import rclpy
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    rclpy.init()
    node = rclpy.create_node('bench_subscriber', namespace=namespace)
    arrivals, moving = [], []

    def on_setpoint(msg):
        arrivals.append(time.monotonic())
        moving.append(any(abs(v) > 0 for v in msg.velocity))

    node.create_subscription(JointState, 'traj_node/setpoint', on_setpoint, 1000)
    goal_pub = node.create_publisher(JointTrajectory, 'traj_node/joint_goal', 10)
    spin_until = client_spinner(node, 0.001)
    wait_for_node(spin_until, goal_pub, arrivals)
    start = len(arrivals)
    spin_until(lambda: False, window_s)
    window = np.array(arrivals[start:])

    latencies = []
    for k in range(goals):
        spin_until(lambda: False, 0.02)
        spin_until(lambda: not moving[-1], 2.0)  # at rest before the next goal
        target = 0.05 * ((k % 2) * 2 - 1)
        msg = JointTrajectory(joint_names=JOINTS, points=[
            JointTrajectoryPoint(positions=[target] * len(JOINTS))])
        before = len(arrivals)
        sent = time.monotonic()
        goal_pub.publish(msg)
        spin_until(lambda: any(moving[before:]), 2.0)
        hits = [i for i in range(before, len(moving)) if moving[i]]
        if hits:
            latencies.append(arrivals[hits[0]] - sent)
    queue.put({'arrivals': window.tolist(), 'latencies': latencies})
    node.destroy_node()
    rclpy.try_shutdown()


def run_rate(rate_hz, window_s, goals, realtime_priority=0, timer='thread', executor='node'):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from traj_node.ros.node import make_executor, TrajNode

    context = Context()
    rclpy.init(context=context)
    namespace = '/bench_' + uuid.uuid4().hex[:6]
    node = TrajNode(context=context, namespace=namespace, parameter_overrides=[
        Parameter('joint_names', value=JOINTS), Parameter('control_rate', value=float(rate_hz)),
        Parameter('initial_positions', value=[0.0] * len(JOINTS)),
        Parameter('max_velocity', value=[2.0]), Parameter('max_acceleration', value=[10.0]),
        Parameter('max_jerk', value=[200.0]), Parameter('publish_trajectory', value=False),
        Parameter('realtime_priority', value=realtime_priority)])
    ticks = []
    original_tick = node.streamer.tick

    def timed_tick():
        ticks.append(time.monotonic())
        return original_tick()  # whether it published (the streamer counts setpoints)

    node.streamer.tick = timed_tick
    if timer == 'rclpy':
        # The peer: the same tick driven by an rclpy timer on the node's executor.
        node.streamer.stop()

        def rclpy_tick():  # the tick reads its deadline and period count from the streamer
            node.streamer.deadline, node.streamer.periods = time.monotonic(), 1
            return timed_tick()

        node.create_timer(1.0 / rate_hz, rclpy_tick)
    kind = executor
    executor = (make_executor(context) if kind == 'node'
                else SingleThreadedExecutor(context=context))
    executor.add_node(node)
    child = ChildProcess(subscriber, (namespace, window_s, goals), 'subscriber')
    cpu0, wall0, tick0 = time.process_time(), time.monotonic(), None
    result = None
    while result is None:
        executor.spin_once(timeout_sec=0.01)
        if tick0 is None and time.monotonic() - wall0 > 1.0:
            tick0, cpu0, wall0 = len(ticks), time.process_time(), time.monotonic()
        result = child.result()
    cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
    child.join(5)
    tick_times = np.array(ticks[tick0 or 0:])
    overruns = node.streamer.overruns
    node.destroy_node()
    rclpy.try_shutdown(context=context)

    period = 1.0 / rate_hz
    arrivals = np.array(result['arrivals'])
    achieved = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
    sub_jitter = np.abs(np.diff(arrivals) - period)
    pub_jitter = np.abs(np.diff(tick_times) - period)
    latency = np.array(result['latencies']) * 1e3
    return {
        'rate': rate_hz, 'achieved': achieved, 'error_pct': 100 * (achieved - rate_hz) / rate_hz,
        'sub_mean_us': 1e6 * sub_jitter.mean(), 'sub_p99_us': 1e6 * np.percentile(sub_jitter, 99),
        'sub_max_us': 1e6 * sub_jitter.max(),
        'pub_mean_us': 1e6 * pub_jitter.mean(), 'pub_p99_us': 1e6 * np.percentile(pub_jitter, 99),
        'pub_max_us': 1e6 * pub_jitter.max(), 'cpu_pct': 100 * cpu, 'overruns': overruns,
        'lat_median_ms': float(np.median(latency)) if latency.size else float('nan'),
        'lat_p99_ms': float(np.percentile(latency, 99)) if latency.size else float('nan'),
    }


def main(args=None):
    parser = argparse.ArgumentParser(description='setpoint stream benchmark')
    parser.add_argument('--rates', default='100,500,1000', help='control rates, Hz')
    parser.add_argument('--window', type=float, default=3.0, help='measurement window, s')
    parser.add_argument('--goals', type=int, default=20, help='latency samples per rate')
    parser.add_argument('--no-rclpy-timer', dest='rclpy_timer', action='store_false',
                        help='skip the peer run with an rclpy timer instead of the thread')
    parser.add_argument('--realtime-priority', default='0,80',
                        help='streaming-thread SCHED_FIFO priorities to compare (0 = normal)')
    parser.add_argument('--executors', default='node,single',
                        help='node: the executor traj_node spins (multi-threaded); '
                             'single: a SingleThreadedExecutor (normal scheduling only)')
    options = parser.parse_args(args)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    header = (f"{'timer':>6} {'exec':>6} {'prio':>4} {'rate Hz':>8} {'achieved':>9} "
              f"{'err %':>7} | "
              f"{'sub jitter us mean/p99/max':>27} | "
              f"{'pub jitter us mean/p99/max':>27} | {'CPU %':>6} {'overrun':>7} | "
              f"{'goal->setpoint ms med/p99':>25}")
    print(header)
    print('-' * len(header))
    executors = options.executors.split(',')
    runs = [('thread', int(p), 'node') for p in options.realtime_priority.split(',')
            if 'node' in executors]
    if 'single' in executors:
        runs.append(('thread', 0, 'single'))
    if options.rclpy_timer:
        runs.append(('rclpy', 0, 'single'))
    for timer, priority, executor in runs:
        for rate in (float(r) for r in options.rates.split(',')):
            r = run_rate(rate, options.window, options.goals, priority, timer, executor)
            print(f"{timer:>6} {executor:>6} {priority:4d} {r['rate']:8.0f} {r['achieved']:9.2f} "
                  f"{r['error_pct']:7.3f} | "
                  f"{r['sub_mean_us']:8.1f} {r['sub_p99_us']:8.1f} {r['sub_max_us']:9.1f} | "
                  f"{r['pub_mean_us']:8.1f} {r['pub_p99_us']:8.1f} {r['pub_max_us']:9.1f} | "
                  f"{r['cpu_pct']:6.1f} {r['overruns'] if timer == 'thread' else '-':>7} | "
                  f"{r['lat_median_ms']:11.3f} {r['lat_p99_ms']:12.3f}", flush=True)
    print('targets: 1000 Hz within 0.2 %, publisher p99 jitter <= 250 us, '
          'goal -> first setpoint median <= 2 ms')


if __name__ == '__main__':
    main()
