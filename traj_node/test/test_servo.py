"""
Servo mode end to end, launch-free.

Single-point targets on ~/servo_goal at 500 Hz, each taken at the next control tick, the stream
continuous within the limits.

The node runs at 500 Hz; a timer on the client publishes a new target every 2 ms (a target
far from the robot that moves and jumps, so every target changes the motion).
"""

import threading
import time

from conftest import joint_goal, JOINTS, LIMITS, publish_reading, spun_in_thread
import numpy as np
from numpy.testing import assert_allclose
import pytest

RATE_HZ = 500.0
PERIOD = 1.0 / RATE_HZ


def stream(ros, start=0):
    points = [m.points[0] for m in ros.setpoints[start:]]
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
              for m in ros.setpoints[start:]]
    return (np.array([p.positions for p in points]), np.array([p.velocities for p in points]),
            np.array([p.accelerations for p in points]), np.array(stamps))


def assert_within_limits_per_stamp(positions, velocities, accelerations, stamps):
    """
    Assert that the stream moves within the limits per stamp difference.

    Between consecutive setpoints, position moves by at most v_max x the stamp difference
    and velocity by at most a_max x it (a skipped deadline is whole periods); velocities and
    accelerations stay within their limits.
    """
    steps = np.diff(stamps)
    assert (steps > 0.5 * PERIOD).all(), 'stamps not increasing by whole periods'
    periods = np.maximum(np.round(steps / PERIOD), 1.0)[:, None]
    vmax, amax = np.array(LIMITS['max_velocity']), np.array(LIMITS['max_acceleration'])
    jmax = np.array(LIMITS['max_jerk'])
    for values, limit, label in ((positions, vmax, 'position'), (velocities, amax, 'velocity'),
                                 (accelerations, jmax, 'acceleration')):
        step = np.abs(np.diff(values, axis=0))
        bound = limit * PERIOD * periods * (1 + 1e-6) + 1e-12
        assert (step <= bound).all(), f'{label} steps by {step.max(axis=0)}: more than {bound}'
    assert (np.abs(velocities) <= vmax * (1 + 1e-9)).all()
    assert (np.abs(accelerations) <= amax * (1 + 1e-9)).all()


@pytest.fixture
def node(ros, request):
    """
    Start the node under test at 500 Hz, spun by its own executor in a thread of its own.

    The executor is the one ``traj_node`` runs on, as in production, apart from the test's
    executor and its recorder of 500 setpoints a second (the servo targets come in on the
    node's intake thread either way). Parametrized indirectly, its parameter is a dict of
    further node parameters.
    """
    node = ros.start_node(control_rate=RATE_HZ, setpoint_type='joint_trajectory',
                          **getattr(request, 'param', {}))
    with spun_in_thread(node, ros.context, join_timeout=2.0, shutdown_timeout=2.0):
        yield node


def publish_at_rate(publisher, targets, period):
    """
    Publish ``targets`` one per ``period`` on absolute deadlines, from a thread of its own.

    The thread is the client side of a servo loop. Return the thread (started).
    """
    def run():
        deadline = time.monotonic()
        for target in targets:
            publisher.publish(servo_target(JOINTS, target))
            deadline += period
            time.sleep(max(0.0, deadline - time.monotonic()))

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def servo_target(names, positions, velocities=None):
    return joint_goal(names, [positions], velocities=None if velocities is None
                      else [velocities])


def servo_publisher(ros):
    from trajectory_msgs.msg import JointTrajectory

    publisher = ros.client.create_publisher(JointTrajectory, 'traj_node/servo_goal', 10)
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, what='servo subscriber')
    return publisher


def speed(ros):
    """Return the largest joint speed of the latest setpoint."""
    return np.abs(ros.setpoints[-1].points[0].velocities).max()


def servo_statuses(ros):
    return [s for s in ros.statuses if s['goal_id'] == 'servo']


def test_servo_targets_at_500_hz_are_taken_every_tick_and_the_stream_stays_continuous(
        ros, node):
    publisher = servo_publisher(ros)
    # A goal is running when the servo client starts (seconds of motion): the first target
    # takes over. (The first plan waits for the planning worker to start: seconds on a loaded
    # machine.)
    # Its statuses may reach this test's busy executor late: the goal lasts ~15 s, and the
    # client starts as soon as it is accepted.
    there_and_back = [[0.9, -0.9, 0.9], [-0.9, 0.9, -0.9]] * 3 + [[0.9, -0.9, 0.9]]
    goal = ros.next_status(ros.send(joint_goal(JOINTS, there_and_back)), timeout=30)
    assert goal['state'] == 'accepted', goal
    start = len(ros.setpoints)
    # Far ahead of the robot, moving, and jumping every 100 targets (0.2 s).
    sent = []
    for k in range(600):
        base = 0.6 if (k // 100) % 2 else -0.6
        sent.append([base + 0.3 * np.sin(0.05 * k), -base, 0.4 * np.cos(0.03 * k)])
    client = publish_at_rate(publisher, sent, PERIOD)
    ros.spin_until(lambda: not client.is_alive(), timeout=20, what='600 servo targets sent')
    final = sent[-1]
    ros.wait_final(final, atol=1e-9, timeout=10)
    ros.wait_state(goal['goal_id'], 'preempted', timeout=10)
    positions, velocities, accelerations, stamps = stream(ros, start)
    assert_within_limits_per_stamp(positions, velocities, accelerations, stamps)
    # It really servoed: fast motion, and most targets received were taken by a tick of their
    # own (targets arriving within one period of each other replace one another, and a tick
    # the loaded machine skips lets the next target replace the one before; the subscription
    # keeps the newest few, so a slow executor drops older ones, by design). On an idle
    # machine about 98 % are taken (bench_servo measures it); two busy cores bring it to
    # about 77 %.
    assert np.abs(velocities).max() > 0.5
    taken, received = node.servo.taken, node.servo.received
    assert received >= 100 and taken >= 0.5 * received, (taken, received)
    assert node.servo.refused == 0
    assert [s['state'] for s in servo_statuses(ros)] == ['servoing']
    assert_allclose(positions[-1], final, atol=1e-9)


def test_a_goal_after_the_targets_stop_takes_over_and_a_stop_ends_servoing(ros, node):
    publisher = servo_publisher(ros)
    start = len(ros.setpoints)
    publisher.publish(servo_target(JOINTS, [0.8, 0.8, 0.8]))
    ros.spin_until(lambda: servo_statuses(ros), what='servoing')
    ros.spin_for(0.2)
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[-0.2, 0.1, 0.0]])), timeout=30)
    assert goal['state'] == 'accepted', goal
    ros.wait_state(goal['goal_id'], 'succeeded', timeout=6)
    ros.wait_final([-0.2, 0.1, 0.0])
    # Servo again, then ~/stop: the stream brakes to rest short of the target.
    from std_srvs.srv import Trigger

    publisher.publish(servo_target(JOINTS, [1.0, 1.0, 1.0]))
    ros.spin_until(lambda: speed(ros) > 0.3, what='moving')
    assert ros.call(Trigger, 'traj_node/stop', Trigger.Request()).success
    ros.spin_until(lambda: speed(ros) < 1e-9, what='at rest')
    positions, velocities, accelerations, stamps = stream(ros, start)
    assert_within_limits_per_stamp(positions, velocities, accelerations, stamps)
    assert (positions[-1] < 1.0 - 1e-3).any()


def test_a_pause_during_a_servo_motion_stops_it_with_nothing_to_resume(ros, node):
    from std_srvs.srv import SetBool

    publisher = servo_publisher(ros)
    start = len(ros.setpoints)
    publisher.publish(servo_target(JOINTS, [1.0, 1.0, 1.0]))
    ros.spin_until(lambda: speed(ros) > 0.3, what='moving')
    answer = ros.call(SetBool, 'traj_node/pause', SetBool.Request(data=True))
    assert (answer.success, answer.message) == (
        True, 'no goal to pause: the motion stops (nothing to resume)')
    ros.spin_until(lambda: speed(ros) < 1e-9, what='at rest')
    positions, velocities, accelerations, stamps = stream(ros, start)
    assert_within_limits_per_stamp(positions, velocities, accelerations, stamps)
    assert (positions[-1] < 1.0 - 1e-3).all()  # braked short of the target
    ros.spin_for(0.1)
    assert_allclose(stream(ros, len(ros.setpoints) - 1)[0][0], positions[-1], atol=1e-12)


@pytest.mark.parametrize('names, positions, velocities, reason', [
    (['j1', 'jx', 'j3'], [0.1, 0.2, 0.3], None, "joint_names[1] 'jx' is not a joint"),
    (JOINTS, [0.1, float('nan'), 0.3], None, 'points[0].positions'),
    (JOINTS, [0.1, 0.2, 0.3], [0.0, 5.0, 0.0],
     "points[0].velocities of joint 'j2' is 5: must be within"),
    (['j1'], [0.1, 0.2], None, 'positions has 2 values'),
])
def test_a_bad_servo_target_is_refused_by_field_and_the_motion_goes_on(ros, node, names,
                                                                       positions, velocities,
                                                                       reason):
    publisher = servo_publisher(ros)
    start = len(ros.setpoints)
    publisher.publish(servo_target(JOINTS, [0.5, -0.5, 0.5]))
    ros.spin_until(lambda: servo_statuses(ros), what='servoing')
    for _ in range(3):  # refused once per reason, not once per message
        publisher.publish(servo_target(names, positions, velocities))
    ros.spin_until(lambda: len(servo_statuses(ros)) >= 2, what='the refusal')
    ros.wait_final([0.5, -0.5, 0.5], timeout=5)
    refusals = [s for s in servo_statuses(ros) if s['state'] == 'refused']
    assert len(refusals) == 1, refusals
    assert reason in refusals[0]['reason'], refusals[0]
    positions_, velocities_, accelerations_, stamps = stream(ros, start)
    assert_within_limits_per_stamp(positions_, velocities_, accelerations_, stamps)


J1_WITHIN_1 = {f'joint_limits.j1.{name}': value for name, value in (
    ('has_position_limits', True), ('min_position', -1.0), ('max_position', 1.0))}


@pytest.mark.parametrize('node', [J1_WITHIN_1], indirect=True)
def test_refusals_are_reported_once_per_kind_not_once_per_value(ros, node):
    """
    Check that refusals are reported once per kind: field, joint and rule.

    A client pushing j1 further past its limit with every target (each refusal naming another
    value) is told once; a refusal of another kind is told; after a target is taken, the first
    refusal is told again.
    """
    publisher = servo_publisher(ros)
    publisher.publish(servo_target(JOINTS, [0.5, 0.0, 0.0]))
    ros.spin_until(lambda: node.servo.taken == 1, what='the first target taken')

    def refused(positions, velocities=None):
        count = node.servo.refused
        publisher.publish(servo_target(JOINTS, positions, velocities))
        ros.spin_until(lambda: node.servo.refused > count, what=f'the refusal of {positions}')

    for k in range(5):
        refused([1.0 + 0.01 * (k + 1), 0.0, 0.0])
    refused([0.5, 0.0, 0.0], [0.0, 5.0, 0.0])   # another kind: a velocity beyond its limit
    refused([0.5, 0.0, 0.0], [0.0, 6.0, 0.0])
    publisher.publish(servo_target(JOINTS, [0.2, 0.0, 0.0]))
    ros.spin_until(lambda: node.servo.taken == 2, what='the valid target taken')
    refused([1.5, 0.0, 0.0])
    # Statuses arrive in the order emitted: once the last expected one is in, all are.
    ros.spin_until(lambda: len(servo_statuses(ros)) >= 5, what='the statuses')
    assert [(s['state'], s['reason']) for s in servo_statuses(ros)] == [
        ('servoing', 'targets from ~/servo_goal are followed'),
        ('refused', "servo target refused: points[0] position of joint 'j1' is 1.01: beyond "
                    'its position limits [-1, 1]'),
        ('refused', "servo target refused: points[0].velocities of joint 'j2' is 5: must be "
                    'within [-1, 1] (its velocity/acceleration limits)'),
        ('servoing', 'targets from ~/servo_goal are followed'),
        ('refused', "servo target refused: points[0] position of joint 'j1' is 1.5: beyond "
                    'its position limits [-1, 1]')]
    assert node.servo.refused == 8
    ros.wait_final([0.2, 0.0, 0.0], atol=1e-9)


def test_refusal_kinds_differ_in_field_joint_and_rule_not_in_values():
    from traj_node.ros.servo import refusal_kind

    reason = "points[0] position of joint 'j1' is 1.001: beyond its position limits [-1, 1]"
    assert refusal_kind(reason) == ("points[#] position of joint 'j1' is #: beyond its position "
                                    'limits [#, #]')
    assert refusal_kind(reason.replace('1.001', '-2.5e+03')) == refusal_kind(reason)
    assert refusal_kind(reason.replace("'j1'", "'j2'")) != refusal_kind(reason)
    assert refusal_kind("points[0].velocities of joint 'j2' is inf: must be finite") == (
        "points[#].velocities of joint 'j2' is #: must be finite")


@pytest.mark.parametrize('node', [{'max_resync_distance': 0.05}], indirect=True)
def test_at_rest_a_servo_target_starts_where_a_goal_starts_and_is_refused_as_it_is(ros, node):
    """
    Check that at rest a servo target gets a goal's start state, and its refusal.

    Joint_states 0.3 rad from the commanded state (the robot moved while idle): the target is
    refused with the goal's reason, once for any number of targets, and nothing moves. Within
    max_resync_distance the motion starts from the measured state, as a goal does.
    """
    from sensor_msgs.msg import JointState

    driver = ros.client.create_publisher(JointState, 'joint_states', 10)
    publisher = servo_publisher(ros)

    def reading_in(positions, condition, what):
        # Published all along: the reading stays fresh (a stale one is no start state).
        publish_reading(ros, driver, JOINTS, positions, until=condition, what=what)

    reading_in([0.0, 0.3, 0.0], lambda: True, 'the reading 0.3 rad off')
    for k in range(3):
        publisher.publish(servo_target(JOINTS, [0.1, 0.1 + 0.01 * k, 0.1]))
        reading_in([0.0, 0.3, 0.0], lambda: node.servo.refused == k + 1, f'refusal {k + 1}')
    goal = ros.next_status(ros.send(joint_goal(JOINTS, [[0.1, 0.1, 0.1]])))
    assert goal['state'] == 'rejected'
    assert goal['reason'] == (
        "joint_states position of joint 'j2' is 0.3, 0.3 from the commanded 0: more than "
        'max_resync_distance = 0.05, so the robot is not where it was commanded; no motion '
        'starts (the stream holds the commanded state)')
    # The goal's status came after the servo ones: they are all in.
    assert [(s['state'], s['reason']) for s in servo_statuses(ros)] == [
        ('refused', f"servo target refused: {goal['reason']}")]
    assert node.servo.taken == 0
    assert ros.last_positions() == [0.0, 0.0, 0.0]
    # Within the distance: from the measured state, the stream continuous from there.
    start = len(ros.setpoints)
    # The reading first: a target taken while the node still holds the 0.3 one is refused.
    reading_in([0.0, 0.04, 0.0], lambda: True, 'the reading 0.04 rad off')
    publisher.publish(servo_target(JOINTS, [0.1, 0.1, 0.1]))
    reading_in([0.0, 0.04, 0.0], lambda: node.servo.taken == 1, 'the target taken')
    ros.wait_final([0.1, 0.1, 0.1], atol=1e-9)
    positions, velocities, accelerations, stamps = stream(ros, start)
    first = int(np.argmax(np.abs(positions).max(axis=1) > 0))
    assert positions[first, 1] >= 0.04, positions[first]
    assert_within_limits_per_stamp(positions[first:], velocities[first:],
                                   accelerations[first:], stamps[first:])
    ros.spin_until(lambda: len(servo_statuses(ros)) == 2, what='servoing')
    assert servo_statuses(ros)[-1]['state'] == 'servoing'


def test_a_client_holding_a_pose_is_not_resynchronised_at_every_target():
    """
    Check that only a (re)start of servoing re-synchronises to the measured state.

    A client holds a target at 500 Hz while the robot lags the command by 0.01 rad. Each
    servo motion comes to rest; re-synchronising every next target would step the command
    0.01 rad (5 x v_max T) to the measured position and back, every 0.2 s. Targets within
    0.1 s of the last one go on from the commanded state; after a 0.5 s silence the next
    one starts where a goal starts, from the measured position.
    """
    from traj_node.ros.goal_runner import GoalRunner
    from traj_node.ros.parameters import make_config
    from traj_node.ros.servo import ServoInput

    parameters = {'joint_names': JOINTS, **LIMITS, 'initial_positions': [0.0, 0.0, 0.0],
                  'control_rate': RATE_HZ, 'planning_process': False}
    runner = GoalRunner(make_config(parameters), lambda status: None)
    servo = runner.servo = ServoInput(runner)
    hold = [0.2, 0.2, 0.2]
    now, commanded = 0.0, []

    def tick(send=True):
        nonlocal now
        now += PERIOD
        runner.update_measured(JOINTS, list(runner.generator.state.positions - 0.01))
        if send:
            assert servo.offer(servo_target(JOINTS, hold))
        commanded.append(runner.step(now).positions.copy())

    for _ in range(2000):
        tick()
    steps = np.abs(np.diff(np.array(commanded), axis=0)).max(axis=1)
    vmax = np.array(LIMITS['max_velocity']).min()
    assert steps.max() <= vmax * PERIOD * (1 + 1e-9)
    assert_allclose(commanded[-1], hold, atol=1e-12)  # held at the target, not the lag
    for _ in range(250):  # 0.5 s without targets
        tick(send=False)
    tick()
    assert_allclose(commanded[-1], np.array(hold) - 0.01, atol=1e-3)  # re-synchronised


def test_a_target_beyond_the_limits_in_force_is_refused_on_arrival_and_leaves_the_slot():
    """
    Check that velocities and accelerations are checked on arrival.

    Against the limits the generator plans with (scalings included): a refused target does not
    replace the valid one waiting for the tick, which is then taken.
    """
    from traj_node.ros.goal_runner import GoalRunner
    from traj_node.ros.parameters import make_config
    from traj_node.ros.servo import ServoInput

    parameters = {'joint_names': JOINTS, **LIMITS, 'initial_positions': [0.0, 0.0, 0.0],
                  'control_rate': RATE_HZ, 'planning_process': False}
    statuses = []
    runner = GoalRunner(make_config(parameters), statuses.append)
    servo = runner.servo = ServoInput(runner)

    def offered(positions, velocities=None, accelerations=None):
        msg = servo_target(JOINTS, positions, velocities)
        if accelerations is not None:
            msg.points[0].accelerations = [float(a) for a in accelerations]
        return servo.offer(msg)

    def run_to_rest():
        now = 0.0
        for _ in range(int(10 * RATE_HZ)):  # a deadline: 10 s of control ticks
            now += PERIOD
            setpoint = runner.step(now)
            if not setpoint.working:
                return setpoint
        raise AssertionError('no rest within 10 s')

    assert offered([0.5, -0.5, 0.5])
    assert not offered([0.6, 0.6, 0.6], [0.0, 5.0, 0.0])
    assert not offered([0.6, 0.6, 0.6], accelerations=[0.0, 0.0, 7.0])
    # Arriving at -0.9 with 3.9 means -0.9 - 3.9^2 / (2 * 40) = -1.09 just before.
    assert not offered([0.6, 0.6, 0.6], [0.0, -0.9, 0.0], [0.0, 3.9, 0.0])
    assert [s.reason for s in statuses] == [
        "servo target refused: points[0].velocities of joint 'j2' is 5: must be within "
        '[-1, 1] (its velocity/acceleration limits)',
        "servo target refused: points[0].accelerations of joint 'j3' is 7: must be within "
        '[-6, 6] (its velocity/acceleration limits)',
        'servo target refused: points[0] velocity before the acceleration ramp '
        "(v - a|a|/(2 max_jerk)) of joint 'j2' is -1.090125: must be within [-1, 1] (its "
        'velocity/acceleration limits)']
    assert_allclose(run_to_rest().positions, [0.5, -0.5, 0.5], atol=1e-9)
    assert (servo.taken, servo.refused) == (1, 3)
    assert statuses[-1].state == 'servoing'
    # velocity_scaling 0.5 halves the velocity limits of what is planned next: 0.7 is beyond.
    runner.reconfigure(make_config({**parameters, 'velocity_scaling': 0.5}))
    assert offered([0.0, 0.0, 0.0], [0.0, 0.4, 0.0])
    assert not offered([0.0, 0.0, 0.0], [0.0, 0.7, 0.0])
    assert statuses[-1].reason == (
        "servo target refused: points[0].velocities of joint 'j2' is 0.7: must be within "
        '[-0.5, 0.5] (its velocity/acceleration limits)')
    setpoint = run_to_rest()
    assert (servo.taken, servo.refused) == (2, 4)
    assert setpoint.positions[1] > 0.0  # it passed 0 at 0.4 rad/s and came back to rest after


def test_two_points_are_not_a_servo_target(ros, node):
    publisher = servo_publisher(ros)
    publisher.publish(joint_goal(JOINTS, [[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]]))
    ros.spin_until(lambda: servo_statuses(ros), what='the refusal')
    status = servo_statuses(ros)[0]
    assert status['state'] == 'refused'
    assert 'points has 2 points: a servo target is exactly one point' in status['reason']
    ros.spin_for(0.1)
    assert_allclose(ros.last_positions(), [0.0, 0.0, 0.0], atol=0)


@pytest.mark.parametrize('velocities', [None, [0.1, -0.2, 0.3]])
def test_the_plain_path_reads_what_the_goal_conversion_reads(velocities):
    """
    Check that the plain path reads what the goal conversion reads.

    A valid one-point message is read without the goal conversion: the same columns and
    values; anything unusual (unknown or repeated joints, lengths, NaN, beyond the bounds)
    goes to the conversion, whose checks name the field.
    """
    from traj_node.ros.conversions import joint_goal_from_msg
    from traj_node.ros.servo import _plain_target

    index = {'j1': 0, 'j2': 1, 'j3': 2}
    msg = servo_target(['j3', 'j1', 'j2'], [0.3, -0.1, 0.2], velocities)
    columns, positions, plain_velocities, accelerations = _plain_target(msg, index)
    goal = joint_goal_from_msg(msg, 1)
    assert columns.tolist() == [2, 0, 1]
    assert_allclose(positions, goal.positions[0], rtol=0, atol=0)
    if velocities is None:
        assert plain_velocities is None and goal.velocities is None
    else:
        assert_allclose(plain_velocities, goal.velocities[0], rtol=0, atol=0)
    assert accelerations is None and goal.accelerations is None
    for names, values, speeds in ((['j1', 'j1'], [0.1, 0.2], None), (['jx'], [0.1], None),
                                  (['j1', 'j2'], [0.1], None),
                                  (['j1'], [float('nan')], None), (['j1'], [2e4], None),
                                  (['j1'], [0.1], [float('inf')]), ([], [], None)):
        assert _plain_target(servo_target(names, values, speeds), index) is None


def servo_runner(**parameters):
    """Return ``(runner, servo, statuses)``: a runner at rest at 0 with its servo input."""
    from traj_node.ros.goal_runner import GoalRunner
    from traj_node.ros.parameters import make_config
    from traj_node.ros.servo import ServoInput

    parameters = {'joint_names': JOINTS, **LIMITS, 'initial_positions': [0.0, 0.0, 0.0],
                  'control_rate': RATE_HZ, 'planning_process': False, **parameters}
    statuses = []
    runner = GoalRunner(make_config(parameters), statuses.append)
    runner.servo = ServoInput(runner)
    return runner, runner.servo, statuses


def test_a_servo_motion_that_would_leave_the_position_limits_is_refused_at_the_tick():
    """
    Check the motion a target asks for against the position limits, not the target alone.

    j1 is limited to [-1, 1]: passing 0.99 at 1 rad/s, the stop after it ends at 1.165. The
    target is refused naming its velocities, the stream holds within the limit, and a goal
    after it is accepted (the robot is not left beyond a limit that every goal would refuse).
    """
    from traj_node.ros.conversions import joint_goal_from_msg

    runner, servo, statuses = servo_runner(**J1_WITHIN_1)
    assert servo.offer(servo_target(JOINTS, [0.99, 0.0, 0.0], [1.0, 0.0, 0.0]))
    now, commanded = 0.0, []
    for _ in range(int(2 * RATE_HZ)):
        now += PERIOD
        commanded.append(runner.step(now).positions.copy())
    assert_allclose(commanded, 0.0, atol=0.0)  # nothing moved
    assert (servo.taken, servo.refused) == (0, 1)
    assert statuses[-1].state == 'refused'
    assert statuses[-1].reason.startswith(
        "servo target refused: points[0].velocities of joint 'j1' leave no room to stop after "
        'the target within its position limits: the motion reaches 1.165')
    # Passed at 0.3 rad/s it stops within the limit: taken, and the stream stays within it.
    assert servo.offer(servo_target(JOINTS, [0.9, 0.0, 0.0], [0.3, 0.0, 0.0]))
    for _ in range(int(2 * RATE_HZ)):
        now += PERIOD
        commanded.append(runner.step(now).positions.copy())
    assert servo.taken == 1
    assert max(c[0] for c in commanded) <= 1.0
    runner.submit_joint_goal(joint_goal_from_msg(servo_target(JOINTS, [0.5, 0.0, 0.0]), 100))
    assert statuses[-1].state == 'accepted', statuses[-1]


def servoing():
    """Return ``(runner, servo, now)``: 100 ticks into the servo motion to 0.5 on every joint."""
    runner, servo, _ = servo_runner()
    assert servo.offer(servo_target(JOINTS, [0.5, 0.5, 0.5]))
    now = 0.0
    for _ in range(100):
        now += PERIOD
        runner.step(now)
    return runner, servo, now


def test_a_stop_of_a_servo_motion_says_it_stops_the_motion():
    runner, servo, now = servoing()
    assert runner.moving
    assert runner.stop() == (True, 'stopping the motion in progress (no goal was running)')
    assert runner.stop() == (True, 'stopping the motion in progress (no goal was running)')
    for _ in range(1000):
        now += PERIOD
        if not runner.step(now).working:
            break
    assert runner.stop() == (True, 'at rest: nothing was running')


def test_a_target_converted_across_a_stop_is_dropped_and_the_stop_holds():
    """
    Check that a target received before a stop, and stored after it, is never taken.

    The subscription converts a target while ``~/stop`` clears the slot and stops: the
    target belongs before the stop, so the stream comes to rest short of it.
    """
    runner, servo, now = servoing()
    converting, release = threading.Event(), threading.Event()
    convert = servo._convert

    def held_convert(msg):  # the intake thread, held between its conversion and the slot
        converted = convert(msg)
        converting.set()
        assert release.wait(5.0)
        return converted

    servo._convert = held_convert
    offered = []
    intake = threading.Thread(
        target=lambda: offered.append(servo.offer(servo_target(JOINTS, [0.9, 0.9, 0.9]))))
    intake.start()
    assert converting.wait(5.0)
    servo.clear()  # what ~/stop does: clear the slot, then stop
    runner.stop()
    release.set()
    intake.join(5.0)
    assert offered == [False]
    for _ in range(1000):
        now += PERIOD
        setpoint = runner.step(now)
        if not setpoint.working:
            break
    assert not setpoint.working
    assert (setpoint.positions < 0.5).all()  # stopped short of 0.5, never driven on to 0.9
    assert servo.taken == 1
    servo._convert = convert
    assert servo.offer(servo_target(JOINTS, [0.2, 0.2, 0.2]))  # sent after it: servos again
