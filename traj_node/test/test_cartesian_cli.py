"""``traj-plan cartesian``: request files through traj_node.tools.cartesian_cli."""

import json
import os

import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.tools import cli
import yaml

HERE = os.path.dirname(__file__)
EXAMPLES = os.path.join(HERE, '..', 'examples')
ARM6 = os.path.abspath(os.path.join(HERE, os.pardir, 'urdf', 'arm6.urdf'))
START = [0.0, -1.2, 1.5, -1.87, -1.5708, 0.0]
# FK of START (tool0 of arm6.urdf).
START_POSITION = np.array([-0.62830567, -0.13329963, 0.34303422])
LIMITS = {'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
          'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0}


def write_request(tmp_path, request, name='request.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(request))
    return str(path)


def line_request(urdf='arm6.urdf', offset=(0.1, -0.05, 0.0), **extra):
    request = {'robot': {'urdf': urdf, 'base_link': 'base_link', 'tip_link': 'tool0'},
               'start_positions': START,
               'segments': [{'type': 'line', 'pose': {
                   'position': (START_POSITION + offset).tolist()}}],
               'limits': LIMITS, 'time_law': 'quintic'}
    request.update(extra)
    return request


@pytest.fixture
def fixture_dir(tmp_path):
    (tmp_path / 'arm6.urdf').write_text(open(ARM6, encoding='utf-8').read())
    return tmp_path


def run(argv, capsys):
    status = cli.main(argv)
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_line_request_writes_the_plan_and_cartesian_fields(fixture_dir, capsys):
    path = write_request(fixture_dir, line_request())   # urdf relative to the request file
    status, out, err = run(['cartesian', path, '--dt', '0.05'], capsys)
    assert status == 0, err
    result = json.loads(out)
    for key in ('method', 'joint_names', 'duration', 't', 'positions', 'velocities',
                'accelerations', 'jerks', 'tip_positions', 'tip_orientations',
                'max_position_deviation', 'max_orientation_deviation'):
        assert key in result
    assert result['method'] == 'cartesian/quintic'
    assert len(result['joint_names']) == 6
    tips = np.array(result['tip_positions'])
    assert tips.shape == (len(result['t']), 3)
    assert np.array(result['tip_orientations']).shape == (len(result['t']), 4)
    assert_allclose(tips[0], START_POSITION, atol=1e-8)
    assert_allclose(tips[-1], START_POSITION + [0.1, -0.05, 0.0], atol=1e-8)
    assert_allclose(result['positions'][0], START, atol=0)
    assert result['max_position_deviation'] < 1e-6
    assert result['t'][1] == pytest.approx(0.05)


def test_csv_output_and_explicit_times(fixture_dir, capsys):
    path = write_request(fixture_dir, line_request())
    status, out, err = run(['cartesian', path, '--times', '0,0.25,0.5', '--format', 'csv'],
                           capsys)
    assert status == 0, err
    lines = out.strip().splitlines()
    header = lines[0].split(',')
    assert header[0] == 't' and 'tip_positions_0' in header and 'tip_orientations_3' in header
    assert len(lines) == 4
    assert float(lines[2].split(',')[0]) == 0.25


def test_urdf_as_xml_text_and_stretch(fixture_dir, capsys):
    xml = open(ARM6, encoding='utf-8').read()
    request = line_request(urdf=xml, joint_limits={'max_velocity': 0.1})
    path = write_request(fixture_dir, request)
    status, out, err = run(['cartesian', path], capsys)
    assert status == 2
    assert err.count('\n') == 1 and 'velocity of joint' in err and 'limit is 0.1' in err
    status, out, err = run(['cartesian', path, '--stretch'], capsys)
    assert status == 0, err
    velocities = np.array(json.loads(out)['velocities'])
    assert np.abs(velocities).max() <= 0.1 * (1 + 1e-6)


def test_unreachable_request_exits_2_with_one_line_naming_sample_and_pose(fixture_dir, capsys):
    path = write_request(fixture_dir, line_request(offset=(-0.6, 0.0, 0.0)))
    status, out, err = run(['cartesian', path], capsys)
    assert status == 2
    assert out == ''
    assert err.count('\n') == 1
    assert err.startswith('traj-plan: error: sample ')
    assert 'unreachable: position [' in err and 'orientation [' in err


@pytest.mark.parametrize('change, message', [
    ({'speed': 1}, 'speed is not a Cartesian request field'),
    ({'robot': {'urdf': 'arm6.urdf', 'base_link': 'base_link', 'tip_link': 'flange'}},
     "robot.tip_link is 'flange': not a link"),
    ({'segments': [{'type': 'spline', 'pose': {'position': [0, 0, 0]}}]},
     r"segments\[0\].type is 'spline'"),
    ({'segments': [{'type': 'circle', 'interim': {'position': [0, 0, 0]},
                    'pose': {'position': START_POSITION.tolist()}}]},
     'full circle through an interim point is ambiguous'),
    ({'time_law': 'sine'}, "time_law is 'sine'"),
    ({'limits': {'max_linear_velocity': 0.2}}, 'limits.max_linear_acceleration is missing'),
    ({'segments': [{'pose': {'position': START_POSITION.tolist(),
                             'orientaton': [0, 0, 0, 1]}}]},
     r'segments\[0\].pose.orientaton is not a pose field \(known: position, orientation\)'),
    ({'segments': [{'pose': {'position': START_POSITION.tolist(), 'frame_id': 'tool0'}}]},
     r'segments\[0\].pose.frame_id is not a pose field'),
    ({'segments': [{'type': 'circle', 'interim': {'position': [0, 0, 0], 'frame_id': 'x'},
                    'pose': {'position': START_POSITION.tolist()}}]},
     r'segments\[0\].interim.frame_id is not a point field'),
    ({'track_orientation': 'false'}, "track_orientation is 'false': must be true or false"),
    ({'robot': {'urdf': 'arm6.urdf', 'base_link': ['base_link'], 'tip_link': 'tool0'}},
     r"robot.base_link is \['base_link'\]: must be a link name \(a string\)"),
    ({'robot': {'urdf': 5, 'base_link': 'base_link', 'tip_link': 'tool0'}},
     'robot.urdf is 5: must be a URDF file path or XML text'),
    ({'segments': [{'type': 'circle', 'interim': [-0.52830567, -0.13329863, 0.34303422],
                    'pose': {'position': (START_POSITION + [0.2, 0, 0]).tolist()}}]},
     r'segments\[0\].interim .*nearly collinear'),
])
def test_bad_requests_exit_2_naming_the_field(fixture_dir, capsys, change, message):
    import re

    request = line_request()
    request.update(change)
    status, out, err = run(['cartesian', write_request(fixture_dir, request)], capsys)
    assert status == 2
    assert err.count('\n') == 1
    assert re.search(message, err), err


def test_a_robot_file_that_is_not_utf8_exits_2_naming_it(fixture_dir, capsys):
    (fixture_dir / 'binary.urdf').write_bytes(b'<robot name="x">\xff\xfe</robot>')
    request = line_request(urdf='binary.urdf')
    status, out, err = run(['cartesian', write_request(fixture_dir, request)], capsys)
    assert status == 2 and out == ''
    assert err == (f"traj-plan: error: robot.urdf is '{fixture_dir / 'binary.urdf'}': the file "
                   'is not UTF-8 text (byte 16: invalid start byte)\n')


def test_examples_plan_and_plot(tmp_path, capsys):
    for name in ('cartesian_line.yaml', 'cartesian_arc.yaml', 'cartesian_blended.yaml',
                 'cartesian_blended_profile.yaml'):
        if name == 'cartesian_arc.yaml':
            pytest.importorskip('traj_node.core.lspb')
        png = tmp_path / (name + '.png')
        status, out, err = run(['cartesian', os.path.join(EXAMPLES, name), '--dt', '0.1',
                                '--plot', str(png)], capsys)
        assert status == 0, (name, err)
        result = json.loads(out)
        assert result['max_position_deviation'] < 1e-5
        data = png.read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 10_000


def test_plot_of_an_unsupported_format_is_one_line_exit_2(tmp_path, capsys):
    out = tmp_path / 'out.jpgx'
    status, stdout, err = run(['cartesian', os.path.join(EXAMPLES, 'cartesian_line.yaml'),
                               '--plot', str(out)], capsys)
    assert status == 2 and stdout == '' and err.count('\n') == 1, err
    assert f"--plot '{out}' cannot be written: format 'jpgx' is not supported" in err
    assert not out.exists()
