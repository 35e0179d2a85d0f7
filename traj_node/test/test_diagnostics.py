"""
/diagnostics: the levels and the node's 1 Hz report.

The levels at their thresholds (pure), and the node's 1 Hz report of its stream, goals and
joint_states through the topic: only published setpoints count, the rate window starts with
each stream, a lifecycle node reports from configure on, and the publisher takes
qos_overrides.
"""

import time

from conftest import joint_goal, JOINTS, LIMITS
import pytest
from traj_node.ros.diagnostics import (
    ERROR,
    evaluate,
    MIN_RATE_PERIODS,
    OK,
    Thresholds,
    WARN,
    Window,
)

RATE = 200.0


def window(**changes):
    values = {'control_rate': RATE, 'seconds': 1.0, 'ticks': 200, 'overruns': 0,
              'total_overruns': 0, 'lateness': 0.0, 'total_lateness': 0.0,
              'since_last_tick': 0.002, 'running': True,
              'joint_states_age': 0.01}
    values.update(changes)
    return Window(**values)


def levels(w, limits=Thresholds()):
    return {task: (level, message) for task, level, message, _ in evaluate(w, limits)}


def test_a_healthy_window_is_ok_with_its_figures():
    reports = evaluate(window(plan_times=(0.002, 0.004), active_goal='7'))
    assert [(task, level) for task, level, *_ in reports] == [
        ('setpoint stream', OK), ('goals', OK), ('joint_states', OK)]
    stream = dict(reports[0][3])
    assert stream['achieved rate (Hz)'] == '200.0' and stream['target rate (Hz)'] == '200'
    assert stream['overruns (total)'] == '0'
    goals = dict(reports[1][3])
    assert goals == {'active goal': '7', 'plans (last window)': '2',
                     'last planning time (ms)': '4.000', 'mean planning time (ms)': '3.000',
                     'max planning time (ms)': '4.000'}
    assert reports[1][2] == 'goal 7 active'


def test_rate_warns_below_its_fraction_and_not_at_it():
    assert levels(window(ticks=190))['setpoint stream'][0] == OK        # 0.95 exactly
    level, message = levels(window(ticks=189))['setpoint stream']
    assert level == WARN and message == 'rate 189.0 Hz below 0.95 x 200 Hz'


def test_overruns_and_lateness_warn():
    level, message = levels(window(overruns=3, total_overruns=5))['setpoint stream']
    assert (level, message) == (WARN, '3 deadlines skipped in the last window')
    # 0.5 periods = 2.5 ms at 200 Hz
    assert levels(window(lateness=0.0025))['setpoint stream'][0] == OK
    level, message = levels(window(lateness=0.0026))['setpoint stream']
    assert (level, message) == (WARN, 'a setpoint 2.600 ms late (more than 0.5 periods)')


def test_a_stalled_stream_is_an_error():
    assert levels(window(since_last_tick=0.25))['setpoint stream'][0] == OK
    level, message = levels(window(since_last_tick=0.3))['setpoint stream']
    assert (level, message) == (ERROR, 'stream stalled: no setpoint for 0.300 s (more than '
                                       '0.25 s)')
    level, message = levels(window(running=False))['setpoint stream']
    assert (level, message) == (ERROR, 'stream stalled: the streaming thread has ended')
    level, message = levels(window(since_last_tick=None, ticks=0))['setpoint stream']
    assert level == ERROR and 'for the whole window' in message
    # A stream meant to be off (a deactivated lifecycle node) is no fault.
    assert levels(window(streaming=False, running=False, ticks=0))['setpoint stream'] == (
        OK, 'inactive: not streaming')


def test_the_rate_is_judged_over_40_periods_or_more():
    # 40 periods at 200 Hz are 0.2 s: a shorter window (a stream just started, or a
    # simulation standing still) has no rate yet, and that is no fault.
    assert MIN_RATE_PERIODS == 40
    short = window(seconds=0.195, ticks=20)
    assert levels(short)['setpoint stream'] == (
        OK, 'streaming (no rate yet: under 40 periods in the window)')
    assert dict(evaluate(short)[0][3])['achieved rate (Hz)'] == '-'
    assert levels(window(seconds=0.0, ticks=0))['setpoint stream'][0] == OK
    assert levels(window(seconds=0.2, ticks=40))['setpoint stream'] == (
        OK, 'streaming at 200.0 Hz')
    assert levels(window(seconds=0.2, ticks=37))['setpoint stream'] == (
        WARN, 'rate 185.0 Hz below 0.95 x 200 Hz')
    # Too short for a rate, but a stall is a stall.
    assert levels(window(seconds=0.1, ticks=0, since_last_tick=0.3))['setpoint stream'][0] \
        == ERROR


def test_slow_plans_and_stale_or_refused_joint_states_warn():
    limits = Thresholds(max_planning_time=0.1, max_joint_states_age=0.2)
    assert levels(window(plan_times=(0.1,)), limits)['goals'][0] == OK
    assert levels(window(plan_times=(0.05, 0.101)), limits)['goals'] == (
        WARN, 'a plan took 101.000 ms (more than 0.1 s)')
    assert levels(window(joint_states_age=0.2), limits)['joint_states'][0] == OK
    assert levels(window(joint_states_age=0.25), limits)['joint_states'] == (
        WARN, 'the last reading is 0.250 s old (more than 0.2 s)')
    assert levels(window(joint_states_age=None))['joint_states'] == (
        WARN, 'no joint_states received')
    assert levels(window(joint_states_problem="position of joint 'j1' is nan"))[
        'joint_states'] == (WARN, "readings refused: position of joint 'j1' is nan")


# -- the node ---------------------------------------------------------------------------------
def record_reports(ros, node):
    """Return the list the node's /diagnostics reports go to, as (arrival time, message)."""
    from diagnostic_msgs.msg import DiagnosticArray

    reports = []
    ros.client.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: reports.append(
        (time.monotonic(), msg)) if msg.status and msg.status[0].hardware_id
        == node.get_fully_qualified_name() else None, 10)
    return reports


def after(reports, start):
    return [msg for t, msg in reports if t > start]


def stream_status(msg):
    status = next(s for s in msg.status if s.name.endswith(': setpoint stream'))
    return status, {kv.key: kv.value for kv in status.values}


def assert_streaming_at_the_rate(msg):
    """Check a report of a stream at RATE (WARN only for deadlines this machine skipped)."""
    status, values = stream_status(msg)
    rate, skipped = float(values['achieved rate (Hz)']), int(values['overruns (last window)'])
    assert rate >= 0.8 * RATE, values
    assert status.level == (OK if rate >= 0.95 * RATE and skipped == 0 else WARN), (
        status.message, values)


def test_the_node_reports_once_a_second_on_diagnostics(ros):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    node = ros.start_node()
    reports = []
    ros.client.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: reports.append(
        (time.monotonic(), msg)), 10)

    def mine():
        return [(t, {s.name: s for s in msg.status}) for t, msg in reports
                if msg.status and msg.status[0].hardware_id == node.get_fully_qualified_name()]

    # The publisher's default depth, as rclpy's QoS override parameter reads it back.
    assert node.get_parameter('qos_overrides./diagnostics.publisher.depth').value == 10
    ros.spin_until(lambda: len(mine()) >= 2, timeout=4, what='two diagnostics reports')
    (t0, first), (t1, second) = mine()[:2]
    assert t1 - t0 == pytest.approx(1.0, abs=0.3)
    stream = second['traj_node: setpoint stream']
    values = {kv.key: kv.value for kv in stream.values}
    assert values['target rate (Hz)'] == '200'
    # Every deadline of the window was either streamed or skipped (an overrun).
    rate, skipped = float(values['achieved rate (Hz)']), int(values['overruns (last window)'])
    assert rate + skipped / (t1 - t0) == pytest.approx(RATE, rel=0.1)
    # OK at the full rate; WARN only where this loaded machine made the stream skip.
    assert stream.level == (OK if rate >= 0.95 * RATE and skipped == 0 else WARN), values
    # No driver publishes joint_states here: said so.
    assert second['traj_node: joint_states'].level == WARN
    assert second['traj_node: joint_states'].message == 'no joint_states received'

    # A driver at 50 Hz: fresh. A goal: active, with its planning time.
    driver = ros.client.create_publisher(JointState, 'joint_states', 10)
    feeding = ros.client.create_timer(0.02, lambda: driver.publish(JointState(
        name=JOINTS, position=[0.0, 0.0, 0.0])))
    sent = time.monotonic()
    accepted = ros.next_status(ros.send(joint_goal(JOINTS, [[4.0, -4.0, 5.0]])), timeout=15)
    assert accepted['state'] == 'accepted', accepted
    ros.wait_state(accepted['goal_id'], 'executing')

    def active_report():
        return next((r for t, r in mine() if t > sent and {
            kv.key: kv.value for kv in r['traj_node: goals'].values}['active goal']
            == accepted['goal_id']), None)

    ros.spin_until(active_report, timeout=3, what='a report with the goal active')
    report = active_report()
    # The plan is counted in the window it finished in.
    planned = [{kv.key: kv.value for kv in r['traj_node: goals'].values}
               for t, r in mine() if t > sent]
    goals = next(g for g in planned if int(g['plans (last window)']) >= 1)
    assert 0.0 < float(goals['max planning time (ms)']) < 5000.0
    assert report['traj_node: joint_states'].level == OK
    age = float({kv.key: kv.value for kv in report['traj_node: joint_states'].values}['age (s)'])
    assert 0.0 <= age < 0.5

    # The driver stops: after 0.5 s its last reading is reported stale.
    ros.client.destroy_timer(feeding)
    stopped = time.monotonic()
    ros.spin_until(lambda: mine()[-1][0] > stopped + 0.7, timeout=3, what='a later report')
    status = mine()[-1][1]['traj_node: joint_states']
    assert status.level == WARN and status.message.startswith('the last reading is ')


def test_a_stream_with_nothing_to_publish_is_stalled_until_setpoints_flow(ros):
    from sensor_msgs.msg import JointState

    # No start state (no initial_positions, no joint_states): the ticks publish nothing.
    node = ros.start_node(initial_positions=None)
    reports = record_reports(ros, node)
    ros.spin_until(lambda: len(reports) >= 2, timeout=4, what='two diagnostics reports')
    assert ros.setpoints == []
    status, values = stream_status(reports[1][1])
    assert status.level == ERROR and status.message.startswith('stream stalled: no setpoint for ')
    assert float(values['time since last setpoint (s)']) > 0.5  # since the stream started
    assert values['achieved rate (Hz)'] == '0.0'

    # A driver's readings give the start state, a goal the first setpoints: from then on the
    # stream publishes (the goal's motion, then the hold), and the setpoints are counted.
    driver = ros.client.create_publisher(JointState, 'joint_states', 10)
    ros.client.create_timer(0.02, lambda: driver.publish(JointState(
        name=JOINTS, position=[0.0, 0.0, 0.0])))
    ros.spin_until(lambda: node.runner.measured_at is not None, what='a joint_states reading')
    accepted = ros.next_status(ros.send(joint_goal(JOINTS, [[0.1, 0.0, 0.0]])), timeout=15)
    assert accepted['state'] == 'accepted', accepted
    ros.spin_until(lambda: ros.setpoints, timeout=4, what='setpoints')
    flowing = time.monotonic()
    ros.spin_until(lambda: len(after(reports, flowing + 1.05)) >= 1, timeout=4,
                   what='a report of a window with setpoints')
    assert_streaming_at_the_rate(after(reports, flowing + 1.05)[0])


def test_a_lifecycle_node_reports_from_configure_and_each_activate_starts_the_rate(ros):
    from rclpy.parameter import Parameter
    from traj_node.ros.lifecycle_node import LifecycleTrajNode

    node = ros.add(LifecycleTrajNode(
        context=ros.context, namespace=ros.namespace, parameter_overrides=[
            Parameter(name, value=value) for name, value in dict(
                joint_names=JOINTS, initial_positions=[0.0, 0.0, 0.0], control_rate=RATE,
                **LIMITS).items()]))
    reports = record_reports(ros, node)
    # Unconfigured: no /diagnostics (they come with the endpoints configure creates).
    ros.spin_for(1.3)
    assert reports == []
    node.trigger_configure()
    ros.spin_until(lambda: reports, timeout=3, what='a report once configured')
    assert stream_status(reports[0][1])[0].message == 'inactive: not streaming'
    assert stream_status(reports[0][1])[0].level == OK
    for _ in range(2):
        # Activated half a report period after a report: the next report's rate is over the
        # half period the stream ran, not over the whole period.
        count = len(reports)
        ros.spin_until(lambda: len(reports) > count, timeout=3, what='a report')
        ros.spin_for(max(0.0, reports[-1][0] + 0.5 - time.monotonic()))
        node.trigger_activate()
        activated = time.monotonic()
        ros.spin_until(lambda: len(after(reports, activated)) >= 2, timeout=4,
                       what='two reports after activate')
        for msg in after(reports, activated)[:2]:
            assert_streaming_at_the_rate(msg)
        node.trigger_deactivate()
        deactivated = time.monotonic()
        ros.spin_until(lambda: after(reports, deactivated), timeout=3,
                       what='a report after deactivate')
        assert stream_status(after(reports, deactivated)[0])[0].message == \
            'inactive: not streaming'


def test_the_diagnostics_publisher_takes_qos_overrides(ros):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    prefix = 'qos_overrides./diagnostics.publisher.'
    node = ros.start_node(**{prefix + 'reliability': 'best_effort', prefix + 'depth': 1})
    assert node.get_parameter(prefix + 'depth').value == 1

    def publishers():
        return [info for info in ros.client.get_publishers_info_by_topic('/diagnostics')
                if info.node_namespace == ros.namespace]

    ros.spin_until(publishers, what='the /diagnostics publisher in the graph')
    assert publishers()[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    reports = []
    ros.client.create_subscription(
        DiagnosticArray, '/diagnostics', reports.append,
        QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    ros.spin_until(lambda: any(msg.status[0].hardware_id == node.get_fully_qualified_name()
                               for msg in reports if msg.status), timeout=3,
                   what='a report to a best-effort subscriber')
