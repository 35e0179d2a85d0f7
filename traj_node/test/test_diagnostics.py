"""
/diagnostics: the levels and the node's 1 Hz report.

The levels at their thresholds (pure), and the node's 1 Hz report of its stream, goals and
joint_states through the topic.
"""

import time

from conftest import joint_goal, JOINTS
import pytest
from traj_node.ros.diagnostics import ERROR, evaluate, OK, Thresholds, WARN, Window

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
