"""
How goals end when cancels, pauses and switches meet: the runner alone, no rclpy.

A client's cancel reaches only its own goal: the plan the executor runs is cancelled only when
it is that goal's, a goal that a newer one replaces ends without stopping the newer one, and a
resume being planned is cancelled as a paused goal. At a switch, a goal that ended before it
succeeds (or settles), and a goal still settling is preempted: it cannot settle while the next
motion plays. A pause in a goal's final stop still checks its goal tolerance. Every goal gets
exactly one first and one final status.

Plans run in a :class:`ParkedExecutor`, which holds every job until the test releases it and
honours :meth:`cancel` as the planning worker does (the caller gets PlanCancelled), so each
interleaving is forced by the order of events, never by timing.
"""

import math
import threading

from conftest import JOINTS, LIMITS
import numpy as np
import pytest
from test_node_concurrency import make_runner, ProbedLock, serve_once_after, states
from traj_node.ros import goal_runner, plan_jobs
from traj_node.ros.goal_state import FINAL_STATUS_NAMES
from traj_node.ros.plan_executor import PlanCancelled
from traj_node.ros.tolerances import Tolerances

# Only a safety net so that a broken test cannot hang the run; no assertion depends on it.
TIMEOUT_S = 10.0


class ParkedExecutor:
    """
    Runs each plan in the caller's thread once released, or raises PlanCancelled.

    ``running`` is set while a job waits; :meth:`release` lets the waiting job plan;
    :meth:`cancel` (the runner's call) makes it raise PlanCancelled, and is counted.
    """

    def __init__(self):
        self.running = threading.Event()
        self._released = threading.Event()
        self._cancelled = threading.Event()
        self.cancels = 0
        self.jobs = 0

    def run(self, function, *args, wanted=None):
        if wanted is not None and not wanted():
            raise PlanCancelled('cancelled before it was planned')
        self.jobs += 1
        self.running.set()
        try:
            while not self._released.wait(0.001):
                if self._cancelled.is_set():
                    self._cancelled.clear()
                    raise PlanCancelled('cancelled while planning')
            self._released.clear()
            return function(*args)
        finally:
            self.running.clear()

    def release(self):
        self._released.set()

    def cancel(self):
        self.cancels += 1
        if self.running.is_set():
            self._cancelled.set()

    def close(self):
        pass


def wait_for(condition):
    """Wait until ``condition()`` holds (a deadline only as a safety net)."""
    event = threading.Event()
    for _ in range(int(TIMEOUT_S / 0.001)):
        if condition():
            return True
        event.wait(0.001)
    raise AssertionError('condition not reached')


def in_thread(function, *args):
    result = []
    thread = threading.Thread(target=lambda: result.append(function(*args)), daemon=True)
    thread.start()
    return thread, result


def joint_goal(*positions, times=None, velocities=None, tolerances=None, stamp=None):
    return goal_runner.JointGoal(
        np.array([positions], dtype=float),
        None if velocities is None else np.array([velocities], dtype=float),
        joint_names=tuple(JOINTS), times=None if times is None else np.array(times),
        tolerances=tolerances, start_stamp=stamp)


def parked_runner():
    runner, statuses = make_runner()
    executor = runner.executor = ParkedExecutor()
    return runner, statuses, executor


def step_for(runner, seconds, measured=None):
    for _ in range(int(round(seconds / runner.config.period_s))):
        if measured is not None:
            runner.update_measured(JOINTS, measured)
        runner.step(0.0)


def assert_one_first_and_one_final(statuses, goal_ids):
    for goal_id in goal_ids:
        seen = states(statuses, goal_id)
        finals = [state for state in seen if state in FINAL_STATUS_NAMES]
        assert len(finals) == 1 and seen[-1] == finals[0], (goal_id, seen)
        assert seen[0] in ('accepted', 'rejected', 'superseded', 'stopped', 'canceled'), seen


def paused_goal(runner, statuses, executor):
    """Return the id of a goal started, then paused and braked to rest."""
    worker, _ = in_thread(runner.submit_joint_goal, joint_goal(1.0, 0.5, 0.2))
    wait_for(executor.running.is_set)
    executor.release()
    worker.join(TIMEOUT_S)
    goal_id = statuses[-1].goal_id
    step_for(runner, 0.3)
    assert runner.pause()[0]
    step_for(runner, 1.5)
    assert not runner.moving and states(statuses, goal_id)[-1] == 'paused'
    return goal_id


# -- a cancel reaches its own goal only ---------------------------------------------------------
def test_canceling_a_resume_waiting_behind_another_plan_leaves_that_plan_alone():
    runner, statuses, executor = parked_runner()
    paused = paused_goal(runner, statuses, executor)
    # A new goal is being planned (its job parked in the executor); the resume waits for it.
    planner, _ = in_thread(runner.submit_joint_goal, joint_goal(0.3, 0.3, 0.3), 'new')
    wait_for(executor.running.is_set)
    resumer, resumed = in_thread(runner.resume)
    wait_for(lambda: runner.paused_goal.state is goal_runner.GoalState.RESUMING)
    assert runner.cancel(paused)
    assert states(statuses, paused)[-1] == 'canceled'
    assert statuses[-1].reason == 'canceled by its client while its resume was planned'
    assert executor.cancels == 0              # the job running is the new goal's
    assert runner.paused is None              # nothing is left to resume
    executor.release()
    planner.join(TIMEOUT_S)
    resumer.join(TIMEOUT_S)
    assert resumed == [(False, f'cannot resume goal {paused}: canceled by its client while '
                               'its resume was planned')]
    assert executor.jobs == 2                 # the resume never planned
    step_for(runner, 3.0)
    assert states(statuses, 'new') == ['accepted', 'executing', 'succeeded']
    assert_one_first_and_one_final(statuses, [paused, 'new'])


def test_canceling_a_goal_waiting_behind_a_resume_leaves_the_resume_planning():
    runner, statuses, executor = parked_runner()
    paused = paused_goal(runner, statuses, executor)
    resumer, resumed = in_thread(runner.resume)
    wait_for(executor.running.is_set)          # the resume's plan is parked
    planner, _ = in_thread(runner.submit_joint_goal, joint_goal(0.3, 0.3, 0.3), 'new')
    wait_for(lambda: 'new' in [g.goal_id for g in runner._plans])
    assert runner.cancel('new')
    assert executor.cancels == 0
    executor.release()
    resumer.join(TIMEOUT_S)
    planner.join(TIMEOUT_S)
    assert resumed[0][0], resumed
    assert [(s.state, s.reason) for s in statuses if s.goal_id == 'new'] == [
        ('canceled', 'canceled by its client before it started')]
    step_for(runner, 4.0)
    assert states(statuses, paused) == ['accepted', 'executing', 'paused', 'resumed',
                                        'executing', 'succeeded']
    assert_one_first_and_one_final(statuses, [paused, 'new'])


def test_canceling_the_goal_being_planned_cancels_its_plan():
    runner, statuses, executor = parked_runner()
    planner, result = in_thread(runner.submit_joint_goal, joint_goal(0.3, 0.3, 0.3), 'new')
    wait_for(executor.running.is_set)
    assert runner.cancel('new')
    planner.join(TIMEOUT_S)
    assert executor.cancels == 1
    assert states(statuses, 'new') == ['canceled']
    assert not runner.cancel('new')           # final: no longer live
    assert not runner.moving


def test_a_cancel_just_before_the_plan_starts_keeps_the_plan_from_starting(monkeypatch):
    # Served right after the section that hands the goal to the executor, before its job
    # counts as running: the executor finds the goal canceled and never plans it.
    runner, statuses = make_runner()
    lock = runner.lock = ProbedLock()
    planned = []
    real = plan_jobs.plan
    monkeypatch.setattr(plan_jobs, 'plan', lambda *args, **kw: planned.append(1) or real(
        *args, **kw))
    served = serve_once_after(lock, lambda: runner._building is not None,
                              lambda: runner.cancel('new'))
    status = runner.submit_joint_goal(joint_goal(0.3, 0.3, 0.3), 'new')
    assert served == [True]
    assert planned == []
    assert status.state == 'canceled' and states(statuses, 'new') == ['canceled']
    assert not runner.moving


def running_and_scheduled(runner):
    """
    Return the ids ``(old, new)`` of a running goal and a newer one scheduled to replace it.

    The newer goal starts at a stamp 0.3 s ahead: the old one plays until then.
    """
    old = runner.submit_joint_goal(joint_goal(0.8, 0.0, 0.0)).goal_id
    step_for(runner, 0.2)
    stamp = runner.generator.time + 0.3 + runner.clock_offset
    new = runner.submit_joint_goal(joint_goal(-0.5, 0.0, 0.0, stamp=stamp)).goal_id
    return old, new


def test_canceling_a_goal_that_a_newer_goal_replaces_leaves_the_newer_one_running():
    runner, statuses = make_runner()
    old, new = running_and_scheduled(runner)
    assert states(statuses, new) == ['accepted'] and runner.scheduled
    assert runner.cancel(old)
    assert statuses[-1].state == 'canceled' and statuses[-1].reason == (
        f'canceled by its client; goal {new} takes over at its switch time')
    step_for(runner, 4.0)
    assert states(statuses, old) == ['accepted', 'executing', 'canceled']
    assert states(statuses, new) == ['accepted', 'executing', 'succeeded']
    np.testing.assert_allclose(runner.generator.state.positions, [-0.5, 0.0, 0.0], atol=1e-8)


def test_canceling_the_newest_goal_of_the_motion_stops_it():
    runner, statuses = make_runner()
    old, new = running_and_scheduled(runner)
    assert runner.cancel(new)
    assert states(statuses, new) == ['accepted', 'canceled']
    assert states(statuses, old)[-1] == 'stopped'
    step_for(runner, 2.0)
    assert not runner.moving
    assert abs(runner.generator.state.positions[0] - (-0.5)) > 0.3   # it never went there


# -- endings at a switch -----------------------------------------------------------------------
@pytest.mark.parametrize('late_periods', [1, 5])
def test_a_goal_that_ends_before_the_next_goals_switch_in_the_same_tick_succeeds(late_periods):
    runner, statuses = make_runner()
    period = runner.config.period_s
    first = runner.submit_joint_goal(joint_goal(0.5, 0.2, 0.1)).goal_id
    runner.step(0.0)
    end = runner.active.end_time
    # The next goal's switch lies after the first goal's end, before the tick that reaches it
    # (mid-period, or two periods on for a tick five periods late).
    tick = math.ceil(end / period - 1e-9) * period
    switch = (end + tick) / 2 if late_periods == 1 else end + 2 * period
    second = runner.submit_joint_goal(joint_goal(
        0.0, 0.0, 0.0, stamp=switch + runner.clock_offset)).goal_id
    assert abs(runner.scheduled[0].start_time - switch) < 1e-9
    while runner.generator.time < end - 3 * period:
        runner.step(0.0)
    runner.step(0.0, late_periods)
    step_for(runner, 3.0)
    assert states(statuses, first) == ['accepted', 'executing', 'succeeded']
    assert states(statuses, second) == ['accepted', 'executing', 'succeeded']


def test_a_goal_still_settling_when_the_next_goal_starts_is_preempted():
    runner, statuses = make_runner()
    tolerances = Tolerances.defaults(JOINTS, goal=[0.001] * 3, stopped_velocity=0.0)
    lagging = [0.29, 0.0, 0.0]          # 0.01 short of the first goal: not within 0.001
    first = runner.submit_joint_goal(joint_goal(0.3, 0.0, 0.0, tolerances=tolerances))
    record = runner.active
    while runner.generator.time < record.end_time - 0.006:
        runner.update_measured(JOINTS, lagging)
        runner.step(0.0)
    second = runner.submit_joint_goal(joint_goal(-0.5, 0.0, 0.0)).goal_id
    for _ in range(400):
        # The robot still lags the first goal, then follows the second goal's setpoints
        # exactly once they are past 0: the first goal must not settle on them.
        commanded = runner.generator.state.positions
        runner.update_measured(JOINTS, list(commanded) if commanded[0] < 0 else lagging)
        runner.step(0.0)
    assert states(statuses, first.goal_id) == ['accepted', 'executing', 'settling',
                                               'preempted']
    assert states(statuses, second) == ['accepted', 'executing', 'succeeded']


def test_a_pause_in_the_final_stop_still_checks_the_goal_tolerance():
    runner, statuses = make_runner()
    tolerances = Tolerances.defaults(JOINTS, goal=[0.01] * 3, goal_time=0.2)
    # A final velocity: the motion passes its waypoint, then stops beyond it.
    status = runner.submit_joint_goal(
        joint_goal(0.4, 0.0, 0.0, velocities=[0.5, 0.0, 0.0], tolerances=tolerances))
    record = runner.active
    paused = None
    for _ in range(800):
        runner.update_measured(JOINTS, [0.0, 0.0, 0.0])   # the robot never moved
        setpoint = runner.step(0.0)
        if paused is None and record.waypoint_times[-1] < setpoint.time and runner.moving:
            paused = runner.pause()
    assert paused == (True, f'goal {status.goal_id} had passed all its waypoints: stopping')
    seen = [(s.state, s.reason) for s in statuses if s.goal_id == status.goal_id]
    assert [state for state, _ in seen] == ['accepted', 'executing', 'settling', 'aborted']
    assert seen[-1][1].startswith('GOAL_TOLERANCE_VIOLATED: ')


def test_a_goal_taken_for_planning_just_before_close_leaves_the_runner_idle():
    # The planning thread took the goal, then the node shut down before it planned it.
    runner, statuses = make_runner()
    record = goal_runner.Goal('late', 'joint', request=joint_goal(0.3, 0.3, 0.3))
    with runner.lock:
        runner._take_for_planning(record)
    runner.close()
    runner._submit(record, lambda: runner._start_joint_goal(record, record.request))
    step_for(runner, 0.1)
    assert runner.idle
    assert_one_first_and_one_final(statuses, ['late'])


def test_goals_enqueued_while_refused_are_rejected_with_the_reason():
    runner, statuses = make_runner()
    runner.start()
    try:
        runner.refuse_goals('the node is not active: goals are taken in the active state only')
        refused = runner.enqueue_joint_goal(joint_goal(0.3, 0.3, 0.3))
        assert [(s.state, s.reason) for s in statuses if s.goal_id == refused] == [
            ('rejected', 'the node is not active: goals are taken in the active state only')]
        runner.refuse_goals(None)
        taken = runner.enqueue_joint_goal(joint_goal(0.3, 0.3, 0.3))
        wait_for(lambda: states(statuses, taken))
        assert states(statuses, taken) == ['accepted']
    finally:
        runner.close()


class LateCancelExecutor(ParkedExecutor):
    """A ParkedExecutor whose worker answers a cancel only when the test delivers it."""

    def cancel(self):
        self.cancels += 1   # asked; the worker's answer comes later (deliver_cancel)

    def deliver_cancel(self):
        self._cancelled.set()


def test_a_resume_while_a_cancelled_resume_is_still_unwinding_is_refused_and_pause_still_works():
    runner, statuses = make_runner()
    executor = runner.executor = LateCancelExecutor()
    goal_id = paused_goal(runner, statuses, executor)
    first, first_result = in_thread(runner.resume)
    wait_for(executor.running.is_set)
    assert runner.pause() == (True, f'goal {goal_id} stays paused: its resume was being planned')
    # The first resume's plan has not come back yet: a second resume is refused.
    refused, refused_result = in_thread(runner.resume)
    refused.join(TIMEOUT_S)
    assert refused_result == [(False, f'cannot resume goal {goal_id}: its previous resume is '
                                      'still being cancelled; resume again in a moment')]
    executor.deliver_cancel()
    first.join(TIMEOUT_S)
    assert first_result[0][0] is False
    # Now it resumes, and a pause during that resume's plan reaches it.
    second, second_result = in_thread(runner.resume)
    wait_for(executor.running.is_set)
    assert runner.pause() == (True, f'goal {goal_id} stays paused: its resume was being planned')
    executor.deliver_cancel()
    second.join(TIMEOUT_S)
    third, third_result = in_thread(runner.resume)
    wait_for(executor.running.is_set)
    executor.release()
    third.join(TIMEOUT_S)
    assert third_result[0][0] is True, third_result
    step_for(runner, 3.0)
    assert not runner.moving
    np.testing.assert_allclose(runner.generator.state.positions, [1.0, 0.5, 0.2], atol=1e-8)
    assert states(statuses, goal_id) == ['accepted', 'executing', 'paused', 'resumed',
                                         'executing', 'succeeded']


def test_a_path_violation_of_a_goal_a_newer_goal_replaces_aborts_it_alone():
    runner, statuses = make_runner()
    runner.update_measured(JOINTS, [0.0, 0.0, 0.0])
    path = Tolerances.defaults(JOINTS, trajectory=[0.05] * 3)
    old = runner.submit_joint_goal(joint_goal(0.8, -0.6, 0.5, tolerances=path)).goal_id
    for _ in range(40):
        setpoint = runner.step(0.0)
        runner.update_measured(JOINTS, list(setpoint.positions))
    stuck = list(setpoint.positions)
    stamp = runner.generator.time + 1.0 + runner.clock_offset
    new = runner.submit_joint_goal(joint_goal(0.0, 0.0, 0.0, stamp=stamp,
                                              tolerances=Tolerances.defaults(JOINTS))).goal_id
    assert states(statuses, new) == ['accepted']
    step_for(runner, 0.5, measured=stuck)   # the robot sticks while the old goal still plays
    assert states(statuses, old) == ['accepted', 'executing', 'aborted']
    assert statuses[-1].reason.startswith('PATH_TOLERANCE_VIOLATED: ')
    assert statuses[-1].reason.endswith(f'; goal {new} takes over at its switch time')
    assert states(statuses, new) == ['accepted']
    # The newer goal plays from the commanded state to its target, continuous.
    period = runner.config.period_s
    v_step = np.array(LIMITS['max_velocity']) * period + 1e-12
    a_step = np.array(LIMITS['max_acceleration']) * period + 1e-12
    previous = runner.step(0.0)
    for _ in range(int(4.0 / period)):
        setpoint = runner.step(0.0)
        runner.update_measured(JOINTS, list(setpoint.positions))
        assert (np.abs(setpoint.positions - previous.positions) <= v_step).all()
        assert (np.abs(setpoint.velocities - previous.velocities) <= a_step).all()
        previous = setpoint
    assert states(statuses, new) == ['accepted', 'executing', 'settling', 'succeeded']
    np.testing.assert_allclose(runner.generator.state.positions, [0.0, 0.0, 0.0], atol=1e-8)
    assert_one_first_and_one_final(statuses, [old, new])


def test_a_goal_overtaken_while_its_message_is_converted_is_superseded_and_never_planned():
    runner, statuses = make_runner()
    planned = []
    runner.start()
    try:
        converting, converted = threading.Event(), threading.Event()

        def slow_conversion():   # a large message, converted on the planning thread
            converting.set()
            converted.wait(TIMEOUT_S)
            return joint_goal(0.5, 0.5, 0.5)

        first = runner.enqueue_joint_goal(slow_conversion, listener=planned.append)
        wait_for(converting.is_set)
        second = runner.enqueue_joint_goal(joint_goal(-0.5, -0.5, -0.5))
        converted.set()
        wait_for(lambda: states(statuses, second))
        assert [(s.state, s.reason) for s in statuses if s.goal_id == first] == [
            ('superseded', f'goal {second} arrived before it was planned')]
        assert [s.state for s in planned] == ['superseded']
        assert states(statuses, second) == ['accepted']
        step_for(runner, 3.0)
        assert states(statuses, second) == ['accepted', 'executing', 'succeeded']
        np.testing.assert_allclose(runner.generator.state.positions, [-0.5, -0.5, -0.5],
                                   atol=1e-8)
        assert_one_first_and_one_final(statuses, [first, second])
    finally:
        runner.close()
