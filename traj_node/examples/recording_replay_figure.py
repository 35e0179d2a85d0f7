"""
Draw docs/recording_replay.png and write examples/recording_sine.yaml.

A recording as ``traj-teach record --continuous`` makes it: two joints sampled at 200 Hz with
sensor noise (seeded) and 1e-3 rad encoder steps, a 0.3 s pause in the messages (a gap),
duplicate and stale stamps. It is cleaned, replayed under jerk limits from a rest pose away
from the recording's start (approach first), and the replay, sampled at 200 Hz as a
recording of it would be, is compared with the recording. The last row shows |jerk|: a cubic
spline through the raw samples against the replay.

Run: ``./dev run python examples/recording_replay_figure.py [--out PNG] [--example YAML]``.
"""

import argparse
import os

import numpy as np
from scipy.interpolate import CubicSpline
from traj_node.core.alignment import align
from traj_node.core.recording import RecordingBuffer
from traj_node.core.replay import plan_replay
from traj_node.tools.recording_files import save_recording
from traj_node.tools.recording_plot import plot_comparison

HERE = os.path.dirname(os.path.abspath(__file__))
JOINTS = ['shoulder', 'elbow']
LIMITS = {'max_velocity': [1.0, 1.2], 'max_acceleration': [4.0, 5.0], 'max_jerk': [30.0, 40.0]}


def truth(t):
    """(T, 2): a figure-of-eight-like motion the operator guided by hand."""
    return np.stack([0.2 + 0.5 * np.sin(0.8 * np.pi * t) * np.exp(-0.1 * t),
                     -0.3 + 0.35 * np.sin(1.6 * np.pi * t + 0.4)], axis=1)


def recording(seed=7, duration=4.0):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 0.005)
    t = t[(t < 1.6) | (t > 1.9)]                       # 0.3 s without messages
    measured = np.round((truth(t) + rng.normal(0.0, 1e-4, (len(t), 2))) / 1e-3) * 1e-3
    buffer = RecordingBuffer(JOINTS, source_topic='/joint_states')
    for k, (time, q) in enumerate(zip(t, measured)):
        stamp = 1_000_000_000 + int(round(time * 1e9))
        buffer.add(stamp, ['elbow', 'shoulder'], [q[1], q[0]])
        if k % 50 == 3:
            buffer.add(stamp, ['elbow', 'shoulder'], [q[1], q[0]])               # duplicate
        if k % 170 == 9:
            buffer.add(stamp - 30_000_000, ['elbow', 'shoulder'], [q[1], q[0]])  # stale
    return buffer.recording(limits=LIMITS)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--out', default=os.path.join(HERE, '..', '..', 'docs',
                                                      'recording_replay.png'))
    parser.add_argument('--example', default=os.path.join(HERE, 'recording_sine.yaml'))
    args = parser.parse_args(argv)
    recorded = recording()
    save_recording(recorded, args.example)
    replay = plan_replay(recorded, LIMITS, start=([0.0, 0.0],))
    print(replay.summary())
    # The replay as a 200 Hz recording of it would hold it, a second of rest included.
    tau = np.arange(0.0, replay.trajectory.duration + 1.0, 0.005)
    played = replay.trajectory.sample(tau)
    alignment = align(recorded.times, recorded.positions, tau, played.positions,
                      gap_threshold=recorded.gap_threshold)
    print(f'max deviation against the recorded samples: {alignment.joint_deviation.max():.3g}'
          ' rad')
    naive = {}
    for first, stop in recorded.sections():
        spline = CubicSpline(recorded.times[first:stop], recorded.positions[first:stop])
        grid = np.linspace(recorded.times[first], recorded.times[stop - 1],
                           10 * (stop - first))
        naive.setdefault('t', []).append(grid)
        naive.setdefault('j', []).append(np.abs(spline(grid, 3)).max(axis=1))
    index = alignment.replay_index
    curves = {'cubic spline through the raw samples':
              (np.concatenate(naive['t']), np.concatenate(naive['j'])),
              'replay': (alignment.recording_time,
                         np.maximum(np.abs(played.jerks[index]).max(axis=1), 1e-3))}
    ratio = np.concatenate(naive['j']).max() / np.abs(played.jerks).max()
    print(f"peak |jerk|: naive interpolation {np.concatenate(naive['j']).max():.4g}, replay "
          f'{np.abs(played.jerks).max():.4g} rad/s^3 (ratio {ratio:.0f})')
    plot_comparison(args.out, JOINTS, (recorded.times, recorded.positions),
                    (tau, played.positions), alignment, tolerance=1e-3,
                    title=f'recorded (dots) against replayed (lines): max deviation '
                          f'{alignment.joint_deviation.max():.2g} rad; replay slowed to the '
                          'jerk limits',
                    extra=('|jerk| (rad/s³)', curves, 'log'), gap=recorded.gap_threshold)
    print(f'wrote {args.out} and {args.example}')


if __name__ == '__main__':
    main()
