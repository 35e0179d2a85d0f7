"""The streaming thread: absolute deadlines, errors never stop it, overruns are counted."""

import sys
import threading
import time

import numpy as np
import pytest
from traj_node.ros.streamer import Streamer, SWITCH_INTERVAL_FRACTION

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
        assert streamer.scheduling == 'normal' and 'Error' in streamer.scheduling_error


def test_period_must_be_positive():
    with pytest.raises(ValueError, match='period_s is 0: must be > 0'):
        Streamer(0, lambda: None)
