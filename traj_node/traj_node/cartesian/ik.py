r"""
Inverse kinematics: damped least squares (numerical) and the planar 2R arm (analytic).

Damped least squares (Wampler 1986; Buss, "Introduction to inverse kinematics with Jacobian
transpose, pseudoinverse and damped least squares methods", eq. 11), with the pose error
:math:`e = (p_d - p, \; \mathrm{rotvec}(R_d R^T))` in the base frame:

.. math:: \Delta q = J^T (J J^T + \lambda^2 I)^{-1} e

The damping :math:`\lambda` adapts (Levenberg-Marquardt): it shrinks after a step that
reduces :math:`|e|` and grows after one that does not, so the solver is a Gauss-Newton step
far from singularities and stays bounded near them. Joint positions are clipped to the
chain's position limits after every step, so a pose that needs a joint outside its limits
does not converge and is reported unreachable.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy.linalg.lapack import dposv as _cholesky_solve

from .kernel import pose_error as kernel_pose_error
from .kernel import transform12
from .poses import rotation_error_vector
from ..core import InvalidInputError, KinematicsError

POSITION_ROWS = np.array([0, 1, 2])
ALL_ROWS = np.arange(6)


@dataclass(frozen=True)
class IKSolution:
    """``positions`` (n,), the final task-error norm ``residual``, ``iterations`` used."""

    positions: np.ndarray
    residual: float
    iterations: int


def pose_error(chain, q, target, rows=ALL_ROWS):
    """Task error (len(rows),): position error (m) and base-frame rotation vector (rad)."""
    T = chain.forward(q)
    error = np.concatenate([target[:3, 3] - T[:3, 3],
                            rotation_error_vector(T[:3, :3], target[:3, :3])])
    return error[rows]


def solve_dls(chain, target, seed, *, rows=ALL_ROWS, tolerance=1e-11, max_iterations=200,
              damping=1e-4):
    r"""
    Damped-least-squares IK for the (4, 4) ``target`` from ``seed`` (n,).

    :param rows: task rows to track (0-2 position, 3-5 orientation); position only for
        chains with fewer than six joints.
    :returns: :class:`IKSolution`; the caller decides whether ``residual`` is small enough.

    FK and the Jacobian come together from the chain's scalar kernel (:mod:`.kernel`): the
    evaluation that measures a candidate's error also gives the Jacobian of the next step, so
    an iteration costs one kinematics pass and one small linear solve. The solve is a
    Cholesky one (:math:`J J^T + \lambda^2 I` is symmetric positive definite), with an LU
    solve where rounding leaves it not numerically positive definite; a system that is
    exactly singular even so (a damping too small to count at a singular pose) is a rejected
    step: the damping grows.
    """
    lower, upper = chain.position_limits[:, 0], chain.position_limits[:, 1]
    if rows is ALL_ROWS:
        orientation, every_row = True, True
    else:
        rows = np.asarray(rows)
        orientation = bool((rows >= 3).any())
        every_row = orientation and len(rows) == 6
    goal = transform12(target)
    kernel = chain.kernel
    q = np.minimum(np.maximum(np.asarray(seed, dtype=float), lower), upper)

    def evaluate(positions):
        tip, columns = kernel.forward_jacobian(positions.tolist())
        error = kernel_pose_error(tip, goal, orientation)
        if not every_row:
            error = [error[i] for i in rows]
        return np.array(error), math.hypot(*error), columns

    error, norm, columns = evaluate(q)
    lam = damping
    diagonal = slice(None, None, len(error) + 1)   # the diagonal of the flat J J^T
    for iteration in range(1, max_iterations + 1):
        if norm < tolerance:
            return IKSolution(q, norm, iteration - 1)
        J = np.array(columns).T
        if not every_row:
            J = J[rows]
        system = J @ J.T
        system.flat[diagonal] += lam * lam
        _, solved, info = _cholesky_solve(system, error)
        if info != 0:
            try:
                solved = np.linalg.solve(system, error)
            except np.linalg.LinAlgError:
                solved = None
        if solved is None:
            # Exactly singular (the damping lost in rounding at a singular pose): no step,
            # rejected below, damped more.
            candidate_norm = math.inf
        else:
            candidate = np.minimum(np.maximum(q + J.T @ solved, lower), upper)
            candidate_error, candidate_norm, candidate_columns = evaluate(candidate)
        if candidate_norm < norm:
            q, error, norm, columns = candidate, candidate_error, candidate_norm, \
                candidate_columns
            lam = max(lam * 0.3, 1e-9)
        else:
            lam *= 5.0
            if lam > 1e6:
                break
    return IKSolution(q, norm, max_iterations)


def planar_2r_ik(x, y, link1, link2, *, elbow='positive'):
    r"""
    Analytic IK of the planar 2R arm (Niku §2; Spong §3.3), angles in rad, q2 relative.

    .. math:: \cos q_2 = \frac{x^2 + y^2 - l_1^2 - l_2^2}{2 l_1 l_2}, \quad
              q_1 = \operatorname{atan2}(y, x) - \operatorname{atan2}(l_2 \sin q_2,
              l_1 + l_2 \cos q_2)

    ``elbow`` "positive" takes :math:`q_2 \ge 0`, "negative" :math:`q_2 \le 0`. Vectorised
    over x, y (T,) → (T, 2); scalar → (2,).
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    cosine = (x ** 2 + y ** 2 - link1 ** 2 - link2 ** 2) / (2 * link1 * link2)
    if np.any(np.abs(cosine) > 1 + 1e-12):
        k = int(np.argmax(np.abs(np.atleast_1d(cosine)) > 1 + 1e-12))
        xk, yk = np.atleast_1d(x)[k], np.atleast_1d(y)[k]
        raise KinematicsError(
            f'point {k} ({xk:.6g}, {yk:.6g}) is unreachable by a 2R arm with links '
            f'{link1} and {link2}: distance {np.hypot(xk, yk):.6g} outside '
            f'[{abs(link1 - link2):.6g}, {link1 + link2:.6g}]', sample=k, pose=(xk, yk))
    if elbow not in ('positive', 'negative'):
        raise InvalidInputError(f"elbow is {elbow!r}: must be 'positive' or 'negative'")
    q2 = np.arccos(np.clip(cosine, -1.0, 1.0)) * (1.0 if elbow == 'positive' else -1.0)
    q1 = np.arctan2(y, x) - np.arctan2(link2 * np.sin(q2), link1 + link2 * np.cos(q2))
    return np.stack([q1, q2], axis=-1)
