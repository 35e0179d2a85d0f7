"""Shared by the recording tests: a noisy, quantised 200 Hz recording of a known motion."""

import numpy as np
from traj_node.core.recording import RecordingBuffer

JOINTS = ['j1', 'j2', 'j3']
LIMITS = {'max_velocity': [1.0, 1.0, 1.5], 'max_acceleration': [4.0, 4.0, 6.0],
          'max_jerk': [40.0, 40.0, 60.0]}
RATE_HZ = 200.0
QUANTUM = 1e-3          # encoder resolution, rad
NOISE = 1e-4            # sensor noise (standard deviation), rad
TOLERANCE = 1e-3        # the default of clean_recording
GAP = (1.5, 1.8)        # no samples arrive in between (s)


def clean_signal(t):
    """(T, 3) the true motion: two sines on j1, one on j2, a slow ramp on j3."""
    t = np.asarray(t, dtype=float)
    return np.stack([0.3 + 0.4 * np.sin(np.pi * t) + 0.1 * np.sin(2.3 * np.pi * t),
                     -0.2 + 0.3 * np.sin(1.1 * np.pi * t),
                     0.1 + 0.05 * t], axis=1)


def clean_jerk(t):
    t = np.asarray(t, dtype=float)
    return np.stack([-0.4 * np.pi ** 3 * np.cos(np.pi * t)
                     - 0.1 * (2.3 * np.pi) ** 3 * np.cos(2.3 * np.pi * t),
                     -0.3 * (1.1 * np.pi) ** 3 * np.cos(1.1 * np.pi * t),
                     0.0 * t], axis=1)


def noisy_messages(seed, duration=4.0):
    """
    Return the joint-state stream of a 200 Hz recording.

    Seeded noise, 1e-3 quantisation, no messages during GAP, every 40th message sent twice
    (same stamp), two stale messages (older stamps), one with a NaN and one without j2. Names
    in another order plus an extra joint. Returns (messages [(stamp_ns, names, positions,
    velocities)], kept times, kept positions).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / RATE_HZ)
    t = t[(t < GAP[0]) | (t > GAP[1])]
    measured = np.round((clean_signal(t) + rng.normal(0.0, NOISE, (len(t), 3))) / QUANTUM) \
        * QUANTUM
    names = ['j3', 'extra', 'j1', 'j2']
    messages = []
    for k, (time, q) in enumerate(zip(t, measured)):
        stamp = 10_000_000_000 + int(round(time * 1e9))
        messages.append((stamp, names, [q[2], 9.0, q[0], q[1]], None))
        if k % 40 == 7:
            messages.append((stamp, names, [q[2], 9.0, q[0], q[1]], None))
        if k in (100, 500):
            messages.append((stamp - 20_000_000, names, [q[2], 9.0, q[0], q[1]], None))
        if k == 200:
            messages.append((stamp + 1, names, [q[2], 9.0, np.nan, q[1]], None))
        if k == 300:
            messages.append((stamp + 1, ['j1', 'j3'], [q[0], q[2]], None))
    return messages, t, measured


def recorded(seed=0, **kwargs):
    messages, t, measured = noisy_messages(seed, **kwargs)
    buffer = RecordingBuffer(JOINTS)
    verdicts = [buffer.add(*message) for message in messages]
    return buffer, buffer.recording(), verdicts, t, measured


def replay_deviation_at_samples(recording, replay):
    """
    Return (max |replay - sample| over every sample, samples inside the replayed sections).

    Each sample i is compared with the replay at the replay time that plays its recording
    time u_i: tau(u_i) = offset + factor * integral of lambda (the section's exact warp).
    """
    sections = [p for p in replay.parts if p.kind == 'section']
    worst, covered = 0.0, 0
    for part, timing in zip(sections, replay.sections):
        inside = ((recording.times >= part.recording_start - 1e-12)
                  & (recording.times <= part.recording_end + 1e-12))
        u = recording.times[inside]
        tau = timing.offset + timing.factor * timing.profile.evaluate(u)[2]
        worst = max(worst, float(np.abs(replay.trajectory(tau)
                                        - recording.positions[inside]).max()))
        covered += int(inside.sum())
    return worst, covered
