"""
Teach and playback.

The recorder on synthetic joint-state streams, the request it writes, the JointTrajectory goal,
and ``traj-teach play``/``record`` against a test node.
"""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from traj_node.core.errors import InvalidInputError
from traj_node.core.limits import check_limits
from traj_node.core.request import Limits
from traj_node.tools.teach import joint_trajectory_dict, playback, TeachRecorder
import yaml

JOINTS3 = ['j1', 'j2', 'j3']
RATE_HZ = 100.0
STILL_TIME_S = 0.5
LIMITS = {'max_velocity': [1.0, 1.2, 1.5], 'max_acceleration': [3.0, 3.0, 4.0]}


def taught_stream(seed, with_velocities):
    """
    Build a seeded joint-state stream.

    Holds at 4 true poses (kept), a 0.2 s pause on the way (too short), a hold 0.01 from the
    previous pose (too close); quintic moves between.

    :returns: (states [(t, q, v or None)], the (4, 3) true poses, the (4,) hold start times)
    """
    rng = np.random.default_rng(seed)
    steps = rng.uniform(0.3, 1.0, (3, 3)) * rng.choice([-1.0, 1.0], (3, 3))
    poses = np.cumsum(np.vstack([rng.uniform(-0.5, 0.5, 3), steps]), axis=0)
    pause = 0.5 * (poses[0] + poses[1])
    targets = [(poses[0], 0.8, True), (pause, 0.2, False), (poses[1], 0.8, True),
               (poses[2], 0.8, True), (poses[2] + 0.01, 0.8, False), (poses[3], 0.8, True)]
    states, hold_starts, t, dt = [], [], 0.0, 1.0 / RATE_HZ
    previous = None
    for target, hold_s, kept in targets:
        if previous is not None:   # quintic rest-to-rest move, 0.6 s
            for s in np.arange(dt, 0.6, dt) / 0.6:
                shape = 10 * s**3 - 15 * s**4 + 6 * s**5
                rate = (30 * s**2 - 60 * s**3 + 30 * s**4) / 0.6
                states.append((t, previous + (target - previous) * shape,
                               (target - previous) * rate))
                t += dt
        if kept:
            hold_starts.append(t)
        for _ in range(int(hold_s * RATE_HZ)):
            states.append((t, target + rng.normal(0, 1e-5, 3), rng.normal(0, 1e-4, 3)))
            t += dt
        previous = target
    if not with_velocities:
        states = [(t, q, None) for t, q, _ in states]
    return states, poses, np.array(hold_starts)


def auto_recorder(states):
    recorder = TeachRecorder(JOINTS3, still_velocity=0.01, still_time_s=STILL_TIME_S,
                             min_separation=0.05, auto=True)
    stored = [recorder.add_state(t, q, v) for t, q, v in states]
    return recorder, [k for k, pose in enumerate(stored) if pose is not None]


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_auto_mode_with_velocities_records_exactly_the_still_poses(seed):
    states, poses, hold_starts = taught_stream(seed, with_velocities=True)
    recorder, _ = auto_recorder(states)
    assert len(recorder.poses) == 4   # not the short pause, not the near duplicate
    # The mean over the still span: noise 1e-5 averaged over >= 50 states.
    assert_allclose(recorder.positions, poses, atol=1e-5)
    # Stored once the arm has been still for still_time_s (its span starts in the last
    # few ms of the deceleration, when |v| drops below still_velocity; one state late at
    # most, as the summed times round).
    delay = recorder.times - hold_starts
    latest = STILL_TIME_S + 1 / RATE_HZ + 1e-9
    assert ((delay > STILL_TIME_S - 0.05) & (delay <= latest)).all(), delay


@pytest.mark.parametrize('seed', [3, 4])
def test_auto_mode_without_velocities_uses_the_position_band(seed):
    states, poses, _ = taught_stream(seed, with_velocities=False)
    recorder, _ = auto_recorder(states)
    assert len(recorder.poses) == 4
    # The still band is still_velocity * still_time_s = 0.005: the span may begin in the
    # last creep of the arrival, so the mean lies within the band of the true pose.
    assert_allclose(recorder.positions, poses, atol=0.005)


def test_auto_mode_stores_once_per_still_span():
    recorder = TeachRecorder(['a'], still_time_s=0.5, auto=True)
    stored = [recorder.add_state(k * 0.01, [0.3], [0.0]) for k in range(300)]   # 3 s still
    assert sum(pose is not None for pose in stored) == 1
    assert stored[50] is not None and stored[50].time == pytest.approx(0.5)


def test_manual_record_stores_the_latest_state_and_auto_off_never_records():
    recorder = TeachRecorder(['a', 'b'], min_separation=0.05)
    with pytest.raises(InvalidInputError, match='no joint state received yet'):
        recorder.record()
    for k in range(200):   # still for 2 s: auto mode is off
        assert recorder.add_state(k * 0.01, [0.1, 0.2], [0.0, 0.0]) is None
    assert recorder.poses == []
    pose = recorder.record()
    assert_array_equal(pose.positions, [0.1, 0.2])
    assert pose.time == pytest.approx(1.99)
    recorder.add_state(2.0, [0.13, 0.22])
    with pytest.raises(InvalidInputError,
                       match=r'differs from pose 0 by at most 0.03 .*min_separation = 0.05'):
        recorder.record()
    recorder.add_state(2.1, [0.5, -0.4])
    recorder.record()
    assert_array_equal(recorder.positions, [[0.1, 0.2], [0.5, -0.4]])
    assert_array_equal(recorder.remove_last().positions, [0.5, -0.4])
    assert len(recorder.poses) == 1


def manual_recorder(poses, names=JOINTS3):
    recorder = TeachRecorder(names)
    for k, pose in enumerate(poses):
        recorder.add_state(float(k), pose)
        recorder.record()
    return recorder


def test_taught_request_plans_with_cubic_through_the_taught_poses():
    rng = np.random.default_rng(7)
    poses = np.cumsum(rng.uniform(0.2, 0.8, (5, 3)) * rng.choice([-1, 1], (5, 3)), axis=0)
    recorder = manual_recorder(poses)
    request = recorder.to_request('cubic', via_velocity='heuristic', limits=LIMITS)
    assert 'time' not in request['waypoints'][0]   # the planner times it from the limits
    assert request['options'] == {'via_velocity': 'heuristic'}
    trajectory = playback(request)
    assert trajectory.method == 'cubic'
    assert_allclose(trajectory.sample(trajectory.waypoint_times).positions, poses, atol=1e-12)
    check_limits(trajectory, Limits.create(JOINTS3, **LIMITS))
    # Synchronised and time-optimal for its profile: some limit is just met.
    sample = trajectory.sample_uniform(0.001)
    usage = max((np.abs(sample.velocities) / LIMITS['max_velocity']).max(),
                (np.abs(sample.accelerations) / LIMITS['max_acceleration']).max())
    assert usage == pytest.approx(1.0, abs=1e-3)


def test_timed_request_keeps_the_recorded_times_from_zero():
    recorder = TeachRecorder(['a'])
    for t, q in ((10.0, 0.0), (12.5, 1.0), (14.0, 0.5)):
        recorder.add_state(t, [q])
        recorder.record()
    request = recorder.to_request(timed=True)
    assert [w['time'] for w in request['waypoints']] == [0.0, 2.5, 4.0]
    trajectory = playback(request)
    assert_allclose(trajectory.waypoint_times, [0.0, 2.5, 4.0])
    assert_allclose(trajectory.sample([0.0, 2.5, 4.0]).positions[:, 0], [0.0, 1.0, 0.5])


def test_yaml_round_trip_is_exact_and_the_file_is_a_traj_plan_request(tmp_path):
    rng = np.random.default_rng(11)
    poses = rng.uniform(-np.pi, np.pi, (4, 3))   # full-precision floats
    recorder = manual_recorder(poses)
    path = recorder.save(tmp_path / 'taught.yaml', 'quintic', limits=LIMITS,
                         via_velocity='continuous')
    loaded = TeachRecorder.load(path)
    assert loaded.joint_names == JOINTS3
    assert_array_equal(loaded.positions, poses)
    assert loaded.times is None
    data = yaml.safe_load(open(path))
    assert data['method'] == 'quintic' and data['limits']['max_velocity'] == [1.0, 1.2, 1.5]
    trajectory = playback(str(path))
    assert_allclose(trajectory.sample(trajectory.waypoint_times).positions, poses, atol=1e-12)
    from traj_node.tools.cli import main as traj_plan

    assert traj_plan(['plan', str(path), '--dt', '0.1', '--format', 'csv']) == 0


def test_joint_trajectory_yaml_is_a_goal_the_node_times_itself():
    from traj_node.ros.conversions import joint_goal_from_msg
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    poses = [[0.1, -0.2], [0.7, 0.4]]
    recorder = manual_recorder(poses, names=['a', 'b'])
    text = recorder.to_joint_trajectory_yaml()
    assert text.splitlines()[-1] == (
        '  - {positions: [0.7, 0.4], time_from_start: {sec: 0, nanosec: 0}}')
    data = yaml.safe_load(text)
    assert data == joint_trajectory_dict(['a', 'b'], poses)
    # The same layout as the repository's own goal examples.
    example = yaml.safe_load(open(os.path.join(os.path.dirname(__file__), '..', 'msg_examples',
                                               'joint_goal_multi.yaml')))
    assert set(example) == set(data) and set(example['points'][0]) == set(data['points'][0])
    assert data['points'][1] == {'positions': [0.7, 0.4],
                                 'time_from_start': {'sec': 0, 'nanosec': 0}}
    # Filled into the message as `ros2 topic pub` would, the node reads an untimed goal.
    msg = JointTrajectory(joint_names=data['joint_names'], points=[
        JointTrajectoryPoint(positions=p['positions']) for p in data['points']])
    goal = joint_goal_from_msg(msg, max_points=100)
    assert goal.times is None
    assert_array_equal(goal.positions, poses)


@pytest.mark.parametrize('call, match', [
    (lambda r: r.add_state(0.0, [0.0, np.nan]), r'positions\[1\] is nan: must be finite'),
    (lambda r: r.add_state(0.0, [0.0, 1.0, 2.0]),
     r"positions has 3 values: expected 2 \(one per joint of \['a', 'b'\]\)"),
    (lambda r: r.add_state(0.0, [0.0, 1.0], [0.0]), 'velocities has 1 values: expected 2'),
    (lambda r: r.add_state(np.inf, [0.0, 1.0]), r'time\[\(\)\] is inf|time.* must be finite'),
    (lambda r: (r.add_state(1.0, [0.0, 0.0]), r.add_state(0.5, [0.0, 0.0])),
     r'time is 0.5 s, before the previous joint state at 1 s'),
    (lambda r: r.to_request(), 'no pose recorded yet: the taught path is empty'),
    (lambda r: r.remove_last(), 'nothing to remove'),
])
def test_bad_input_is_rejected_naming_the_field(call, match):
    recorder = TeachRecorder(['a', 'b'])
    with pytest.raises(InvalidInputError, match=match):
        call(recorder)


def test_bad_settings_and_request_options_are_rejected():
    with pytest.raises(InvalidInputError, match=r'still_time_s is 0.0: must be > 0'):
        TeachRecorder(['a'], still_time_s=0)
    with pytest.raises(InvalidInputError, match=r'min_separation is -1.0: must be >= 0'):
        TeachRecorder(['a'], min_separation=-1)
    with pytest.raises(InvalidInputError, match="names joint 'a' twice"):
        TeachRecorder(['a', 'a'])
    recorder = manual_recorder([[0.0], [1.0]], names=['a'])
    with pytest.raises(InvalidInputError, match='limits.max_speed is not a limit'):
        recorder.to_request(limits={'max_speed': 1.0})
    with pytest.raises(InvalidInputError, match="max_velocity of joint 'a' is -1.0: must be > 0"):
        recorder.to_request(limits={'max_velocity': -1.0, 'max_acceleration': 1.0})


def test_timed_request_of_an_untimed_file_is_rejected(tmp_path):
    path = manual_recorder([[0.0], [1.0]], names=['a']).save(tmp_path / 't.yaml')
    with pytest.raises(InvalidInputError, match='timed=True but the poses have no recorded'):
        TeachRecorder.load(path).to_request(timed=True)
    with pytest.raises(InvalidInputError, match="request file '.*missing.yaml' does not exist"):
        playback(str(tmp_path / 'missing.yaml'))


# -- traj-teach against ROS (own Context per test, see conftest.RosHarness) -----------------
def teach_command(*args):
    """``python -m traj_node.ros.teach_node ARGS`` inheriting this test run's ROS domain."""
    return [sys.executable, '-m', 'traj_node.ros.teach_node', *args]


def collect_lines(stream, lines):
    """Background reader: every line of ``stream`` appended to ``lines``."""
    def read():
        for line in stream:
            lines.append(line)
    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    return thread


def test_play_publishes_the_taught_poses_as_one_untimed_goal(ros, tmp_path):
    from trajectory_msgs.msg import JointTrajectory

    poses = [[0.1, -0.2, 0.3], [0.6, 0.4, -0.1], [-0.2, 0.0, 0.5]]
    path = manual_recorder(poses).save(tmp_path / 'taught.yaml')
    goals = []
    ros.client.create_subscription(JointTrajectory, 'traj_node/joint_goal', goals.append, 10)
    process = subprocess.Popen(
        teach_command('play', str(path), '--namespace', f'{ros.namespace}/traj_node',
                      '--timeout', '20', '--status-timeout', '0'),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        ros.spin_until(lambda: goals, timeout=30.0, what='the taught goal')
        out, err = process.communicate(timeout=20)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert 'sent 3 taught poses' in out
    (goal,) = goals
    assert list(goal.joint_names) == JOINTS3
    assert_array_equal([list(p.positions) for p in goal.points], poses)
    assert all(p.time_from_start.sec == 0 and p.time_from_start.nanosec == 0
               for p in goal.points)


def test_play_without_a_node_fails_after_the_timeout(tmp_path, capsys):
    from traj_node.ros.teach_node import main

    path = manual_recorder([[0.0], [1.0]], names=['a']).save(tmp_path / 'taught.yaml')
    started = time.monotonic()
    assert main(['play', str(path), '--namespace', '/nobody_here_' + os.urandom(4).hex(),
                 '--timeout', '0.3']) == 1
    assert time.monotonic() - started < 10
    assert 'nobody subscribes to /nobody_here_' in capsys.readouterr().err
    assert main(['play', str(tmp_path / 'none.yaml')]) == 2
    assert 'does not exist' in capsys.readouterr().err


def teach_poses(ros, poses, *args, cwd=None):
    """
    Start ``traj-teach record ARGS`` and teach ``poses`` (j1, j2) with Enter, one by one.

    The joint states list an extra joint, in another order. Returns the running process (its
    stdin open) and the lines of its output so far (still collected).
    """
    from sensor_msgs.msg import JointState

    topic = f'{ros.namespace}/joint_states'
    publisher = ros.client.create_publisher(JointState, topic, 10)
    process = subprocess.Popen(
        teach_command('record', '--joint-states-topic', topic, *args),
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ), cwd=cwd)
    lines = []
    collect_lines(process.stdout, lines)
    try:
        for k, (j1, j2) in enumerate(poses):
            msg = JointState(name=['j1', 'extra', 'j2'], position=[j1, 9.0, j2])

            def recorded():
                publisher.publish(msg)
                return any(f'pose {k} (manual)' in line for line in lines)

            ros.spin_until(lambda: publisher.get_subscription_count() > 0, timeout=30.0,
                           what="the recorder's subscription")
            # Enter until the pose is stored: under load the first press may come before the
            # recorder's first joint state ("no joint state yet"); a repeat at the same pose
            # is refused by min_separation, so it can never store a pose twice.
            deadline = time.monotonic() + 30.0
            while not recorded():
                assert time.monotonic() < deadline, f'pose {k} not recorded: {lines}'
                for _ in range(10):   # a few states first so the latest is this pose
                    publisher.publish(msg)
                    ros.spin_for(0.01)
                process.stdin.write('\n')
                process.stdin.flush()
                wait_until = time.monotonic() + 0.5
                while time.monotonic() < wait_until and not recorded():
                    ros.spin_for(0.02)
    except BaseException:
        process.kill()
        raise
    return process, lines


def finish(process, signal_number=None):
    """End a ``teach_poses`` recorder: Ctrl-D (``None``) or a signal; returns its stderr."""
    try:
        if signal_number is None:
            process.stdin.close()
        else:
            process.send_signal(signal_number)
        process.wait(timeout=20)
        return process.stderr.read()
    finally:
        process.kill()


def test_record_stores_a_pose_per_enter_and_writes_the_file_at_end_of_input(ros, tmp_path):
    out_path = tmp_path / 'taught.yaml'
    # The message lists an extra joint, in another order: the recorder picks j2, j1.
    process, _ = teach_poses(ros, ((0.25, -0.5), (1.0, 0.75)), '--out', str(out_path),
                             '--joints', 'j2,j1', '--max-velocity', '1',
                             '--max-acceleration', '2')
    err = finish(process)   # Ctrl-D: save and quit
    assert process.returncode == 0, err
    taught = TeachRecorder.load(out_path)
    assert taught.joint_names == ['j2', 'j1']
    assert_array_equal(taught.positions, [[-0.5, 0.25], [0.75, 1.0]])
    assert playback(str(out_path)).duration > 0


def start_continuous_recorder(ros, out, *arguments):
    """
    Start ``traj-teach record --continuous --out OUT`` on the test's joint_states topic.

    Returns ``(process, publisher, lines)`` once it is recording: the publisher of that
    topic, and the list its stdout lines are collected into.
    """
    topic = f'{ros.namespace}/joint_states'
    publisher = ros.client.create_publisher(type(joint_state([], [], 0)), topic, 100)
    process = subprocess.Popen(
        [teach_script(), 'record', '--continuous', '--out', str(out), *arguments,
         '--joint-states-topic', topic, '--node-name', 'rec_' + os.urandom(3).hex()],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ))
    lines = []
    collect_lines(process.stdout, lines)
    try:
        ros.spin_until(lambda: publisher.get_subscription_count() > 0, 30.0, 'the recorder')
        ros.spin_until(lambda: any('recording' in line for line in lines), 30.0, 'its start')
    except BaseException:
        process.kill()
        process.wait()
        raise
    return process, publisher, lines


@pytest.mark.parametrize('signal_number', [signal.SIGTERM, signal.SIGINT])
def test_a_signal_saves_the_taught_poses(ros, tmp_path, signal_number):
    out_path = tmp_path / 'taught.yaml'
    process, lines = teach_poses(ros, ((0.25, -0.5), (1.0, 0.75)), '--out', str(out_path))
    err = finish(process, signal_number)
    assert process.returncode == 0, (err, lines)
    assert any(f'wrote 2 poses to {out_path}' in line for line in lines), lines
    taught = TeachRecorder.load(out_path)
    assert taught.joint_names == ['j1', 'extra', 'j2']
    assert_array_equal(taught.positions, [[0.25, 9.0, -0.5], [1.0, 9.0, 0.75]])


def test_max_jerk_is_written_and_the_taught_file_plans_within_it(ros, tmp_path, capsys):
    from traj_node.tools.cli import main as traj_plan

    out_path = tmp_path / 'taught.yaml'
    process, _ = teach_poses(ros, ((0.0, 0.0), (0.5, -0.5)), '--out', str(out_path),
                             '--joints', 'j1,j2', '--method', 'ruckig', '--max-velocity', '1',
                             '--max-acceleration', '2', '--max-jerk', '5')
    err = finish(process)
    assert process.returncode == 0, err
    assert yaml.safe_load(out_path.read_text())['limits'] == {
        'max_velocity': [1.0, 1.0], 'max_acceleration': [2.0, 2.0], 'max_jerk': [5.0, 5.0]}
    assert traj_plan(['plan', str(out_path), '--dt', '0.01']) == 0
    assert capsys.readouterr().out.startswith('{')
    trajectory = playback(str(out_path))
    assert trajectory.method == 'ruckig'
    check_limits(trajectory, Limits.create(['j1', 'j2'], max_velocity=1.0,
                                           max_acceleration=2.0, max_jerk=5.0))


def test_a_failed_write_saves_the_taught_poses_elsewhere(ros, tmp_path):
    stick, work = tmp_path / 'stick', tmp_path / 'work'
    stick.mkdir()
    work.mkdir()
    (work / 'taught.yaml').write_text('an earlier file')
    out_path = stick / 'taught.yaml'
    process, lines = teach_poses(ros, ((0.25, -0.5), (1.0, 0.75)), '--out', str(out_path),
                                 '--joints', 'j1,j2', cwd=str(work))
    stick.rmdir()           # e.g. the drive was unplugged
    err = finish(process)
    assert process.returncode == 1, (err, lines)
    saved = work / 'taught-2.yaml'
    assert (f'{out_path} could not be written (No such file or directory): the poses are '
            f'saved to {saved} instead') in err, err
    assert_array_equal(TeachRecorder.load(saved).positions, [[0.25, -0.5], [1.0, 0.75]])
    assert (work / 'taught.yaml').read_text() == 'an earlier file'


@pytest.mark.parametrize('continuous', [False, True])
def test_record_refuses_an_out_that_is_a_directory_before_recording(tmp_path, continuous):
    folder = tmp_path / 'taught'
    folder.mkdir()
    mode = ['--continuous'] if continuous else []
    done = subprocess.run(
        teach_command('record', '--out', str(folder), *mode),
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120,
        env=dict(os.environ))
    assert done.returncode == 2, (done.stdout, done.stderr)
    example = folder / ('motion.yaml' if continuous else 'taught.yaml')
    assert f"--out '{folder}' is a directory: give a file name, e.g. '{example}'" in \
        done.stderr, done.stderr
    assert list(folder.iterdir()) == []


def test_play_to_the_node_reports_the_goal_accepted(ros, tmp_path):
    ros.start_node()   # TrajNode in ros.namespace, joints j1..j3
    path = manual_recorder([[0.2, -0.1, 0.1], [0.4, 0.2, -0.2]]).save(tmp_path / 't.yaml')
    process = subprocess.Popen(
        teach_command('play', str(path), '--namespace', f'{ros.namespace}/traj_node',
                      '--timeout', '20', '--status-timeout', '20'),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        ros.spin_until(lambda: process.poll() is not None, timeout=40.0, what='traj-teach play')
        out, err = process.communicate(timeout=5)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert 'accepted (duration' in out
    accepted = next(s for s in ros.statuses if s['state'] == 'accepted')
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=float(accepted['duration']) + 5)
    assert_allclose(np.array(ros.setpoints[-1].position), [0.4, 0.2, -0.2], atol=1e-9)


def test_the_pure_teach_module_does_not_import_rclpy():
    code = "import sys, traj_node.tools.teach; print('rclpy' in sys.modules)"
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip() == 'False'


# -- continuous recording and replay through ROS ---------------------------------------------
def joint_state(names, positions, stamp_ns, velocities=()):
    from sensor_msgs.msg import JointState

    msg = JointState(name=list(names), position=[float(x) for x in positions],
                     velocity=[float(x) for x in velocities])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return msg


def teach_node(ros, node_name='traj_teach', **parameters):
    """Start a TeachNode in the harness's namespace and executor."""
    from rclpy.parameter import Parameter
    from traj_node.ros.teach_node import teach_node_class

    node = teach_node_class()(node_name, context=ros.context, namespace=ros.namespace,
                              parameter_overrides=[Parameter(name, value=value)
                                                   for name, value in parameters.items()])
    return ros.add(node)


def test_record_service_starts_stops_saves_and_never_overwrites(ros, tmp_path):
    from std_srvs.srv import SetBool
    from traj_node.tools.recording_files import load_recording

    out = tmp_path / 'motion.csv'
    node = teach_node(ros, joint_names=['j1', 'j2'], joint_states_topic='js',
                      output=str(out), gap_threshold=0.05)
    publisher = ros.client.create_publisher(type(joint_state([], [], 0)), 'js', 100)
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, 30.0, 'the subscription')
    service = f'{ros.namespace}/traj_teach/record'
    stopped = ros.call(SetBool, service, SetBool.Request(data=False))
    assert not stopped.success and 'not recording' in stopped.message
    assert ros.call(SetBool, service, SetBool.Request(data=True)).success
    again = ros.call(SetBool, service, SetBool.Request(data=True))
    assert not again.success and 'already recording' in again.message
    sent = []
    for k in range(60):
        stamp = 5_000_000_000 + k * 5_000_000 + (200_000_000 if k >= 40 else 0)   # a gap
        positions = [0.01 * k, -0.02 * k]
        messages = [joint_state(['j2', 'x', 'j1'], [positions[1], 7.0, positions[0]], stamp)]
        if k == 10:
            messages.append(messages[0])                                      # duplicate
        if k == 20:
            messages.append(joint_state(['j1', 'j2'], [0.0, 0.0], stamp - 50_000_000))
        if k == 30:
            messages.append(joint_state(['j1'], [0.3], stamp + 1))            # missing j2
            messages.append(joint_state(['j1', 'j2'], [np.nan, 0.0], stamp + 2))
        for msg in messages:
            publisher.publish(msg)
            sent.append(msg)
        sent_positions = positions
        ros.spin_for(0.002)
    ros.spin_until(lambda: node.buffer.counts['received'] == len(sent), 30.0,
                   'every message at the recorder')
    response = ros.call(SetBool, service, SetBool.Request(data=False))
    assert response.success, response.message
    assert f'wrote 60 samples (0.495 s) to {out}' in response.message
    assert '1 gap longer than 0.05 s' in response.message
    recording = load_recording(out)
    assert recording.joint_names == ['j1', 'j2']
    assert recording.source_topic == f'{ros.namespace}/js'
    assert recording.start_stamp_ns == 5_000_000_000
    assert_allclose(recording.positions[-1], sent_positions)
    assert recording.counts == {'received': 64, 'kept': 60, 'duplicate': 1, 'out_of_order': 1,
                                'missing_joint': 1, 'non_finite': 1, 'malformed': 0,
                                'non_finite_velocity': 0}
    assert [g.after for g in recording.gaps] == [39]
    # A recording of one sample is refused with its reason and writes nothing ...
    assert ros.call(SetBool, service, SetBool.Request(data=True)).success
    publisher.publish(joint_state(['j1', 'j2'], [1.0, 1.0], 9_000_000_000))
    ros.spin_until(lambda: len(node.buffer) == 1, 30.0, 'the sample')
    single = ros.call(SetBool, service, SetBool.Request(data=False))
    assert not single.success
    assert 'nothing saved: the recording has 1 sample: a replay needs at least 2' in \
        single.message
    # ... and the next one gets its own file: the first is never overwritten.
    assert ros.call(SetBool, service, SetBool.Request(data=True)).success
    for k in range(3):
        publisher.publish(joint_state(['j1', 'j2'], [2.0, 2.0 + k], 9_000_000_000 + k * 10**7))
    ros.spin_until(lambda: len(node.buffer) == 3, 30.0, 'three samples')
    second = ros.call(SetBool, service, SetBool.Request(data=False))
    assert second.success and str(tmp_path / 'motion-2.csv') in second.message
    assert load_recording(tmp_path / 'motion-2.csv').n_samples == 3
    assert load_recording(out).n_samples == 60


def teach_script():
    """Return the installed ``traj-teach`` console script (next to this interpreter)."""
    script = os.path.join(os.path.dirname(sys.executable), 'traj-teach')
    assert os.path.exists(script), f'{script} is not installed (pip install -e .)'
    return script


@pytest.mark.parametrize('signal_number', [signal.SIGTERM, signal.SIGINT])
def test_an_interrupted_continuous_recording_is_saved(ros, tmp_path, signal_number):
    out = tmp_path / 'motion.yaml'
    process, publisher, lines = start_continuous_recorder(ros, out, '--joints', 'a,b')
    try:
        published = []
        deadline = time.monotonic() + 60.0
        # 200 Hz stamps; the recorder prints a line per second recorded: publish until it
        # reports two seconds, i.e. it holds at least 401 of the messages.
        while not any('samples, 2 s' in line for line in lines):
            assert time.monotonic() < deadline, lines
            k = len(published)
            msg = joint_state(['b', 'a'], [np.cos(0.01 * k), np.sin(0.01 * k)],
                              7_000_000_000 + k * 5_000_000)
            publisher.publish(msg)
            published.append(msg)
            ros.spin_for(0.001)
        process.send_signal(signal_number)
        process.wait(timeout=30)
        err = process.stderr.read()
    finally:
        process.kill()
    assert process.returncode == 0, (err, lines)
    assert any(f'to {out}' in line for line in lines), lines
    from traj_node.tools.recording_files import load_recording

    recording = load_recording(out)
    assert recording.joint_names == ['a', 'b']
    assert recording.n_samples >= 401
    k = np.arange(recording.n_samples)
    # Every sample kept is one published, in order, from the first on: nothing was lost.
    assert recording.start_stamp_ns == 7_000_000_000
    assert_allclose(recording.times, k * 0.005, atol=1e-9)
    assert_allclose(recording.positions, np.stack([np.sin(0.01 * k), np.cos(0.01 * k)], 1))


def test_a_recording_replays_through_the_node_within_tolerance(ros, tmp_path, capsys):
    """
    Check that a recording replays through the node within tolerance.

    Record (noisy, quantised, a gap), replay through traj_node with ``traj-teach play``,
    record the streamed setpoints with a TeachNode while it runs, compare the two files.
    """
    from recording_helpers import recorded, TOLERANCE
    from traj_node.core.recording import Recording
    from traj_node.ros.teach_node import main as traj_teach
    from traj_node.tools.recording_files import save_recording

    _, recording, _, _, _ = recorded(seed=0, duration=3.0)
    path = save_recording(recording, tmp_path / 'motion.yaml')
    ros.start_node()                                   # joints j1..j3 at 0, conftest limits
    replayed_path = tmp_path / 'replayed.yaml'
    recorder = teach_node(ros, joint_states_topic='traj_node/setpoint',
                          output=str(replayed_path))
    ros.spin_until(lambda: ros.node.count_publishers(f'{ros.namespace}/traj_node/setpoint')
                   and recorder.count_publishers(f'{ros.namespace}/traj_node/setpoint'), 30.0,
                   'the setpoint topic')
    assert recorder.start()[0]
    process = subprocess.Popen(
        teach_command('play', str(path), '--namespace', f'{ros.namespace}/traj_node',
                      '--timeout', '20', '--status-timeout', '20'),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        ros.spin_until(lambda: process.poll() is not None, 60.0, 'traj-teach play')
        out, err = process.communicate(timeout=5)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert 'replay points to' in out and 'accepted (duration' in out, out
    accepted = next(s for s in ros.statuses if s['state'] == 'accepted')
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=float(accepted['duration']) + 10)
    ros.spin_until(lambda: np.abs(ros.setpoints[-1].velocity).max() < 1e-9, 10.0, 'rest')
    saved, message = recorder.stop()
    assert saved == str(replayed_path), message
    capsys.readouterr()
    status = traj_teach(['compare', str(path), str(replayed_path), '--tolerance',
                         str(1.5 * TOLERANCE)])
    report = capsys.readouterr().out
    assert status == 0, report
    deviation = float(report.split('max deviation ')[1].split()[0])
    assert deviation <= 1.5 * TOLERANCE, report
    # A recording naming a joint the node does not have is refused before anything is sent.
    odd = Recording.create(['j1', 'j9'], recording.times, recording.positions[:, :2])
    odd_path = save_recording(odd, tmp_path / 'odd.yaml')
    process = subprocess.Popen(
        teach_command('play', str(odd_path), '--namespace', f'{ros.namespace}/traj_node',
                      '--timeout', '20'),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:   # the harness spins, so that the node answers the parameter request
        ros.spin_until(lambda: process.poll() is not None, 60.0, 'traj-teach play')
        out, err = process.communicate(timeout=5)
    finally:
        process.kill()
    assert process.returncode == 2, (out, err)
    assert "recording joint 'j9' is unknown to the node" in err
    assert traj_teach(['play', str(path), '--speed', '3']) == 2
    assert '--speed is 3.0: must be in [0.1, 2]' in capsys.readouterr().err


# -- NaN velocities, limits, failed saves, names, ROS arguments, play's status --------------
def test_nan_velocities_fall_back_to_the_position_band():
    """joint_state_broadcaster sends NaN velocities for joints without a velocity interface."""
    states, poses, _ = taught_stream(3, with_velocities=False)
    recorder, _ = auto_recorder([(t, q, np.full(3, np.nan)) for t, q, _ in states])
    assert len(recorder.poses) == 4
    assert_allclose(recorder.positions, poses, atol=0.005)   # as without velocities
    assert recorder.dropped_velocities == len(states)
    assert "velocity of joint 'j1' is nan" in recorder.velocity_problem
    manual = TeachRecorder(['a', 'b'])
    manual.add_state(0.0, [0.1, 0.2], [np.nan, 0.0])
    assert_array_equal(manual.record().positions, [0.1, 0.2])
    with pytest.raises(InvalidInputError, match=r'positions\[0\] is nan'):
        manual.add_state(0.1, [np.nan, 0.2], [0.0, 0.0])


def test_record_checks_the_limits_before_the_poses_are_taught(tmp_path):
    done = subprocess.run(
        teach_command('record', '--out', str(tmp_path / 't.yaml'), '--joints', 'a,b',
                      '--max-velocity', '1,1,1'),
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120,
        env=dict(os.environ))
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert 'limits.max_velocity has 3 values: expected 2' in done.stderr


def feed(node, first, count, names=('a', 'b'), velocities=()):
    """Hand ``count`` 200 Hz joint states straight to the node's callback."""
    for k in range(first, first + count):
        node._on_joint_state(joint_state(names, [0.001 * k] * len(names),
                                         5_000_000_000 + k * 5_000_000, velocities))


def test_limits_are_checked_at_start_and_never_cost_the_recording(ros, tmp_path):
    from traj_node.tools.recording_files import load_recording

    # Known joints: a limit of the wrong length or sign refuses the start, with the reason.
    node = teach_node(ros, 'rec_length', joint_names=['a', 'b'], output=str(tmp_path / 'l.yaml'),
                      max_velocity=[1.0, 1.0, 1.0])
    started, message = node.start()
    assert not started and 'max_velocity has 3 values: expected 2' in message, message
    node = teach_node(ros, 'rec_sign', output=str(tmp_path / 's.yaml'), max_velocity=[-1.0])
    started, message = node.start()
    assert not started and 'is -1.0: must be > 0' in message, message
    # Joints from the first message: recorded, and saved without the limits that do not fit.
    node = teach_node(ros, 'rec_late', output=str(tmp_path / 'late.yaml'),
                      max_velocity=[1.0, 1.0], max_jerk=[50.0])
    assert node.start()[0]
    feed(node, 0, 200, names=('a', 'b', 'c'))
    (warning,) = node.warnings
    assert 'saved without its limits: max_velocity has 2 values: expected 3' in warning
    path, message = node.stop()
    assert path == str(tmp_path / 'late.yaml'), message
    assert 'saved without limits: max_velocity has 2 values: expected 3' in message
    recording = load_recording(path)
    assert recording.n_samples == 200 and recording.limits is None
    # Limits that fit are in the file.
    node = teach_node(ros, 'rec_fit', output=str(tmp_path / 'fit.yaml'),
                      max_velocity=[1.0, 2.0, 3.0], max_jerk=[50.0])
    assert node.start()[0]
    feed(node, 0, 20, names=('a', 'b', 'c'))
    assert load_recording(node.stop()[0]).limits == {'max_velocity': [1.0, 2.0, 3.0],
                                                     'max_jerk': [50.0, 50.0, 50.0]}


def test_limits_that_do_not_fit_the_first_message_are_warned_then_left_out(ros, tmp_path):
    """
    Check limits checked at the first message, through the topic, ~/record and /rosout.

    Without joint_names the joint count comes with the first message: two max_velocity values
    for three joints are warned about on /rosout as that message arrives, before the stop;
    the recording is kept whole and saved without them, the reason in the stop's answer.
    """
    from rcl_interfaces.msg import Log
    from std_srvs.srv import SetBool
    from traj_node.tools.recording_files import load_recording

    out = tmp_path / 'late.yaml'
    node = teach_node(ros, 'rec_topic_late', joint_states_topic='js_late', output=str(out),
                      max_velocity=[1.0, 1.0], max_jerk=[50.0])
    logs = []
    ros.client.create_subscription(Log, '/rosout', logs.append, 1000)
    publisher = ros.client.create_publisher(type(joint_state([], [], 0)), 'js_late', 100)
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, 30.0, 'the subscription')
    service = f'{ros.namespace}/rec_topic_late/record'
    assert ros.call(SetBool, service, SetBool.Request(data=True)).success
    publisher.publish(joint_state(('a', 'b', 'c'), [0.0] * 3, 5_000_000_000))

    def warned():
        return [log.msg for log in logs if log.name.endswith('rec_topic_late')
                and log.level == Log.WARN and 'saved without its limits' in log.msg]

    ros.spin_until(warned, 30.0, 'the warning of the first message')
    assert 'max_velocity has 2 values: expected 3' in warned()[0]
    for k in range(1, 40):
        publisher.publish(joint_state(('a', 'b', 'c'), [0.001 * k] * 3,
                                      5_000_000_000 + k * 5_000_000))
        ros.spin_for(0.002)
    ros.spin_until(lambda: len(node.buffer) == 40, 30.0, 'every sample at the recorder')
    response = ros.call(SetBool, service, SetBool.Request(data=False))
    assert response.success, response.message
    assert 'saved without limits: max_velocity has 2 values: expected 3' in response.message
    recording = load_recording(out)
    assert recording.limits is None and recording.joint_names == ['a', 'b', 'c']
    assert recording.n_samples == 40, response.message
    assert len(warned()) == 1   # once, when the first message came


def test_a_failed_save_keeps_the_recording_for_a_retry(ros, tmp_path, monkeypatch, capsys):
    from std_srvs.srv import SetBool
    from traj_node.ros.teach_node import _save_elsewhere
    from traj_node.tools.recording_files import load_recording

    stick = tmp_path / 'stick'
    stick.mkdir()
    node = teach_node(ros, joint_names=['a', 'b'], output=str(stick / 'motion.yaml'))
    assert node.start()[0]
    feed(node, 0, 100)
    stick.rmdir()                   # e.g. the drive was unplugged
    response = node._on_record(SetBool.Request(data=False), SetBool.Response())
    assert not response.success
    assert f"not saved: {stick / 'motion.yaml'} cannot be written (No such file" in \
        response.message
    assert node.recording and len(node.buffer) == 100
    feed(node, 100, 20)             # the recording goes on
    stick.mkdir()
    response = node._on_record(SetBool.Request(data=False), SetBool.Response())
    assert response.success, response.message
    recording = load_recording(stick / 'motion.yaml')
    assert recording.n_samples == 120
    assert_allclose(recording.positions[:, 0], 0.001 * np.arange(120))
    assert sorted(p.name for p in stick.iterdir()) == ['motion.yaml']   # no partial file
    # traj-teach record --continuous at exit: saved in the working directory instead, under
    # a free name.
    assert node.start()[0]
    feed(node, 200, 50)
    gone = tmp_path / 'gone' / 'motion.yaml'
    node.output = str(gone)
    assert node.stop()[0] is None
    work = tmp_path / 'work'
    work.mkdir()
    (work / 'motion.yaml').write_text('an earlier recording')
    monkeypatch.chdir(work)
    assert _save_elsewhere(node, str(gone)) == 1
    assert f"the recording is saved to {work / 'motion-2.yaml'} instead" in \
        capsys.readouterr().err
    assert load_recording(work / 'motion-2.yaml').n_samples == 50
    assert (work / 'motion.yaml').read_text() == 'an earlier recording'
    assert not node.recording


def test_names_csv_cannot_hold_refuse_the_start_or_are_saved_as_yaml(ros, tmp_path,
                                                                     monkeypatch):
    from std_srvs.srv import SetBool
    from traj_node.tools import recording_files

    # Known joints: a CSV output refuses the start, with the reason.
    known = tmp_path / 'known.csv'
    node = teach_node(ros, 'rec_csv_known', joint_names=['arm,1', 'b'], output=str(known))
    started, message = node.start()
    assert not started, message
    assert (f"not started: output '{known}' is CSV, but joint name 'arm,1' has a comma or a "
            'line break: it cannot be a CSV column name (give a .yaml output)') in message
    # Joints from the first message: warned as it arrives; ~/record false saves the recording
    # as YAML beside the CSV name.
    out = tmp_path / 'motion.csv'
    node = teach_node(ros, 'rec_csv_late', output=str(out))
    assert node.start()[0]
    feed(node, 0, 100, names=('arm,1', 'b'))
    (warning,) = node.warnings
    assert (f"saved as YAML ({tmp_path / 'motion.yaml'} or the next free name), not as CSV: "
            "joint name 'arm,1' has a comma") in warning, warning
    response = node._on_record(SetBool.Request(data=False), SetBool.Response())
    assert response.success, response.message
    assert f"wrote 100 samples (0.495 s) to {tmp_path / 'motion.yaml'}" in response.message
    assert f'saved as YAML, not as {out}: joint name' in response.message
    recording = recording_files.load_recording(tmp_path / 'motion.yaml')
    assert recording.joint_names == ['arm,1', 'b']
    assert_allclose(recording.positions[:, 0], 0.001 * np.arange(100))
    assert not out.exists() and node.saved_as_yaml == [str(tmp_path / 'motion.yaml')]
    # Any refusal of the writer is a failed save: the recording is kept for the next stop.
    assert node.start()[0]
    feed(node, 0, 10, names=('arm,1', 'b'))

    def refuse(recording, path):
        raise InvalidInputError('refused')

    monkeypatch.setattr(recording_files, 'save_recording', refuse)
    response = node._on_record(SetBool.Request(data=False), SetBool.Response())
    assert not response.success
    assert response.message == (f"not saved: {tmp_path / 'motion-2.yaml'}: refused; the "
                                'recording is kept and goes on: ~/record false saves it again')
    assert node.recording and len(node.buffer) == 10


def test_record_continuous_refuses_a_csv_out_for_names_csv_cannot_hold(tmp_path):
    out = tmp_path / 'motion.csv'
    done = subprocess.run(
        teach_command('record', '--continuous', '--out', str(out), '--joints', 'a\nb,c',
                      '--node-name', 'rec_' + os.urandom(3).hex()),
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120,
        env=dict(os.environ))
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert (f"--out: output '{out}' is CSV, but joint name 'a\\nb' has a comma or a line "
            'break') in done.stderr, done.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_csv_recording_of_names_csv_cannot_hold_is_saved_as_yaml_at_exit(ros, tmp_path):
    out = tmp_path / 'motion.csv'
    process, publisher, lines = start_continuous_recorder(ros, out)
    try:
        for k in range(201):     # 200 Hz stamps: the last at 1 s
            publisher.publish(joint_state(['arm,1', 'b'], [0.001 * k, 0.0],
                                          7_000_000_000 + k * 5_000_000))
            ros.spin_for(0.001)
        # The recorder reports each whole second recorded: at 1 s it holds the last message.
        ros.spin_until(lambda: any('samples, 1 s' in line for line in lines), 30.0,
                       'the last message at the recorder')
        process.send_signal(signal.SIGINT)
        process.wait(timeout=30)
        err = process.stderr.read()
    finally:
        process.kill()
    assert process.returncode == 1, (err, lines)
    saved = tmp_path / 'motion.yaml'
    assert (f'{out} could not be written (CSV cannot hold the joint names): the recording is '
            f'saved as YAML to {saved} instead') in err, err
    from traj_node.tools.recording_files import load_recording

    recording = load_recording(saved)
    assert recording.joint_names == ['arm,1', 'b'] and recording.n_samples == 201
    assert_allclose(recording.positions[:, 0], 0.001 * np.arange(201))
    assert sorted(p.name for p in tmp_path.iterdir()) == ['motion.yaml']


def test_a_new_session_never_writes_over_an_earlier_recording(ros, tmp_path):
    out = tmp_path / 'motion.yaml'
    out.write_text('an earlier session')
    node = teach_node(ros, output=str(out))
    for expected in ('motion-2.yaml', 'motion-3.yaml'):
        assert node.start()[0]
        feed(node, 0, 10, names=('a',))
        path, message = node.stop()
        assert path == str(tmp_path / expected), message
        assert f'to {path}' in message
    assert f'({out} exists)' not in message      # said for the session's first file
    assert out.read_text() == 'an earlier session'


def test_the_first_refusal_of_each_kind_is_warned_when_it_arrives(ros, tmp_path):
    node = teach_node(ros, joint_names=['a', 'b'], output=str(tmp_path / 'm.yaml'))
    assert node.start()[0]
    feed(node, 0, 100)                                 # stamps 5 s to 5.495 s
    assert node.warnings == []
    # A simulation reset: the clock goes back to 0.1 s.
    node._on_joint_state(joint_state(['a', 'b'], [0.0, 0.0], 100_000_000))
    (warning,) = node.warnings
    assert ('out of order: stamp 0.100000000 s is 5.395 s before the last kept one '
            '(5.495000000 s): the clock went back') in warning, warning
    node._on_joint_state(joint_state(['a', 'b'], [0.0, 0.0], 110_000_000))
    assert len(node.warnings) == 1 and node.buffer.counts['out_of_order'] == 2
    # NaN velocities: kept with their positions, warned once.
    feed(node, 100, 10, velocities=[np.nan, 0.0])
    assert len(node.buffer) == 110 and len(node.warnings) == 2
    assert "non finite velocity: velocity of joint 'a' is nan" in node.warnings[1]
    path, message = node.stop()
    assert '10 kept without their non-finite velocities' in message


def test_ros_arguments_reach_rclpy_and_the_rest_the_parser(tmp_path, capsys):
    import rclpy
    from rclpy.context import Context
    from traj_node.core.recording import Recording
    from traj_node.ros.teach_node import build_parser, main, split_ros_arguments
    from traj_node.ros.teach_node import teach_node_class
    from traj_node.tools.recording_files import save_recording

    argv = ['record', '--continuous', '--out', 'm.yaml', '--ros-args', '-p',
            'use_sim_time:=true']
    own, ros_args = split_ros_arguments(argv)
    assert own == argv[:4] and build_parser().parse_args(own).continuous
    context = Context()
    rclpy.init(args=ros_args, context=context)   # as the recorder initialises rclpy
    try:
        node = teach_node_class()('traj_teach_args', context=context)
        assert node.get_parameter('use_sim_time').value is True
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    t = np.arange(10) * 0.01
    path = save_recording(Recording.create(['a'], t, t[:, None]), tmp_path / 'r.yaml')
    assert main(['compare', str(path), str(path), '--ros-args', '-p',
                 'use_sim_time:=true']) == 0
    assert 'max deviation 0' in capsys.readouterr().out


def test_play_without_a_status_in_time_exits_1(ros, tmp_path, capsys):
    from trajectory_msgs.msg import JointTrajectory
    from traj_node.ros.teach_node import main

    path = manual_recorder([[0.0], [1.0]], names=['a']).save(tmp_path / 'taught.yaml')
    goals = []    # a subscriber, but no node that answers with a status
    ros.client.create_subscription(JointTrajectory, 'traj_node/joint_goal', goals.append, 10)
    assert main(['play', str(path), '--namespace', f'{ros.namespace}/traj_node',
                 '--timeout', '20', '--status-timeout', '0.3']) == 1
    err = capsys.readouterr().err
    assert 'no accepted/rejected status from' in err and '--status-timeout 0.3 s' in err
