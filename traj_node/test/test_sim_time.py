"""
use_sim_time: the stream ticks on /clock published by the test.

A paused clock pauses it, and a jump backwards resets the grid while the motion stays
continuous. /diagnostics measures the stream on simulated time.
"""

import threading
import time
from types import SimpleNamespace

from conftest import joint_goal, JOINTS, LIMITS
import numpy as np
from numpy.testing import assert_allclose
import pytest
from test_streamer import wait_for

PERIOD = 1.0 / 200.0
STEP = 0.001  # s of simulated time per /clock message
JUMP_LATENCY_S = 0.1  # bound on the first stamp after the jump back to 50 s, past 50 s


def stamp_of(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class SimClock:
    """Publishes /clock from the test, one STEP per message."""

    def __init__(self, ros, start):
        from rosgraph_msgs.msg import Clock

        self.ros, self.time, self.Clock = ros, start, Clock
        self.publisher = ros.client.create_publisher(Clock, '/clock', 10)
        ros.spin_until(lambda: self.publisher.get_subscription_count() > 0, what='/clock sub')

    def run(self, seconds, speed=1.0, until=None):
        """
        Advance by ``seconds`` of simulated time at ``speed`` x wall time (at most 1).

        With ``until``, stop as soon as ``until()`` is true instead (it must become true
        within ``seconds`` of simulated time, or an AssertionError says it did not).

        Each step is published at its own wall deadline, and the executor is spun until then:
        a spin returns at once when a callback is ready, and a clock published back to back
        would run many times faster than the stream polls it (on a loaded machine, fewer
        setpoints, each covering several periods).
        """
        from traj_node.ros.conversions import seconds_to_time

        start = time.monotonic()
        step = STEP * speed
        for k in range(1, int(round(seconds / step)) + 1):
            self.time += step
            self.publisher.publish(self.Clock(clock=seconds_to_time(self.time)))
            deadline = start + k * STEP
            while (left := deadline - time.monotonic()) > 0:
                self.ros.executor.spin_once(timeout_sec=left)
            if until is not None and until():
                return
        if until is not None:
            raise AssertionError(f'not done within {seconds} s of simulated time')
        self.ros.spin_for(0.1)  # let the last ticks arrive

    def jump(self, to):
        self.time = to - STEP


def start_sim_time_node(ros):
    """Start the node under test at 200 Hz on simulated time, recording its setpoints."""
    from rclpy.parameter import Parameter
    from traj_node.ros.node import TrajNode

    node = TrajNode(context=ros.context, namespace=ros.namespace, parameter_overrides=[
        Parameter(name, value=value) for name, value in dict(
            joint_names=JOINTS, initial_positions=[0.0, 0.0, 0.0], control_rate=200.0,
            setpoint_type='joint_trajectory', use_sim_time=True, **LIMITS).items()])
    ros.node = ros.add(node)
    ros.record(node.writer.message_type, wait_setpoints=False)
    return node


def test_the_stream_ticks_on_clock_pauses_with_it_and_resets_on_a_jump_back(ros):
    start_sim_time_node(ros)
    ros.spin_for(0.3)
    assert ros.setpoints == []  # no /clock yet: nothing streamed
    clock = SimClock(ros, 100.0)
    clock.run(0.5)
    stamps = np.array([stamp_of(m) for m in ros.setpoints])
    # One setpoint per period of simulated time, stamped on the grid within the clock's span.
    assert len(stamps) > 0.5 * 0.5 / PERIOD
    assert 100.0 <= stamps[0] and stamps[-1] <= clock.time + 1e-9
    steps = np.diff(stamps) / PERIOD
    assert_allclose(steps, np.round(steps), atol=1e-6)
    assert (np.round(steps) >= 1).all()

    # Paused: no /clock for 0.4 s of wall time, no setpoint.
    count = len(ros.setpoints)
    ros.spin_for(0.4)
    assert len(ros.setpoints) == count
    # Resumed: the next setpoint is one period on, not a burst for the wall time that passed.
    last = stamp_of(ros.setpoints[-1])
    accepted = ros.next_status(ros.send(joint_goal(JOINTS, [[0.5, -0.5, 0.6]])), timeout=15)
    assert accepted['state'] == 'accepted', accepted  # planned while the clock stood still
    count = len(ros.setpoints)
    clock.run(0.3)
    after = np.array([stamp_of(m) for m in ros.setpoints[count:]])
    assert after[0] - last < 2 * PERIOD + 1e-9
    assert len(after) <= 0.3 / PERIOD + 1

    # A jump backwards (a simulation reset) while the goal moves: a new grid from the new
    # time, and no jump in the commanded motion.
    before_jump = len(ros.setpoints)
    clock.jump(50.0)
    clock.run(0.3)
    jumped = ros.setpoints[before_jump:]
    # The new grid starts one period after the first time the node reads after the jump:
    # 50.0 plus its /clock latency (a few ms; up to tens on a loaded machine), far below the
    # 100.8 s of the old grid, which a stream that did not reset would wait for.
    assert jumped and 50.0 + PERIOD - 1e-9 <= stamp_of(jumped[0]) <= 50.0 + JUMP_LATENCY_S
    new = np.array([stamp_of(m) for m in jumped])
    steps = np.diff(new) / PERIOD
    assert_allclose(steps, np.round(steps), atol=1e-6)  # on the new grid
    assert (np.round(steps) >= 1).all()
    points = [m.points[0] for m in ros.setpoints[count:]]
    positions = np.array([p.positions for p in points])
    velocities = np.array([p.velocities for p in points])
    assert np.abs(velocities).max() > 0.1  # the goal was moving across the jump
    # Each step stays within the limits over the simulated periods between the setpoints
    # (across the jump: one tick).
    all_stamps = np.array([stamp_of(m) for m in ros.setpoints[count:]])
    periods = np.where(np.diff(all_stamps) > 0, np.round(np.diff(all_stamps) / PERIOD), 1.0)
    bound = np.array(LIMITS['max_velocity']) * PERIOD * np.maximum(periods, 1.0)[:, None]
    assert (np.abs(np.diff(positions, axis=0)) <= bound * 1.02 + 1e-9).all()


class FakeClock:
    """An rclpy Clock stand-in whose time the test sets (s)."""

    def __init__(self):
        self.time = 0.0

    def now(self):
        return SimpleNamespace(nanoseconds=round(self.time * 1e9))


def test_the_stream_clock_counts_simulated_time_lived_and_only_published_setpoints():
    from traj_node.ros.sim_time import ClockStreamer

    clock, deadlines = FakeClock(), []
    publish = threading.Event()
    publish.set()

    def tick():
        deadlines.append(streamer.deadline)
        if len(deadlines) == 2:
            raise RuntimeError('boom')  # published nothing
        return publish.is_set()

    streamer = ClockStreamer(PERIOD, tick, clock, on_error=lambda error: None)
    streamer.start()
    try:
        assert streamer.clock_s() == 0.0 and streamer.start_s == 0.0  # no /clock yet
        clock.time = 100.0
        assert wait_for(lambda: streamer._origin is not None)
        clock.time = 100.0 + 3 * PERIOD  # three periods: one tick for them (tick 1)
        assert wait_for(lambda: streamer.ticks == 1)
        clock.time = 100.0 + 4 * PERIOD  # tick 2 raises
        assert wait_for(lambda: streamer.ticks == 2)
        assert (streamer.setpoints, streamer.setpoint_s) == (1, pytest.approx(3 * PERIOD))
        assert streamer.clock_s() == pytest.approx(4 * PERIOD)
        # A jump back to 50 s: the stream's clock goes on from where it was.
        clock.time = 50.0
        assert wait_for(lambda: streamer.resets == 1)
        assert streamer.clock_s() == pytest.approx(4 * PERIOD)
        clock.time = 50.0 + PERIOD  # tick 3 publishes
        assert wait_for(lambda: streamer.ticks == 3)
        assert (streamer.setpoints, streamer.setpoint_s) == (2, pytest.approx(5 * PERIOD))
        publish.clear()  # nothing to publish from now on: the last setpoint stays
        clock.time = 50.0 + 2 * PERIOD
        assert wait_for(lambda: streamer.ticks == 4)
        assert (streamer.setpoints, streamer.setpoint_s) == (2, pytest.approx(5 * PERIOD))
        assert streamer.clock_s() == pytest.approx(6 * PERIOD)
    finally:
        streamer.stop()
    assert deadlines == pytest.approx([100.0 + 3 * PERIOD, 100.0 + 4 * PERIOD,
                                       50.0 + PERIOD, 50.0 + 2 * PERIOD])


def stream_status(msg):
    status = next(s for s in msg.status if s.name.endswith(': setpoint stream'))
    return status, {kv.key: kv.value for kv in status.values}


def diagnostics_of(ros, node):
    """Return the list that ``(arrival time, DiagnosticArray)`` of ``node``'s reports fill."""
    from diagnostic_msgs.msg import DiagnosticArray

    reports = []
    ros.client.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: reports.append(
        (time.monotonic(), msg)) if msg.status and msg.status[0].hardware_id
        == node.get_fully_qualified_name() else None, 10)
    return reports


def test_diagnostics_measure_the_stream_on_simulated_time(ros):
    """
    Check /diagnostics on a simulation at half real time, and while it stands still.

    The rate is in setpoints per second of simulated time and the time since the last
    setpoint in simulated time too, so a stream at control_rate of its clock is OK whatever
    the wall time and the simulated time read, and a paused simulation is no stall.
    """
    node = start_sim_time_node(ros)
    reports = diagnostics_of(ros, node)
    clock = SimClock(ros, 100.0)
    started = time.monotonic()

    def later(after, count=1):
        return len([t for t, _ in reports if t > after]) >= count

    # Two reports whose window lies within the run (the first starts over 1 s in).
    clock.run(4.0, speed=0.5, until=lambda: later(started + 1.1, 2))
    for _, msg in [(t, m) for t, m in reports if t > started + 1.1][:2]:
        status, values = stream_status(msg)
        rate, since = float(values['achieved rate (Hz)']), float(
            values['time since last setpoint (s)'])
        assert rate == pytest.approx(200.0, rel=0.1), values
        assert since < 0.25, values
        assert status.level == (b'\x00' if rate >= 0.95 * 200.0 else b'\x01'), values
    # Paused: no /clock for a report's whole window. No setpoint is due, so none is missed.
    paused = time.monotonic()
    ros.spin_until(lambda: later(paused + 1.1), timeout=3, what='a report while paused')
    status, values = stream_status([m for t, m in reports if t > paused + 1.1][0])
    assert status.level == b'\x00' and status.message.startswith('streaming'), values


def test_a_paused_simulation_ages_no_joint_states(ros):
    """
    Check that joint_states age in simulated time: /diagnostics calls them fresh while paused.

    A reading arrives, then the simulation pauses (no /clock, no joint_states) for more than
    the 0.5 s a reading stays fresh, of wall time: it is still as old as the simulated time
    since it came, about 0, as the stream, the tolerance checks and the start state see it.
    """
    from conftest import publish_reading
    from sensor_msgs.msg import JointState

    node = start_sim_time_node(ros)
    reports = diagnostics_of(ros, node)
    clock = SimClock(ros, 100.0)
    clock.run(0.1)
    driver = ros.client.create_publisher(JointState, 'joint_states', 10)
    publish_reading(ros, driver, JOINTS, [0.0, 0.0, 0.0])
    clock.run(0.1)
    paused = time.monotonic()
    ros.spin_until(lambda: any(t > paused + 1.5 for t, _ in reports), timeout=4,
                   what='a report 1.5 s into the pause')
    msg = next(m for t, m in reports if t > paused + 1.5)
    status = next(s for s in msg.status if s.name.endswith(': joint_states'))
    values = {kv.key: kv.value for kv in status.values}
    assert (status.level, status.message) == (b'\x00', 'fresh'), values
    assert float(values['age (s)']) < 0.2, values
