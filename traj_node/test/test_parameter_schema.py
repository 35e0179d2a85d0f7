"""
The parameter schema is the one declaration of the node's parameters.

Each entry is declared on a node with its descriptor, fills its NodeConfig field, and is checked
by its type, range and choices; NodeConfig has exactly the schema's fields and the derived ones,
and stays plain data that pickles into a process without rclpy.
"""

import dataclasses
import math
import pickle
import subprocess
import sys

from conftest import JOINTS, LIMITS
import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core import InvalidInputError, Limits
from traj_node.ros import config as config_module
from traj_node.ros import schema
from traj_node.ros.config import DERIVED_FIELDS, NodeConfig
from traj_node.ros.diagnostics import Thresholds

# Values other than the defaults, in range, for the direct parameters a node can hold without a
# robot model: make_config must carry each into its field.
OVERRIDES = {
    'control_rate': 250.0, 'method': 'topp', 'timed_method': 'cubic',
    'setpoint_type': 'joint_trajectory', 'joint_states_topic': 'measured',
    'publish_trajectory': False, 'trajectory_period': 0.02, 'scale_infeasible_timing': True,
    'realtime_priority': 5, 'max_goal_points': 500, 'max_resync_distance': 0.3,
    'planning_process': False, 'blend_radius': 0.05, 'cartesian_time_law': 'lspb',
    'diagnostics.min_rate_fraction': 0.8, 'diagnostics.stall_time': 0.5,
    'allow_partial_joints_goal': True, 'feedback_rate': 10.0, 'header_age_tolerance': 1.5,
    'simulate_time_constant': 0.1, 'simulate_stuck_joints': 'j2',
    'velocity_scaling': 0.5, 'initial_positions': [0.1, 0.2, 0.3], **LIMITS,
}


def params(**overrides):
    """Return the smallest ``{name: value}`` make_config takes: the rest are defaults."""
    return {'joint_names': JOINTS, **LIMITS, **overrides}


@pytest.fixture
def node():
    """Give each test an rclpy node declaring the schema: launch-free, in its own context."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from traj_node.ros import parameters

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('schema_test', context=context, parameter_overrides=[
        Parameter('joint_names', value=JOINTS),
        *(Parameter(name, value=value) for name, value in OVERRIDES.items())])
    try:
        parameters.declare(node)
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_every_schema_entry_is_declared_with_its_descriptor(node):
    from rclpy.parameter import Parameter
    from traj_node.ros.parameters import PARAMETERS, RCLPY_TYPES

    assert list(PARAMETERS) == [spec.name for spec in schema.SCHEMA]
    assert len(schema.BY_NAME) == len(schema.SCHEMA)   # no name declared twice
    for spec in schema.SCHEMA:
        assert node.has_parameter(spec.name), spec.name
        descriptor = node.describe_parameter(spec.name)
        assert descriptor.description == spec.description
        assert descriptor.read_only == spec.read_only, spec.name
        assert descriptor.dynamic_typing == spec.kind.dynamic, spec.name
        if not spec.kind.dynamic:
            assert descriptor.type == RCLPY_TYPES[spec.kind].value, spec.name
        floats, integers = descriptor.floating_point_range, descriptor.integer_range
        if spec.bounds is None:
            assert not floats and not integers, spec.name
        else:
            (bound,) = integers if spec.kind is schema.INTEGER else floats
            assert (bound.from_value, bound.to_value) == (spec.bounds.low, spec.bounds.high)
        if spec.choices is not None:
            assert f"one of {', '.join(spec.allowed())}" in descriptor.additional_constraints
        if spec.name not in OVERRIDES and spec.default is not schema.NO_DEFAULT:
            assert node.get_parameter(spec.name).value == spec.default, spec.name
        if spec.default is schema.NO_DEFAULT:
            declared = None if spec.kind.dynamic else RCLPY_TYPES[spec.kind]
            assert PARAMETERS[spec.name][0] == declared, spec.name
            assert isinstance(declared, (Parameter.Type, type(None)))


def test_every_direct_field_holds_its_parameter_value_after_make_config(node):
    from traj_node.ros import parameters

    config = parameters.make_config(parameters.values(node))
    direct = [spec for spec in schema.SCHEMA if spec.direct]
    assert {spec.name for spec in direct} >= set(OVERRIDES) - {
        spec.name for spec in schema.SCHEMA if spec.derived}
    for spec in direct:
        value = node.get_parameter(spec.name).value
        nested = schema.group_of(spec)
        field = (getattr(getattr(config, nested[0]), nested[1]) if nested
                 else getattr(config, spec.name))
        expected = list(value) if spec.kind.array else value
        assert field == expected and type(field) is type(expected), spec.name
    # The derived fields, from their parameters.
    assert config.simulate_stuck_joints == ('j2',)
    assert_allclose(config.initial_positions, OVERRIDES['initial_positions'])
    assert_allclose(config.limits.max_velocity, np.array(LIMITS['max_velocity']) * 0.5)
    assert config.cartesian_limits['max_angular_acceleration'] == 4.0


def test_node_config_has_the_schema_fields_and_the_derived_ones():
    fields = {field.name for field in dataclasses.fields(NodeConfig)}
    direct = {spec.field for spec in schema.SCHEMA if spec.direct and not schema.group_of(spec)}
    groups = {schema.group_of(spec)[0] for spec in schema.SCHEMA
              if spec.direct and schema.group_of(spec)}
    assert fields == direct | groups | set(DERIVED_FIELDS)
    assert groups == {'diagnostics'}
    assert {spec.field for spec in schema.SCHEMA if spec.derived} == set(DERIVED_FIELDS)
    assert 'position_limits' not in fields
    for field in dataclasses.fields(NodeConfig):
        if field.name in direct:
            spec = schema.BY_NAME[field.name]
            assert field.default == (dataclasses.MISSING if spec.default is schema.NO_DEFAULT
                                     else spec.default), field.name
    # The nested record has the diagnostics.* parameters, their defaults the schema's.
    attributes = {schema.group_of(spec)[1]: spec.default for spec in schema.SCHEMA
                  if schema.group_of(spec)}
    assert {field.name for field in dataclasses.fields(Thresholds)} == set(attributes)
    assert NodeConfig.__dataclass_fields__['diagnostics'].default == Thresholds(**attributes)
    assert Thresholds() == Thresholds(**attributes)   # diagnostics.evaluate's own default
    assert NodeConfig.__dataclass_params__.frozen
    assert (NodeConfig.__module__, NodeConfig.__qualname__) == (
        'traj_node.ros.config', 'NodeConfig')


def test_a_parameter_added_to_the_schema_is_a_config_field_with_no_other_edit():
    extra = schema.ParameterSpec('extra_gain', schema.DOUBLE, 2.5, 'A gain.',
                                 bounds=schema.Range(0.0, 10.0))
    specs = schema.SCHEMA + (extra,)
    extended = config_module.config_class(specs, name='ExtendedConfig')
    field = extended.__dataclass_fields__['extra_gain']
    assert (field.type, field.default) == (float, 2.5)
    assert {f.name for f in dataclasses.fields(extended)} == {
        f.name for f in dataclasses.fields(NodeConfig)} | {'extra_gain'}

    values = schema.checked(params(extra_gain=3), specs)
    fields = schema.direct_fields(values, specs)
    assert fields['extra_gain'] == 3.0 and type(fields['extra_gain']) is float
    config = extended(**fields, limits=Limits.create(JOINTS, **LIMITS), cartesian_limits={})
    assert config.extra_gain == 3.0 and config.period_s == 0.01
    assert config.position_limits.shape == (3, 2)
    with pytest.raises(InvalidInputError, match=r'extra_gain is 11: must be in \[0, 10\]'):
        schema.checked(params(extra_gain=11), specs)

    # A derived field or a group attribute NodeConfig does not know is refused at once.
    unknown = schema.ParameterSpec('gain_table', schema.STRING, '', 'Gains.', field='gains',
                                   derived=True)
    with pytest.raises(ValueError, match='gain_table derives gains: not a derived field'):
        config_module.config_class(schema.SCHEMA + (unknown,))
    stray = schema.ParameterSpec('diagnostics.max_cpu', schema.DOUBLE, 0.5, 'CPU.')
    with pytest.raises(ValueError, match='Thresholds and the diagnostics.* parameters differ '
                       'in max_cpu'):
        config_module.config_class(schema.SCHEMA + (stray,))


def test_position_limits_are_the_limits_bounds():
    from traj_node.ros.parameters import make_config

    config = make_config(params())
    assert_allclose(config.position_limits, [[-math.inf, math.inf]] * 3)
    bounds = np.array([[-1.0, 1.0], [-2.0, 0.5], [-math.inf, 3.0]])
    limited = config.with_position_limits(bounds)
    assert_allclose(limited.limits.min_position, bounds[:, 0])
    assert_allclose(limited.limits.max_position, bounds[:, 1])
    assert_allclose(limited.position_limits, bounds)
    assert_allclose(config.position_limits, [[-math.inf, math.inf]] * 3)   # a copy changed
    # Replacing the limits replaces the bounds with them: the one fact is in ``limits``.
    back = dataclasses.replace(limited, limits=config.limits)
    assert_allclose(back.position_limits, [[-math.inf, math.inf]] * 3)
    with pytest.raises(AttributeError):
        limited.position_limits = bounds


def test_initial_positions_beyond_a_position_limit_are_refused_naming_joint_value_and_bound():
    from traj_node.ros.joint_limits import PREFIX
    from traj_node.ros.parameters import make_config

    bounded = {f'{PREFIX}j2.has_position_limits': True, f'{PREFIX}j2.min_position': -1.0,
               f'{PREFIX}j2.max_position': 0.5}
    for value in (0.75, -1.25):  # above the upper bound, below the lower one
        with pytest.raises(InvalidInputError) as error:
            make_config(params(initial_positions=[9.0, value, 0.0], **bounded))
        assert str(error.value) == (f"initial_positions position of joint 'j2' is {value}: "
                                    'beyond its position limits [-1, 0.5]')
    # At a bound, within the rounding of a plan ending there, and on a joint without limits:
    # within.
    config = make_config(params(initial_positions=[9.0, 0.5 + 1e-10, 0.0], **bounded))
    assert config.initial_positions.tolist() == [9.0, 0.5 + 1e-10, 0.0]
    assert make_config(params(initial_positions=[9.0, -1.0, 0.0], **bounded)) is not None


def test_a_node_config_unpickles_in_a_process_that_never_imports_rclpy():
    from traj_node.ros.parameters import make_config

    config = make_config(params(initial_positions=[0.0, 0.5, 1.0], blend_radius=0.02,
                                **{'diagnostics.stall_time': 0.4})).with_position_limits(
        [[-1.0, 1.0]] * 3)
    script = (
        'import pickle, sys\n'
        'config = pickle.loads(sys.stdin.buffer.read())\n'
        "assert 'rclpy' not in sys.modules, sorted(sys.modules)\n"
        'print(type(config).__module__, type(config).__qualname__, config.joint_names,\n'
        '      config.position_limits.tolist(), config.initial_positions.tolist(),\n'
        '      config.diagnostics.stall_time, config.blend_radius, config.period_s,\n'
        "      'rclpy' in sys.modules)\n")
    done = subprocess.run([sys.executable, '-c', script], input=pickle.dumps(config),
                          capture_output=True, timeout=60)
    assert done.returncode == 0, done.stderr.decode()
    assert done.stdout.decode().split() == (
        "traj_node.ros.config NodeConfig ['j1', 'j2', 'j3'] [[-1.0, 1.0], [-1.0, 1.0], "
        '[-1.0, 1.0]] [0.0, 0.5, 1.0] 0.4 0.02 0.01 False').split()


@pytest.mark.parametrize('spec', [s for s in schema.SCHEMA if s.bounds is not None],
                         ids=lambda spec: spec.name)
def test_a_value_out_of_range_is_refused_naming_the_parameter_and_its_range(spec):
    from traj_node.ros.parameters import make_config

    for value in (spec.bounds.high + 1, spec.bounds.low - 1):
        value = int(value) if spec.kind is schema.INTEGER else float(value)
        with pytest.raises(InvalidInputError) as error:
            make_config(params(**{spec.name: value}))
        assert str(error.value) == f'{spec.name} is {value}: must be in {spec.bounds}'
    if spec.bounds.open_low:
        with pytest.raises(InvalidInputError, match=r'must be in \(0, 1\]'):
            make_config(params(**{spec.name: spec.bounds.low}))


def test_the_node_refuses_an_out_of_range_value_naming_the_parameter_and_its_range(node):
    from rclpy.parameter import Parameter

    result = node.set_parameters([Parameter('blend_radius', value=20.0)])[0]
    assert not result.successful
    assert result.reason.startswith('Parameter blend_radius out of range')
    assert 'Min: 0.0, Max: 10.0' in result.reason
    result = node.set_parameters([Parameter('max_goal_points', value=0)])[0]
    assert not result.successful and 'max_goal_points' in result.reason
    assert 'Min: 1, Max: 10000' in result.reason


@pytest.mark.parametrize('name, value, message', [
    ('control_rate', 'fast', "control_rate is 'fast': must be a number"),
    ('max_goal_points', 2.5, 'max_goal_points is 2.5: must be an integer'),
    ('publish_trajectory', 'yes', "publish_trajectory is 'yes': must be true or false"),
    ('base_link', 3, 'base_link is 3: must be a string'),
    ('max_velocity', ['a'], "max_velocity is ['a']: must be a list of numbers"),
    ('cartesian_limits.max_trans_vel', 'x',
     "cartesian_limits.max_trans_vel is 'x': must be a number"),
    ('method', 'warp', "method is 'warp': must be one of "),
    ('setpoint_type', 'torque',
     "setpoint_type is 'torque': must be one of joint_state, joint_trajectory, "
     'float64_multi_array'),
    ('cartesian_time_law', 'sine', "cartesian_time_law is 'sine': must be one of cubic, "),
])
def test_a_value_of_the_wrong_type_or_choice_is_refused_by_the_schema(name, value, message):
    from traj_node.ros.parameters import make_config

    with pytest.raises(InvalidInputError) as error:
        make_config(params(**{name: value}))
    assert str(error.value).startswith(message)


def test_an_accepted_value_counts_for_every_configuration_built_before_rclpy_stores_it(node):
    """
    Check what a configuration built while a parameter change is being applied reads.

    rclpy stores a new value only once the set callbacks have returned; a configuration built
    on another thread meanwhile (a robot_description applied while a parameter is set) must
    read the accepted value, or the change would be lost for it.
    """
    from rclpy.parameter import Parameter
    from traj_node.ros import parameters

    seen = []

    def apply(config):
        # Runs inside the set callback, as the node's configuration lock does.
        seen.append((config.max_resync_distance, node.get_parameter('max_resync_distance').value,
                     parameters.values(node)['max_resync_distance']))

    node.add_on_set_parameters_callback(parameters.on_set_callback(node, apply))
    assert node.set_parameters([Parameter('max_resync_distance', value=0.7)])[0].successful
    # The config and values() have the new value; rclpy's store still had the old one.
    assert seen == [(0.7, 0.3, 0.7)]
    assert parameters.values(node)['max_resync_distance'] == 0.7
    refused = node.set_parameters([Parameter('max_resync_distance', value=-1.0)])[0]
    assert not refused.successful  # a refused value is not taken
    assert parameters.values(node)['max_resync_distance'] == 0.7
