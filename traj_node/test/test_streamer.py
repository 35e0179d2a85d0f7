"""The streaming thread: absolute deadlines, errors never stop it, overruns are counted."""

import gc
import os
import platform
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from traj_node.ros.streamer import (
    freeze_startup_objects,
    MAX_SLICE_S,
    MIN_SLICE_S,
    request_slice,
    SLICE_FRACTION,
    Streamer,
    SWITCH_INTERVAL_FRACTION,
)

PERIOD = 0.004


def wait_for(condition, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.001)
    return condition()


def test_ticks_never_come_faster_than_the_period_and_errors_do_not_stop_the_loop():
    stamps, errors = [], []

    def tick():
        stamps.append(time.monotonic())
        if len(stamps) % 5 == 0:
            raise RuntimeError('boom')

    started = time.monotonic()
    streamer = Streamer(PERIOD, tick, on_error=errors.append).start()
    try:
        assert wait_for(lambda: len(stamps) >= 50)
    finally:
        streamer.stop()
    # Absolute deadlines: tick k (from 0) is never before start + (k + 1) T, however late an
    # earlier tick was (a lower bound holds under any load; an upper bound would be a timing
    # test, which lives in bench/bench_stream.py). Skipped deadlines only push ticks later.
    for k in (0, 9, 49):
        assert stamps[k] >= started + (k + 1) * PERIOD
    assert len(errors) >= 10 and all(isinstance(e, RuntimeError) for e in errors)
    assert not streamer.running


def test_a_late_tick_skips_missed_deadlines_and_counts_them():
    calls = []

    def tick():
        calls.append(time.monotonic())
        if len(calls) == 3:
            time.sleep(5.5 * PERIOD)

    streamer = Streamer(PERIOD, tick).start()
    try:
        assert wait_for(lambda: len(calls) >= 10)
    finally:
        streamer.stop()
    assert streamer.overruns >= 4
    assert streamer.max_lateness_s >= 4 * PERIOD


def test_each_tick_knows_its_deadline_and_the_periods_since_the_last_one():
    """
    Check that each tick knows its deadline and the periods since the last one.

    The periods handed to the ticks add up to the deadlines elapsed, skipped ones included,
    so a tick can sample its motion at the time it is for.
    """
    seen = []
    streamer = None

    def tick():
        seen.append((streamer.deadline, streamer.periods))
        if len(seen) == 3:
            time.sleep(5.5 * PERIOD)

    streamer = Streamer(PERIOD, tick)
    streamer.start()
    try:
        assert wait_for(lambda: len(seen) >= 10)
    finally:
        streamer.stop()
    deadlines = np.array([d for d, _ in seen])
    periods = np.array([p for _, p in seen])
    assert periods[3] >= 5 and (periods[:3] == 1).all()
    # Consecutive deadlines are exactly ``periods`` control periods apart.
    np.testing.assert_allclose(np.diff(deadlines), periods[1:] * PERIOD, atol=1e-9)
    assert periods[1:].sum() - (len(periods) - 1) == streamer.overruns


def test_only_the_ticks_that_publish_count_as_setpoints():
    """
    Check that ``setpoints`` counts the ticks that returned True, and ``ticks`` every tick.

    A tick with nothing to publish returns False (or None) and one that raises published
    nothing; ``setpoint_s`` is the deadline of the last tick that published, on ``clock_s``.
    """
    seen, errors = [], []
    streamer = None

    def tick():
        seen.append(streamer.deadline)
        if len(seen) % 4 == 0:
            raise RuntimeError('boom')
        if len(seen) % 4 == 1:
            return None
        return len(seen) <= 30 and len(seen) % 4 == 2  # then only Falses

    before = Streamer.clock_s()
    streamer = Streamer(PERIOD, tick, on_error=errors.append)
    streamer.start()
    try:
        assert wait_for(lambda: streamer.ticks >= 40)
    finally:
        streamer.stop()
    assert before <= streamer.start_s <= seen[0]
    # Ticks 2, 6, ..., 30 published: 8 setpoints, the last at the deadline of tick 30.
    assert streamer.setpoints == 8 and len(errors) >= 10
    assert streamer.setpoint_s == seen[29] and streamer.ticks == len(seen)


def test_a_stream_that_never_publishes_has_no_setpoint_time():
    streamer = Streamer(PERIOD, lambda: False).start()
    try:
        assert wait_for(lambda: streamer.ticks >= 5)
    finally:
        streamer.stop()
    assert streamer.setpoints == 0 and streamer.setpoint_s is None


def test_start_lowers_the_gil_switch_interval_to_a_fraction_of_the_period():
    before = sys.getswitchinterval()
    streamer = Streamer(PERIOD, lambda: None).start()
    try:
        assert sys.getswitchinterval() <= max(2e-5, SWITCH_INTERVAL_FRACTION * PERIOD) + 1e-12
    finally:
        streamer.stop()
        sys.setswitchinterval(before)


def test_realtime_priority_is_granted_or_the_refusal_is_reported():
    seen = threading.Event()
    streamer = Streamer(PERIOD, seen.set, realtime_priority=10).start()
    try:
        assert wait_for(seen.is_set)
    finally:
        streamer.stop()
    if streamer.scheduling_error is None:
        assert streamer.scheduling == 'SCHED_FIFO 10'
    else:
        assert streamer.scheduling.startswith('normal') and 'Error' in streamer.scheduling_error


def _kernel_slice_ns(thread_id):
    """Return the fair-scheduler slice of a thread, ns, as /proc reports it (or None)."""
    try:
        with open(f'/proc/self/task/{thread_id}/sched') as status:
            for line in status:
                if line.startswith('se.slice '):
                    return int(line.split(':')[1])
    except OSError:
        pass
    return None


def test_normal_scheduling_asks_for_a_slice_of_a_fraction_of_the_period_keeping_the_niceness():
    if _kernel_slice_ns(threading.get_native_id()) is None:
        pytest.skip('this kernel reports no scheduler slice in /proc')
    found = {}

    def start_from_a_nicer_thread():
        # A thread inherits its creator's niceness: the streaming thread must keep it.
        os.setpriority(os.PRIO_PROCESS, 0, os.getpriority(os.PRIO_PROCESS, 0) + 3)
        found['nice'] = os.getpriority(os.PRIO_PROCESS, 0)
        found['streamer'] = Streamer(PERIOD, lambda: None).start()

    helper = threading.Thread(target=start_from_a_nicer_thread)
    helper.start()
    helper.join()
    streamer = found['streamer']
    try:
        thread = next(t for t in threading.enumerate() if t.name == 'traj_node_streamer')
        wanted_ns = round(SLICE_FRACTION * PERIOD * 1e9)   # 600 µs at 250 Hz
        granted_ns = _kernel_slice_ns(thread.native_id)
        if streamer.scheduling == 'normal':
            pytest.skip(f'this kernel keeps its own slice ({granted_ns} ns): no custom slices')
        assert streamer.scheduling == f'normal, slice {wanted_ns / 1000:.0f} µs'
        assert granted_ns == wanted_ns
        assert os.sched_getscheduler(thread.native_id) == os.SCHED_OTHER
        assert os.getpriority(os.PRIO_PROCESS, thread.native_id) == found['nice']
    finally:
        streamer.stop()


def test_the_slice_request_is_clamped_to_the_kernel_range():
    if _kernel_slice_ns(threading.get_native_id()) is None:
        pytest.skip('this kernel reports no scheduler slice in /proc')
    found = {}

    def ask(slice_s):
        found[slice_s] = (request_slice(slice_s), _kernel_slice_ns(threading.get_native_id()))

    for slice_s in (MIN_SLICE_S, 2.5e-4, MAX_SLICE_S):
        thread = threading.Thread(target=ask, args=(slice_s,))
        thread.start()
        thread.join()
    if found[2.5e-4][0] is None:
        pytest.skip('this kernel has no custom slices')
    for slice_s, (granted, kernel_ns) in found.items():
        assert granted == pytest.approx(slice_s, abs=1e-12)
        assert kernel_ns == round(slice_s * 1e9)


def test_frozen_startup_objects_are_out_of_the_collectors_reach():
    startup = [[i] for i in range(20000)]  # tracked containers, alive at the freeze
    before = len(gc.get_objects())
    try:
        freeze_startup_objects()
        assert gc.get_freeze_count() >= before
        # A full collection walks only the objects tracked after the freeze.
        assert len(gc.get_objects()) < 1000
    finally:
        gc.unfreeze()
    assert len(gc.get_objects()) >= len(startup)


def test_period_must_be_positive():
    with pytest.raises(ValueError, match='period_s is 0: must be > 0'):
        Streamer(0, lambda: None)


# Frees 40 blocks of 1 MB below a block still in use, after a large block was freed (which
# raises glibc's dynamic mmap threshold above 1 MB): prints the MB still resident, and the
# settings bound_heap_growth applied.
HEAP_PROBE = """
import ctypes, os, sys
from traj_node.ros.streamer import bound_heap_growth
def rss_mb():
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE') / 2 ** 20
applied = bound_heap_growth() if sys.argv[1] == 'bounded' else []
libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
large = libc.malloc(8 << 20)
ctypes.memset(large, 1, 8 << 20)
libc.free(large)
before = rss_mb()
blocks = []
for _ in range(40):
    blocks.append(libc.malloc(1 << 20))
    ctypes.memset(blocks[-1], 1, 1 << 20)
in_use = libc.malloc(200 << 10)
for block in blocks:
    libc.free(block)
print(rss_mb() - before, ','.join(applied))
"""


@pytest.mark.skipif(not sys.platform.startswith('linux') or platform.libc_ver()[0] != 'glibc',
                    reason='glibc malloc only')
def test_bound_heap_growth_gives_freed_blocks_back_and_leaves_environment_settings_alone():
    def probe(mode, **env):
        out = subprocess.run([sys.executable, '-c', HEAP_PROBE, mode], check=True,
                             capture_output=True, text=True,
                             env={**os.environ, **env}).stdout.split()
        return float(out[0]), out[1:]

    retained, applied = probe('default')
    assert retained > 30.0 and applied == []   # glibc's own tuning keeps the 40 MB
    retained, applied = probe('bounded')
    assert retained < 2.0
    assert applied == ['MALLOC_ARENA_MAX,MALLOC_MMAP_THRESHOLD_,MALLOC_TRIM_THRESHOLD_']
    _, applied = probe('bounded', MALLOC_ARENA_MAX='4')
    assert applied == ['MALLOC_MMAP_THRESHOLD_,MALLOC_TRIM_THRESHOLD_']
