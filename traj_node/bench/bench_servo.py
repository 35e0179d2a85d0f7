"""
Servo mode benchmark (a script, not a test): ``python bench/bench_servo.py``.

The node (7 joints, 500 Hz, one-point JointTrajectory setpoints, limits v 2, a 10, j 200) runs
in this process, spun as ``traj_node`` spins it; a client in a separate process (spawn)
publishes a new single-point target on ``~/servo_goal`` every 2 ms (far ahead of the robot,
moving, and jumping every 0.2 s, so every target changes the motion) and records every
setpoint. Per run:

- published rate (setpoints received / window) against the asked 500 Hz, largest gap,
- targets sent, received by the node, taken by a tick (retargets), refused,
- continuity: the largest position step / (v_max x stamp difference) and velocity step /
  (a_max x stamp difference) between consecutive setpoints (<= 1: within the limits),
- the stream's lag behind the target: the largest position error after the last target.

The peer is the same node with no targets (the idle stream), run just before, so the rate and
CPU cost of servoing are measured against the stream alone in the same conditions.
Targets: every target taken (taken / sent = 1: one retarget per tick at the target rate), rate
>= 99 % of nominal, steps <= 1.
"""

import argparse
import os
import time
import uuid

from node_processes import ChildProcess, client_spinner, wait_for_node
import numpy as np

JOINTS = [f'joint_{i}' for i in range(1, 8)]
RATE_HZ = 500.0
VMAX, AMAX, JMAX = 2.0, 10.0, 200.0


def client(namespace, window_s, servo, queue):
    """
    Run the client child process: publish targets and record every setpoint.

    Child process: publish a target every period for ``window_s`` (when ``servo``) and
    record every setpoint (arrival, stamp, positions, velocities).
    """
    import rclpy
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    rclpy.init()
    node = rclpy.create_node('bench_servo_client', namespace=namespace)
    records = []

    def on_setpoint(msg):
        point = msg.points[0]
        records.append((time.monotonic(), msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                        list(point.positions), list(point.velocities)))

    node.create_subscription(JointTrajectory, 'traj_node/setpoint', on_setpoint, 1000)
    publisher = node.create_publisher(JointTrajectory, 'traj_node/servo_goal', 10)
    spin_until = client_spinner(node, 0.0005)
    wait_for_node(spin_until, publisher, records)
    start = len(records)
    period = 1.0 / RATE_HZ
    sent, target = 0, None
    began = time.monotonic()
    deadline = began
    while time.monotonic() - began < window_s:
        if servo:
            base = 0.8 if (sent // 100) % 2 else -0.8
            target = [base + 0.3 * np.sin(0.05 * sent + j) for j in range(len(JOINTS))]
            publisher.publish(JointTrajectory(joint_names=JOINTS, points=[
                JointTrajectoryPoint(positions=target)]))
            sent += 1
        deadline += period
        spin_until(lambda: time.monotonic() >= deadline, period)
    spin_until(lambda: False, 2.0)  # the stream reaches the last target
    queue.put({'records': records[start:], 'sent': sent, 'target': target})
    node.destroy_node()
    rclpy.try_shutdown()


def run(window_s, servo):
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from traj_node.ros.node import make_executor, TrajNode

    context = Context()
    rclpy.init(context=context)
    namespace = '/bench_' + uuid.uuid4().hex[:6]
    node = TrajNode(context=context, namespace=namespace, parameter_overrides=[
        Parameter('joint_names', value=JOINTS), Parameter('control_rate', value=RATE_HZ),
        Parameter('initial_positions', value=[0.0] * len(JOINTS)),
        Parameter('setpoint_type', value='joint_trajectory'),
        Parameter('max_velocity', value=[VMAX]), Parameter('max_acceleration', value=[AMAX]),
        Parameter('max_jerk', value=[JMAX]), Parameter('publish_trajectory', value=False)])
    executor = make_executor(context)
    executor.add_node(node)
    child = ChildProcess(client, (namespace, window_s, servo), 'client')
    result = None
    cpu0, wall0 = time.process_time(), time.monotonic()
    while result is None:
        executor.spin_once(timeout_sec=0.01)
        result = child.result()
    cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
    counts = node.servo.received, node.servo.taken, node.servo.refused
    child.join(5)
    node.destroy_node()
    rclpy.try_shutdown(context=context)

    records = result['records']
    arrivals = np.array([r[0] for r in records])
    stamps = np.array([r[1] for r in records])
    positions = np.array([r[2] for r in records])
    velocities = np.array([r[3] for r in records])
    # The window proper: the records while targets were sent (the last 2 s are the settling).
    window = arrivals < arrivals[0] + window_s
    rate = (window.sum() - 1) / (arrivals[window][-1] - arrivals[0])
    dt = np.diff(stamps)[:, None]
    position_ratio = float((np.abs(np.diff(positions, axis=0)) / (VMAX * dt)).max())
    velocity_ratio = float((np.abs(np.diff(velocities, axis=0)) / (AMAX * dt)).max())
    lag = (float(np.abs(positions[-1] - np.array(result['target'])).max())
           if result['target'] is not None else float('nan'))
    return {'rate': rate, 'gap_periods': float(np.diff(arrivals[window]).max() * RATE_HZ),
            'cpu_pct': 100 * cpu, 'sent': result['sent'], 'received': counts[0],
            'taken': counts[1], 'refused': counts[2],
            'position_ratio': position_ratio, 'velocity_ratio': velocity_ratio, 'lag': lag}


def main(args=None):
    parser = argparse.ArgumentParser(description='servo mode benchmark')
    parser.add_argument('--window', type=float, default=5.0, help='seconds of targets')
    parser.add_argument('--quick', action='store_true', help='a 2 s window')
    options = parser.parse_args(args)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    window = 2.0 if options.quick else options.window
    print(f'7 joints at {RATE_HZ:g} Hz, a target every {1e3 / RATE_HZ:g} ms for {window:g} s; '
          'peer: the same node streaming with no targets\n')
    print('| run | rate Hz | largest gap (periods) | node CPU % | targets sent / received / '
          'taken / refused | taken / sent | max dp / (v_max dt) | max dv / (a_max dt) | '
          'final error rad |')
    print('|---|---|---|---|---|---|---|---|---|')
    for label, servo in (('idle stream (peer)', False), ('servo', True)):
        r = run(window, servo)
        share = r['taken'] / max(1, r['sent'])
        print(f"| {label} | {r['rate']:.1f} | {r['gap_periods']:.1f} | {r['cpu_pct']:.1f} | "
              f"{r['sent']} / {r['received']} / {r['taken']} / {r['refused']} | "
              f"{share:.2f} | {r['position_ratio']:.3f} | {r['velocity_ratio']:.3f} | "
              f"{r['lag']:.2e} |", flush=True)
    print('\ntargets: rate >= 99 % of 500 Hz, steps <= 1 (within the limits), every target '
          'taken (taken / sent = 1)')


if __name__ == '__main__':
    main()
