"""
Messages <-> core objects.

With the node, sim, send and demo modules, this is the only place that imports ROS message
packages.

Every conversion of an incoming message validates it and raises
:class:`~traj_node.core.errors.InvalidInputError` naming the field, the value and the rule, so
the node can reject the goal with that reason.
"""

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .goal_runner import JointGoal
from ..core import InvalidInputError, MAX_MAGNITUDE

LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}
SETPOINT_MESSAGES = {'joint_state': JointState, 'joint_trajectory': JointTrajectory,
                     'float64_multi_array': Float64MultiArray}
# builtin_interfaces Time and Duration: nanosec is in [0, 1e9).
NANOSECONDS_PER_SECOND = 1_000_000_000
# Largest |position| of a goal point, rad or m: some 1600 turns of a revolute joint or 10 km
# of a prismatic one, beyond any robot. A larger value is a unit or encoding error, named here
# rather than deep inside a planner. Within it ruckig's own limit still applies: it plans no
# motion that lasts longer than 7600 s, so a long move at a low velocity limit is refused by
# the planner with that reason (see ruckig_convert).
MAX_GOAL_POSITION = 1e4


# -- time --------------------------------------------------------------------------------------
def stamp_seconds(stamp):
    """Return a builtin_interfaces Time/Duration as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_duration(seconds):
    nanoseconds = int(round(seconds * 1e9))
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def seconds_to_time(seconds):
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


# -- goals in ----------------------------------------------------------------------------------
def _point_array(point_index, field, values, names, bound):
    """
    Return (len(names),) finite floats with |value| <= ``bound``, or None for an empty field.

    Raises InvalidInputError otherwise.
    """
    if len(values) == 0:
        return None
    array = np.asarray(values, dtype=float)
    if array.shape != (len(names),):
        raise InvalidInputError(
            f'points[{point_index}].{field} has {array.size} values: expected {len(names)} '
            '(one per joint_names entry)'
        )
    if not np.isfinite(array).all():
        j = int(np.argmax(~np.isfinite(array)))
        raise InvalidInputError(
            f'points[{point_index}].{field}[{j}] is {array[j]}: must be finite'
        )
    too_large = np.abs(array) > bound
    if too_large.any():
        j = int(np.argmax(too_large))
        raise InvalidInputError(
            f"points[{point_index}].{field}[{j}] (joint '{names[j]}') is {array[j]:.6g}: "
            f'|value| must be <= {bound:.6g}'
        )
    return array


def _check_stamp(stamp, field, allow_negative=True):
    """
    Raise InvalidInputError unless ``stamp`` (Time or Duration) has nanosec < 1e9.

    Unless ``allow_negative``, sec must also be >= 0.
    """
    if not allow_negative and stamp.sec < 0:
        raise InvalidInputError(f'{field}.sec is {stamp.sec}: must be >= 0')
    if stamp.nanosec >= NANOSECONDS_PER_SECOND:
        raise InvalidInputError(
            f'{field}.nanosec is {stamp.nanosec}: must be < {NANOSECONDS_PER_SECOND}'
        )


def _all_or_none(arrays, field):
    """Stack per-point arrays (N, m); None when no point gives the field."""
    given = [a is not None for a in arrays]
    if not any(given):
        return None
    if not all(given):
        k = given.index(False)
        raise InvalidInputError(
            f'points[{k}].{field} is empty: give {field} for every point or for none'
        )
    return np.array(arrays)


def joint_goal_from_msg(msg, max_points):
    """
    Return a :class:`JointGoal` from a trajectory_msgs/JointTrajectory.

    All ``time_from_start`` zero -> ``times`` None (the planner times the goal); otherwise
    the times must be strictly increasing, and a first point at 0 is the state the motion
    starts from (as MoveIt sends the robot's current state there; the runner checks it
    against the commanded state and drops it). A zero header stamp means "now".
    The point count is checked first so that a huge goal is rejected in O(1). Positions are
    bounded by MAX_GOAL_POSITION, velocities, accelerations and times by the core's
    MAX_MAGNITUDE, so that each error names the point as the sender numbered it.
    """
    names = list(msg.joint_names)
    if not names:
        raise InvalidInputError('joint_names is empty: name the joints of the goal')
    if len(set(names)) != len(names):
        duplicate = next(n for n in names if names.count(n) > 1)
        raise InvalidInputError(f"joint_names has '{duplicate}' twice: names must be unique")
    count = len(msg.points)
    if count == 0:
        raise InvalidInputError('points is empty: a goal needs at least one point')
    if count > max_points:
        raise InvalidInputError(_too_many_points(count, max_points))
    _check_stamp(msg.header.stamp, 'header.stamp')
    points = _points_at_once(msg.points, len(names))
    if points is None:  # something is wrong: the point by point checks say what, and where
        points = _points_one_by_one(msg.points, names)
    positions, velocities, accelerations, times = points
    if (times == 0).all():
        times = None
    else:
        steps = np.diff(times)
        if (steps <= 0).any():
            k = int(np.argmax(steps <= 0)) + 1
            raise InvalidInputError(
                f'points[{k}].time_from_start is {times[k]:.9g} s after {times[k - 1]:.9g} s: '
                'times must be strictly increasing'
            )
    stamp = stamp_seconds(msg.header.stamp)
    return JointGoal(positions, velocities, accelerations, joint_names=tuple(names),
                     times=times, start_stamp=stamp or None)


def _field_at_once(points, field, m, bound, required):
    """
    Return every point's ``field`` as (N, m), None when no point gives it, or False.

    False when any check fails (a length, a finite value, the bound): the caller then checks
    point by point for the message.
    """
    rows = [getattr(point, field) for point in points]
    lengths = {len(row) for row in rows}
    if lengths == {0} and not required:
        return None
    if lengths != {m}:
        return False
    array = np.array(rows, dtype=float)
    if not np.isfinite(array).all() or (np.abs(array) > bound).any():
        return False
    return array


def _points_at_once(points, m):
    """
    Return ``(positions, velocities, accelerations, times)`` of valid points, or None.

    The points are checked as whole arrays (a 10 000-point goal in milliseconds, not
    seconds); None when a check fails.
    """
    fields = [_field_at_once(points, 'positions', m, MAX_GOAL_POSITION, True),
              _field_at_once(points, 'velocities', m, MAX_MAGNITUDE, False),
              _field_at_once(points, 'accelerations', m, MAX_MAGNITUDE, False)]
    if any(field is False for field in fields):
        return None
    stamps = np.array([(p.time_from_start.sec, p.time_from_start.nanosec) for p in points],
                      dtype=np.int64)
    if (stamps[:, 0] < 0).any() or (stamps[:, 1] >= NANOSECONDS_PER_SECOND).any():
        return None
    times = stamps[:, 0] + stamps[:, 1] * 1e-9
    if (times > MAX_MAGNITUDE).any():
        return None
    return (*fields, times)


def _points_one_by_one(points, names):
    """
    Return what :func:`_points_at_once` returns, checking each point in turn.

    Checking point by point, the error names the first bad point and field as the sender
    numbered them.
    """
    positions, velocities, accelerations, times = [], [], [], []
    for k, point in enumerate(points):
        p = _point_array(k, 'positions', point.positions, names, MAX_GOAL_POSITION)
        if p is None:
            raise InvalidInputError(f'points[{k}].positions is empty: every point needs them')
        positions.append(p)
        velocities.append(_point_array(k, 'velocities', point.velocities, names, MAX_MAGNITUDE))
        accelerations.append(_point_array(k, 'accelerations', point.accelerations, names,
                                          MAX_MAGNITUDE))
        _check_stamp(point.time_from_start, f'points[{k}].time_from_start',
                     allow_negative=False)
        times.append(stamp_seconds(point.time_from_start))
        if times[-1] > MAX_MAGNITUDE:
            raise InvalidInputError(
                f'points[{k}].time_from_start is {times[-1]:.9g} s: must be <= '
                f'{MAX_MAGNITUDE:.6g} s'
            )
    return (np.array(positions), _all_or_none(velocities, 'velocities'),
            _all_or_none(accelerations, 'accelerations'), np.array(times))


def serialized_point_count(data):
    """
    Return the number of points of a CDR-serialized JointTrajectory, read from its bytes.

    The count is read without deserializing the message (rclpy builds a Python object per
    point: a 100 000-point message takes seconds); None when the bytes are too short to say.

    Layout after the 4-byte encapsulation header (byte 1: 1 = little endian): header.stamp
    (int32 sec, uint32 nanosec), header.frame_id (uint32 length with the NUL, then the bytes),
    joint_names (uint32 count, then each string), points (uint32 count, ...); every uint32
    is aligned to 4 bytes from the end of the encapsulation header.
    """
    data = bytes(data)
    if len(data) < 4:
        return None
    order = 'little' if data[1] & 1 else 'big'
    offset = 4 + 8  # encapsulation, stamp

    def uint32():
        nonlocal offset
        offset += (-(offset - 4)) % 4
        if offset + 4 > len(data):
            raise IndexError
        value = int.from_bytes(data[offset:offset + 4], order)
        offset += 4
        return value

    try:
        length = uint32()  # frame_id (``offset += uint32()`` would lose uint32's own advance)
        offset += length
        for _ in range(uint32()):  # joint_names
            length = uint32()
            offset += length
        return uint32()
    except IndexError:
        return None


def joint_goal_from_bytes(data, max_points):
    """
    Return :func:`joint_goal_from_msg` of a serialized JointTrajectory.

    The bytes are a raw subscription's: the node takes goals raw and converts them on its
    planning thread. A goal of more than ``max_points`` points is refused from its bytes,
    before any deserialization.
    """
    from rclpy.serialization import deserialize_message

    count = serialized_point_count(data)
    if count is not None and count > max_points:
        raise InvalidInputError(_too_many_points(count, max_points))
    return joint_goal_from_msg(deserialize_message(data, JointTrajectory), max_points)


def _too_many_points(count, max_points):
    return f'points has {count} points: at most max_goal_points = {max_points}'


def poses_from_msg(msg):
    """
    Return the poses of a geometry_msgs/PoseArray as [(position (3,), quaternion xyzw (4,))].

    Each pose is checked finite with a unit quaternion.
    """
    if len(msg.poses) == 0:
        raise InvalidInputError('poses is empty: a Cartesian goal needs at least one pose')
    poses = []
    for k, pose in enumerate(msg.poses):
        position = np.array([pose.position.x, pose.position.y, pose.position.z])
        o = pose.orientation
        quaternion = np.array([o.x, o.y, o.z, o.w])
        if not (np.isfinite(position).all() and np.isfinite(quaternion).all()):
            raise InvalidInputError(f'poses[{k}] has a non-finite value: {position}, {quaternion}')
        norm = np.linalg.norm(quaternion)
        if abs(norm - 1.0) > 1e-3:
            raise InvalidInputError(
                f'poses[{k}].orientation has norm {norm:.6g}: must be a unit quaternion'
            )
        poses.append((position, quaternion / norm))
    return poses


# -- plans and setpoints out -------------------------------------------------------------------
# A joint_trajectory_controller interpolates points that carry positions, velocities and
# accelerations with quintic splines: between two knots of a piece of degree <= 5 that spline
# IS the piece (the quintic Hermite interpolant is unique), so the knots alone are exact.
EXACT_KNOT_DEGREE = 5


def trajectory_to_msg(trajectory, period_s, stamp_seconds_value, fallback_period_s=None):
    """
    Return the whole trajectory as a JointTrajectory.

    Header stamp = planned start time, time_from_start relative to it.

    ``period_s`` > 0: sampled every ``period_s`` (end included). ``period_s`` == 0: the plan's
    own knots (every break) with positions, velocities and accelerations, exact for a
    quintic-interpolating controller when the plan's degree is <= 5; a higher-degree plan is
    sampled every ``fallback_period_s`` instead.
    """
    start = trajectory.start_time
    if period_s > 0:
        times = trajectory.sample_uniform(period_s).t
    elif trajectory.degree <= EXACT_KNOT_DEGREE or not fallback_period_s:
        times = trajectory.breaks
    else:
        times = trajectory.sample_uniform(fallback_period_s).t
    # Sample at the times as the message will carry them (whole nanoseconds): on a short piece
    # a 0.5 ns mismatch between a knot's time and its values would be amplified by the
    # controller's quintic into a visible acceleration error (about 60 v dt / h^2).
    nanoseconds = np.round((np.asarray(times) - start) * 1e9)
    sample = trajectory.sample(start + nanoseconds * 1e-9)
    msg = JointTrajectory()
    msg.header.stamp = seconds_to_time(stamp_seconds_value)
    msg.joint_names = list(trajectory.joint_names)
    positions = sample.positions.tolist()
    velocities = sample.velocities.tolist()
    accelerations = sample.accelerations.tolist()
    msg.points = [
        JointTrajectoryPoint(positions=positions[i], velocities=velocities[i],
                             accelerations=accelerations[i],
                             time_from_start=seconds_to_duration(t - start))
        for i, t in enumerate(sample.t.tolist())
    ]
    return msg


def serialized_plan(trajectory, period_s, stamp_seconds_value, fallback_period_s=None):
    """
    Return :func:`trajectory_to_msg`, serialized (CDR bytes, as a publisher sends them).

    It is built in a worker process, so that the Python message objects of a long plan and
    their conversion to C never hold the node's interpreter lock (the node publishes the
    bytes as they are).
    """
    from rclpy.serialization import serialize_message

    return serialize_message(trajectory_to_msg(trajectory, period_s, stamp_seconds_value,
                                               fallback_period_s=fallback_period_s))


def prepare_serialization():
    """
    Load what :func:`serialized_plan` needs on its first call.

    That is rclpy and the JointTrajectory type support: the warm-up of the worker that runs
    it (about a second, which would otherwise delay the first plan's publication and the
    statuses queued behind it).
    """
    from rclpy.serialization import serialize_message

    serialize_message(JointTrajectory())


class SetpointWriter:
    """Fills one reusable setpoint message of the configured type (cheap per cycle)."""

    def __init__(self, setpoint_type, joint_names):
        if setpoint_type not in SETPOINT_MESSAGES:
            raise InvalidInputError(
                f"setpoint_type is '{setpoint_type}': must be one of "
                f"{', '.join(SETPOINT_MESSAGES)}"
            )
        self.setpoint_type = setpoint_type
        self.message_type = SETPOINT_MESSAGES[setpoint_type]
        self.msg = self.message_type()
        if setpoint_type == 'joint_state':
            self.msg.name = list(joint_names)
        elif setpoint_type == 'joint_trajectory':
            self.msg.joint_names = list(joint_names)
            self.point = JointTrajectoryPoint()
            self.msg.points = [self.point]

    def write(self, setpoint, stamp):
        """Return the message for ``setpoint`` (a core Setpoint) stamped ``stamp`` (a Time msg)."""
        msg = self.msg
        if self.setpoint_type == 'joint_state':
            msg.header.stamp = stamp
            msg.position = setpoint.positions.tolist()
            msg.velocity = setpoint.velocities.tolist()
        elif self.setpoint_type == 'joint_trajectory':
            msg.header.stamp = stamp
            self.point.positions = setpoint.positions.tolist()
            self.point.velocities = setpoint.velocities.tolist()
            self.point.accelerations = setpoint.accelerations.tolist()
            msg.points = [self.point]
        else:
            msg.data = setpoint.positions.tolist()
        return msg


def setpoint_from_msg(msg):
    """Return (positions, velocities or None, accelerations or None) of any setpoint message."""
    if isinstance(msg, JointState):
        return (np.array(msg.position), np.array(msg.velocity) if len(msg.velocity) else None,
                None)
    if isinstance(msg, JointTrajectory):
        point = msg.points[0]
        return (np.array(point.positions),
                np.array(point.velocities) if len(point.velocities) else None,
                np.array(point.accelerations) if len(point.accelerations) else None)
    return np.array(msg.data), None, None


# -- status ------------------------------------------------------------------------------------
def status_to_msg(status, hardware_id=''):
    """
    Return a GoalStatus as diagnostic_msgs/DiagnosticStatus.

    The message has the name "traj_node" and the KeyValues goal_id, state, duration and
    reason.
    """
    duration = '' if status.duration is None else f'{status.duration:.6f}'
    return DiagnosticStatus(
        level=LEVELS[status.level], name='traj_node', message=status.message,
        hardware_id=hardware_id,
        values=[KeyValue(key='goal_id', value=status.goal_id),
                KeyValue(key='state', value=status.state),
                KeyValue(key='duration', value=duration),
                KeyValue(key='reason', value=status.reason)])


def status_values(msg):
    """Return ``{key: value}`` of a DiagnosticStatus (tests, demo)."""
    return {kv.key: kv.value for kv in msg.values}
