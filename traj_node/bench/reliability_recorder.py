"""
The recorder of the reliability suite: a separate process that records what the node says.

Run by :mod:`bench_reliability` (``python bench/reliability_recorder.py --namespace /rel_x
--joints 6 --out PREFIX``), never by hand. It subscribes to ``<namespace>/traj_node/setpoint``
(sensor_msgs/JointState) and ``<namespace>/traj_node/status`` (diagnostic_msgs/DiagnosticStatus)
and appends, every :data:`FLUSH_PERIOD_S`:

- ``PREFIX.setpoints``: one fixed-size binary record per setpoint (:func:`setpoint_dtype`):
  arrival time (``time.monotonic_ns``, the clock the driver uses too), ``header.stamp`` (ns),
  the DDS publication sequence number (-1 when the middleware gives none) and the positions
  and velocities;
- ``PREFIX.status.jsonl``: one JSON line per status (arrival ns, sequence number, goal id,
  state, level, duration, reason).

Why a separate process: the measurement is about the node, so the subscriber must neither
share its interpreter (GIL) nor be the driver that loads it. The files are flushed often, so a
recorder killed with SIGKILL loses at most the last flush period. ``PREFIX.ready`` appears once
both topics have a publisher and the first setpoint has arrived. SIGTERM or SIGINT flush and
end the process with status 0.

The sequence numbers come from rclpy's two-argument subscription callbacks (Jazzy passes a
MessageInfo dict with ``publication_sequence_number``): a jump of more than one between
consecutive setpoints is a message the node published and the recorder never got.
"""

import argparse
import json
import os
import signal
import sys
import threading
import time

import numpy as np

FLUSH_PERIOD_S = 0.1
# Deep reliable queues: the recorder must not be the place where messages are lost.
QUEUE_DEPTH = 5000


def setpoint_dtype(joints):
    """Return the numpy dtype of one setpoint record (``joints`` positions and velocities)."""
    return np.dtype([('arrival_ns', '<i8'), ('stamp_ns', '<i8'), ('seq', '<i8'),
                     ('position', '<f8', (joints,)), ('velocity', '<f8', (joints,))])


def read_setpoints(prefix, joints, offset_records=0):
    """
    Read the setpoint records in ``PREFIX.setpoints`` from record ``offset_records`` on.

    A partly written last record is left out.
    """
    dtype = setpoint_dtype(joints)
    path = prefix + '.setpoints'
    if not os.path.exists(path):
        return np.zeros(0, dtype)
    with open(path, 'rb') as handle:
        handle.seek(offset_records * dtype.itemsize)
        data = handle.read()
    usable = len(data) - len(data) % dtype.itemsize
    return np.frombuffer(data[:usable], dtype=dtype)


class StatusTail:
    """
    Incremental reader of ``PREFIX.status.jsonl``.

    Reads ``PREFIX.status.jsonl`` incrementally: :meth:`poll` returns the new statuses (only
    complete lines), :attr:`statuses` holds them all.
    """

    def __init__(self, prefix):
        self.path = prefix + '.status.jsonl'
        self.offset = 0
        self.statuses = []

    def poll(self):
        if not os.path.exists(self.path):
            return []
        with open(self.path, 'rb') as handle:
            handle.seek(self.offset)
            data = handle.read()
        end = data.rfind(b'\n') + 1
        self.offset += end
        new = [json.loads(line) for line in data[:end].splitlines() if line.strip()]
        self.statuses.extend(new)
        return new


def _sequence(info):
    """Return the publication sequence number of a MessageInfo, or -1."""
    try:
        value = info['publication_sequence_number']
    except (KeyError, TypeError):
        return -1
    return -1 if value is None else int(value)


def run(namespace, joints, prefix):
    """Record until SIGTERM/SIGINT (see the module docstring)."""
    from diagnostic_msgs.msg import DiagnosticStatus
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    rclpy.init(args=[sys.argv[0]], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('rel_recorder', namespace=namespace)
    qos = QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    dtype = setpoint_dtype(joints)
    pending_setpoints, pending_statuses = [], []
    nan = [float('nan')] * joints

    def on_setpoint(msg, info):
        stamp = msg.header.stamp
        position = list(msg.position) if len(msg.position) == joints else nan
        velocity = list(msg.velocity) if len(msg.velocity) == joints else nan
        pending_setpoints.append((time.monotonic_ns(), stamp.sec * 1_000_000_000 + stamp.nanosec,
                                  _sequence(info), position, velocity))

    def on_status(msg, info):
        values = {kv.key: kv.value for kv in msg.values}
        pending_statuses.append(json.dumps({
            't': time.monotonic_ns(), 'seq': _sequence(info), 'id': values.get('goal_id', ''),
            'state': values.get('state', ''), 'level': int.from_bytes(msg.level, 'little')
            if isinstance(msg.level, bytes) else int(msg.level),
            'duration': values.get('duration', ''), 'reason': values.get('reason', '')[:300]}))

    setpoint_sub = node.create_subscription(JointState, 'traj_node/setpoint', on_setpoint, qos)
    status_sub = node.create_subscription(DiagnosticStatus, 'traj_node/status', on_status, qos)
    setpoint_file = open(prefix + '.setpoints', 'ab')
    status_file = open(prefix + '.status.jsonl', 'a', encoding='utf-8')
    ready = False

    def flush():
        nonlocal ready
        if pending_setpoints:
            records = np.array(pending_setpoints, dtype=dtype)
            pending_setpoints.clear()
            setpoint_file.write(records.tobytes())
            setpoint_file.flush()
            if not ready and setpoint_sub.get_publisher_count() > 0 \
                    and status_sub.get_publisher_count() > 0:
                ready = True
                with open(prefix + '.ready', 'w', encoding='utf-8') as marker:
                    marker.write(str(os.getpid()))
        if pending_statuses:
            status_file.write('\n'.join(pending_statuses) + '\n')
            pending_statuses.clear()
            status_file.flush()

    node.create_timer(FLUSH_PERIOD_S, flush)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=FLUSH_PERIOD_S)
    finally:
        flush()
        setpoint_file.close()
        status_file.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--namespace', required=True)
    parser.add_argument('--joints', type=int, required=True)
    parser.add_argument('--out', required=True, help='path prefix of the recorded files')
    options = parser.parse_args(argv)
    run(options.namespace, options.joints, options.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
