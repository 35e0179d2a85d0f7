"""Position limits hold for what is really played: a goal whose last point carries a velocity
is followed by a jerk-limited stop (the stream must come to rest), and that brake must stay
inside the joints' position limits too, not only the plan up to the target."""

import dataclasses

import numpy as np

from test_node_concurrency import make_runner, states
from traj_node.ros import goal_runner
from conftest import JOINTS


def runner_with_upper_limit(upper):
    runner, statuses = make_runner()
    limits = np.tile([-np.inf, np.inf], (len(JOINTS), 1))
    limits[0, 1] = upper
    runner.reconfigure(dataclasses.replace(runner.config, position_limits=limits))
    return runner, statuses


def goal_through(position, velocity):
    return goal_runner.JointGoal(tuple(JOINTS), np.array([[position, 0.0, 0.0]]),
                                 velocities=np.array([[velocity, 0.0, 0.0]]))


def test_a_goal_whose_final_stop_overshoots_the_position_limit_is_rejected():
    # j1 arrives at 0.9 with 0.8 rad/s: braking (a 4, j 40) carries it beyond 1.0.
    runner, statuses = runner_with_upper_limit(1.0)
    status = runner.submit_joint_goal(goal_through(0.9, 0.8))
    assert status.state == "rejected", status
    assert "planned position of joint 'j1' reaches" in status.reason
    assert "beyond its position limit 1" in status.reason
    assert not runner.moving
    # The same goal with room for the brake is accepted, and the whole stream stays inside.
    runner, statuses = runner_with_upper_limit(1.2)
    status = runner.submit_joint_goal(goal_through(0.9, 0.8))
    assert status.state == "accepted", status
    highest = 0.0
    for _ in range(2000):
        setpoint = runner.step(0.0)
        highest = max(highest, setpoint.positions[0])
        if "succeeded" in states(statuses, status.goal_id):
            break
    assert "succeeded" in states(statuses, status.goal_id)
    assert 1.0 < highest <= 1.2
