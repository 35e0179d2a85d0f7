"""
Servo mode: a topic of single-point joint targets, each taken at the next control tick.

``~/servo_goal`` (trajectory_msgs/JointTrajectory) carries exactly one point: positions for
some or all of the node's joints, optionally velocities and accelerations (the state to pass
the target in; the motion then comes to rest after it). ``time_from_start`` and
``header.stamp`` are not used: a servo target is reached as fast as the limits allow. Joints
the message does not name keep their commanded positions as their target.

Each message is checked when it arrives (one point, known joints, finite values, positions
within the position limits, velocities and accelerations within their limits) and put in a
single slot, replacing a target not yet taken: only the newest matters. At every control tick
the streaming thread takes the slot and retargets the online generator from the commanded
state (:meth:`~traj_node.core.online.OnlineGenerator.retarget`, ruckig's jerk-limited
time-optimal motion; tens of microseconds), so the stream stays continuous in position,
velocity and acceleration whatever the targets do, at the node's full control rate.

A servo target takes over from goals: the goals running, scheduled or paused are reported
``preempted``, and those received or being planned ``stopped`` (while targets keep coming the
servo client has the robot). A goal sent after the targets stop takes over from the servo
motion like from any motion. ``~/stop`` and ``~/pause`` drop a target not yet taken; targets
sent after them servo again.

On ``~/status`` (id ``servo``): ``servoing`` when targets are taken (once, and again after a
refusal), ``refused`` (WARN, with the reason naming the field) when one is refused, once per
reason until a target is taken again, so a client streaming bad targets at 500 Hz does not
flood the topic. A refused target changes nothing: the motion in progress goes on.
"""

import threading

import numpy as np

from .conversions import joint_goal_from_msg, MAX_GOAL_POSITION
from .goal_state import GoalEvent, GoalStatus, OK, WARN
from ..core import InvalidInputError, MAX_MAGNITUDE, TrajectoryError

SERVO_STATUS_ID = 'servo'
SERVO_TOPIC = '~/servo_goal'
# Only the newest target matters: a short queue, reliable (what a default publisher offers).
SERVO_QUEUE_DEPTH = 5


def _servo_qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=SERVO_QUEUE_DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


def _plain_target(msg, index):
    """
    Return the target arrays of a one-point message that needs no explanation, else None.

    ``(columns, positions, velocities or None, accelerations or None)`` of a one-point message
    that needs no explanation (unique known joints, finite values within the bounds of any goal,
    one per joint), or None: then the goal conversion finds what is wrong. A servo client sends
    hundreds a second; this reads each field once, as an array.
    """
    names = msg.joint_names
    m = len(names)
    if m == 0 or len(set(names)) != m or any(name not in index for name in names):
        return None
    point = msg.points[0]
    fields = []
    for field, bound in (('positions', MAX_GOAL_POSITION), ('velocities', MAX_MAGNITUDE),
                         ('accelerations', MAX_MAGNITUDE)):
        values = getattr(point, field)
        if len(values) == 0 and field != 'positions':
            fields.append(None)
            continue
        # A few values: checked in Python (a NaN fails the comparison too).
        if len(values) != m or not all(abs(value) <= bound for value in values):
            return None
        fields.append(np.array(values, dtype=float))
    return (np.array([index[name] for name in names]), *fields)


class ServoInput:
    """
    The servo slot between the ``~/servo_goal`` subscription and the runner's step.

    :param runner: the node's :class:`~.goal_runner.GoalRunner`; it calls
        :meth:`apply_locked` at every step, under its lock.
    Counters: ``received``, ``taken`` (retargets made), ``refused``.
    """

    def __init__(self, runner):
        self.runner = runner
        self._lock = threading.Lock()
        self._target = None        # (columns, positions, velocities, accelerations) or None
        self._reported = None      # the reason last reported refused, "" once servoing
        self.received = self.taken = self.refused = 0
        self._names = self._index = None  # the node's joints and their columns

    def attach(self, node, qos_overriding_options=None, topic=SERVO_TOPIC, logger=None):
        """
        Subscribe ``node`` to ``topic`` and make the runner take the targets.

        The node is the intake node, whose single thread takes the targets in order with the
        goals and joint_states. Errors go to ``logger`` (default ``node``'s). Returns self.
        """
        logger = logger or node.get_logger()
        from trajectory_msgs.msg import JointTrajectory

        def on_target(msg):
            try:
                self.offer(msg)
            except Exception as error:  # a bug must not take the node down; say what happened
                logger.error(f'servo: {type(error).__name__}: {error}',
                             throttle_duration_sec=1.0)

        node.create_subscription(JointTrajectory, topic, on_target, _servo_qos(),
                                 qos_overriding_options=qos_overriding_options)
        self.runner.servo = self
        return self

    # -- the subscription's side ------------------------------------------------------------
    def offer(self, msg):
        """
        Check a servo message and make it the target the next tick takes.

        Returns True, or False when it is refused (reported on the status).
        """
        self.received += 1
        try:
            target = self._convert(msg)
        except TrajectoryError as error:
            with self.runner.lock:
                self._refuse(str(error))
            return False
        with self._lock:
            self._target = target
        return True

    def clear(self):
        """Drop the target not yet taken (a stop or pause came)."""
        with self._lock:
            self._target = None

    def _convert(self, msg):
        if len(msg.points) != 1:
            raise InvalidInputError(
                f'points has {len(msg.points)} points: a servo target is exactly one point')
        config = self.runner.config
        names = config.joint_names
        index = self._index
        if index is None or self._names is not names:
            self._names, self._index = names, {name: i for i, name in enumerate(names)}
            index = self._index
        fast = _plain_target(msg, index)
        if fast is not None:
            columns, positions, velocities, accelerations = fast
        else:  # something is unusual: the goal conversion's checks say what, and where
            goal = joint_goal_from_msg(msg, 1)
            for j, name in enumerate(goal.joint_names):
                if name not in index:
                    raise InvalidInputError(
                        f"joint_names[{j}] '{name}' is not a joint of this node (known: "
                        f"{', '.join(names)})")
            columns = np.array([index[name] for name in goal.joint_names])
            positions = goal.positions[0]
            velocities = None if goal.velocities is None else goal.velocities[0]
            accelerations = None if goal.accelerations is None else goal.accelerations[0]
        if config.limits.has_positions:
            config.limits.subset(columns).check_positions(
                positions[None], 'points', [names[c] for c in columns])
        return columns, positions, velocities, accelerations

    # -- the streaming thread's side (runner lock held) -------------------------------------
    def apply_locked(self):
        """
        Retarget to the newest target, if one came since the last tick.

        The runner's lock is held. A target that cannot be planned is refused; nothing changes
        then.
        """
        if self._target is None:
            return
        with self._lock:
            target, self._target = self._target, None
        if target is None:
            return
        runner = self.runner
        if runner._closed:
            return  # shutting down: the brake is played, no new motion starts
        try:
            if runner.generator is None:
                runner._start_state()  # a first generator, from fresh joint_states
            generator = runner.generator
            columns, positions, velocities, accelerations = target
            n = generator.n_joints
            full = generator.state.positions.copy()
            full[columns] = positions
            v = a = None
            if velocities is not None:
                v = np.zeros(n)
                v[columns] = velocities
            if accelerations is not None:
                a = np.zeros(n)
                a[columns] = accelerations
            generator.retarget(full, v, a)
        except TrajectoryError as error:
            self._refuse(str(error).replace('target.', 'points[0].'))
            return
        self.taken += 1
        runner._epoch += 1  # a plan in progress was planned from another motion
        for goal in runner._take_over():
            runner._fire(goal, GoalEvent.PREEMPT, 'a servo target took over')
        runner._cancel_plans('a servo target')
        if self._reported != '':
            self._reported = ''
            runner.emit(GoalStatus(SERVO_STATUS_ID, 'servoing', OK,
                                   reason=f'targets from {SERVO_TOPIC} are followed'))

    def _refuse(self, reason):
        """Count and report a refused target (the runner's lock is held)."""
        self.refused += 1
        if reason != self._reported:
            self._reported = reason
            self.runner.emit(GoalStatus(SERVO_STATUS_ID, 'refused', WARN,
                                        reason=f'servo target refused: {reason}'))
