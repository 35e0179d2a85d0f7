"""
The README's main command, ``traj-demo``.

``traj-demo`` runs the node, its simulated robot and the demo goals, and writes the plot.
The recorded stream it plots must be continuous and within the demo's limits.
"""

import numpy as np
import pytest
from traj_node.tools import demo, plot


def test_demo_sends_every_goal_streams_within_the_limits_and_writes_the_plot(
        tmp_path, monkeypatch, capsys):
    captured = {}
    real_plot = plot.plot_trajectory

    def keep(data, path, **kwargs):
        captured.update(data)
        return real_plot(data, path, **kwargs)

    monkeypatch.setattr(plot, 'plot_trajectory', keep)
    out, bag = tmp_path / 'demo.png', tmp_path / 'demo_bag'
    assert demo.main(['--out', str(out), '--bag', str(bag)]) == 0
    printed = capsys.readouterr().out
    assert printed.count(' accepted (') == 4, printed  # multi, timed, multi, retarget
    # Through ~/follow_joint_trajectory: every goal reaches its goal tolerance, but the one
    # the retarget takes over from, which ends with the reason (on a loaded machine the
    # switch is planned further ahead, and that goal may end first).
    succeeded = printed.count(': result 0 (succeeded)')
    preempted = printed.count(': result -1 (preempted: goal ')
    assert (succeeded, preempted) in ((3, 1), (4, 0)), printed
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and out.stat().st_size > 10_000

    p, v, a = (np.asarray(captured[k]) for k in ('positions', 'velocities', 'accelerations'))
    assert p.shape[1] == 3 and len(p) > 5 * demo.RATE_HZ  # several seconds of setpoints
    period = 1.0 / demo.RATE_HZ
    vmax = np.asarray(demo.LIMITS['max_velocity'])
    amax = np.asarray(demo.LIMITS['max_acceleration'])
    jmax = np.asarray(demo.LIMITS['max_jerk'])
    assert (np.abs(v) <= vmax * (1 + 1e-9)).all()
    assert (np.abs(a) <= amax * (1 + 1e-9)).all()
    # Continuity from one setpoint to the next, retarget included: no jump beyond what the
    # limits allow in the time between them (one period, or whole periods after a skipped
    # deadline: the stamps say which).
    steps = np.diff(np.asarray(captured['t']))[:, None]
    assert (steps >= period * (1 - 1e-9)).all()
    assert (np.abs(np.diff(p, axis=0)) <= vmax * steps * (1 + 1e-6)).all()
    assert (np.abs(np.diff(v, axis=0)) <= amax * steps * (1 + 1e-6)).all()
    assert (np.abs(np.diff(a, axis=0)) <= jmax * steps * (1 + 1e-6)).all()
    assert np.abs(v).max() > 0.5 * vmax.min()  # it really moved
    assert np.allclose(v[-1], 0.0, atol=1e-9) and np.allclose(a[-1], 0.0, atol=1e-9)

    # The bag round trip: every setpoint the demo plotted within the bag's span (the bag's
    # recorder may discover the stream a little later, but before the first goal) is in the
    # bag with identical values, the Trajectory read back passes through every recorded
    # setpoint, and the bag holds the four goals' statuses and the simulated robot's
    # joint_states.
    from traj_node.tools import record

    contents = record.read_bag(bag)
    times, positions, velocities, accelerations, names = record.setpoint_samples(contents)
    assert names == ['j1', 'j2', 'j3']
    # Setpoints are stamped on the period grid: a stamp's period index names it.
    start = captured['start_stamp']
    row_of = {round((t - start) * demo.RATE_HZ): k for k, t in enumerate(times)}
    plotted = [round(t * demo.RATE_HZ) for t in captured['t']]
    first, last = min(row_of), max(row_of)
    inside = [k for k, period in enumerate(plotted) if first <= period <= last]
    assert plotted[inside[0]] <= round(captured['waypoint_times'][0] * demo.RATE_HZ)
    assert len(inside) > 0.9 * len(plotted)
    rows = [row_of.get(plotted[k]) for k in inside]
    assert None not in rows, f'{rows.count(None)} plotted setpoints are missing from the bag'
    assert np.array_equal(positions[rows], p[inside])
    assert np.array_equal(velocities[rows], v[inside])
    assert np.array_equal(accelerations[rows], a[inside])
    trajectory, t0 = record.setpoint_trajectory(contents)
    stamps = record.setpoint_stamps_ns(contents)  # exact: differences of float epochs are not
    sampled = trajectory.sample((stamps - stamps[0]) * 1e-9)
    assert np.allclose(sampled.positions, positions, rtol=0, atol=1e-9)
    assert np.allclose(sampled.velocities, velocities, rtol=0, atol=1e-9)
    assert np.allclose(sampled.accelerations, accelerations, rtol=0, atol=1e-9)
    states = [s['state'] for s in record.statuses(contents)]
    assert states.count('accepted') == 4, states
    measured = [topic for topic in contents if topic.endswith('/joint_states')]
    assert len(measured) == 1 and len(contents[measured[0]]) > 100
    assert demo.main(['--out', str(out), '--bag', str(bag)]) == 2  # never written over


@pytest.mark.parametrize('argv, message', [
    (['--examples', '{tmp}/missing'], "--examples '{tmp}/missing' is not a folder"),
    (['--examples', '{tmp}'], "--examples: '{tmp}/joint_goal_multi.yaml' cannot be used: "),
    (['--out', '{tmp}/demo.pgn'], "--out '{tmp}/demo.pgn' cannot be written: format 'pgn' is "
                                  'not supported (supported: '),
])
def test_bad_examples_or_out_are_one_line_exit_2_before_the_run(tmp_path, capsys, argv,
                                                                message):
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert demo.main(['--out', str(tmp_path / 'demo.png'), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and message.format(tmp=tmp_path) in err, err


def test_an_example_that_is_not_valid_yaml_names_the_line_column_and_problem(tmp_path, capsys):
    for name in demo.GOALS:
        (tmp_path / f'{name}.yaml').write_text(
            (demo.EXAMPLES / f'{name}.yaml').read_text())
    (tmp_path / 'joint_goal_multi.yaml').write_text('joint_names: [j1, j2\npoints: []\n')
    assert demo.main(['--out', str(tmp_path / 'demo.png'), '--examples', str(tmp_path)]) == 2
    assert capsys.readouterr().err == (
        f"traj-demo: error: --examples: '{tmp_path}/joint_goal_multi.yaml' cannot be used: "
        "not valid YAML at line 2, column 7: expected ',' or ']', but got ':'\n")


def test_an_unsupported_out_format_is_refused_before_its_folders_are_made(tmp_path, capsys):
    out = tmp_path / 'new' / 'dir' / 'demo.foo'
    assert demo.main(['--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"traj-demo: error: --out '{out}' cannot be written: format 'foo' is "
                          'not supported (supported: ') and err.count('\n') == 1, err
    assert not (tmp_path / 'new').exists()
