r"""
Resuming a paused goal: a timed goal keeps its timing, an untimed one is re-timed.

A timed goal paused between waypoints :math:`k_0 - 1` and :math:`k_0` resumes (from rest)
with its remaining waypoints at

.. math::

    t_\text{resume} + (t_k - t_{k_0 - 1}), \qquad k \ge k_0,

i.e. the interrupted segment gets its full original duration :math:`T_0`, then the original
intervals follow; the given via velocities still hold there (an untimed goal's too, re-timed
by ``method``). A pause before a queued newer goal's switch time pauses that goal (all its
waypoints) and preempts the running one. A paused Cartesian goal resumes on its path: a
LIN from the held tool pose to the first pose not yet passed, then the rest as before. The
runner is driven alone (no rclpy context), stepped by the test like in test_node_concurrency;
one node test checks the resumed plan as the node reports and publishes it (the Cartesian
one: test_node_bad_input).
"""

import dataclasses
import re

from conftest import joint_goal, JOINTS, LIMITS
import numpy as np
from numpy.testing import assert_allclose
import pytest
from test_node_concurrency import states, step_to_rest
from traj_node.core.limits import check_limits
from traj_node.core.trajectory import Trajectory
from traj_node.ros import goal_runner

PERIOD = 1.0 / 200.0

# A timed quintic goal over all three joints: intervals 1.0, 0.6, 0.8, 1.0 s (all different,
# so a wrong T0 or interval shows), via velocities given, at rest at the end.
POSITIONS = np.array([[0.2, -0.1, 0.1], [0.4, -0.3, 0.3], [0.7, -0.4, 0.2], [0.9, -0.5, 0.0]])
VELOCITIES = np.array([[0.3, -0.3, 0.2], [0.4, -0.1, 0.0], [0.3, -0.1, -0.2], [0.0, 0.0, 0.0]])
TIMES = np.array([1.0, 1.6, 2.4, 3.4])


def make_config(**overrides):
    from rclpy.parameter import Parameter
    from traj_node.ros.parameters import make_config as config_from
    from traj_node.ros.parameters import PARAMETERS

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
    return goal_runner.JointGoal(np.array(positions, dtype=float),
                                 np.array(velocities, dtype=float), None,
                                 joint_names=tuple(JOINTS), times=np.array(times, dtype=float))


def run_until(runner, t):
    """Step the runner until its generator time reaches ``t``; the setpoints."""
    setpoints = []
    while runner.generator.time < t - 1e-9:
        setpoints.append(runner.step(0.0))
    return setpoints


def pause_at(runner, statuses, goal, t):
    """
    Start ``goal`` at rest, pause it at generator time ``t`` and step it to rest.

    Return the goal id and the held positions.
    """
    accepted = runner.submit_joint_goal(goal)
    assert accepted.state == 'accepted', accepted
    assert runner.last_trajectory.start_time == 0.0
    run_until(runner, t)
    assert runner.pause() == (True, f'pausing goal {accepted.goal_id}')
    return accepted.goal_id, step_to_rest(runner)


def passes(setpoints, times, positions, velocities):
    """
    Assert that the stream is at ``positions``/``velocities`` (M, n) at ``times`` (M,).

    Each time is a setpoint's time to 1e-9 (the timing is exact to the control period).
    """
    stamps = np.array([setpoint.time for setpoint in setpoints])
    for k, when in enumerate(times):
        i = int(np.argmin(np.abs(stamps - when)))
        assert abs(stamps[i] - when) < 1e-9, (k, when, stamps[i])
        assert_allclose(setpoints[i].positions, positions[k], atol=1e-9, rtol=0)
        assert_allclose(setpoints[i].velocities, velocities[k], atol=1e-9, rtol=0)


@pytest.mark.parametrize('paused_at, first', [
    (0.5, 0),   # in the first segment: T0 is its full 1.0 s (from the goal's start)
    (1.3, 1),   # between waypoints 0 and 1: T0 = 1.6 - 1.0
    (2.0, 2),   # between waypoints 1 and 2: T0 = 2.4 - 1.6
], ids=['first-segment', 'second-segment', 'third-segment'])
def test_a_timed_goal_resumes_its_interrupted_segment_then_its_intervals(paused_at, first):
    runner, statuses = make_runner()
    goal_id, held = pause_at(runner, statuses, timed_goal(), paused_at)
    assert statuses[-1].reason == f'{len(TIMES) - first} waypoint(s) remain'
    resumed_at = runner.generator.time
    before = TIMES[first - 1] if first else 0.0
    expected = TIMES[first:] - before   # T0, then T0 plus the original intervals
    assert_allclose(expected[0], [1.0, 0.6, 0.8][first], atol=1e-12)
    duration = expected[-1]

    assert runner.resume() == (True, f'resumed goal {goal_id} ({duration:.3f} s)')
    trajectory = runner.last_trajectory
    assert trajectory.method == 'quintic'   # timed_method, not method (ruckig)
    assert_allclose(trajectory.waypoint_times, np.r_[resumed_at, resumed_at + expected],
                    atol=1e-12, rtol=0)
    assert_allclose(trajectory(trajectory.start_time), held, atol=1e-12)
    check_limits(trajectory, runner.config.limits)
    resumed = [s for s in statuses if s.state == 'resumed']
    assert [(s.goal_id, s.duration) for s in resumed] == [(goal_id, pytest.approx(duration))]

    setpoints = run_until(runner, resumed_at + duration + 0.1)
    passes(setpoints, resumed_at + expected, POSITIONS[first:], VELOCITIES[first:])
    assert states(statuses, goal_id) == ['accepted', 'executing', 'paused', 'resumed',
                                         'executing', 'succeeded']
    assert_allclose(runner.generator.state.positions, POSITIONS[-1], atol=1e-9)


# j1 cruises at 0.9 rad/s through waypoints 0 and 1 (0.225 rad in 0.25 s), then stops at 0.7.
# Paused in mid-cruise at 0.3625, the jerk-limited brake comes to rest past waypoint 1: the
# restart must back up and reach 0.475 at 0.9 rad/s again within T0 = 0.25 s, far beyond
# the jerk limit (40 rad/s^3) of a standing start.
CRUISE = {'positions': [[0.25, 0.0, 0.0], [0.475, 0.0, 0.0], [0.7, 0.0, 0.0]],
          'velocities': [[0.9, 0.0, 0.0], [0.9, 0.0, 0.0], [0.0, 0.0, 0.0]],
          'times': [0.5, 0.75, 1.25]}


def test_a_resume_whose_timing_breaks_a_limit_is_refused_and_stays_paused_until_scaled():
    runner, statuses = make_runner(scale_infeasible_timing=False)
    goal_id, held = pause_at(runner, statuses, timed_goal(**CRUISE), 0.625)
    assert held[0] > CRUISE['positions'][1][0] + 0.02   # the brake overshot waypoint 1
    count = len(statuses)

    for _ in range(2):  # refused, still paused: it can be tried again
        success, message = runner.resume()
        assert not success
        assert message.startswith(f"cannot resume goal {goal_id}: jerk of joint 'j1' reaches ")
        assert message.endswith('limit is -40')
        assert runner.paused.goal_id == goal_id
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
    assert message == f'resumed goal {goal_id} ({0.75 * scale[0]:.3f} s)'
    sample = trajectory.sample(trajectory.waypoint_times[1:])
    assert_allclose(sample.positions, CRUISE['positions'][1:], atol=1e-9)
    assert_allclose(sample.velocities, CRUISE['velocities'][1:], atol=1e-9)  # kept
    run_until(runner, trajectory.end_time + 0.1)
    assert states(statuses, goal_id)[-3:] == ['resumed', 'executing', 'succeeded']
    assert_allclose(runner.generator.state.positions, CRUISE['positions'][-1], atol=1e-9)


def test_limits_lowered_while_paused_refuse_the_timed_resume_or_stretch_it():
    runner, statuses = make_runner()
    goal_id, held = pause_at(runner, statuses, timed_goal(), 1.3)
    # The resume at the goal's timing peaks at 1.45 rad/s^2 on j1 (limit 4); lower it to 1.
    slow = dict(LIMITS, max_acceleration=[1.0, 1.0, 1.0])
    runner.reconfigure(make_config(**slow))
    success, message = runner.resume()
    assert not success
    assert message.startswith(f"cannot resume goal {goal_id}: acceleration of joint 'j1' "
                              'reaches 1.45')
    assert message.endswith('limit is 1')
    assert runner.paused.goal_id == goal_id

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
    goal = goal_runner.JointGoal(POSITIONS[:3], joint_names=tuple(JOINTS))
    accepted = runner.submit_joint_goal(goal)
    passed = runner.last_trajectory.waypoint_times[1:]
    run_until(runner, 0.5 * (passed[0] + passed[1]))
    assert runner.pause()[0]
    step_to_rest(runner)
    assert statuses[-1].reason == '2 waypoint(s) remain'
    resumed_at = runner.generator.time

    assert runner.resume()[0]
    trajectory = runner.last_trajectory
    assert trajectory.method == 'ruckig'
    assert trajectory.start_time == resumed_at
    assert len(trajectory.waypoint_times) == 3
    assert_allclose(trajectory(trajectory.waypoint_times[1:]), POSITIONS[1:3], atol=1e-9)
    run_until(runner, trajectory.end_time + 0.1)
    assert states(statuses, accepted.goal_id)[-3:] == ['resumed', 'executing', 'succeeded']
    assert_allclose(runner.generator.state.positions, POSITIONS[2], atol=1e-9)


# An untimed goal with via velocities and accelerations (ruckig passes each exactly).
VIA_POSITIONS = np.array([[0.3, 0.2, 0.1], [0.6, 0.4, 0.2], [0.8, 0.5, 0.3]])
VIA_VELOCITIES = np.array([[0.5, 0.3, 0.2], [0.4, 0.2, 0.1], [0.0, 0.0, 0.0]])
VIA_ACCELERATIONS = np.array([[0.5, 0.2, -0.3], [-0.4, 0.1, 0.2], [0.0, 0.0, 0.0]])


def test_an_untimed_goal_resumes_with_its_given_via_velocities_and_accelerations():
    runner, statuses = make_runner()
    goal = goal_runner.JointGoal(VIA_POSITIONS, VIA_VELOCITIES, VIA_ACCELERATIONS,
                                 joint_names=tuple(JOINTS))
    accepted = runner.submit_joint_goal(goal)
    passed = runner.last_trajectory.waypoint_times[1:]
    run_until(runner, 0.5 * (passed[0] + passed[1]))   # between waypoints 0 and 1
    assert runner.pause()[0]
    step_to_rest(runner)
    paused = runner.paused
    assert paused.times is None
    assert_allclose(paused.velocities, VIA_VELOCITIES[1:], atol=0)
    assert_allclose(paused.accelerations, VIA_ACCELERATIONS[1:], atol=0)

    assert runner.resume()[0]
    trajectory = runner.last_trajectory
    assert trajectory.method == 'ruckig'   # timed by ``method`` again
    sample = trajectory.sample(trajectory.waypoint_times[1:])
    assert_allclose(sample.positions, VIA_POSITIONS[1:], atol=1e-9)
    assert_allclose(sample.velocities, VIA_VELOCITIES[1:], atol=1e-9)
    assert_allclose(sample.accelerations, VIA_ACCELERATIONS[1:], atol=1e-9)
    check_limits(trajectory, runner.config.limits)
    run_until(runner, trajectory.end_time + 0.1)
    assert states(statuses, accepted.goal_id)[-3:] == ['resumed', 'executing', 'succeeded']
    assert_allclose(runner.generator.state.positions, VIA_POSITIONS[-1], atol=1e-9)


# A newer goal B, accepted while A runs, waits in ``queued`` for its switch time.
NEWER_POSITIONS = np.array([[-0.2, 0.2, -0.1], [-0.5, 0.4, -0.3]])
NEWER_VELOCITIES = np.array([[-0.3, 0.2, -0.2], [0.0, 0.0, 0.0]])
NEWER_TIMES = np.array([1.2, 2.1])


@pytest.mark.parametrize('timed', [False, True], ids=['untimed', 'timed'])
def test_a_pause_before_a_queued_goals_switch_pauses_that_goal_and_preempts_the_running_one(
        timed):
    runner, statuses = make_runner()
    first = runner.submit_joint_goal(goal_runner.JointGoal(np.array([[0.8, -0.6, 0.5]]),
                                                           joint_names=tuple(JOINTS)))
    run_until(runner, 0.1)
    newer = runner.submit_joint_goal(goal_runner.JointGoal(
        NEWER_POSITIONS, NEWER_VELOCITIES, None, joint_names=tuple(JOINTS),
        times=NEWER_TIMES if timed else None))
    a, b = first.goal_id, newer.goal_id
    assert newer.state == 'accepted', newer
    assert runner.queued.goal_id == b and runner.active.goal_id == a   # before the switch

    assert runner.pause() == (True, f'pausing goal {b} (queued to take over; goal {a} '
                                    'preempted)')
    assert [(s.goal_id, s.state, s.reason) for s in statuses[-2:]] == [
        (a, 'preempted', f'goal {b} took over (paused before its switch time)'),
        (b, 'paused', '2 waypoint(s) remain')]
    paused = runner.paused   # all of B's waypoints; a timed one keeps its own times (T0 first)
    assert paused.goal_id == b
    assert_allclose(paused.positions, NEWER_POSITIONS, atol=0)
    assert_allclose(paused.velocities, NEWER_VELOCITIES, atol=0)
    if timed:
        assert_allclose(paused.times, NEWER_TIMES, atol=1e-12, rtol=0)
    else:
        assert paused.times is None
    step_to_rest(runner)
    resumed_at = runner.generator.time

    success, message = runner.resume()
    assert success and message.startswith(f'resumed goal {b} (')
    trajectory = runner.last_trajectory
    if timed:
        assert_allclose(trajectory.waypoint_times, np.r_[resumed_at, resumed_at + NEWER_TIMES],
                        atol=1e-12, rtol=0)
    sample = trajectory.sample(trajectory.waypoint_times[1:])
    assert_allclose(sample.positions, NEWER_POSITIONS, atol=1e-9)
    assert_allclose(sample.velocities, NEWER_VELOCITIES, atol=1e-9)
    check_limits(trajectory, runner.config.limits)
    run_until(runner, trajectory.end_time + 0.1)
    assert_allclose(runner.generator.state.positions, NEWER_POSITIONS[-1], atol=1e-9)
    assert states(statuses, a) == ['accepted', 'executing', 'preempted']
    assert states(statuses, b) == ['accepted', 'paused', 'resumed', 'executing', 'succeeded']


def test_node_resumes_a_timed_goal_with_its_timing_and_publishes_it(ros):
    from std_srvs.srv import SetBool
    from traj_node.ros.conversions import stamp_seconds

    ros.start_node(setpoint_type='joint_trajectory')
    goal = ros.next_status(ros.send(joint_goal(
        JOINTS, [[0.3, -0.2, 0.2], [0.6, -0.4, 0.4]], times=[1.5, 2.5])))
    assert goal['state'] == 'accepted', goal
    ros.wait_state(goal['goal_id'], 'executing')
    assert ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=True)).success
    paused = ros.wait_state(goal['goal_id'], 'paused')
    assert '2 waypoint(s) remain' in paused['reason']   # paused in the first (1.5 s) segment
    ros.spin_until(lambda: not ros.node.runner.moving, what='the pause to come to rest')
    published = len(ros.trajectories)

    response = ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=False))
    assert response.success, response.message
    assert response.message == f"resumed goal {goal['goal_id']} (2.500 s)"   # 1.5 + 1.0
    resumed = ros.wait_state(goal['goal_id'], 'resumed')
    ros.spin_until(lambda: len(ros.trajectories) > published, what='the resumed plan')
    assert stamp_seconds(ros.trajectories[-1].points[-1].time_from_start) == pytest.approx(
        2.5, abs=1e-9)
    assert float(resumed['duration']) == pytest.approx(2.5, abs=1e-6)
    ros.wait_state(goal['goal_id'], 'succeeded', timeout=5)


# -- Cartesian goals: resumed along the remaining path ------------------------------------------
# The planar 2R fixture (links 0.5 m, joints alpha/beta): three poses, the tool stopping at
# each (blend radius 0), so each pose is reached exactly at its planned time.
PLANAR_JOINTS = ['alpha', 'beta']
PLANAR_START = [0.3, 1.2]
PLANAR_GOALS = [[0.2, 1.4], [0.5, 1.0], [0.6, 0.9]]   # joint positions of the three poses


def planar_runner(chain, **overrides):
    """
    Build a runner on the planar arm and the ``plan_poses`` a node would give it.

    ``plan_poses`` uses the runner's current config each call; ``options`` takes extra keywords
    of plan_cartesian_goal.
    """
    from traj_node.cartesian.goal import plan_cartesian_goal

    runner, statuses = make_runner(
        joint_names=PLANAR_JOINTS, initial_positions=PLANAR_START, max_velocity=[2.0],
        max_acceleration=[8.0], max_jerk=[80.0], **overrides)
    options, calls = {}, []

    def plan_poses(config, positions, poses, resuming):
        calls.append((np.array(positions), len(poses), resuming))
        result = plan_cartesian_goal(
            chain, positions, poses, cartesian_limits=config.cartesian_limits,
            joint_limits=config.limits, period_s=config.period_s,
            blend_radius=config.blend_radius, time_law=config.cartesian_time_law,
            resuming=resuming, **options)
        return result.trajectory, result.pose_times

    return runner, statuses, plan_poses, options, calls


def planar_poses(chain):
    from traj_node.cartesian import poses

    return [poses.pose(chain.forward(np.array(q))) for q in PLANAR_GOALS]


def tip(chain, positions):
    """(T, 3) tool positions of joint positions (T, 2)."""
    return chain.forward(np.atleast_2d(positions))[:, :3, 3]


def start_and_pause_cartesian(chain, segment, **overrides):
    """
    Start a 3-pose Cartesian goal from rest, pause it and step it to rest.

    The pause is half-way through segment ``segment`` (0-based, segment k ends at pose k).
    """
    runner, statuses, plan_poses, options, calls = planar_runner(chain, **overrides)
    goals = planar_poses(chain)
    accepted = runner.submit_cartesian_goal('7', goals, plan_poses)
    assert accepted.state == 'accepted', accepted
    times = runner.active.waypoint_times
    assert len(times) == 3 and times[-1] == runner.last_trajectory.end_time
    # The planned pose times: the tool is at each pose then (it stops there).
    assert_allclose(tip(chain, runner.last_trajectory(times)), [g[0] for g in goals],
                    atol=1e-9, rtol=0)
    before = times[segment - 1] if segment else 0.0
    run_until(runner, 0.5 * (before + times[segment]))
    assert runner.pause() == (True, 'pausing goal 7')
    assert statuses[-1].reason == f'{3 - segment} waypoint(s) remain'
    held = step_to_rest(runner)
    return runner, statuses, plan_poses, options, calls, goals, held


@pytest.mark.parametrize('segment', [1, 2], ids=['second-segment', 'last-segment'])
def test_a_paused_cartesian_goal_resumes_on_a_line_then_through_the_remaining_poses(
        planar, segment):
    runner, statuses, _, _, calls, goals, held = start_and_pause_cartesian(planar, segment)
    remaining = goals[segment:]
    assert len(runner.paused.poses) == len(remaining)
    resumed_at = runner.generator.time

    success, message = runner.resume()
    assert success, message
    trajectory = runner.last_trajectory
    assert message == f'resumed goal 7 ({trajectory.duration:.3f} s)'
    assert trajectory.method == 'cartesian/quintic'
    assert trajectory.start_time == resumed_at
    assert_allclose(calls[-1][0], held, atol=0)          # planned from the held joint state
    assert calls[-1][1:] == (len(remaining), True)       # through what remains, resuming
    check_limits(trajectory, runner.config.limits)
    pose_times = runner.active.waypoint_times
    assert len(pose_times) == len(remaining)
    # Each remaining pose at its planned time (the last one at the end).
    assert_allclose(tip(planar, trajectory(pose_times)), [g[0] for g in remaining],
                    atol=1e-6, rtol=0)
    assert pose_times[-1] == trajectory.end_time

    setpoints = run_until(runner, trajectory.end_time + 0.1)
    assert_allclose(tip(planar, setpoints[-1].positions)[0], remaining[-1][0],
                    atol=1e-9, rtol=0)
    # From the held tool pose to the first remaining pose on a straight line (a joint-space
    # re-plan would bow off it by centimetres).
    start, end = tip(planar, held)[0], np.asarray(remaining[0][0])
    direction = (end - start) / np.linalg.norm(end - start)
    on_segment = [s.positions for s in setpoints if s.time <= pose_times[0] + 1e-9]
    assert len(on_segment) > 20
    offsets = tip(planar, on_segment) - start
    off_line = offsets - np.outer(offsets @ direction, direction)
    assert np.linalg.norm(off_line, axis=1).max() < 1e-6
    assert states(statuses, '7') == ['accepted', 'executing', 'paused', 'resumed',
                                     'executing', 'succeeded']
    resumed = next(s for s in statuses if s.state == 'resumed')
    assert resumed.duration == pytest.approx(trajectory.duration)


@pytest.mark.parametrize('case', ['singular', 'position-limit'])
def test_a_cartesian_resume_whose_path_cannot_be_planned_is_refused_and_stays_paused(
        planar, case):
    runner, statuses, _, options, _, goals, held = start_and_pause_cartesian(planar, 1)
    count, config = len(statuses), runner.config
    if case == 'singular':
        # Every sample then counts as singular: a KinematicsError from the real IK loop.
        options['singularity_threshold'] = 10.0
        reason = r'cannot resume goal 7: .*singular'
    else:
        # The remaining path needs beta down to 0.9 rad: a limit of 1.0 refuses it.
        runner.reconfigure(config.with_position_limits(np.array([[-3.0, 3.0], [1.0, 3.0]])))
        reason = (r"cannot resume goal 7: planned position of joint 'beta' reaches 0\.9 at "
                  r't = [0-9.]+ s: beyond its position limit 1$')
    for _ in range(2):   # refused, still paused: it can be tried again
        success, message = runner.resume()
        assert not success
        assert re.search(reason, message), message
        assert runner.paused.goal_id == '7' and len(runner.paused.poses) == 2
        assert len(statuses) == count   # neither rejected nor resumed
        assert_allclose(step_to_rest(runner), held, atol=0)   # nothing started

    options.clear()
    runner.reconfigure(config)
    assert runner.resume()[0]
    run_until(runner, runner.last_trajectory.end_time + 0.1)
    assert states(statuses, '7')[-3:] == ['resumed', 'executing', 'succeeded']
    assert_allclose(tip(planar, runner.generator.state.positions)[0], goals[-1][0],
                    atol=1e-9, rtol=0)


def test_a_pause_while_a_cartesian_resume_is_planned_drops_it_and_keeps_the_goal_paused(
        planar):
    import threading

    runner, statuses, plan_poses, _, _, goals, held = start_and_pause_cartesian(planar, 1)
    entered, release = threading.Event(), threading.Event()

    def blocking(config, positions, poses, resuming):
        entered.set()
        release.wait(10.0)
        return plan_poses(config, positions, poses, resuming)

    runner.paused = dataclasses.replace(runner.paused, plan_poses=blocking)
    result = []
    worker = threading.Thread(target=lambda: result.append(runner.resume()), daemon=True)
    worker.start()
    assert entered.wait(10.0)
    try:
        # Served while the resume is parked in its plan (outside the lock).
        assert runner.pause() == (True, 'goal 7 stays paused: its resume was being planned')
    finally:
        release.set()
    worker.join(10.0)
    assert result == [(False, 'cannot resume goal 7: pause requested while its resume was '
                              'being planned')]
    assert runner.paused.goal_id == '7' and len(runner.paused.poses) == 2
    assert_allclose(step_to_rest(runner), held, atol=0)   # nothing started
    assert states(statuses, '7') == ['accepted', 'executing', 'paused']
    assert runner.resume()[0]


def test_a_motion_from_rest_without_poses_is_still_not_resumed(planar):
    runner, statuses = make_runner()
    target = np.array([0.3, -0.2, 0.1])
    path = Trajectory.from_hermite(
        [0.0, 1.0], [[0.0, 0.0, 0.0], target], np.zeros((2, 3)), np.zeros((2, 3)),
        joint_names=JOINTS)
    assert runner.submit_from_rest('3', lambda rest: path).state == 'accepted'
    run_until(runner, 0.5)
    assert runner.pause()[0]
    step_to_rest(runner)
    assert runner.resume() == (False, 'cannot resume goal 3: a motion from rest without its '
                                      'poses is not re-planned; send it again (it starts from '
                                      'here)')
    assert runner.paused.goal_id == '3'


# -- plan_cartesian_goal(resuming=True): the start is a held pose near the path --------------
LIMITS_CARTESIAN = {'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
                    'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0}


def test_a_resume_held_at_its_next_pose_skips_it(planar):
    from traj_node.cartesian.goal import plan_cartesian_goal
    from traj_node.core.errors import InvalidInputError

    goals = planar_poses(planar)
    at_first = np.array(PLANAR_GOALS[0])
    with pytest.raises(InvalidInputError, match=r'segments\[0\]: the pose .* equals the '
                                                r'previous pose: the segment does not move'):
        plan_cartesian_goal(planar, at_first, goals, cartesian_limits=LIMITS_CARTESIAN)
    for offset in (0.0, 4e-7):   # held exactly at the pose, or a brake's hair short of it
        start = at_first + [offset, 0.0]
        result = plan_cartesian_goal(planar, start, goals, cartesian_limits=LIMITS_CARTESIAN,
                                     resuming=True)
        direct = plan_cartesian_goal(planar, start, goals[1:],
                                     cartesian_limits=LIMITS_CARTESIAN)
        assert result.pose_times[0] == 0.0   # skipped: reached at the start
        assert_allclose(result.pose_times[1:], direct.pose_times, atol=0)
        assert_allclose(result.trajectory.breaks, direct.trajectory.breaks, atol=0)
    # Nothing left (held at the last pose): one period at rest there.
    at_last = np.array(PLANAR_GOALS[-1])
    held = plan_cartesian_goal(planar, at_last, goals[-1:], cartesian_limits=LIMITS_CARTESIAN,
                               period_s=PERIOD, resuming=True)
    assert held.trajectory.duration == PERIOD and held.path_length == 0.0
    assert_allclose(held.trajectory.sample([0.0, PERIOD / 2, PERIOD]).positions,
                    [at_last] * 3, atol=0)
    assert_allclose(held.pose_times, [0.0])


def test_a_resume_inside_a_blend_zone_stops_at_that_corner_instead(planar):
    from traj_node.cartesian.goal import plan_cartesian_goal
    from traj_node.cartesian.paths import Line
    from traj_node.core.errors import InvalidInputError

    goals = planar_poses(planar)
    first = np.asarray(goals[0][0])
    # Held 5 mm before pose 0 on the line towards it, blend radius 2 cm: the corner's window
    # does not fit on that first LIN.
    start_tip = tip(planar, PLANAR_START)[0]
    near = first + 0.005 * (start_tip - first) / Line(start_tip, first).length
    from traj_node.cartesian.ik import planar_2r_ik

    q_near = planar_2r_ik(near[:1], near[1:2], 0.5, 0.5)[0]
    assert_allclose(tip(planar, q_near)[0], near, atol=1e-12)
    blended = {'cartesian_limits': LIMITS_CARTESIAN, 'blend_radius': 0.02}
    with pytest.raises(InvalidInputError, match='blend zones of its corners'):
        plan_cartesian_goal(planar, q_near, goals, **blended)
    result = plan_cartesian_goal(planar, q_near, goals, resuming=True, **blended)
    # Pose 0 unblended (reached exactly, at rest), pose 1 still blended (passed within 2 cm).
    tips = tip(planar, result.trajectory(result.pose_times))
    assert_allclose(tips[0], first, atol=1e-9)
    assert 1e-4 < np.linalg.norm(tips[1] - goals[1][0]) <= 0.02
    assert_allclose(tips[2], goals[2][0], atol=1e-9)
    assert_allclose(result.trajectory.at_time(result.pose_times[0])[1], 0.0, atol=1e-9)


def test_a_second_pause_while_the_first_brakes_changes_nothing():
    # The goal paused first stays the one to resume: the second pause finds no goal running
    # (a motion without a goal would be stopped, but this brake is the pause's own).
    from test_node_concurrency import make_runner

    runner, statuses = make_runner()
    first = runner.submit_joint_goal(goal_runner.JointGoal(
        np.array([[1.0, 1.0, 1.0]]), joint_names=tuple(JOINTS)))
    assert first.state == 'accepted', first
    for _ in range(60):
        runner.step(0.0)
    assert runner.pause() == (True, f'pausing goal {first.goal_id}')
    runner.step(0.0)
    assert runner.moving
    assert runner.pause() == (False, 'nothing to pause: no goal is running')
    while runner.moving:
        runner.step(0.0)
    ok, message = runner.resume()
    assert ok and message.startswith(f'resumed goal {first.goal_id}'), message


def tick_on_ros_clock(runner, until):
    """Step ``runner`` on a ROS clock 100 s ahead of its generator until ``until``."""
    setpoints = []
    while runner.generator.time < until - 1e-9:
        setpoints.append(runner.step(100.0 + runner.generator.time + PERIOD))
    return setpoints


@pytest.mark.parametrize('timed', [False, True], ids=['untimed', 'timed'])
@pytest.mark.parametrize('resume_at, starts_at', [
    (0.3, 1.0),   # before the stamp: the resume is scheduled for it
    (1.4, 1.4),   # after it: the resume starts at once
], ids=['before-the-stamp', 'after-the-stamp'])
def test_a_goal_paused_before_its_stamped_start_resumes_at_that_stamp(timed, resume_at,
                                                                      starts_at):
    runner, statuses = make_runner()
    tick_on_ros_clock(runner, 0.1)
    goal = timed_goal() if timed else dataclasses.replace(timed_goal(), times=None)
    accepted = runner.submit_joint_goal(dataclasses.replace(goal, start_stamp=101.0))
    assert accepted.state == 'accepted', accepted
    assert runner.last_trajectory.start_time == pytest.approx(1.0, abs=1e-9)
    tick_on_ros_clock(runner, 0.2)
    assert runner.pause() == (True, f'pausing goal {accepted.goal_id}')
    assert statuses[-1].reason == f'{len(POSITIONS)} waypoint(s) remain'
    held = tick_on_ros_clock(runner, resume_at)
    assert_allclose([s.positions for s in held], 0.0, atol=0)

    success, message = runner.resume()
    assert success, message
    trajectory = runner.last_trajectory
    assert trajectory.start_time == pytest.approx(starts_at, abs=1e-9)
    if timed:
        assert_allclose(trajectory.waypoint_times, np.r_[starts_at, starts_at + TIMES],
                        atol=1e-9, rtol=0)
    waiting = tick_on_ros_clock(runner, starts_at)
    assert_allclose([s.positions for s in waiting], 0.0, atol=0)
    end = trajectory.end_time + 0.1
    setpoints = tick_on_ros_clock(runner, end)
    assert_allclose(setpoints[-1].positions, POSITIONS[-1], atol=1e-9)
    assert states(statuses, accepted.goal_id) == ['accepted', 'paused', 'resumed',
                                                  'executing', 'succeeded']
