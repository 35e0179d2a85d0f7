"""
The node's parameters: declared once with descriptors, read into a :class:`NodeConfig`.

They are validated on set with a reason (in the manner of generate_parameter_library's
``one_of``, ``gt_eq``, ``size_gt`` in ros2_controllers).

Read-only parameters are those whose change at run time makes no sense (the joint set, the
rate of the streaming thread, the message type of the setpoint publisher, the robot model).
Limits, scalings and methods may change at run time; they apply to the next goal.
"""

import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

from . import cartesian_limits, joint_limits
from .config import NodeConfig
from .diagnostics import Thresholds
from ..cartesian.robot_model import RobotModel
from ..cartesian.timelaw import CARTESIAN_TIME_LAWS
from ..core import InvalidInputError, Limits, method_names

SETPOINT_TYPES = ('joint_state', 'joint_trajectory', 'float64_multi_array')
DOUBLE_ARRAY = Parameter.Type.DOUBLE_ARRAY


def _range(low, high):
    return [FloatingPointRange(from_value=float(low), to_value=float(high))]


# name -> (default or Parameter.Type for "no default", description, read_only, extra descriptor)
PARAMETERS = {
    'joint_names': (Parameter.Type.STRING_ARRAY, 'Joints this node commands, in setpoint order '
                    '(required).', True, {}),
    'control_rate': (100.0, 'Setpoint streaming rate, Hz.', True,
                     {'floating_point_range': _range(1.0, 5000.0)}),
    'method': ('ruckig', 'Planner method for goals without times (a registered method: '
               'traj-plan --help lists them).', False, {}),
    'timed_method': ('quintic', 'Planner method for goals with time_from_start.', False, {}),
    'max_velocity': (DOUBLE_ARRAY, 'Per-joint velocity limit (one value = every joint); '
                     'overrides joint_limits.* and the URDF.', False, {}),
    'max_acceleration': (DOUBLE_ARRAY, 'Per-joint acceleration limit (here or in '
                         'joint_limits.*); overrides joint_limits.*.', False, {}),
    'max_jerk': (DOUBLE_ARRAY, 'Per-joint jerk limit (here or in joint_limits.*); overrides '
                 'joint_limits.*.', False, {}),
    'joint_limits_file': ('', 'A joint_limits.yaml (ros2_control / MoveIt format); below the '
                          'joint_limits.<joint>.* parameters, above the URDF.', False, {}),
    'velocity_scaling': (1.0, 'Factor (0, 1] on max_velocity.', False,
                         {'floating_point_range': _range(0.0, 1.0)}),
    'acceleration_scaling': (1.0, 'Factor (0, 1] on max_acceleration and max_jerk.', False,
                             {'floating_point_range': _range(0.0, 1.0)}),
    'robot_description': ('', 'URDF XML: velocity and position limits, Cartesian chain.',
                          True, {}),
    'base_link': ('', 'Base frame of the Cartesian chain (frame_id of cartesian goals).',
                  True, {}),
    'tip_link': ('', 'Tip frame of the Cartesian chain.', True, {}),
    'setpoint_type': ('joint_state', 'Message type of ~/setpoint: ' + ' | '.join(SETPOINT_TYPES)
                      + '.', True, {}),
    'joint_states_topic': ('joint_states', 'Measured joint states (start state when idle).',
                           True, {}),
    'publish_trajectory': (True, 'Publish each planned trajectory on ~/joint_trajectory.',
                           False, {}),
    'trajectory_period': (0.0, "Sample period of ~/joint_trajectory, s (0 = the plan's "
                          'knots with p/v/a: exact for a quintic-interpolating controller up '
                          'to degree 5; higher degrees sampled at the control period).',
                          False, {'floating_point_range': _range(0.0, 10.0)}),
    'initial_positions': (DOUBLE_ARRAY, 'Start positions when no joint_states arrive.', True, {}),
    'scale_infeasible_timing': (False, 'Slow down timed goals that break a limit instead of '
                                'rejecting them.', False, {}),
    'simulate': (False, 'Run a simulated robot in the same process (publishes joint_states).',
                 True, {}),
    'realtime_priority': (0, 'SCHED_FIFO priority of the streaming thread (1..99; 0 = normal '
                          'scheduling). Needs CAP_SYS_NICE or an rtprio limit; falls back to '
                          'normal scheduling with a warning.', True,
                          {'integer_range': [IntegerRange(from_value=0, to_value=99)]}),
    'max_goal_points': (10000, 'Largest number of points in one goal.', False,
                        {'integer_range': [IntegerRange(from_value=1, to_value=10000)]}),
    'max_resync_distance': (0.1, 'At rest, joint_states further than this from the commanded '
                            'position (rad or m, any joint) are not taken as the start state: '
                            'the goal is rejected and the stream holds the commanded state.',
                            False, {'floating_point_range': _range(0.0, 1e4)}),
    'planning_process': (True, 'Plan in a worker process, so that planning never holds the '
                         "interpreter lock the setpoint stream needs (false: in the node's "
                         'process).', True, {}),
    'lifecycle': (False, 'Run as a managed (lifecycle) node, as the traj_node_lifecycle '
                  'executable does: configure reads the robot and the limits, activate starts '
                  'the stream, deactivate stops it jerk-limited and ends every goal.', True, {}),
    # The node's Cartesian names are aliases of Pilz's (see cartesian_limits): unset here so
    # that a value given under both names can be checked; the defaults apply in make_config.
    # Dynamically typed, checked in cartesian_limits: a parameter declared with a type and no
    # value makes rclpy's get_parameters service answer nothing for the whole request.
    'max_linear_velocity': (None, 'Cartesian goals: tip speed limit, m/s '
                            '(default 0.25; alias of cartesian_limits.max_trans_vel).', False,
                            {'dynamic_typing': True}),
    'max_linear_acceleration': (None, 'Cartesian goals: tip acceleration '
                                'limit, m/s^2 (default 1.0; alias of '
                                'cartesian_limits.max_trans_acc).', False,
                                {'dynamic_typing': True}),
    'max_angular_velocity': (None, 'Cartesian goals: tip angular speed limit, '
                             'rad/s (default 1.0; alias of cartesian_limits.max_rot_vel).',
                             False, {'dynamic_typing': True}),
    'cartesian_limits.max_trans_vel': (None, 'Pilz name of '
                                       'max_linear_velocity, m/s.', False,
                                       {'dynamic_typing': True}),
    'cartesian_limits.max_trans_acc': (None, 'Pilz name of '
                                       'max_linear_acceleration, m/s^2.', False,
                                       {'dynamic_typing': True}),
    'cartesian_limits.max_trans_dec': (None, "Pilz's deceleration limit "
                                       '(< 0), m/s^2: the linear acceleration limit is the '
                                       'smaller of it (in magnitude) and max_trans_acc.', False,
                                       {'dynamic_typing': True}),
    'cartesian_limits.max_rot_vel': (None, 'Pilz name of '
                                     'max_angular_velocity, rad/s.', False,
                                     {'dynamic_typing': True}),
    'max_angular_acceleration': (4.0, 'Cartesian goals: angular acceleration limit, rad/s^2.',
                                 False, {'floating_point_range': _range(1e-6, 1000.0)}),
    'blend_radius': (0.0, 'Cartesian goals: corner blend radius, m.', False,
                     {'floating_point_range': _range(0.0, 10.0)}),
    'cartesian_time_law': ('quintic', 'Cartesian goals: time law on arc length ('
                           + ' | '.join(CARTESIAN_TIME_LAWS) + ').', False, {}),
    'scene_file': ('', 'Scene YAML of obstacles (traj_node.collision.scene); with it every '
                   'plan is checked for collisions (robot geometry from robot_description).',
                   True, {}),
    'avoid_collisions': (False, 'Plan untimed joint goals around the obstacles (method '
                         'collision_free); needs scene_file.', False, {}),
    'diagnostics.min_rate_fraction': (0.95, "/diagnostics: WARN when the stream's rate over "
                                      'the last second is below this fraction of '
                                      'control_rate.', False,
                                      {'floating_point_range': _range(0.0, 1.0)}),
    'diagnostics.max_lateness_periods': (0.5, '/diagnostics: WARN when a setpoint was later '
                                         'than this many control periods.', False,
                                         {'floating_point_range': _range(0.0, 1e3)}),
    'diagnostics.stall_time': (0.25, '/diagnostics: ERROR when no setpoint was streamed for '
                               'this long, s.', False,
                               {'floating_point_range': _range(1e-3, 60.0)}),
    'diagnostics.max_planning_time': (0.5, '/diagnostics: WARN when a plan took longer, s.',
                                      False, {'floating_point_range': _range(1e-3, 600.0)}),
    'diagnostics.max_joint_states_age': (0.5, '/diagnostics: WARN when the last joint_states '
                                         'reading is older, s.', False,
                                         {'floating_point_range': _range(1e-3, 600.0)}),
    'allow_partial_joints_goal': (False, '~/follow_joint_trajectory: accept goals that name '
                                  'only some of the joints (the others hold).', False, {}),
    'feedback_rate': (20.0, '~/follow_joint_trajectory and ~/execute_cartesian: feedback '
                      'rate, Hz.', True, {'floating_point_range': _range(0.1, 1000.0)}),
    'header_age_tolerance': (0.5, '~/follow_joint_trajectory: a non-zero header.stamp further '
                             'in the past than this (s), or than the goal_time_tolerance, is '
                             'refused (OLD_HEADER_TIMESTAMP); a younger one starts now.', False,
                             {'floating_point_range': _range(0.0, 3600.0)}),
    'simulate_time_constant': (0.02, 'simulate: first-order lag of the simulated robot, s '
                               '(0 follows the setpoints exactly).', True,
                               {'floating_point_range': _range(0.0, 100.0)}),
    # A string, not a string array: an array parameter without a default stays uninitialised,
    # and rclpy then answers a get_parameters request naming it with nothing at all.
    'simulate_stuck_joints': ('', 'simulate: joints of the simulated robot that stay where '
                              'they are whatever is commanded (names separated by commas).',
                              True, {}),
}


def declare(node):
    """
    Declare every parameter of :data:`PARAMETERS` on ``node``, and its joint limits.

    The joint limits are the ``joint_limits.<joint>.*`` of each of its ``joint_names``
    (:mod:`.joint_limits`).
    """
    for name, (default, description, read_only, extra) in PARAMETERS.items():
        descriptor = ParameterDescriptor(description=description, read_only=read_only, **extra)
        node.declare_parameter(name, default, descriptor)
    joint_limits.declare(node, _joint_names(node))


def _joint_names(node):
    try:
        return list(node.get_parameter('joint_names').value or [])
    except ParameterUninitializedException:
        return []


def values(node):
    """``{name: value}`` of the declared parameters (None when not set)."""
    result = {}
    for name in list(PARAMETERS) + joint_limits.parameter_names(_joint_names(node)):
        try:
            result[name] = node.get_parameter(name).value
        except ParameterUninitializedException:
            result[name] = None
    return result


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


def _choice(value, name, choices):
    if value not in choices:
        raise InvalidInputError(f"{name} is '{value}': must be one of {', '.join(choices)}")


def make_config(params):
    """
    Build a checked :class:`NodeConfig` from ``{name: value}``; InvalidInputError with the reason.

    Joint limits come from the node's ``max_*`` parameters, then ``joint_limits.*``
    parameters, then ``joint_limits_file``, then ``robot_description``
    (:mod:`.joint_limits`); Cartesian limits under Pilz's names or the node's
    (:mod:`.cartesian_limits`).
    """
    names = list(params['joint_names'] or [])
    if not names:
        raise InvalidInputError('joint_names is required: list the joints this node commands')
    if len(set(names)) != len(names):
        duplicate = next(n for n in names if names.count(n) > 1)
        raise InvalidInputError(f"joint_names has '{duplicate}' twice: names must be unique")
    known = method_names()
    _choice(params['method'], 'method', known)
    _choice(params['timed_method'], 'timed_method', known)
    _choice(params['setpoint_type'], 'setpoint_type', SETPOINT_TYPES)
    _choice(params['cartesian_time_law'], 'cartesian_time_law', CARTESIAN_TIME_LAWS)
    for name in ('velocity_scaling', 'acceleration_scaling'):
        if not 0.0 < params[name] <= 1.0:
            raise InvalidInputError(f'{name} is {params[name]}: must be in (0, 1]')

    urdf = None
    if params['robot_description']:
        model = RobotModel.from_urdf(params['robot_description'], 'robot_description')
        urdf = model.joint_limits(names)
    explicit = {name: _joint_array(params[name], name, names)
                for name in ('max_velocity', 'max_acceleration', 'max_jerk')}
    file_limits = (joint_limits.load_file(params['joint_limits_file'])
                   if params.get('joint_limits_file') else None)
    arrays, position_limits, _ = joint_limits.resolve(
        names, explicit, joint_limits.from_parameters(params, names), file_limits, urdf)
    for name, array in arrays.items():
        if array is None:
            urdf_too = ', or a <limit velocity> in robot_description' \
                if name == 'max_velocity' else ''
            raise InvalidInputError(
                f'{name} is not set (the {name} parameter, joint_limits.<joint>.{name}, '
                f'joint_limits_file{urdf_too}): the online generator needs it')
    limits = Limits.create(names, **arrays, min_position=position_limits[:, 0],
                           max_position=position_limits[:, 1],
                           scaling_velocity=params['velocity_scaling'],
                           scaling_acceleration=params['acceleration_scaling'])
    initial = _joint_array(params['initial_positions'], 'initial_positions', names)
    from .obstacles import load_node_scene  # collision checks: only with a scene file

    scene = load_node_scene(params['robot_description'], params['base_link'], names,
                            params.get('scene_file'))
    if params.get('avoid_collisions') and scene is None:
        raise InvalidInputError('avoid_collisions is true without scene_file: there are no '
                                'obstacles to avoid')
    return NodeConfig(
        joint_names=names,
        control_rate=float(params['control_rate']),
        method=params['method'],
        timed_method=params['timed_method'],
        limits=limits,
        position_limits=position_limits,
        robot_description=params['robot_description'],
        base_link=params['base_link'],
        tip_link=params['tip_link'],
        setpoint_type=params['setpoint_type'],
        joint_states_topic=params['joint_states_topic'],
        publish_trajectory=bool(params['publish_trajectory']),
        trajectory_period=float(params['trajectory_period']),
        initial_positions=initial,
        scale_infeasible_timing=bool(params['scale_infeasible_timing']),
        simulate=bool(params['simulate']),
        max_goal_points=int(params['max_goal_points']),
        max_resync_distance=float(params['max_resync_distance']),
        planning_process=bool(params['planning_process']),
        realtime_priority=int(params['realtime_priority']),
        cartesian_limits=cartesian_limits.resolve(params),
        blend_radius=float(params['blend_radius']),
        cartesian_time_law=params['cartesian_time_law'],
        scene=scene,
        avoid_collisions=bool(params.get('avoid_collisions')),
        diagnostics=Thresholds(**{
            field: float(params[f'diagnostics.{field}'])
            for field in Thresholds.__dataclass_fields__
            if params.get(f'diagnostics.{field}') is not None}),
        allow_partial_joints_goal=bool(params.get('allow_partial_joints_goal')),
        feedback_rate=float(params.get('feedback_rate') or 20.0),
        header_age_tolerance=float(params.get('header_age_tolerance', 0.5)),
        simulate_time_constant=float(params.get('simulate_time_constant', 0.02)),
        simulate_stuck_joints=_stuck_joints(params.get('simulate_stuck_joints'), names),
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
    otherwise.
    """
    def callback(changed):
        if all(p.name.startswith('qos_overrides.') for p in changed):
            return SetParametersResult(successful=True)  # read by rclpy, not by the config
        params = values(node)
        params.update(overrides())
        params.update({p.name: p.value for p in changed})
        try:
            config = make_config(params)
        except InvalidInputError as error:
            return SetParametersResult(successful=False, reason=str(error))
        apply(config)
        return SetParametersResult(successful=True)

    return callback
