"""
The node's parameters on rclpy: declared from :data:`.schema.SCHEMA`, read into a NodeConfig.

Each parameter is declared once, in :mod:`.schema`; here its declaration and descriptor
(description, read-only, FloatingPointRange / IntegerRange, dynamic typing) come from it, and
:func:`make_config` checks every value against it (type, range, choice among a set, in the
manner of generate_parameter_library's ``one_of``, ``gt_eq``, ``lt_eq`` in ros2_controllers),
fills the direct fields of :class:`NodeConfig` by walking it, and computes the derived ones
(the limits, the Cartesian limits, the scene, the stuck joints).

Read-only parameters are those whose change at run time makes no sense (the joint set, the
rate of the streaming thread, the message type of the setpoint publisher, the robot model).
Limits, scalings and methods may change at run time; they apply to the next goal.
"""

import threading

import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

from . import cartesian_limits, joint_limits, schema
from .config import NodeConfig
from .schema import SETPOINT_TYPES  # noqa: F401  (the setpoint_type choices)
from ..cartesian.robot_model import RobotModel
from ..core import InvalidInputError, Limits

RCLPY_TYPES = {
    schema.BOOL: Parameter.Type.BOOL,
    schema.INTEGER: Parameter.Type.INTEGER,
    schema.DOUBLE: Parameter.Type.DOUBLE,
    schema.STRING: Parameter.Type.STRING,
    schema.DOUBLE_ARRAY: Parameter.Type.DOUBLE_ARRAY,
    schema.STRING_ARRAY: Parameter.Type.STRING_ARRAY,
    schema.NUMBER: Parameter.Type.NOT_SET,
}


def rclpy_default(spec):
    """
    Return the value ``spec`` is declared with.

    Its default; without one its Parameter.Type (declared uninitialised), or None for a
    dynamically typed one.
    """
    if spec.default is not schema.NO_DEFAULT:
        return spec.default
    return None if spec.kind.dynamic else RCLPY_TYPES[spec.kind]


def descriptor_fields(spec):
    """Return the ParameterDescriptor keywords of ``spec`` beyond its description."""
    fields = {'read_only': spec.read_only}
    if spec.kind.dynamic:
        fields['dynamic_typing'] = True
    if spec.bounds is not None:
        if spec.kind is schema.INTEGER:
            fields['integer_range'] = [IntegerRange(
                from_value=int(spec.bounds.low), to_value=int(spec.bounds.high), step=0)]
        else:
            fields['floating_point_range'] = [FloatingPointRange(
                from_value=float(spec.bounds.low), to_value=float(spec.bounds.high), step=0.0)]
    return fields


def descriptor(spec):
    """
    Return the ParameterDescriptor ``spec`` is declared with.

    Its ``additional_constraints`` name what the ranges cannot say: the choices (as they are
    now) and an open lower bound.
    """
    constraints = []
    if spec.bounds is not None and spec.bounds.open_low:
        constraints.append(f'in {spec.bounds}')
    if spec.choices is not None:
        constraints.append(f"one of {', '.join(spec.allowed())}")
    return ParameterDescriptor(description=spec.description,
                               additional_constraints='; '.join(constraints),
                               **descriptor_fields(spec))


# name -> (declared value, description, read_only, descriptor keywords), in schema order.
PARAMETERS = {spec.name: (rclpy_default(spec), spec.description, spec.read_only,
                          descriptor_fields(spec)) for spec in schema.SCHEMA}


def declare(node):
    """
    Declare every parameter of :data:`.schema.SCHEMA` on ``node``, and its joint limits.

    The joint limits are the ``joint_limits.<joint>.*`` of each of its ``joint_names``
    (:mod:`.joint_limits`).
    """
    for spec in schema.SCHEMA:
        node.declare_parameter(spec.name, rclpy_default(spec), descriptor(spec))
    joint_limits.declare(node, _joint_names(node))


def _joint_names(node):
    try:
        return list(node.get_parameter('joint_names').value or [])
    except ParameterUninitializedException:
        return []


def values(node):
    """
    Return ``{name: value}`` of the declared parameters (None when not set).

    A value that :func:`on_set_callback` has accepted counts at once, although rclpy stores
    it only once every set callback has returned: a configuration built meanwhile on another
    thread (a robot_description applied) sees it. Once stored it is the parameter's own
    (:func:`on_stored_callback` drops it), so a value set later by any means is never hidden.
    """
    result = {}
    for name in list(schema.BY_NAME) + joint_limits.parameter_names(_joint_names(node)):
        try:
            result[name] = node.get_parameter(name).value
        except ParameterUninitializedException:
            result[name] = None
    with _ACCEPTED_LOCK:  # the post-set callback drops entries from another thread
        accepted = dict(node.__dict__.get(ACCEPTED_VALUES) or {})
    result.update({name: value for name, value in accepted.items() if name in result})
    return result


# The node attribute holding the parameter values on_set_callback accepted and rclpy has not
# stored yet, {name: value}.
ACCEPTED_VALUES = 'accepted_parameter_values'
_ACCEPTED_LOCK = threading.Lock()


def _accept(node, given):
    with _ACCEPTED_LOCK:
        accepted = node.__dict__.setdefault(ACCEPTED_VALUES, {})
        previous = {name: accepted[name] for name in given if name in accepted}
        accepted.update(given)
    return previous


def _withdraw(node, given, previous):
    """Undo :func:`_accept` of ``given`` (its values only: a later set's stay)."""
    with _ACCEPTED_LOCK:
        accepted = node.__dict__.get(ACCEPTED_VALUES, {})
        for name, value in given.items():
            if accepted.get(name) is value:
                if name in previous:
                    accepted[name] = previous[name]
                else:
                    del accepted[name]


def forget_accepted(node):
    """Drop every accepted value not stored yet (the callbacks are gone: none will be)."""
    with _ACCEPTED_LOCK:
        node.__dict__.pop(ACCEPTED_VALUES, None)


def on_stored_callback(node):
    """
    Return a post-set-parameters callback dropping the accepted values rclpy has stored.

    From then on :func:`values` reads them from the parameters, as it reads a value set
    while no set callback runs (a lifecycle node's while unconfigured).
    """
    def callback(stored):
        with _ACCEPTED_LOCK:
            accepted = node.__dict__.get(ACCEPTED_VALUES, {})
            for parameter in stored:
                if parameter.name in accepted and accepted[parameter.name] is parameter.value:
                    del accepted[parameter.name]

    return callback


def _joint_array(value, name, joint_names):
    """(n,) float array from a parameter list (one value broadcast), or None when empty."""
    if value is None or len(value) == 0:
        return None
    array = np.asarray(list(value), dtype=float)
    if array.size == 1:
        array = np.full(len(joint_names), array[0])
    if array.size != len(joint_names):
        raise InvalidInputError(
            f'{name} has {array.size} values: expected 1 or {len(joint_names)} '
            f'(one per joint of {list(joint_names)})'
        )
    if not np.isfinite(array).all():
        raise InvalidInputError(f'{name} is {array.tolist()}: every value must be finite')
    return array


def make_config(params):
    """
    Build a checked :class:`NodeConfig` from ``{name: value}``; InvalidInputError with the reason.

    Every value is checked by its schema entry (type, range, choices); the direct fields are
    the schema's. Joint limits come from the node's ``max_*`` parameters, then
    ``joint_limits.*`` parameters, then ``joint_limits_file``, then ``robot_description``
    (:mod:`.joint_limits`), each within :data:`.joint_limits.LIMIT_RANGE` whatever its
    source; Cartesian limits under Pilz's names or the node's (:mod:`.cartesian_limits`).
    """
    names = list(params.get('joint_names') or [])
    if not names:
        raise InvalidInputError('joint_names is required: list the joints this node commands')
    if len(set(names)) != len(names):
        duplicate = next(n for n in names if names.count(n) > 1)
        raise InvalidInputError(f"joint_names has '{duplicate}' twice: names must be unique")
    value = schema.checked(params)
    fields = schema.direct_fields(value)

    urdf = None
    if fields['robot_description']:
        model = RobotModel.from_urdf(fields['robot_description'], 'robot_description')
        urdf = model.joint_limits(names)
    explicit = {name: _joint_array(value[name], name, names)
                for name in ('max_velocity', 'max_acceleration', 'max_jerk')}
    file_limits = (joint_limits.load_file(value['joint_limits_file'])
                   if value['joint_limits_file'] else None)
    arrays, position_limits, sources = joint_limits.resolve(
        names, explicit, joint_limits.from_parameters(params, names), file_limits, urdf)
    joint_limits.check_range(arrays, sources, names)
    for name, array in arrays.items():
        if array is None:
            urdf_too = ', or a <limit velocity> in robot_description' \
                if name == 'max_velocity' else ''
            raise InvalidInputError(
                f'{name} is not set (the {name} parameter, joint_limits.<joint>.{name}, '
                f'joint_limits_file{urdf_too}): the online generator needs it')
    limits = Limits.create(names, **arrays, min_position=position_limits[:, 0],
                           max_position=position_limits[:, 1],
                           scaling_velocity=value['velocity_scaling'],
                           scaling_acceleration=value['acceleration_scaling'])
    initial = _joint_array(value['initial_positions'], 'initial_positions', names)
    if initial is not None:
        # The first commanded state: beyond a position limit no goal could start from it (as
        # joint_states there are not taken as a start state).
        limits.check_positions(initial, 'initial_positions', names)
    from .obstacles import load_node_scene  # collision checks: only with a scene file

    scene = load_node_scene(fields['robot_description'], fields['base_link'], names,
                            value['scene_file'])
    if fields['avoid_collisions'] and scene is None:
        raise InvalidInputError('avoid_collisions is true without scene_file: there are no '
                                'obstacles to avoid')
    return NodeConfig(
        **fields,
        limits=limits,
        initial_positions=initial,
        cartesian_limits=cartesian_limits.resolve(params),
        scene=scene,
        simulate_stuck_joints=_stuck_joints(value['simulate_stuck_joints'], names),
    )


def _stuck_joints(value, names):
    """Return the joint names of a comma-separated ``simulate_stuck_joints``, checked."""
    stuck = tuple(name.strip() for name in (value or '').split(',') if name.strip())
    unknown = [name for name in stuck if name not in names]
    if unknown:
        raise InvalidInputError(f"simulate_stuck_joints names '{unknown[0]}': not in "
                                f"joint_names ({', '.join(names)})")
    return stuck


def on_set_callback(node, apply, overrides=dict):
    """
    Return a set-parameters callback that applies a valid config.

    The new values must make a valid config, then ``apply(config)``.

    ``overrides()`` returns values that replace the parameters' (e.g. the robot_description
    topic's). Returns SetParametersResult(successful=False, reason=...) with the config error
    otherwise. The accepted values count for :func:`values` from before ``apply`` on.

    Any other exception, in building the config or in ``apply``, refuses the change too (the
    reason names the exception; it is logged): no parameter set ends the node.
    """
    def callback(changed):
        if all(p.name.startswith('qos_overrides.') for p in changed):
            return SetParametersResult(successful=True)  # read by rclpy, not by the config
        given = {p.name: p.value for p in changed}
        previous = None
        try:
            params = values(node)
            params.update(overrides())
            params.update(given)
            config = make_config(params)
            previous = _accept(node, given)
            apply(config)
        except Exception as error:  # an input or a bug: refused, and the node stays up
            if previous is not None:
                _withdraw(node, given, previous)
            if isinstance(error, InvalidInputError):
                return SetParametersResult(successful=False, reason=str(error))
            reason = f'internal error: {type(error).__name__}: {error}'
            node.get_logger().error(f"setting {', '.join(given)} refused: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    return callback
