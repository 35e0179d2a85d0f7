"""
``~/execute_cartesian`` (action) and ``~/plan_cartesian`` (service): Cartesian goals.

The goals are made of LIN and CIRC segments (``traj_node_interfaces``) and planned with IK
in the loop.

A goal's segments become the segment specs of :func:`traj_node.cartesian.goal.build_paths`:
LIN a line, CIRC_INTERIM a circle through ``circ_point``, CIRC_CENTER a circle about the
centre ``circ_point`` with the axis ``circ_axis``; an all-zero orientation keeps the previous
one; ``blend_radius`` blends into the next segment. ``time_law`` empty means the node's
``cartesian_time_law``; ``velocity_scaling``/``acceleration_scaling`` in (0, 1] (0 means 1)
scale the node's Cartesian velocity and acceleration limits.

The action goal is one more Cartesian goal of the runner (planned from rest in its worker,
streamed, paused and resumed like a ``~/cartesian_goal``, :func:`.plan_jobs.
plan_cartesian_segments`). What the message alone can tell is checked in the goal callback
and a bad goal is REJECTED there (the reason on ``~/status``, prefixed ``ExecuteCartesian
goal: INVALID:``): the frame, no segments, an unknown type, NaN/inf, a non-unit quaternion,
a zero axis, a negative blend radius, a scaling outside [0, 1], an unknown time law, or one
whose acceleration jumps from rest (cubic, lspb, velocity_profile: the stream cannot play it).

==============================  =====================  ====================================
final state (``~/status``)      action status          ``error_code``
==============================  =====================  ====================================
succeeded                       SUCCEEDED              SUCCESSFUL
rejected (planning failed)      ABORTED                UNREACHABLE, SINGULAR, BRANCH_FLIP
                                                       (KinematicsError.kind), JOINT_LIMIT
                                                       (a joint limit), INVALID (otherwise)
canceled                        CANCELED (*)           CANCELED
preempted, superseded           ABORTED                PREEMPTED
stopped, aborted                ABORTED                ABORTED
==============================  =====================  ====================================

(*) once the stop the cancel started is over, as for ``~/follow_joint_trajectory``
(:mod:`.follow_trajectory`). A lifecycle node that is not active rejects every goal in the
goal callback.

``sample_index`` and ``pose`` name the failing IK sample (else -1 and a zero pose). Feedback
at ``feedback_rate``: the segment the tool is on (from the goal's segment end times and the
stream's time), the fraction of the motion's duration done, and the tool pose by forward
kinematics of the commanded joints.

``~/plan_cartesian`` plans the same goal without moving, in a worker process of its own
(created at the first request, so that a plan never holds the interpreter lock the stream
needs), from ``start`` (positions of node joints; the others, and an empty ``start``, take
the commanded state) and answers with the codes above and the plan's knots (positions,
velocities, accelerations, as ``~/joint_trajectory`` with ``trajectory_period`` 0).
"""

import functools
import math

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

from . import plan_jobs
from .action_goals import ActionGoal, GoalActionServer, Rejected
from .plan_executor import InlineExecutor, ProcessExecutor
from ..core import (
    InvalidInputError,
    KinematicsError,
    LimitViolationError,
    State,
    TrajectoryError,
)

# Final ~/status states -> result code names (a rejected goal's code comes from its error).
FINAL_CODES = {'succeeded': 'SUCCESSFUL', 'canceled': 'CANCELED', 'preempted': 'PREEMPTED',
               'superseded': 'PREEMPTED', 'stopped': 'ABORTED', 'aborted': 'ABORTED'}
KINDS = {'unreachable': 'UNREACHABLE', 'singular': 'SINGULAR', 'branch_flip': 'BRANCH_FLIP'}
# Norm tolerance of a quaternion taken as a unit one (then normalised), as ~/cartesian_goal.
UNIT_TOLERANCE = 1e-3
# Time laws whose path acceleration jumps at the start and the end of each motion: the joint
# plan starts at rest with a non-zero acceleration, which the stream (continuous in
# acceleration) refuses to play, and ends with one, which the stop appended to it drifts off
# the pose.
UNSTREAMABLE_TIME_LAWS = ('cubic', 'lspb', 'velocity_profile')


def start(node, callback_group):
    """Return the server on ``node`` (a TrajNode), or None with a warning saying why not."""
    config = node.config
    missing = [name for name in ('robot_description', 'base_link', 'tip_link')
               if not getattr(config, name)]
    if missing:
        node.get_logger().warning(
            f'~/execute_cartesian and ~/plan_cartesian unavailable: the parameter(s) '
            f"{', '.join(missing)} are not set")
        return None
    try:
        from traj_node_interfaces.action import ExecuteCartesian
        from traj_node_interfaces.srv import PlanCartesian
    except ImportError as error:
        node.get_logger().warning(f'~/execute_cartesian and ~/plan_cartesian unavailable: '
                                  f'{error}')
        return None
    return CartesianActionServer(node, ExecuteCartesian, PlanCartesian, callback_group)


class CartesianGoal:
    """
    A goal's plain-data form.

    It holds the segment specs, the time law (None: the node's) and the scalings;
    :meth:`plan_poses` is its planner for the runner (it pickles).
    """

    def __init__(self, segments, time_law, velocity_scaling, acceleration_scaling):
        self.segments = tuple(segments)
        self.plan_poses = functools.partial(
            plan_jobs.plan_cartesian_segments, time_law=time_law,
            velocity_scaling=velocity_scaling, acceleration_scaling=acceleration_scaling)


def goal_from_msg(msg, config, segment_type):
    """
    Return the :class:`CartesianGoal` of an ExecuteCartesian goal or a PlanCartesian request.

    Raises InvalidInputError naming the field and the reason. ``segment_type``: the
    CartesianSegment message class (its type constants).
    """
    from ..cartesian.goal import CARTESIAN_TIME_LAWS

    if msg.frame_id not in ('', config.base_link):
        raise InvalidInputError(f"frame_id is '{msg.frame_id}': must be empty or base_link "
                                f"'{config.base_link}'")
    if len(msg.segments) == 0:
        raise InvalidInputError('segments is empty: give at least one segment')
    if len(msg.segments) > config.max_goal_points:
        raise InvalidInputError(f'segments has {len(msg.segments)} segments: at most '
                                f'max_goal_points = {config.max_goal_points}')
    if msg.time_law and msg.time_law not in CARTESIAN_TIME_LAWS:
        raise InvalidInputError(f"time_law is '{msg.time_law}': must be empty (the node's "
                                f"cartesian_time_law) or one of {', '.join(CARTESIAN_TIME_LAWS)}")
    if msg.time_law in UNSTREAMABLE_TIME_LAWS:
        raise InvalidInputError(
            f"time_law is '{msg.time_law}': its path acceleration jumps where the motion starts "
            'and stops, which the stream (continuous in acceleration) cannot play; use quintic, '
            'ruckig or jerk_limited_profile')
    scalings = [_scaling(getattr(msg, name), name)
                for name in ('velocity_scaling', 'acceleration_scaling')]
    segments = [_segment(segment, f'segments[{k}]', segment_type)
                for k, segment in enumerate(msg.segments)]
    return CartesianGoal(segments, msg.time_law or None, *scalings)


def _scaling(value, field):
    if not math.isfinite(value) or not 0.0 <= value <= 1.0:
        raise InvalidInputError(f'{field} is {value:g}: must be in (0, 1] (0 means 1)')
    return value or 1.0


def _finite(values, field, names='xyz'):
    for name, value in zip(names, values):
        if not math.isfinite(value):
            raise InvalidInputError(f'{field}.{name} is {value:g}: must be finite')
    return list(values)


def _segment(segment, field, segment_type):
    """Return one CartesianSegment as a build_paths spec."""
    p, o = segment.pose.position, segment.pose.orientation
    spec = {'position': _finite((p.x, p.y, p.z), f'{field}.pose.position')}
    quaternion = np.array(_finite((o.x, o.y, o.z, o.w), f'{field}.pose.orientation', 'xyzw'))
    norm = float(np.linalg.norm(quaternion))
    if norm == 0.0:
        spec['orientation'] = None  # keep the previous orientation
    elif abs(norm - 1.0) > UNIT_TOLERANCE:
        raise InvalidInputError(f'{field}.pose.orientation has norm {norm:.6g}: must be a unit '
                                'quaternion, or all zero to keep the previous orientation')
    else:
        spec['orientation'] = (quaternion / norm).tolist()
    c, a = segment.circ_point, segment.circ_axis
    if segment.type == segment_type.LIN:
        spec['type'] = 'line'
    elif segment.type == segment_type.CIRC_INTERIM:
        spec['type'] = 'circle'
        spec['interim'] = _finite((c.x, c.y, c.z), f'{field}.circ_point')
    elif segment.type == segment_type.CIRC_CENTER:
        spec['type'] = 'circle'
        spec['centre'] = _finite((c.x, c.y, c.z), f'{field}.circ_point')
        spec['axis'] = _finite((a.x, a.y, a.z), f'{field}.circ_axis')
        if not any(spec['axis']):
            raise InvalidInputError(f"{field}.circ_axis is zero: CIRC_CENTER needs the arc's "
                                    'axis (right-hand rule)')
    else:
        raise InvalidInputError(f'{field}.type is {segment.type}: must be LIN (0), '
                                'CIRC_INTERIM (1) or CIRC_CENTER (2)')
    radius = segment.blend_radius
    if not math.isfinite(radius) or radius < 0:
        raise InvalidInputError(f'{field}.blend_radius is {radius:g}: must be finite and >= 0')
    spec['blend_radius'] = float(radius)
    return spec


def error_code(error, codes):
    """
    Return the result code for a rejected plan's ``error``.

    The code is a value of ``codes`` (the Result class); ``error`` is a TrajectoryError, or
    None for an internal error.
    """
    if isinstance(error, KinematicsError):
        return getattr(codes, KINDS.get(getattr(error, 'kind', None), 'UNREACHABLE'))
    if isinstance(error, LimitViolationError):  # a joint's position, velocity, ... limit
        return codes.JOINT_LIMIT
    if error is None:
        return codes.ABORTED
    return codes.INVALID  # a malformed field, an infeasible limit, a collision


def fill_failure(target, error):
    """
    Set ``sample_index`` and ``pose`` of ``target`` from a KinematicsError's sample and pose.

    ``target`` is a Result or a PlanCartesian response; the pose is (position (3,),
    quaternion x y z w (4,)).
    """
    target.sample_index = -1
    sample = getattr(error, 'sample', None)
    pose = getattr(error, 'pose', None)
    if sample is None:
        return
    target.sample_index = int(sample)
    if pose is not None and len(pose) == 2 and len(pose[0]) == 3 and len(pose[1]) == 4:
        _set_pose(target.pose, pose[0], pose[1])


def _set_pose(msg, position, quaternion):
    msg.position.x, msg.position.y, msg.position.z = (float(x) for x in position)
    o = msg.orientation
    o.x, o.y, o.z, o.w = (float(x) for x in quaternion)


class _Record(ActionGoal):
    """An accepted goal, with its number of segments (for the feedback's segment index)."""

    segments = None  # set by the execute callback, before the goal is enqueued


class CartesianActionServer(GoalActionServer):
    """``~/execute_cartesian`` and ``~/plan_cartesian`` on ``node``, driving ``node.runner``."""

    goal_name = 'ExecuteCartesian goal'

    def __init__(self, node, action_type, service_type, callback_group):
        self.service_type = service_type
        from traj_node_interfaces.msg import CartesianSegment

        self.segment_type = CartesianSegment
        self._planner = None  # the plan service's executor, created at its first request
        super().__init__(node, action_type, '~/execute_cartesian', callback_group,
                         record=_Record)
        # Its own group: one plan at a time, on one executor thread (stop and pause keep theirs).
        self.service = node.create_service(service_type, '~/plan_cartesian', self._on_plan,
                                           callback_group=MutuallyExclusiveCallbackGroup())

    def _convert(self, msg):
        return goal_from_msg(msg, self.node.config, self.segment_type)

    # -- the action ----------------------------------------------------------------------------
    def refusal(self, request):
        try:
            self._convert(request)
        except InvalidInputError as error:
            return f'INVALID: {error}'
        return None

    def prepare(self, request, record):
        try:  # again: the parameters (base_link) may have changed since it was accepted
            goal = self._convert(request)
        except InvalidInputError as error:
            Result = self.action_type.Result
            raise Rejected(Result(error_code=Result.INVALID, error_string=f'rejected: {error}',
                                  sample_index=-1), f'INVALID: {error}') from None
        record.segments = len(goal.segments)
        return lambda runner, listener: runner.enqueue_cartesian_goal(
            goal.segments, goal.plan_poses, listener=listener)

    def result(self, handle, final):
        Result = self.action_type.Result
        result = Result(sample_index=-1)
        if final.state == 'rejected':
            result.error_code = error_code(final.error, Result)
            fill_failure(result, final.error)
        else:
            result.error_code = getattr(Result, FINAL_CODES.get(final.state, 'ABORTED'))
        if final.state == 'succeeded':
            handle.succeed()
        elif final.state == 'canceled' and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        result.error_string = final.message
        return result

    def feedback(self, record, commanded, measured):
        progress = self.node.runner.progress(record.goal_id)
        if progress is not None:
            record.handle.publish_feedback(
                self._feedback_msg(record, progress, commanded.positions))

    def _feedback_msg(self, record, progress, positions):
        now, start_time, end_time, pose_times = progress
        feedback = self.action_type.Feedback()
        # A resumed goal's pose times are those of the segments it had left.
        passed = record.segments - len(pose_times) + int(np.sum(pose_times < now - 1e-9))
        feedback.segment_index = min(passed, record.segments - 1)
        duration = end_time - start_time
        feedback.fraction = (float(np.clip((now - start_time) / duration, 0.0, 1.0))
                             if duration > 0 else 1.0)
        _set_pose(feedback.tool_pose, *self._tool_pose(positions))
        return feedback

    def _tool_pose(self, positions):
        from ..cartesian.poses import quaternion

        config = self.node.config
        chain = plan_jobs.kinematic_chain(config)
        columns = [config.joint_names.index(name) for name in chain.joint_names]
        tip = chain.forward(np.asarray(positions)[columns])
        return tip[:3, 3], quaternion(tip[:3, :3])

    # -- the service ---------------------------------------------------------------------------
    def _on_plan(self, request, response):
        Result = self.action_type.Result
        response.sample_index = -1
        try:
            goal = self._convert(request)
            state = self._start_state(request.start)
            trajectory, _, _ = self._executor().run(
                plan_jobs.plan_from_rest, state, self.node.config, goal.plan_poses,
                goal.segments, False)
        except TrajectoryError as error:
            response.success, response.message = False, str(error)
            response.error_code = error_code(error, Result)
            fill_failure(response, error)
            return response
        except Exception as error:  # a bug must not take the node down; say what happened
            self.node.get_logger().error(f'plan_cartesian: {type(error).__name__}: {error}')
            response.success, response.error_code = False, Result.ABORTED
            response.message = f'internal error: {type(error).__name__}: {error}'
            return response
        from .conversions import trajectory_to_msg

        response.success, response.error_code = True, Result.SUCCESSFUL
        response.message = f'planned {len(goal.segments)} segment(s)'
        response.trajectory = trajectory_to_msg(trajectory.shifted(-trajectory.start_time),
                                                0.0, 0.0)
        response.duration = float(trajectory.duration)
        return response

    def _start_state(self, start):
        """
        Return the state a plan starts from.

        Where a goal sent now would start (the commanded state, at rest re-synchronised to
        fresh joint_states beyond ``min_resync_distance``, refused beyond
        ``max_resync_distance`` as the goal would be; before any commanded state the fresh
        joint_states), with the positions ``start`` names (velocities ignored: a named start
        is at rest; the named joints' measured gaps do not count). While moving, the joints
        ``start`` does not name start where the stop of the commanded state ends.
        """
        config = self.node.config
        runner = self.node.runner
        names, positions = list(start.name), list(start.position)
        commanded, measured = runner.commanded_and_measured()
        if names and len(positions) != len(names):
            raise InvalidInputError(f'start.position has {len(positions)} values: expected '
                                    f'{len(names)} (one per start.name)')
        for j, name in enumerate(names):
            if name not in config.joint_names:
                raise InvalidInputError(f"start.name[{j}] '{name}' is not a joint of this node "
                                        f"(known: {', '.join(config.joint_names)})")
            if names.count(name) > 1:
                raise InvalidInputError(f"start.name has '{name}' twice: names must be unique")
            if not math.isfinite(positions[j]):
                raise InvalidInputError(f'start.position[{j}] is {positions[j]:g}: must be '
                                        'finite')
        if commanded is None:
            # Before any commanded state a goal starts at the measured one, when it is fresh.
            if measured is not None:
                commanded = State.at_rest(np.array(measured[0], dtype=float))
            elif set(names) != set(config.joint_names):
                raise InvalidInputError(
                    f"start {'is empty' if not names else 'names only some joints'} and there "
                    'is no commanded state or fresh joint_states yet: name every joint '
                    f"({', '.join(config.joint_names)})")
            else:
                commanded = State.at_rest(np.zeros(len(config.joint_names)))
        else:
            resync = runner.resync_unnamed(names)
            if resync is not None:
                commanded = State.at_rest(resync)
        if not names:
            return commanded  # plan_from_rest stops a moving state first
        p = commanded.positions.copy()
        if max(np.abs(commanded.velocities).max(), np.abs(commanded.accelerations).max()) > 1e-9:
            # Moving: the joints not named start where a goal would, where its stop ends (a
            # generator of its own: the planning thread may use the planner's at once).
            from ..core import OnlineGenerator

            stop = OnlineGenerator(config.joint_names, config.limits, config.period_s,
                                   p).stopping_trajectory(commanded)
            p = stop.at_time(stop.end_time)[0].copy()
        for name, value in zip(names, positions):
            p[config.joint_names.index(name)] = value
        return State.at_rest(p)

    def _executor(self):
        if self._planner is None:
            self._planner = (ProcessExecutor().start() if self.node.config.planning_process
                             else InlineExecutor())
        return self._planner

    def destroy(self):
        super().destroy()
        self.node.destroy_service(self.service)
        if self._planner is not None:
            self._planner.close()
