"""
Bad input never hurts.

Every bad goal is rejected with its reason while the running motion goes on untouched and
still ends at its own goal; the node stays up.
"""

import math
from pathlib import Path
import re
import time

from conftest import joint_goal, JOINTS
import numpy as np
from numpy.testing import assert_allclose

URDF = """<?xml version="1.0"?>
<robot name="three">
  <link name="base_link"/><link name="l1"/><link name="l2"/><link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-2.0" upper="2.0" effort="1" velocity="1.0"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="1" velocity="1.0"/></joint>
  <joint name="j3" type="continuous"><parent link="l2"/><child link="tool"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 0 1"/><limit effort="1" velocity="1.5"/></joint>
</robot>
"""
GOAL = [0.9, -0.9, 1.2]


def final_positions(ros):
    return np.array(ros.setpoints[-1].position)


def exactly(message):
    """Return a pattern for ``re.search`` that matches exactly ``message``."""
    return f'^{re.escape(message)}$'


def bad_stamps():
    """Goals whose stamps are outside builtin_interfaces' ranges, with their reasons."""
    def timed(**stamps):
        msg = joint_goal(JOINTS, [[0.1 * k] * 3 for k in range(1, 5)], times=[1, 2, 3, 4])
        for name, (sec, nanosec) in stamps.items():
            stamp = (msg.header.stamp if name == 'header'
                     else msg.points[int(name[1:])].time_from_start)
            stamp.sec, stamp.nanosec = sec, nanosec
        return msg

    return [
        (timed(p3=(3, 1_000_000_000)), exactly(
            'points[3].time_from_start.nanosec is 1000000000: must be < 1000000000')),
        (timed(header=(1, 1_000_000_000)), exactly(
            'header.stamp.nanosec is 1000000000: must be < 1000000000')),
        # -1 s + 1e9 ns (or any negative sec) is refused for its sec.
        (timed(p0=(-1, 999_999_999)), exactly(
            'points[0].time_from_start.sec is -1: must be >= 0')),
    ]


def bad_goals():
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    nan, inf = float('nan'), float('inf')
    huge = JointTrajectory(joint_names=JOINTS)
    huge.points = [JointTrajectoryPoint(positions=[0.0, 0.0, 0.0]) for _ in range(100_000)]
    some_velocities = joint_goal(JOINTS, [[0.1] * 3, [0.2] * 3])
    some_velocities.points[0].velocities = [0.0, 0.0, 0.0]
    return [
        (joint_goal(['j1', 'j9'], [[0.1, 0.2]]), "joint_names\\[1\\] 'j9' is not a joint of"),
        (joint_goal(['j1', 'j1'], [[0.1, 0.2]]), "joint_names has 'j1' twice"),
        (joint_goal(JOINTS, [[0.1, 0.2]]), 'points\\[0\\].positions has 2 values: expected 3'),
        (joint_goal(JOINTS, [[0.1, nan, 0.2]]), 'points\\[0\\].positions\\[1\\] is nan: must be'),
        (joint_goal(JOINTS, [[0.1, 0.2, inf]]), 'points\\[0\\].positions\\[2\\] is inf'),
        (joint_goal(JOINTS, [[0.1] * 3, [0.2] * 3], times=[1.0, 1.0]),
         'points\\[1\\].time_from_start is 1 s after 1 s: times must be strictly increasing'),
        (joint_goal(JOINTS, [[-1.9] * 3, [0.2] * 3], times=[0.0, 1.0]),
         'points\\[0\\] is at time_from_start 0 \\(the start state\\), but joint'),
        (joint_goal(JOINTS, [[0.1, 2.5, 0.0]]),
         "points\\[0\\] position of joint 'j2' is 2.5: beyond its position limits \\[-2, 2\\]"),
        (joint_goal(JOINTS, []), 'points is empty'),
        (joint_goal([], [[0.1]]), 'joint_names is empty'),
        (huge, 'points has 100000 points: at most max_goal_points = 10000'),
        (some_velocities, 'points\\[1\\].velocities is empty: give velocities for every point'),
        (joint_goal(JOINTS, [[0.1, 0.2, 0.3]], velocities=[[5.0, 0.0, 0.0]]),
         'velocit'),
        (joint_goal(JOINTS, [[0.1, 0.2, 0.3], [0.1, 1e5, 0.3]]), exactly(
            "points[1].positions[1] (joint 'j2') is 100000: |value| must be <= 10000")),
        *bad_stamps(),
    ]


def test_every_bad_goal_is_rejected_while_the_motion_continues(ros):
    ros.start_node(robot_description=URDF, max_velocity=None)
    assert_allclose(ros.node.config.limits.max_velocity, [1.0, 1.0, 1.5])  # from the URDF
    good = ros.next_status(ros.send(joint_goal(JOINTS, [GOAL])))
    assert good['state'] == 'accepted', good
    assert float(good['duration']) > 1.0
    cases = bad_goals()
    for msg, reason in cases:
        started = time.monotonic()
        verdict = ros.next_status(ros.send(msg))
        assert verdict['state'] == 'rejected', (reason, verdict)
        assert re.search(reason, verdict['reason']), (reason, verdict['reason'])
        if len(msg.points) > 1000:
            assert time.monotonic() - started < 3.0
    # The good goal was never preempted and ends where it should.
    ros.wait_state(good['goal_id'], 'succeeded', timeout=5)
    assert ros.states(good['goal_id']) == ['accepted', 'executing', 'succeeded']
    # The client may still hold a backlog of setpoints (the huge goal kept its executor busy).
    ros.spin_until(lambda: np.allclose(final_positions(ros), GOAL, atol=1e-9, rtol=0),
                   timeout=3, what=f'the stream to end at {GOAL}')
    ids = [s['goal_id'] for s in ros.statuses if s['state'] == 'rejected']
    assert len(set(ids)) == len(cases)  # one status per bad goal, none dropped


def test_a_goal_of_max_goal_points_points_is_accepted_one_more_is_rejected(ros):
    from std_srvs.srv import Trigger

    ros.start_node()
    count = ros.node.config.max_goal_points
    assert count == 10000
    # A slow half-cosine of 0.01 rad on j1 over 10 s (timed: the quintic plans it in < 1 s).
    positions = [[0.005 * (1 - math.cos(math.pi * (k + 1) / count)), 0.0, 0.0]
                 for k in range(count)]
    times = [1e-3 * (k + 1) for k in range(count)]
    verdict = ros.next_status(ros.send(joint_goal(JOINTS, positions, times=times)), timeout=10)
    assert verdict['state'] == 'accepted', verdict
    over = ros.next_status(ros.send(joint_goal(JOINTS, positions + [positions[-1]],
                                               times=times + [10.001])))
    assert over['state'] == 'rejected', over
    assert over['reason'] == 'points has 10001 points: at most max_goal_points = 10000'
    assert ros.call(Trigger, 'traj_node/stop', Trigger.Request()).success
    ros.wait_state(verdict['goal_id'], 'stopped')


def test_a_target_beyond_ruckigs_duration_limit_is_rejected_naming_joint_and_limit(ros):
    ros.start_node()
    # Within the position bound, but 9000 rad at 1 rad/s is beyond the 7600 s ruckig plans.
    verdict = ros.next_status(ros.send(joint_goal(JOINTS, [[9000.0, 0.5, 0.0]])))
    assert verdict['state'] == 'rejected', verdict
    assert verdict['reason'] == (
        'ruckig found no trajectory: it returned result code -101 (duration limit): the motion '
        "would last 9000.35 s, more than the 7600 s ruckig plans; joint 'j1' alone needs "
        '9000.35 s to move from 0 to 9000 at its velocity limit 1')
    # The goal a 1e5 rad target came in as is refused before any planning, naming its field.
    far = ros.next_status(ros.send(joint_goal(JOINTS, [[1e5, 0.5, 0.0]])))
    assert far['reason'] == "points[0].positions[0] (joint 'j1') is 100000: |value| must be " \
        '<= 10000'
    # And the node goes on planning.
    good = ros.next_status(ros.send(joint_goal(JOINTS, [[0.2, 0.0, 0.0]])))
    assert good['state'] == 'accepted', good
    ros.wait_state(good['goal_id'], 'succeeded')
    ros.wait_final([0.2, 0.0, 0.0])


def test_cartesian_goal_without_a_robot_model_is_rejected(ros):
    from geometry_msgs.msg import Pose, PoseArray

    ros.start_node()
    pub = ros.client.create_publisher(PoseArray, 'traj_node/cartesian_goal', 10)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, what='cartesian subscriber')
    before = len(ros.statuses)
    pub.publish(PoseArray(poses=[Pose()]))
    verdict = ros.next_status(before)
    assert verdict['state'] == 'rejected'
    assert 'cartesian goals need the parameters robot_description, base_link and tip_link' \
        in verdict['reason']


def planar_pose(alpha, beta):
    """Tip pose of the planar 2R fixture (links 0.5 m) as a geometry_msgs Pose."""
    from geometry_msgs.msg import Pose

    pose = Pose()
    pose.position.x = 0.5 * math.cos(alpha) + 0.5 * math.cos(alpha + beta)
    pose.position.y = 0.5 * math.sin(alpha) + 0.5 * math.sin(alpha + beta)
    pose.orientation.z = math.sin((alpha + beta) / 2)
    pose.orientation.w = math.cos((alpha + beta) / 2)
    return pose


def test_cartesian_goals_planned_through_the_chain_or_rejected_with_the_reason(ros):
    from geometry_msgs.msg import Pose, PoseArray

    urdf = (Path(__file__).parent.parent / 'urdf' / 'planar_2r.urdf').read_text()
    ros.start_node(joint_names=['alpha', 'beta'], initial_positions=[0.3, 1.2],
                   max_velocity=[2.0], max_acceleration=[8.0], max_jerk=[80.0],
                   robot_description=urdf, base_link='base_link', tip_link='tool')
    pub = ros.client.create_publisher(PoseArray, 'traj_node/cartesian_goal', 10)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, what='cartesian subscriber')

    def send(poses, frame='base_link'):
        msg = PoseArray(poses=poses)
        msg.header.frame_id = frame
        before = len(ros.statuses)
        pub.publish(msg)
        return ros.next_status(before)

    wrong_frame = send([planar_pose(0.5, 1.0)], frame='world')
    assert "header.frame_id is 'world': cartesian goals must be given in base_link" \
        in wrong_frame['reason']
    far = Pose()
    far.position.x, far.orientation.w = 3.0, 1.0
    unreachable = send([far])
    assert unreachable['state'] == 'rejected'
    assert 'sample' in unreachable['reason'], unreachable

    good = send([planar_pose(0.5, 1.0)])
    assert good['state'] == 'accepted', good
    ros.wait_state(good['goal_id'], 'executing')
    # While it moves: an unreachable goal is rejected with the sample and pose, and the motion
    # goes on to its own end untouched.
    start = len(ros.setpoints)
    while_moving = send([far])
    assert while_moving['state'] == 'rejected', while_moving
    # Toward a point out of reach the arm first straightens: reported as whichever kinematic
    # failure comes first along the line (unreachable, singular or an IK branch flip).
    assert 'sample' in while_moving['reason'] and 'position [' in while_moving['reason']
    assert any(kind in while_moving['reason']
               for kind in ('unreachable', 'singular', 'flips the IK branch')), while_moving
    ros.wait_state(good['goal_id'], 'succeeded', timeout=8)
    ros.spin_until(lambda: np.allclose(final_positions(ros), [0.5, 1.0], atol=1e-4, rtol=0),
                   timeout=3, what='the stream to end at the IK solution')
    assert ros.states(good['goal_id']) == ['accepted', 'executing', 'succeeded']

    # A paused Cartesian goal resumes on its path: a LIN from where it came to rest to its pose
    # (asked for at once: planned from where the pause's brake comes to rest), published.
    from std_srvs.srv import SetBool

    paused = send([planar_pose(0.1, 1.5)])
    ros.wait_state(paused['goal_id'], 'executing')
    published = len(ros.trajectories)
    assert ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=True)).success
    resumed = ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=False))
    assert resumed.success, resumed.message
    assert resumed.message.startswith(f"resumed goal {paused['goal_id']} (")
    ros.spin_until(lambda: len(ros.trajectories) > published, what='the resumed plan')
    ros.wait_state(paused['goal_id'], 'succeeded', timeout=8)
    ros.spin_until(lambda: np.allclose(final_positions(ros), [0.1, 1.5], atol=1e-4, rtol=0),
                   timeout=3, what="the stream to end at the paused goal's IK solution")
    assert ros.states(paused['goal_id']) == ['accepted', 'executing', 'paused', 'resumed',
                                             'executing', 'succeeded']
    start = len(ros.setpoints)

    # A reachable goal during motion takes over: jerk-limited stop, then the line from there.
    third = send([planar_pose(0.2, 1.4)])
    assert third['state'] == 'accepted', third
    ros.wait_state(third['goal_id'], 'executing')
    fourth = send([planar_pose(0.6, 0.9)])
    assert fourth['state'] == 'accepted', fourth
    ros.wait_state(third['goal_id'], 'preempted')
    ros.wait_state(fourth['goal_id'], 'succeeded', timeout=10)
    ros.spin_until(lambda: np.allclose(final_positions(ros), [0.6, 0.9], atol=1e-4, rtol=0),
                   timeout=3, what='the stream to end at the second IK solution')
    positions = np.array([m.position for m in ros.setpoints[start:]])
    velocities = np.array([m.velocity for m in ros.setpoints[start:]])
    # Each setpoint is stamped with the time it is for: steps within the limits over that time
    # (one period, or whole periods after a skipped deadline).
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                       for m in ros.setpoints[start:]])
    period = 1.0 / 200.0
    dt = np.maximum(np.round(np.diff(stamps) / period), 1.0)[:, None] * period
    assert (np.abs(np.diff(positions, axis=0)) <= 2.0 * dt * 1.02 + 1e-9).all()
    assert (np.abs(np.diff(velocities, axis=0)) <= 8.0 * dt * 1.02 + 1e-9).all()
