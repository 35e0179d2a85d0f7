"""
``~/follow_joint_trajectory``: the node as a joint_trajectory_controller's action server.

Any client written for a joint_trajectory_controller (MoveIt, rqt_joint_trajectory_controller,
scripts) sends ``control_msgs/action/FollowJointTrajectory`` here unchanged. An action goal
is one more :class:`~.goal_state.Goal` of the runner, planned and streamed like a topic goal;
its result and its ``~/status`` entries are two views of the same transitions:

==============================  =========================  ==================================
final state (``~/status``)      action status              ``error_code``
==============================  =========================  ==================================
succeeded                       SUCCEEDED                  SUCCESSFUL
aborted (path tolerance)        ABORTED                    PATH_TOLERANCE_VIOLATED
aborted (goal tolerance)        ABORTED                    GOAL_TOLERANCE_VIOLATED
rejected (planning refused)     ABORTED                    INVALID_GOAL
preempted, stopped, superseded  ABORTED                    INVALID_GOAL (the reason says why)
canceled                        CANCELED (see below)       SUCCESSFUL
==============================  =========================  ==================================

Goals are validated in the goal callback, as a joint_trajectory_controller does, and a bad
one is REJECTED there (an action has no result for a rejected goal: the reason is published
on ``~/status`` and logged, prefixed with the result code that names it): unknown or duplicate
joints, a partial joint set unless ``allow_partial_joints_goal`` (INVALID_JOINTS); empty
trajectories, wrong lengths, NaN/inf, non-increasing times, a multi-DOF trajectory, bad
tolerances, tolerances asked for without joint_states (INVALID_GOAL); a non-zero
``header.stamp`` further in the past than ``max(goal_time_tolerance, header_age_tolerance)``
(OLD_HEADER_TIMESTAMP). A lifecycle node that is not active rejects every goal there.

A cancel is accepted for any goal not yet ended, also one the runner does not have yet (it
is canceled when it gets it). Its result waits until rclpy has taken the cancel, and, when
the cancel stops the motion jerk-limited (the newest goal of the motion: scheduled, moving or
paused), until that stop is at rest or a newer goal has taken the motion over.

Timing as on the topic: given times are honoured and checked against the limits; when every
``time_from_start`` is zero the node times the goal with ``method``. A future stamp starts the
goal then. Tolerances: see :mod:`.tolerances`; the ``component_*_tolerance`` fields (multi-DOF
joints) are ignored. Feedback at ``feedback_rate``: joint_names, desired (the commanded
setpoint), actual (joint_states) and error, over the node's joints.
"""

from trajectory_msgs.msg import JointTrajectoryPoint

from .action_goals import GoalActionServer, Rejected
from .conversions import joint_goal_from_msg, stamp_seconds
from .tolerances import DEFAULT_STOPPED_VELOCITY, Tolerances
from ..core import InvalidInputError

# Final ~/status states that abort an action goal, with the result code.
ABORTING = {'preempted', 'stopped', 'superseded', 'rejected'}
# The default of header_age_tolerance, s: a stamp this old still starts the goal now.
HEADER_AGE_TOLERANCE_S = 0.5


def declare_constraints(node, joint_names):
    """
    Declare the joint_trajectory_controller-style tolerance parameters.

    Returns a callable reading them into default :class:`Tolerances`.
    """
    for name in joint_names:
        node.declare_parameter(f'constraints.{name}.trajectory', 0.0)
        node.declare_parameter(f'constraints.{name}.goal', 0.0)
    node.declare_parameter('constraints.stopped_velocity_tolerance', DEFAULT_STOPPED_VELOCITY)
    node.declare_parameter('constraints.goal_time', 0.0)

    def defaults():
        def value(name):
            return float(node.get_parameter(name).value)

        return Tolerances.defaults(
            joint_names,
            trajectory=[value(f'constraints.{n}.trajectory') for n in joint_names],
            goal=[value(f'constraints.{n}.goal') for n in joint_names],
            stopped_velocity=value('constraints.stopped_velocity_tolerance'),
            goal_time=value('constraints.goal_time'))

    return defaults


class FollowTrajectoryServer(GoalActionServer):
    """The action server on ``node`` (a TrajNode), driving ``node.runner``."""

    goal_name = 'FollowJointTrajectory goal'

    def __init__(self, node, action_type, callback_group):
        names = list(node.config.joint_names)
        self.default_tolerances = declare_constraints(node, names)
        super().__init__(node, action_type, '~/follow_joint_trajectory', callback_group)

    # -- goal callback: validate --------------------------------------------------------------
    def refusal(self, request):
        try:
            self._validate(request)
        except _Refused as refused:
            return f'{refused.code}: {refused}'
        return None

    def _validate(self, goal, accepting=True):
        """
        Run the checks of the goal callback; raise :class:`_Refused` with the result code.

        ``accepting``: in the goal callback. The execute callback checks again (joint_states
        may have gone stale since), but not the stamp's age: a stamp young enough when the
        goal was accepted keeps it accepted, as in a joint_trajectory_controller.
        """
        config = self.node.config
        Result = self.action_type.Result
        if goal.multi_dof_trajectory.points:
            raise _Refused(Result.INVALID_GOAL, 'multi_dof_trajectory is not supported: give '
                           'single-DOF joints in trajectory')
        names = list(goal.trajectory.joint_names)
        known = set(config.joint_names)
        for j, name in enumerate(names):
            if name not in known:
                raise _Refused(Result.INVALID_JOINTS,
                               f"trajectory.joint_names[{j}] '{name}' is not a joint of this "
                               f"node (known: {', '.join(config.joint_names)})")
        if len(set(names)) != len(names):
            duplicate = next(n for n in names if names.count(n) > 1)
            raise _Refused(Result.INVALID_JOINTS, f"trajectory.joint_names has '{duplicate}' "
                           'twice: names must be unique')
        if names and not config.allow_partial_joints_goal and set(names) != known:
            missing = [n for n in config.joint_names if n not in names]
            raise _Refused(Result.INVALID_JOINTS,
                           f"trajectory.joint_names lacks {', '.join(missing)}: a goal must "
                           'name every joint (allow_partial_joints_goal is false)')
        try:
            joint_goal = joint_goal_from_msg(goal.trajectory, config.max_goal_points)
            tolerances = self.default_tolerances().with_goal(
                goal.path_tolerance, goal.goal_tolerance,
                stamp_seconds(goal.goal_time_tolerance))
        except InvalidInputError as error:
            raise _Refused(Result.INVALID_GOAL, _trajectory_field(str(error))) from None
        stamp = stamp_seconds(goal.trajectory.header.stamp)
        if stamp and accepting:
            age = self.node.get_clock().now().nanoseconds * 1e-9 - stamp
            allowed = max(tolerances.goal_time, config.header_age_tolerance)
            if age > allowed:
                raise _Refused(Result.OLD_HEADER_TIMESTAMP,
                               f'trajectory.header.stamp is {age:.6g} s in the past: at most '
                               f'{allowed:g} s (goal_time_tolerance, header_age_tolerance)')
        if tolerances.checked and self.node.runner.commanded_and_measured()[1] is None:
            raise _Refused(Result.INVALID_GOAL,
                           "position tolerances are to be checked (the goal's or the "
                           'constraints.* defaults) but no fresh joint_states arrive on '
                           f"'{config.joint_states_topic}': they cannot be checked")
        return joint_goal, tolerances

    # -- execution -----------------------------------------------------------------------------
    def prepare(self, request, record):
        try:  # again: joint_states may have gone stale since it was accepted
            joint_goal, tolerances = self._validate(request, accepting=False)
        except _Refused as refused:
            Result = self.action_type.Result
            raise Rejected(Result(error_code=getattr(Result, refused.code),
                                  error_string=f'rejected: {refused}'),
                           f'{refused.code}: {refused}') from None
        goal = _with_tolerances(joint_goal, tolerances)
        return lambda runner, listener: runner.enqueue_joint_goal(goal, listener=listener)

    def result(self, handle, final):
        Result = self.action_type.Result
        result = Result()
        reason = final.reason
        if final.state == 'succeeded':
            handle.succeed()
            result.error_code = Result.SUCCESSFUL
        elif final.state == 'canceled':
            if handle.is_cancel_requested:
                handle.canceled()
            else:
                handle.abort()
            result.error_code = Result.SUCCESSFUL
        else:
            handle.abort()
            result.error_code = Result.INVALID_GOAL
            for code in ('PATH_TOLERANCE_VIOLATED', 'GOAL_TOLERANCE_VIOLATED'):
                if reason.startswith(code + ': '):
                    result.error_code = getattr(Result, code)
                    reason = reason[len(code) + 2:]
        result.error_string = f'{final.state}: {reason}' if reason else final.state
        return result

    # -- feedback ------------------------------------------------------------------------------
    def feedback(self, record, commanded, measured):
        record.handle.publish_feedback(self._feedback_msg(commanded, measured))

    def _feedback_msg(self, commanded, measured):
        feedback = self.action_type.Feedback()
        feedback.header.stamp = self.node.get_clock().now().to_msg()
        feedback.joint_names = list(self.node.config.joint_names)
        p, v, a = commanded.positions, commanded.velocities, commanded.accelerations
        feedback.desired = JointTrajectoryPoint(positions=p.tolist(), velocities=v.tolist(),
                                                accelerations=a.tolist())
        if measured is not None:
            positions, velocities = measured
            feedback.actual = JointTrajectoryPoint(positions=positions.tolist())
            error = JointTrajectoryPoint(positions=(p - positions).tolist())
            if velocities is not None:
                feedback.actual.velocities = velocities.tolist()
                error.velocities = (v - velocities).tolist()
            feedback.error = error
        return feedback


class _Refused(Exception):
    """A goal refused by the goal callback; ``code`` is the name of its result code."""

    def __init__(self, code, message):
        super().__init__(message)
        self.code = {-1: 'INVALID_GOAL', -2: 'INVALID_JOINTS', -3: 'OLD_HEADER_TIMESTAMP'}[code]


def _trajectory_field(message):
    """
    Prefix ``trajectory.`` to the JointTrajectory fields a conversion error names.

    Conversion errors name fields of the JointTrajectory; in the action goal they are fields of
    ``trajectory``.
    """
    if message.startswith(('joint_names', 'points', 'header')):
        return 'trajectory.' + message
    return message


def _with_tolerances(joint_goal, tolerances):
    from dataclasses import replace

    return replace(joint_goal, tolerances=tolerances)
