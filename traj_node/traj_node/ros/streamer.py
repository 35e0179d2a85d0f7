r"""
The streaming thread: one ``tick()`` per control period, on absolute deadlines.

.. math:: d_{k+1} = d_k + T, \qquad \text{sleep}(d_{k+1} - \text{now})

Sleeping to an absolute deadline (rather than ``sleep(T)`` after the work) keeps the average
rate exact whatever each tick costs; Python >= 3.11 implements ``time.sleep`` with
``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` on Linux. When a tick ends more than one
period late the missed deadlines are skipped (not made up in a burst) and counted as overruns.
"""

import ctypes
import gc
import math
import os
import platform
import struct
import sys
import threading
import time

# The streaming thread must get the GIL within a small fraction of a period, or it wakes on
# time and then waits up to the interpreter's switch interval (5 ms by default) while another
# thread (the executor building a message) holds it.
SWITCH_INTERVAL_FRACTION = 0.05
MIN_SWITCH_INTERVAL_S = 2e-5
# Under normal scheduling the streaming thread asks the kernel for a short time slice. The
# fair scheduler (EEVDF, Linux >= 6.12) gives a task with a shorter slice an earlier virtual
# deadline, so when the thread wakes for its tick it preempts a CPU-bound task at once
# instead of waiting for the end of that task's slice (0.7-3 ms, a period or more at
# 500 Hz). It needs no privilege and does not change the thread's share of the CPU; older
# kernels accept the request and ignore it. The slice is a fraction of the period, within
# the kernel's range.
SLICE_FRACTION = 0.15
MIN_SLICE_S, MAX_SLICE_S = 1e-4, 0.1
# (sched_setattr, sched_getattr) system call numbers; other machines skip the request.
_SCHED_ATTR_CALLS = {'x86_64': (314, 315), 'aarch64': (274, 275)}
# struct sched_attr, its first version (48 bytes): size, policy, flags, nice, priority,
# runtime (the slice of a fair task, ns), deadline, period.
_SCHED_ATTR = struct.Struct('=IIQiIQQQ')
_SCHED_OTHER = 0


def request_slice(slice_s):
    """
    Ask for a fair-scheduler time slice of ``slice_s`` for the calling thread.

    Returns the slice granted, s, as the kernel reads it back, or None: not Linux on x86_64
    or aarch64, a refusal, or a kernel without custom slices (it reads back 0). The
    thread keeps its policy (normal) and its niceness.
    """
    calls = _SCHED_ATTR_CALLS.get(platform.machine())
    if calls is None or not sys.platform.startswith('linux'):
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        nice = os.getpriority(os.PRIO_PROCESS, 0)  # pid 0: the calling thread on Linux
        request = ctypes.create_string_buffer(_SCHED_ATTR.pack(
            _SCHED_ATTR.size, _SCHED_OTHER, 0, nice, 0, round(slice_s * 1e9), 0, 0))
        if libc.syscall(calls[0], 0, request, 0) != 0:
            return None
        granted = ctypes.create_string_buffer(_SCHED_ATTR.size)
        if libc.syscall(calls[1], 0, granted, _SCHED_ATTR.size, 0) != 0:
            return None
    except (AttributeError, OSError):
        return None
    runtime = _SCHED_ATTR.unpack(granted.raw)[5]
    return runtime * 1e-9 if runtime else None


# glibc malloc's tuning for a long-running node (mallopt parameters of <malloc.h>).
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD, M_ARENA_MAX = -1, -3, -8
HEAP_ARENAS = 2
NODE_MMAP_THRESHOLD = 128 * 1024
# A planning worker keeps blocks up to a few MB on its heap: mapping each of a big plan's
# arrays anew costs a 600-pose Cartesian plan 30 % in page faults at 128 KB, nothing at 4 MB.
WORKER_MMAP_THRESHOLD = 4 * 1024 * 1024


def bound_heap_growth(mmap_threshold=NODE_MMAP_THRESHOLD):
    """
    Let the process give freed large blocks back to the system (glibc malloc; else nothing).

    glibc raises its mmap threshold to the size of each large block freed (up to 32 MB), so
    after a while the goal messages and plans of a few hundred KB come from the heap, where
    freed blocks below one still in use are not given back; and every thread that meets
    another in malloc may get an arena of its own (up to eight per core). A fixed
    ``mmap_threshold`` (larger blocks mapped and unmapped; 128 KB for the node), a trim
    threshold of twice that and two arenas keep the heap closer to what is in use. Call it
    before the process starts its threads. A setting given in the environment (glibc reads
    ``MALLOC_*`` at start) is left as it is. Returns the names of the settings applied.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (AttributeError, OSError):
        return []
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    applied = []
    settings = (('MALLOC_ARENA_MAX', M_ARENA_MAX, HEAP_ARENAS),
                ('MALLOC_MMAP_THRESHOLD_', M_MMAP_THRESHOLD, mmap_threshold),
                ('MALLOC_TRIM_THRESHOLD_', M_TRIM_THRESHOLD, 2 * mmap_threshold))
    for name, parameter, value in settings:
        if name not in os.environ and mallopt(parameter, value) == 1:
            applied.append(name)
    return applied


def freeze_startup_objects():
    """
    Move every object alive now out of the garbage collector's reach (``gc.freeze``).

    Called once a node has started. A full collection walks every tracked object while it
    holds the interpreter lock: some 40 000 after the imports, 7-35 ms measured on this
    project's machine, up to 17 periods of a 500 Hz stream. Objects frozen at startup (modules,
    classes, the node's own) live as long as the process anyway; a full collection then
    walks only what was allocated since (well under a millisecond).
    """
    gc.freeze()


class Streamer:
    """
    Calls ``tick()`` every ``period_s`` in its own daemon thread until :meth:`stop`.

    ``tick()`` returns whether it published a setpoint (a tick may have none to publish, e.g.
    before the start state is known). It must not raise; an exception is handed to
    ``on_error``, the tick counts as publishing nothing, and the loop goes on.
    ``realtime_priority`` 1..99 asks for SCHED_FIFO (the usual setting on a PREEMPT_RT robot
    PC); whether it was granted is in ``scheduling`` / ``scheduling_error``. Under normal
    scheduling the thread asks for a short time slice (:func:`request_slice`,
    :data:`SLICE_FRACTION` of the period).
    Counters: ``ticks`` (every tick run), ``setpoints`` (the ticks that published),
    ``overruns`` (deadlines skipped), ``max_lateness_s``.
    During a tick, ``deadline`` is its deadline (``time.monotonic()`` s) and ``periods`` the
    control periods since the previous tick's deadline (1, or more after skipped deadlines),
    so the tick can sample its motion at the time it is for.

    The stream's own clock, which :mod:`.diagnostics` measures it on, is ``time.monotonic()``
    (:meth:`clock_s`): ``start_s`` is when the stream started, ``setpoint_s`` the deadline of
    the last setpoint published (None before the first).
    """

    def __init__(self, period_s, tick, *, on_error=None, name='traj_node_streamer',
                 realtime_priority=0):
        if not period_s > 0:
            raise ValueError(f'period_s is {period_s}: must be > 0')
        self.period_s = float(period_s)
        self.tick = tick
        self.on_error = on_error
        self.realtime_priority = int(realtime_priority)
        # What the thread got: "normal", "normal, slice <µs> µs" or "SCHED_FIFO <priority>".
        self.scheduling = 'normal'
        self.scheduling_error = None  # why SCHED_FIFO was refused, if it was
        self._scheduled = threading.Event()
        self.ticks = 0
        self.setpoints = 0
        self.overruns = 0
        self.max_lateness_s = 0.0
        self.window_max_lateness_s = 0.0  # since the last take_window_lateness()
        self.deadline = None
        self.periods = 1
        self.start_s = None     # clock_s() when the stream started
        self.setpoint_s = None  # clock_s() of the last setpoint's deadline
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self):
        """
        Start the thread.

        It lowers the process's GIL switch interval to a fraction of the period (never raises
        it) so that the tick is not held up by other Python threads.
        """
        wanted = max(MIN_SWITCH_INTERVAL_S, SWITCH_INTERVAL_FRACTION * self.period_s)
        if sys.getswitchinterval() > wanted:
            sys.setswitchinterval(wanted)
        self.start_s = self.clock_s()
        self._thread.start()
        self._scheduled.wait(1.0)
        return self

    def stop(self, timeout=1.0):
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def take_window_lateness(self):
        """Return the worst lateness (s) since the previous call, and start a new window."""
        worst, self.window_max_lateness_s = self.window_max_lateness_s, 0.0
        return worst

    @staticmethod
    def clock_s():
        """Return the time of the clock the stream follows, s (only differences count)."""
        return time.monotonic()

    @property
    def running(self):
        return self._thread.is_alive()

    def _set_scheduling(self):
        """
        Set this thread's scheduling (pid 0 = the calling thread on Linux).

        SCHED_FIFO when asked; otherwise, or when it is refused, a short time slice.
        """
        fifo = False
        if self.realtime_priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.realtime_priority))
                self.scheduling, fifo = f'SCHED_FIFO {self.realtime_priority}', True
            except (AttributeError, OSError) as error:  # not Linux, or not permitted
                self.scheduling_error = f'{type(error).__name__}: {error}'
        if not fifo:
            wanted = min(max(SLICE_FRACTION * self.period_s, MIN_SLICE_S), MAX_SLICE_S)
            granted = request_slice(wanted)
            if granted is not None:
                self.scheduling = f'normal, slice {granted * 1e6:.0f} µs'
        self._scheduled.set()

    def _run(self):
        self._set_scheduling()
        period = self.period_s
        deadline = time.monotonic()
        while not self._stop.is_set():
            deadline += period
            periods = 1
            delay = deadline - time.monotonic()
            if delay > 0:
                # No busy-wait tail: measured here, polling the last 100-200 us lowers p99
                # jitter a little but starves DDS threads under SCHED_FIFO (rate -2 %).
                time.sleep(delay)
            else:
                lateness = -delay
                self.max_lateness_s = max(self.max_lateness_s, lateness)
                self.window_max_lateness_s = max(self.window_max_lateness_s, lateness)
                if lateness > period:
                    skipped = math.floor(lateness / period)
                    self.overruns += skipped
                    deadline += skipped * period
                    periods += skipped
            if self._stop.is_set():
                break
            self.deadline, self.periods = deadline, periods
            published = False
            try:
                published = self.tick()
            except Exception as error:  # keep streaming: a hold setpoint beats silence
                if self.on_error is not None:
                    self.on_error(error)
            self.ticks += 1
            if published:
                self.setpoint_s = deadline
                self.setpoints += 1
