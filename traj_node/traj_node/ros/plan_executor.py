"""
Where plans run: in the calling thread or in a worker process.

Plans run in the calling thread (:class:`InlineExecutor`) or in a worker process
(:class:`ProcessExecutor`), so that planning never holds the interpreter lock the streaming
thread needs.

A plan in the node's own process competes with the streaming thread for the GIL: ruckig,
toppra and numpy calls hold it for as long as they run, so a long plan stalls the setpoint
stream however it is threaded. A worker process has its own interpreter; the node's thread
that waits for the result blocks in ``recv`` with the GIL released, and only the result
(a Trajectory: breaks and coefficients) crosses back, pickled.

Jobs and results cross a socket pair as pickles (protocol 5) whose large buffers (arrays,
and a serialized message) travel out of band (:func:`send_value`, :func:`recv_value`): the
receiver reads each one straight into the memory it ends in, with the GIL released, instead
of unpickling a copy of it under the GIL. A long Cartesian plan is tens of megabytes: through
a multiprocessing ``Connection`` it cost the node about 40 ms of GIL to receive (and as much
again to hand on to the message worker), twenty periods of a 500 Hz stream.

A cancel (a stop or a pause: :meth:`ProcessExecutor.cancel`) marks the job cancelled in
memory the worker shares, then sends it :data:`CANCEL_SIGNAL`. A job marked before it started
is not started; a running one gets an exception at its next Python bytecode, which unwinds
it. The worker answers the job as cancelled and waits for the next one: the worker that
planned before plans the next goal, warm (its caches filled, its memory its own). A fresh
process needs about twice as long for its first job, and killing one that holds a big plan
costs the kernel milliseconds of one of the CPUs. An OMPL search is interrupted in the state
checks it calls back into Python for; a plan inside one long call into C (toppra's solver, a
big numpy operation) or an import sees the interrupt only when that returns. A worker that
has run for ``cancel_grace_s`` (the node's control period) since the cancel without
answering is killed, as is one asleep or blocked without answering, or one still unanswered
:data:`MAX_CANCEL_WAIT_S` after it (:meth:`ProcessExecutor._watch_cancels`), and the next plan
starts in the spare forked ahead (``spare=True``), or in a fresh one. Shutdown
(:meth:`ProcessExecutor.close`) kills the workers.

The worker is forked from a ``forkserver`` that has imported the planner core (and ruckig)
once, so that a new worker is ready in milliseconds. The fork server itself starts from a
clean interpreter, never from the node's threads (forking a process that runs DDS threads is
unsafe). The worker runs at a lower priority
(:data:`WORKER_NICENESS`), so that on a loaded machine the streaming thread is scheduled first.
"""

from dataclasses import dataclass
import importlib
import multiprocessing
from multiprocessing import spawn
import os
import pickle
import select
import signal
import socket
import struct
import sys
import threading
import time

import numpy as np

from .streamer import bound_heap_growth, WORKER_MMAP_THRESHOLD
from ..core import InfeasibleError, methods

# Imported once by the fork server, so that every worker starts with them loaded: a fresh
# worker (after a cancel that killed one) plans at once instead of importing toppra or scipy
# for ~0.3 s. A method whose module does not import here is skipped (the fork server ignores
# ImportError).
# Nothing here imports rclpy (see test_layers): a plan's arguments, a NodeConfig among them,
# unpickle in the worker without loading the ROS client library.
PRELOAD = ['traj_node.ros.plan_jobs', 'traj_node.core.online', 'traj_node.ros.conversions',
           'traj_node.ros.config', 'ruckig',
           *sorted({name for method in methods().values()
                    for name in (method.module, method.implementation)})]
# The worker's niceness: on a loaded machine the node's streaming thread gets the CPU first.
WORKER_NICENESS = 10
# Sent to the worker to interrupt the job it runs (ignored between jobs).
CANCEL_SIGNAL = signal.SIGUSR1
# An interrupted plan's data is freed once the worker has had no job for this long, s: the
# goal that follows a stop is planned first.
REMAINS_IDLE_S = 0.01
# At most this many interrupted plans are kept unfreed while jobs follow without a pause.
MAX_REMAINS = 2
# A cancelled job's interrupt is raised again after this long (s) until it unwinds: one that
# came inside an import or a finalizer was deferred, one that a library caught was lost.
INTERRUPT_RETRY_S = 0.0005
# How long a cancelled job may run to unwind before its worker is killed, s of the CPU time
# of the worker's main thread: the control period of a 500 Hz stream unless the executor is
# told its own.
CANCEL_GRACE_S = 0.002
# The longest grace accepted, s (an infinite one would never kill a worker that hangs).
MAX_CANCEL_GRACE_S = 3600.0
# A cancelled job's worker that has not answered this long after the cancel (s) is killed
# even if it has not yet run for its grace (it has waited for a CPU all along).
MAX_CANCEL_WAIT_S = 0.25


# Buffers of at least this many bytes travel out of band; smaller ones stay in the pickle.
OUT_OF_BAND_BYTES = 1 << 16
# A message: its pickle's length and its buffer count, then per buffer its length and whether
# it is read-only, then the pickle and the buffers.
_HEADER = struct.Struct('<QQ')

_start_lock = threading.Lock()


def send_value(sock, value):
    """
    Send ``value`` on the stream socket ``sock``, its large buffers out of band.

    The pickle (protocol 5) keeps buffers under :data:`OUT_OF_BAND_BYTES`; the larger ones (a
    contiguous array's memory, a ``pickle.PickleBuffer``) are sent as they lie in memory,
    with the GIL released while the kernel copies them.
    """
    buffers = []

    def out_of_band(buffer):
        raw = buffer.raw()
        if raw.nbytes < OUT_OF_BAND_BYTES:
            return True  # in band
        buffers.append(raw)
        return False

    data = pickle.dumps(value, protocol=5, buffer_callback=out_of_band)
    count = len(buffers)
    sock.sendall(b''.join((
        _HEADER.pack(len(data), count),
        struct.pack(f'<{count}Q{count}?', *(raw.nbytes for raw in buffers),
                    *(raw.readonly for raw in buffers)),
        data)))
    for raw in buffers:
        sock.sendall(raw)


def recv_value(sock):
    """
    Receive a value :func:`send_value` sent; raises EOFError when the peer closed.

    Each out-of-band buffer is received in one call, with the GIL released, into the object
    the value keeps: a bytes object for a read-only buffer (a serialized message arrives as
    the bytes a publisher takes), a fresh array's memory for a writable one (the array
    unpickles as a view of it, writable as it was).
    """
    length, count = _HEADER.unpack(_recv_exactly(sock, _HEADER.size))
    layout = struct.unpack(f'<{count}Q{count}?', _recv_exactly(sock, count * 9))
    data = _recv_exactly(sock, length)
    buffers = [_recv_exactly(sock, size) if readonly else _recv_into_array(sock, size)
               for size, readonly in zip(layout[:count], layout[count:])]
    return pickle.loads(data, buffers=buffers)


def _recv_exactly(sock, size):
    """Return the next ``size`` bytes of ``sock`` as bytes."""
    data = sock.recv(size, socket.MSG_WAITALL) if size else b''
    while len(data) < size:  # cut short by a signal, or the end of the stream
        more = sock.recv(size - len(data), socket.MSG_WAITALL)
        if not more:
            raise EOFError('the peer closed the connection')
        data += more
    return data


def _recv_into_array(sock, size):
    """Return the next ``size`` bytes of ``sock`` in a fresh writable uint8 array."""
    array = np.empty(size, dtype=np.uint8)
    view, received = memoryview(array), 0
    while received < size:
        count = sock.recv_into(view[received:], size - received, socket.MSG_WAITALL)
        if count == 0:
            raise EOFError('the peer closed the connection')
        received += count
    return array


def _socket_of(connection):
    """Return a socket for the socket pair end ``connection`` (a duplex Pipe's), closing it."""
    sock = socket.fromfd(connection.fileno(), socket.AF_UNIX, socket.SOCK_STREAM)
    connection.close()
    return sock


def _start_without_main(process):
    """
    Call ``process.start()`` without the caller's ``__main__`` in the child.

    multiprocessing re-runs the parent's main script in a forkserver child (as
    ``__mp_main__``) so that objects defined there unpickle; a script that creates a node
    without an ``if __name__ == "__main__"`` guard would then start a second node inside the
    planning worker. The worker only runs functions of this package, so its preparation
    data leaves the main module out.
    """
    with _start_lock:
        original = spawn.get_preparation_data

        def without_main(name):
            data = original(name)
            data.pop('init_main_from_path', None)
            data.pop('init_main_from_name', None)
            return data

        spawn.get_preparation_data = without_main
        try:
            process.start()
        finally:
            spawn.get_preparation_data = original


class PlanCancelled(Exception):
    """The plan was cancelled (:meth:`ProcessExecutor.cancel`) before it returned."""


class _Interrupted(BaseException):
    """
    Raised in the worker's main thread by :data:`CANCEL_SIGNAL` while a job runs.

    A BaseException, like KeyboardInterrupt: the planner's ``except Exception`` clauses
    (which turn a library's failure into a planning error) let it through.
    """


# The slots of a worker's shared marks (a RawArray of two job numbers): the job the caller
# cancelled, and the last job the worker answered.
CANCELLED, ANSWERED = 0, 1


class _Job:
    """The worker's job now: its number, whether it runs, and the marks it shares."""

    number = 0
    running = False
    marks = None


def _cannot_unwind(frame):
    """
    Whether an exception raised in ``frame`` would not unwind the job.

    Inside an import an extension module's init may abort the process when an exception
    crosses it; a finalizer's (``__del__``) exception is printed and dropped.
    """
    while frame is not None:
        code = frame.f_code
        if code.co_name == '__del__' or code.co_filename.startswith('<frozen importlib'):
            return True
        frame = frame.f_back
    return False


def _interrupt(signum, frame):
    """
    Handle :data:`CANCEL_SIGNAL` (and the retry alarm): unwind the running job if cancelled.

    Only the job the caller marked cancelled is interrupted: a signal that comes after its
    job was answered is ignored. The alarm tries again after :data:`INTERRUPT_RETRY_S` in
    case the exception is deferred (:func:`_cannot_unwind`) or swallowed (by a weakref
    callback, or a library's ``except BaseException``). The caller's watchdog kills the worker
    if none of them unwinds the job.
    """
    if not (_Job.running and _Job.marks[CANCELLED] == _Job.number):
        return
    signal.setitimer(signal.ITIMER_REAL, INTERRUPT_RETRY_S)
    if not _cannot_unwind(frame):
        raise _Interrupted()


def _main_thread(pid):
    """
    Return ``(run ns, runnable)`` of process ``pid``'s main thread, or None if unknown.

    The CPU time it has run (``/proc/PID/schedstat``, updated at the scheduler's ticks and
    switches) and whether it is running or waiting for a CPU (state ``R`` in
    ``/proc/PID/stat``) rather than asleep or blocked.
    """
    try:
        with open(f'/proc/{pid}/schedstat', 'rb') as stat:
            run_ns = int(stat.read().split()[0])
        with open(f'/proc/{pid}/stat', 'rb') as stat:
            state = stat.read().rpartition(b')')[2].split()[0]
    except (OSError, ValueError, IndexError):
        return None
    return run_ns, state == b'R'


@dataclass(slots=True)
class _WatchedCancel:
    """A cancelled job the watchdog watches until its worker answers or is killed."""

    process: object            # the worker running the job
    job: int                   # the job's number
    cancelled_at: float        # monotonic time of the cancel (s)
    grace: float               # CPU time the job may run to unwind (s)
    run_then: int = None       # its main thread's run time at the cancel (ns; None: unknown)
    run_last: int = None       # ... at the last check
    check: float = 0.0         # monotonic time of the next check (s)


class InlineExecutor:
    """Runs each plan in the calling thread (tests, tools; no isolation from the stream)."""

    def run(self, function, *args, wanted=None):
        if wanted is not None and not wanted():
            raise PlanCancelled('cancelled before it was planned')
        return function(*args)

    def cancel(self):
        """Do nothing: an inline plan finishes; the caller drops its result."""

    def close(self):
        pass


def _method_modules():
    """
    Return the modules outside this package that registered a method in this process.

    Such a module is a plugin or a test: the worker imports them too, so that it plans every
    method the node accepts.
    """
    return tuple(sorted({method.module for method in methods().values()
                         if not method.module.startswith('traj_node.')}))


def _import_modules(modules):
    for module in modules:
        if module not in sys.modules:
            importlib.import_module(module)


def _drop(worker):
    """Kill a worker ``(process, connection, marks)`` no one will use, and close its pipe."""
    worker[0].kill()
    worker[1].close()


def _serve(connection, marks, modules=(), warm_up=None):
    """
    Serve jobs: ``(number, function, args, modules)`` in, ``(True, result)`` or ``(False, error)``.

    This is the worker's loop; it runs until the pipe closes, and each job's ``modules`` are
    imported first. ``marks``: the job numbers it shares with the caller (:data:`CANCELLED`,
    :data:`ANSWERED`).

    The method modules registered when the worker was forked are imported at once, and
    ``warm_up`` is called, before any job: a worker forked ahead (the spare, or the first
    one at node start) then runs its first job without paying for a plugin's imports or
    for loading a message type's support library.

    A job marked cancelled is not started, or is unwound by :data:`CANCEL_SIGNAL`
    (``finally`` clauses run), and answered ``(False, PlanCancelled)``; what the plan held is
    freed once no job has waited for :data:`REMAINS_IDLE_S`.
    """
    # First thing: from here on the signal never ends the worker (its default action does,
    # in the moment between the fork and this line).
    _Job.marks = marks
    signal.signal(CANCEL_SIGNAL, _interrupt)
    signal.signal(signal.SIGALRM, _interrupt)
    try:
        os.nice(WORKER_NICENESS)
    except OSError:  # not permitted here: plan at the node's priority
        pass
    bound_heap_growth(WORKER_MMAP_THRESHOLD)  # what a big plan held goes back once freed
    try:
        _import_modules(modules)
        if warm_up is not None:
            warm_up()
    except Exception:  # raised again, with its message, by the first job that needs it
        pass
    sock = _socket_of(connection)
    waiting = select.poll()
    waiting.register(sock, select.POLLIN)
    remains = []  # interrupted plans (their frames), freed once no job waits
    while True:
        if remains and not waiting.poll(REMAINS_IDLE_S * 1e3):
            remains.clear()
        try:
            _Job.number, function, args, modules = recv_value(sock)
        except (EOFError, OSError):
            return
        try:
            _import_modules(modules)
            try:
                _Job.running = True  # in the try: a signal right after it still resets it
                if marks[CANCELLED] == _Job.number:
                    raise _Interrupted()  # cancelled before it started
                result = function(*args)
            finally:
                _Job.running = False
                signal.setitimer(signal.ITIMER_REAL, 0)
            if type(result) is bytes and len(result) >= OUT_OF_BAND_BYTES:
                result = pickle.PickleBuffer(result)  # out of band: received as bytes
            reply = (True, result)
        except _Interrupted as interrupted:
            # Its traceback holds the plan's frames and their data: freeing them takes about
            # a millisecond after a big plan, after the answer and, when the next job comes
            # at once, after that job.
            remains.append(interrupted)
            reply = (False, PlanCancelled('cancelled while planning'))
        except Exception as error:  # returned to the caller, which raises it there
            reply = (False, error)
        # Answered from now on: the caller's watchdog leaves a worker alone whose answer is
        # on its way (a big result takes a while to cross).
        marks[ANSWERED] = _Job.number
        try:
            send_value(sock, reply)
        except OSError:
            return  # the node closed the connection
        except Exception as error:  # an unpicklable result or error (nothing was sent)
            send_value(sock, (False, InfeasibleError(
                f'planning worker could not return its result: {type(error).__name__}: '
                f'{error}')))
        reply = result = function = args = None  # freed now, not after the next job
        if len(remains) > MAX_REMAINS:  # jobs with no pause between them: the oldest
            del remains[:len(remains) - MAX_REMAINS]


class ProcessExecutor:
    """
    Runs each plan in a worker process; one plan at a time (callers serialise).

    ``function`` and its arguments must pickle (module-level functions, plain data). Errors
    raised by the plan are raised again in the caller; a cancelled plan raises
    :class:`PlanCancelled`; a worker that died raises InfeasibleError.
    """

    def __init__(self, preload=PRELOAD, spare=False, warm_up=None,
                 cancel_grace_s=CANCEL_GRACE_S):
        """
        Configure the fork server's ``preload``, the spare worker and the workers' warm-up.

        ``spare``: keep a second worker forked and idle, so that the plan after a
        :meth:`cancel` that had to kill its worker starts at once instead of waiting for a
        fork (tens of milliseconds on a loaded machine). ``warm_up``: a module-level function
        every worker calls as soon as it is forked, before its first job, to load what its
        jobs need beyond the fork server's ``preload`` (which stays free of rclpy: the fork
        server is shared by every executor of the process). ``cancel_grace_s``: how much CPU
        time a cancelled job may use in its worker's main thread to unwind before the
        worker is killed.
        """
        self._context = multiprocessing.get_context('forkserver')
        self._context.set_forkserver_preload(list(preload))
        self._warm_up = warm_up
        self._lock = threading.Lock()     # guards the workers and the flags below
        self._process = None
        self._connection = None
        self._marks = None                # the worker's shared CANCELLED and ANSWERED jobs
        self._spare = None                # (process, connection, marks) forked ahead, or None
        self._keep_spare = spare
        self._refill_after_run = False    # the spare became the worker: fork another after
        self._cancelled = False
        self._busy = False
        self._job = 0                     # the number of the job sent last
        self._watched = None              # the cancelled job being watched (_WatchedCancel)
        self._watch = threading.Condition(self._lock)
        self._watchdog = None
        self._cancel_grace_s = None
        self.set_cancel_grace(cancel_grace_s)
        self._closed = False

    def start(self):
        """
        Start the worker (and the spare) now, else the first plan does.

        Its fork server imports the planner core, which takes about a second once per
        process.
        """
        with self._lock:
            self._ensure_worker()
        self._start_watchdog()
        self._refill_spare()
        return self

    def _start_watchdog(self):
        """Start the thread that kills the workers of cancelled jobs that linger."""
        with self._lock:
            if self._watchdog is not None or self._closed:
                return
            self._watchdog = threading.Thread(target=self._watch_cancels, daemon=True,
                                              name='traj_node_planner_watchdog')
        self._watchdog.start()

    def _watch_cancels(self):
        """
        Kill the worker of a cancelled job that lingers without answering.

        Checked every grace from the grace on, the worker is killed once its main thread
        (where the job runs) has run for the grace since the cancel, or is neither running
        nor waiting for a CPU (asleep or blocked, in a call into C or a lock), or at
        :data:`MAX_CANCEL_WAIT_S` (or the grace, if longer) after the cancel. A worker at
        niceness 10 that waits for a CPU on a busy machine is left to unwind when it gets
        one: killing it would leave the next plan to a spare that has to wait for a CPU as
        well, and start cold. Where ``/proc`` cannot be read, the grace is wall time.
        """
        with self._lock:
            while not self._closed:
                if self._watched is None:
                    self._watch.wait()
                    continue
                watched = self._watched
                now = time.monotonic()
                if watched.check > now:
                    self._watch.wait(watched.check - now)
                    continue
                process = watched.process
                if not (self._busy and self._job == watched.job and self._process is process
                        and self._marks[ANSWERED] != watched.job):
                    self._watched = None  # answered meanwhile
                    continue
                limit = watched.cancelled_at + max(watched.grace, MAX_CANCEL_WAIT_S)
                thread = (_main_thread(process.pid) if watched.run_then is not None
                          else None)
                if thread is not None and now < limit:
                    run_now, runnable = thread
                    # (Run time is counted at the scheduler's ticks: a running thread may
                    # show none over one check; its state says it runs.)
                    if run_now - watched.run_then < watched.grace * 1e9 and (
                            runnable or run_now > watched.run_last):
                        watched.check = min(now + watched.grace, limit)
                        watched.run_last = run_now
                        continue
                self._watched = None
                self._kill_running(process)

    def _kill_running(self, process):
        """Kill the worker ``process`` of the running job (under the lock)."""
        self._process = None  # the next plan starts a fresh worker (even before it dies)
        # The waiting caller's receive returns now, not when the kernel has torn the
        # killed worker down (a few milliseconds for a worker holding a big plan).
        try:
            self._connection.shutdown(socket.SHUT_RDWR)
        except OSError:  # closed already: the caller has its answer
            pass
        process.kill()

    def set_warm_up(self, warm_up):
        """Give the workers forked from now on ``warm_up`` (see the constructor)."""
        with self._lock:
            self._warm_up = warm_up

    def set_cancel_grace(self, cancel_grace_s):
        """Let cancelled jobs from now on run ``cancel_grace_s`` to unwind before a kill."""
        if not 0 < cancel_grace_s <= MAX_CANCEL_GRACE_S:
            raise ValueError(f'cancel_grace_s is {cancel_grace_s}: must be > 0 and at most '
                             f'{MAX_CANCEL_GRACE_S:g} s')
        with self._lock:
            self._cancel_grace_s = float(cancel_grace_s)

    @property
    def spare_pid(self):
        """Return the process id of the spare worker, or None (none wanted, or being forked)."""
        with self._lock:
            return None if self._spare is None else self._spare[0].pid

    def _fork(self):
        """Return a new worker: ``(process, connection, marks)``."""
        parent, child = self._context.Pipe()  # duplex: a socket pair
        marks = self._context.RawArray('q', 2)  # shared memory, written without locks
        process = self._context.Process(
            target=_serve, args=(child, marks, _method_modules(), self._warm_up), daemon=True,
            name='traj_node_planner')
        _start_without_main(process)
        child.close()
        return process, _socket_of(parent), marks

    def _refill_spare(self):
        """
        Fork the spare if one is wanted and missing.

        This forks outside the lock: forking waits for the fork server.
        """
        with self._lock:
            if not self._keep_spare or self._spare is not None or self._closed:
                return
        spare = self._fork()
        with self._lock:
            if self._spare is None and not self._closed:
                self._spare, spare = spare, None
        if spare is not None:  # closed or refilled meanwhile
            _drop(spare)

    def _needs_fork(self):
        """Return True when neither the worker nor the spare is alive (under the lock)."""
        return ((self._process is None or not self._process.is_alive())
                and (self._spare is None or not self._spare[0].is_alive()))

    def _ensure_worker(self, fresh=None):
        """
        Return a live worker's connection, the spare's if the worker died (under the lock).

        ``fresh``: a worker forked outside the lock for this run; it becomes the worker, or
        the spare when the worker or the spare is alive after all (else it is dropped).
        """
        if self._process is None or not self._process.is_alive():
            if self._connection is not None:
                self._connection.close()
            if self._spare is not None and self._spare[0].is_alive():
                (self._process, self._connection, self._marks), self._spare = self._spare, None
                self._refill_after_run = fresh is None
            elif fresh is not None:
                (self._process, self._connection, self._marks), fresh = fresh, None
            else:
                self._process, self._connection, self._marks = self._fork()
        if fresh is not None:
            if self._spare is None and self._keep_spare:
                self._spare, fresh = fresh, None
            else:
                _drop(fresh)
        return self._connection

    def run(self, function, *args, wanted=None):
        """
        Plan ``function(*args)`` in the worker and return its result.

        ``wanted``: a callable asked once the job counts as running (under the lock
        :meth:`cancel` takes): when it returns False the job is not sent and PlanCancelled is
        raised. It closes the gap in which a cancel of the caller's goal, coming just before
        the job starts, would find nothing running to cancel.
        """
        with self._lock:
            if self._closed:
                raise PlanCancelled('the planning worker is closed')
            if wanted is not None and not wanted():
                raise PlanCancelled('cancelled before it was planned')
            fork = self._needs_fork()
        # A fork waits for the fork server (milliseconds, tens under load): outside the lock,
        # so that a cancel (which the node calls under its own lock, one the stream needs)
        # never waits for it. The checks above are made again once it is there.
        fresh = self._fork() if fork else None
        with self._lock:
            if self._closed:
                if fresh is not None:
                    _drop(fresh)
                raise PlanCancelled('the planning worker is closed')
            connection = self._ensure_worker(fresh)  # kept for the next job if cancelled
            if wanted is not None and not wanted():
                raise PlanCancelled('cancelled before it was planned')
            process = self._process
            self._busy, self._cancelled = True, False
            self._job += 1
            job = self._job
        try:
            send_value(connection, (job, function, args, _method_modules()))
            ok, value = recv_value(connection)
        except (EOFError, OSError) as error:
            with self._lock:
                cancelled = self._cancelled
                if self._process is process:
                    self._process = None  # dead or dying: the next plan starts a fresh one
            if cancelled:
                raise PlanCancelled('cancelled while planning') from None
            process.join(0.5)
            raise InfeasibleError(
                f'planning worker ended unexpectedly ({type(error).__name__}, exit code '
                f'{process.exitcode})') from None
        finally:
            with self._lock:
                self._busy = False
                cancelled = self._cancelled
                refill, self._refill_after_run = self._refill_after_run, False
                self._watched = None  # answered (or its worker gone): nothing to watch
            if refill:
                # Forked once the plan is back, not while it runs: the fork and the new
                # worker's warm-up would compete with the plan for the CPUs.
                threading.Thread(target=self._refill_spare, daemon=True,
                                 name='traj_node_spare_planner').start()
        if cancelled:
            # Whatever the worker answered (a result that crossed the signal included).
            raise PlanCancelled('cancelled while planning')
        if not ok:
            raise value
        return value

    def cancel(self):
        """
        Cancel the plan running in the worker, if any; kill the worker if it lingers.

        The job is marked cancelled in the worker's shared marks, then the worker is
        signalled: it unwinds the plan (or does not start it) and answers at once, the
        waiting caller gets PlanCancelled, and the worker plans the next job. A worker that
        has run for ``cancel_grace_s`` without answering (a plan inside one long call into C,
        an interrupt swallowed), or sleeps or blocks without answering, or is still
        unanswered :data:`MAX_CANCEL_WAIT_S` after the cancel, is killed: the caller gets
        PlanCancelled then (its end of the connection is shut down before the kill), and the
        next plan starts in the spare, or in a fresh worker. Never waits for the plan; an idle
        worker is kept.
        """
        with self._lock:
            if not self._busy or self._process is None or self._cancelled:
                return
            self._cancelled = True
            process = self._process
            self._marks[CANCELLED] = self._job
            if process.exitcode is None:
                try:
                    os.kill(process.pid, CANCEL_SIGNAL)
                except OSError:  # gone meanwhile: the caller has its answer (EOF)
                    pass
            now, grace = time.monotonic(), self._cancel_grace_s
            thread = _main_thread(process.pid)
            run_then = None if thread is None else thread[0]
            self._watched = _WatchedCancel(process, self._job, now, grace, run_then,
                                           run_last=run_then, check=now + grace)
            self._watch.notify()
        self._start_watchdog()  # once, unless start() did

    def close(self):
        with self._lock:
            self._closed = True
            self._watch.notify()
            workers = [(self._process, self._connection)]
            if self._spare is not None:
                workers.append(self._spare[:2])
            self._process = self._connection = self._spare = None
        for process, connection in workers:
            if process is not None and process.is_alive():
                process.kill()
                process.join(1.0)
            if connection is not None:
                connection.close()
