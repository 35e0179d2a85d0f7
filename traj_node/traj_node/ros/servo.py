"""
Servo mode: a topic of single-point joint targets, each taken at the next control tick.

``~/servo_goal`` (trajectory_msgs/JointTrajectory) carries exactly one point: positions for
some or all of the node's joints, optionally velocities and accelerations (the state to pass
the target in; the motion then comes to rest after it). ``time_from_start`` and
``header.stamp`` are not used: a servo target is reached as fast as the limits allow. Joints
the message does not name keep their commanded positions as their target.

Each message is checked when it arrives (one point, known joints, finite values, positions
within the position limits, velocities and accelerations within the limits the generator plans
with now; with a collision scene, its motion from the commanded state clear of the obstacles)
and put in a single slot, replacing a target not yet taken: only the newest matters;
a refused message leaves the slot as it was. At every control tick the streaming thread takes
the slot and retargets the online generator from the commanded state
(:meth:`~traj_node.core.online.OnlineGenerator.retarget`, ruckig's jerk-limited time-optimal
motion; tens of microseconds), so the stream stays continuous in position, velocity and
acceleration whatever the targets do, at the node's full control rate. When servoing starts
(no target taken in the last :data:`SERVO_SESSION_GAP_S`) at rest, the target starts where a
goal starts (the runner's start state): from fresh joint_states within
``max_resync_distance`` of the commanded state, and is refused, as a goal is, when they are
further away (the robot is not where it was commanded). Later targets go on from the
commanded state, also when a motion came to rest between them.

A servo target takes over from goals: the goals running, scheduled or paused are reported
``preempted``, and those received or being planned ``stopped`` (while targets keep coming the
servo client has the robot). A goal sent after the targets stop takes over from the servo
motion like from any motion. ``~/stop`` and ``~/pause`` drop a target not yet taken; targets
sent after them servo again.

On ``~/status`` (id ``servo``): ``servoing`` when targets are taken (once, and again after a
refusal), ``refused`` (WARN, with the reason naming the field) when one is refused, once per
kind of refusal (:func:`refusal_kind`: the field, joint and rule, not the value) until the kind
changes or a target is taken, so a client streaming bad targets at 500 Hz, or pushing a joint
further past its limit with every target, does not flood the topic. A refused target changes
nothing: the motion in progress goes on.
"""

import re
import threading

import numpy as np

from .conversions import joint_goal_from_msg, MAX_GOAL_POSITION
from .goal_state import GoalEvent, GoalStatus, OK, WARN
from ..core import (check_limits_for_ruckig, check_target, InvalidInputError, MAX_MAGNITUDE,
                    TrajectoryError)

SERVO_STATUS_ID = 'servo'
SERVO_TOPIC = '~/servo_goal'
# Only the newest target matters: a short queue, reliable (what a default publisher offers).
SERVO_QUEUE_DEPTH = 5
# A target taken within this time (s) of the one before continues the servo motion from the
# commanded state, even at rest: only a client that (re)starts servoing is re-synchronised to
# joint_states (a client holding a pose would otherwise see the command step to the measured
# position and back each time the motion comes to rest).
SERVO_SESSION_GAP_S = 0.1
# A quoted name (joint, topic) in a refusal's reason, and a number (value, bound, index).
_QUOTED = re.compile(r"('[^']*')")
_NUMBER = re.compile(r'[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?\b(?:inf|nan)\b')


def refusal_kind(reason):
    """
    Return the kind of a refusal: its ``reason`` with every number outside quotes as ``#``.

    Two refusals of one kind name the same field, joint and rule, and differ at most in the
    values (a joint pushed further past its limit, a measured position further away): they are
    reported once. Quoted names keep their digits (joint 'j1' is not joint 'j2').
    """
    parts = _QUOTED.split(reason)
    return ''.join(part if k % 2 else _NUMBER.sub('#', part) for k, part in enumerate(parts))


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


def _full_target(held, columns, positions, velocities, accelerations):
    """
    Return a target's ``(positions, velocities, accelerations)`` over every joint.

    The joints it does not name (not in ``columns``) keep ``held``'s positions, at rest;
    velocities and accelerations stay None when the target gives none.
    """
    full = np.array(held, dtype=float)
    full[columns] = positions
    rates = []
    for values in (velocities, accelerations):
        if values is None:
            rates.append(None)
        else:
            rates.append(np.zeros(len(full)))
            rates[-1][columns] = values
    return full, *rates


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
        # Counts the stops and pauses (clear): a target converted across one is dropped.
        self._generation = 0
        self._reported = None      # the kind last reported refused, "" once servoing
        self.received = self.taken = self.refused = 0
        self._taken_at = None  # the ROS time (s) of the tick that took the last target
        self._names = self._index = None  # the node's joints and their columns
        self._lookahead = None  # an OnlineGenerator planning targets on arrival (a scene)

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

        Returns True, or False when it is refused (reported on the status); a refused message
        leaves a target not yet taken in place.
        """
        self.received += 1
        generation = self._generation  # a stop or pause from now on drops this target
        refusing = self.runner._refusing
        if refusing:  # a lifecycle node that is not active takes no target
            with self.runner.lock:
                self._refuse(refusing)
            return False
        try:
            target = self._convert(msg)
        except TrajectoryError as error:
            with self.runner.lock:
                self._refuse(str(error))
            return False
        with self._lock:
            if generation != self._generation:
                return False  # received before a stop or pause that came while converting
            self._target = target
        return True

    def clear(self):
        """
        Drop the target not yet taken (a stop or pause came).

        A target still being converted (received before) is dropped too, when it is done.
        """
        with self._lock:
            self._target = None
            self._generation += 1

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
        if velocities is not None or accelerations is not None:
            # The check retarget makes at the tick, against the limits the generator plans
            # with now (scalings included), so that a target no motion can pass is refused
            # here rather than replace a valid one in the slot. (Limits changed before the tick
            # are checked again there.)
            generator = self.runner.generator
            bounds = (generator.bounds if generator is not None
                      else check_limits_for_ruckig(config.limits, names))
            check_target(positions, velocities, accelerations,
                         tuple(bound[columns] for bound in bounds),
                         [names[c] for c in columns], 'points[0]', checked=True)
        if getattr(config, 'scene', None) is not None:
            self._check_scene(config, columns, positions, velocities, accelerations)
        return columns, positions, velocities, accelerations

    def _check_scene(self, config, columns, positions, velocities, accelerations):
        """
        Refuse a target whose motion collides with the scene, planned when it arrives.

        The motion is the one the tick would play from the commanded state now (ruckig's,
        with the stop after a target passed moving), checked as a goal's plan is
        (:func:`~traj_node.collision.find_collision`). The tick plans it from the state at
        most a period later; before any commanded state, from fresh joint_states. A
        generator of the subscription's own plans it (the streaming thread's is not shared).
        """
        from ..core import CollisionError, OnlineGenerator, State
        from ..collision.check import collision_error, find_collision

        commanded, measured = self.runner.commanded_and_measured()
        if commanded is None:
            if measured is None:
                return  # the tick refuses it: no start state yet
            commanded = State.at_rest(np.asarray(measured[0], dtype=float))
        generator = self.runner.generator
        limits = config.limits if generator is None else generator.limits
        lookahead = self._lookahead
        if (lookahead is None or lookahead.limits is not limits
                or lookahead.joint_names != config.joint_names):
            lookahead = self._lookahead = OnlineGenerator(
                config.joint_names, limits, config.period_s, commanded.positions)
        try:
            motion = lookahead.motion_to(
                commanded, *_full_target(commanded.positions, columns, positions, velocities,
                                         accelerations))
        except TrajectoryError as error:
            raise type(error)(str(error).replace('target.', 'points[0].')) from None
        hit = find_collision(motion.trajectory, config.scene)
        if hit is not None:
            error = collision_error(*hit, prefix='the motion to the target collides ')
            raise CollisionError(f'points[0]: {error}', time=error.time, link=error.link,
                                 obstacle=error.obstacle, other_link=error.other_link)

    # -- the streaming thread's side (runner lock held) -------------------------------------
    def apply_locked(self, now=None):
        """
        Retarget to the newest target, if one came since the last tick.

        ``now``: the ROS time (s) of the tick (None: unknown, every target starts servoing).

        The runner's lock is held. The motion starts from the commanded state; when servoing
        starts (no target taken in the last :data:`SERVO_SESSION_GAP_S`) from the runner's
        start state: at rest re-synchronised to fresh joint_states, or refused when they are
        beyond ``max_resync_distance`` (as a goal is). A target that cannot be planned is
        refused; nothing changes then.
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
        if runner._refusing:  # deactivated since it arrived: the brake is played
            self._refuse(runner._refusing)
            return
        try:
            if (runner.generator is None or now is None or self._taken_at is None
                    or not 0.0 <= now - self._taken_at <= SERVO_SESSION_GAP_S):
                # Servoing starts where a goal would: a first generator from fresh
                # joint_states, at rest a new one from them when they are within
                # max_resync_distance (else refused).
                runner._start_state()
            generator = runner.generator
            generator.retarget(*_full_target(generator.state.positions, *target))
        except TrajectoryError as error:
            self._refuse(str(error).replace('target.', 'points[0].'))
            return
        self.taken += 1
        self._taken_at = now
        runner._epoch += 1  # a plan in progress was planned from another motion
        for goal in runner._take_over():
            runner._fire(goal, GoalEvent.PREEMPT, 'a servo target took over')
        runner._cancel_plans('a servo target')
        if self._reported != '':
            self._reported = ''
            runner.emit(GoalStatus(SERVO_STATUS_ID, 'servoing', OK,
                                   reason=f'targets from {SERVO_TOPIC} are followed'))

    def _refuse(self, reason):
        """
        Count and report a refused target (the runner's lock is held).

        Reported when its kind (:func:`refusal_kind`) differs from the refusal reported last,
        or when a target was taken since.
        """
        self.refused += 1
        kind = refusal_kind(reason)
        if kind != self._reported:
            self._reported = kind
            self.runner.emit(GoalStatus(SERVO_STATUS_ID, 'refused', WARN,
                                        reason=f'servo target refused: {reason}'))
