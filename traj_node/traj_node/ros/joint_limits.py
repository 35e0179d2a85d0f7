"""
Joint limits in the format of ros2_control and MoveIt (``joint_limits.yaml``).

Each joint may carry, under ``joint_limits.<joint>.``::

    has_position_limits: true      min_position: -3.14   max_position: 3.14
    has_velocity_limits: true      max_velocity: 2.0
    has_acceleration_limits: true  max_acceleration: 5.0
    has_jerk_limits: true          max_jerk: 50.0

as node parameters (``-p joint_limits.j1.max_velocity:=2.0``, or a parameter file) or in the
file named by the ``joint_limits_file`` parameter (MoveIt's ``joint_limits.yaml``: a top-level
``joint_limits`` mapping; a ROS parameter file with it under ``<node>: ros__parameters:`` is
read as well). A ``max_*`` value counts only where its ``has_*_limits`` is true, as in
ros2_control and MoveIt; a ``has_*_limits: false`` removes the quantity for that joint, also
from the sources below it (ros2_control's ``get_joint_limits`` clears the URDF's limit so).
The effort, deceleration and soft-limit fields of the format are accepted and not used.

Precedence, per joint and quantity (the first that gives one, or removes it, wins):

1. the node's own parameters ``max_velocity``, ``max_acceleration``, ``max_jerk``;
2. ``joint_limits.<joint>.*`` parameters;
3. the ``joint_limits_file``;
4. the URDF (``robot_description``: position range and ``<limit velocity>``).

Every velocity, acceleration and jerk limit, whatever its source, must lie in
:data:`LIMIT_RANGE` (:func:`check_range`): beyond it the planners' durations and rates leave
double precision, and every goal would fail in the planner instead of the value being refused
when it is set.

Everything here but :func:`declare` is pure Python.
"""

import math
import os

import numpy as np
import yaml

from ..core import InvalidInputError

PREFIX = 'joint_limits.'
# quantity -> (its has_* flag, its value fields)
QUANTITIES = {
    'position': ('has_position_limits', ('min_position', 'max_position')),
    'velocity': ('has_velocity_limits', ('max_velocity',)),
    'acceleration': ('has_acceleration_limits', ('max_acceleration',)),
    'jerk': ('has_jerk_limits', ('max_jerk',)),
}
FLAGS = tuple(flag for flag, _ in QUANTITIES.values())
VALUES = tuple(field for _, fields in QUANTITIES.values() for field in fields)
# Fields of the ros2_control / MoveIt format this node has no use for (accepted, ignored).
UNUSED = ('has_deceleration_limits', 'max_deceleration', 'has_effort_limits', 'max_effort',
          'angle_wraparound', 'has_soft_limits', 'k_position', 'k_velocity',
          'soft_lower_limit', 'soft_upper_limit')
FIELDS = FLAGS + VALUES
# The range of a joint's max_velocity, max_acceleration and max_jerk (rad or m based units, per
# second^k): the one of the Cartesian limits (cartesian_limits.LIMIT_RANGE).
LIMIT_RANGE = (1e-9, 1e9)


def declare(node, joint_names):
    """
    Declare ``joint_limits.<joint>.<field>`` for every joint and used field, unset.

    Values are dynamically typed so that a parameter file's ``max_velocity: 2`` (an integer)
    is taken as well as ``2.0``; :func:`from_parameters` checks them.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    for joint in joint_names:
        for field in FIELDS:
            unit = '' if field.startswith('has_') else ' (rad or m based units, per second^k)'
            node.declare_parameter(
                f'{PREFIX}{joint}.{field}', None,
                ParameterDescriptor(description=f'ros2_control/MoveIt joint limit {field} of '
                                    f"joint '{joint}'{unit}.", dynamic_typing=True))


def parameter_names(joint_names):
    """Return the parameter names :func:`declare` declares."""
    return [f'{PREFIX}{joint}.{field}' for joint in joint_names for field in FIELDS]


def from_parameters(params, joint_names):
    """
    Return the ``joint_limits.*`` entries set in ``params`` as ``{joint: {field: value}}``.

    ``params`` is a flat ``{name: value}``; unset ones are None.
    """
    limits = {}
    for joint in joint_names:
        fields = {field: params.get(f'{PREFIX}{joint}.{field}') for field in FIELDS}
        fields = {field: value for field, value in fields.items() if value is not None}
        if fields:
            limits[joint] = fields
    return limits


def load_file(path):
    """
    Load a ``joint_limits.yaml`` as ``{joint: {field: value}}``.

    The YAML is read as ``traj-plan`` reads a request and ROS reads a parameter file: numbers
    with an exponent (``1e3``) are numbers. InvalidInputError names the file and the reason
    (missing, unreadable, not UTF-8, not valid YAML, not the format).
    """
    from ..tools.cli import yaml_error_text, yaml_loader

    where = f"joint_limits_file '{path}'"
    if not os.path.isfile(path):
        raise InvalidInputError(f'{where} does not exist')
    try:
        with open(path, encoding='utf-8') as stream:
            text = stream.read()
    except OSError as error:
        raise InvalidInputError(
            f'{where} cannot be read: {error.strerror or error}') from None
    except UnicodeDecodeError as error:
        raise InvalidInputError(
            f'{where} cannot be read: it is not UTF-8 text (byte {error.start}: '
            f'{error.reason})') from None
    try:
        # Numbers with an exponent (1e3) are numbers, as in a --params-file.
        data = yaml.load(text, Loader=yaml_loader())
    except yaml.YAMLError as error:
        raise InvalidInputError(
            f'{where} cannot be read: not valid YAML{yaml_error_text(error)}') from None
    if isinstance(data, dict) and 'joint_limits' not in data:
        # A ROS parameter file: <node name or /**>: {ros__parameters: {joint_limits: ...}}
        for section in data.values():
            if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict) \
                    and 'joint_limits' in section['ros__parameters']:
                data = section['ros__parameters']
                break
    if not isinstance(data, dict) or not isinstance(data.get('joint_limits'), dict):
        raise InvalidInputError(f"{where} has no 'joint_limits' mapping of joints "
                                "(the format of MoveIt's joint_limits.yaml)")
    limits = {}
    for joint, fields in data['joint_limits'].items():
        if not isinstance(fields, dict):
            raise InvalidInputError(f'{where}: joint_limits.{joint} is {fields!r}: must be a '
                                    'mapping of limit fields')
        limits[str(joint)] = dict(fields)
    return limits


def _flag(value, name):
    if not isinstance(value, bool):
        raise InvalidInputError(f'{name} is {value!r}: must be true or false')
    return value


def _number(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise InvalidInputError(f'{name} is {value!r}: must be a finite number')
    return float(value)


def parse_joint(fields, joint, source):
    """
    Parse one joint's fields into the ``{quantity: value}`` they set.

    ``"position": (min, max)``, or a positive float for ``velocity``, ``acceleration``,
    ``jerk``; None for a quantity whose ``has_*_limits`` is false (removed). Quantities
    without their flag are left out. ``source`` prefixes the field names in errors (e.g.
    ``"joint_limits.j1."``).
    """
    for field in fields:
        if field not in FIELDS and field not in UNUSED:
            raise InvalidInputError(
                f"{source}{field} is not a joint limit field (known: {', '.join(FIELDS)})")
    result = {}
    for quantity, (flag, names) in QUANTITIES.items():
        given = [name for name in names if name in fields]
        enabled = flag in fields and _flag(fields[flag], source + flag)
        if not enabled:
            if given and flag not in fields:
                raise InvalidInputError(
                    f'{source}{given[0]} is set without {source}{flag}: set {flag} to true '
                    'for it to count (as in ros2_control and MoveIt)')
            if flag in fields:
                result[quantity] = None  # has_*_limits: false: no limit
            continue
        missing = [name for name in names if name not in fields]
        if missing:
            raise InvalidInputError(f'{source}{flag} is true but {source}{missing[0]} is not '
                                    'set')
        values = [_number(fields[name], source + name) for name in names]
        if quantity == 'position':
            if not values[0] < values[1]:
                raise InvalidInputError(
                    f'{source}min_position = {values[0]:g} is not below {source}max_position '
                    f'= {values[1]:g}')
            result[quantity] = (values[0], values[1])
        else:
            if not values[0] > 0:
                raise InvalidInputError(f'{source}{names[0]} is {values[0]:g}: must be > 0')
            result[quantity] = values[0]
    return result


def resolve(joint_names, explicit, parameter_limits, file_limits, urdf):
    """
    Every joint's limits by the precedence in the module docstring.

    :param explicit: ``{"max_velocity": (n,) or None, "max_acceleration": ..., "max_jerk": ...}``
        from the node's own parameters.
    :param parameter_limits: ``{joint: {field: value}}`` from ``joint_limits.*`` parameters.
    :param file_limits: the same from the ``joint_limits_file`` (joints of other robots'
        groups may be in it; only ``joint_names`` are read), or None.
    :param urdf: ``(max_velocity (n,) with NaN where none, position_limits (n, 2))`` or None.
    :returns: ``(arrays, position_limits (n, 2), sources)``: ``arrays`` is
        ``{"max_velocity": (n,) or None, "max_acceleration": ..., "max_jerk": ...}``, None
        where no source gives that quantity; ``sources[key][j]`` names where joint j's value
        came from ("parameter max_velocity", "joint_limits parameters", "joint_limits_file",
        "URDF", or None).
    :raises InvalidInputError: a malformed field, naming it; a quantity some joints have and
        others lack, naming the first joint without it.
    """
    n = len(joint_names)
    parsed = []
    for label, limits in (('parameter', parameter_limits), ('file', file_limits)):
        joints = {}
        for joint in joint_names:
            fields = (limits or {}).get(joint)
            if fields:
                source = PREFIX + joint + '.' if label == 'parameter' else \
                    f'joint_limits_file: joint_limits.{joint}.'
                joints[joint] = parse_joint(fields, joint, source)
        parsed.append((label, joints))
    urdf_velocity, urdf_positions = urdf if urdf is not None else (None, None)
    arrays, sources = {}, {}
    for quantity in ('velocity', 'acceleration', 'jerk'):
        key = 'max_' + quantity
        if explicit.get(key) is not None:
            arrays[key] = np.asarray(explicit[key], dtype=float)
            sources[key] = ['parameter ' + key] * n
            continue
        values, origin, removed = np.full(n, np.nan), [None] * n, [None] * n
        for j, joint in enumerate(joint_names):
            for label, joints in parsed:
                if quantity in joints.get(joint, {}):
                    where = ('joint_limits parameters' if label == 'parameter'
                             else 'joint_limits_file')
                    if joints[joint][quantity] is None:
                        removed[j] = where
                    else:
                        values[j], origin[j] = joints[joint][quantity], where
                    break
            else:
                if quantity == 'velocity' and urdf_velocity is not None \
                        and np.isfinite(urdf_velocity[j]):
                    values[j], origin[j] = urdf_velocity[j], 'URDF'
        if np.isnan(values).all():
            arrays[key] = None
        elif np.isnan(values).any():
            j = int(np.argmax(np.isnan(values)))
            have = joint_names[int(np.argmax(~np.isnan(values)))]
            state = ('is not set' if removed[j] is None else
                     f'is removed (has_{quantity}_limits: false in the {removed[j]})')
            raise InvalidInputError(
                f"{key} of joint '{joint_names[j]}' {state} while joint '{have}' has one "
                f'(from {origin[int(np.argmax(~np.isnan(values)))]}): the planners need it '
                f'for every joint or none; give it as joint_limits.{joint_names[j]}.{key} '
                f'(with has_{quantity}_limits: true) or in the {key} parameter')
        else:
            arrays[key] = values
        sources[key] = origin
    positions = np.tile([-np.inf, np.inf], (n, 1)) if urdf_positions is None \
        else np.array(urdf_positions, dtype=float)
    for j, joint in enumerate(joint_names):
        for _, joints in parsed:
            if 'position' in joints.get(joint, {}):
                given = joints[joint]['position']
                positions[j] = (-np.inf, np.inf) if given is None else given
                break
    return arrays, positions, sources


def check_range(arrays, sources, joint_names):
    """
    Refuse a limit of :func:`resolve`'s ``arrays`` outside :data:`LIMIT_RANGE`.

    The InvalidInputError names the value as its source gives it (the ``max_*`` parameter,
    the ``joint_limits.<joint>.*`` parameter, the ``joint_limits_file`` entry or the URDF's
    ``<limit velocity>``), the value and the range. Values <= 0 are left to the checks that
    say they must be > 0.
    """
    low, high = LIMIT_RANGE
    for key, values in arrays.items():
        if values is None:
            continue
        for j, value in enumerate(values):
            if not 0 < value or low <= value <= high:
                continue
            joint, source = joint_names[j], sources[key][j]
            if source == 'joint_limits parameters':
                name = f'{PREFIX}{joint}.{key}'
            elif source == 'joint_limits_file':
                name = f'joint_limits_file: joint_limits.{joint}.{key}'
            elif source == 'URDF':
                name = f"robot_description: <limit velocity> of joint '{joint}'"
            else:
                name = f"{key} of joint '{joint}'"
            raise InvalidInputError(f'{name} is {value:g}: must be in [{low:g}, {high:g}]')
