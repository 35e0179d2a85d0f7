"""
Position limits hold for what is really played.

A goal whose last point carries a velocity is followed by a jerk-limited stop (the stream must
come to rest), and that brake must stay inside the joints' position limits too, not only the
plan up to the target.
"""

from conftest import JOINTS, LIMITS
import numpy as np
from numpy.testing import assert_allclose
from test_node_concurrency import make_runner, states
from traj_node.ros import goal_runner


def runner_with_upper_limit(upper):
    runner, statuses = make_runner()
    limits = np.tile([-np.inf, np.inf], (len(JOINTS), 1))
    limits[0, 1] = upper
    runner.reconfigure(runner.config.with_position_limits(limits))
    return runner, statuses


def goal_through(position, velocity):
    return goal_runner.JointGoal(np.array([[position, 0.0, 0.0]]),
                                 velocities=np.array([[velocity, 0.0, 0.0]]),
                                 joint_names=tuple(JOINTS))


def test_a_goal_whose_final_stop_overshoots_the_position_limit_is_rejected():
    # j1 arrives at 0.9 with 0.8 rad/s: braking (a 4, j 40) carries it beyond 1.0.
    runner, statuses = runner_with_upper_limit(1.0)
    status = runner.submit_joint_goal(goal_through(0.9, 0.8))
    assert status.state == 'rejected', status
    assert "planned position of joint 'j1' reaches" in status.reason
    assert 'beyond its position limit 1' in status.reason
    assert not runner.moving
    # The same goal with room for the brake is accepted, and the whole stream stays inside.
    runner, statuses = runner_with_upper_limit(1.2)
    status = runner.submit_joint_goal(goal_through(0.9, 0.8))
    assert status.state == 'accepted', status
    highest = 0.0
    for _ in range(2000):
        setpoint = runner.step(0.0)
        highest = max(highest, setpoint.positions[0])
        if 'succeeded' in states(statuses, status.goal_id):
            break
    assert 'succeeded' in states(statuses, status.goal_id)
    assert 1.0 < highest <= 1.2


# -- shutdown and the end of a goal ----------------------------------------------------------
def test_close_refuses_new_goals_and_the_shutdown_streams_the_stop_to_rest():
    """
    Check that close refuses new goals and the shutdown streams the stop to rest.

    At shutdown the node closes the runner (new goals and resumes refused, the motion
    stopped) and keeps streaming until it is at rest, so the last setpoint is a standstill.
    """
    import threading
    import types

    from test_node_concurrency import start_running_goal
    from traj_node.ros.node import _brake_to_rest

    runner, statuses = make_runner()
    first = start_running_goal(runner, statuses)
    last = []
    done, closed = threading.Event(), threading.Event()
    real_close = runner.close

    def close():
        result = real_close()
        closed.set()
        return result

    runner.close = close

    def stream():  # the streaming thread's part, from the moment the shutdown closed the runner
        closed.wait(5.0)
        while not done.is_set():
            last[:] = [runner.step(0.0)]

    streamer = threading.Thread(target=stream, daemon=True)
    streamer.start()
    logged = []
    node = types.SimpleNamespace(
        runner=runner, config=runner.config, streamer=types.SimpleNamespace(running=True),
        get_logger=lambda: types.SimpleNamespace(warning=logged.append, error=logged.append))
    try:
        _brake_to_rest(node)
        assert not runner.moving
    finally:
        done.set()
        streamer.join(5.0)
    assert logged == []
    assert states(statuses, first)[-1] == 'stopped'
    np.testing.assert_allclose(last[0].velocities, 0.0, atol=1e-12)
    refused = runner.submit_joint_goal(goal_runner.JointGoal(np.array([[0.1] * 3]),
                                                             joint_names=tuple(JOINTS)))
    assert refused.state == 'rejected'
    assert refused.reason == 'the node is shutting down: no new motion starts'


def test_a_pause_after_every_waypoint_was_passed_ends_the_goal_instead_of_backing_up():
    """
    Check that a pause after every waypoint was passed ends the goal instead of backing up.

    During the stop appended to a goal that ends with a velocity, every waypoint is passed:
    a pause ends the goal (succeeded) and leaves nothing to resume, where a resume would have
    driven back to pass the last waypoint again.
    """
    runner, statuses = runner_with_upper_limit(np.inf)
    status = runner.submit_joint_goal(goal_through(0.5, 0.8))
    end = runner.active.waypoint_times[-1]
    while runner.generator.time < end + 0.05:  # into the appended stop
        runner.step(0.0)
    ok, message = runner.pause()
    assert ok and message == f'goal {status.goal_id} had passed all its waypoints: stopping'
    assert states(statuses, status.goal_id) == ['accepted', 'executing', 'succeeded']
    assert runner.paused is None
    assert runner.resume() == (False, 'not paused')
    positions = []
    while runner.moving:
        positions.append(runner.step(0.0).positions[0])
    assert min(positions) > 0.5  # never back over the waypoint


def test_joint_states_are_judged_by_the_position_limits_in_force():
    # j1 measured at 1.1: beyond a limit of 1.0 (plus the tolerance), refused with the bound
    # in the reason; inside once the limit is reconfigured to 1.2, and no longer reported.
    problems = []
    runner, _ = runner_with_upper_limit(1.0)
    runner.on_measurement = problems.append
    runner.update_measured(JOINTS, [1.1, 0.0, 0.0])
    assert runner.measured_positions is None
    assert problems[-1].startswith("joint_states position of joint 'j1' is 1.1: outside [")
    assert 'not used as a start state' in problems[-1]
    runner.reconfigure(runner.config.with_position_limits(
        np.array([[-np.inf, 1.2], [-np.inf, np.inf], [-np.inf, np.inf]])))
    runner.update_measured(JOINTS, [1.1, 0.0, 0.0])
    assert runner.measured_positions.tolist() == [1.1, 0.0, 0.0]
    assert problems[-1] is None  # plausible again: reported once as cleared
    # A limit tightened again refuses it again (the bounds follow each configuration).
    runner.reconfigure(runner.config.with_position_limits(
        np.array([[-np.inf, 1.05], [-np.inf, np.inf], [-np.inf, np.inf]])))
    runner.update_measured(JOINTS, [1.1, 0.0, 0.0])
    assert problems[-1].startswith("joint_states position of joint 'j1' is 1.1")


# -- limits lowered during a motion ------------------------------------------------------------
def test_a_goal_planned_after_acceleration_scaling_is_lowered_mid_motion_keeps_the_speed_limit():
    """
    Check a goal planned from a state that limits lowered mid-motion must brake back within.

    j1 speeds up towards 5 (v 1, a 4, j 40). At 0.3 s, at 0.95 rad/s and 2 rad/s², the
    acceleration_scaling drops to 0.1 (a 0.4, j 4) and a goal back to -1 comes. Planned by
    ruckig from the switch state at the scaled jerk 4, the brake of the acceleration took so
    long that j1 reached 1.29 rad/s; planned at the jerk the motion was planned with, it stays
    within 1, and the goal ends where it was sent.
    """
    from dataclasses import replace

    runner, statuses = make_runner()
    first = runner.submit_joint_goal(goal_runner.JointGoal(
        np.array([[5.0, 0.0, 0.0]]), joint_names=tuple(JOINTS)))
    assert first.state == 'accepted', first
    for _ in range(60):  # 0.3 s at 200 Hz
        setpoint = runner.step(0.0)
    assert 0.9 < setpoint.velocities[0] < 1.0 and setpoint.accelerations[0] > 1.0
    config = runner.config
    from traj_node.core import Limits

    runner.reconfigure(replace(config, limits=Limits.create(
        JOINTS, min_position=config.limits.min_position,
        max_position=config.limits.max_position, scaling_acceleration=0.1, **LIMITS)))
    second = runner.submit_joint_goal(goal_runner.JointGoal(
        np.array([[-1.0, 0.0, 0.0]]), joint_names=tuple(JOINTS)))
    assert second.state == 'accepted', second
    fastest = 0.0
    for _ in range(6000):
        setpoint = runner.step(0.0)
        fastest = max(fastest, abs(setpoint.velocities[0]))
        if 'succeeded' in states(statuses, second.goal_id):
            break
    assert states(statuses, second.goal_id)[-1] == 'succeeded'
    assert abs(setpoint.positions[0] + 1.0) < 1e-6
    assert fastest <= 1.0 * (1 + 1e-9)


def test_a_tracking_error_within_min_resync_distance_does_not_step_the_stream():
    """
    Check the re-sync deadband at the start of a goal from rest.

    joint_states 0.5 mrad from the commanded state (within min_resync_distance, 1 mrad): the
    goal is planned from the commanded state, and the stream goes on from it. 5 cm off (up to
    max_resync_distance, 0.1): it is planned from the measured position.
    """
    runner, statuses = make_runner()
    period = runner.config.period_s
    vmax = np.array(LIMITS['max_velocity'])
    for offset, starts_at in ((5e-4, 0.0), (0.05, 0.05)):
        before = runner.generator.state.positions.copy()
        measured = before + np.array([offset, 0.0, 0.0])
        runner.update_measured(JOINTS, list(measured))
        status = runner.submit_joint_goal(goal_runner.JointGoal(
            np.array([before + [0.3, 0.0, 0.0]]), joint_names=tuple(JOINTS)))
        assert status.state == 'accepted', status
        plan = runner.last_trajectory
        assert_allclose(plan(plan.start_time), before + [starts_at, 0.0, 0.0], rtol=0,
                        atol=1e-12)
        first = runner.step(0.0).positions
        assert abs(first[0] - (before[0] + starts_at)) <= vmax[0] * period * (1 + 1e-9)
        while runner.moving:
            runner.step(0.0)
