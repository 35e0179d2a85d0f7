"""
use_sim_time: the stream ticks on /clock published by the test.

A paused clock pauses it, and a jump backwards resets the grid while the motion stays
continuous.
"""

import time

from conftest import joint_goal, JOINTS, LIMITS
import numpy as np
from numpy.testing import assert_allclose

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

    def run(self, seconds):
        """
        Advance by ``seconds`` of simulated time, no faster than wall time.

        Each step is published at its own wall deadline, and the executor is spun until then:
        a spin returns at once when a callback is ready, and a clock published back to back
        would run many times faster than the stream polls it (on a loaded machine, fewer
        setpoints, each covering several periods).
        """
        from traj_node.ros.conversions import seconds_to_time

        start = time.monotonic()
        for k in range(1, int(round(seconds / STEP)) + 1):
            self.time += STEP
            self.publisher.publish(self.Clock(clock=seconds_to_time(self.time)))
            deadline = start + k * STEP
            while (left := deadline - time.monotonic()) > 0:
                self.ros.executor.spin_once(timeout_sec=left)
        self.ros.spin_for(0.1)  # let the last ticks arrive

    def jump(self, to):
        self.time = to - STEP


def test_the_stream_ticks_on_clock_pauses_with_it_and_resets_on_a_jump_back(ros):
    from rclpy.parameter import Parameter
    from traj_node.ros.node import TrajNode

    node = TrajNode(context=ros.context, namespace=ros.namespace, parameter_overrides=[
        Parameter(name, value=value) for name, value in dict(
            joint_names=JOINTS, initial_positions=[0.0, 0.0, 0.0], control_rate=200.0,
            setpoint_type='joint_trajectory', use_sim_time=True, **LIMITS).items()])
    ros.node = ros.add(node)
    ros.record(node.writer.message_type, wait_setpoints=False)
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
