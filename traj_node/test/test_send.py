"""
traj-send: goal files are checked against the message's field types before anything is sent.

A value of the wrong type, or an integer beyond its field's range, in a topic message, an
action goal or a service request is a bad file: exit 2, one line naming the field and the type.
"""

from pathlib import Path
import subprocess
import sys

import pytest
from traj_node.ros.send import fill_message, interface_from_yaml, main, message_from_yaml
from traj_node.tools.cli import yaml_loader
import yaml

POINT = '{positions: [0.1, 0.2, 0.3]'


@pytest.mark.parametrize('text, field, expected', [
    # action goals (FollowJointTrajectory)
    ('trajectory:\n  joint_names: [j1, j2, j3]\n  points:\n    - ' + POINT
     + ', time_from_start: {sec: 1.5, nanosec: 0}}\n',
     'trajectory.points[0].time_from_start.sec is 1.5', 'an integer (int32)'),
    ('trajectory:\n  joint_names: [1, 2, 3]\n  points:\n    - ' + POINT + '}\n',
     'trajectory.joint_names[0] is 1', 'a string'),
    ('trajectory:\n  joint_names: [j1, j2, j3]\n  points:\n    - ' + POINT + '}\n'
     'goal_time_tolerance: {sec: 99999999999}\n',
     'goal_time_tolerance.sec is 99999999999', 'an integer in [-2147483648, 2147483647]'),
    ('trajectory:\n  joint_names: [j1]\n  points:\n    - {positions: [x]}\n',
     "trajectory.points[0].positions[0] is 'x'", 'a number (double)'),
    # topic messages (JointTrajectory)
    ('joint_names: [j1, j2, j3]\npoints:\n  - ' + POINT
     + ', time_from_start: {sec: 99999999999, nanosec: 0}}\n',
     'points[0].time_from_start.sec is 99999999999', 'an integer in [-2147483648, 2147483647]'),
    ('joint_names: [j1, j2, j3]\npoints:\n  - ' + POINT
     + ', time_from_start: {sec: 1, nanosec: -1}}\n',
     'points[0].time_from_start.nanosec is -1', 'an integer in [0, 4294967295] (uint32)'),
    ('joint_names: [j1, j2, j3]\npoints: 5\n', 'points is 5', 'a list'),
])
def test_a_field_of_the_wrong_type_or_range_is_one_line_exit_2(tmp_path, capsys, text, field,
                                                               expected):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(text)
    assert main([str(bad), '--timeout', '0.1']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1, err
    assert field in err and f'must be {expected}' in err, err


def test_a_service_request_of_the_wrong_type_does_not_abort_the_process(tmp_path):
    # A number where PlanTrajectory's method string goes used to reach the C conversion when
    # the request was sent, which aborted the interpreter on a failed assertion (with a server
    # there; without one the file was never refused): run it in a process of its own.
    bad = tmp_path / 'request.yaml'
    bad.write_text('goal:\n  joint_names: [j1]\n  points:\n    - {positions: [0.3]}\n'
                   'method: 5\n')
    done = subprocess.run([sys.executable, '-m', 'traj_node.ros.send', str(bad), '--timeout',
                           '0.1'], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count('\n') == 1, done.stderr
    assert 'method is 5: must be a string' in done.stderr


def test_fill_message_converts_and_checks_values():
    from trajectory_msgs.msg import JointTrajectory

    msg, suffix = message_from_yaml({'joint_names': ['j1'], 'points': [
        {'positions': [1], 'time_from_start': {'sec': 2, 'nanosec': 5}}]})
    assert suffix == 'joint_goal' and isinstance(msg, JointTrajectory)
    assert list(msg.points[0].positions) == [1.0]
    assert type(msg.points[0].positions[0]) is float
    assert (msg.points[0].time_from_start.sec, msg.points[0].time_from_start.nanosec) == (2, 5)
    with pytest.raises(TypeError, match=r'points\[0\].time_from_start.sec is True'):
        message_from_yaml({'joint_names': ['j1'], 'points': [
            {'positions': [1.0], 'time_from_start': {'sec': True}}]})


def test_every_msg_example_fills_and_serialises():
    from rclpy.serialization import serialize_message

    folder = Path(__file__).resolve().parents[1] / 'msg_examples'
    files = sorted(folder.glob('*.yaml'))
    assert len(files) >= 8
    for path in files:
        data = yaml.safe_load(path.read_text())
        interface = interface_from_yaml(data)
        if interface is None:
            msg, _ = message_from_yaml(data)
        else:
            kind, cls, _ = interface
            msg = fill_message(cls.Goal() if kind == 'action' else cls.Request(), data)
        assert serialize_message(msg), path.name


def test_numbers_with_an_exponent_are_numbers(tmp_path, capsys):
    # YAML 1.1 reads 1e-3 as a string; the goal files are read as traj-plan's requests are,
    # so the value is a number and the file is fine (no node here: exit 1, nothing listens).
    good = tmp_path / 'goal.yaml'
    good.write_text('joint_names: [j1, j2, j3]\npoints:\n  - {positions: [1e-3, 2E-3, 5e0]}\n')
    assert main([str(good), '--timeout', '0.1']) == 1
    assert 'wrong type' not in capsys.readouterr().err
    msg, _ = message_from_yaml(yaml.load(good.read_text(), Loader=yaml_loader()))
    assert list(msg.points[0].positions) == [1e-3, 2e-3, 5.0]


@pytest.mark.parametrize('option, value', [('--timeout', 'nan'), ('--timeout', '-1'),
                                           ('--result-timeout', 'inf'),
                                           ('--result-timeout', '-0.5')])
def test_a_timeout_that_is_not_a_finite_duration_is_one_line_exit_2(
        tmp_path, capsys, option, value):
    good = tmp_path / 'goal.yaml'
    good.write_text('joint_names: [j1]\npoints:\n  - {positions: [0.1]}\n')
    assert main([str(good), option, value]) == 2
    err = capsys.readouterr().err
    assert err == (f'traj-send: error: {option} is {float(value):g}: must be a finite number of '
                   'seconds >= 0\n')


def test_an_accepted_goal_without_a_result_in_time_is_no_result_exit_1(
        tmp_path, capsys, monkeypatch):
    from traj_node.ros import send

    calls = []

    def no_result(goal, action_type, name, **kwargs):
        calls.append(kwargs)
        return True, 4, None  # what send_goal returns when no result came in time

    monkeypatch.setattr(send, 'send_goal', no_result)
    goal = tmp_path / 'goal.yaml'
    goal.write_text('trajectory:\n  joint_names: [j1]\n  points:\n    - {positions: [0.3], '
                    'time_from_start: {sec: 1, nanosec: 0}}\n')
    assert main([str(goal), '--result-timeout', '2.5', '--timeout', '0.1']) == 1
    assert calls == [{'timeout': 0.1, 'result_timeout': 2.5}]
    assert capsys.readouterr().out == ('traj-send: /traj_node/follow_joint_trajectory: goal '
                                       'accepted, 4 feedback message(s); no result within '
                                       '2.5 s\n')


def test_send_goal_returns_no_result_when_the_motion_outlasts_its_result_timeout(ros):
    import threading
    import time

    from builtin_interfaces.msg import Duration
    from control_msgs.action import FollowJointTrajectory
    from conftest import JOINTS
    from traj_node.ros.send import send_goal
    from trajectory_msgs.msg import JointTrajectoryPoint

    ros.start_node()
    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = JOINTS
    goal.trajectory.points = [JointTrajectoryPoint(positions=[0.5, 0.5, 0.5],
                                                   time_from_start=Duration(sec=4))]
    outcome = []

    def run():
        started = time.monotonic()
        outcome.append(send_goal(goal, FollowJointTrajectory,
                                 f'{ros.namespace}/traj_node/follow_joint_trajectory',
                                 context=ros.context, result_timeout=0.5))
        outcome.append(time.monotonic() - started)

    thread = threading.Thread(target=run)
    thread.start()
    ros.spin_until(lambda: not thread.is_alive(), timeout=10, what='send_goal')
    (accepted, feedback, result), waited = outcome
    assert accepted and result is None
    assert 0.5 <= waited < 3.0  # it returned at its result timeout, before the motion's end
    accepted = next(s for s in ros.statuses if s['state'] == 'accepted')
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=8)  # the goal itself went on


def test_a_file_that_is_not_valid_yaml_names_the_line_column_and_problem(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('joint_names: [j1]\npoints:\n  - {positions: [0.1}\n')
    assert main([str(bad), '--timeout', '0.1']) == 2
    assert capsys.readouterr().err == (f'traj-send: {bad}: not valid YAML at line 3, column 21: '
                                       "expected ',' or ']', but got '}'\n")
