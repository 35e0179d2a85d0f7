"""
Continuous recording, cleaning and replay (pure core and files).

A noisy, quantised 200 Hz recording with a gap and duplicate stamps replays within the
tolerance of the clean signal, its jerk bounded by the limit and not amplified by the noise;
the limits hold after the time scale, which is never faster than recorded without an override;
bad recordings are refused naming the sample, field or joint; the files round-trip exactly;
``traj-plan`` plans a recording and ``traj-teach compare`` measures a replay.
"""

import json
import subprocess
import sys

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from recording_helpers import (
    clean_jerk,
    clean_signal,
    JOINTS,
    LIMITS,
    NOISE,
    QUANTUM,
    RATE_HZ,
    recorded,
    replay_deviation_at_samples,
    TOLERANCE,
)
from scipy.interpolate import CubicSpline
from traj_node.core.alignment import align
from traj_node.core.errors import InfeasibleError, InvalidInputError
from traj_node.core.limits import check_limits, extrema
from traj_node.core.recording import clean_recording, Recording, RecordingBuffer
from traj_node.core.replay import goal_points, plan_replay, quintic_through_points
from traj_node.core.request import Limits
from traj_node.ros.teach_node import NODE_LIMIT_MARGIN
from traj_node.tools.recording_files import (
    is_recording_file,
    load_recording,
    recording_csv,
    save_recording,
)


def test_buffer_keeps_every_sample_maps_names_and_counts_each_refusal():
    buffer, recording, verdicts, t, measured = recorded()
    assert recording.joint_names == JOINTS
    assert_allclose(recording.times, t - t[0], atol=1e-9)
    assert_array_equal(recording.positions, measured)      # column order mapped, extra ignored
    counts = recording.counts
    duplicates = sum(1 for k in range(len(t)) if k % 40 == 7)
    assert counts == {'received': len(verdicts), 'kept': len(t), 'duplicate': duplicates,
                      'out_of_order': 2, 'missing_joint': 1, 'non_finite': 1, 'malformed': 0,
                      'non_finite_velocity': 0}
    assert verdicts.count('kept') == len(t)
    assert "without joint 'j2'" in buffer.problems['missing_joint']
    assert "position of joint 'j1' is nan" in buffer.problems['non_finite']
    assert 'came twice' in buffer.problems['duplicate']
    assert 'before the last kept one' in buffer.problems['out_of_order']
    assert recording.start_stamp_ns == 10_000_000_000
    (gap,) = recording.gaps
    assert gap.start == pytest.approx(1.495) and gap.end == pytest.approx(1.805)
    assert recording.sections() == [(0, gap.after + 1), (gap.after + 1, len(t))]


def test_a_refused_message_loses_nothing_already_recorded():
    buffer = RecordingBuffer(['a', 'b'])
    for k in range(5):
        assert buffer.add(k * 5_000_000, ['a', 'b'], [0.1 * k, 0.0]) == 'kept'
    assert buffer.add(25_000_000, ['a', 'b'], [float('nan'), 0.0]) == 'non_finite'
    assert buffer.add(25_000_000, ['a'], [0.5]) == 'missing_joint'
    assert buffer.add(25_000_000, ['a', 'b'], [0.5]) == 'malformed'
    recording = buffer.recording()
    assert recording.n_samples == 5
    assert_allclose(recording.positions[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4])
    assert '1 non finite' in buffer.summary() and '1 missing joint' in buffer.summary()
    # Without joint names the first message's are the recording's, in its order.
    unnamed = RecordingBuffer()
    assert unnamed.add(0, ['b', 'a'], [1.0, 2.0], [0.1, 0.2]) == 'kept'
    assert unnamed.add(10_000_000, ['a', 'b'], [3.0, 4.0], [0.3, 0.4]) == 'kept'
    both = unnamed.recording()
    assert both.joint_names == ['b', 'a']
    assert_array_equal(both.positions, [[1.0, 2.0], [4.0, 3.0]])
    assert_array_equal(both.velocities, [[0.1, 0.2], [0.4, 0.3]])


def test_the_noisy_quantised_recording_replays_within_tolerance_with_bounded_jerk():
    _, recording, _, t, measured = recorded(seed=0)
    cleaned = clean_recording(recording)
    # The deviation bound against the recording holds, with far fewer knots than samples.
    assert cleaned.max_deviation <= TOLERANCE
    assert len(cleaned.sections) == 2
    assert cleaned.knots * 10 < recording.n_samples, (cleaned.knots, recording.n_samples)
    start = ([0.0, 0.0, 0.0],)
    replay = plan_replay(cleaned, LIMITS, start=start)
    check_limits(replay.trajectory, Limits.create(JOINTS, **LIMITS))
    # Within the tolerance of the CLEAN signal, on the replay's own clock: each replayed
    # state against the true motion at the recording time it plays.
    sections = [p for p in replay.parts if p.kind == 'section']
    assert len(sections) == 2
    for part, timing in zip(sections, replay.sections):
        tau = np.linspace(part.start, part.end, 4001)
        u = timing.recording_time(tau)
        error = np.abs(replay.trajectory(tau) - clean_signal(u + t[0])).max()
        assert error <= TOLERANCE, error
    # Jerk: the cleaned spline's is near the true motion's; a naive interpolation of the raw
    # samples (a cubic spline through them) turns the noise into jerk hundreds of times larger.
    dense = np.linspace(0.0, 4.0, 8001)
    true_peak = np.abs(clean_jerk(dense)).max(axis=0)
    cleaned_peak = np.zeros(3)
    naive_peak = np.zeros(3)
    for section in cleaned.sections:
        low, _, high, _ = extrema(section.trajectory, 'jerk')
        cleaned_peak = np.maximum(cleaned_peak, np.maximum(-low, high))
        rows = slice(section.first, section.stop)
        naive = CubicSpline(recording.times[rows], recording.positions[rows])
        grid = np.linspace(recording.times[section.first], recording.times[section.stop - 1],
                           20 * (section.stop - section.first))
        naive_peak = np.maximum(naive_peak, np.abs(naive(grid, 3)).max(axis=0))
    assert (cleaned_peak[:2] <= 1.3 * true_peak[:2]).all(), (cleaned_peak, true_peak)
    assert cleaned_peak[2] < 1.0                       # the ramp: next to no jerk at all
    assert (naive_peak[:2] > 300 * cleaned_peak[:2]).all(), (naive_peak, cleaned_peak)
    # The replay's jerk is within its limit (and, on the busy joint, uses it: the recording's
    # 50 rad/s^3 is above the 40 allowed, so it was slowed).
    low, _, high, _ = extrema(replay.trajectory, 'jerk')
    peak = np.maximum(-low, high)
    assert (peak <= np.array(LIMITS['max_jerk']) * (1 + 1e-9)).all()
    assert peak[0] > 0.9 * LIMITS['max_jerk'][0]
    # The approach starts at the given state and arrives in the first cleaned state.
    assert_allclose(replay.trajectory(0.0), start[0], atol=1e-12)
    first = cleaned.sections[0].trajectory
    arrival = replay.parts[0].end
    assert replay.parts[0].kind == 'approach'
    assert_allclose(replay.trajectory(arrival), first(first.start_time), atol=1e-9)


def test_limits_hold_after_scaling_and_never_faster_than_recorded():
    _, recording, _, _, _ = recorded(seed=1)
    limits = Limits.create(JOINTS, **LIMITS)
    replay = plan_replay(recording, LIMITS, start=([0.0, 0.0, 0.0],))
    check_limits(replay.trajectory, limits)
    for timing in replay.sections:
        steps = np.diff(timing.replay_times) / np.diff(timing.recording_times)
        assert steps.min() >= 1 - 1e-9, steps.min()     # d tau / d u >= 1 everywhere
        assert timing.fastest >= 1 - 1e-9
        assert timing.slowest > 1.2                     # these limits need a slowdown
        assert timing.shape_error < 1e-6                # the warp keeps the shape
    bridge = next(p for p in replay.parts if p.kind == 'bridge')
    assert bridge.end - bridge.start >= (bridge.recording_end - bridge.recording_start) - 1e-9
    assert replay.played_duration >= replay.recorded_duration
    # With a speed override of 2 it may be faster than recorded where the limits allow
    # (the slow ramp of j3 and the turns of j1), still within the limits.
    loose = {'max_velocity': 10.0, 'max_acceleration': 100.0, 'max_jerk': 2000.0}
    fast = plan_replay(recording, loose, speed=2.0)
    check_limits(fast.trajectory, Limits.create(JOINTS, **loose))
    assert fast.played_duration == pytest.approx(fast.recorded_duration / 2, rel=1e-6)
    slow = plan_replay(recording, loose, speed=0.5)
    assert slow.played_duration == pytest.approx(2 * slow.recorded_duration, rel=1e-6)
    as_recorded = plan_replay(recording, loose)
    assert as_recorded.played_duration == pytest.approx(as_recorded.recorded_duration,
                                                        rel=1e-6)
    for speed in (0.05, 2.5, float('nan')):
        with pytest.raises(InvalidInputError, match=r'speed is .*: must be in \[0.1, 2\]'):
            plan_replay(recording, loose, speed=speed)


def test_the_time_scale_slows_only_where_the_limits_need_it():
    """
    Check that the time scale slows only where the limits need it.

    A slow motion, then a fast flick: the warp keeps the slow part at the recorded timing
    and slows the flick; the uniform time scale would slow everything.
    """
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 6.0, 1.0 / RATE_HZ)
    truth = 0.3 * np.sin(0.5 * np.pi * t) + 0.4 * np.exp(-((t - 4.8) / 0.15) ** 2)
    measured = np.round((truth + rng.normal(0, NOISE, len(t))) / QUANTUM) * QUANTUM
    recording = Recording.create(['j1'], t, measured[:, None])
    limits = {'max_velocity': 1.5, 'max_acceleration': 8.0, 'max_jerk': 100.0}
    replay = plan_replay(recording, limits)
    check_limits(replay.trajectory, Limits.create(['j1'], **limits))
    (timing,) = replay.sections
    assert timing.cells > 1
    assert timing.replay_duration < 0.6 * timing.uniform_duration, timing
    # Up to 3.5 s nothing needs slowing: replay time = recording time there.
    early = timing.recording_times <= 3.5
    assert_allclose(timing.replay_times[early] - timing.replay_times[0],
                    timing.recording_times[early] - timing.recording_times[0], atol=1e-9)
    assert timing.slowest > 1.5


@pytest.mark.parametrize('make, match', [
    (lambda: Recording.create(['a', 'b'], [0.0, 0.005, 0.01],
                              [[0.0, 0.1], [0.0, np.nan], [0.0, 0.2]]),
     r"samples.positions\[1\] \(sample 1, t = 0.005 s\), joint 'b', is nan: recorded values "
     'must be finite'),
    (lambda: Recording.create(['a'], [0.0], [[0.3]]),
     'the recording has 1 sample: a replay needs at least 2'),
    (lambda: RecordingBuffer(['a']).recording(),
     'the recording has 0 samples: a replay needs at least 2'),
    (lambda: Recording.create(['a'], [0.0, 0.0], [[0.3], [0.4]]),
     r'samples.t\[1\] = 0 s is not after samples.t\[0\] = 0 s: sample times must be strictly'),
    (lambda: Recording.create(['a'], [0.0, 0.1], [[0.3, 0.1], [0.4, 0.1]]),
     r'samples.positions has shape \(2, 2\): expected \(2, 1\)'),
    (lambda: Recording.create(['a'], [0.0, 0.1], [[0.3], [0.4]], velocities=[[0.0], [np.inf]]),
     r"samples.velocities\[1\] \(sample 1, t = 0.1 s\), joint 'a', is inf"),
    (lambda: plan_replay(Recording.create(['j1', 'zz'], np.arange(10) * 0.01,
                                          np.zeros((10, 2))), LIMITS, joint_names=JOINTS),
     r"recording joint 'zz' is unknown: the robot's joints are \['j1', 'j2', 'j3'\]"),
    (lambda: Recording.create(['a'], [0.0, 0.1], [[0.3], [0.4]]).select(['a', 'q']),
     "names joint 'q', which the recording does not have"),
    (lambda: Recording.create(['a'], [0.0, 0.1], [[0.3], [0.4]], gap_threshold=0),
     'gap_threshold is 0: must be a finite number > 0'),
    (lambda: plan_replay(Recording.create(['a'], np.arange(10) * 0.01, np.zeros((10, 1))),
                         {'max_velocity': 1.0, 'max_acceleration': 1.0}),
     'limits.max_jerk is missing: a replay is velocity, acceleration and jerk limited'),
    (lambda: clean_recording(Recording.create(['a'], [0.0, 0.01, 0.5, 0.51],
                                              np.zeros((4, 1)))),
     r'no section of the recording has 6 samples between gaps .* \[2, 2\] samples'),
])
def test_bad_recordings_are_rejected_naming_the_sample_field_or_joint(make, match):
    with pytest.raises(InvalidInputError, match=match):
        make()


def test_noise_beyond_the_tolerance_is_reported_not_followed():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 1.0, 1.0 / RATE_HZ)
    recording = Recording.create(['a'], t, rng.normal(0.0, 0.01, (len(t), 1)))
    with pytest.raises(InfeasibleError, match=r"joint 'a': even with knots every .* s \(two "
                                              r'samples\) .* the noise exceeds tolerance'):
        clean_recording(recording, tolerance=1e-3)


@pytest.mark.parametrize('suffix', ['yaml', 'csv'])
def test_recording_files_round_trip_exactly(tmp_path, suffix):
    _, recording, _, _, _ = recorded(seed=2, duration=1.0)
    recording = Recording.create(
        recording.joint_names, recording.times, recording.positions,
        recording.positions * 0.5, start_stamp_ns=recording.start_stamp_ns,
        source_topic='/robot/joint_states', counts=recording.counts,
        limits=LIMITS, replay={'tolerance': 2e-3, 'speed': 0.8})
    path = save_recording(recording, tmp_path / f'motion.{suffix}')
    assert is_recording_file(path)
    loaded = load_recording(path)
    for name in ('times', 'positions', 'velocities'):
        assert_array_equal(getattr(loaded, name), getattr(recording, name))
    for name in ('joint_names', 'start_stamp_ns', 'source_topic', 'units', 'gap_threshold',
                 'counts', 'limits', 'replay'):
        assert getattr(loaded, name) == getattr(recording, name), name
    assert [g.after for g in loaded.gaps] == [g.after for g in recording.gaps]


def test_csv_columns_and_values_are_checked_by_name(tmp_path):
    recording = Recording.create(['a', 'b'], [0.0, 0.005, 0.01],
                                 [[0.0, 0.1], [0.0, 0.2], [0.0, 0.3]])
    text = recording_csv(recording)
    assert 't,a_pos,b_pos\n0.0,0.0,0.1\n' in text
    cases = {
        'unknown': (text.replace('b_pos', 'c_pos'),
                    "column 'c_pos' names joint 'c', which is not in joint_names"),
        'nan': (text.replace('0.005,0.0,0.2', '0.005,0.0,nan'),
                r"samples.positions\[1\] \(sample 1, t = 0.005 s\), joint 'b', is nan"),
        'single': ('\n'.join(text.splitlines()[:-2]) + '\n',
                   'the recording has 1 sample: a replay needs at least 2'),
        'text': (text.replace('0.005,0.0,0.2', '0.005,zero,0.2'), "'zero' is not a number"),
    }
    for name, (content, match) in cases.items():
        path = tmp_path / f'{name}.csv'
        path.write_text(content)
        with pytest.raises(InvalidInputError, match=match):
            load_recording(path)


def test_goal_points_let_a_quintic_planner_reproduce_the_replay():
    """
    Check that goal points let a quintic planner reproduce the replay.

    What the node does with a replay goal: quintic segments through the points' positions,
    velocities and accelerations, from the start state, at the given times.
    """
    _, recording, _, _, _ = recorded(seed=0)
    start = np.array([0.05, -0.1, 0.0])
    # Planned a hair inside the limits, as traj-teach play does: the rebuilt pieces carry
    # the rounding of the states, and a piece planned exactly at a limit would tip over it.
    inside = {name: [x * (1 - NODE_LIMIT_MARGIN) for x in value]
              for name, value in LIMITS.items()}
    replay = plan_replay(recording, inside, start=(start,))
    times, positions, velocities, accelerations = goal_points(replay.trajectory)
    assert times[0] > 0 and (np.diff(times) >= 1e-6).all()
    assert_array_equal(times, np.round(times * 1e9) / 1e9)   # whole nanoseconds
    rebuilt = quintic_through_points((start, np.zeros(3), np.zeros(3)), times, positions,
                                     velocities, accelerations, JOINTS)
    assert rebuilt.method == 'quintic'
    grid = np.linspace(0.0, replay.trajectory.duration, 20001)
    assert np.abs(rebuilt(grid) - replay.trajectory(grid)).max() < 1e-9
    # ... and the rebuilt plan meets the limits as well.
    check_limits(rebuilt, Limits.create(JOINTS, **LIMITS))


def test_alignment_finds_the_recording_in_a_slowed_replay_after_an_approach():
    _, recording, _, t, _ = recorded(seed=4)
    replay = plan_replay(recording, LIMITS, start=([0.0, 0.0, 0.0],))
    tau = np.arange(0.0, replay.trajectory.duration + 0.5, 1.0 / RATE_HZ)
    alignment = align(recording.times, recording.positions, tau, replay.trajectory(tau),
                      gap_threshold=recording.gap_threshold)
    # The cleaned spline is within 1e-3 of every sample; the aligned comparison agrees.
    assert alignment.joint_deviation.max() <= 1.2 * TOLERANCE
    exact = replay.recording_time(tau[alignment.replay_index])
    known = np.isfinite(exact)
    assert known.mean() > 0.99
    assert np.abs(alignment.recording_time[known] - exact[known]).max() < 0.02
    assert alignment.span[0] >= replay.parts[0].end - 0.02     # the approach is left out
    # A stream that skipped samples (60 ms of every 200 ms) compares the same: its path is
    # interpolated with its velocities (or central differences), not measured along chords.
    kept = (np.arange(len(tau)) % 40) >= 12
    sparse = replay.trajectory.sample(tau[kept])
    for velocities in (sparse.velocities, None):
        skipped = align(recording.times, recording.positions, tau[kept], sparse.positions,
                        gap_threshold=recording.gap_threshold, replay_velocities=velocities)
        assert_allclose(skipped.joint_deviation, alignment.joint_deviation, atol=5e-5)
    # A replay that skips part of the recording shows it.
    cut = tau < replay.parts[-1].start - 0.5
    short = align(recording.times, recording.positions, tau[cut],
                  replay.trajectory(tau[cut]), gap_threshold=recording.gap_threshold)
    assert short.max_deviation > 0.05


def test_traj_plan_plans_a_recording_file_and_compare_measures_the_replay(tmp_path, capsys):
    from traj_node.ros.teach_node import main as traj_teach
    from traj_node.tools.cli import main as traj_plan

    _, recording, _, _, _ = recorded(seed=0)
    with_limits = Recording.create(recording.joint_names, recording.times,
                                   recording.positions, limits=LIMITS)
    yaml_path = save_recording(with_limits, tmp_path / 'motion.yaml')
    csv_path = save_recording(with_limits, tmp_path / 'motion.csv')
    plot = tmp_path / 'replay.png'
    assert traj_plan(['plan', str(yaml_path), '--plot', str(plot), '--dt', '0.005']) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['joint_names'] == JOINTS and plot.read_bytes()[:4] == b'\x89PNG'
    replay_file = tmp_path / 'replay.json'
    replay_file.write_text(json.dumps(result))
    assert traj_plan(['plan', str(csv_path), '--format', 'csv', '--dt', '0.005']) == 0
    (tmp_path / 'replay.csv').write_text(capsys.readouterr().out)
    picture = tmp_path / 'compare.png'
    for replayed in (replay_file, tmp_path / 'replay.csv'):
        assert traj_teach(['compare', str(yaml_path), str(replayed), '--plot', str(picture),
                           '--tolerance', '1.5e-3']) == 0
        out = capsys.readouterr().out
        assert 'max deviation' in out and picture.read_bytes()[:4] == b'\x89PNG'
    assert traj_teach(['compare', str(yaml_path), str(replay_file), '--tolerance',
                       '1e-5']) == 1
    assert 'beyond --tolerance' in capsys.readouterr().err
    # Without limits a recording cannot be replayed offline: one line, status 2.
    bare = save_recording(recording, tmp_path / 'bare.yaml')
    assert traj_plan(['plan', str(bare)]) == 2
    assert 'has no limits: an offline replay needs limits' in capsys.readouterr().err


def test_the_recording_modules_do_not_import_rclpy():
    code = ('import sys, traj_node.core.recording, traj_node.core.replay, '
            'traj_node.core.alignment, traj_node.tools.recording_files, '
            "traj_node.tools.recording_plot; print('rclpy' in sys.modules)")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip() == 'False'


def test_the_example_recording_plans_and_the_figure_script_runs(tmp_path, capsys):
    """
    Check that the example recording plans and the figure script runs.

    examples/recording_sine.yaml is what the figure script of docs/recording.md writes;
    traj-plan plans it, and the script draws the picture (here into tmp_path).
    """
    import os

    from traj_node.tools.cli import main as traj_plan

    root = os.path.join(os.path.dirname(__file__), '..')
    example = os.path.join(root, 'examples', 'recording_sine.yaml')
    assert traj_plan(['plan', example, '--format', 'csv', '--dt', '0.05']) == 0
    assert capsys.readouterr().out.startswith('t,shoulder_pos,elbow_pos,')
    picture, written = tmp_path / 'figure.png', tmp_path / 'recording.yaml'
    script = os.path.join(root, 'examples', 'recording_replay_figure.py')
    done = subprocess.run([sys.executable, script, '--out', str(picture), '--example',
                           str(written)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert picture.read_bytes()[:4] == b'\x89PNG'
    # The committed example is the one the script writes (seeded: byte for byte).
    assert written.read_text() == open(example).read()
    deviation = float(done.stdout.split('max deviation against the recorded samples: ')[1]
                      .split()[0])
    assert deviation <= 1e-3


# -- non-finite velocities, the gap threshold, skipped sections, units, CSV names ------------
def test_non_finite_velocities_are_dropped_and_the_positions_kept():
    """ros2_control's joint_state_broadcaster sends NaN velocities for position-only joints."""
    names = ['j1', 'j2']
    buffer = RecordingBuffer(names)
    for k in range(50):
        assert buffer.add(1_000_000_000 + k * 10_000_000, names, [0.001 * k, 0.2],
                          [float('nan'), 0.0] if k >= 10 else [0.1, 0.0]) == 'kept'
    # A non-finite position still refuses its message.
    assert buffer.add(1_500_000_000, names, [float('nan'), 0.2], [0.0, 0.0]) == 'non_finite'
    recording = buffer.recording()
    assert recording.n_samples == 50
    assert_allclose(recording.positions[:, 0], 0.001 * np.arange(50))
    assert recording.velocities is None      # not every kept message had (finite) velocities
    assert recording.counts['non_finite_velocity'] == 40
    assert recording.counts['non_finite'] == 1
    assert "velocity of joint 'j1' is nan" in buffer.problems['non_finite_velocity']
    assert '40 kept without their non-finite velocities' in buffer.summary()
    # The count is written when it is not 0, and files without it still load (as 0).
    assert recording.to_dict()['counts']['non_finite_velocity'] == 40
    old = recording.to_dict()
    del old['counts']['non_finite_velocity']
    assert Recording.from_dict(old).counts['non_finite_velocity'] == 0
    assert 'non_finite_velocity' not in Recording.from_dict(old).to_dict()['counts']


@pytest.mark.parametrize('rate_hz, jitter_s, threshold', [
    (200.0, 0.0, 0.05), (20.0, 1e-3, 0.2), (10.0, 0.0, 0.4)])
def test_the_default_gap_threshold_follows_the_sample_rate(rate_hz, jitter_s, threshold):
    """
    Check the default gap threshold: max(0.05 s, 4 median sample spacings).

    At 20 Hz with 1 ms of stamp jitter, or at 10 Hz (joint_state_publisher's rate), a fixed
    0.05 s made nearly every interval a gap; now the motion is one section and the replay
    passes within the tolerance of every sample.
    """
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 6.0, 1.0 / rate_hz)
    t = t + rng.uniform(-jitter_s, jitter_s, len(t))
    t -= t[0]
    q = np.stack([0.3 * np.sin(0.5 * np.pi * t), 0.2 * np.cos(0.4 * np.pi * t)], axis=1)
    recording = Recording.create(['a', 'b'], t, q)
    assert recording.gap_threshold == pytest.approx(threshold, rel=0.05)
    assert recording.gaps == [] and recording.sections() == [(0, len(t))]
    loose = {'max_velocity': 2.0, 'max_acceleration': 10.0, 'max_jerk': 200.0}
    replay = plan_replay(recording, loose)
    deviation, covered = replay_deviation_at_samples(recording, replay)
    assert covered == len(t)
    assert deviation <= TOLERANCE, deviation
    # A pause of 5 sample periods (and more than 0.05 s) is a gap at any of these rates.
    paused = np.concatenate([t[:40], t[40:] + max(5.0 / rate_hz, 0.06)])
    assert len(Recording.create(['a', 'b'], paused, q).gaps) == 1
    # A threshold given is used as given, and the file holds the threshold used.
    assert Recording.create(['a', 'b'], t, q, gap_threshold=0.05).gap_threshold == 0.05
    assert recording.to_dict()['gap_threshold'] == recording.gap_threshold
    assert Recording.from_dict(recording.to_dict()).gap_threshold == recording.gap_threshold
    buffered = RecordingBuffer(['a', 'b'])
    for time, row in zip(t, q):
        buffered.add(int(round(time * 1e9)), ['a', 'b'], row)
    assert buffered.recording().gap_threshold == pytest.approx(recording.gap_threshold,
                                                               abs=1e-9)   # stamps in ns


def test_a_section_too_short_to_fit_is_refused_not_left_out_of_the_replay():
    """Four samples between two pauses: the replay would bridge past them, 0.3 rad away."""
    t = np.concatenate([np.arange(0, 1.0, 0.01), [1.2, 1.21, 1.22, 1.23],
                        np.arange(1.5, 2.5, 0.01)])
    q = np.stack([0.3 * np.sin(0.5 * np.pi * t), 0.2 * np.cos(0.4 * np.pi * t)], axis=1)
    q[100:104] += 0.3          # the arm was moved during the short burst
    loose = {'max_velocity': 2.0, 'max_acceleration': 10.0, 'max_jerk': 200.0}
    recording = Recording.create(['a', 'b'], t, q)
    assert recording.gap_threshold == 0.05
    assert clean_recording(recording).skipped == ((100, 104),)
    with pytest.raises(InvalidInputError,
                       match=r'samples 100 to 103 \(t = 1.2 to 1.23 s, 4 samples\) lie between '
                             r'pauses longer than gap_threshold = 0.05 s \(0.21 s and 0.27 s\)'
                             r'.*replay would leave them out; raise the gap_threshold above '
                             r'0.21 s'):
        plan_replay(recording, loose)
    # Above the suggested threshold the burst joins its neighbours and is replayed.
    joined = Recording.create(['a', 'b'], t, q, gap_threshold=0.3)
    replay = plan_replay(joined, loose)
    deviation, covered = replay_deviation_at_samples(joined, replay)
    assert covered == len(t) and deviation <= TOLERANCE, deviation


@pytest.mark.parametrize('units, match', [
    ({'position': 'deg'}, r"units.position is 'deg': must be rad or m"),
    ({'position': 'rad', 'velocity': 'deg/s'}, r"units.velocity is 'deg/s': must be rad/s"),
    ({'position': 'm', 'velocity': 'rad/s'}, r"units.velocity is 'rad/s': must be m/s"),
    ({'time': 'ms'}, r"units.time is 'ms': recordings are stamped in s"),
])
def test_units_other_than_rad_or_m_are_refused(units, match):
    t = np.arange(10) * 0.01
    with pytest.raises(InvalidInputError, match=match):
        Recording.create(['a'], t, np.zeros((10, 1)), units=units)
    with pytest.raises(InvalidInputError, match=match):
        Recording.from_dict({**Recording.create(['a'], t, np.zeros((10, 1))).to_dict(),
                             'units': units})


def test_metre_recordings_get_metre_per_second_velocities():
    t = np.arange(10) * 0.01
    recording = Recording.create(['slide'], t, np.zeros((10, 1)), units={'position': 'm'})
    assert recording.units == {'time': 's', 'position': 'm', 'velocity': 'm/s'}


def test_csv_refuses_joint_names_it_cannot_hold_and_compare_reads_any_csv_name(tmp_path):
    from traj_node.tools.recording_files import load_motion

    t = np.arange(0.0, 1.0, 0.01)
    q = np.stack([np.sin(t), np.cos(t)], axis=1)
    for names in (['arm,1', 'arm2'], ['a\nb', 'c']):
        recording = Recording.create(names, t, q)
        with pytest.raises(InvalidInputError, match=r'joint name .* has a comma or a line '
                                                    r'break: it cannot be a CSV column name'):
            save_recording(recording, tmp_path / 'names.csv')
        assert not (tmp_path / 'names.csv').exists()
        assert load_recording(save_recording(recording, tmp_path / 'names.yaml')).joint_names \
            == names
    # traj-plan CSV output for joints named 'arm-1' and 'arm.2': the names are kept.
    plan = tmp_path / 'plan.csv'
    plan.write_text('t,arm-1_pos,arm.2_pos,arm-1_vel,arm.2_vel\n' + ''.join(
        f'{x},{np.sin(x)},{np.cos(x)},{np.cos(x)},{-np.sin(x)}\n' for x in t.tolist()))
    names, times, positions, velocities, _ = load_motion(plan)
    assert names == ['arm-1', 'arm.2']
    assert_array_equal(times, t)
    assert_allclose(positions, q, rtol=0, atol=0)
    assert_allclose(velocities[:, 1], -np.sin(t), rtol=0, atol=0)
    cases = {'notes.txt': ('joint goal\nsent 3 points, accepted\nok\n',
                           'is neither a recording nor traj-plan output'),
             'one_row.csv': ('t,a_pos\n0.0,0.1\n', 'has 1 sample row: a motion needs at least 2'),
             'text.csv': ('t,a_pos\n0.0,0.1\n0.1,zero\n', r"line 3: 'zero' is not a number"),
             'short.csv': ('t,a_pos\n0.0,0.1\n0.1\n', 'line 3 has 1 values: expected 2')}
    for name, (content, match) in cases.items():
        (tmp_path / name).write_text(content)
        with pytest.raises(InvalidInputError, match=match):
            load_motion(tmp_path / name)


def test_the_buffer_keeps_a_sample_in_a_few_bytes_a_value_and_records_on_after_a_read():
    # 20 000 samples of 7 joints with velocities (a 1 kHz recording of 20 s): 8 bytes a stamp
    # and 8 a value, so about 2.4 MB; as Python objects (an array per field and an int per
    # stamp) it took about three times as much.
    import tracemalloc

    names = [f'j{k}' for k in range(7)]
    rng = np.random.default_rng(5)
    positions, velocities = rng.normal(size=(20_000, 7)), rng.normal(size=(20_000, 7))
    rows = [(p.tolist(), v.tolist()) for p, v in zip(positions, velocities)]
    buffer = RecordingBuffer(names)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k, (p, v) in enumerate(rows[:10_000]):
        assert buffer.add(1_000_000 * (k + 1), names, p, v) == 'kept'
    first = buffer.recording()          # read while recording goes on
    for k, (p, v) in enumerate(rows[10_000:], start=10_000):
        assert buffer.add(1_000_000 * (k + 1), names, p, v) == 'kept'
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert first.positions.shape == (10_000, 7)
    assert grown - first.positions.nbytes - first.velocities.nbytes - first.times.nbytes \
        < 20_000 * (8 + 2 * 7 * 8) * 1.3
    recording = buffer.recording()
    assert_array_equal(recording.positions, positions)
    assert_array_equal(recording.velocities, velocities)
    assert_allclose(recording.times, 1e-3 * np.arange(20_000), atol=1e-12, rtol=0)
    # A sample without velocities: the recording has none, and keeps every position.
    assert buffer.add(1_000_000 * 20_001, names, positions[0].tolist()) == 'kept'
    recording = buffer.recording()
    assert recording.velocities is None and recording.positions.shape == (20_001, 7)


# -- files cut short, malformed fields, large files -------------------------------------------
def test_a_cut_short_csv_is_refused_naming_the_cut(tmp_path):
    t = np.arange(10) * 0.01
    recording = Recording.create(['j1', 'j2'], t, np.stack([t * 12.345678, -t], 1))
    text = recording_csv(recording)
    end_of_row_3 = text.index('-0.03\n') + len('-0.03\n')
    # Cut inside row 3's last number: the row has its cells, its last value is wrong.
    (tmp_path / 'mid_number.csv').write_text(text[:end_of_row_3 - 2])
    with pytest.raises(InvalidInputError, match=r"'.*mid_number.csv': the last line \(line "
                                                r'\d+\) has no line break at its end: the '
                                                'file was cut short'):
        load_recording(tmp_path / 'mid_number.csv')
    # Cut after a whole row: 4 of the 10 samples the header counts.
    (tmp_path / 'rows.csv').write_text(text[:end_of_row_3])
    with pytest.raises(InvalidInputError, match=r"'.*rows.csv': counts.kept is 10 but the file "
                                                'holds 4 samples: it was cut short or edited'):
        load_recording(tmp_path / 'rows.csv')
    # The same rule for YAML; samples removed by hand load with their counts.kept.
    data = recording.to_dict()
    data['samples'] = {key: value[:4] for key, value in data['samples'].items()}
    with pytest.raises(InvalidInputError, match='counts.kept is 10 but the file holds 4'):
        Recording.from_dict(data)
    data['counts']['kept'] = 4
    assert_array_equal(Recording.from_dict(data).positions, recording.positions[:4])


@pytest.mark.parametrize('old, new, match', [
    ('counts: {received: 10, kept: 10, duplicate: 0, out_of_order: 0, missing_joint: 0, '
     'non_finite: 0, malformed: 0}', 'counts: [10, 10, 0, 0, 0, 0, 0]',
     r'counts is \[10, 10, 0, 0, 0, 0, 0\]: must be a mapping of received, kept, .* '
     r'\(integers >= 0\)'),
    ('start_stamp: {sec: 3, nanosec: 5}', 'start_stamp: {sec: .inf, nanosec: 5}',
     'start_stamp.sec is inf: must be an integer'),
    ('start_stamp: {sec: 3, nanosec: 5}', 'start_stamp: {sec: 1.7, nanosec: 5}',
     'start_stamp.sec is 1.7: must be an integer'),
    ('start_stamp: {sec: 3, nanosec: 5}', 'start_stamp: {sec: 3, nanosec: 5.0}',
     'start_stamp.nanosec is 5.0: must be an integer'),
    ('start_stamp: {sec: 3, nanosec: 5}', 'start_stamp: {sec: 3, nanosec: 1000000000}',
     r'start_stamp.nanosec is 1000000000: must be in \[0, 999999999\]'),
    ('start_stamp: {sec: 3, nanosec: 5}', 'start_stamp: {sec: 3}',
     r'start_stamp is \{.sec.: 3\}: must be \{sec: int, nanosec: int\}'),
])
def test_malformed_header_fields_are_refused_naming_the_field(tmp_path, old, new, match):
    t = np.arange(10) * 0.01
    recording = Recording.create(['j1'], t, t[:, None], start_stamp_ns=3_000_000_005)
    path = save_recording(recording, tmp_path / 'motion.yaml')
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    with pytest.raises(InvalidInputError, match=match):
        load_recording(path)


def test_compare_refuses_traj_plan_json_of_the_wrong_shape(tmp_path, capsys):
    import re

    from traj_node.ros.teach_node import main as traj_teach

    t = np.arange(0.0, 2.0, 0.01)
    q = np.stack([0.3 * np.sin(t), 0.2 * np.cos(t)], 1)
    recording = save_recording(Recording.create(['j1', 'j2'], t, q), tmp_path / 'rec.yaml')
    base = {'joint_names': ['j1', 'j2'], 't': t.tolist(), 'positions': q.tolist()}
    cases = {
        'empty': ({**base, 't': [], 'positions': []},
                  r't has shape \(0,\): a motion needs a list of at least 2 times'),
        'column': ({**base, 'positions': q[:, :1].tolist()},
                   r'positions has shape \(200, 1\): expected \(200, 2\), one row per time and '
                   r"one column per joint of \['j1', 'j2'\]"),
        'velocities': ({**base, 'velocities': q[:-1].tolist()},
                       r'velocities has shape \(199, 2\): expected \(200, 2\)'),
        'names': ({**base, 'joint_names': 'j1j2'}, 'joint_names must be a list of names'),
    }
    for name, (data, match) in cases.items():
        path = tmp_path / f'{name}.json'
        path.write_text(json.dumps(data))
        assert traj_teach(['compare', str(recording), str(path)]) == 2, name
        err = capsys.readouterr().err
        assert f"motion file '{path}'" in err, err
        assert len(err.strip().splitlines()) == 1, err      # one line, no traceback
        assert re.search(match, err), (name, err)
    assert traj_teach(['compare', str(recording), str(recording)]) == 0


def test_files_are_written_from_the_arrays_and_read_back_bit_for_bit(tmp_path, monkeypatch):
    import yaml

    t = np.array([0.0, 1e-05, 0.30000000000000004, 0.5, 1.0])
    q = np.array([[5e-324, -0.0], [1e+16, 1.7976931348623157e+308], [0.1, -1e-07],
                  [2.5, 3.0], [1 / 3, -2 / 3]])
    # Names and a topic that read as numbers with an exponent (as request files read them).
    recording = Recording.create(['1e3', 'b'], t, q, q * 0.5, source_topic='2e5',
                                 start_stamp_ns=1_700_000_000_123_456_789,
                                 limits={'max_velocity': [1e3, 2.5]})

    def no_lists(self):
        raise AssertionError('the files are written from the arrays, not from to_dict()')

    monkeypatch.setattr(Recording, 'to_dict', no_lists)
    loaders = []
    real_load = yaml.load

    def load(stream, Loader):   # noqa: N803 (yaml's argument name)
        loaders.append(Loader)
        return real_load(stream, Loader=Loader)

    monkeypatch.setattr(yaml, 'load', load)
    for suffix in ('yaml', 'csv'):
        loaders.clear()
        loaded = load_recording(save_recording(recording, tmp_path / f'm.{suffix}'))
        for name in ('times', 'positions', 'velocities'):
            assert getattr(loaded, name).tobytes() == getattr(recording, name).tobytes(), name
        for name in ('joint_names', 'source_topic', 'start_stamp_ns', 'limits', 'counts'):
            assert getattr(loaded, name) == getattr(recording, name), name
        assert loaders, suffix
        if yaml.__with_libyaml__:
            assert all(issubclass(loader, yaml.CSafeLoader) for loader in loaders), loaders
    # Hand-written numbers with an exponent are numbers, as in the request files.
    text = (tmp_path / 'm.yaml').read_text()
    text = text.replace('limits: {max_velocity: [1000.0, 2.5]}',
                        'limits: {max_velocity: [1e3, 25e-1]}')
    text = text.replace('gap_threshold: ', 'gap_threshold: 5e-1 #')
    (tmp_path / 'hand.yaml').write_text(text)
    hand = load_recording(tmp_path / 'hand.yaml')
    assert hand.limits == {'max_velocity': [1000.0, 2.5]} and hand.gap_threshold == 0.5
