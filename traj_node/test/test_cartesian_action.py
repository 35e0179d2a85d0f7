"""
Cartesian action and service through real clients, on the planar 2R arm.

``~/execute_cartesian`` and ``~/plan_cartesian`` through a real ActionClient and service
client, on the planar 2R arm (urdf/planar_2r.urdf: joints alpha, beta; tip tool): success with
feedback over LIN and CIRC segments, every rejection of the goal callback, kinematic and
joint-limit failures with their codes, sample and pose, cancel, preemption by a joint goal with
a continuous stream, and planning without moving.
"""

import math
from pathlib import Path

from conftest import joint_goal, publish_reading, send_msg_examples
import numpy as np
import pytest

interfaces = pytest.importorskip('traj_node_interfaces.action')
from traj_node_interfaces.action import ExecuteCartesian  # noqa: E402
from traj_node_interfaces.msg import CartesianSegment  # noqa: E402
from traj_node_interfaces.srv import PlanCartesian  # noqa: E402

Result = ExecuteCartesian.Result
URDF = (Path(__file__).parent.parent / 'urdf' / 'planar_2r.urdf').read_text()
START = [0.3, 1.2]
PLANAR = {'joint_names': ['alpha', 'beta'], 'initial_positions': START,
          'max_velocity': [2.0], 'max_acceleration': [8.0], 'max_jerk': [80.0],
          'robot_description': URDF, 'base_link': 'base_link', 'tip_link': 'tool',
          'setpoint_type': 'joint_trajectory', 'max_linear_velocity': 0.5,
          'max_linear_acceleration': 2.0}
PERIOD = 1.0 / 200.0  # conftest's control_rate
CENTRE = (0.5, 0.3)   # of the arcs below, radius 0.15


def tip(alpha, beta):
    """(x, y, quaternion x y z w) of the tool at joint angles (links 0.5 m)."""
    return (0.5 * math.cos(alpha) + 0.5 * math.cos(alpha + beta),
            0.5 * math.sin(alpha) + 0.5 * math.sin(alpha + beta),
            (0.0, 0.0, math.sin((alpha + beta) / 2), math.cos((alpha + beta) / 2)))


def segment(kind, x, y, z=0.0, orientation=(0.0, 0.0, 0.0, 0.0), circ=None, axis=None,
            blend=0.0):
    s = CartesianSegment(type=kind, blend_radius=blend)
    s.pose.position.x, s.pose.position.y, s.pose.position.z = x, y, z
    o = s.pose.orientation
    o.x, o.y, o.z, o.w = orientation
    if circ is not None:
        s.circ_point.x, s.circ_point.y, s.circ_point.z = circ
    if axis is not None:
        s.circ_axis.x, s.circ_axis.y, s.circ_axis.z = axis
    return s


def final_pose():
    x, y, q = tip(-0.2, 1.9)
    return x, y, q


def four_segments():
    """
    Return the four segments LIN, CIRC_INTERIM, CIRC_CENTER and LIN.

    LIN to the arc's start, CIRC_INTERIM half way round, CIRC_CENTER a quarter further,
    LIN to a pose of the arm (its orientation given).
    """
    cx, cy = CENTRE
    x, y, q = final_pose()
    return [segment(CartesianSegment.LIN, cx + 0.15, cy),
            segment(CartesianSegment.CIRC_INTERIM, cx - 0.15, cy, circ=(cx, cy + 0.15, 0.0)),
            segment(CartesianSegment.CIRC_CENTER, cx, cy - 0.15, circ=(cx, cy, 0.0),
                    axis=(0.0, 0.0, 1.0)),
            segment(CartesianSegment.LIN, x, y, orientation=q)]


def goal(segments, **fields):
    msg = ExecuteCartesian.Goal(segments=segments)
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def plan_request(segments, start=None, **fields):
    from sensor_msgs.msg import JointState

    request = PlanCartesian.Request(segments=segments)
    if start is not None:
        request.start = JointState(name=list(start), position=list(start.values()))
    for name, value in fields.items():
        setattr(request, name, value)
    return request


def forward(positions):
    """Tool (x, y) of the planar arm at (alpha, beta)."""
    a, b = positions
    return np.array([0.5 * math.cos(a) + 0.5 * math.cos(a + b),
                     0.5 * math.sin(a) + 0.5 * math.sin(a + b)])


class Harness:
    """The node under test with an ActionClient on its ``execute_cartesian`` action."""

    def __init__(self, ros, **parameters):
        from rclpy.action import ActionClient

        self.ros = ros
        ros.start_node(**{**PLANAR, **parameters})
        self.client = ActionClient(ros.client, ExecuteCartesian, 'traj_node/execute_cartesian')
        ros.spin_until(self.client.server_is_ready, what='the action server')
        self.feedback = []

    def send(self, msg):
        future = self.client.send_goal_async(msg, feedback_callback=self.feedback.append)
        self.ros.spin_until(future.done, what='the goal response')
        return future.result()

    def result(self, handle, timeout=30.0):
        future = handle.get_result_async()
        self.ros.spin_until(future.done, timeout, what='the action result')
        return future.result()

    def positions(self):
        return np.array([m.points[0].positions for m in self.ros.setpoints])


def assert_continuous(ros, limits=(2.0, 8.0, 80.0), slack=1.02, period=PERIOD):
    """Consecutive setpoints differ by at most limit x the time between them."""
    from traj_node.ros.conversions import stamp_seconds

    stamps = np.array([stamp_seconds(m.header.stamp) for m in ros.setpoints])
    periods = np.maximum(np.round(np.diff(stamps) / period), 1.0)[:, None]
    for field, limit in zip(('positions', 'velocities', 'accelerations'), limits):
        values = np.array([getattr(m.points[0], field) for m in ros.setpoints])
        steps = np.abs(np.diff(values, axis=0))
        assert (steps <= limit * period * periods * slack + 1e-9).all(), (
            f'{field} jump by {steps.max(axis=0)}')


def test_the_interfaces_have_the_documented_fields_and_codes():
    assert ExecuteCartesian.Goal.get_fields_and_field_types() == {
        'frame_id': 'string', 'segments': 'sequence<traj_node_interfaces/CartesianSegment>',
        'time_law': 'string', 'velocity_scaling': 'double', 'acceleration_scaling': 'double'}
    assert (Result.SUCCESSFUL, Result.INVALID, Result.UNREACHABLE, Result.SINGULAR,
            Result.BRANCH_FLIP, Result.JOINT_LIMIT, Result.CANCELED, Result.PREEMPTED,
            Result.ABORTED) == (0, -1, -2, -3, -4, -5, -6, -7, -8)
    assert (CartesianSegment.LIN, CartesianSegment.CIRC_INTERIM,
            CartesianSegment.CIRC_CENTER) == (0, 1, 2)


def test_lin_and_circ_segments_succeed_with_feedback_ending_at_the_goal_pose(ros):
    from action_msgs.msg import GoalStatus

    h = Harness(ros)
    handle = h.send(goal(four_segments(), frame_id='base_link'))
    assert handle.accepted
    done = h.result(handle)
    assert done.status == GoalStatus.STATUS_SUCCEEDED, done.result.error_string
    assert (done.result.error_code, done.result.error_string,
            done.result.sample_index) == (Result.SUCCESSFUL, 'succeeded', -1)
    assert len(h.feedback) > 10
    indices = [f.feedback.segment_index for f in h.feedback]
    fractions = [f.feedback.fraction for f in h.feedback]
    assert indices == sorted(indices) and indices[0] == 0 and indices[-1] == 3
    assert set(indices) == {0, 1, 2, 3}
    assert fractions == sorted(fractions) and 0.0 <= fractions[0] < 0.1
    assert 0.9 < fractions[-1] <= 1.0
    # On the arcs the tool is 0.15 from their centre (FK of the commanded joints).
    for f in h.feedback:
        p = f.feedback.tool_pose.position
        if f.feedback.segment_index in (1, 2):
            assert abs(math.hypot(p.x - CENTRE[0], p.y - CENTRE[1]) - 0.15) < 1e-3, p
    x, y, q = final_pose()
    # Setpoints may still be queued for the client: spin until the last one is at the pose.
    ros.spin_until(lambda: np.allclose(forward(h.positions()[-1]), [x, y], atol=1e-6, rtol=0),
                   what='the stream to end at the goal pose')
    end = h.positions()[-1]
    np.testing.assert_allclose(forward(end), [x, y], atol=1e-6, rtol=0)
    np.testing.assert_allclose(tip(*end)[2], q, atol=1e-6, rtol=0)
    # The last feedback's tool pose is FK of a commanded state on the way.
    last = h.feedback[-1].feedback.tool_pose
    assert last.position.z == 0.0
    assert_continuous(ros)
    ros.spin_until(lambda: any(s['state'] == 'succeeded' for s in ros.statuses),
                   what='the final status on ~/status')
    ids = {s['goal_id'] for s in ros.statuses}
    assert len(ids) == 1
    assert ros.states(ids.pop()) == ['accepted', 'executing', 'succeeded']


def test_scaling_slows_the_goal_and_an_all_zero_orientation_keeps_the_previous_one(ros):
    h = Harness(ros)
    cx, cy = CENTRE
    durations = []
    for scaling in (1.0, 0.5):
        target = (cx + 0.15, cy) if scaling == 1.0 else tip(*START)[:2]
        before = len(ros.statuses)
        handle = h.send(goal([segment(CartesianSegment.LIN, *target)],
                             velocity_scaling=scaling, acceleration_scaling=scaling,
                             time_law='quintic'))
        assert h.result(handle).result.error_code == Result.SUCCESSFUL
        ros.spin_until(lambda: any(s['state'] == 'accepted' for s in ros.statuses[before:]),
                       what='the accepted status')
        accepted = next(s for s in ros.statuses[before:] if s['state'] == 'accepted')
        durations.append(float(accepted['duration']))
    # Same length back and forth; half the speed and acceleration: a quintic limited by its
    # speed takes twice as long, one limited by its acceleration sqrt(2) x.
    assert durations[1] > 1.4 * durations[0], durations
    ros.spin_until(lambda: np.allclose(forward(h.positions()[-1]), tip(*START)[:2], atol=1e-6,
                                       rtol=0), what='the stream back at the start pose')


@pytest.mark.parametrize('build, reason', [
    (lambda: goal([segment(0, 0.6, 0.3)], frame_id='world'),
     "frame_id is 'world': must be empty or base_link 'base_link'"),
    (lambda: goal([]), 'segments is empty: give at least one segment'),
    (lambda: goal([segment(0, 0.6, math.nan)]),
     'segments[0].pose.position.y is nan: must be finite'),
    (lambda: goal([segment(0, 0.6, 0.3), segment(0, 0.6, 0.3, orientation=(0.0, 0.0, 0.0, 2.0))]),
     'segments[1].pose.orientation has norm 2: must be a unit quaternion, or all zero to '
     'keep the previous orientation'),
    (lambda: goal([segment(7, 0.6, 0.3)]),
     'segments[0].type is 7: must be LIN (0), CIRC_INTERIM (1) or CIRC_CENTER (2)'),
    (lambda: goal([segment(2, 0.6, 0.3, circ=(0.5, 0.3, 0.0), axis=(0.0, 0.0, 0.0))]),
     "segments[0].circ_axis is zero: CIRC_CENTER needs the arc's axis (right-hand rule)"),
    (lambda: goal([segment(1, 0.6, 0.3, circ=(math.inf, 0.3, 0.0))]),
     'segments[0].circ_point.x is inf: must be finite'),
    (lambda: goal([segment(0, 0.6, 0.3, blend=-0.1)]),
     'segments[0].blend_radius is -0.1: must be finite and >= 0'),
    (lambda: goal([segment(0, 0.6, 0.3)], velocity_scaling=1.5),
     'velocity_scaling is 1.5: must be in (0, 1] (0 means 1)'),
    (lambda: goal([segment(0, 0.6, 0.3)], acceleration_scaling=-0.5),
     'acceleration_scaling is -0.5: must be in (0, 1] (0 means 1)'),
    (lambda: goal([segment(0, 0.6, 0.3)], time_law='lspb'),
     "time_law is 'lspb': its path acceleration jumps where the motion starts and stops, "
     'which the stream (continuous in acceleration) cannot play; use quintic, ruckig or '
     'jerk_limited_profile'),
    (lambda: goal([segment(0, 0.6, 0.3)], time_law='warp'),
     "time_law is 'warp': must be empty (the node's cartesian_time_law) or one of "),
])
def test_bad_goals_are_rejected_at_the_goal_callback_with_the_reason_on_status(
        ros, build, reason):
    h = Harness(ros)
    handle = h.send(build())
    assert not handle.accepted
    ros.spin_until(lambda: any(s['state'] == 'rejected' for s in ros.statuses),
                   what='the rejection on ~/status')
    rejected = next(s for s in ros.statuses if s['state'] == 'rejected')['reason']
    assert rejected.startswith(f'ExecuteCartesian goal: INVALID: {reason}'), rejected
    if not reason.endswith('one of '):
        assert rejected == f'ExecuteCartesian goal: INVALID: {reason}'
    assert not ros.node.runner.moving


def test_an_unreachable_pose_aborts_with_the_sample_and_its_pose(ros):
    from action_msgs.msg import GoalStatus

    h = Harness(ros)
    x, y, _ = tip(*START)
    # The planar arm cannot leave z = 0: the first sample off the start is unreachable.
    handle = h.send(goal([segment(CartesianSegment.LIN, x, y, z=0.2)]))
    assert handle.accepted
    done = h.result(handle)
    assert done.status == GoalStatus.STATUS_ABORTED
    r = done.result
    assert r.error_code == Result.UNREACHABLE
    assert r.sample_index == 1
    assert r.error_string.startswith('rejected: sample 1 (t = 0.005 s) is unreachable: '
                                     'position [')
    assert 0.0 < r.pose.position.z < 1e-3
    assert (r.pose.position.x, r.pose.position.y) == pytest.approx((x, y), abs=1e-12)
    assert not ros.node.runner.moving


def test_a_point_beyond_reach_ends_with_the_code_its_message_names(ros):
    h = Harness(ros)
    done = h.result(h.send(goal([segment(CartesianSegment.LIN, 3.0, 0.0)])))
    r = done.result
    words = {Result.UNREACHABLE: 'is unreachable', Result.SINGULAR: 'is singular',
             Result.BRANCH_FLIP: 'flips the IK branch'}
    assert r.error_code in words, r
    assert words[r.error_code] in r.error_string
    assert r.sample_index > 0 and f'sample {r.sample_index} ' in r.error_string


def test_a_cartesian_speed_the_joints_cannot_follow_ends_with_joint_limit(ros):
    h = Harness(ros, max_linear_velocity=20.0, max_linear_acceleration=200.0)
    done = h.result(h.send(goal([segment(CartesianSegment.LIN, 0.65, 0.3)])))
    assert done.result.error_code == Result.JOINT_LIMIT, done.result.error_string
    assert "joint '" in done.result.error_string
    assert done.result.sample_index == -1


def test_cancel_stops_jerk_limited_and_ends_canceled_at_rest(ros):
    from action_msgs.msg import GoalStatus

    h = Harness(ros)
    handle = h.send(goal([segment(CartesianSegment.LIN, 0.65, 0.3)], velocity_scaling=0.3))
    ros.spin_until(lambda: ros.node.runner.moving and h.feedback, timeout=30,
                   what=f'the motion ({ros.statuses})')
    cancel = handle.cancel_goal_async()
    ros.spin_until(cancel.done, what='the cancel response')
    assert len(cancel.result().goals_canceling) == 1
    done = h.result(handle)
    assert done.status == GoalStatus.STATUS_CANCELED
    assert done.result.error_code == Result.CANCELED
    assert done.result.error_string == 'canceled: canceled by its client'
    assert not ros.node.runner.moving  # at rest when the result came
    ros.spin_until(lambda: np.abs(np.array(ros.setpoints[-1].points[0].velocities)).max()
                   < 1e-12, what='the client to receive the setpoints at rest')
    assert_continuous(ros)


def test_a_joint_goal_preempts_it_and_the_stream_stays_continuous(ros):
    from action_msgs.msg import GoalStatus

    # A new goal switches in a lead ahead that grows with the recent planning times: at 50 Hz
    # the Cartesian plan has a quarter of the samples, so it plans fast and the switch comes
    # while it still moves.
    h = Harness(ros, control_rate=50.0)
    handle = h.send(goal(four_segments(), velocity_scaling=0.5))
    ros.spin_until(lambda: ros.node.runner.moving and h.feedback, timeout=15,
                   what='the motion')
    ros.spin_until(lambda: ros.statuses, what="the Cartesian goal's status")
    cartesian = ros.statuses[0]['goal_id']
    ros.send(joint_goal(['alpha', 'beta'], [[0.1, 1.0]]))
    ros.spin_until(lambda: any(s['goal_id'] != cartesian for s in ros.statuses),
                   what="the joint goal's verdict")
    newer = next(s for s in ros.statuses if s['goal_id'] != cartesian)
    assert newer['state'] == 'accepted', newer
    done = h.result(handle)
    assert done.status == GoalStatus.STATUS_ABORTED, ros.statuses
    assert done.result.error_code == Result.PREEMPTED
    assert done.result.error_string == f"preempted: goal {newer['goal_id']} took over"
    ros.wait_state(newer['goal_id'], 'succeeded', timeout=8)
    ros.wait_final([0.1, 1.0])
    assert_continuous(ros, period=1.0 / 50.0)


def test_plan_cartesian_plans_without_moving_and_ends_at_the_pose(ros):
    h = Harness(ros)
    ros.spin_for(0.1)
    count = len(ros.setpoints)
    response = ros.call(PlanCartesian, 'traj_node/plan_cartesian',
                        plan_request(four_segments()), timeout=15)
    assert response.success, response.message
    assert (response.error_code, response.sample_index) == (Result.SUCCESSFUL, -1)
    points = response.trajectory.points
    assert list(response.trajectory.joint_names) == ['alpha', 'beta']
    np.testing.assert_allclose(points[0].positions, START, atol=1e-12)
    x, y, _ = final_pose()
    np.testing.assert_allclose(forward(points[-1].positions), [x, y], atol=1e-6, rtol=0)
    assert np.abs(points[-1].velocities).max() < 1e-9
    end = points[-1].time_from_start
    assert end.sec + end.nanosec * 1e-9 == pytest.approx(response.duration, abs=1e-9)
    assert len(points) > 100  # the plan's knots (one per control period along the path)
    # Nothing moved, and the stream went on meanwhile.
    assert not ros.node.runner.moving
    assert len(ros.setpoints) > count
    assert np.abs(h.positions() - START).max() == 0.0

    # From a given start state, the plan starts there.
    other = ros.call(PlanCartesian, 'traj_node/plan_cartesian', plan_request(
        four_segments(), start={'alpha': 0.0, 'beta': 1.5}), timeout=15)
    assert other.success, other.message
    np.testing.assert_allclose(other.trajectory.points[0].positions, [0.0, 1.5], atol=1e-12)
    np.testing.assert_allclose(forward(other.trajectory.points[-1].positions), [x, y],
                               atol=1e-6, rtol=0)


def test_plan_cartesian_starts_where_the_goal_would_from_fresh_joint_states(ros):
    """
    Check that an empty ``start`` is where a goal sent now would start.

    At rest that is fresh joint_states within max_resync_distance (0.1) of the commanded
    state, and a reading beyond it is refused; a start that names a joint takes it from the
    request, and that joint's measured gap does not count.
    """
    from sensor_msgs.msg import JointState

    Harness(ros, scale_infeasible_timing=True)  # a short line within the joint limits
    driver = ros.client.create_publisher(JointState, 'joint_states', 10)
    x, y, _ = tip(*START)
    line = [segment(CartesianSegment.LIN, x - 0.05, y)]

    def reading(positions, start=None):
        publish_reading(ros, driver, ['alpha', 'beta'], positions)
        return ros.call(PlanCartesian, 'traj_node/plan_cartesian',
                        plan_request(line, start=start), timeout=15)

    response = reading([0.35, 1.2])
    assert response.success, response.message
    np.testing.assert_allclose(response.trajectory.points[0].positions, [0.35, 1.2],
                               atol=1e-12)
    response = reading([0.5, 1.2])
    assert (response.success, response.error_code) == (False, Result.INVALID)
    assert response.message == (
        "joint_states position of joint 'alpha' is 0.5, 0.2 from the commanded 0.3: more than "
        'max_resync_distance = 0.1, so the robot is not where it was commanded; no motion '
        'starts (the stream holds the commanded state)')
    named = reading([0.5, 1.25], start={'alpha': 0.3})
    assert named.success, named.message
    np.testing.assert_allclose(named.trajectory.points[0].positions, [0.3, 1.25], atol=1e-12)


def test_plan_cartesian_while_moving_starts_the_joints_not_named_where_their_stop_ends(ros):
    """
    Check that, while the robot moves, the joints ``start`` does not name start after the stop.

    A goal sent now would stop the motion first: its unnamed joints start where the stop
    of the commanded state ends, not where they are (moving) when the request comes. That
    stop is computed here from each published setpoint: the plan's beta is one of them.
    """
    from traj_node.core import OnlineGenerator, State
    from traj_node.core.request import Limits

    Harness(ros, scale_infeasible_timing=True)
    ros.send(joint_goal(['alpha', 'beta'], [[0.3, 0.6]]))
    ros.spin_until(lambda: ros.setpoints and abs(ros.setpoints[-1].points[0].velocities[1]) > 0.5,
                   what='beta moving')
    first = len(ros.setpoints) - 1
    x, y, _ = tip(0.3, 0.9)
    response = ros.call(PlanCartesian, 'traj_node/plan_cartesian', plan_request(
        [segment(CartesianSegment.LIN, x, y)], start={'alpha': 0.3}), timeout=15)
    assert response.success, response.message
    # The setpoint the request started from may arrive after the response: a few more.
    count = len(ros.setpoints)
    ros.spin_until(lambda: len(ros.setpoints) > count + 3, what='the setpoints meanwhile')
    start = response.trajectory.points[0].positions
    assert start[0] == pytest.approx(0.3, abs=1e-12)
    limits = Limits.create(['alpha', 'beta'], max_velocity=[2.0, 2.0],
                           max_acceleration=[8.0, 8.0], max_jerk=[80.0, 80.0])
    stopper = OnlineGenerator(['alpha', 'beta'], limits, PERIOD, START)
    ends, betas = [], []
    for msg in ros.setpoints[first:]:
        point = msg.points[0]
        stop = stopper.stopping_trajectory(State(np.array(point.positions),
                                                 np.array(point.velocities),
                                                 np.array(point.accelerations)))
        ends.append(stop.at_time(stop.end_time)[0][1])
        betas.append(point.positions[1])
    assert np.min(np.abs(np.array(ends) - start[1])) < 1e-9, (start[1], ends)
    assert np.min(np.abs(np.array(betas) - start[1])) > 1e-3  # not where beta was


def test_plan_cartesian_before_any_commanded_state_starts_at_fresh_joint_states(ros):
    # Without initial_positions a goal's first start is the measured state: the plan's too.
    from sensor_msgs.msg import JointState

    Harness(ros, initial_positions=None, scale_infeasible_timing=True)
    x, y, _ = tip(*START)
    line = [segment(CartesianSegment.LIN, x - 0.05, y)]
    blind = ros.call(PlanCartesian, 'traj_node/plan_cartesian', plan_request(line), timeout=15)
    assert (blind.success, blind.error_code) == (False, Result.INVALID)
    assert blind.message == ('start is empty and there is no commanded state or fresh '
                             'joint_states yet: name every joint (alpha, beta)')
    driver = ros.client.create_publisher(JointState, 'joint_states', 10)
    publish_reading(ros, driver, ['alpha', 'beta'], [0.35, 1.2])
    response = ros.call(PlanCartesian, 'traj_node/plan_cartesian', plan_request(line),
                        timeout=15)
    assert response.success, response.message
    np.testing.assert_allclose(response.trajectory.points[0].positions, [0.35, 1.2],
                               atol=1e-12)


def test_plan_cartesian_failures_answer_with_their_codes(ros):
    Harness(ros)
    x, y, _ = tip(*START)
    unreachable = ros.call(PlanCartesian, 'traj_node/plan_cartesian',
                           plan_request([segment(0, x, y, z=0.2)]), timeout=15)
    assert (unreachable.success, unreachable.error_code,
            unreachable.sample_index) == (False, Result.UNREACHABLE, 1)
    assert unreachable.message.startswith('sample 1 (t = 0.005 s) is unreachable')
    assert 0.0 < unreachable.pose.position.z < 1e-3
    assert len(unreachable.trajectory.points) == 0
    for request, message in [
            (plan_request([segment(0, 0.6, 0.3)], frame_id='map'),
             "frame_id is 'map': must be empty or base_link 'base_link'"),
            (plan_request([segment(0, 0.6, 0.3)], start={'gamma': 0.1}),
             "start.name[0] 'gamma' is not a joint of this node (known: alpha, beta)"),
            (plan_request([segment(0, 0.6, 0.3)], start={'alpha': math.nan}),
             'start.position[0] is nan: must be finite'),
            (plan_request([segment(0, 0.6, 0.3)], time_law='velocity_profile'),
             "time_law is 'velocity_profile': its path acceleration jumps where the motion "
             'starts and stops, which the stream (continuous in acceleration) cannot play; use '
             'quintic, ruckig or jerk_limited_profile'),
            (plan_request([segment(0, 0.6, 0.3, blend=0.1)]),
             'segments[0].blend_radius is 0.1: the last segment has no corner to blend')]:
        response = ros.call(PlanCartesian, 'traj_node/plan_cartesian', request, timeout=15)
        assert (response.success, response.error_code, response.message,
                response.sample_index) == (False, Result.INVALID, message, -1)
    assert not ros.node.runner.moving


def narrow_corner(blend):
    """Return two 0.2 m LIN segments at a right angle from the start tip, blended by ``blend``."""
    x, y, _ = tip(*START)
    return [segment(CartesianSegment.LIN, x - 0.2, y, blend=blend),
            segment(CartesianSegment.LIN, x - 0.2, y - 0.2)]


def test_a_narrow_blend_runs_at_full_speed_with_the_jerk_limited_profile(ros):
    h = Harness(ros, max_linear_jerk=20.0)
    durations = {}
    for law in ('ruckig', 'jerk_limited_profile'):
        response = ros.call(PlanCartesian, 'traj_node/plan_cartesian',
                            plan_request(narrow_corner(1e-3), time_law=law), timeout=30)
        assert response.success, response.message
        durations[law] = response.duration
    # One speed for the whole motion, the blend's, against full speed on the lines.
    assert durations['jerk_limited_profile'] < 0.25 * durations['ruckig'], durations
    handle = h.send(goal(narrow_corner(1e-3), time_law='jerk_limited_profile'))
    assert handle.accepted
    done = h.result(handle)
    assert done.result.error_code == Result.SUCCESSFUL, done.result.error_string
    ros.spin_until(lambda: any(s['state'] == 'accepted' for s in ros.statuses),
                   what='the accepted status')
    accepted = next(s for s in ros.statuses if s['state'] == 'accepted')
    assert float(accepted['duration']) == pytest.approx(
        durations['jerk_limited_profile'], rel=1e-6)
    x, y, _ = tip(*START)
    ros.spin_until(lambda: np.allclose(forward(h.positions()[-1]), [x - 0.2, y - 0.2],
                                       atol=1e-6, rtol=0), what='the stream at the goal pose')
    assert_continuous(ros)


def test_a_jerk_limited_law_without_the_jerk_limit_is_refused_naming_it(ros):
    Harness(ros)
    response = ros.call(PlanCartesian, 'traj_node/plan_cartesian',
                        plan_request(narrow_corner(1e-3), time_law='jerk_limited_profile'),
                        timeout=15)
    assert (response.success, response.error_code, response.message) == (
        False, Result.INVALID, 'limits.max_linear_jerk is missing: time_law '
        "'jerk_limited_profile' needs it (the tip moves on this path)")


def test_without_the_robot_model_there_is_no_server_and_a_warning_says_why(ros):
    node = ros.start_node(setpoint_type='joint_trajectory')
    assert node.cartesian_action is None

    def services():
        return {name for name, _ in ros.client.get_service_names_and_types()}

    stop = f'{ros.namespace}/traj_node/stop'
    ros.spin_until(lambda: stop in services(), what="the node's services")
    assert f'{ros.namespace}/traj_node/plan_cartesian' not in services()


def test_traj_send_sends_the_msg_examples_goal_and_request(ros):
    """
    Check that traj-send sends the Cartesian msg_examples goal and request.

    msg_examples/execute_cartesian_goal.yaml and plan_cartesian_request.yaml as traj-send
    sends them: the goal succeeds with feedback at its last pose, the plan ends on the arc.
    """
    h = Harness(ros)
    outcome = send_msg_examples(
        ros, ['plan_cartesian_request.yaml', 'execute_cartesian_goal.yaml'], timeout=40.0)
    response = outcome['plan_cartesian_request.yaml']
    assert response.success, response.message
    np.testing.assert_allclose(response.trajectory.points[0].positions, START, atol=1e-12)
    np.testing.assert_allclose(forward(response.trajectory.points[-1].positions), [0.35, 0.3],
                               atol=1e-6, rtol=0)
    accepted, feedback, result = outcome['execute_cartesian_goal.yaml']
    assert accepted and feedback > 0
    assert (result.error_code, result.error_string) == (Result.SUCCESSFUL, 'succeeded')
    ros.spin_until(lambda: np.allclose(forward(h.positions()[-1]), [0.425611, 0.396498],
                                       atol=1e-6, rtol=0), timeout=15.0,
                   what='the stream at the last pose')


def test_pause_resumes_a_line_and_refuses_to_resume_an_arc_it_interrupted(ros):
    from std_srvs.srv import SetBool, Trigger

    h = Harness(ros)

    def pause(data):
        # A resume answers once it is planned: seconds on a loaded machine.
        return ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=data), timeout=30)

    # A line paused half way: resumed from where it came to rest, it ends at its pose.
    handle = h.send(goal([segment(CartesianSegment.LIN, 0.65, 0.3)], velocity_scaling=0.3))
    ros.spin_until(lambda: h.feedback and h.feedback[-1].feedback.fraction > 0.2, timeout=20,
                   what=f'the line under way ({ros.statuses})')
    assert pause(True).success
    resumed = pause(False)
    assert resumed.success, resumed.message
    done = h.result(handle)
    assert (done.result.error_code, done.result.error_string) == (
        Result.SUCCESSFUL, 'succeeded')
    ros.spin_until(lambda: np.allclose(forward(h.positions()[-1]), [0.65, 0.3], atol=1e-6,
                                       rtol=0), timeout=15,
                   what=f"the stream at the line's end ({forward(h.positions()[-1])})")
    ros.spin_until(lambda: 'succeeded' in ros.states('1'), what='the final status')
    assert ros.states('1') == ['accepted', 'executing', 'paused', 'resumed', 'executing',
                               'succeeded']

    # An arc paused on its way: the resume is refused (the goal stays paused), a stop ends it.
    x, y = forward(h.positions()[-1])
    h.feedback.clear()
    handle = h.send(goal([segment(CartesianSegment.CIRC_INTERIM, x - 0.15, y - 0.15,
                                  circ=(x, y - 0.3, 0.0))], velocity_scaling=0.3))
    ros.spin_until(lambda: h.feedback and h.feedback[-1].feedback.fraction > 0.2, timeout=20,
                   what='the arc under way')
    assert pause(True).success
    refused = pause(False)
    assert not refused.success
    assert 'segments[0] is a circle and the pause came to rest on it, off its arc' in (
        refused.message), refused.message
    assert ros.call(Trigger, 'traj_node/stop', Trigger.Request()).success
    done = h.result(handle)
    assert (done.result.error_code, done.result.error_string) == (
        Result.ABORTED, 'stopped: stop requested')


def test_a_goal_the_execute_callback_refuses_is_on_status_and_aborted(ros):
    # Two segments accepted, then max_goal_points lowered to 1 before the execute callback
    # checks the goal again (it is held until then): refused there, and on ~/status.
    from action_msgs.msg import GoalStatus
    from conftest import spun_in_thread
    from rclpy.parameter import Parameter

    h = Harness(ros)
    server = ros.node.cartesian_action
    check = server.prepare
    lowered = []

    def held_check(request, record):
        lowered.append(ros.node.set_parameters([Parameter('max_goal_points', value=1)])[0])
        return check(request, record)

    server.prepare = held_check
    x, y, _ = tip(*START)
    with spun_in_thread(ros.node, ros.context, 2.0):
        handle = h.send(goal([segment(CartesianSegment.LIN, x + 0.05, y),
                              segment(CartesianSegment.LIN, x + 0.05, y + 0.05)]))
        assert handle.accepted
        done = h.result(handle)
    assert lowered[0].successful, lowered[0].reason
    assert done.status == GoalStatus.STATUS_ABORTED
    refusal = 'segments has 2 segments: at most max_goal_points = 1'
    assert done.result.error_code == Result.INVALID
    assert done.result.error_string == f'rejected: {refusal}'
    ros.spin_until(lambda: any(s['state'] == 'rejected' for s in ros.statuses),
                   what='the rejection on ~/status')
    assert [s['reason'] for s in ros.statuses if s['state'] == 'rejected'] == [
        f'ExecuteCartesian goal: INVALID: {refusal}']


def test_a_cancel_right_after_acceptance_is_accepted_and_ends_the_goal_canceled(ros):
    """
    Check that a cancel sent as soon as a goal is accepted always ends it CANCELED.

    The node spins on its own multi-threaded executor, as in main(): the cancel may come
    before the execute callback has handed the goal to the runner, and the goal's end before
    rclpy has taken the cancel.
    """
    from action_msgs.msg import GoalStatus
    from conftest import cancel_right_after_acceptance, spun_in_thread

    h = Harness(ros)
    x, y, _ = tip(*START)
    with spun_in_thread(ros.node, ros.context, 2.0):
        for trial in range(8):
            outcome = (trial, *cancel_right_after_acceptance(ros, h, goal(
                [segment(CartesianSegment.LIN, x + 0.05, y)], velocity_scaling=0.3)))
            assert outcome[1:4] == (1, GoalStatus.STATUS_CANCELED, Result.CANCELED), outcome
            assert outcome[4].startswith('canceled: canceled by its client'), outcome
