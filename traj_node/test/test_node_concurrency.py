"""
A stop or pause is served while a goal is being planned, and cancels that goal.

Planning is made to block on a :class:`threading.Event` (the core ``plan`` the runner calls is
wrapped), so "served while planning" is proven by the order of events, with no timing
threshold: the stop returns while the planner is still parked on the Event.

First the pure :class:`~traj_node.ros.goal_runner.GoalRunner` (no rclpy context: the test
drives ``step`` itself), then the node spun by its own MultiThreadedExecutor.
"""

import contextlib
import threading
import time

from conftest import joint_goal, JOINTS, LIMITS, spun_in_thread
import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.ros import goal_runner, plan_jobs

# Only a safety net so that a broken test cannot hang the run; no assertion depends on it.
BLOCK_TIMEOUT_S = 10.0


class BlockedPlanner:
    """
    Wraps the core ``plan`` the runner calls.

    Each call announces itself (``entered``) and waits for ``release`` before planning.
    ``calls`` counts the plans that went through.
    """

    def __init__(self, monkeypatch):
        self.real = plan_jobs.plan
        self.entered = threading.Event()
        self.release = threading.Event()
        self.calls = 0
        monkeypatch.setattr(plan_jobs, 'plan', self)

    def __call__(self, request, stretch=False):
        self.entered.set()
        self.release.wait(BLOCK_TIMEOUT_S)
        self.calls += 1
        return self.real(request, stretch=stretch)

    @contextlib.contextmanager
    def parked(self, *workers):
        """
        Keep the plans parked for the block, then release them and join ``workers``.

        The release comes even when the block fails, so that no plan stays parked.
        """
        try:
            yield
        finally:
            self.release.set()
        for worker in workers:
            worker.join(BLOCK_TIMEOUT_S)


class ProbedLock:
    """
    A drop-in for the runner's ``threading.Lock`` (it only uses ``with``).

    It knows its owner, records the threads that had to wait for it (``waited_by``: their
    names), and runs ``after_release()`` (when set) in the releasing thread just after each
    release, to force an interleaving exactly at a lock section's end.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self.owner = None
        self.waited_by = set()
        self.after_release = None

    def __enter__(self):
        if not self._lock.acquire(blocking=False):
            self.waited_by.add(threading.current_thread().name)
            self._lock.acquire()
        self.owner = threading.get_ident()
        return self

    def __exit__(self, *exc):
        self.owner = None
        self._lock.release()
        hook = self.after_release
        if hook is not None:
            hook()

    def held_here(self):
        return self.owner == threading.get_ident()


def serve_once_after(lock, ready, service):
    """
    Arm ``lock`` to call ``service()`` once, in another thread (joined).

    The call comes just after the first section the current thread leaves with ``ready()``
    true. Return the list that gets its result.
    """
    caller, results = threading.get_ident(), []

    def after_release():
        if threading.get_ident() == caller and lock.after_release is not None and ready():
            lock.after_release = None
            worker, result = in_thread(service)
            worker.join(BLOCK_TIMEOUT_S)
            results.extend(result)

    lock.after_release = after_release
    return results


# -- the runner alone -------------------------------------------------------------------------
def make_runner():
    from rclpy.parameter import Parameter
    from traj_node.ros.parameters import make_config, PARAMETERS

    values = {name: None if isinstance(default, Parameter.Type) else default
              for name, (default, *_rest) in PARAMETERS.items()}
    values.update(joint_names=JOINTS, control_rate=200.0, initial_positions=[0.0, 0.0, 0.0],
                  **LIMITS)
    statuses = []
    runner = goal_runner.GoalRunner(make_config(values), statuses.append)
    return runner, statuses


def states(statuses, goal_id):
    return [s.state for s in statuses if s.goal_id == goal_id]


def goal(*positions):
    return goal_runner.JointGoal(np.array([positions], dtype=float), joint_names=tuple(JOINTS))


def in_thread(function, *args):
    """Run ``function(*args)`` in a worker thread; returns (thread, result list)."""
    result = []
    thread = threading.Thread(target=lambda: result.append(function(*args)), daemon=True)
    thread.start()
    return thread, result


def start_running_goal(runner, statuses):
    """Start a first goal, accepted and stepped until it executes (the motion is under way)."""
    first = runner.submit_joint_goal(goal(0.8, -0.6, 0.5))
    assert first.state == 'accepted', first
    for _ in range(20):
        runner.step(0.0)
    assert states(statuses, first.goal_id) == ['accepted', 'executing']
    return first.goal_id


def step_to_rest(runner, steps=400):
    """Step until the generator is done; then 50 more: every one holds the rest position."""
    for _ in range(steps):
        if not runner.generator.working:
            break
        runner.step(0.0)
    assert not runner.generator.working
    held = [runner.step(0.0) for _ in range(50)]
    for setpoint in held:
        assert_allclose(setpoint.positions, held[0].positions, atol=0, rtol=0)
        assert_allclose(setpoint.velocities, 0.0, atol=1e-12)
    assert not runner.generator.working
    return held[0].positions


@pytest.mark.parametrize('service', ['stop', 'pause'])
def test_a_stop_or_pause_during_planning_cancels_the_goal_at_rest(monkeypatch, service):
    runner, statuses = make_runner()
    planner = BlockedPlanner(monkeypatch)
    worker, result = in_thread(runner.submit_joint_goal, goal(0.5, 0.5, 0.5))
    assert planner.entered.wait(BLOCK_TIMEOUT_S)
    with planner.parked(worker):
        success, message = getattr(runner, service)()
        # Returned while the planner is still parked on the Event: it did not wait for it.
        assert worker.is_alive() and not planner.release.is_set()
    assert not worker.is_alive()
    cancelled = result[0]
    assert success and message == f'goal {cancelled.goal_id} was being planned: cancelled'
    assert planner.calls == 1  # planned once: the cancelled goal is not re-planned
    assert cancelled.state == 'stopped'
    assert cancelled.reason == (f'{service} requested while it was being planned: not started')
    assert [(s.goal_id, s.state, s.reason) for s in statuses] == [
        (cancelled.goal_id, 'stopped', cancelled.reason)]  # its only status, emitted once
    assert not runner.generator.working and runner.active is None and runner.queued is None
    assert_allclose(step_to_rest(runner), [0.0, 0.0, 0.0], atol=0)
    assert len(statuses) == 1


@pytest.mark.parametrize('service', ['stop', 'pause'])
def test_a_stop_or_pause_during_a_retarget_plan_halts_both_goals(monkeypatch, service):
    runner, statuses = make_runner()
    first = start_running_goal(runner, statuses)
    planner = BlockedPlanner(monkeypatch)
    worker, result = in_thread(runner.submit_joint_goal, goal(-0.5, 0.4, -0.3))
    assert planner.entered.wait(BLOCK_TIMEOUT_S)
    with planner.parked(worker):
        success, message = getattr(runner, service)()
        assert worker.is_alive() and not planner.release.is_set()
        # The running goal is halted at once too, before the plan comes back.
        assert states(statuses, first) == ['accepted', 'executing',
                                           'stopped' if service == 'stop' else 'paused']
    second = result[0].goal_id
    verb = 'stopping' if service == 'stop' else 'pausing'
    assert success and message == (f'{verb} goal {first}; goal {second} was being planned: '
                                   'cancelled')
    assert states(statuses, second) == ['stopped']
    assert f'{service} requested while it was being planned' in statuses[-1].reason
    rest = step_to_rest(runner)  # the jerk-limited stop comes to rest short of both targets
    assert (np.abs(rest) < 0.5).all() and np.abs(rest).max() > 0.01
    assert states(statuses, second) == ['stopped']
    assert states(statuses, first)[-1] == ('stopped' if service == 'stop' else 'paused')
    if service == 'pause':  # the paused goal is the one remembered, and resumes to its target
        assert runner.paused.goal_id == first
        monkeypatch.setattr(plan_jobs, 'plan', planner.real)
        assert runner.resume()[0]
        step_to_rest(runner, steps=1000)
        assert states(statuses, first)[-3:] == ['resumed', 'executing', 'succeeded']
        assert_allclose(runner.generator.state.positions, [0.8, -0.6, 0.5], atol=1e-9)


@pytest.mark.parametrize('service', ['stop', 'pause'])
def test_a_stop_or_pause_during_a_resume_plan_drops_the_resume(monkeypatch, service):
    runner, statuses = make_runner()
    paused = start_running_goal(runner, statuses)
    assert runner.pause()[0]
    step_to_rest(runner)
    planner = BlockedPlanner(monkeypatch)
    worker, result = in_thread(runner.resume)
    assert planner.entered.wait(BLOCK_TIMEOUT_S)
    with planner.parked(worker):
        assert runner.resume() == (False, f'goal {paused} is already being resumed')
        success, message = getattr(runner, service)()
        assert worker.is_alive() and not planner.release.is_set()
    assert success
    assert result[0] == (False, f'cannot resume goal {paused}: {service} requested while its '
                                'resume was being planned')
    step_to_rest(runner)
    if service == 'stop':   # reported stopped once, nothing left to resume
        assert message == f'stopping goal {paused}'
        assert states(statuses, paused) == ['accepted', 'executing', 'paused', 'stopped']
        assert runner.paused is None and runner.resume() == (False, 'not paused')
    else:                   # still paused (not reported again), and resumable
        assert message == f'goal {paused} stays paused: its resume was being planned'
        assert states(statuses, paused) == ['accepted', 'executing', 'paused']
        assert runner.paused.goal_id == paused
        ok, text = runner.resume()
        assert ok, text
        assert states(statuses, paused)[-1] == 'resumed'


@pytest.mark.parametrize('service', ['stop', 'pause'])
def test_a_resume_waiting_behind_a_goals_plan_is_cancelled_too(monkeypatch, service):
    # A goal is being planned while a goal is paused; a resume, requested meanwhile, waits for
    # that plan. The stop or pause cancels both: neither motion starts after it.
    runner, statuses = make_runner()
    paused = start_running_goal(runner, statuses)
    assert runner.pause()[0]
    held = step_to_rest(runner)
    planner = BlockedPlanner(monkeypatch)
    goal_worker, goal_result = in_thread(runner.submit_joint_goal, goal(0.1, 0.2, 0.3))
    assert planner.entered.wait(BLOCK_TIMEOUT_S)
    resume_worker, resume_result = in_thread(runner.resume)
    deadline = time.monotonic() + BLOCK_TIMEOUT_S
    while len(runner._plans) < 2:  # the resume is in the planner's hands, waiting its turn
        assert resume_worker.is_alive() and time.monotonic() < deadline
        time.sleep(0.001)
    with planner.parked(goal_worker, resume_worker):
        success, message = getattr(runner, service)()
        assert goal_worker.is_alive() and not planner.release.is_set()
    planned = goal_result[0].goal_id
    assert success and planner.calls == 1  # the resume was never planned
    assert states(statuses, planned) == ['stopped']
    assert resume_result[0] == (False, f'cannot resume goal {paused}: {service} requested '
                                       'while its resume was being planned')
    assert_allclose(step_to_rest(runner), held, atol=0)  # neither motion started
    if service == 'stop':
        assert message == f'stopping goal {paused}; goal {planned} was being planned: cancelled'
        assert states(statuses, paused) == ['accepted', 'executing', 'paused', 'stopped']
        assert runner.paused is None
    else:
        assert message == (f'goal {planned} was being planned: cancelled; goal {paused} stays '
                           'paused: its resume was being planned')
        assert states(statuses, paused) == ['accepted', 'executing', 'paused']
        assert runner.paused.goal_id == paused


def test_a_failing_plan_of_a_cancelled_goal_is_not_also_rejected(monkeypatch):
    runner, statuses = make_runner()
    planner = BlockedPlanner(monkeypatch)

    def failing(request, stretch=False):
        planner(request, stretch)
        raise goal_runner.InfeasibleError('no plan')

    monkeypatch.setattr(plan_jobs, 'plan', failing)
    worker, result = in_thread(runner.submit_joint_goal, goal(0.5, 0.5, 0.5))
    assert planner.entered.wait(BLOCK_TIMEOUT_S)
    with planner.parked(worker):
        assert runner.stop()[0]
    assert result[0].state == 'stopped'
    assert [s.state for s in statuses] == ['stopped']


def test_a_plan_back_after_its_switch_time_is_planned_again_a_lead_of_twice_its_time_ahead(
        monkeypatch):
    """
    Check that a late plan is planned again, a lead of twice its time ahead.

    Each plan of the second goal takes 0.3 s of wall time while the stream plays 0.3 s
    of the running motion (the planner steps the runner, as the streaming thread would). The
    first attempt looks at most 0.25 s ahead and comes back too late; the second looks
    ahead twice what the first took, so it is spliced in: two plans, not five rejected.
    """
    runner, statuses = make_runner()
    start_running_goal(runner, statuses)
    real = plan_jobs.plan
    calls = []

    def slow_plan(request, stretch=False):
        began = time.perf_counter()
        trajectory = real(request, stretch=stretch)
        for _ in range(round(0.3 / runner.config.period_s)):
            runner.step(0.0)  # the stream goes on meanwhile
        time.sleep(max(0.0, 0.3 - (time.perf_counter() - began)))
        calls.append(runner.generator.time)
        return trajectory

    monkeypatch.setattr(plan_jobs, 'plan', slow_plan)
    second = runner.submit_joint_goal(goal(-0.5, 0.4, -0.3))
    assert second.state == 'accepted', second
    assert len(calls) == 2
    monkeypatch.setattr(plan_jobs, 'plan', real)
    step_to_rest(runner, steps=2000)
    assert states(statuses, second.goal_id)[-1] == 'succeeded'


@pytest.mark.parametrize('service', ['stop', 'pause'])
def test_a_stop_or_pause_right_after_a_goal_started_meets_it_running(service):
    # Served just after the section that started the goal and emitted "accepted", before
    # submit_joint_goal returns: the goal runs, it is no longer a plan to cancel.
    runner, statuses = make_runner()
    lock = runner.lock = ProbedLock()
    served = serve_once_after(lock, lambda: bool(statuses), getattr(runner, service))
    accepted = runner.submit_joint_goal(goal(0.5, 0.5, 0.5))
    assert accepted.state == 'accepted'
    goal_id = accepted.goal_id
    assert lock.after_release is None and not runner._plans
    if service == 'stop':
        assert served == [(True, f'stopping goal {goal_id}')]
        assert [(s.goal_id, s.state, s.reason) for s in statuses] == [
            (goal_id, 'accepted', ''), (goal_id, 'stopped', 'stop requested')]
        assert runner.paused is None and runner.active is None
        return
    assert served == [(True, f'pausing goal {goal_id}')]
    assert [(s.goal_id, s.state, s.reason) for s in statuses] == [
        (goal_id, 'accepted', ''), (goal_id, 'paused', '1 waypoint(s) remain')]
    step_to_rest(runner)
    assert runner.resume() == (True, f'resumed goal {goal_id} ({statuses[-1].duration:.3f} s)')
    step_to_rest(runner, steps=1000)
    assert states(statuses, goal_id) == ['accepted', 'paused', 'resumed', 'executing',
                                         'succeeded']
    assert_allclose(runner.generator.state.positions, [0.5, 0.5, 0.5], atol=1e-9)


def test_a_stop_right_after_a_plan_failed_leaves_the_goal_rejected_only(monkeypatch):
    # Served just after the first section the failed plan's thread leaves: the goal has
    # failed already, so the stop finds nothing to cancel and the goal is only "rejected".
    runner, statuses = make_runner()
    lock = runner.lock = ProbedLock()
    failed = []

    def failing(request, stretch=False):
        failed.append(request)
        raise goal_runner.InfeasibleError('no plan')

    monkeypatch.setattr(plan_jobs, 'plan', failing)
    served = serve_once_after(lock, lambda: bool(failed), runner.stop)
    rejected = runner.submit_joint_goal(goal(0.5, 0.5, 0.5))
    assert (rejected.state, rejected.reason) == ('rejected', 'no plan')
    assert served == [(True, 'at rest: nothing was running')]
    assert [(s.goal_id, s.state, s.reason) for s in statuses] == [
        (rejected.goal_id, 'rejected', 'no plan')]
    assert not runner._plans


@pytest.mark.parametrize('service', ['stop', 'pause'])
def test_stop_and_pause_emit_their_statuses_under_the_lock(monkeypatch, service):
    # The running goal's status and the cancelled plan's, in today's order, each published
    # while the service still holds the lock: nothing reported later can overtake them.
    runner, statuses = make_runner()
    lock = runner.lock = ProbedLock()
    first = start_running_goal(runner, statuses)
    emitted = []

    def emit(status):
        emitted.append((status.goal_id, status.state, lock.held_here()))
        statuses.append(status)

    runner.emit = emit
    planner = BlockedPlanner(monkeypatch)
    worker, result = in_thread(runner.submit_joint_goal, goal(-0.5, 0.4, -0.3))
    assert planner.entered.wait(BLOCK_TIMEOUT_S)
    with planner.parked(worker):
        assert getattr(runner, service)()[0]
    second = result[0].goal_id
    assert emitted == [(first, 'stopped' if service == 'stop' else 'paused', True),
                       (second, 'stopped', True)]


def test_a_resume_requested_while_the_pause_publishes_is_reported_after_it():
    # Another thread asks to resume while the pause publishes "paused" (a descheduled thread,
    # a slow publish): the resume waits for the lock, so "resumed" cannot come first.
    runner, statuses = make_runner()
    lock = runner.lock = ProbedLock()
    first = start_running_goal(runner, statuses)
    published, resumer = [], []

    def emit(status):
        if status.state == 'paused':
            worker, result = in_thread(runner.resume)
            resumer.extend([worker, result])
            deadline = time.monotonic() + BLOCK_TIMEOUT_S
            # Until the resume is done, or blocked behind the pause (no timing threshold).
            while worker.is_alive() and worker.name not in lock.waited_by:
                assert time.monotonic() < deadline
                time.sleep(0.001)
        published.append((status.goal_id, status.state))

    runner.emit = emit
    pauser, paused = in_thread(runner.pause)
    pauser.join(BLOCK_TIMEOUT_S)
    worker, resumed = resumer
    worker.join(BLOCK_TIMEOUT_S)
    assert paused == [(True, f'pausing goal {first}')]
    assert resumed[0][0] and resumed[0][1].startswith(f'resumed goal {first} (')
    assert published == [(first, 'paused'), (first, 'resumed')]


# -- the node, spun by its own MultiThreadedExecutor -------------------------------------------
@pytest.fixture
def threaded(ros):
    """
    Yield ``ros`` with the node under test spun in a background thread.

    The node is moved to :func:`make_executor` in a background thread (the test clients stay on
    the harness executor, spun by the test thread).
    """
    # Plans in the node's process: the tests park the core planner with a monkeypatch.
    node = ros.start_node(setpoint_type='joint_trajectory', planning_process=False)
    with spun_in_thread(node, ros.context, join_timeout=BLOCK_TIMEOUT_S):
        yield ros


def held_still(ros, count=20):
    points = [m.points[0] for m in ros.setpoints[-count:]]
    return len(points) == count and all(
        p.positions == points[-1].positions and max(map(abs, p.velocities)) < 1e-12
        for p in points)


@pytest.mark.parametrize('service', ['stop', 'pause'])
def test_node_serves_stop_and_pause_while_a_goal_is_being_planned(threaded, monkeypatch,
                                                                  service):
    from std_srvs.srv import SetBool, Trigger

    ros = threaded
    first = ros.next_status(ros.send(joint_goal(JOINTS, [[0.8, -0.6, 0.5]])))
    ros.wait_state(first['goal_id'], 'executing')
    srv_type, name, request = ((Trigger, 'traj_node/stop', Trigger.Request()) if service == 'stop'
                               else (SetBool, 'traj_node/pause', SetBool.Request(data=True)))
    client = ros.client.create_client(srv_type, name)
    ros.spin_until(client.service_is_ready, what=f'service {name}')

    planner = BlockedPlanner(monkeypatch)
    ros.send(joint_goal(JOINTS, [[-0.5, 0.4, -0.3]]))
    ros.spin_until(planner.entered.is_set, what="the second goal's plan to begin")
    with planner.parked():
        future = client.call_async(request)
        ros.spin_until(future.done, what=f'the {name} response while planning is blocked')
        assert not planner.release.is_set()  # answered while the plan was still parked
        response = future.result()
    assert response.success, response.message
    second = str(int(first['goal_id']) + 1)
    verb = 'stopping' if service == 'stop' else 'pausing'
    assert response.message == (f"{verb} goal {first['goal_id']}; goal {second} was being "
                                'planned: cancelled')
    ros.spin_until(lambda: not threaded.node.runner._plans,
                   what='the blocked plan to come back')
    ros.spin_until(lambda: held_still(ros), timeout=3, what='the stream at rest')
    ros.spin_for(0.1)
    assert held_still(ros)
    assert ros.states(second) == ['stopped']
    cancelled = [s for s in ros.statuses if s['goal_id'] == second][0]
    assert cancelled['reason'] == f'{service} requested while it was being planned: not started'
    assert ros.states(first['goal_id']) == ['accepted', 'executing',
                                            'stopped' if service == 'stop' else 'paused']
    rest = np.array(ros.setpoints[-1].points[0].positions)
    assert (np.abs(rest) < 0.5).all()  # short of both goals' targets
    assert len(ros.trajectories) == 1  # the cancelled goal's plan was never published
