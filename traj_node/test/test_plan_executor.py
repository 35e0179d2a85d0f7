"""
The planning worker process.

Results and errors come back; a cancel interrupts the plan at once and the same worker plans
the next one; a plan deaf to the interrupt (a long call into C) is killed after the grace,
and the next plan runs in the spare or a fresh worker.
"""

import math
import os
import signal
import socket
import threading
import time

import numpy as np
import pytest
from traj_node.core.errors import InfeasibleError, InvalidInputError, LimitViolationError
from traj_node.ros import plan_executor
from traj_node.ros.plan_executor import InlineExecutor, PlanCancelled, ProcessExecutor


@pytest.fixture(scope='module')
def executor():
    # A grace far beyond any interrupt's latency: a busy machine never turns the interrupts
    # these tests check into kills.
    worker = ProcessExecutor(cancel_grace_s=5.0).start()
    yield worker
    worker.close()


def raise_invalid(message):
    raise InvalidInputError(message)


def raise_limit_violation():
    raise LimitViolationError("velocity of joint 'j1' is 10 at t = 0.05 s: limit 1",
                              quantity='velocity', joint='j1', time=0.05, value=10.0,
                              limit=1.0)


def announce_then_sleep(path, seconds):
    """Write ``path``, then sleep ``seconds``: a long "plan" the test knows is running."""
    with open(path, 'w') as marker:
        marker.write(str(os.getpid()))
    time.sleep(seconds)


def deaf_announce_then_sleep(path, seconds):
    """
    :func:`announce_then_sleep` deaf to the cancel signal: a plan inside one long C call.

    The signal cannot wake this thread's sleep, as a call into C runs on until it returns.
    """
    signal.pthread_sigmask(signal.SIG_BLOCK, [plan_executor.CANCEL_SIGNAL])
    announce_then_sleep(path, seconds)


def test_a_plan_runs_in_another_process_and_returns_its_result(executor):
    assert executor.run(math.hypot, 3.0, 4.0) == 5.0
    assert executor.run(os.getpid) != os.getpid()


def test_the_plans_error_is_raised_in_the_caller_with_its_type_and_message(executor):
    with pytest.raises(InvalidInputError, match='^points\\[2\\] is bad$'):
        executor.run(raise_invalid, 'points[2] is bad')
    assert executor.run(math.hypot, 6.0, 8.0) == 10.0  # the worker goes on


def test_an_error_with_keyword_attributes_comes_back_whole(executor):
    # Exceptions pickle only their args: these attributes are keyword-only.
    with pytest.raises(LimitViolationError, match="^velocity of joint 'j1' is 10") as caught:
        executor.run(raise_limit_violation)
    error = caught.value
    assert (error.quantity, error.joint, error.time, error.value, error.limit) == (
        'velocity', 'j1', 0.05, 10.0, 1.0)


def append_pid(path):
    with open(path, 'a') as pids:
        pids.write(f'{os.getpid()}\n')


def announce_then_sleep_and_clean_up(path, seconds, cleaned):
    """:func:`announce_then_sleep`, writing ``cleaned`` however it ends."""
    try:
        announce_then_sleep(path, seconds)
    finally:
        with open(cleaned, 'w') as marker:
            marker.write('unwound')


def run_in_thread(worker, function, *args):
    """
    Run ``worker.run(function, *args)`` in a thread; return it and its outcome dict.

    The outcome gets ``error`` (PlanCancelled's message) and ``cancelled_at`` (monotonic).
    """
    outcome = {}

    def call():
        try:
            outcome['result'] = worker.run(function, *args)
        except PlanCancelled as error:
            outcome['cancelled_at'] = time.monotonic()
            outcome['error'] = str(error)

    caller = threading.Thread(target=call)
    caller.start()
    return caller, outcome


def wait_for(path, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline:  # the plan is in the worker
        time.sleep(0.001)
    assert path.exists()


def cancel_a_running_plan(worker, tmp_path, deaf=False):
    """
    Start a long plan in a thread, cancel it once it runs in the worker, join the thread.

    ``deaf``: the plan ignores the interrupt, so that the cancel kills its worker.
    """
    marker = tmp_path / 'running'
    plan = deaf_announce_then_sleep if deaf else announce_then_sleep
    caller, outcome = run_in_thread(worker, plan, str(marker), 30.0)
    wait_for(marker)
    worker.cancel()
    caller.join(5.0)
    assert not caller.is_alive()
    assert outcome.get('error') == 'cancelled while planning', outcome


def test_cancel_interrupts_a_running_plan_at_once_and_keeps_its_worker(executor, tmp_path):
    worker_pid = executor.run(os.getpid)
    marker, cleaned = tmp_path / 'running', tmp_path / 'cleaned'
    caller, outcome = run_in_thread(executor, announce_then_sleep_and_clean_up, str(marker),
                                    30.0, str(cleaned))
    wait_for(marker)
    asked = time.monotonic()
    executor.cancel()
    caller.join(5.0)
    assert outcome['error'] == 'cancelled while planning'
    assert outcome['cancelled_at'] - asked < 0.5  # not the plan's 30 s (about 0.3 ms here)
    assert cleaned.read_text() == 'unwound'  # the plan unwound: its finally clauses ran
    assert executor.run(math.hypot, 5.0, 12.0) == 13.0
    assert executor.run(os.getpid) == worker_pid  # the same worker plans on


def sleep_swallowing_exceptions(path, seconds):
    """Sleep as a plan that turns every Exception into a result, as a library wrapper might."""
    try:
        announce_then_sleep(path, seconds)
    except Exception:
        return 'swallowed'
    return 'slept'


def test_the_interrupt_passes_a_plans_except_exception_clauses(executor, tmp_path):
    marker = tmp_path / 'running'
    caller, outcome = run_in_thread(executor, sleep_swallowing_exceptions, str(marker), 30.0)
    wait_for(marker)
    executor.cancel()
    caller.join(5.0)
    assert 'result' not in outcome and outcome['error'] == 'cancelled while planning'


def test_the_cancel_signal_between_jobs_is_ignored(executor):
    pid = executor.run(os.getpid)
    os.kill(pid, plan_executor.CANCEL_SIGNAL)  # as a cancel that lost the race with a result
    os.kill(pid, plan_executor.CANCEL_SIGNAL)
    assert executor.run(math.hypot, 20.0, 21.0) == 29.0
    assert executor.run(os.getpid) == pid


def _slow_to_unpickle(seconds):
    time.sleep(seconds)
    return seconds


class SlowToUnpickle:
    """An argument that takes ``seconds`` to unpickle in the worker (a big job arriving)."""

    def __init__(self, seconds):
        self.seconds = seconds

    def __reduce__(self):
        return _slow_to_unpickle, (self.seconds,)


def write_marker(path, argument):
    """Write ``path``: the job started."""
    with open(path, 'w') as marker:
        marker.write(str(argument))


def test_a_cancel_before_the_job_started_skips_it_and_keeps_the_worker(tmp_path):
    worker = ProcessExecutor(cancel_grace_s=5.0).start()  # a kill would fail the test
    try:
        pid = worker.run(os.getpid)
        started = tmp_path / 'started'
        caller, outcome = run_in_thread(worker, write_marker, str(started),
                                        SlowToUnpickle(0.5))
        time.sleep(0.1)  # the job is on its way: 0.5 s of unpickling in the worker
        asked = time.monotonic()
        worker.cancel()
        caller.join(10.0)
        assert outcome.get('error') == 'cancelled while planning', outcome
        assert outcome['cancelled_at'] - asked < 2.0  # unpickled, then skipped: no kill
        assert not started.exists()
        assert worker.run(os.getpid) == pid
    finally:
        worker.close()


class SlowToPickle:
    """
    A result that writes ``path`` when it is pickled, then takes ``seconds`` to pickle.

    It is pickled as the worker sends its answer: once ``path`` exists the worker has
    answered, and its answer takes far longer to cross than the grace.
    """

    def __init__(self, path, seconds):
        self.path, self.seconds = path, seconds

    def __reduce__(self):
        with open(self.path, 'w') as marker:
            marker.write(str(os.getpid()))
        time.sleep(self.seconds)
        return bytes, (b'answered',)


def return_slow_to_pickle(path, seconds):
    """Return a :class:`SlowToPickle`: the plan is done, its answer slow to send."""
    return SlowToPickle(path, seconds)


def test_a_worker_whose_answer_is_on_its_way_is_not_killed_by_a_late_cancel(tmp_path):
    worker = ProcessExecutor().start()  # the default grace, 2 ms: far less than the send
    try:
        pid = worker.run(os.getpid)
        for trial in range(3):
            marker = tmp_path / f'answered{trial}'
            caller, outcome = run_in_thread(worker, return_slow_to_pickle, str(marker), 0.2)
            wait_for(marker)
            worker.cancel()  # the answer is being sent: it needs 0.2 s more
            caller.join(30.0)
            assert outcome.get('error') == 'cancelled while planning', outcome
            assert worker.run(os.getpid) == pid
    finally:
        worker.close()


def announce_then_hash(path, iterations):
    """Write ``path``, then hash for seconds inside one C call (OpenSSL's PBKDF2)."""
    import hashlib

    with open(path, 'w') as marker:
        marker.write(str(os.getpid()))
    return hashlib.pbkdf2_hmac('sha256', b'plan', b'salt', iterations)


def cancel_a_plan_that_ignores_it(tmp_path, plan, *args, grace, wait_limit, monkeypatch):
    """
    Cancel ``plan`` (which does not see the interrupt) in a worker of ``grace``.

    Returns the time from the cancel to the caller's PlanCancelled, once the next plan has
    run in a fresh worker and the old one is gone.
    """
    monkeypatch.setattr(plan_executor, 'MAX_CANCEL_WAIT_S', wait_limit)
    worker = ProcessExecutor(cancel_grace_s=grace).start()
    try:
        worker_pid = worker.run(os.getpid)
        marker = tmp_path / 'running'
        caller, outcome = run_in_thread(worker, plan, str(marker), *args)
        wait_for(marker)
        asked = time.monotonic()
        worker.cancel()
        caller.join(10.0)
        assert outcome['error'] == 'cancelled while planning'
        assert worker.run(math.hypot, 5.0, 12.0) == 13.0
        assert worker.run(os.getpid) != worker_pid  # a fresh worker
        with pytest.raises(OSError):  # the old one was killed
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                os.kill(worker_pid, 0)
                time.sleep(0.01)
        return outcome['cancelled_at'] - asked
    finally:
        worker.close()


def test_a_plan_inside_a_long_c_call_is_killed_once_it_has_run_for_the_grace(
        tmp_path, monkeypatch):
    # Seconds of hashing in one call (0.35 s per 2e6 iterations here); the wait limit far
    # beyond: the kill comes from the worker's own CPU time (on a busy machine, later in
    # wall time), before the call ends (the worker would answer then) and before the limit.
    took = cancel_a_plan_that_ignores_it(tmp_path, announce_then_hash, 40_000_000,
                                         grace=0.05, wait_limit=10.0, monkeypatch=monkeypatch)
    assert 0.05 <= took < 10.0


def test_a_worker_asleep_without_answering_is_killed_at_the_grace(tmp_path, monkeypatch):
    # A sleep with the signal blocked: asleep, no interrupt; the wait limit far beyond.
    took = cancel_a_plan_that_ignores_it(tmp_path, deaf_announce_then_sleep, 30.0,
                                         grace=0.05, wait_limit=10.0, monkeypatch=monkeypatch)
    assert 0.05 <= took < 1.0


def test_a_worker_waiting_for_a_cpu_is_left_to_unwind_until_the_wait_limit(
        tmp_path, monkeypatch):
    """
    Check that a worker that waits for a CPU is not killed at the grace.

    Its main thread is read as runnable and never running (a niceness-10 worker beside
    busy processes): it is killed only at the wait limit.
    """
    frozen = {}

    def starved(pid):
        frozen.setdefault(pid, 1_000_000)
        return frozen[pid], True

    monkeypatch.setattr(plan_executor, '_main_thread', starved)
    took = cancel_a_plan_that_ignores_it(tmp_path, deaf_announce_then_sleep, 30.0,
                                         grace=0.05, wait_limit=0.3, monkeypatch=monkeypatch)
    assert 0.3 <= took < 0.8


@pytest.mark.parametrize('grace', [0.0, -1.0, float('nan'), float('inf'), 3600.5])
def test_a_cancel_grace_that_is_not_positive_or_is_huge_is_refused(grace):
    with pytest.raises(ValueError, match=f'^cancel_grace_s is {grace}: must be > 0 and at '
                                         'most 3600 s$'):
        ProcessExecutor(cancel_grace_s=grace)


def test_cancel_answers_the_caller_without_waiting_for_the_killed_worker_to_exit(
        tmp_path, monkeypatch):
    """
    Check that a cancel releases the waiting caller before the killed worker has gone.

    The kernel tears a killed worker down before its end of the connection closes: a few
    milliseconds for a worker holding a big plan. Here the plan is deaf to the interrupt and
    the kill does nothing at all (the worker sleeps on): the caller still gets PlanCancelled
    once the grace is over, since the kill shuts its end of the connection down first.
    """
    import multiprocessing.process

    worker = ProcessExecutor().start()
    marker = tmp_path / 'running'
    caller, outcome = run_in_thread(worker, deaf_announce_then_sleep, str(marker), 30.0)
    try:
        wait_for(marker)
        pid = int(marker.read_text())
        with monkeypatch.context() as patch:
            patch.setattr(multiprocessing.process.BaseProcess, 'kill', lambda process: None)
            asked = time.monotonic()
            worker.cancel()
            caller.join(5.0)
        assert outcome.get('error') == 'cancelled while planning'
        assert outcome['cancelled_at'] - asked < 1.0  # not the plan's 30 s
        os.kill(pid, 0)  # the old worker still runs: the caller did not wait for its end
        assert worker.run(os.getpid) not in (pid, os.getpid())  # the next plan: a new worker
    finally:
        caller.join(1.0)
        worker.close()
        try:
            os.kill(pid, 9)
        except (OSError, NameError):
            pass


def test_cancel_when_idle_keeps_the_worker(executor):
    pid = executor.run(os.getpid)
    executor.cancel()
    assert executor.run(os.getpid) == pid


@pytest.mark.parametrize('inline', [False, True])
def test_a_job_no_longer_wanted_when_it_would_start_is_not_run(executor, tmp_path, inline):
    worker = InlineExecutor() if inline else executor
    marker = tmp_path / 'ran'
    asked = []

    def wanted():
        asked.append(1)
        return False

    with pytest.raises(PlanCancelled, match='^cancelled before it was planned$'):
        worker.run(announce_then_sleep, str(marker), 0.0, wanted=wanted)
    assert asked == [1] and not marker.exists()
    assert worker.run(math.hypot, 3.0, 4.0, wanted=lambda: True) == 5.0
    if not inline:
        assert worker.run(os.getpid) == worker.run(os.getpid)  # the same worker still plans


def test_a_worker_that_dies_is_an_infeasible_plan_and_the_next_plan_runs(executor):
    with pytest.raises(InfeasibleError, match=r'planning worker ended unexpectedly \('
                                              r'(EOFError|BrokenPipeError|ConnectionResetError)'
                                              r', exit code 3\)'):
        executor.run(os._exit, 3)
    assert executor.run(math.hypot, 8.0, 15.0) == 17.0


def test_a_closed_executor_refuses_plans():
    worker = ProcessExecutor()
    worker.close()
    with pytest.raises(PlanCancelled, match='the planning worker is closed'):
        worker.run(math.hypot, 1.0, 1.0)


def test_the_inline_executor_runs_in_the_calling_thread():
    inline = InlineExecutor()
    assert inline.run(threading.get_ident) == threading.get_ident()
    inline.cancel()
    inline.close()


def announce_then_sleep_pid(path, seconds):
    """:func:`announce_then_sleep`, then return this worker's pid."""
    announce_then_sleep(path, seconds)
    return os.getpid()


def test_with_a_spare_an_interrupted_plan_leaves_the_spare_alone(tmp_path):
    worker = ProcessExecutor(spare=True, cancel_grace_s=5.0).start()
    try:
        worker_pid, spare_pid = worker.run(os.getpid), worker.spare_pid
        assert spare_pid is not None
        cancel_a_running_plan(worker, tmp_path)
        assert worker.run(os.getpid) == worker_pid
        assert worker.spare_pid == spare_pid  # neither used nor replaced
    finally:
        worker.close()


def test_with_a_spare_the_plan_after_a_kill_runs_in_the_worker_forked_ahead(tmp_path):
    worker = ProcessExecutor(spare=True).start()
    try:
        spare_pid = worker.spare_pid  # forked by start(), idle
        assert spare_pid is not None
        cancel_a_running_plan(worker, tmp_path, deaf=True)  # kills the worker
        # No fork on the way to the next plan, nor during it: the spare is replaced once
        # the plan is back, so that the fork and its warm-up never compete with a plan.
        second = tmp_path / 'second'
        result = {}
        caller = threading.Thread(target=lambda: result.update(
            pid=worker.run(announce_then_sleep_pid, str(second), 0.5)))
        caller.start()
        spares_seen = set()
        while caller.is_alive():
            spares_seen.add(worker.spare_pid)
            time.sleep(0.005)
        caller.join()
        assert result['pid'] == spare_pid
        # No other spare until the plan is back (the spare itself is listed until taken).
        assert spares_seen <= {None, spare_pid}
        deadline = time.monotonic() + 5.0
        while worker.spare_pid is None and time.monotonic() < deadline:  # refilled behind
            time.sleep(0.01)
        assert worker.spare_pid not in (None, spare_pid)
    finally:
        worker.close()


def test_a_new_worker_imports_the_method_modules_before_its_first_plan(tmp_path, monkeypatch):
    """
    Check that a new worker imports the method modules before its first plan.

    A method registered in the node's process (a plugin, a test's module) is imported by
    the worker when it is forked, not by the first goal that the worker plans: the import
    cost (pytest, matplotlib, a plugin's own dependencies) never delays a goal.
    """
    (tmp_path / 'import_marker.py').write_text(
        'import os\nfrom pathlib import Path\n\n'
        "with open(Path(__file__).with_suffix('.pids'), 'a') as pids:\n"
        "    pids.write(f'{os.getpid()}\\n')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(plan_executor, '_method_modules', lambda: ('import_marker',))
    pids = tmp_path / 'import_marker.pids'
    worker = ProcessExecutor(spare=True).start()
    try:
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and (
                not pids.exists() or len(pids.read_text().split()) < 2):
            time.sleep(0.01)
        imported = pids.read_text().split() if pids.exists() else []
        # the worker and the spare, each once, and no plan has run yet
        assert len(imported) == 2 and str(os.getpid()) not in imported, imported
        assert str(worker.run(os.getpid)) in imported
        assert len(pids.read_text().split()) == 2  # the plan did not import it again
    finally:
        worker.close()


def test_the_node_config_and_a_state_unpickle_in_the_worker_without_rclpy():
    """
    Check that the node config and a state unpickle in the worker without rclpy.

    What every plan sends (a NodeConfig, a State) loads in a fresh interpreter that has
    imported only the fork server's preload list, and leaves rclpy unloaded there: the
    ROS client library (a second of imports) never stands between a goal and its plan.
    """
    import pickle
    import subprocess
    import sys

    from traj_node.core import State

    config = node_config(joint_names=['j1', 'j2'], initial_positions=[0.0, 0.5],
                         max_velocity=[1.0, 2.0], max_acceleration=[4.0, 4.0],
                         max_jerk=[40.0, 40.0])
    payload = pickle.dumps((config, State([0.0, 0.5], [0.0, 0.0], [0.0, 0.0])))
    script = (
        'import importlib, pickle, sys\n'
        'from traj_node.ros.plan_executor import PRELOAD\n'
        'for name in PRELOAD: importlib.import_module(name)\n'
        'config, state = pickle.loads(sys.stdin.buffer.read())\n'
        'print(config.joint_names, config.limits.max_velocity.tolist(),\n'
        '      list(map(float, state.positions)),\n'
        "      sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy'))\n")
    done = subprocess.run([sys.executable, '-c', script], input=payload, capture_output=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr.decode()
    assert done.stdout.decode().split() == "['j1', 'j2'] [1.0, 2.0] [0.0, 0.5] []".split()


def test_warm_up_runs_once_in_each_new_worker_before_its_first_job(tmp_path):
    """
    Check that warm-up runs once in each new worker before its first job.

    The message worker's warm-up (rclpy's serialization, a type support library) runs when
    a worker is forked: at start, and again in the fresh worker after a cancel killed one.
    """
    import functools

    pids = tmp_path / 'warm.pids'
    worker = ProcessExecutor(warm_up=functools.partial(append_pid, str(pids))).start()
    try:
        deadline = time.monotonic() + 10.0
        while not pids.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        first = pids.read_text().split() if pids.exists() else []
        assert len(first) == 1, first  # before any job
        assert str(worker.run(os.getpid)) == first[0]
        cancel_a_running_plan(worker, tmp_path, deaf=True)  # kills the worker
        fresh = worker.run(os.getpid)
        assert pids.read_text().split() == [first[0], str(fresh)]
    finally:
        worker.close()


def big_plan_parts(rows, seed):
    """Return a large writable array, a large read-only one, a small one and large bytes."""
    rng = np.random.default_rng(seed)
    frozen = rng.normal(size=(rows, 6))
    frozen.flags.writeable = False
    return {'coefficients': rng.normal(size=(rows, 6, 4)), 'frozen': frozen,
            'breaks': np.arange(5.0), 'message': rng.bytes(3 * rows)}


def test_large_arrays_and_bytes_come_back_exact_and_as_they_were_sent(executor):
    expected = big_plan_parts(200_000, 7)  # 38 MB of coefficients
    got = executor.run(big_plan_parts, 200_000, 7)
    for name in ('coefficients', 'frozen', 'breaks'):
        np.testing.assert_array_equal(got[name], expected[name])
        assert got[name].dtype == expected[name].dtype
    assert got['coefficients'].flags.writeable and not got['frozen'].flags.writeable
    assert type(got['message']) is bytes and got['message'] == expected['message']


def serialized_message(size, seed):
    """Return ``size`` random bytes: a job's serialized message."""
    return np.random.default_rng(seed).bytes(size)


@pytest.mark.parametrize('size', [10, plan_executor.OUT_OF_BAND_BYTES, 30_000_000])
def test_a_serialized_message_comes_back_as_the_bytes_a_publisher_takes(executor, size):
    got = executor.run(serialized_message, size, 3)
    assert type(got) is bytes
    assert got == serialized_message(size, 3)


def test_a_large_buffer_is_received_into_its_own_memory_and_a_small_one_stays_in_band():
    left, right = socket.socketpair()
    big, small = np.arange(plan_executor.OUT_OF_BAND_BYTES // 8 * 3, dtype=float), np.ones(3)
    try:
        sent = threading.Thread(target=plan_executor.send_value, args=(left, (big, small)))
        sent.start()
        got_big, got_small = plan_executor.recv_value(right)
        sent.join()
    finally:
        left.close()
        right.close()
    np.testing.assert_array_equal(got_big, big)
    np.testing.assert_array_equal(got_small, small)
    # The big array is a view of the uint8 buffer the socket was read into (no copy out of a
    # pickle); the small one was unpickled from the stream (its own memory).
    assert got_big.base is not None and got_big.base.dtype == np.uint8
    assert got_big.base.nbytes == big.nbytes
    assert got_small.base is None or got_small.base.dtype != np.uint8


def _wire_bytes(value):
    """Return the bytes send_value writes for ``value``."""
    left, right = socket.socketpair()
    try:
        sender = threading.Thread(target=lambda: (plan_executor.send_value(left, value),
                                                  left.shutdown(socket.SHUT_WR)))
        sender.start()
        chunks = iter(lambda: right.recv(1 << 20), b'')
        data = b''.join(chunks)
        sender.join()
        return data
    finally:
        left.close()
        right.close()


@pytest.mark.parametrize('cut', ['header', 'pickle', 'buffer'])
def test_a_peer_that_closes_mid_message_is_the_end_of_the_stream(cut):
    big = np.arange(plan_executor.OUT_OF_BAND_BYTES, dtype=float)
    wire = _wire_bytes(big)
    assert len(wire) > big.nbytes
    keep = {'header': 7, 'pickle': 40, 'buffer': len(wire) - 1}[cut]
    left, right = socket.socketpair()
    try:
        sender = threading.Thread(target=lambda: (left.sendall(wire[:keep]), left.close()))
        sender.start()
        with pytest.raises(EOFError):
            plan_executor.recv_value(right)
        sender.join()
    finally:
        right.close()
    left, right = socket.socketpair()
    try:  # the whole message is the value
        sender = threading.Thread(target=left.sendall, args=(wire,))
        sender.start()
        np.testing.assert_array_equal(plan_executor.recv_value(right), big)
        sender.join()
    finally:
        left.close()
        right.close()


def node_config(**overrides):
    """Return a NodeConfig from the node's parameter defaults: three joints, or ``overrides``."""
    from rclpy.parameter import Parameter
    from traj_node.ros.parameters import make_config, PARAMETERS

    values = {name: None if isinstance(default, Parameter.Type) else default
              for name, (default, *_rest) in PARAMETERS.items()}
    values.update(joint_names=['j1', 'j2', 'j3'], initial_positions=[0.0, 0.5, -0.5],
                  max_velocity=[1.0], max_acceleration=[4.0], max_jerk=[40.0])
    values.update(overrides)
    return make_config(values)


def loaded_for_planning():
    """Return whether ruckig is imported here and how many stoppers are built."""
    import sys

    from traj_node.ros import plan_jobs

    return 'ruckig' in sys.modules, len(plan_jobs._stoppers)


@pytest.mark.parametrize('positions', [
    {}, {'min_position': [-0.0004, -1.0, -3.0], 'max_position': [0.0004, 1.0, 3.0]}])
def test_warm_up_plans_a_small_goal_within_the_position_limits(positions):
    from traj_node.ros import plan_jobs

    config = node_config(**positions)
    plan_jobs.warm_up(config)  # raises for a plan it cannot make (a limit, a bad config)
    # The stopper its plan needed is the one the next plan finds, not built again.
    assert plan_jobs._stopper(config) is plan_jobs._stopper(node_config(**positions))


def test_warm_up_never_plans_around_obstacles(monkeypatch):
    from traj_node.ros import collision_jobs, plan_jobs

    def search(*args, **kwargs):
        raise AssertionError('the warm-up searched a path around obstacles')

    import dataclasses

    monkeypatch.setattr(collision_jobs, 'plan_joint_around', search)
    # (make_config wants a scene file with avoid_collisions: the flag alone is enough here)
    config = dataclasses.replace(node_config(), avoid_collisions=True)
    plan_jobs.warm_up(config)
    with pytest.raises(AssertionError, match='searched a path'):  # what a goal would do
        plan_jobs.plan_joint(config.method, plan_jobs.State(np.zeros(3), np.zeros(3),
                                                            np.zeros(3)),
                             np.full((1, 3), 0.1), None, None, None, config)


def ompl_loaded():
    """Return whether OMPL is imported here."""
    import sys

    return 'ompl' in sys.modules


def test_a_worker_warmed_up_to_avoid_obstacles_has_ompl_loaded_and_a_plain_one_not():
    import dataclasses
    import functools

    from traj_node.ros import plan_jobs

    pytest.importorskip('ompl')
    config = node_config()
    plain = ProcessExecutor(warm_up=functools.partial(plan_jobs.warm_up, config)).start()
    avoiding = ProcessExecutor(warm_up=functools.partial(
        plan_jobs.warm_up, dataclasses.replace(config, avoid_collisions=True))).start()
    try:
        assert not plain.run(ompl_loaded)  # the fork server does not import it
        assert avoiding.run(ompl_loaded)
    finally:
        plain.close()
        avoiding.close()


def test_warm_up_without_ompl_still_warms_up_the_joint_planning(monkeypatch):
    import dataclasses

    from traj_node.collision import cspace
    from traj_node.ros import plan_jobs

    def missing():
        raise InvalidInputError("method 'collision_free' needs OMPL (pip install ompl)")

    monkeypatch.setattr(cspace, 'require_ompl', missing)
    monkeypatch.setattr(plan_jobs, '_stoppers', {})
    config = dataclasses.replace(node_config(), avoid_collisions=True)
    plan_jobs.warm_up(config)  # does not raise
    assert len(plan_jobs._stoppers) == 1  # its plan ran: the stopper is built


def test_a_worker_warmed_up_with_the_node_config_has_ruckig_and_its_stopper_ready():
    import functools

    from traj_node.ros import plan_jobs

    plain = ProcessExecutor().start()
    warm = ProcessExecutor(warm_up=functools.partial(plan_jobs.warm_up, node_config())).start()
    try:
        # The fork server imports ruckig for every worker; the warm-up also built the
        # stopper of the node's joints and limits before the first plan.
        assert plain.run(loaded_for_planning) == (True, 0)
        assert warm.run(loaded_for_planning) == (True, 1)
    finally:
        plain.close()
        warm.close()


def announce_then_plan(path, config, points):
    """Write ``path``, then plan a ruckig goal through ``points`` from rest at 0."""
    from traj_node.core import State
    from traj_node.ros import plan_jobs

    with open(path, 'w') as marker:
        marker.write(str(os.getpid()))
    zeros = np.zeros(len(config.joint_names))
    return plan_jobs.plan_joint('ruckig', State(zeros, zeros, zeros), points, None, None,
                                None, config)


def test_a_worker_whose_real_plan_was_interrupted_plans_the_next_goals_exactly(tmp_path):
    """
    Check that an interrupt leaves nothing half-done in the worker.

    An interrupted 1500-point ruckig plan (via optimiser, ruckig's cached problems, the
    stopper) leaves the worker planning the same goals to the same numbers as before it.
    """
    import functools

    from traj_node.ros import plan_jobs

    config = node_config()
    rng = np.random.default_rng(11)
    walk = np.cumsum(rng.uniform(-0.05, 0.05, (1500, 3)), axis=0)
    # One-point goals: a goal through vias is optimised within a wall-clock budget, so its
    # plan depends on how busy the machine is.
    small = [rng.uniform(-0.5, 0.5, (1, 3)) for _ in range(3)]
    worker = ProcessExecutor(warm_up=functools.partial(plan_jobs.warm_up, config),
                             cancel_grace_s=5.0).start()  # a kill would fail the test
    try:
        pid = worker.run(os.getpid)
        before = [worker.run(announce_then_plan, str(tmp_path / 'm'), config, points)
                  for points in small]
        marker = tmp_path / 'running'
        caller, outcome = run_in_thread(worker, announce_then_plan, str(marker), config, walk)
        wait_for(marker)
        time.sleep(0.1)  # well into the plan (0.4 s here)
        worker.cancel()
        caller.join(10.0)
        assert outcome.get('error') == 'cancelled while planning', outcome
        after = [worker.run(announce_then_plan, str(tmp_path / 'm'), config, points)
                 for points in small]
        assert worker.run(os.getpid) == pid
        for first, again in zip(before, after):
            assert np.array_equal(first.breaks, again.breaks)
            assert np.array_equal(first.coefficients, again.coefficients)
    finally:
        worker.close()


def announce_then_plan_request(path, request):
    """Write ``path``, then plan ``request`` with the core."""
    from traj_node.core import plan

    with open(path, 'w') as marker:
        marker.write(str(os.getpid()))
    return plan(request)


def test_a_collision_free_search_is_interrupted_inside_ompl_and_its_worker_plans_on(
        tmp_path):
    """
    Check that an OMPL search, which calls back into Python, ends at the interrupt.

    The goal is enclosed: the search would run for its whole 5 s budget. The worker then
    plans a free goal to the same numbers as before the interrupt.
    """
    pytest.importorskip('fcl')
    pytest.importorskip('ompl')
    from conftest import JOINTS_2R, LIMITS_2R, URDF_2R
    from traj_node.collision import load_scene, RobotGeometry
    from traj_node.core import PlanRequest

    robot = RobotGeometry.from_urdf(URDF_2R, 'base_link', JOINTS_2R)
    posts = [{'name': f'post_{side}', 'type': 'sphere', 'radius': 0.08,
              'position': [0.3 * np.cos(1.0 + side * 0.5), 0.3 * np.sin(1.0 + side * 0.5), 0]}
             for side in (-1, 1)]

    def request(goal, obstacles, budget):
        scene = load_scene({'padding': 0.01, 'obstacles': obstacles}, robot)
        return PlanRequest.create('collision_free', JOINTS_2R, [
            {'positions': [-1.2, 0.6]}, {'positions': goal}], LIMITS_2R,
            {'scene': scene, 'time_budget': budget, 'seed': 3})

    free, enclosed = request([0.5, 0.5], [], 5.0), request([1.0, 0.3], posts, 5.0)
    worker = ProcessExecutor(cancel_grace_s=5.0).start()  # a kill would fail the test
    try:
        pid = worker.run(os.getpid)
        before = worker.run(announce_then_plan_request, str(tmp_path / 'm'), free)
        marker = tmp_path / 'running'
        caller, outcome = run_in_thread(worker, announce_then_plan_request, str(marker),
                                        enclosed)
        wait_for(marker)
        time.sleep(0.2)  # into the search
        asked = time.monotonic()
        worker.cancel()
        caller.join(10.0)
        assert outcome.get('error') == 'cancelled while planning', outcome
        assert outcome['cancelled_at'] - asked < 1.0  # not the budget's 5 s
        after = worker.run(announce_then_plan_request, str(tmp_path / 'm'), free)
        assert worker.run(os.getpid) == pid
        assert np.array_equal(before.breaks, after.breaks)
        assert np.array_equal(before.coefficients, after.coefficients)
    finally:
        worker.close()


def test_workers_forked_after_set_warm_up_call_the_new_warm_up(tmp_path):
    import functools

    first, second = tmp_path / 'first.pids', tmp_path / 'second.pids'
    worker = ProcessExecutor(warm_up=functools.partial(append_pid, str(first))).start()
    try:
        old_pid = worker.run(os.getpid)
        worker.set_warm_up(functools.partial(append_pid, str(second)))
        cancel_a_running_plan(worker, tmp_path, deaf=True)
        new_pid = worker.run(os.getpid)  # a fresh worker, forked after the change
        assert first.read_text().split() == [str(old_pid)]
        assert second.read_text().split() == [str(new_pid)]
    finally:
        worker.close()


@pytest.mark.parametrize('cancelled', [False, True])
def test_a_cancel_never_waits_for_the_fork_of_a_new_worker(monkeypatch, cancelled):
    executor = ProcessExecutor(spare=False).start()
    forking, release = threading.Event(), threading.Event()
    try:
        with pytest.raises(InfeasibleError, match='planning worker ended unexpectedly'):
            executor.run(os._exit, 3)   # the next plan needs a new worker
        fork = executor._fork

        forks = []

        def held_fork():   # a fork server slow to answer (a loaded machine)
            forks.append(1)
            forking.set()
            release.wait(30.0)
            return fork()

        monkeypatch.setattr(executor, '_fork', held_fork)
        wanted = threading.Event()
        wanted.set()
        result = []

        def plan():
            try:
                result.append(executor.run(math.hypot, 8.0, 15.0, wanted=wanted.is_set))
            except PlanCancelled as error:
                result.append(error)

        planner = threading.Thread(target=plan, daemon=True)
        planner.start()
        assert forking.wait(30.0)
        if cancelled:
            wanted.clear()   # the goal was stopped: its job is no longer wanted
        canceller = threading.Thread(target=executor.cancel, daemon=True)
        canceller.start()
        canceller.join(30.0)
        assert not canceller.is_alive() and not release.is_set()   # done during the fork
        release.set()
        planner.join(30.0)
        if cancelled:
            assert isinstance(result[0], PlanCancelled)
        else:
            assert result == [17.0]
        # The worker forked then plans the next job (cancelled or not): no second fork.
        assert executor.run(math.hypot, 3.0, 4.0) == 5.0
        assert len(forks) == 1
    finally:
        release.set()
        executor.close()
