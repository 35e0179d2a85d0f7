"""
traj-record: a goal recorded into a rosbag2 mcap bag and read back.

The setpoints, the plan and the statuses in the bag are the ones the node published, the
Trajectory read back passes through every recorded setpoint, and traj-plan plot draws it.
"""

import os
import signal
import subprocess
import sys

from conftest import joint_goal, JOINTS
import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.core.errors import InvalidInputError
from traj_node.tools import record


def stamp_of(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_a_recorded_goal_reads_back_sample_for_sample(ros, tmp_path):
    # A deep setpoint history, so that on a loaded machine no subscriber loses one.
    ros.start_node(setpoint_type='joint_trajectory', **{
        f'qos_overrides.{ros.namespace}/traj_node/setpoint.publisher.depth': 1000})
    bag = tmp_path / 'demo'
    recorder, writer = record.make_recorder(bag, ros.namespace + '/traj_node',
                                            context=ros.context)
    ros.add(recorder)
    ros.spin_until(lambda: writer.counts[ros.namespace + '/traj_node/setpoint'] > 5,
                   what="the recorder's first setpoints")
    start = len(ros.setpoints)
    accepted = ros.next_status(ros.send(joint_goal(JOINTS, [[0.6, -0.4, 0.8]])), timeout=15)
    assert accepted['state'] == 'accepted', accepted
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=6)
    ros.spin_for(0.3)
    writer.close()
    assert (bag / 'metadata.yaml').is_file() and list(bag.glob('*.mcap'))

    contents = record.read_bag(bag)
    names = record.topics(ros.namespace + '/traj_node')
    assert set(contents) == set(names.values())
    # Setpoints: every one the test received during the goal is in the bag, same values.
    recorded = {stamp_of(m): m.points[0] for _, m in contents[names['setpoints']]}
    first, last = min(recorded), max(recorded)
    seen = [m for m in ros.setpoints[start:] if first <= stamp_of(m) <= last]
    matched = [m for m in seen if stamp_of(m) in recorded]
    assert len(matched) == len(seen) > 100
    for msg in matched:
        point = recorded[stamp_of(msg)]
        assert_allclose(point.positions, msg.points[0].positions, rtol=0, atol=0)
        assert_allclose(point.velocities, msg.points[0].velocities, rtol=0, atol=0)
    # The Trajectory read back passes through every recorded setpoint (p, v, a).
    trajectory, t0 = record.setpoint_trajectory(bag)
    times, positions, velocities, accelerations, joint_names = record.setpoint_samples(
        contents)
    assert joint_names == JOINTS and t0 == times[0]
    stamps = record.setpoint_stamps_ns(contents)
    assert_allclose(stamps * 1e-9, times, rtol=0, atol=1e-6)
    sampled = trajectory.sample((stamps - stamps[0]) * 1e-9)
    assert_allclose(sampled.positions, positions, atol=1e-9)
    assert_allclose(sampled.velocities, velocities, atol=1e-9)
    assert_allclose(positions[-1], [0.6, -0.4, 0.8], atol=1e-9)
    # The plan: the one the node published, exact through its knots.
    plan, plan_start = record.plan_trajectory(bag)
    published = ros.trajectories[-1]
    assert plan_start == stamp_of(published)
    assert_allclose(plan.duration, float(accepted['duration']), atol=1e-6)
    assert_allclose(plan.sample([plan.duration]).positions[0], [0.6, -0.4, 0.8], atol=1e-9)
    # Read back from a bag, neither has waypoints to mark: only their start and end.
    assert_allclose(plan.waypoint_times, [plan.start_time, plan.end_time])
    assert_allclose(trajectory.waypoint_times, [0.0, trajectory.duration])
    # The statuses, in order.
    states = [s['state'] for s in record.statuses(bag) if s['goal_id'] == accepted['goal_id']]
    assert states == ['accepted', 'executing', 'succeeded']


def test_traj_plan_plot_draws_a_bag(ros, tmp_path):
    from traj_node.tools.cli import main

    ros.start_node()  # joint_state setpoints: positions and velocities
    bag = tmp_path / 'stream'
    recorder, writer = record.make_recorder(bag, ros.namespace + '/traj_node',
                                            context=ros.context)
    ros.add(recorder)
    accepted = ros.next_status(ros.send(joint_goal(JOINTS, [[0.3, 0.2, -0.1]])), timeout=15)
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=6)
    writer.close()
    out = tmp_path / 'stream.png'
    assert main(['plot', str(bag), '--out', str(out)]) == 0
    assert out.stat().st_size > 10000
    assert main(['plot', str(bag), '--source', 'plan', '--out', str(tmp_path / 'p.png')]) == 0
    trajectory, _ = record.setpoint_trajectory(bag)
    assert_allclose(trajectory.sample([trajectory.duration]).positions[0], [0.3, 0.2, -0.1],
                    atol=1e-9)


def test_bad_bags_are_named(tmp_path):
    with pytest.raises(InvalidInputError, match="bag '.*nothing' does not exist"):
        record.read_bag(tmp_path / 'nothing')
    (tmp_path / 'junk').mkdir()
    with pytest.raises(InvalidInputError, match='cannot be read'):
        record.read_bag(tmp_path / 'junk')
    (tmp_path / 'exists').mkdir()
    with pytest.raises(InvalidInputError, match='exists: a bag is never written over'):
        record.BagWriter(tmp_path / 'exists')


def write_setpoint_bag(path, epoch_s, rate_hz=1000.0, seconds=1.0):
    """Write a bag of JointState setpoints q = t^2 / 2 (acceleration 1) from ``epoch_s``."""
    store = record._typestore()
    joint_state = store.types['sensor_msgs/msg/JointState']
    header, stamp = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    writer = record.BagWriter(path)
    topic = '/traj_node/setpoint'
    writer.add(topic, 'sensor_msgs/msg/JointState')
    period_ns = round(1e9 / rate_hz)
    for k in range(round(seconds * rate_hz)):
        t, stamp_ns = k * period_ns * 1e-9, epoch_s * 10**9 + k * period_ns
        msg = joint_state(
            header=header(stamp=stamp(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
                          frame_id=''),
            name=['j1'], position=np.array([0.5 * t * t]), velocity=np.array([t]),
            effort=np.array([], dtype=float))
        writer.write(topic, stamp_ns, store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    writer.close()


def test_a_stream_stamped_at_a_present_day_epoch_reads_back_to_the_nanosecond(tmp_path):
    # Seconds since the epoch in a float step by 2.4e-7 s; over 1 ms setpoint periods that
    # error made the read-back accelerations anything from 0.03 to 2 for a true 1.
    bag = tmp_path / 'stream'
    write_setpoint_bag(bag, 1_798_097_700)
    trajectory, start = record.setpoint_trajectory(bag)
    assert start == pytest.approx(1_798_097_700.0, abs=1e-6)
    assert_allclose(np.diff(trajectory.breaks), 1e-3, rtol=0, atol=1e-12)
    sample = trajectory.sample(np.linspace(0.01, trajectory.duration - 0.01, 2001))
    assert_allclose(sample.accelerations, 1.0, rtol=0, atol=1e-3)
    assert_allclose(record.setpoint_stamps_ns(record.read_bag(bag))[:2],
                    [1_798_097_700 * 10**9, 1_798_097_700 * 10**9 + 10**6], rtol=0, atol=0)
    # A thousand knots, none of them a waypoint: the plot marks the start and end only.
    assert_allclose(trajectory.waypoint_times, [0.0, trajectory.duration])


def traj_record(*argv, timeout=60):
    return subprocess.run([sys.executable, '-m', 'traj_node.tools.record', *map(str, argv)],
                          capture_output=True, text=True, timeout=timeout)


def test_traj_record_refuses_an_unknown_option_and_a_negative_duration(tmp_path):
    # A misspelt option used to go to rclpy, which ignored it: recording until killed.
    done = traj_record(tmp_path / 'typo', '--setpoint-type', 'joint_state', '--durtion', '1',
                       timeout=30)
    assert done.returncode == 2 and 'unrecognized arguments: --durtion 1' in done.stderr
    done = traj_record(tmp_path / 'negative', '--setpoint-type', 'joint_state', '--duration',
                       '-5')
    assert done.returncode == 2 and 'argument --duration: got -5' in done.stderr
    assert not (tmp_path / 'typo').exists() and not (tmp_path / 'negative').exists()


def test_traj_record_without_setpoints_is_an_error_naming_the_cause(tmp_path):
    bag = tmp_path / 'empty'
    done = traj_record(bag, '--namespace', '/nobody_here', '--setpoint-type', 'joint_state',
                       '--duration', '0.5', '--ros-args', '--log-level', 'warn')
    assert done.returncode == 1, done.stderr
    assert ('traj-record: error: recorded no setpoints: no publisher of /nobody_here/setpoint'
            in done.stderr)
    assert (bag / 'metadata.yaml').is_file() and 'Traceback' not in done.stderr


# Started with SIGINT ignored, as a shell script's background job is (`traj-record OUT &`,
# then `kill -INT`): Python then raises no KeyboardInterrupt, and rclpy's own handler used to
# shut the context down under the executor (a traceback, exit 1).
START_WITH_SIGINT_IGNORED = (
    'import runpy, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); '
    "sys.argv[0] = 'traj-record'; runpy.run_module('traj_node.tools.record', "
    "run_name='__main__')")


@pytest.mark.parametrize('ignored', [False, True], ids=['sigint-default', 'sigint-ignored'])
def test_traj_record_stopped_by_ctrl_c_writes_the_bag_and_exits_0(ros, tmp_path, ignored):
    ros.start_node()  # joint_state setpoints, streamed while it holds
    bag = tmp_path / 'interrupted'
    start = ['-c', START_WITH_SIGINT_IGNORED] if ignored else ['-m', 'traj_node.tools.record']
    recorder = subprocess.Popen(
        [sys.executable, *start, str(bag), '--namespace', ros.namespace + '/traj_node'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        ros.spin_until(lambda: any(bag.glob('*.mcap')) or recorder.poll() is not None,
                       timeout=30, what='traj-record to open its bag')
        ros.spin_for(2.0)
        recorder.send_signal(signal.SIGINT)
        ros.spin_until(lambda: recorder.poll() is not None, timeout=20,
                       what='traj-record to stop')
        _, err = recorder.communicate(timeout=5)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
    assert recorder.returncode == 0, err
    assert 'Traceback' not in err and f'traj-record: wrote {bag}' in err
    assert len(record.read_bag(bag)[ros.namespace + '/traj_node/setpoint']) > 10
