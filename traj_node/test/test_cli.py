"""
The ``traj-plan`` CLI: output numbers and layout, sampling, plots, and every bad request.

Two kinds of test:

- in-process (``main(argv)``) with a private rest-to-rest cubic registered as method ``fake``,
  so the CLI mechanics are proven whatever planner modules exist;
- through the real console script (a subprocess), with the real ``cubic`` method and the
  ``examples/`` requests.

Niku's cubic (30 deg -> 75 deg in 5 s, at rest at both ends) is
:math:`q(t) = 30 + 5.4 t^2 - 0.72 t^3`: 34.68, 45.84, 59.16, 70.32 deg at 1, 2, 3, 4 s, peak
velocity 13.5 deg/s at 2.5 s.
"""

import copy
import csv
import io
import json
import math
from pathlib import Path
import re
import shutil
import subprocess
import sys
import types

from fake_method import fake_rest_to_rest
import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core import KinematicsError, method_names, PlanRequest
from traj_node.core import methods as registered
from traj_node.tools import cli
import yaml

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'

NIKU = {
    'method': 'cubic',
    'joint_names': ['joint1'],
    'waypoints': [
        {'positions': [30.0], 'velocities': [0.0], 'time': 0.0},
        {'positions': [75.0], 'velocities': [0.0], 'time': 5.0},
    ],
    'limits': {'max_velocity': [20.0], 'max_acceleration': [20.0]},
}
NIKU_AT_1234 = [34.68, 45.84, 59.16, 70.32]


def niku_velocity(t):
    return 10.8 * t - 2.16 * t**2


# -- the private method and helpers ----------------------------------------------------------
@pytest.fixture
def fake_method():
    """Ensure method ``fake`` (registered by importing ``fake_method``) is in the registry."""
    assert 'fake' in method_names()


def write_request(directory, data, name='request.yaml'):
    path = Path(directory) / name
    path.write_text(yaml.safe_dump(data) if isinstance(data, dict) else data)
    return str(path)


def fake_niku(**changes):
    data = copy.deepcopy(NIKU)
    data['method'] = 'fake'
    data.update(changes)
    return data


def run_main(argv, capsys):
    """``(status, stdout, stderr)`` of ``cli.main(argv)`` in this process."""
    try:
        status = cli.main([str(a) for a in argv])
    except SystemExit as stop:  # argparse usage errors
        status = stop.code
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def traj_plan_command():
    """Return the installed console script next to this interpreter, else ``python -m``."""
    script = Path(sys.executable).parent / 'traj-plan'
    if script.exists():
        return [str(script)]
    found = shutil.which('traj-plan')
    return [found] if found else [sys.executable, '-m', 'traj_node.tools.cli']


def run_script(*argv, command=None):
    done = subprocess.run((command or traj_plan_command()) + [str(a) for a in argv],
                          capture_output=True, text=True, timeout=120)
    return done.returncode, done.stdout, done.stderr


def assert_one_line_error(status, out, err, pattern):
    assert status == 2, (status, out, err)
    assert out == ''
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith('traj-plan: error: '), lines[0]
    assert 'Traceback' not in err
    assert re.search(pattern, lines[0]), (pattern, lines[0])


# -- output: numbers and layout (in-process) -------------------------------------------------
def test_json_has_the_spec_fields_and_niku_numbers(tmp_path, capsys, fake_method):
    status, out, err = run_main(
        ['plan', write_request(tmp_path, fake_niku()), '--times', '1,2,3,4'], capsys)
    assert status == 0, err
    result = json.loads(out)
    assert list(result) == ['method', 'joint_names', 'duration', 't', 'positions',
                            'velocities', 'accelerations', 'jerks']
    assert result['method'] == 'fake'
    assert result['joint_names'] == ['joint1']
    assert result['duration'] == 5.0
    assert result['t'] == [1.0, 2.0, 3.0, 4.0]
    assert_allclose(np.array(result['positions'])[:, 0], NIKU_AT_1234, rtol=0, atol=1e-12)
    assert_allclose(np.array(result['velocities'])[:, 0], niku_velocity(np.arange(1.0, 5.0)),
                    atol=1e-12)
    # q'' = 10.8 - 4.32 t, q''' = -4.32 inside the motion
    assert_allclose(np.array(result['accelerations'])[:, 0], 10.8 - 4.32 * np.arange(1.0, 5.0),
                    atol=1e-12)
    assert_allclose(np.array(result['jerks'])[:, 0], -4.32, atol=1e-12)


def test_times_outside_the_motion_give_the_rest_states(tmp_path, capsys, fake_method):
    # A list starting with a negative time must be attached with '=' (argparse reads a lone
    # "-1,..." as an option).
    status, out, _ = run_main(
        ['plan', write_request(tmp_path, fake_niku()), '--times=-1,0,5,7.5'], capsys)
    assert status == 0
    result = json.loads(out)
    assert_allclose(np.array(result['positions'])[:, 0], [30, 30, 75, 75], atol=1e-12)
    assert_allclose(np.array(result['jerks'])[[0, 3], 0], 0.0, atol=0)


def test_json_request_file_is_read_too(tmp_path, capsys, fake_method):
    path = write_request(tmp_path, json.dumps(fake_niku()), name='request.json')
    status, out, _ = run_main(['plan', path, '--times', '2.5'], capsys)
    assert status == 0
    assert_allclose(json.loads(out)['velocities'], [[13.5]], atol=1e-12)


# Niku's request with every number written with an exponent, as JSON writers do (1e-05, 3e1).
NIKU_EXPONENTS = ('{"method": "fake", "joint_names": ["joint1"], "waypoints": ['
                  '{"positions": [3e1], "velocities": [0e0], "time": 0E0}, '
                  '{"positions": [7.5e1], "velocities": [1e-05], "time": 5e+0}], '
                  '"limits": {"max_velocity": [2e1], "max_acceleration": [2E1]}}')


@pytest.mark.parametrize('name', ['request.json', 'request.yaml'])
def test_numbers_with_exponents_are_numbers_in_json_and_yaml(tmp_path, capsys, fake_method,
                                                             name):
    # YAML 1.1 reads 1e-05 or 3e1 (no dot, or no exponent sign) as strings; JSON and YAML 1.2
    # read numbers.
    status, out, err = run_main(['plan', write_request(tmp_path, NIKU_EXPONENTS, name=name),
                                 '--times', '1,2,3,4'], capsys)
    assert status == 0, err
    assert_allclose(np.array(json.loads(out)['positions'])[:, 0], NIKU_AT_1234, atol=1e-9)
    yaml_text = ('method: fake\njoint_names: [joint1]\nwaypoints:\n'
                 '  - {positions: [3e1], time: 0}\n  - {positions: [75], time: 5e0}\n'
                 'limits: {max_velocity: 2e1, max_acceleration: 2.0e+1}\n')
    assert cli.load_request_file(write_request(tmp_path, yaml_text, name='plain.yaml')) == {
        'method': 'fake', 'joint_names': ['joint1'],
        'waypoints': [{'positions': [30.0], 'time': 0}, {'positions': [75], 'time': 5.0}],
        'limits': {'max_velocity': 20.0, 'max_acceleration': 20.0}}


def test_invalid_json_names_line_and_column(tmp_path, capsys):
    path = write_request(tmp_path, '{"method": "fake",\n "joint_names": [j1]}', name='r.json')
    status, out, err = run_main(['plan', path], capsys)
    assert_one_line_error(status, out, err, r"'.*r\.json' is not valid JSON at line 2, column 18")


def test_csv_header_groups_columns_by_quantity(tmp_path, capsys, fake_method):
    data = fake_niku(joint_names=['a', 'b'], limits=None, waypoints=[
        {'positions': [30.0, 0.0], 'time': 0.0}, {'positions': [75.0, 10.0], 'time': 5.0}])
    path = write_request(tmp_path, data)
    status, out, _ = run_main(['plan', path, '--times', '1,2,3,4', '--format', 'csv'], capsys)
    assert status == 0
    rows = list(csv.reader(io.StringIO(out)))
    assert rows[0] == ['t', 'a_pos', 'b_pos', 'a_vel', 'b_vel', 'a_acc', 'b_acc',
                       'a_jerk', 'b_jerk']
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (4, 9)
    assert_allclose(table[:, 0], [1, 2, 3, 4])
    assert_allclose(table[:, 1], NIKU_AT_1234, atol=1e-12)
    # joint b moves 10 deg in 5 s: q = 10 (3 s^2 - 2 s^3), s = t / 5
    s = table[:, 0] / 5
    assert_allclose(table[:, 2], 10 * (3 * s**2 - 2 * s**3), atol=1e-12)
    status, out_json, _ = run_main(['plan', path, '--times', '1,2,3,4'], capsys)
    result = json.loads(out_json)
    # The CSV carries the same numbers as the JSON, to full precision.
    assert_allclose(table[:, 3:5], result['velocities'], rtol=0, atol=0)
    assert_allclose(table[:, 7:9], result['jerks'], rtol=0, atol=0)


def test_dt_samples_from_start_to_end(tmp_path, capsys, fake_method):
    status, out, _ = run_main(['plan', write_request(tmp_path, fake_niku()), '--dt', '0.5'],
                              capsys)
    assert status == 0
    t = json.loads(out)['t']
    assert len(t) == 11
    assert_allclose(t, np.arange(11) * 0.5, atol=1e-12)
    assert t[-1] == 5.0
    # a period that does not divide the duration: the end is still the last sample
    status, out, _ = run_main(['plan', write_request(tmp_path, fake_niku()), '--dt', '0.75'],
                              capsys)
    t = json.loads(out)['t']
    assert_allclose(t[:-1], np.arange(7) * 0.75)
    assert t[-1] == 5.0


def test_default_dt_is_10ms_and_coarser_for_long_plans(tmp_path, capsys, fake_method):
    status, out, _ = run_main(['plan', write_request(tmp_path, fake_niku())], capsys)
    t = np.array(json.loads(out)['t'])
    assert len(t) == 501
    assert_allclose(np.diff(t), cli.DEFAULT_DT, atol=1e-12)
    long_plan = fake_niku(limits=None, waypoints=[
        {'positions': [0.0], 'time': 0.0}, {'positions': [1.0], 'time': 400.0}])
    status, out, _ = run_main(['plan', write_request(tmp_path, long_plan)], capsys)
    t = np.array(json.loads(out)['t'])
    assert len(t) == cli.MAX_DEFAULT_SAMPLES + 1
    assert_allclose(np.diff(t), 400.0 / cli.MAX_DEFAULT_SAMPLES, rtol=1e-9)


def test_stretch_slows_an_infeasible_timed_plan_down(tmp_path, capsys, fake_method):
    # Peak velocity 13.5 deg/s over a 10 deg/s limit: the plan must be 13.5 / 10 times slower.
    path = write_request(tmp_path, fake_niku(limits={'max_velocity': [10.0]}))
    status, out, err = run_main(['plan', path], capsys)
    assert_one_line_error(status, out, err, r'velocity.*joint1.*13\.5.*10')
    status, out, err = run_main(['plan', path, '--stretch', '--times', '3.375'], capsys)
    assert status == 0, err
    result = json.loads(out)
    assert_allclose(result['duration'], 6.75, rtol=1e-8)
    assert_allclose(result['velocities'], [[10.0]], rtol=1e-8)  # the new peak, at mid-motion


def test_plot_writes_a_png(tmp_path, capsys, fake_method):
    png = tmp_path / 'out.png'
    status, out, err = run_main(
        ['plan', write_request(tmp_path, fake_niku()), '--dt', '0.5', '--plot', png], capsys)
    assert status == 0, err
    assert json.loads(out)['t'][-1] == 5.0  # the samples still go to stdout
    data = png.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 20_000  # four axes with curves, not an empty canvas


def test_plot_from_a_result_mapping_with_limits(tmp_path):
    from traj_node.tools.plot import plot_trajectory

    trajectory = fake_rest_to_rest(PlanRequest.from_dict(fake_niku(
        joint_names=['a', 'b'], limits=None,
        waypoints=[{'positions': [0.0, 1.0], 'time': 0.0}, {'positions': [2.0, 0.0], 'time': 1.0},
                   {'positions': [1.0, 1.0], 'time': 3.0}])))
    result = cli.trajectory_result(trajectory, cli.sample_times(trajectory, None, 0.01))
    result['waypoint_times'] = [0.0, 1.0, 3.0]
    png = tmp_path / 'mapping.png'
    limits = {'max_velocity': [4.0, 2.0], 'max_acceleration': 15.0, 'max_jerk': 100.0}
    assert plot_trajectory(result, png, limits=limits, title='two joints') == png
    data = png.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 20_000


def test_plot_to_an_unwritable_path_is_a_bad_request(tmp_path, capsys, fake_method):
    target = tmp_path / 'no_such_dir' / 'out.png'
    status, out, err = run_main(
        ['plan', write_request(tmp_path, fake_niku()), '--plot', target], capsys)
    assert_one_line_error(status, out, err, r'--plot .*no_such_dir.*cannot be written')


@pytest.mark.parametrize('name, reason', [
    ('out.txt', r"format 'txt' is not supported \(supported: .*png.*svg"),
    ('out.PGN', r"format 'PGN' is not supported"),
])
def test_plot_of_an_unsupported_format_is_a_bad_request(tmp_path, capsys, fake_method, name,
                                                        reason):
    status, out, err = run_main(
        ['plan', write_request(tmp_path, fake_niku()), '--plot', tmp_path / name], capsys)
    assert_one_line_error(status, out, err, rf"--plot '.*{re.escape(name)}' cannot be written: "
                                            + reason)
    assert not (tmp_path / name).exists()


def small_bag(path):
    """Write a traj-record bag of 100 JointState setpoints (test_record's synthetic one)."""
    from test_record import write_setpoint_bag

    write_setpoint_bag(path, 1_798_097_700, rate_hz=100.0)
    return path


@pytest.mark.parametrize('out, pattern', [
    ('x.pgn', r"--out '.*x\.pgn' cannot be written: format 'pgn' is not supported \(supported: "),
    ('no/such/dir/x.png', r"--out '.*x\.png' cannot be written: directory '.*no/such/dir' "
                          'does not exist'),
])
def test_plot_bag_to_a_name_it_cannot_write_is_a_bad_request(tmp_path, capsys, out, pattern):
    bag = small_bag(tmp_path / 'bag')
    status, stdout, err = run_main(['plot', bag, '--out', tmp_path / out], capsys)
    assert_one_line_error(status, stdout, err, pattern)


def test_plot_bag_marks_no_recorded_knot_as_a_waypoint(tmp_path, capsys, monkeypatch):
    import matplotlib.axes

    bag = small_bag(tmp_path / 'bag')
    lines = []
    real = matplotlib.axes.Axes.axvline
    monkeypatch.setattr(matplotlib.axes.Axes, 'axvline',
                        lambda axis, x, *a, **k: lines.append(x) or real(axis, x, *a, **k))
    status, out, err = run_main(['plot', bag, '--out', tmp_path / 'bag.png'], capsys)
    assert status == 0, err
    assert out.strip() == str(tmp_path / 'bag.png')
    assert (tmp_path / 'bag.png').read_bytes()[:8] == PNG_MAGIC
    assert sorted(set(lines)) == pytest.approx([0.0, 0.99])  # the start and end, 4 axes each


@pytest.mark.parametrize('argv, pattern', [
    (['--plot-scene', 'scene.png'], r"--plot-scene does not apply to the recording '.*': a "
                                    'recording has no robot and scene'),
    (['--plot-cspace', 'c.png'], r'--plot-cspace does not apply to the recording'),
    (['--stretch'], r'--stretch does not apply to the recording .*always slowed where the '
                    'limits need it'),
])
def test_options_that_do_not_apply_to_a_recording_are_refused(tmp_path, capsys, argv,
                                                              pattern):
    argv = [str(tmp_path / a) if a.endswith('.png') else a for a in argv]
    status, out, err = run_main(['plan', EXAMPLES / 'recording_sine.yaml', *argv], capsys)
    assert_one_line_error(status, out, err, pattern)
    assert not list(tmp_path.glob('*.png'))


def test_importing_the_cli_loads_neither_matplotlib_nor_rclpy():
    code = ('import sys, traj_node.tools.cli, traj_node.tools.plot, traj_node.tools.output; '
            "print(sorted(m for m in ('matplotlib', 'rclpy') if m in sys.modules))")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == '[]'


# -- bad requests (in-process, with the private method) -------------------------------------
def _nan_yaml(directory):
    return write_request(directory, """
method: fake
joint_names: [joint1]
waypoints:
  - {positions: [.nan], time: 0.0}
  - {positions: [75.0], time: 5.0}
""")


BAD_REQUESTS = [
    # (id, request (dict, text or a function of the directory), extra argv, message pattern)
    ('unknown method', fake_niku(method='septic'), [], r"method 'septic' is unknown"),
    ('nan position', _nan_yaml, [], r'waypoints\[0\]\.positions.*(NaN|nan|finite)'),
    ('wrong length', fake_niku(waypoints=[{'positions': [30.0, 1.0], 'time': 0.0},
                                          {'positions': [75.0], 'time': 5.0}]), [],
     r'waypoints\[0\]\.positions has 2 values: expected 1'),
    ('non-increasing times', fake_niku(waypoints=[{'positions': [30.0], 'time': 0.0},
                                                  {'positions': [50.0], 'time': 5.0},
                                                  {'positions': [75.0], 'time': 5.0}]), [],
     r'waypoints\[\*\]\.time'),
    ('unknown option', fake_niku(options={'via_velocty': 'zero'}), [],
     r"options\.via_velocty is not an option of method 'fake'"),
    ('unknown request field', dict(fake_niku(), limit={}), [], r'limit is not a request field'),
    ('not a mapping', '- 1\n- 2\n', [], r'must hold a mapping .*got a list'),
    ('empty file', '', [], r'must hold a mapping .*got empty'),
    ('invalid yaml', 'method: cubic\njoint_names: [a, b\n', [],
     r'not valid YAML/JSON at line \d+, column \d+'),
    ('times not numbers', fake_niku(), ['--times', 'a,b'],
     r"argument --times: entry 0 is 'a': must be a number"),
    ('times nan', fake_niku(), ['--times', '1,nan'],
     r'argument --times: entry 1 is nan: must be finite'),
    ('dt zero', fake_niku(), ['--dt', '0'], r'argument --dt: got 0: must be a finite number > 0'),
    ('dt negative', fake_niku(), ['--dt', '-0.1'], r'argument --dt: got -0.1: must be'),
    ('dt not a number', fake_niku(), ['--dt', 'fast'],
     r"argument --dt: got 'fast': must be a number"),
    ('dt too fine', fake_niku(), ['--dt', '1e-9'], r'dt = 1e-09 over 5.0 s gives'),
    ('times and dt', fake_niku(), ['--times', '1', '--dt', '0.5'],
     r'--dt.*not allowed with argument --times|--times.*not allowed with argument --dt'),
    ('unknown format', fake_niku(), ['--format', 'xml'], r"--format.*invalid choice: 'xml'"),
    ('limit violated', fake_niku(limits={'max_velocity': [10.0]}), [],
     r'velocity.*joint1.*10'),
]


@pytest.mark.parametrize('request_data, argv, pattern',
                         [case[1:] for case in BAD_REQUESTS], ids=[c[0] for c in BAD_REQUESTS])
def test_bad_request_exits_2_with_one_line(tmp_path, capsys, fake_method, request_data, argv,
                                           pattern):
    path = request_data(tmp_path) if callable(request_data) else write_request(tmp_path,
                                                                               request_data)
    status, out, err = run_main(['plan', path] + argv, capsys)
    assert_one_line_error(status, out, err, pattern)


def test_missing_file_exits_2_naming_it(tmp_path, capsys):
    missing = tmp_path / 'nowhere.yaml'
    status, out, err = run_main(['plan', missing], capsys)
    assert_one_line_error(status, out, err, r"request file '.*nowhere\.yaml' does not exist")


def test_missing_subcommand_and_unknown_flag_exit_2(capsys):
    assert_one_line_error(*run_main([], capsys), r'required: \{plan,cartesian,plot\}|command')
    assert_one_line_error(*run_main(['plan', 'x.yaml', '--fast'], capsys),
                          r'unrecognized arguments: --fast')


# -- cartesian dispatch ----------------------------------------------------------------------
def test_cartesian_gets_the_parsed_namespace(tmp_path, capsys, monkeypatch):
    seen = {}

    def run(args):
        seen.update(vars(args))
        cli.write_result({'method': 'line', 'joint_names': ['q'], 'duration': 1.0, 't': [0.5],
                          'positions': [[1.0]], 'velocities': [[0.0]],
                          'accelerations': [[0.0]], 'jerks': [[0.0]],
                          'tip_positions': [[0.1, 0.2, 0.3]]}, args.format, sys.stdout)
        return 0

    fake = types.ModuleType('traj_node.tools.cartesian_cli')
    fake.run = run
    monkeypatch.setitem(sys.modules, 'traj_node.tools.cartesian_cli', fake)
    status, out, err = run_main(['cartesian', 'line.yaml', '--times', '0.5,1', '--format',
                                 'csv', '--stretch', '--plot', tmp_path / 'c.png'], capsys)
    assert status == 0, err
    assert seen == {'command': 'cartesian', 'request': 'line.yaml', 'times': [0.5, 1.0],
                    'dt': None, 'format': 'csv', 'plot': str(tmp_path / 'c.png'),
                    'stretch': True}
    header, row = list(csv.reader(io.StringIO(out)))
    assert header[-3:] == ['tip_positions_0', 'tip_positions_1', 'tip_positions_2']
    assert_allclose(np.array(row, dtype=float)[-3:], [0.1, 0.2, 0.3])


def test_cartesian_errors_are_one_line(capsys, monkeypatch):
    def run(args):
        raise KinematicsError('sample 12: pose [0.9, 0.0, 0.3] is unreachable', sample=12)

    fake = types.ModuleType('traj_node.tools.cartesian_cli')
    fake.run = run
    monkeypatch.setitem(sys.modules, 'traj_node.tools.cartesian_cli', fake)
    assert_one_line_error(*run_main(['cartesian', 'x.yaml'], capsys),
                          r'sample 12: pose .* unreachable')


def test_cartesian_without_its_module_exits_2(capsys, monkeypatch):
    # None in sys.modules makes the import fail as if the module were not installed.
    monkeypatch.setitem(sys.modules, 'traj_node.tools.cartesian_cli', None)
    assert_one_line_error(*run_main(['cartesian', 'x.yaml'], capsys),
                          r'cartesian planning is not available')


# -- the reusable helpers --------------------------------------------------------------------
def test_sample_times_helper():
    trajectory = fake_rest_to_rest(PlanRequest.from_dict(fake_niku()))
    assert_allclose(cli.sample_times(trajectory, [3, 1], None), [3.0, 1.0])
    assert_allclose(cli.sample_times(trajectory, None, 2.5), [0, 2.5, 5])
    assert len(cli.sample_times(trajectory, None, None)) == 501
    with pytest.raises(cli.InvalidInputError, match=r'times is \[\]: must be a non-empty'):
        cli.sample_times(trajectory, [], None)
    with pytest.raises(cli.InvalidInputError, match=r"times is \['x'\]: must be a non-empty"):
        cli.sample_times(trajectory, ['x'], None)
    with pytest.raises(cli.InvalidInputError, match=r'dt is -1.0: must be a finite number > 0'):
        cli.sample_times(trajectory, None, -1.0)


def test_write_result_rejects_an_unknown_format():
    with pytest.raises(cli.InvalidInputError,
                       match=r"format 'yaml' is unknown: must be one of json, csv"):
        cli.write_result({}, 'yaml', io.StringIO())


# -- the real console script, the real cubic method ------------------------------------------
def test_console_script_niku_cubic():
    status, out, err = run_script('plan', EXAMPLES / 'niku_cubic.yaml', '--times', '1,2,3,4')
    assert status == 0, err
    result = json.loads(out)
    assert result['method'] == 'cubic'
    assert_allclose(np.array(result['positions'])[:, 0], NIKU_AT_1234, rtol=0, atol=1e-9)
    assert_allclose(np.array(result['velocities'])[:, 0], niku_velocity(np.arange(1.0, 5.0)),
                    atol=1e-9)


def test_module_entry_point_matches_the_console_script():
    argv = ('plan', EXAMPLES / 'niku_cubic.yaml', '--times', '1,2,3,4')
    by_module = run_script(*argv, command=[sys.executable, '-m', 'traj_node.tools.cli'])
    assert by_module == run_script(*argv)


def test_console_script_csv_and_dt(tmp_path):
    status, out, err = run_script('plan', EXAMPLES / 'niku_cubic.yaml', '--dt', '0.5',
                                  '--format', 'csv')
    assert status == 0, err
    rows = list(csv.reader(io.StringIO(out)))
    assert rows[0] == ['t', 'joint1_pos', 'joint1_vel', 'joint1_acc', 'joint1_jerk']
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (11, 5)
    assert table[-1, 0] == 5.0
    t = table[:, 0]
    assert_allclose(table[:, 1], 30 + 5.4 * t**2 - 0.72 * t**3, atol=1e-9)
    assert_allclose(table[[0, -1], 2], 0.0, atol=1e-9)  # at rest at both ends


def test_console_script_plot(tmp_path):
    png = tmp_path / 'niku.png'
    status, _, err = run_script('plan', EXAMPLES / 'niku_cubic.yaml', '--plot', png)
    assert status == 0, err
    data = png.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 20_000


def test_console_script_infeasible_then_stretched(tmp_path):
    data = yaml.safe_load((EXAMPLES / 'niku_cubic.yaml').read_text())
    data['limits'] = {'max_velocity': [10.0], 'max_acceleration': [20.0]}
    path = write_request(tmp_path, data)
    assert_one_line_error(*run_script('plan', path), r'velocity.*joint1.*10')
    status, out, err = run_script('plan', path, '--stretch', '--times', '0,6.75')
    assert status == 0, err
    result = json.loads(out)
    assert_allclose(result['duration'], 6.75, rtol=1e-8)
    assert_allclose(np.array(result['positions'])[:, 0], [30.0, 75.0], atol=1e-9)


def _console_bad_cases():
    def niku(**changes):
        data = copy.deepcopy(NIKU)
        data.update(changes)
        return data

    return [
        ('unknown method', niku(method='septic'), [], r"method 'septic' is unknown"),
        ('nan position', 'method: cubic\njoint_names: [joint1]\nwaypoints:\n'
                         '  - {positions: [.nan], time: 0.0}\n  - {positions: [1.0], time: 1.0}\n',
         [], r'waypoints\[0\]\.positions'),
        ('wrong length', niku(joint_names=['joint1', 'joint2']), [],
         r'waypoints\[0\]\.positions has 1 values: expected 2'),
        ('non-increasing times', niku(waypoints=[{'positions': [30.0], 'time': 2.0},
                                                 {'positions': [75.0], 'time': 1.0}]), [],
         r'waypoints\[\*\]\.time'),
        ('invalid yaml', 'method: [cubic\n', [], r'not valid YAML/JSON'),
        ('times not numbers', niku(), ['--times', 'a,b'],
         r"argument --times: entry 0 is 'a': must be a number"),
        ('dt zero', niku(), ['--dt', '0'], r'argument --dt: got 0'),
        ('times and dt', niku(), ['--times', '1', '--dt', '1'], r'not allowed with argument'),
        ('unknown option', niku(options={'speed': 2}), [], r'options\.speed'),
    ]


@pytest.mark.parametrize('request_data, argv, pattern',
                         [c[1:] for c in _console_bad_cases()],
                         ids=[c[0] for c in _console_bad_cases()])
def test_console_script_bad_requests(tmp_path, request_data, argv, pattern):
    assert_one_line_error(*run_script('plan', write_request(tmp_path, request_data), *argv),
                          pattern)


def test_console_script_missing_file(tmp_path):
    assert_one_line_error(*run_script('plan', tmp_path / 'missing.yaml'),
                          r"missing\.yaml' does not exist")


# -- every joint-space example plans through the CLI -----------------------------------------
JOINT_EXAMPLES = sorted(p for p in EXAMPLES.glob('*.yaml')
                        if 'method' in (yaml.safe_load(p.read_text()) or {}))


def test_there_is_an_example_for_every_method():
    methods = {yaml.safe_load(p.read_text())['method'] for p in JOINT_EXAMPLES}
    # The package's own methods (tests register others).
    assert methods == {m.name for m in registered().values() if m.module.startswith('traj_node.')}


@pytest.mark.parametrize('example', JOINT_EXAMPLES, ids=[p.stem for p in JOINT_EXAMPLES])
def test_example_plans_through_the_cli(example):
    status, out, err = run_script('plan', example, '--dt', '0.05')
    assert status == 0, err
    request = yaml.safe_load(example.read_text())
    result = json.loads(out)
    assert result['method'] == request['method']
    assert result['joint_names'] == request['joint_names']
    positions = np.array(result['positions'])
    assert positions.shape == (len(result['t']), len(request['joint_names']))
    assert_allclose(result['t'][-1] - result['t'][0], result['duration'], rtol=1e-12)
    # every method starts at the first waypoint and ends at the last (lspb_via only blends
    # near the vias)
    assert_allclose(positions[0], request['waypoints'][0]['positions'], atol=1e-9)
    assert_allclose(positions[-1], request['waypoints'][-1]['positions'], atol=1e-9)
    assert math.isfinite(result['duration']) and result['duration'] > 0
    # the samples respect the request's limits (the planner checked them exactly)
    for limit, quantity in (('max_velocity', 'velocities'), ('max_acceleration', 'accelerations'),
                            ('max_jerk', 'jerks')):
        if limit in request.get('limits', {}):
            bound = np.broadcast_to(request['limits'][limit], positions.shape)
            assert (np.abs(result[quantity]) <= bound * (1 + 1e-6)).all(), limit
