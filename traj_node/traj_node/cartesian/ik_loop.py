r"""
The IK loop: the path sampled at the control period and solved joint by joint.

Niku 3e §7 "Cartesian-space trajectories": increment the time, compute the hand pose from the
path and its time law, solve the inverse kinematics, send the joints. For each sample:

.. math:: \nu = x'(s) \dot s, \quad \dot\nu = x''(s) \dot s^2 + x'(s) \ddot s, \quad
          \dot q = J^+ \nu, \quad \ddot q = J^+ (\dot\nu - \dot J \dot q)

(:math:`x` stacks position and orientation; :math:`\dot J \dot q` by a central difference of
J along :math:`\dot q`). IK is warm-started by linear extrapolation of the two previous samples.
Failures name the sample, its time and the pose: unreachable (IK residual above
:data:`IK_POSITION_TOLERANCE`), singular (smallest singular value of the tracked Jacobian rows
below the threshold), branch flip (a joint moves in one period by more than its velocity
limit allows beyond what the sampled velocities explain).
"""

from dataclasses import dataclass

import numpy as np

from .ik import pose_error, solve_dls
from .poses import quaternion
from .timelaw import JERK_LIMITED_PROFILE, reach_times
from ..core import InvalidInputError, KinematicsError, Limits

IK_POSITION_TOLERANCE = 1e-9   # task-error norm accepted as "on the path"
# Used for the branch-flip test when neither the request nor the URDF limits a joint's speed.
DEFAULT_JOINT_SPEED = np.pi    # rad/s (or m/s)
MAX_SAMPLES = 1_000_000
# Time-law breaks closer than this (s) to the one before are one knot: a ruckig profile can have
# phases of nanoseconds (a speed met to the last digit), and a Hermite piece that short
# would amplify the IK residual into its jerk; the jerk such a phase carries moves the
# acceleration by nothing measurable.
MIN_KNOT_GAP_S = 1e-6


@dataclass
class Timing:
    """The motions (paths), their time laws s(t) and the motions' start times (+ the end)."""

    paths: list
    laws: list
    offsets: np.ndarray

    @property
    def duration(self):
        return float(self.offsets[-1])

    def sample_times(self, period):
        count = int(np.floor(self.duration / period + 1e-9))
        if count + 1 > MAX_SAMPLES:
            raise InvalidInputError(
                f'period_s = {period} over {self.duration:.6g} s gives {count + 1} samples: '
                f'at most {MAX_SAMPLES}')
        # The stops and the time laws' own breaks are samples too (but one of breaks within
        # MIN_KNOT_GAP_S), so an acceleration switch (lspb, ruckig) falls on a knot of the
        # joint trajectory, not inside a Hermite segment;
        # so are the blend windows' edges, where the tool jerk jumps (:func:`_with_edges`);
        # grid samples closer than a quarter period to one of them are dropped (a sliver
        # segment would make the Hermite interpolation stiff).
        # A jerk_limited_profile law has seven phases in each zone, some far shorter than a
        # period (the margin a zone keeps, at a blend's speed): its breaks keep the quarter
        # period between them that the edges keep; its joins are continuous in acceleration.
        law_breaks = [_spaced(law.breaks, 0.25 * period) - law.breaks[0] + offset
                      if law.method == JERK_LIMITED_PROFILE else
                      law.breaks - law.breaks[0] + offset
                      for law, offset in zip(self.laws, self.offsets[:-1])]
        knots = np.unique(np.clip(np.concatenate([self.offsets] + law_breaks), 0.0,
                                  self.duration))
        knots = _without_slivers(knots, np.clip(self.offsets, 0.0, self.duration))
        knots = _with_edges(knots, self.window_edge_times(), 0.25 * period)
        grid = period * np.arange(count + 1)
        nearest = np.searchsorted(knots, grid).clip(1, len(knots) - 1)
        gap = np.minimum(np.abs(grid - knots[nearest - 1]), np.abs(knots[nearest] - grid))
        t = np.unique(np.concatenate([knots, grid[gap > 0.25 * period]]))
        return t[np.concatenate([[True], np.diff(t) > 1e-9])]

    def window_edge_times(self, iterations=64):
        """
        Return the times (sorted) at which the path enters and leaves each blend window.

        The times at which s(t) reaches :meth:`.paths.Path.window_edges`, by bisection (the
        time laws never travel backwards).
        """
        times = [np.zeros(0)]
        for path, law, offset in zip(self.paths, self.laws, self.offsets[:-1]):
            edges = path.window_edges()
            if len(edges):
                times.append(offset + reach_times(law, edges, iterations)
                             - float(law.start_time))
        return np.sort(np.concatenate(times))

    def states(self, t, delta=1e-6):
        """Per sample: pose, twist (6,) and twist derivative (6,), as arrays."""
        group = np.clip(np.searchsorted(self.offsets, t, side='right') - 1, 0,
                        len(self.paths) - 1)
        T = len(t)
        positions, rotations = np.zeros((T, 3)), np.zeros((T, 3, 3))
        twist, twist_rate = np.zeros((T, 6)), np.zeros((T, 6))
        # Each motion's samples, in the order given, found by one sort (not one comparison
        # of every sample per motion: a goal of thousands of stops has thousands of motions).
        order = np.argsort(group, kind='stable')
        bounds = np.searchsorted(group[order], np.arange(len(self.paths) + 1))
        for g, (path, law) in enumerate(zip(self.paths, self.laws)):
            index = order[bounds[g]:bounds[g + 1]]
            if not len(index):
                continue
            sample = law.sample(t[index] - self.offsets[g])
            s, sd, sdd = (x[:, 0] for x in (sample.positions, sample.velocities,
                                            sample.accelerations))
            st = path.state(s)
            lo, hi = path.state(s - delta), path.state(s + delta)
            ds = (hi.s - lo.s)[:, None]
            angular_second = (hi.angular_rates - lo.angular_rates) / np.where(ds > 0, ds, 1.0)
            positions[index], rotations[index] = st.positions, st.rotations
            twist[index, :3] = st.tangents * sd[:, None]
            twist[index, 3:] = st.angular_rates * sd[:, None]
            twist_rate[index, :3] = st.curvatures * sd[:, None] ** 2 + st.tangents * sdd[:, None]
            twist_rate[index, 3:] = angular_second * sd[:, None] ** 2 + \
                st.angular_rates * sdd[:, None]
        return positions, rotations, twist, twist_rate


def _spaced(breaks, spacing):
    """Return the first and last of ``breaks`` and the inner ones ``spacing`` from the kept."""
    kept = [breaks[0]]
    for value in breaks[1:-1]:
        if value - kept[-1] >= spacing and breaks[-1] - value >= spacing:
            kept.append(value)
    kept.append(breaks[-1])
    return np.array(kept)


def _without_slivers(knots, kept):
    """
    Return the sorted ``knots`` without those within :data:`MIN_KNOT_GAP_S` of another.

    Every knot in ``kept`` (the motions' starts and the end) stays; of two other knots that
    close the earlier stays, and one that close to a kept knot goes.
    """
    result = []
    for knot in knots:
        fixed = knot in kept
        if result and knot - result[-1] <= MIN_KNOT_GAP_S:
            if not fixed:
                continue
            if result[-1] not in kept:
                result.pop()
        result.append(knot)
    return np.array(result)


def _with_edges(knots, edges, spacing):
    r"""
    Return the sorted ``knots`` with the blend-window ``edges`` that keep ``spacing`` from them.

    The tool jerk jumps at a window's edge (:meth:`.paths.Path.window_edges`); a quintic
    Hermite piece across it follows the jump with a quadratic jerk that overshoots the path's
    by several per cent, and the trajectory is then slowed for it. A knot at the edge lets
    each piece follow a smooth stretch of the path. An edge closer than ``spacing`` to a knot
    or to an edge already kept (a window crossed within a fraction of a period) is left out:
    a sliver piece would amplify the IK residual into its jerk (:math:`\propto 1 / h^3`).
    """
    kept = []
    for edge in edges:
        i = np.searchsorted(knots, edge)
        near = [knots[j] for j in (i - 1, i) if 0 <= j < len(knots)]
        if kept:
            near.append(kept[-1])
        if all(abs(edge - x) >= spacing for x in near):
            kept.append(edge)
    return np.union1d(knots, kept) if kept else knots


def pose_text(position, rotation):
    q = quaternion(rotation)
    return (f"position [{', '.join(f'{x:.6g}' for x in position)}], orientation "
            f"[{', '.join(f'{x:.6g}' for x in q)}]")


def joint_speed_limits(chain, limits):
    """(n,) finite joint speeds for the branch-flip test: the limits', else the chain's."""
    if limits.max_velocity is not None:
        fallback = joint_speed_limits(chain, Limits())
        return np.where(np.isfinite(limits.max_velocity), limits.max_velocity, fallback)
    if chain.velocity_limits is not None:
        return np.where(np.isfinite(chain.velocity_limits), chain.velocity_limits,
                        DEFAULT_JOINT_SPEED)
    return np.full(chain.n_joints, DEFAULT_JOINT_SPEED)


CHUNK = 64  # samples solved before their batched checks (bounds the work past a failure)


# The failure's words in the message -> KinematicsError.kind.
_KINDS = {'is unreachable': 'unreachable', 'is singular': 'singular',
          'flips the IK branch': 'branch_flip'}


def _kinematics_error(kind, k, t, positions, rotations, detail):
    return KinematicsError(
        f'sample {k} (t = {t[k]:.6g} s) {kind}: {pose_text(positions[k], rotations[k])}; '
        f'{detail}', sample=k, pose=(positions[k].tolist(), quaternion(rotations[k]).tolist()),
        kind=_KINDS[kind])


def _solve_positions(chain, q, t, start, stop, target_of, rows, ik):
    """
    Solve IK for samples ``start`` .. ``stop - 1`` into ``q``.

    Return the first unreachable sample and its residual, or ``(None, 0)``. Seeds extrapolate
    the two previous samples linearly (the path is smooth, so the seed is O(dt²) off and
    Gauss-Newton needs one or two steps).
    """
    for k in range(start, stop):
        if k == 1:
            seed = q[0]
        else:
            seed = q[k - 1] + (q[k - 1] - q[k - 2]) * ((t[k] - t[k - 1]) / (t[k - 1] - t[k - 2]))
        target = target_of(k)
        if ik is None:
            solution = solve_dls(chain, target, seed, rows=rows)
            q[k], residual = solution.positions, solution.residual
        else:
            q[k] = ik(target, seed, k)
            # A solver's non-finite answer (NaN: no solution) has no pose error to measure.
            residual = (float(np.linalg.norm(pose_error(chain, q[k], target, rows)))
                        if np.isfinite(q[k]).all() else float('nan'))
        if not residual <= IK_POSITION_TOLERANCE:   # a NaN residual is no solution either
            return k, residual
    return None, 0.0


# Singular values below this fraction of the largest are dropped from a pseudo-inverse (numpy's
# pinv default).
PINV_RCOND = 1e-15


def pseudo_inverse(u, singular_values, vt):
    """
    Return the pseudo-inverses (T, n, m) of matrices from their SVDs ``u, singular_values, vt``.

    As ``np.linalg.pinv`` computes them from the same decomposition (singular values up to
    :data:`PINV_RCOND` times the largest dropped), so that a caller that needs the singular
    values too decomposes once.
    """
    large = singular_values > PINV_RCOND * singular_values.max(axis=-1, keepdims=True)
    inverse = np.divide(1.0, singular_values, where=large,
                        out=np.zeros_like(singular_values))
    return np.matmul(np.swapaxes(vt, -1, -2), inverse[..., None] * np.swapaxes(u, -1, -2))


def _rates(chain, q, twist, twist_rate, rows):
    r"""
    Compute the joint rates of a twist and the smallest singular value of J.

    Batched :math:`\dot q = J^+ \nu`, :math:`\ddot q = J^+ (\dot\nu - \dot J \dot q)`
    and the smallest singular value of J, for q (T, n).
    """
    J = chain.jacobian(q)[:, rows]
    u, singular_values, vt = np.linalg.svd(J, full_matrices=False)
    sigma = singular_values.min(axis=1)
    J_pinv = pseudo_inverse(u, singular_values, vt)
    qd = np.einsum('tij,tj->ti', J_pinv, twist[:, rows])
    h = 1e-6
    # J-dot q-dot as the derivative of J along q-dot (central difference).
    J_dot = (chain.jacobian(q + h * qd) - chain.jacobian(q - h * qd))[:, rows] / (2 * h)
    J_dot_qd = np.einsum('tij,tj->ti', J_dot, qd)
    qdd = np.einsum('tij,tj->ti', J_pinv, twist_rate[:, rows] - J_dot_qd)
    return qd, qdd, sigma


def solve_samples(chain, q_start, t, poses, twist, twist_rate, rows, ik, speed_limits,
                  singularity_threshold):
    """
    IK at every sample; (q, qd, qdd) each (T, n).

    Positions are solved one sample after the other (each seeds the next); velocities,
    accelerations and the singularity and branch-flip checks are batched per chunk of
    :data:`CHUNK` samples. The first failing sample is reported, and at one sample in the
    order unreachable, singular, branch flip, as a sample-by-sample loop would.
    """
    T, n = len(t), chain.n_joints
    q, qd, qdd = np.zeros((T, n)), np.zeros((T, n)), np.zeros((T, n))
    positions, rotations = poses
    q[0] = q_start

    def target_of(k):
        target = np.eye(4)
        target[:3, :3], target[:3, 3] = rotations[k], positions[k]
        return target

    for start in range(0, T, CHUNK):
        stop = min(start + CHUNK, T)
        unreachable, residual = _solve_positions(chain, q, t, max(start, 1), stop, target_of,
                                                 rows, ik)
        solved = stop if unreachable is None else unreachable
        if solved > start:
            block = slice(start, solved)
            qd[block], qdd[block], sigma = _rates(chain, q[block], twist[block],
                                                  twist_rate[block], rows)
            singular = np.flatnonzero(sigma < singularity_threshold)
            first = max(start, 1)
            dt = t[first:solved] - t[first - 1:solved - 1]
            unexplained = np.abs(q[first:solved] - q[first - 1:solved - 1]
                                 - 0.5 * (qd[first:solved] + qd[first - 1:solved - 1])
                                 * dt[:, None])
            allowed = speed_limits[None, :] * dt[:, None]
            flips = np.flatnonzero((unexplained > allowed).any(axis=1))
            k_singular = start + singular[0] if len(singular) else T
            k_flip = first + flips[0] if len(flips) else T
            if k_singular <= k_flip and k_singular < T:
                k = k_singular
                raise _kinematics_error(
                    'is singular', k, t, positions, rotations,
                    f'smallest singular value of the Jacobian {sigma[k - start]:.3g} < '
                    f'{singularity_threshold:g}')
            if k_flip < T:
                k, row = k_flip, k_flip - first
                j = int(np.argmax(unexplained[row] - allowed[row]))
                raise _kinematics_error(
                    'flips the IK branch', k, t, positions, rotations,
                    f"joint '{chain.joint_names[j]}' jumps {q[k, j] - q[k - 1, j]:.6g} in "
                    f'{dt[row]:.6g} s (its velocity limit {speed_limits[j]:.6g} allows '
                    f'{allowed[row, j]:.6g})')
        if unreachable is not None:
            raise _kinematics_error(
                'is unreachable', unreachable, t, positions, rotations,
                f'IK residual {residual:.3g} (joint limits respected)')
    return q, qd, qdd
