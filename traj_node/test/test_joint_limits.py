"""
Joint limits in the ros2_control / MoveIt format and Cartesian limits under Pilz's names.

Parsing, errors naming the field, precedence (node parameters, joint_limits parameters,
joint_limits_file, URDF), and the node planning with them.
"""

import math
import os

from conftest import FIXTURES
import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core.errors import InvalidInputError
from traj_node.ros import cartesian_limits, joint_limits

JOINTS = ['j1', 'j2']
URDF = """<robot name="r">
  <link name="base"/><link name="l1"/><link name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-2.0" upper="2.0" velocity="1.5" effort="10"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <axis xyz="0 0 1"/><limit lower="-1.0" upper="1.0" velocity="2.5" effort="10"/></joint>
</robot>"""


def config_values(**overrides):
    from rclpy.parameter import Parameter
    from traj_node.ros.parameters import PARAMETERS

    values = {name: None if isinstance(default, Parameter.Type) else default
              for name, (default, *_rest) in PARAMETERS.items()}
    values.update(joint_names=JOINTS, initial_positions=[0.0, 0.0])
    values.update(overrides)
    return values


def make(**overrides):
    from traj_node.ros.parameters import make_config

    return make_config(config_values(**overrides))


def write(tmp_path, text, name='joint_limits.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


MOVEIT_FILE = """# as MoveIt's setup assistant writes it
default_velocity_scaling_factor: 0.1
default_acceleration_scaling_factor: 0.1
joint_limits:
  j1:
    has_velocity_limits: true
    max_velocity: 1.2
    has_acceleration_limits: true
    max_acceleration: 3
    has_jerk_limits: true
    max_jerk: 30.0
    has_effort_limits: false
    max_effort: 0
  j2:
    has_position_limits: true
    min_position: -0.5
    max_position: 0.75
    has_velocity_limits: true
    max_velocity: 0.8
    has_acceleration_limits: true
    max_acceleration: 2.0
    has_jerk_limits: true
    max_jerk: 20.0
  other_robot_joint:
    has_velocity_limits: true
    max_velocity: 9.0
"""


def test_a_moveit_joint_limits_file_gives_every_limit(tmp_path):
    config = make(joint_limits_file=write(tmp_path, MOVEIT_FILE))
    assert_allclose(config.limits.max_velocity, [1.2, 0.8])
    assert_allclose(config.limits.max_acceleration, [3.0, 2.0])
    assert_allclose(config.limits.max_jerk, [30.0, 20.0])
    assert config.position_limits[0].tolist() == [-np.inf, np.inf]
    assert config.position_limits[1].tolist() == [-0.5, 0.75]


def test_a_ros_parameter_file_with_joint_limits_is_read_too(tmp_path):
    text = '/**:\n  ros__parameters:\n' + ''.join(
        '    ' + line + '\n' for line in MOVEIT_FILE.splitlines()[3:])
    config = make(joint_limits_file=write(tmp_path, text))
    assert_allclose(config.limits.max_velocity, [1.2, 0.8])


def test_precedence_node_parameters_then_joint_limits_parameters_then_file_then_urdf(tmp_path):
    path = write(tmp_path, MOVEIT_FILE)
    # The URDF alone: its velocities and position ranges (acceleration, jerk from parameters).
    config = make(robot_description=URDF, max_acceleration=[4.0], max_jerk=[40.0])
    assert_allclose(config.limits.max_velocity, [1.5, 2.5])
    assert config.position_limits.tolist() == [[-2.0, 2.0], [-1.0, 1.0]]
    # The file over the URDF: its velocities, j2's position range; j1 keeps the URDF's range.
    config = make(robot_description=URDF, joint_limits_file=path)
    assert_allclose(config.limits.max_velocity, [1.2, 0.8])
    assert config.position_limits.tolist() == [[-2.0, 2.0], [-0.5, 0.75]]
    # joint_limits.* parameters over the file, per joint and quantity.
    config = make(robot_description=URDF, joint_limits_file=path, **{
        'joint_limits.j2.has_velocity_limits': True, 'joint_limits.j2.max_velocity': 0.6,
        'joint_limits.j1.has_position_limits': True, 'joint_limits.j1.min_position': -1.5,
        'joint_limits.j1.max_position': 1.25})
    assert_allclose(config.limits.max_velocity, [1.2, 0.6])
    assert_allclose(config.limits.max_acceleration, [3.0, 2.0])
    assert config.position_limits.tolist() == [[-1.5, 1.25], [-0.5, 0.75]]
    # The node's own parameters over everything (for every joint).
    config = make(robot_description=URDF, joint_limits_file=path, max_velocity=[0.3],
                  max_jerk=[15.0, 16.0], **{'joint_limits.j2.has_velocity_limits': True,
                                            'joint_limits.j2.max_velocity': 0.6})
    assert_allclose(config.limits.max_velocity, [0.3, 0.3])
    assert_allclose(config.limits.max_acceleration, [3.0, 2.0])
    assert_allclose(config.limits.max_jerk, [15.0, 16.0])


def test_has_limits_false_removes_the_limit_of_the_sources_below():
    # As ros2_control's get_joint_limits: has_position_limits false clears the URDF's range
    # (a joint made continuous), and the flag in the parameters overrides the file's value.
    config = make(robot_description=URDF, max_acceleration=[4.0], max_jerk=[40.0], **{
        'joint_limits.j1.has_position_limits': False})
    assert config.position_limits[0].tolist() == [-np.inf, np.inf]
    assert config.position_limits[1].tolist() == [-1.0, 1.0]  # j2 keeps the URDF range
    with pytest.raises(InvalidInputError) as error:
        make(robot_description=URDF, max_acceleration=[4.0], max_jerk=[40.0], **{
            'joint_limits.j1.has_velocity_limits': False, 'joint_limits.j1.max_velocity': 0.1})
    assert str(error.value).startswith(
        "max_velocity of joint 'j1' is removed (has_velocity_limits: false in the "
        "joint_limits parameters) while joint 'j2' has one (from URDF): the planners need it "
        'for every joint or none')
    both = {'joint_limits.j1.has_velocity_limits': False,
            'joint_limits.j2.has_velocity_limits': False}
    with pytest.raises(InvalidInputError, match='^max_velocity is not set .*: the online '
                                                'generator needs it$'):
        make(robot_description=URDF, max_acceleration=[4.0], max_jerk=[40.0], **both)


@pytest.mark.parametrize('fields, message', [
    ({'max_velocity': 1.0},
     'joint_limits.j1.max_velocity is set without joint_limits.j1.has_velocity_limits'),
    ({'has_velocity_limits': True},
     'joint_limits.j1.has_velocity_limits is true but joint_limits.j1.max_velocity is not set'),
    ({'has_velocity_limits': True, 'max_velocity': -1.0},
     'joint_limits.j1.max_velocity is -1: must be > 0'),
    ({'has_velocity_limits': 'yes', 'max_velocity': 1.0},
     "joint_limits.j1.has_velocity_limits is 'yes': must be true or false"),
    ({'has_jerk_limits': True, 'max_jerk': 'fast'},
     "joint_limits.j1.max_jerk is 'fast': must be a finite number"),
    ({'has_acceleration_limits': True, 'max_acceleration': float('nan')},
     'joint_limits.j1.max_acceleration is nan: must be a finite number'),
    ({'has_position_limits': True, 'min_position': 1.0, 'max_position': -1.0},
     'joint_limits.j1.min_position = 1 is not below joint_limits.j1.max_position = -1'),
])
def test_bad_joint_limits_name_the_field(fields, message):
    params = {f'joint_limits.j1.{field}': value for field, value in fields.items()}
    with pytest.raises(InvalidInputError) as error:
        make(max_acceleration=[4.0], max_jerk=[40.0], max_velocity=[1.0], **params)
    assert message in str(error.value)


def test_a_limit_on_some_joints_only_names_the_joint_without_it():
    with pytest.raises(InvalidInputError) as error:
        make(max_velocity=[1.0], max_jerk=[40.0], **{
            'joint_limits.j1.has_acceleration_limits': True,
            'joint_limits.j1.max_acceleration': 3.0})
    assert str(error.value).startswith(
        "max_acceleration of joint 'j2' is not set while joint 'j1' has one (from joint_limits "
        'parameters)')


def test_no_source_for_a_limit_says_where_to_give_it():
    with pytest.raises(InvalidInputError) as error:
        make(max_velocity=[1.0], max_acceleration=[3.0])
    assert str(error.value) == (
        'max_jerk is not set (the max_jerk parameter, joint_limits.<joint>.max_jerk, '
        'joint_limits_file): the online generator needs it')


def test_bad_files_are_named(tmp_path):
    with pytest.raises(InvalidInputError, match="joint_limits_file '/nonexistent.yaml' does "
                       'not exist'):
        make(joint_limits_file='/nonexistent.yaml')
    with pytest.raises(InvalidInputError, match="has no 'joint_limits' mapping"):
        make(joint_limits_file=write(tmp_path, 'limits: {}\n'))
    with pytest.raises(InvalidInputError, match='cannot be read'):
        make(joint_limits_file=write(tmp_path, 'joint_limits: [\n'))
    with pytest.raises(InvalidInputError) as error:
        make(joint_limits_file=write(
            tmp_path, 'joint_limits:\n  j1: {has_velocity_limits: true}\n'))
    assert 'joint_limits_file: joint_limits.j1.has_velocity_limits is true but ' \
        'joint_limits_file: joint_limits.j1.max_velocity is not set' in str(error.value)
    with pytest.raises(InvalidInputError) as error:
        make(joint_limits_file=write(tmp_path, 'joint_limits:\n  j2: {max_speed: 1.0}\n'))
    assert str(error.value).startswith(
        'joint_limits_file: joint_limits.j2.max_speed is not a joint limit field (known: '
        'has_position_limits, ')


def test_a_file_that_is_not_utf8_is_refused_naming_the_file(tmp_path):
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'joint_limits:\n  j1: {max_jerk: \xff\xfe}\n')
    with pytest.raises(InvalidInputError) as error:
        make(joint_limits_file=str(binary))
    assert str(error.value) == (f"joint_limits_file '{binary}' cannot be read: it is not "
                                'UTF-8 text (byte 31: invalid start byte)')


def test_bad_yaml_in_the_file_names_the_line_column_and_problem(tmp_path):
    with pytest.raises(InvalidInputError) as error:
        make(joint_limits_file=write(tmp_path, 'joint_limits:\n  j1: {max_jerk: [1.0}\n'))
    assert str(error.value).endswith(
        "cannot be read: not valid YAML at line 2, column 22: expected ',' or ']', but got '}'")


def test_numbers_with_an_exponent_in_the_file_are_numbers_as_in_a_params_file(tmp_path):
    # YAML 1.1 (yaml.safe_load) reads 1e3 as a string; a --params-file reads it as 1000.0.
    path = write(tmp_path, 'joint_limits:\n' + ''.join(
        f'  {joint}: {{has_acceleration_limits: true, max_acceleration: 5E0, '
        f'has_jerk_limits: true, max_jerk: 1e3}}\n' for joint in JOINTS))
    config = make(max_velocity=[1.0], joint_limits_file=path)
    assert config.limits.max_jerk.tolist() == [1000.0, 1000.0]
    assert config.limits.max_acceleration.tolist() == [5.0, 5.0]


def test_limits_outside_the_range_are_refused_from_every_source(tmp_path):
    base = {'max_velocity': [1.0], 'max_acceleration': [4.0], 'max_jerk': [40.0]}
    for overrides, message in (
            ({'max_acceleration': [4.0, 1e300]},
             "max_acceleration of joint 'j2' is 1e+300: must be in [1e-09, 1e+09]"),
            ({'max_jerk': [1e-300]},
             "max_jerk of joint 'j1' is 1e-300: must be in [1e-09, 1e+09]"),
            ({'max_velocity': [2e9]},
             "max_velocity of joint 'j1' is 2e+09: must be in [1e-09, 1e+09]"),
            ({'max_jerk': None, **{f'joint_limits.{j}.{field}': value for j in JOINTS
                                   for field, value in (('has_jerk_limits', True),
                                                        ('max_jerk', 1e12))}},
             'joint_limits.j1.max_jerk is 1e+12: must be in [1e-09, 1e+09]'),
            ({'max_acceleration': None, 'joint_limits_file': write(
                tmp_path, 'joint_limits:\n' + ''.join(
                    f'  {j}: {{has_acceleration_limits: true, max_acceleration: {a}}}\n'
                    for j, a in zip(JOINTS, ('4.0', '1e-10'))))},
             'joint_limits_file: joint_limits.j2.max_acceleration is 1e-10: must be in '
             '[1e-09, 1e+09]'),
            ({'max_velocity': None, 'robot_description': URDF.replace(
                'velocity="2.5"', 'velocity="1e300"')},
             "robot_description: <limit velocity> of joint 'j2' is 1e+300: must be in "
             '[1e-09, 1e+09]')):
        with pytest.raises(InvalidInputError) as error:
            make(**{**base, **overrides})
        assert str(error.value) == message
    # The ends of the range are limits.
    config = make(max_velocity=[1e-9], max_acceleration=[1e9], max_jerk=[1e9])
    assert config.limits.max_velocity.tolist() == [1e-9, 1e-9]


def test_the_shipped_ur_like_example_is_complete():
    path = os.path.join(os.path.dirname(FIXTURES), 'config', 'ur_joint_limits.yaml')
    names = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
             'wrist_2_joint', 'wrist_3_joint']
    arrays, positions, sources = joint_limits.resolve(
        names, {}, {}, joint_limits.load_file(path), None)
    assert all(source == 'joint_limits_file' for key in arrays for source in sources[key])
    assert_allclose(arrays['max_velocity'], [np.pi] * 6, rtol=1e-6)
    assert_allclose(arrays['max_acceleration'], [5.0] * 6)
    assert_allclose(arrays['max_jerk'], [50.0] * 6)
    assert_allclose(positions[:, 1], [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3, rtol=1e-6)
    assert_allclose(positions[:, 0], -positions[:, 1])


# -- Cartesian limits under Pilz's names -----------------------------------------------------
def test_pilz_names_map_onto_the_node_limits_and_the_old_names_stay_aliases():
    assert cartesian_limits.resolve({}) == {
        'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
        'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0}
    pilz = make(max_velocity=[1.0], max_acceleration=[3.0], max_jerk=[30.0], **{
        'cartesian_limits.max_trans_vel': 0.4, 'cartesian_limits.max_trans_acc': 2.0,
        'cartesian_limits.max_rot_vel': 1.5})
    assert pilz.cartesian_limits == {
        'max_linear_velocity': 0.4, 'max_linear_acceleration': 2.0,
        'max_angular_velocity': 1.5, 'max_angular_acceleration': 4.0}
    alias = make(max_velocity=[1.0], max_acceleration=[3.0], max_jerk=[30.0],
                 max_linear_velocity=0.4, max_linear_acceleration=2.0,
                 max_angular_velocity=1.5)
    assert alias.cartesian_limits == pilz.cartesian_limits
    # Pilz's deceleration (negative) caps the symmetric time laws' acceleration.
    assert cartesian_limits.resolve({'cartesian_limits.max_trans_acc': 2.0,
                                     'cartesian_limits.max_trans_dec': -1.5}) == {
        'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.5,
        'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0}
    assert cartesian_limits.resolve({'cartesian_limits.max_trans_acc': 2.0,
                                     'cartesian_limits.max_trans_dec': -3.0})[
        'max_linear_acceleration'] == 2.0
    # The same value under both names is fine.
    assert cartesian_limits.resolve({'cartesian_limits.max_trans_vel': 0.3,
                                     'max_linear_velocity': 0.3})['max_linear_velocity'] == 0.3
    # The jerk limits have no default: there only when set.
    assert cartesian_limits.resolve({'max_linear_jerk': 20, 'max_angular_jerk': 50.0}) == {
        'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
        'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0,
        'max_linear_jerk': 20.0, 'max_angular_jerk': 50.0}
    # The ends of the range are limits a Cartesian plan takes.
    assert cartesian_limits.resolve({
        'max_linear_velocity': 1e9, 'cartesian_limits.max_trans_acc': 1e-9,
        'cartesian_limits.max_trans_dec': -1e9, 'max_angular_jerk': 1e-9}) == {
        'max_linear_velocity': 1e9, 'max_linear_acceleration': 1e-9,
        'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0,
        'max_angular_jerk': 1e-9}


@pytest.mark.parametrize('params, message', [
    ({'cartesian_limits.max_trans_vel': 0.3, 'max_linear_velocity': 0.2},
     'cartesian_limits.max_trans_vel = 0.3 and its alias max_linear_velocity = 0.2 differ'),
    ({'cartesian_limits.max_trans_dec': 1.0},
     'cartesian_limits.max_trans_dec is 1: must be < 0'),
    ({'cartesian_limits.max_rot_vel': 0.0}, 'cartesian_limits.max_rot_vel is 0: must be > 0'),
    ({'max_linear_jerk': -1.0}, 'max_linear_jerk is -1: must be > 0'),
    ({'max_angular_jerk': math.inf}, 'max_angular_jerk is inf: must be > 0'),
    ({'max_angular_jerk': 'fast'}, "max_angular_jerk is 'fast': must be a number"),
    ({'max_linear_jerk': 1e12}, 'max_linear_jerk is 1e+12: must be in [1e-09, 1e+09]'),
    # Every limit has the range a Cartesian plan takes, refused when set, not when planned.
    ({'max_linear_velocity': 1e10}, 'max_linear_velocity is 1e+10: must be in [1e-09, 1e+09]'),
    ({'cartesian_limits.max_trans_acc': 1e-10},
     'cartesian_limits.max_trans_acc is 1e-10: must be in [1e-09, 1e+09]'),
    ({'max_angular_velocity': 2e9}, 'max_angular_velocity is 2e+09: must be in [1e-09, 1e+09]'),
    ({'max_angular_acceleration': 1e-12},
     'max_angular_acceleration is 1e-12: must be in [1e-09, 1e+09]'),
    ({'cartesian_limits.max_trans_dec': -1e-10},
     'cartesian_limits.max_trans_dec is -1e-10: must be in [-1e+09, -1e-09]'),
])
def test_bad_cartesian_limits_name_the_parameter(params, message):
    with pytest.raises(InvalidInputError) as error:
        cartesian_limits.resolve(params)
    assert message in str(error.value)


# -- the node -------------------------------------------------------------------------------
def test_the_node_plans_within_joint_limits_given_as_parameters_and_file(ros, tmp_path):
    """
    Check that the node plans within joint limits given as parameters and file.

    Velocity from joint_limits parameters, acceleration and jerk from the file: the
    streamed motion reaches each joint's velocity limit and never exceeds it.
    """
    from conftest import joint_goal
    from rclpy.parameter import Parameter

    path = write(tmp_path, 'joint_limits:\n' + ''.join(
        f'  {j}: {{has_acceleration_limits: true, max_acceleration: {a}, '
        f'has_jerk_limits: true, max_jerk: {10 * a}}}\n'
        for j, a in zip(('j1', 'j2', 'j3'), (4.0, 4.0, 6.0))))
    velocity = {'j1': 0.5, 'j2': 0.7, 'j3': 0.9}
    params = {'joint_limits_file': path}
    for joint, v in velocity.items():
        params[f'joint_limits.{joint}.has_velocity_limits'] = True
        params[f'joint_limits.{joint}.max_velocity'] = v
    node = ros.start_node(setpoint_type='joint_trajectory', max_velocity=None,
                          max_acceleration=None, max_jerk=None, **params)
    start = len(ros.setpoints)
    accepted = ros.next_status(ros.send(joint_goal(['j1', 'j2', 'j3'], [[1.5, -1.5, 2.0]])),
                               timeout=15)
    assert accepted['state'] == 'accepted', accepted
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=float(accepted['duration']) + 3)
    peak = np.abs([m.points[0].velocities for m in ros.setpoints[start:]]).max(axis=0)
    assert (peak <= np.array(list(velocity.values())) * (1 + 1e-6)).all(), peak
    assert peak[0] == pytest.approx(0.5, rel=0.02)  # time-synchronised: the slowest reaches it
    # A changed joint_limits parameter applies to the next goal; a bad one is refused by name.
    result = node.set_parameters([Parameter('joint_limits.j1.max_velocity', value=-1.0)])[0]
    assert not result.successful
    assert 'joint_limits.j1.max_velocity is -1: must be > 0' in result.reason
    # So is a Cartesian limit outside the range a Cartesian plan takes, when it is set.
    result = node.set_parameters([Parameter('max_linear_velocity', value=1e10)])[0]
    assert not result.successful
    assert 'max_linear_velocity is 1e+10: must be in [1e-09, 1e+09]' in result.reason


def test_traj_teach_reads_the_node_limits_given_in_the_joint_limits_format(ros):
    """
    Check that traj-teach reads the node limits given in the joint_limits format.

    traj-teach play reads the node's configuration through its parameter service: limits
    given as joint_limits.<joint>.* parameters come with it.
    """
    from traj_node.ros.teach_node import node_configuration

    params = {}
    limits = ((0.5, 2.0, 20.0), (0.6, 3.0, 30.0), (0.7, 4.0, 40.0))
    for joint, (v, a, j) in zip(('j1', 'j2', 'j3'), limits):
        for quantity, value in (('velocity', v), ('acceleration', a), ('jerk', j)):
            params[f'joint_limits.{joint}.has_{quantity}_limits'] = True
            params[f'joint_limits.{joint}.max_{quantity}'] = value
    ros.start_node(max_velocity=None, max_acceleration=None, max_jerk=None, **params)

    class Spinner:
        """Stand-in for traj-teach's ``_Ros``: the harness's client, spun by its executor."""

        node = ros.client

        @staticmethod
        def spin_until(condition, timeout_s):
            try:
                ros.spin_until(condition, timeout_s)
            except AssertionError:  # the harness's timeout
                return False
            return True

    config = node_configuration(Spinner, ros.namespace + '/traj_node', 5.0)
    assert_allclose(config.limits.max_velocity, [0.5, 0.6, 0.7])
    assert_allclose(config.limits.max_acceleration, [2.0, 3.0, 4.0])
    assert_allclose(config.limits.max_jerk, [20.0, 30.0, 40.0])


def test_a_set_that_fails_is_refused_and_the_node_stays_up(ros, tmp_path, monkeypatch):
    """
    Check that no parameter set through ~/set_parameters takes the node down.

    A joint_limits_file that is not UTF-8 is refused naming the file; an unexpected error in
    building the configuration (a bug) is refused with its name. The node keeps streaming,
    with its limits, and plans the next goal.
    """
    from conftest import joint_goal
    from traj_node.ros import parameters

    node = ros.start_node()
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'joint_limits:\n  j1: {max_jerk: \xff\xfe}\n')
    result, = ros.set_parameters(joint_limits_file=str(binary))
    assert not result.successful
    assert result.reason == (f"joint_limits_file '{binary}' cannot be read: it is not UTF-8 "
                             'text (byte 31: invalid start byte)')

    def broken(params):
        raise ZeroDivisionError('float division by zero')

    monkeypatch.setattr(parameters, 'make_config', broken)
    result, = ros.set_parameters(velocity_scaling=0.5)
    assert not result.successful
    assert result.reason == 'internal error: ZeroDivisionError: float division by zero'
    monkeypatch.undo()
    assert node.get_parameter('velocity_scaling').value == 1.0
    assert parameters.values(node)['velocity_scaling'] == 1.0
    # Limits out of range through the service are refused by name.
    huge, tiny = ros.set_parameters(max_acceleration=[1e300], max_jerk=[1e-300])
    assert not huge.successful and not tiny.successful
    assert huge.reason == "max_acceleration of joint 'j1' is 1e+300: must be in [1e-09, 1e+09]"
    assert tiny.reason == "max_jerk of joint 'j1' is 1e-300: must be in [1e-09, 1e+09]"
    count = len(ros.setpoints)
    ros.spin_until(lambda: len(ros.setpoints) > count + 10, what='the stream going on')
    accepted = ros.next_status(ros.send(joint_goal(['j1', 'j2', 'j3'], [[0.2, 0.1, 0.1]])))
    assert accepted['state'] == 'accepted', accepted
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=float(accepted['duration']) + 3)


def test_a_joint_limits_file_that_is_not_utf8_at_start_up_is_one_line_and_exit_2(tmp_path):
    import subprocess
    import sys

    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'joint_limits:\n  j1: {max_jerk: \xff\xfe}\n')
    done = subprocess.run(
        [sys.executable, '-m', 'traj_node.ros.node', '--ros-args', '-p', 'joint_names:=[j1]',
         '-p', 'planning_process:=false', '-p', f'joint_limits_file:={binary}'],
        capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert done.stderr == (f"traj_node: InvalidInputError: joint_limits_file '{binary}' cannot "
                           'be read: it is not UTF-8 text (byte 31: invalid start byte)\n')
