"""
The reliability bench's sorting of stream gaps into host pauses and the rest.

A virtual machine's CPUs can stand still while the hypervisor runs something else (steal
time in /proc/stat): every process of the bench stops then, and a gap in the setpoints says
nothing about the node. The bench samples every CPU's steal and counts a gap above the target
as a host pause only when every CPU lost at least one clock tick around it. Synthetic streams
and steal samples, no node.
"""

from pathlib import Path
import sys

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'bench'))
import bench_reliability as rel  # noqa: E402, I100
from reliability_recorder import setpoint_dtype  # noqa: E402

PERIOD_NS = 2_000_000
TICK_NS = 10_000_000


def stream(count, stall_at=None, stall_ns=0, delayed=False):
    """
    Return ``count`` setpoint records every period, one of them stalled by ``stall_ns``.

    ``delayed``: setpoint ``stall_at`` is stamped on time but arrives late (held up after it
    was stamped), so the stamps jump one setpoint later; otherwise both stamps and arrivals
    jump at ``stall_at``.
    """
    records = np.zeros(count, setpoint_dtype(1))
    stamps = np.arange(count, dtype=np.int64) * PERIOD_NS
    arrivals = stamps + 100_000
    if stall_at is not None:
        arrivals[stall_at:] += stall_ns
        stamps[stall_at + (1 if delayed else 0):] += stall_ns
    records['stamp_ns'], records['arrival_ns'] = stamps, arrivals
    return records


def steal_samples(count_ns, cpus=2, pauses=()):
    """
    Return steal samples every 5 ms over ``count_ns``, in whole ticks as /proc/stat has them.

    ``pauses``: ``(start_ns, duration_ns, cpus)``: the host took those CPUs for that long.
    """
    times = np.arange(0, count_ns, 5_000_000, dtype=np.int64)
    exact = np.zeros((len(times), cpus))
    for start, duration, which in pauses:
        taken = np.clip(times - start, 0, duration)
        for cpu in which:
            exact[:, cpu] += taken
    return times, np.floor(exact / TICK_NS) * TICK_NS


def test_a_stall_during_a_pause_of_every_cpu_is_a_host_pause():
    records = stream(400, stall_at=200, stall_ns=24_000_000)
    stall_start = int(records['arrival_ns'][199])
    steal = steal_samples(1_000_000_000, pauses=[(stall_start + 1_000_000, 22_000_000, (0, 1))])
    over, paused, stamps, arrivals = rel.gaps_in_host_pauses(records, PERIOD_NS * 1e-9, steal)
    assert (over, paused) == (1, 1)
    # What is left outside the pause: the regular stream, one period between setpoints.
    assert stamps == pytest.approx(1.0) and arrivals == pytest.approx(1.0)


def test_a_setpoint_held_up_after_its_stamp_is_sorted_with_its_pause():
    # The arrivals jump between 199 and 200, the stamps between 200 and 201: one gap each,
    # both in the same pause.
    records = stream(400, stall_at=200, stall_ns=24_000_000, delayed=True)
    stamps = np.diff(records['stamp_ns']) / PERIOD_NS
    arrivals = np.diff(records['arrival_ns']) / PERIOD_NS
    assert np.flatnonzero(stamps > 5).tolist() == [200]
    assert np.flatnonzero(arrivals > 5).tolist() == [199]
    stall_start = int(records['arrival_ns'][199])
    steal = steal_samples(1_000_000_000, pauses=[(stall_start + 1_000_000, 22_000_000, (0, 1))])
    assert rel.gaps_in_host_pauses(records, PERIOD_NS * 1e-9, steal)[:2] == (2, 2)


def test_a_stall_while_one_cpu_still_ran_is_not_a_host_pause():
    records = stream(400, stall_at=200, stall_ns=24_000_000)
    stall_start = int(records['arrival_ns'][199])
    steal = steal_samples(1_000_000_000, pauses=[(stall_start, 22_000_000, (1,))])
    over, paused, stamps, arrivals = rel.gaps_in_host_pauses(records, PERIOD_NS * 1e-9, steal)
    assert (over, paused) == (1, 0)
    assert stamps == pytest.approx(13.0) and arrivals == pytest.approx(13.0)


def test_a_pause_far_from_the_stall_does_not_excuse_it():
    records = stream(400, stall_at=200, stall_ns=24_000_000)
    steal = steal_samples(1_000_000_000, pauses=[(600_000_000, 30_000_000, (0, 1))])
    assert rel.gaps_in_host_pauses(records, PERIOD_NS * 1e-9, steal)[:2] == (1, 0)


def test_a_pause_shorter_than_a_tick_is_not_counted():
    # /proc/stat counts whole ticks: 8 ms of steal on each CPU shows as nothing.
    records = stream(400, stall_at=200, stall_ns=12_000_000)
    stall_start = int(records['arrival_ns'][199])
    steal = steal_samples(1_000_000_000, pauses=[(stall_start, 8_000_000, (0, 1))])
    assert rel.gaps_in_host_pauses(records, PERIOD_NS * 1e-9, steal)[:2] == (1, 0)


def test_gaps_within_the_target_are_not_sorted():
    records = stream(400, stall_at=200, stall_ns=8_000_000)  # 5 periods: within the target
    steal = steal_samples(1_000_000_000)
    over, paused, stamps, arrivals = rel.gaps_in_host_pauses(records, PERIOD_NS * 1e-9, steal)
    assert (over, paused) == (0, 0)
    assert stamps == pytest.approx(5.0) and arrivals == pytest.approx(5.0)


def test_steal_samples_that_do_not_bracket_the_window_excuse_nothing():
    times, values = steal_samples(100_000_000, pauses=[(0, 50_000_000, (0, 1))])
    assert rel.steal_between((times, values), -1, 10_000_000) is None
    assert rel.steal_between((times, values), 0, times[-1] + 1) is None
    assert not rel.paused_by_host((times, values), 0, times[-1] + 1, tick_ns=TICK_NS)
    assert rel.paused_by_host((times, values), 0, 60_000_000, tick_ns=TICK_NS)
    assert rel.steal_between((times, values), 0, 60_000_000).tolist() == [50_000_000] * 2


def test_stream_figures_report_the_sorted_gaps_only_with_steal_samples():
    records = stream(400, stall_at=200, stall_ns=24_000_000)
    t0, t1 = int(records['arrival_ns'][0]), int(records['arrival_ns'][-1])
    args = (records, t0, t1, PERIOD_NS * 1e-9, 2.0, 5.0, 500.0)
    assert 'gaps_paused' not in rel.stream_figures(*args)
    steal = steal_samples(1_000_000_000, pauses=[(int(records['arrival_ns'][199]),
                                                  30_000_000, (0, 1))])
    figures = rel.stream_figures(*args, steal=steal)
    assert figures['gap_stamp'] == pytest.approx(13.0)  # the raw figure stays what it was
    assert (figures['gaps_over'], figures['gaps_paused']) == (1, 1)
    assert figures['steal_ms'] == pytest.approx(30.0)


def test_read_steal_gives_one_nondecreasing_count_per_cpu():
    first = rel.read_steal()
    second = rel.read_steal()
    with open('/proc/stat', encoding='ascii') as handle:
        cpus = sum(1 for line in handle if line[:3] == 'cpu' and line[3].isdigit())
    assert len(first) == len(second) == cpus
    assert (first >= 0).all() and (second >= first).all()


@pytest.mark.parametrize('stall_ns, met', [(8_000_128, True), (7_999_872, True),
                                           (8_002_000, False), (10_000_000, False)])
def test_the_gap_target_reads_five_periods_through_the_stamps_rounding(stall_ns, met):
    # 10 ms between two stamps arrives as 10.000128 or 9.999872 ms (ROS time as float
    # seconds on the node's side): still 5 periods. 2 us more is above the target.
    records = stream(400, stall_at=200, stall_ns=stall_ns)
    t0, t1 = int(records['arrival_ns'][0]), int(records['arrival_ns'][-1])
    scenario = rel.Scenario('storm_100', None)
    scenario.stream = rel.stream_figures(records, t0, t1, PERIOD_NS * 1e-9, 2.0, 5.0, 500.0,
                                         steal=steal_samples(1_000_000_000))
    verdicts = {target: verdict for target, _, _, verdict in rel.verdicts([scenario])}
    assert verdicts['no gap above 5 periods'] is met
    assert verdicts['(outside host pauses) no gap above 5 periods'] is met
    assert scenario.stream['gaps_over'] == (0 if met else 1)
