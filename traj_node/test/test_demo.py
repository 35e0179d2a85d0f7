"""The README's main command: ``traj-demo`` runs the node, its simulated robot and the demo
goals, and writes the plot. The recorded stream it plots must be continuous and within the
demo's limits."""

import numpy as np

from traj_node.tools import demo, plot


def test_demo_sends_every_goal_streams_within_the_limits_and_writes_the_plot(
        tmp_path, monkeypatch, capsys):
    captured = {}
    real_plot = plot.plot_trajectory

    def keep(data, path, **kwargs):
        captured.update(data)
        return real_plot(data, path, **kwargs)

    monkeypatch.setattr(plot, "plot_trajectory", keep)
    out = tmp_path / "demo.png"
    assert demo.main(["--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count(" accepted (") == 4, printed  # multi, timed, multi, retarget
    # Through ~/follow_joint_trajectory: every goal reaches its goal tolerance, but the one
    # the retarget takes over from, which ends with the reason (on a loaded machine the
    # switch is planned further ahead, and that goal may end first).
    succeeded = printed.count(": result 0 (succeeded)")
    preempted = printed.count(": result -1 (preempted: goal ")
    assert (succeeded, preempted) in ((3, 1), (4, 0)), printed
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000

    p, v, a = (np.asarray(captured[k]) for k in ("positions", "velocities", "accelerations"))
    assert p.shape[1] == 3 and len(p) > 5 * demo.RATE_HZ  # several seconds of setpoints
    period = 1.0 / demo.RATE_HZ
    vmax = np.asarray(demo.LIMITS["max_velocity"])
    amax = np.asarray(demo.LIMITS["max_acceleration"])
    jmax = np.asarray(demo.LIMITS["max_jerk"])
    assert (np.abs(v) <= vmax * (1 + 1e-9)).all()
    assert (np.abs(a) <= amax * (1 + 1e-9)).all()
    # Continuity from one setpoint to the next, retarget included: no jump beyond what the
    # limits allow in the time between them (one period, or whole periods after a skipped
    # deadline: the stamps say which).
    steps = np.diff(np.asarray(captured["t"]))[:, None]
    assert (steps >= period * (1 - 1e-9)).all()
    assert (np.abs(np.diff(p, axis=0)) <= vmax * steps * (1 + 1e-6)).all()
    assert (np.abs(np.diff(v, axis=0)) <= amax * steps * (1 + 1e-6)).all()
    assert (np.abs(np.diff(a, axis=0)) <= jmax * steps * (1 + 1e-6)).all()
    assert np.abs(v).max() > 0.5 * vmax.min()  # it really moved
    assert np.allclose(v[-1], 0.0, atol=1e-9) and np.allclose(a[-1], 0.0, atol=1e-9)
