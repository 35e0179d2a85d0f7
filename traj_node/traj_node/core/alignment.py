r"""
Align a replayed motion with its recording and measure how far it strays.

A replay is the recording played with another timing: after an approach, time-warped where
the limits slowed it, perhaps recorded on a robot with its own delay. So the two are compared
as *paths*, in joint space, after a monotone alignment:

1. **Subsequence dynamic time warping** (DTW) on the two sample sequences, both thinned to at
   most ``max_points``: every recorded sample is matched, in order, to the replay, and the
   replay's start and end are free (the approach before and the rest after are not part of
   the recording). With costs :math:`c_{ij} = \|r_i - p_j\|` and :math:`D_{0j} = c_{0j}`,

   .. math:: D_{ij} = c_{ij} + \min(D_{i-1,j-1}, D_{i-1,j}, D_{i,j-1})

   Each row is one vectorised scan: :math:`D_{ij} = C_j + \min_{k \le j}(m_k - C_{k-1})`
   with :math:`m_k = \min(D_{i-1,k-1}, D_{i-1,k})` and :math:`C` the running sum of the row's
   costs.
2. **Projection**: each replay sample of the matched span is projected onto the segments of
   the recorded polyline near its match, and each recorded sample onto the replay's (where a
   stream skipped samples, its path is interpolated by cubic Hermite pieces). The
   distance is the deviation; the projection's parameter is the recording time the sample
   plays. The maximum over both directions is the maximum deviation (a Hausdorff distance
   restricted to the alignment, so a part of the recording the replay skips shows too).

Distances are Euclidean in joint space (for one joint, the absolute difference).
"""

from dataclasses import dataclass

import numpy as np

from .errors import InvalidInputError
from .validation import finite_array, increasing_times

MAX_DTW_POINTS = 1500
# Recorded segments searched either side of a sample's DTW match (in thinned steps).
WINDOW_STEPS = 3
# At most this many points are interpolated into one step of a stream that skipped samples.
MAX_INSERTED = 15


@dataclass(frozen=True)
class Alignment:
    """
    The replay matched to its recording.

    Attributes
    ----------
    replay_index : ndarray, shape (M,)
        Indices of the replay samples that play the recording (those of bridges over gaps,
        and those beyond the recording's first or last sample, left out).
    recording_time : ndarray, shape (M,)
        The recording time each of them plays (projection onto the recorded path).
    deviation : ndarray, shape (M,)
        Their distance to the recorded path.
    recorded_deviation : ndarray, shape (N,)
        Each recorded sample's distance to the replayed path.
    max_deviation : float
        The larger of both maxima.
    worst_recording_time : float
        Where on the recording's clock the maximum lies.
    span : tuple of float
        First and last replay time of the matched span.
    joint_deviation : ndarray, shape (n,)
        Per joint, the largest |difference| between a sample and its nearest point on the
        other path (both directions): comparable with a per-joint tolerance.

    """

    replay_index: np.ndarray
    recording_time: np.ndarray
    deviation: np.ndarray
    recorded_deviation: np.ndarray
    max_deviation: float
    worst_recording_time: float
    span: tuple
    joint_deviation: np.ndarray


def _check(times, positions, name):
    t = increasing_times(times, f'{name} times')
    q = finite_array(positions, f'{name} positions', ndim=2)
    if len(q) != len(t):
        raise InvalidInputError(
            f'{name} positions have {len(q)} rows: expected {len(t)}, one per time')
    if len(t) < 2:
        raise InvalidInputError(f'{name} has {len(t)} sample: at least 2 are needed')
    return t, q


def _thinned(count, limit):
    stride = max(1, -(-count // limit))
    index = np.arange(0, count, stride)
    if index[-1] != count - 1:
        index = np.append(index, count - 1)
    return index


def subsequence_dtw(reference, query):
    """
    Match every ``reference`` row (N, n) to a subsequence of ``query`` (M, n) by DTW.

    Returns
    -------
    ndarray, shape (N, 2)
        For each reference row the first and last matched query index (monotone).

    """
    rows, columns = len(reference), len(query)
    cost = np.empty(columns)
    start = np.empty((rows, columns), dtype=np.int32)   # where row i's horizontal run began
    diagonal = np.empty((rows, columns), dtype=bool)    # ... and whether it came diagonally
    previous = np.sqrt(((query - reference[0]) ** 2).sum(axis=1))  # free start: D[0, j]
    start[0] = np.arange(columns)
    diagonal[0] = False
    index = np.arange(columns)
    for i in range(1, rows):
        np.sqrt(((query - reference[i]) ** 2).sum(axis=1), out=cost)
        shifted = np.concatenate([[np.inf], previous[:-1]])
        from_diagonal = shifted < previous
        entry = np.where(from_diagonal, shifted, previous)            # m_k
        running = np.cumsum(cost)
        before = np.concatenate([[0.0], running[:-1]])                 # C_{k-1}
        candidate = entry - before
        best = np.minimum.accumulate(candidate)
        # The last k <= j where the running minimum was set: the start of the run into j.
        start[i] = np.maximum.accumulate(np.where(candidate == best, index, -1))
        diagonal[i] = from_diagonal
        previous = running + best
    match = np.empty((rows, 2), dtype=int)
    j = int(np.argmin(previous))                                        # free end
    for i in range(rows - 1, -1, -1):
        k = int(start[i, j])
        match[i] = (k, j)
        if i > 0:
            j = k - 1 if diagonal[i, k] else k
    return match


def _project(points, path, path_times, centre, window, broken=None):
    """
    Project points onto the polyline ``path`` near the given indices.

    Distance (M,) of each point (M, n) to the polyline ``path`` (N, n) near index
    ``centre`` (M,), the time along the path of the nearest point (M,), the per-joint
    |difference| to it (M, n), and whether that point is an end of the path the sample lies
    beyond (M,). ``broken`` (N - 1,) bool marks segments that are not part of the path
    (across a gap).
    """
    offsets = np.arange(-window, window + 1)
    first = np.clip(centre[:, None] + offsets[None, :], 0, len(path) - 2)     # (M, W)
    a, b = path[first], path[first + 1]                                        # (M, W, n)
    direction = b - a
    length2 = (direction ** 2).sum(axis=2)
    along = ((points[:, None, :] - a) * direction).sum(axis=2)
    share = along / np.where(length2 > 0, length2, 1.0)
    share = np.clip(share, 0.0, 1.0)
    if broken is not None:
        # A broken segment counts only at its two ends (the samples themselves).
        share = np.where(broken[first], np.round(share), share)
    nearest = a + share[:, :, None] * direction
    distance = np.sqrt(((points[:, None, :] - nearest) ** 2).sum(axis=2))
    best = np.argmin(distance, axis=1)
    rows = np.arange(len(points))
    segment = first[rows, best]
    times = path_times[segment] + share[rows, best] * (path_times[segment + 1]
                                                       - path_times[segment])
    chosen = share[rows, best]
    # Beyond an end of the path: the nearest point is a first or last sample of the path or
    # of a piece between gaps, reached from outside the piece (or lies on a gap's segment).
    cut = np.zeros(len(path) - 1, dtype=bool) if broken is None else broken
    piece_start = np.concatenate([[True], cut])        # sample i starts a piece
    piece_end = np.concatenate([cut, [True]])          # sample i ends one
    outside = (cut[segment] | ((chosen == 0.0) & piece_start[segment])
               | ((chosen == 1.0) & piece_end[segment + 1]))
    return distance[rows, best], times, np.abs(points - nearest[rows, best]), outside


def _densified(times, positions, velocities, broken):
    """
    Return the path through the samples, densified where a stream skipped samples.

    The path through the samples with points inserted where a step is longer than 1.5
    times the typical one (a stream that skipped samples): cubic Hermite pieces, with the
    given velocities or else central-difference tangents, so that a skipped stretch is not
    measured along its chord. Broken segments (gaps) get none.

    Returns (times, positions, index of each original sample in them, the most pieces a
    step was cut into).
    """
    steps = np.diff(times)
    typical = float(np.median(steps))
    inserts = np.clip(np.ceil(steps / (1.5 * typical)).astype(int) - 1, 0, MAX_INSERTED)
    if broken is not None:
        inserts[broken] = 0
    if not inserts.any():
        return times, positions, np.arange(len(times)), 1
    if velocities is None:
        tangents = np.gradient(positions, times, axis=0)
    else:
        tangents = velocities
    parts_t, parts_q = [times[:1]], [positions[:1]]
    for k in range(len(steps)):
        s = np.arange(1, inserts[k] + 2)[:, None] / (inserts[k] + 1)   # ends on sample k + 1
        h = steps[k]
        h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
        h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
        parts_q.append(h00 * positions[k] + h10 * h * tangents[k] + h01 * positions[k + 1]
                       + h11 * h * tangents[k + 1])
        parts_t.append(times[k] + s[:, 0] * h)
    index = np.concatenate([[0], np.cumsum(inserts + 1)])
    dense_q = np.concatenate(parts_q)
    dense_q[index] = positions          # the samples themselves, unrounded
    return np.concatenate(parts_t), dense_q, index, int(inserts.max()) + 1


def align(recorded_times, recorded_positions, replay_times, replay_positions, *,
          gap_threshold=None, max_points=MAX_DTW_POINTS, recorded_velocities=None,
          replay_velocities=None):
    """
    Match a replay to its recording (module docstring).

    Parameters
    ----------
    recorded_times : array_like, shape (N,)
        The recorded sample times, strictly increasing.
    recorded_positions : array_like, shape (N, n)
        The recorded positions, one row per recorded time.
    replay_times : array_like, shape (M,)
        The replay sample times, strictly increasing.
    replay_positions : array_like, shape (M, n)
        The same joints in the same column order.
    gap_threshold : float, optional
        Recorded samples further apart than this (s) enclose a gap: the recorded path is
        broken there, and the replay samples between the two samples' best matches (a bridge
        over the gap) are not compared.
    max_points : int
        The DTW runs on both sample sequences thinned to at most this many samples.
    recorded_velocities, replay_velocities : array_like, shape (N, n) / (M, n), optional
        Where a stream skipped samples, its path is interpolated with these (else with
        central differences) rather than along the chord.

    Returns
    -------
    Alignment

    """
    rt, rq = _check(recorded_times, recorded_positions, 'recording')
    pt, pq = _check(replay_times, replay_positions, 'replay')
    if rq.shape[1] != pq.shape[1]:
        raise InvalidInputError(
            f'the replay has {pq.shape[1]} joints, the recording {rq.shape[1]}: compare the '
            'same joints')
    broken = (np.diff(rt) > gap_threshold) if gap_threshold is not None else None
    gaps = np.flatnonzero(broken) if broken is not None else np.zeros(0, dtype=int)
    coarse_r = np.union1d(_thinned(len(rt), max_points), np.concatenate([gaps, gaps + 1]))
    coarse_p = _thinned(len(pt), max_points)
    match = subsequence_dtw(rq[coarse_r], pq[coarse_p])
    # The matched span of the replay: from the first recorded sample's run to the last's.
    first, last = int(coarse_p[match[0, 0]]), int(coarse_p[match[-1, 1]])
    replay_index = np.arange(first, last + 1)
    stride_p = max(1, int(np.diff(coarse_p).max()))

    def best_match(row):
        """
        Return the replay sample nearest the recorded sample of thinned ``row``.

        The replay sample nearest the recorded sample of thinned ``row``, searched in its
        matched run widened by one thinning stride (the run's ends are thinned samples).
        """
        low = max(coarse_p[match[row, 0]] - stride_p, 0)
        high = min(coarse_p[match[row, 1]] + stride_p, len(pt) - 1)
        run = np.arange(low, high + 1)
        return int(run[np.argmin(((pq[run] - rq[coarse_r[row]]) ** 2).sum(axis=1))])

    bridged = np.zeros(len(replay_index), dtype=bool)
    for after in gaps:
        before_gap, after_gap = (best_match(int(np.searchsorted(coarse_r, sample)))
                                 for sample in (after, after + 1))
        bridged |= (replay_index > before_gap) & (replay_index < after_gap)
    replay_index = replay_index[~bridged]
    window_r = WINDOW_STEPS * max(1, int(np.diff(coarse_r).max()))
    window_p = WINDOW_STEPS * stride_p
    # Each sample is projected onto the other's path, densified where that stream skipped.
    velocity_r = None if recorded_velocities is None else finite_array(
        recorded_velocities, 'recorded velocities', shape=rq.shape)
    velocity_p = None if replay_velocities is None else finite_array(
        replay_velocities, 'replay velocities', shape=pq.shape)
    dense_rt, dense_rq, index_r, pieces_r = _densified(rt, rq, velocity_r, broken)
    dense_broken = None if broken is None else np.diff(dense_rt) > gap_threshold
    dense_pt, dense_pq, index_p, pieces_p = _densified(pt, pq, velocity_p, None)
    # Replay -> recording: the recorded samples each replay sample is matched with are those
    # whose runs hold its thinned neighbours (several, where the replay skipped samples or the
    # recording is denser); the search covers them and a thinning stride either side.
    ends_low, ends_high = match[:, 0], match[:, 1]
    coarse = np.arange(len(coarse_p))
    first_row = np.clip(np.searchsorted(ends_high, coarse, side='left'), 0, len(match) - 1)
    last_row = np.maximum(np.clip(np.searchsorted(ends_low, coarse, side='right') - 1, 0,
                                  len(match) - 1), first_row)
    before = np.clip(np.searchsorted(coarse_p, replay_index, side='right') - 1, 0,
                     len(coarse_p) - 1)
    after = np.where(coarse_p[before] == replay_index, before,
                     np.minimum(before + 1, len(coarse_p) - 1))
    stride_r = max(1, int(np.diff(coarse_r).max()))
    low = coarse_r[first_row[before]] - stride_r
    high = coarse_r[last_row[after]] + stride_r
    centre_r = np.clip((low + high) // 2, 0, len(rt) - 1)
    half = max(window_r, int(((high - low) // 2 + 1).max()))
    deviation, recording_time, joint_gap, outside = _project(
        pq[replay_index], dense_rq, dense_rt, index_r[centre_r], half * pieces_r,
        dense_broken)
    # Replay samples beyond the recording's ends (the end of an approach, the start of a stop
    # or of a bridge) play no recorded state: they are left out, and the recorded side below
    # still sees a replay that falls short of an end.
    keep = ~outside
    replay_index, recording_time = replay_index[keep], recording_time[keep]
    deviation, joint_gap = deviation[keep], joint_gap[keep]
    # Recording -> replay: each thinned recorded sample is centred on its best match in its
    # run of replay samples (a run can be long: the replay waits, or bridges a gap), the
    # samples between on the interpolation of those.
    best = np.array([best_match(row) for row in range(len(coarse_r))], dtype=float)
    centre_p = np.round(np.interp(np.arange(len(rt)), coarse_r, best)).astype(int)
    recorded_deviation, _, recorded_joint_gap, _ = _project(
        rq, dense_pq, dense_pt, index_p[centre_p], window_p * pieces_p)
    if deviation.max() >= recorded_deviation.max():
        worst = float(recording_time[int(np.argmax(deviation))])
    else:
        worst = float(rt[int(np.argmax(recorded_deviation))])
    joint_deviation = np.maximum(joint_gap.max(axis=0), recorded_joint_gap.max(axis=0))
    return Alignment(replay_index, recording_time, deviation, recorded_deviation,
                     float(max(deviation.max(), recorded_deviation.max())), worst,
                     (float(pt[first]), float(pt[last])), joint_deviation)


__all__ = ['Alignment', 'align', 'subsequence_dtw']
