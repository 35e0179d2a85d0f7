"""``traj-teach``: teach poses from the joint states, play them back through the node.

Usage::

    traj-teach record --out taught.yaml [--auto] [--joint-states-topic joint_states]
                      [--joints j1,j2,...] [--method cubic]
                      [--max-velocity V] [--max-acceleration A]
    traj-teach play taught.yaml [--namespace /traj_node] [--timeout 10] [--status-timeout 2]

``record`` subscribes to sensor_msgs/JointState and stores the current pose on every Enter
(``--auto``: whenever the arm has been still, see :mod:`traj_node.tools.teach`); Ctrl-D or
Ctrl-C writes the file, a ``traj-plan`` request (``traj-plan plan taught.yaml`` plans it
offline when it has limits). ``play`` publishes the taught poses as ONE
trajectory_msgs/JointTrajectory goal on ``<namespace>/joint_goal`` with every
``time_from_start`` zero (the node times it from its limits, starting from its current state),
after waiting for the node's subscription; it then prints the node's accepted/rejected status
if one comes within ``--status-timeout`` seconds (0: do not wait).

Exit status: 0 done (goal accepted, or no status awaited); 1 no subscriber in time, or the
node rejected the goal; 2 bad command line or file.
"""

import argparse
import queue
import sys
import threading
import time

from ..core.errors import TrajectoryError
from ..tools.teach import (
    DEFAULT_MIN_SEPARATION,
    DEFAULT_STILL_TIME_S,
    DEFAULT_STILL_VELOCITY,
    TeachRecorder,
    joint_trajectory_dict,
    load_taught_request,
)

PROG = "traj-teach"


def build_parser():
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="teach poses from the joint states, play them back through the node")
    commands = parser.add_subparsers(dest="command", required=True)
    record = commands.add_parser("record", help="record taught poses from joint_states")
    record.add_argument("--out", required=True, help="file to write (YAML request)")
    record.add_argument("--auto", action="store_true", help="store a pose whenever still")
    record.add_argument("--joint-states-topic", default="joint_states")
    record.add_argument("--joints", help="comma-separated joints (default: the first message's)")
    record.add_argument("--method", default="cubic", help="method written into the file")
    record.add_argument("--max-velocity", type=float, help="limit for every joint, in the file")
    record.add_argument("--max-acceleration", type=float, help="limit for every joint")
    record.add_argument("--still-velocity", type=float, default=DEFAULT_STILL_VELOCITY)
    record.add_argument("--still-time", type=float, default=DEFAULT_STILL_TIME_S)
    record.add_argument("--min-separation", type=float, default=DEFAULT_MIN_SEPARATION)
    record.set_defaults(run=run_record)
    play = commands.add_parser("play", help="send a taught file to the node as one goal")
    play.add_argument("file")
    play.add_argument("--namespace", default="/traj_node", help="the node's namespace+name")
    play.add_argument("--timeout", type=float, default=10.0, help="s to wait for the node")
    play.add_argument("--status-timeout", type=float, default=2.0,
                      help="s to wait for the node's accepted/rejected status (0: none)")
    play.set_defaults(run=run_play)
    return parser


class _Ros:
    """An own rclpy Context, one node and an executor; closed in :meth:`close`."""

    def __init__(self, node_name):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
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
    """The JointTrajectory goal (all times zero) of a validated taught PlanRequest."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    goal = joint_trajectory_dict(request.joint_names, request.positions)
    return JointTrajectory(joint_names=goal["joint_names"], points=[
        JointTrajectoryPoint(positions=point["positions"]) for point in goal["points"]])


def run_play(args):
    request = load_taught_request(args.file)
    message = goal_message(request)
    from diagnostic_msgs.msg import DiagnosticStatus
    from trajectory_msgs.msg import JointTrajectory

    from .conversions import status_values

    namespace = "/" + args.namespace.strip("/")
    ros = _Ros("traj_teach_play")
    try:
        publisher = ros.node.create_publisher(JointTrajectory, f"{namespace}/joint_goal", 10)
        statuses = []
        ros.node.create_subscription(DiagnosticStatus, f"{namespace}/status",
                                     lambda msg: statuses.append(status_values(msg)), 100)
        if not ros.spin_until(lambda: publisher.get_subscription_count() > 0, args.timeout):
            print(f"{PROG}: error: nobody subscribes to {namespace}/joint_goal after "
                  f"{args.timeout:g} s: is traj_node running in that namespace?",
                  file=sys.stderr)
            return 1
        statuses.clear()
        publisher.publish(message)
        print(f"{PROG}: sent {len(message.points)} taught poses to {namespace}/joint_goal")
        if args.status_timeout <= 0:
            ros.spin_until(lambda: False, 0.2)   # let the reliable publisher deliver
            return 0

        def verdict():
            return next((s for s in statuses if s.get("state") in ("accepted", "rejected")),
                        None)

        if not ros.spin_until(lambda: verdict() is not None, args.status_timeout):
            print(f"{PROG}: no status from {namespace}/status within "
                  f"{args.status_timeout:g} s")
            return 0
        status = verdict()
        print(f"{PROG}: goal {status.get('goal_id', '?')} {status['state']}"
              + (f" (duration {status['duration']} s)" if status.get("duration") else "")
              + (f": {status['reason']}" if status.get("reason") else ""))
        return 0 if status["state"] == "accepted" else 1
    finally:
        ros.close()


# -- record ------------------------------------------------------------------------------------
def _read_commands(commands):
    """Stdin thread: every line is a record command; end of input ends the session."""
    for _ in sys.stdin:
        commands.put("record")
    commands.put("end")


def run_record(args):
    from sensor_msgs.msg import JointState

    settings = {"still_velocity": args.still_velocity, "still_time_s": args.still_time,
                "min_separation": args.min_separation, "auto": args.auto}
    wanted = [j.strip() for j in args.joints.split(",")] if args.joints else None
    if wanted is not None:
        TeachRecorder(wanted, **settings)   # validate the settings before any ROS work
    ros = _Ros("traj_teach_record")
    session = {"recorder": None, "warned": set()}

    def on_joint_state(msg):
        names = list(msg.name)
        if session["recorder"] is None:
            session["recorder"] = TeachRecorder(wanted or names, **settings)
        recorder = session["recorder"]
        missing = [j for j in recorder.joint_names if j not in names]
        if missing or len(msg.position) != len(names):
            reason = f"missing joints {missing}" if missing else "positions/names mismatch"
            if reason not in session["warned"]:
                session["warned"].add(reason)
                ros.node.get_logger().warning(f"joint state skipped: {reason}")
            return
        index = [names.index(j) for j in recorder.joint_names]
        velocities = ([msg.velocity[i] for i in index] if len(msg.velocity) == len(names)
                      else None)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        t = stamp or ros.node.get_clock().now().nanoseconds * 1e-9
        try:
            pose = recorder.add_state(t, [msg.position[i] for i in index], velocities)
        except TrajectoryError as error:
            ros.node.get_logger().warning(f"joint state skipped: {error}")
            return
        if pose is not None:
            _report(recorder, "auto")

    ros.node.create_subscription(JointState, args.joint_states_topic, on_joint_state, 100)
    commands = queue.Queue()
    threading.Thread(target=_read_commands, args=(commands,), daemon=True).start()
    print(f"{PROG}: listening on {args.joint_states_topic}; Enter records a pose"
          + (" (auto mode on)" if args.auto else "") + "; Ctrl-D or Ctrl-C saves and quits")
    try:
        while True:
            ros.executor.spin_once(timeout_sec=0.02)
            try:
                command = commands.get_nowait()
            except queue.Empty:
                continue
            if command == "end":
                break
            if session["recorder"] is None:
                print(f"{PROG}: no joint state on {args.joint_states_topic} yet")
                continue
            try:
                session["recorder"].record()
                _report(session["recorder"], "manual")
            except TrajectoryError as error:
                print(f"{PROG}: {error}")
    except KeyboardInterrupt:
        pass
    finally:
        ros.close()
    recorder = session["recorder"]
    if recorder is None or not recorder.poses:
        print(f"{PROG}: no pose recorded; {args.out} not written", file=sys.stderr)
        return 1
    limits = {name: value for name, value in (("max_velocity", args.max_velocity),
                                              ("max_acceleration", args.max_acceleration))
              if value is not None}
    recorder.save(args.out, args.method, limits=limits or None)
    print(f"{PROG}: wrote {len(recorder.poses)} poses to {args.out}")
    return 0


def _report(recorder, how):
    pose = recorder.poses[-1]
    values = ", ".join(f"{j}={x:.4f}" for j, x in zip(recorder.joint_names, pose.positions))
    print(f"{PROG}: pose {len(recorder.poses) - 1} ({how}): {values}", flush=True)


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except TrajectoryError as error:
        print(f"{PROG}: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:   # e.g. --out in a missing directory
        print(f"{PROG}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
