"""Resuming a paused goal: a timed goal keeps its timing, an untimed one is re-timed.

A timed goal paused between waypoints :math:`k_0 - 1` and :math:`k_0` resumes (from rest)
with its remaining waypoints at

.. math::

    t_\\text{resume} + (t_k - t_{k_0 - 1}), \\qquad k \\ge k_0,

i.e. the interrupted segment gets its full original duration :math:`T_0`, then the original
intervals follow; the given via velocities still hold there. The runner is driven alone (no
rclpy context), stepped by the test like in test_node_concurrency; one node test checks the
resumed plan as the node reports and publishes it.
"""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from traj_node.core.limits import check_limits
from traj_node.ros import goal_runner
from conftest import JOINTS, LIMITS, joint_goal
from test_node_concurrency import states, step_to_rest

PERIOD = 1.0 / 200.0

# A timed quintic goal over all three joints: intervals 1.0, 0.6, 0.8, 1.0 s (all different,
# so a wrong T0 or interval shows), via velocities given, at rest at the end.
POSITIONS = np.array([[0.2, -0.1, 0.1], [0.4, -0.3, 0.3], [0.7, -0.4, 0.2], [0.9, -0.5, 0.0]])
VELOCITIES = np.array([[0.3, -0.3, 0.2], [0.4, -0.1, 0.0], [0.3, -0.1, -0.2], [0.0, 0.0, 0.0]])
TIMES = np.array([1.0, 1.6, 2.4, 3.4])


def make_config(**overrides):
    from rclpy.parameter import Parameter

    from traj_node.ros.parameters import PARAMETERS, make_config as config_from

    values = {name: None if isinstance(default, Parameter.Type) else default
              for name, (default, *_rest) in PARAMETERS.items()}
    values.update(joint_names=JOINTS, control_rate=1.0 / PERIOD,
                  initial_positions=[0.0, 0.0, 0.0], **LIMITS)
    values.update(overrides)
    return config_from(values)


def make_runner(**overrides):
    statuses = []
    return goal_runner.GoalRunner(make_config(**overrides), statuses.append), statuses


def timed_goal(positions=POSITIONS, velocities=VELOCITIES, times=TIMES):
    return goal_runner.JointGoal(tuple(JOINTS), np.array(positions, dtype=float),
                                 np.array(velocities, dtype=float), None,
                                 np.array(times, dtype=float))


def run_until(runner, t):
    """Step the runner until its generator time reaches ``t``; the setpoints."""
    setpoints = []
    while runner.generator.time < t - 1e-9:
        setpoints.append(runner.step(0.0))
    return setpoints


def pause_at(runner, statuses, goal, t):
    """Start ``goal`` at rest, pause it at generator time ``t``, step it to rest; the goal id
    and the held positions."""
    accepted = runner.submit_joint_goal(goal)
    assert accepted.state == "accepted", accepted
    assert runner.last_trajectory.start_time == 0.0
    run_until(runner, t)
    assert runner.pause() == (True, f"pausing goal {accepted.goal_id}")
    return accepted.goal_id, step_to_rest(runner)


def passes(setpoints, times, positions, velocities):
    """The stream is at ``positions``/``velocities`` (M, n) at ``times`` (M,): each time is a
    setpoint's time to 1e-9 (the timing is exact to the control period)."""
    stamps = np.array([setpoint.time for setpoint in setpoints])
    for k, when in enumerate(times):
        i = int(np.argmin(np.abs(stamps - when)))
        assert abs(stamps[i] - when) < 1e-9, (k, when, stamps[i])
        assert_allclose(setpoints[i].positions, positions[k], atol=1e-9, rtol=0)
        assert_allclose(setpoints[i].velocities, velocities[k], atol=1e-9, rtol=0)


@pytest.mark.parametrize("paused_at, first", [
    (0.5, 0),   # in the first segment: T0 is its full 1.0 s (from the goal's start)
    (1.3, 1),   # between waypoints 0 and 1: T0 = 1.6 - 1.0
    (2.0, 2),   # between waypoints 1 and 2: T0 = 2.4 - 1.6
], ids=["first-segment", "second-segment", "third-segment"])
def test_a_timed_goal_resumes_its_interrupted_segment_then_its_intervals(paused_at, first):
    runner, statuses = make_runner()
    goal_id, held = pause_at(runner, statuses, timed_goal(), paused_at)
    assert statuses[-1].reason == f"{len(TIMES) - first} waypoint(s) remain"
    resumed_at = runner.generator.time
    before = TIMES[first - 1] if first else 0.0
    expected = TIMES[first:] - before   # T0, then T0 plus the original intervals
    assert_allclose(expected[0], [1.0, 0.6, 0.8][first], atol=1e-12)
    duration = expected[-1]

    assert runner.resume() == (True, f"resumed goal {goal_id} ({duration:.3f} s)")
    trajectory = runner.last_trajectory
    assert trajectory.method == "quintic"   # timed_method, not method (ruckig)
    assert_allclose(trajectory.waypoint_times, np.r_[resumed_at, resumed_at + expected],
                    atol=1e-12, rtol=0)
    assert_allclose(trajectory(trajectory.start_time), held, atol=1e-12)
    check_limits(trajectory, runner.config.limits)
    resumed = [s for s in statuses if s.state == "resumed"]
    assert [(s.goal_id, s.duration) for s in resumed] == [(goal_id, pytest.approx(duration))]

    setpoints = run_until(runner, resumed_at + duration + 0.1)
    passes(setpoints, resumed_at + expected, POSITIONS[first:], VELOCITIES[first:])
    assert states(statuses, goal_id) == ["accepted", "executing", "paused", "resumed",
                                         "executing", "succeeded"]
    assert_allclose(runner.generator.state.positions, POSITIONS[-1], atol=1e-9)


# j1 cruises at 0.9 rad/s through waypoints 0 and 1 (0.225 rad in 0.25 s), then stops at 0.7.
# Paused in mid-cruise at 0.3625, the jerk-limited brake comes to rest past waypoint 1: the
# restart must back up and reach 0.475 at 0.9 rad/s again within T0 = 0.25 s, far beyond
# the jerk limit (40 rad/s^3) of a standing start.
CRUISE = {"positions": [[0.25, 0.0, 0.0], [0.475, 0.0, 0.0], [0.7, 0.0, 0.0]],
          "velocities": [[0.9, 0.0, 0.0], [0.9, 0.0, 0.0], [0.0, 0.0, 0.0]],
          "times": [0.5, 0.75, 1.25]}


def test_a_resume_whose_timing_breaks_a_limit_is_refused_and_stays_paused_until_scaled():
    runner, statuses = make_runner(scale_infeasible_timing=False)
    goal_id, held = pause_at(runner, statuses, timed_goal(**CRUISE), 0.625)
    assert held[0] > CRUISE["positions"][1][0] + 0.02   # the brake overshot waypoint 1
    count = len(statuses)

    for _ in range(2):  # refused, still paused: it can be tried again
        success, message = runner.resume()
        assert not success
        assert message.startswith(f"cannot resume goal {goal_id}: jerk of joint 'j1' reaches ")
        assert message.endswith("limit is -40")
        assert runner.paused[0] == goal_id
        assert len(statuses) == count   # no status: the goal is neither rejected nor resumed
        assert_allclose(step_to_rest(runner), held, atol=0)   # nothing started

    runner.reconfigure(dataclasses.replace(runner.config, scale_infeasible_timing=True))
    resumed_at = runner.generator.time
    success, message = runner.resume()
    assert success, message
    trajectory = runner.last_trajectory
    check_limits(trajectory, runner.config.limits)
    # Stretched: both remaining times scaled by one factor > 1 (T0 = 0.25, then + 0.5 s).
    scale = (trajectory.waypoint_times[1:] - resumed_at) / [0.25, 0.75]
    assert scale[0] > 1.5
    assert_allclose(scale, scale[0], rtol=1e-12)
    assert message == f"resumed goal {goal_id} ({0.75 * scale[0]:.3f} s)"
    sample = trajectory.sample(trajectory.waypoint_times[1:])
    assert_allclose(sample.positions, CRUISE["positions"][1:], atol=1e-9)
    assert_allclose(sample.velocities, CRUISE["velocities"][1:], atol=1e-9)  # kept
    run_until(runner, trajectory.end_time + 0.1)
    assert states(statuses, goal_id)[-3:] == ["resumed", "executing", "succeeded"]
    assert_allclose(runner.generator.state.positions, CRUISE["positions"][-1], atol=1e-9)


def test_limits_lowered_while_paused_refuse_the_timed_resume_or_stretch_it():
    runner, statuses = make_runner()
    goal_id, held = pause_at(runner, statuses, timed_goal(), 1.3)
    # The resume at the goal's timing peaks at 1.45 rad/s^2 on j1 (limit 4); lower it to 1.
    slow = dict(LIMITS, max_acceleration=[1.0, 1.0, 1.0])
    runner.reconfigure(make_config(**slow))
    success, message = runner.resume()
    assert not success
    assert message.startswith(f"cannot resume goal {goal_id}: acceleration of joint 'j1' "
                              "reaches 1.45")
    assert message.endswith("limit is 1")
    assert runner.paused[0] == goal_id

    runner.reconfigure(make_config(**slow, scale_infeasible_timing=True))
    resumed_at = runner.generator.time
    assert runner.resume()[0]
    trajectory = runner.last_trajectory
    check_limits(trajectory, runner.config.limits)
    scale = (trajectory.waypoint_times[1:] - resumed_at) / (TIMES[1:] - TIMES[0])
    assert scale[0] > 1.0
    assert_allclose(scale, scale[0], rtol=1e-9)


def test_an_untimed_goal_still_resumes_through_its_remaining_waypoints_with_method():
    # Regression: re-timed by ``method`` (ruckig), through the positions only.
    runner, statuses = make_runner()
    goal = goal_runner.JointGoal(tuple(JOINTS), POSITIONS[:3])
    accepted = runner.submit_joint_goal(goal)
    passed = runner.last_trajectory.waypoint_times[1:]
    run_until(runner, 0.5 * (passed[0] + passed[1]))
    assert runner.pause()[0]
    step_to_rest(runner)
    assert statuses[-1].reason == "2 waypoint(s) remain"
    resumed_at = runner.generator.time

    assert runner.resume()[0]
    trajectory = runner.last_trajectory
    assert trajectory.method == "ruckig"
    assert trajectory.start_time == resumed_at
    assert len(trajectory.waypoint_times) == 3
    assert_allclose(trajectory(trajectory.waypoint_times[1:]), POSITIONS[1:3], atol=1e-9)
    run_until(runner, trajectory.end_time + 0.1)
    assert states(statuses, accepted.goal_id)[-3:] == ["resumed", "executing", "succeeded"]
    assert_allclose(runner.generator.state.positions, POSITIONS[2], atol=1e-9)


def test_node_resumes_a_timed_goal_with_its_timing_and_publishes_it(ros):
    from std_srvs.srv import SetBool

    from traj_node.ros.conversions import stamp_seconds

    ros.start_node(setpoint_type="joint_trajectory")
    goal = ros.next_status(ros.send(joint_goal(
        JOINTS, [[0.3, -0.2, 0.2], [0.6, -0.4, 0.4]], times=[1.5, 2.5])))
    assert goal["state"] == "accepted", goal
    ros.wait_state(goal["goal_id"], "executing")
    assert ros.call(SetBool, "traj_node/pause", SetBool.Request(data=True)).success
    paused = ros.wait_state(goal["goal_id"], "paused")
    assert "2 waypoint(s) remain" in paused["reason"]   # paused in the first (1.5 s) segment
    ros.spin_until(lambda: not ros.node.runner.moving, what="the pause to come to rest")
    published = len(ros.trajectories)

    response = ros.call(SetBool, "traj_node/pause", SetBool.Request(data=False))
    assert response.success, response.message
    assert response.message == f"resumed goal {goal['goal_id']} (2.500 s)"   # 1.5 + 1.0
    resumed = ros.wait_state(goal["goal_id"], "resumed")
    ros.spin_until(lambda: len(ros.trajectories) > published, what="the resumed plan")
    assert stamp_seconds(ros.trajectories[-1].points[-1].time_from_start) == pytest.approx(
        2.5, abs=1e-9)
    assert float(resumed["duration"]) == pytest.approx(2.5, abs=1e-6)
    ros.wait_state(goal["goal_id"], "succeeded", timeout=5)
