"""
The node's parameters, each declared once, as a typed record: :data:`SCHEMA`.

In the manner of ROS 2's generate_parameter_library, everything else about a parameter is
generated from its :class:`ParameterSpec`: its declaration and descriptor on the node (type,
range, read-only, description; :mod:`.parameters`), the field of
:class:`~traj_node.ros.config.NodeConfig` it fills (:mod:`.config`), the generic checks of its
value (type, range, choice; :func:`checked`) and its row of the parameter table in
docs/node.md (:mod:`traj_node.tools.doc_tables`). The per-joint ``joint_limits.<joint>.*``
parameters are declared by :mod:`.joint_limits`.

A parameter fills one of:

- a direct field of NodeConfig of its own name (the value checked and converted);
- a field of a nested record, for a dotted name under a group of :data:`GROUPS`
  (``diagnostics.stall_time`` fills ``config.diagnostics.stall_time``);
- a derived field, which make_config computes from it and other parameters (``limits`` from
  ``max_velocity``, ``joint_limits_file``, ``robot_description``...);
- nothing, for a parameter the node reads before any config (``lifecycle``).

Plain Python, no rclpy: NodeConfig is built from the schema in the planning worker too.
"""

from dataclasses import dataclass
import numbers

import numpy as np

from .diagnostics import Thresholds
from ..cartesian.timelaw import CARTESIAN_TIME_LAWS
from ..core import InvalidInputError, method_names

SETPOINT_TYPES = ('joint_state', 'joint_trajectory', 'float64_multi_array')


class _NoDefault:
    """The default of a parameter declared without a value (its type only, or unset)."""

    def __repr__(self):
        return 'NO_DEFAULT'

    def __reduce__(self):
        return 'NO_DEFAULT'


NO_DEFAULT = _NoDefault()


def _is_bool(value):
    return isinstance(value, (bool, np.bool_))


def _is_integer(value):
    return isinstance(value, numbers.Integral) and not _is_bool(value)


def _is_number(value):
    return isinstance(value, numbers.Real) and not _is_bool(value)


def _is_string(value):
    return isinstance(value, str)


@dataclass(frozen=True)
class Kind:
    """
    A parameter type: its name in the docs, the values it takes and their conversion.

    ``array``: a sequence of such values (a list, tuple, array.array or numpy array).
    ``dynamic``: declared with dynamic_typing and no value (ROS then takes an integer as well
    as a double from a parameter file).
    """

    label: str
    noun: str
    accepts: object
    convert: object
    array: bool = False
    dynamic: bool = False

    def takes(self, value):
        """Return whether ``value`` is a value of this type."""
        if not self.array:
            return self.accepts(value)
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            return False
        return all(self.accepts(item) for item in value)

    def python(self, value):
        """Return ``value`` as the NodeConfig field holds it."""
        if self.array:
            return [self.convert(item) for item in value]
        return self.convert(value)


BOOL = Kind('bool', 'true or false', _is_bool, bool)
INTEGER = Kind('integer', 'an integer', _is_integer, int)
DOUBLE = Kind('double', 'a number', _is_number, float)
STRING = Kind('string', 'a string', _is_string, str)
DOUBLE_ARRAY = Kind('double[]', 'a list of numbers', _is_number, float, array=True)
STRING_ARRAY = Kind('string[]', 'a list of strings', _is_string, str, array=True)
NUMBER = Kind('number', 'a number', _is_number, float, dynamic=True)


@dataclass(frozen=True)
class Range:
    """
    The closed range [low, high] of a number; ``(low, high]`` with ``open_low``.

    ROS descriptors know only closed ranges: an open lower bound is declared as the closed one
    and refused by :meth:`ParameterSpec.check`.
    """

    low: float
    high: float
    open_low: bool = False

    def __contains__(self, value):
        above = value > self.low if self.open_low else value >= self.low
        return bool(above and value <= self.high)

    def __str__(self):
        return f"{'(' if self.open_low else '['}{self.low:g}, {self.high:g}]"


@dataclass(frozen=True)
class ParameterSpec:
    """
    One parameter of the node: its declaration, its checks and the NodeConfig field it fills.

    ``default``: :data:`NO_DEFAULT` when declared without a value. ``bounds``: a
    :class:`Range` or None. ``choices``: the values it may take (a sequence, or a callable
    returning one, read at each check), or None. ``field``: the NodeConfig field it fills,
    by default its name (dotted under a group of :data:`GROUPS`), None for none. ``derived``:
    make_config computes ``field`` from this parameter and others.
    """

    name: str
    kind: Kind
    default: object
    description: str
    read_only: bool = False
    bounds: Range = None
    choices: object = None
    field: str = ''
    derived: bool = False

    def __post_init__(self):
        if self.field == '':
            object.__setattr__(self, 'field', self.name)

    @property
    def direct(self):
        """Return whether the value fills a NodeConfig field (or a group's) as it is."""
        return self.field is not None and not self.derived

    def allowed(self):
        """Return the values the parameter may take, or None when any of its type."""
        if self.choices is None:
            return None
        return tuple(self.choices() if callable(self.choices) else self.choices)

    def check(self, value):
        """
        Return ``value`` checked and converted; InvalidInputError naming the parameter.

        None (not set) gives the default (None when there is none).
        """
        if value is None:
            return None if self.default is NO_DEFAULT else self.default
        if not self.kind.takes(value):
            raise InvalidInputError(f'{self.name} is {value!r}: must be {self.kind.noun}')
        if self.bounds is not None and value not in self.bounds:
            raise InvalidInputError(f'{self.name} is {value}: must be in {self.bounds}')
        allowed = self.allowed()
        if allowed is not None and value not in allowed:
            raise InvalidInputError(
                f"{self.name} is '{value}': must be one of {', '.join(allowed)}")
        return self.kind.python(value)


def _spec(name, kind, default, description, **details):
    return ParameterSpec(name, kind, default, description, **details)


def _derived(field):
    return {'field': field, 'derived': True}


# Dotted names under these prefixes fill a field of the record: NodeConfig.<prefix> is one.
GROUPS = {'diagnostics': Thresholds}

SCHEMA = (
    _spec('joint_names', STRING_ARRAY, NO_DEFAULT, 'Joints this node commands, in setpoint '
          'order (required).', read_only=True),
    _spec('control_rate', DOUBLE, 100.0, 'Setpoint streaming rate, Hz.', read_only=True,
          bounds=Range(1.0, 5000.0)),
    _spec('method', STRING, 'ruckig', 'Planner method for goals without times (a registered '
          'method: traj-plan --help lists them).', choices=method_names),
    _spec('timed_method', STRING, 'quintic', 'Planner method for goals with time_from_start.',
          choices=method_names),
    _spec('max_velocity', DOUBLE_ARRAY, NO_DEFAULT, 'Per-joint velocity limit (one value = '
          'every joint, each in [1e-9, 1e9]); overrides joint_limits.* and the URDF.',
          **_derived('limits')),
    _spec('max_acceleration', DOUBLE_ARRAY, NO_DEFAULT, 'Per-joint acceleration limit (here '
          'or in joint_limits.*; each in [1e-9, 1e9]); overrides joint_limits.*.',
          **_derived('limits')),
    _spec('max_jerk', DOUBLE_ARRAY, NO_DEFAULT, 'Per-joint jerk limit (here or in '
          'joint_limits.*; each in [1e-9, 1e9]); overrides joint_limits.*.',
          **_derived('limits')),
    _spec('joint_limits_file', STRING, '', 'A joint_limits.yaml (ros2_control / MoveIt '
          'format); below the joint_limits.<joint>.* parameters, above the URDF.',
          **_derived('limits')),
    _spec('velocity_scaling', DOUBLE, 1.0, 'Factor (0, 1] on max_velocity.',
          bounds=Range(0.0, 1.0, open_low=True), **_derived('limits')),
    _spec('acceleration_scaling', DOUBLE, 1.0, 'Factor (0, 1] on max_acceleration and '
          'max_jerk.', bounds=Range(0.0, 1.0, open_low=True), **_derived('limits')),
    _spec('robot_description', STRING, '', 'URDF XML: velocity and position limits, '
          'Cartesian chain.', read_only=True),
    _spec('base_link', STRING, '', 'Base frame of the Cartesian chain (frame_id of cartesian '
          'goals).', read_only=True),
    _spec('tip_link', STRING, '', 'Tip frame of the Cartesian chain.', read_only=True),
    _spec('setpoint_type', STRING, 'joint_state', 'Message type of ~/setpoint: '
          + ' | '.join(SETPOINT_TYPES) + '.', read_only=True, choices=SETPOINT_TYPES),
    _spec('joint_states_topic', STRING, 'joint_states', 'Measured joint states (start state '
          'when idle).', read_only=True),
    _spec('publish_trajectory', BOOL, True, 'Publish each planned trajectory on '
          '~/joint_trajectory.'),
    _spec('trajectory_period', DOUBLE, 0.0, 'Sample period of ~/joint_trajectory, s (0 = the '
          "plan's knots with p/v/a: exact for a quintic-interpolating controller up to degree "
          '5; higher degrees sampled at the control period).', bounds=Range(0.0, 10.0)),
    _spec('initial_positions', DOUBLE_ARRAY, NO_DEFAULT, 'Start positions when no '
          'joint_states arrive (within the position limits, else refused).', read_only=True,
          **_derived('initial_positions')),
    _spec('scale_infeasible_timing', BOOL, False, 'Slow down timed goals that break a limit '
          'instead of rejecting them.'),
    _spec('simulate', BOOL, False, 'Run a simulated robot in the same process (publishes '
          'joint_states).', read_only=True),
    _spec('realtime_priority', INTEGER, 0, 'SCHED_FIFO priority of the streaming thread '
          '(1..99; 0 = normal scheduling). Needs CAP_SYS_NICE or an rtprio limit; falls back '
          'to normal scheduling with a warning.', read_only=True, bounds=Range(0, 99)),
    _spec('max_goal_points', INTEGER, 10000, 'Largest number of points in one goal.',
          bounds=Range(1, 10000)),
    _spec('max_resync_distance', DOUBLE, 0.1, 'At rest, joint_states further than this from '
          'the commanded position (rad or m, any joint) are not taken as the start state: the '
          'goal is rejected and the stream holds the commanded state. The first point of a '
          'goal at time_from_start 0 (its start state) must lie within it too.',
          bounds=Range(0.0, 1e4)),
    _spec('min_resync_distance', DOUBLE, 1e-3, 'At rest, joint_states within this of the '
          'commanded position (rad or m, every joint) do not move the start state: the motion '
          'starts from the commanded state, so the stream does not step by a tracking error. '
          'Further (up to max_resync_distance) the motion starts from the measured position.',
          bounds=Range(0.0, 1e4)),
    _spec('planning_process', BOOL, True, 'Plan in a worker process, so that planning never '
          "holds the interpreter lock the setpoint stream needs (false: in the node's "
          'process).', read_only=True),
    _spec('lifecycle', BOOL, False, 'Run as a managed (lifecycle) node, as the '
          'traj_node_lifecycle executable does: configure reads the robot and the limits, '
          'activate starts the stream, deactivate stops it jerk-limited and ends every goal.',
          read_only=True, field=None),
    # The node's Cartesian names are aliases of Pilz's (see cartesian_limits): unset here so
    # that a value given under both names can be checked; the defaults apply in
    # cartesian_limits.resolve. Dynamically typed: a parameter declared with a type and no
    # value makes rclpy's get_parameters service answer nothing for the whole request.
    _spec('max_linear_velocity', NUMBER, NO_DEFAULT, 'Cartesian goals: tip speed limit, m/s, '
          'in [1e-9, 1e9] (default 0.25; alias of cartesian_limits.max_trans_vel).',
          **_derived('cartesian_limits')),
    _spec('max_linear_acceleration', NUMBER, NO_DEFAULT, 'Cartesian goals: tip acceleration '
          'limit, m/s^2, in [1e-9, 1e9] (default 1.0; alias of cartesian_limits.max_trans_acc).',
          **_derived('cartesian_limits')),
    _spec('max_angular_velocity', NUMBER, NO_DEFAULT, 'Cartesian goals: tip angular speed '
          'limit, rad/s, in [1e-9, 1e9] (default 1.0; alias of cartesian_limits.max_rot_vel).',
          **_derived('cartesian_limits')),
    _spec('cartesian_limits.max_trans_vel', NUMBER, NO_DEFAULT, 'Pilz name of '
          'max_linear_velocity, m/s.', **_derived('cartesian_limits')),
    _spec('cartesian_limits.max_trans_acc', NUMBER, NO_DEFAULT, 'Pilz name of '
          'max_linear_acceleration, m/s^2.', **_derived('cartesian_limits')),
    _spec('cartesian_limits.max_trans_dec', NUMBER, NO_DEFAULT, "Pilz's deceleration limit "
          '(< 0, magnitude in [1e-9, 1e9]), m/s^2: the linear acceleration limit is the '
          'smaller of it (in magnitude) and max_trans_acc.', **_derived('cartesian_limits')),
    _spec('cartesian_limits.max_rot_vel', NUMBER, NO_DEFAULT, 'Pilz name of '
          'max_angular_velocity, rad/s.', **_derived('cartesian_limits')),
    _spec('max_angular_acceleration', DOUBLE, 4.0, 'Cartesian goals: angular acceleration '
          'limit, rad/s^2.', bounds=Range(1e-6, 1000.0), **_derived('cartesian_limits')),
    _spec('max_linear_jerk', NUMBER, NO_DEFAULT, 'Cartesian goals: tip jerk limit, m/s^3, in '
          '[1e-9, 1e9] (unset: none; the ruckig and jerk_limited_profile time laws need it, '
          'and a quintic law keeps it too).', **_derived('cartesian_limits')),
    _spec('max_angular_jerk', NUMBER, NO_DEFAULT, 'Cartesian goals: tip angular jerk limit, '
          'rad/s^3, in [1e-9, 1e9] (unset: none; those laws need it where the tool turns).',
          **_derived('cartesian_limits')),
    _spec('blend_radius', DOUBLE, 0.0, 'Cartesian goals: corner blend radius, m.',
          bounds=Range(0.0, 10.0)),
    _spec('cartesian_time_law', STRING, 'quintic', 'Cartesian goals: time law on arc length ('
          + ' | '.join(CARTESIAN_TIME_LAWS) + ').', choices=CARTESIAN_TIME_LAWS),
    _spec('scene_file', STRING, '', 'Scene YAML of obstacles (traj_node.collision.scene); with '
          'it every plan is checked for collisions (robot geometry from robot_description).',
          read_only=True, **_derived('scene')),
    _spec('avoid_collisions', BOOL, False, 'Plan untimed joint goals around the obstacles '
          '(method collision_free); needs scene_file.'),
    _spec('diagnostics.min_rate_fraction', DOUBLE, 0.95, "/diagnostics: WARN when the stream's "
          'rate over the last second is below this fraction of control_rate.',
          bounds=Range(0.0, 1.0)),
    _spec('diagnostics.max_lateness_periods', DOUBLE, 0.5, '/diagnostics: WARN when a setpoint '
          'was later than this many control periods.', bounds=Range(0.0, 1e3)),
    _spec('diagnostics.stall_time', DOUBLE, 0.25, '/diagnostics: ERROR when no setpoint was '
          'streamed for this long, s.', bounds=Range(1e-3, 60.0)),
    _spec('diagnostics.max_planning_time', DOUBLE, 0.5, '/diagnostics: WARN when a plan took '
          'longer, s.', bounds=Range(1e-3, 600.0)),
    _spec('diagnostics.max_joint_states_age', DOUBLE, 0.5, '/diagnostics: WARN when the last '
          'joint_states reading is older, s.', bounds=Range(1e-3, 600.0)),
    _spec('allow_partial_joints_goal', BOOL, False, '~/follow_joint_trajectory: accept goals '
          'that name only some of the joints (the others hold).'),
    _spec('feedback_rate', DOUBLE, 20.0, '~/follow_joint_trajectory and ~/execute_cartesian: '
          'feedback rate, Hz.', read_only=True, bounds=Range(0.1, 1000.0)),
    _spec('header_age_tolerance', DOUBLE, 0.5, '~/follow_joint_trajectory: a non-zero '
          'header.stamp further in the past than this (s), or than the goal_time_tolerance, '
          'is refused (OLD_HEADER_TIMESTAMP); a younger one starts now.',
          bounds=Range(0.0, 3600.0)),
    _spec('simulate_time_constant', DOUBLE, 0.02, 'simulate: first-order lag of the simulated '
          'robot, s (0 follows the setpoints exactly).', read_only=True,
          bounds=Range(0.0, 100.0)),
    # A string, not a string array: an array parameter without a default stays uninitialised,
    # and rclpy then answers a get_parameters request naming it with nothing at all.
    _spec('simulate_stuck_joints', STRING, '', 'simulate: joints of the simulated robot that '
          'stay where they are whatever is commanded (names separated by commas).',
          read_only=True, **_derived('simulate_stuck_joints')),
)

BY_NAME = {spec.name: spec for spec in SCHEMA}


def group_of(spec, groups=None):
    """Return ``(group, attribute)`` of a parameter filling a nested record, or None."""
    group, _, attribute = (spec.field or '').partition('.')
    return (group, attribute) if attribute and group in (groups or GROUPS) else None


def checked(params, specs=SCHEMA):
    """
    Return ``{name: value}`` of every parameter of ``specs``, checked and converted.

    ``params`` is ``{name: value}`` (None or absent: not set, the default applies, None when
    there is none). Each value is checked against its type, range and choices;
    InvalidInputError names the first bad parameter.
    """
    return {spec.name: spec.check(params.get(spec.name)) for spec in specs}


def direct_fields(values, specs=SCHEMA, groups=None):
    """
    Return the NodeConfig fields the direct parameters of ``specs`` fill, ``{field: value}``.

    ``values`` are :func:`checked`'s. A parameter under a group of :data:`GROUPS` (or
    ``groups``) fills an attribute of that group's record, one record per group.
    """
    groups = GROUPS if groups is None else groups
    fields, grouped = {}, {}
    for spec in specs:
        if not spec.direct:
            continue
        nested = group_of(spec, groups)
        if nested:
            grouped.setdefault(nested[0], {})[nested[1]] = values[spec.name]
        else:
            fields[spec.field] = values[spec.name]
    for group, attributes in grouped.items():
        fields[group] = groups[group](**attributes)
    return fields
