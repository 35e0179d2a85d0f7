"""
Tolerances on the measured state, without rclpy.

The JTC rules for defaults and goal overrides, the messages, and how the runner applies them
(path abort with a jerk-limited stop, settling within the goal tolerance, goal time, cancel).
"""

import re
import time
import types

from conftest import JOINTS, LIMITS
import numpy as np
import pytest
from test_node_concurrency import make_runner, states
from traj_node.core import InvalidInputError
from traj_node.ros import goal_runner
from traj_node.ros.tolerances import Tolerances


def tolerance(name, position=0.0, velocity=0.0, acceleration=0.0):
    return types.SimpleNamespace(name=name, position=position, velocity=velocity,
                                 acceleration=acceleration)


def test_goal_values_replace_keep_or_remove_the_defaults():
    defaults = Tolerances.defaults(JOINTS, trajectory=[0.1, 0.2, 0.3], goal=[0.01, 0.02, 0.03],
                                   stopped_velocity=0.05, goal_time=1.5)
    assert defaults.path[0].tolist() == [0.1, 0.2, 0.3]
    assert defaults.goal.tolist() == [[0.01, 0.02, 0.03], [0.05] * 3, [0.0] * 3]
    goal = defaults.with_goal([tolerance('j2', position=0.5), tolerance('j3', position=-1)],
                              [tolerance('j1', position=0.0, velocity=0.2)], 0.0)
    assert goal.path[0].tolist() == [0.1, 0.5, 0.0]  # replaced, kept, removed
    assert goal.goal[:, 0].tolist() == [0.01, 0.2, 0.0]
    assert goal.goal_time == 1.5  # 0 keeps the default
    assert defaults.with_goal([], [], 0.25).goal_time == 0.25


def test_a_bad_tolerance_names_its_field():
    defaults = Tolerances.defaults(JOINTS)
    with pytest.raises(InvalidInputError, match=r"^path_tolerance\[1\]\.name 'j9' is not a "
                                                r'joint of this node \(known: j1, j2, j3\)$'):
        defaults.with_goal([tolerance('j1', 0.1), tolerance('j9', 0.1)], [], 0.0)
    with pytest.raises(InvalidInputError, match=r'^goal_tolerance\[0\]\.velocity is -0\.5: '
                                                r'must be > 0 \(a tolerance\), 0'):
        defaults.with_goal([], [tolerance('j1', velocity=-0.5)], 0.0)
    for bad in (-0.5, -2.0, float('nan'), float('inf')):
        with pytest.raises(InvalidInputError, match=(
                rf'^goal_time_tolerance is {bad:g} s: must be > 0 \(a limit\), 0 \(the '
                r'default\) or -1 \(no limit\)$')):
            defaults.with_goal([], [], bad)


def test_a_goal_time_tolerance_of_minus_one_removes_the_default_limit():
    defaults = Tolerances.defaults(JOINTS, goal_time=1.5)
    assert defaults.with_goal([], [], -1.0).goal_time == 0.0   # erased: no limit
    assert defaults.with_goal([], [], 0.0).goal_time == 1.5    # the default
    assert defaults.with_goal([], [], 0.25).goal_time == 0.25  # replaced


def test_a_value_within_single_precision_of_minus_one_is_the_erase_value():
    # As a joint_trajectory_controller compares it: |value + 1| < float32 epsilon (1.19e-7).
    defaults = Tolerances.defaults(JOINTS, trajectory=[0.1, 0.2, 0.3], goal_time=1.5)
    for erase in (-1.0 + 1e-7, -1.0 - 1e-7):
        assert defaults.with_goal([], [], erase).goal_time == 0.0
        goal = defaults.with_goal([tolerance('j2', position=erase)], [], 0.0)
        assert goal.path[0].tolist() == [0.1, 0.0, 0.3]
    for illegal in (-1.0 + 2e-7, -1.0 - 2e-7):
        with pytest.raises(InvalidInputError, match=rf'^goal_time_tolerance is {illegal:.9g} s'):
            defaults.with_goal([], [], illegal)
        with pytest.raises(InvalidInputError,
                           match=rf'^path_tolerance\[0\]\.position is {illegal:.9g}: must be'):
            defaults.with_goal([tolerance('j2', position=illegal)], [], 0.0)


def test_the_violation_names_the_joint_the_quantity_and_the_margin():
    tol = Tolerances.defaults(JOINTS, trajectory=[0.05, 0.05, 0.05])
    desired = (np.array([0.1, 0.2, 0.3]), np.zeros(3), None)
    assert tol.path_violation(desired, (np.array([0.12, 0.2, 0.3]), None, None)) is None
    assert tol.path_violation(desired, (np.array([0.1, 0.2, 0.37]), None, None)) == (
        "path_tolerance: joint 'j3' position error 0.07 > 0.05 (desired 0.3, actual 0.37)")
    # Without measured velocities the velocity tolerance is not checked.
    assert tol.goal_violation(desired, (desired[0], None, None)) is None
    assert tol.goal_violation(desired, (desired[0], np.array([0, 0.02, 0]), None)) == (
        "goal_tolerance: joint 'j2' velocity error 0.02 > 0.01 (desired 0, actual 0.02)")
    assert not Tolerances.defaults(JOINTS).checked  # the stopped velocity alone: not asked
    assert tol.checked
    # An acceleration tolerance is not checked (joint_states have no accelerations): it does
    # not ask for joint_states either.
    accelerating = Tolerances.defaults(JOINTS).with_goal(
        [tolerance('j1', acceleration=0.5)], [tolerance('j2', acceleration=0.5)], 0.0)
    assert not accelerating.checked


def checked_goal(target, tolerances):
    return goal_runner.JointGoal(np.array([target], dtype=float), joint_names=tuple(JOINTS),
                                 tolerances=tolerances)


def submit(runner, joint_goal):
    with runner.lock:
        record = goal_runner.Goal(runner._new_id(), 'joint', request=joint_goal,
                                  tolerances=joint_goal.tolerances)
    return runner._submit(record, lambda: runner._start_joint_goal(record, joint_goal))


def measure(runner, positions, velocities=None):
    runner.update_measured(JOINTS, list(positions), velocities=velocities)


def step_until_aborted(runner, statuses, goal_id, measured=None):
    """
    Step until ``goal_id`` is aborted (2000 ticks at most).

    After each tick the robot measures ``measured(setpoint)`` when given. Returns the last
    setpoint and the time the commanded motion ended.
    """
    end_time = None
    for _ in range(2000):
        setpoint = runner.step(0.0)
        if end_time is None and not setpoint.working:
            end_time = setpoint.time
        if measured is not None:
            measure(runner, measured(setpoint))
        if 'aborted' in states(statuses, goal_id):
            break
    return setpoint, end_time


def test_a_path_violation_aborts_the_goal_and_the_motion_stops_jerk_limited():
    runner, statuses = make_runner()
    measure(runner, [0.0, 0.0, 0.0])   # the robot's state, fresh, as the goal is accepted
    tol = Tolerances.defaults(JOINTS, trajectory=[0.05] * 3)
    status = submit(runner, checked_goal([0.8, -0.6, 0.5], tol))
    assert status.state == 'accepted'
    previous = None
    for k in range(400):
        setpoint = runner.step(0.0)
        # The robot follows to within 0.03 rad for 60 ticks, then sticks.
        lag = 0.03 if k < 60 else 0.03 + 0.002 * (k - 60)
        measure(runner, setpoint.positions - lag * np.sign(setpoint.velocities))
        if previous is not None:  # continuous through the abort: steps within the limits
            dt = runner.config.period_s
            assert (np.abs(setpoint.velocities - previous.velocities)
                    <= np.asarray(LIMITS['max_acceleration']) * dt * (1 + 1e-6)).all()
        previous = setpoint
        if not setpoint.working and 'aborted' in states(statuses, status.goal_id):
            break
    assert states(statuses, status.goal_id) == ['accepted', 'executing', 'aborted']
    aborted = statuses[-1]
    assert aborted.reason.startswith("PATH_TOLERANCE_VIOLATED: path_tolerance: joint '")
    assert 'position error 0.05' in aborted.reason
    assert not runner.moving and np.allclose(previous.velocities, 0.0)


def test_a_goal_succeeds_once_the_measured_state_is_within_its_goal_tolerance():
    runner, statuses = make_runner()
    tol = Tolerances.defaults(JOINTS, goal=[0.01] * 3)
    status = submit(runner, checked_goal([0.3, 0.2, -0.1], tol))
    end = None
    for k in range(2000):
        setpoint = runner.step(0.0)
        if end is None and not setpoint.working:
            end = k
        # The robot arrives 50 ticks after the command ends (it lags 0.05 rad until then).
        behind = 0.05 if end is None or k < end + 50 else 0.0
        measure(runner, setpoint.positions - behind, velocities=[0.0] * 3)
        if 'succeeded' in states(statuses, status.goal_id):
            break
    assert states(statuses, status.goal_id) == ['accepted', 'executing', 'settling',
                                                'succeeded']
    # Not before the measurement was within 0.01: the reading of tick end + 50 is checked at
    # the next tick.
    assert k == end + 51


def test_a_robot_that_never_arrives_aborts_after_the_goal_time():
    runner, statuses = make_runner()
    tol = Tolerances.defaults(JOINTS, goal=[0.01] * 3, goal_time=0.25)
    status = submit(runner, checked_goal([0.3, 0.2, -0.1], tol))
    setpoint, end_time = step_until_aborted(
        runner, statuses, status.goal_id,
        measured=lambda setpoint: setpoint.positions - [0.05, 0.0, 0.0])
    assert states(statuses, status.goal_id) == ['accepted', 'executing', 'settling', 'aborted']
    assert setpoint.time == pytest.approx(end_time + 0.25, abs=runner.config.period_s * 1.01)
    assert statuses[-1].reason == (
        "GOAL_TOLERANCE_VIOLATED: goal_tolerance: joint 'j1' position error 0.05 > 0.01 "
        "(desired 0.3, actual 0.25) 0.25 s after the trajectory's end (goal_time_tolerance)")


def test_without_joint_states_an_unchecked_goal_succeeds_and_says_so():
    runner, statuses = make_runner()
    status = submit(runner, checked_goal([0.1, 0.0, 0.0], Tolerances.defaults(JOINTS)))
    for _ in range(2000):
        runner.step(0.0)
        if 'succeeded' in states(statuses, status.goal_id):
            break
    assert statuses[-1].state == 'succeeded'
    assert statuses[-1].reason == ('goal tolerance not checked: no fresh joint_states on '
                                   "'joint_states'")


def test_cancel_stops_the_motion_and_ends_the_goal_canceled():
    runner, statuses = make_runner()
    status = submit(runner, checked_goal([0.8, -0.6, 0.5], Tolerances.defaults(JOINTS)))
    for _ in range(30):
        runner.step(0.0)
    assert runner.cancel(status.goal_id)
    assert states(statuses, status.goal_id) == ['accepted', 'executing', 'canceled']
    assert runner.moving  # braking
    for _ in range(400):
        if not runner.step(0.0).working:
            break
    assert not runner.moving
    assert not runner.cancel(status.goal_id)  # final: nothing to cancel any more


def test_one_slow_plan_does_not_push_the_next_switch_seconds_ahead():
    """
    Check that one slow plan does not push the next switch seconds ahead.

    A first plan that took 1 s (a worker still starting) leaves a planning-time estimate of
    1 s; the next goal during motion still switches within MAX_FIRST_LEAD_S.
    """
    import time

    from traj_node.ros.plan_executor import InlineExecutor

    class SlowOnce(InlineExecutor):
        calls = 0

        def run(self, function, *args, wanted=None):
            SlowOnce.calls += 1
            if SlowOnce.calls == 1:
                time.sleep(1.0)
            return function(*args)

    runner, statuses = make_runner()
    runner.executor = SlowOnce()
    first = runner.submit_joint_goal(goal_runner.JointGoal(
        np.array([[0.9, -0.9, 0.9]]), joint_names=tuple(JOINTS)))
    assert first.state == 'accepted'
    for _ in range(40):
        runner.step(0.0)
    now = runner.generator.time
    second = runner.submit_joint_goal(goal_runner.JointGoal(
        np.array([[-0.2, 0.3, -0.1]]), joint_names=tuple(JOINTS)))
    assert second.state == 'accepted'
    switch = runner.generator.pending_switch_times[0]
    assert now < switch <= now + goal_runner.MAX_FIRST_LEAD_S + 1e-9


def test_joint_states_going_stale_abort_a_goal_with_a_path_tolerance_and_stop_the_motion():
    runner, statuses = make_runner()
    measure(runner, [0.0, 0.0, 0.0])   # the robot's state, fresh, as the goal is accepted
    tol = Tolerances.defaults(JOINTS, trajectory=[0.05] * 3)
    status = submit(runner, checked_goal([0.8, -0.6, 0.5], tol))
    for _ in range(20):
        setpoint = runner.step(0.0)
        measure(runner, setpoint.positions)
    assert states(statuses, status.goal_id) == ['accepted', 'executing']
    # The driver's last reading is now older than the freshness bound (its stamp says so).
    runner.update_measured(JOINTS, list(setpoint.positions), age_s=1.0)
    runner.step(0.0)
    assert states(statuses, status.goal_id) == ['accepted', 'executing', 'aborted']
    assert re.fullmatch(
        r"PATH_TOLERANCE_VIOLATED: no fresh joint_states on 'joint_states' to check the path "
        r'tolerance \(the last one is 1(\.\d+)? s old, at most 0\.5 s\)', statuses[-1].reason)
    for _ in range(400):
        if not runner.step(0.0).working:
            break
    assert not runner.moving
    assert abs(runner.generator.state.positions[0] - 0.8) > 0.3   # stopped on the way


def test_joint_states_age_on_the_runners_clock_a_paused_simulation_aborts_nothing():
    """
    Check that freshness is judged on ``clock_s`` (simulated time under use_sim_time).

    The clock stands still while the simulation is paused: readings taken before it are as
    fresh after it, however much wall time passed, and the path-tolerance goal goes on to
    succeed. Once that clock moves 0.6 s on without a reading, the goal is aborted.
    """
    runner, statuses = make_runner()
    simulated = [100.0]
    runner.use_clock(lambda: simulated[0])
    measure(runner, [0.0, 0.0, 0.0])
    tol = Tolerances.defaults(JOINTS, trajectory=[0.05] * 3)
    status = submit(runner, checked_goal([0.8, -0.6, 0.5], tol))
    for _ in range(20):
        simulated[0] += runner.config.period_s
        measure(runner, runner.step(0.0).positions)
    paused = time.monotonic()
    while time.monotonic() < paused + 0.6:  # 0.6 s of wall time, none of the simulation's
        time.sleep(0.05)
    simulated[0] += runner.config.period_s
    setpoint = runner.step(0.0)
    assert states(statuses, status.goal_id) == ['accepted', 'executing']
    measure(runner, setpoint.positions)
    simulated[0] += 0.6  # the simulation runs on, and no reading comes
    runner.step(0.0)
    assert states(statuses, status.goal_id) == ['accepted', 'executing', 'aborted']
    assert 'the last one is 0.6' in statuses[-1].reason, statuses[-1].reason


@pytest.mark.parametrize('age', [0.1, 1.0])
def test_a_reading_keeps_its_age_when_the_runner_changes_clocks(age):
    """
    Check a reading across a change of clock (a lifecycle node activated on simulated time).

    Taken on the monotonic clock ``age`` s ago, it is as old on the new clock, whose origin
    is elsewhere (a new simulated-time stream starts at 0): fresh stays fresh, stale stale.
    """
    runner, statuses = make_runner()
    runner.update_measured(JOINTS, [0.0, 0.0, 0.0], age_s=age)
    runner.use_clock(lambda: 0.0)
    fresh = runner.commanded_and_measured()[1] is not None
    assert fresh == (age < goal_runner.JOINT_STATES_FRESH_S)


@pytest.mark.parametrize('goal_time', [0.0, 0.25])
def test_a_goal_tolerance_without_fresh_joint_states_aborts_instead_of_waiting_for_ever(
        goal_time):
    runner, statuses = make_runner()
    tol = Tolerances.defaults(JOINTS, goal=[0.01] * 3, goal_time=goal_time)
    status = submit(runner, checked_goal([0.3, 0.2, -0.1], tol))
    setpoint, end_time = step_until_aborted(runner, statuses, status.goal_id)
    assert states(statuses, status.goal_id) == ['accepted', 'executing', 'settling', 'aborted']
    # No time limit: at once when the motion ends; else once the goal time has passed.
    assert setpoint.time == pytest.approx(end_time + goal_time, abs=runner.config.period_s * 1.01)
    within = f' within goal_time_tolerance {goal_time:g} s' if goal_time else ''
    assert statuses[-1].reason == (
        "GOAL_TOLERANCE_VIOLATED: no fresh joint_states on 'joint_states' to check the goal "
        f'tolerance{within} (none plausible received)')
