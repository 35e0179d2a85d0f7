"""Exact limit checks on piecewise polynomials, and uniform time scaling to meet limits.

The check is analytic, not sampled: on each segment the extrema of a derivative polynomial lie
at the segment ends or at the real roots of the next derivative inside the segment.

A trajectory may carry ``limits_hold_from`` (absolute time, s; a break): the limits are only
checked from there on. Ruckig plans from *any* current state; from a state beyond the limits
it first brakes back into them (Berscheid & Kröger, RSS 2021, §III-A) and
:func:`traj_node.core.ruckig_convert.to_trajectory` sets ``limits_hold_from`` to the end of
that brake. Segments ending at or before it are skipped by :func:`violations`,
:func:`check_limits` and :func:`required_time_scale`; without the attribute every segment is
checked.
"""

from dataclasses import dataclass

import numpy as np

from .errors import LimitViolationError
from .trajectory import Trajectory, derivative_coefficients, polyval_ascending

QUANTITIES = ("velocity", "acceleration", "jerk")
ORDER = {"velocity": 1, "acceleration": 2, "jerk": 3}
# Relative slack so that a profile planned exactly at a limit is not flagged by rounding.
RELATIVE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Extremum:
    """The largest excursion of one quantity of one joint."""

    quantity: str
    joint: str
    time: float
    value: float


def _effective_degrees(coefficients):
    """Per row, the index of the highest coefficient that is not negligible (0 for constants)."""
    scale = np.max(np.abs(coefficients), axis=-1, keepdims=True)
    significant = np.abs(coefficients) > 1e-14 * np.maximum(scale, 1e-300)
    powers = np.arange(coefficients.shape[-1])
    return np.max(np.where(significant, powers, 0), axis=-1)


def _interior_critical_points(derivative, widths):
    """Real roots of each row's ``derivative`` polynomial strictly inside (0, width).

    ``derivative``: (M, m + 1) ascending; ``widths``: (M,). Rows are grouped by their true
    degree and each group solved at once: in closed form for degrees 1 and 2 (the velocity of
    cubic pieces, as ruckig and cubic plans make), through the eigenvalues of the companion
    matrices above. Returns (rows, taus): flat arrays of the row index and local time of every
    root found.
    """
    degrees = _effective_degrees(derivative)
    rows_out, taus_out = [], []
    for degree in np.unique(degrees):
        if degree < 1:
            continue
        rows = np.flatnonzero(degrees == degree)
        c = derivative[rows]
        if degree == 1:      # closed form: the one root of c0 + c1 tau
            roots = (-c[:, 0] / c[:, 1])[:, None]
            real = np.ones_like(roots, dtype=bool)
        elif degree == 2:    # closed form, in the cancellation-free form (Numerical Recipes 5.6)
            a, b, c0 = c[:, 2], c[:, 1], c[:, 0]
            discriminant = b * b - 4 * a * c0
            q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(discriminant, 0.0)), b))
            with np.errstate(divide="ignore", invalid="ignore"):
                roots = np.stack([q / a, np.where(q != 0, c0 / q, 0.0)], axis=1)
            real = np.repeat((discriminant >= 0)[:, None], 2, axis=1) & np.isfinite(roots)
        else:                # the eigenvalues of the companion matrices
            monic = c[:, :degree] / c[:, degree, None]
            companion = np.zeros((len(rows), degree, degree))
            companion[:, 0, :] = -monic[:, ::-1]
            companion[:, np.arange(1, degree), np.arange(degree - 1)] = 1.0
            eigenvalues = np.linalg.eigvals(companion)
            real = np.abs(eigenvalues.imag) <= 1e-9 * np.maximum(1.0, np.abs(eigenvalues.real))
            roots = eigenvalues.real
        h = widths[rows, None]
        inside = real & (roots > 0) & (roots < h)
        r, k = np.nonzero(inside)
        rows_out.append(rows[r])
        taus_out.append(roots[r, k])
    if not rows_out:
        return np.zeros(0, dtype=int), np.zeros(0)
    return np.concatenate(rows_out), np.concatenate(taus_out)


def extrema(trajectory, quantity):
    """Per joint ``(min, t_min, max, t_max)`` of a quantity over the whole trajectory.

    Returns four (n,) arrays. ``quantity`` is "position", "velocity", "acceleration" or "jerk".
    Candidates are every segment's two ends and the interior real roots of the next derivative,
    evaluated exactly; the whole trajectory is handled in a few batched numpy calls.
    """
    order = 0 if quantity == "position" else ORDER[quantity]
    coefficients = _derivative(trajectory, order)
    segments, n, width = coefficients.shape
    widths = np.diff(trajectory.breaks)
    flat = coefficients.reshape(segments * n, width)
    flat_widths = np.repeat(widths, n)
    rows, taus = _interior_critical_points(
        _derivative(trajectory, order + 1).reshape(segments * n, width), flat_widths)
    all_rows = np.concatenate([np.arange(segments * n), np.arange(segments * n), rows])
    all_taus = np.concatenate([np.zeros(segments * n), flat_widths, taus])
    values = polyval_ascending(flat[all_rows][:, None, :], all_taus)[:, 0]
    joints = all_rows % n
    times = trajectory.breaks[all_rows // n] + all_taus
    # Stable sorts by (joint, value) and (joint, -value): each joint's group starts at its
    # minimum (resp. maximum), its earliest occurrence on ties.
    starts = np.searchsorted(np.sort(joints), np.arange(n))
    low_index = np.lexsort((values, joints))[starts]
    high_index = np.lexsort((-values, joints))[starts]
    return values[low_index], times[low_index], values[high_index], times[high_index]


def _derivative(trajectory, order):
    """Coefficients of the ``order``-th derivative; the trajectory caches orders 0..3."""
    cached = getattr(trajectory, "_derivatives", None)
    if cached is not None and order < len(cached):
        return cached[order]
    return derivative_coefficients(trajectory.coefficients, order)


def _bounds(limits, quantity):
    """(lower, upper) (n,) arrays or (None, None)."""
    if quantity == "velocity":
        return limits.lower_velocity(), limits.max_velocity
    if quantity == "acceleration":
        return limits.lower_acceleration(), limits.max_acceleration
    return (None if limits.max_jerk is None else -limits.max_jerk), limits.max_jerk


# Two breaks closer than this (relative to the time scale) are the same instant.
BREAK_TOLERANCE = 1e-12


def checked_part(trajectory):
    """The part of ``trajectory`` the limits apply to: from ``limits_hold_from`` on.

    Returns the trajectory itself when it has no ``limits_hold_from`` (or it is at the
    start), None when every segment ends by then, otherwise a :class:`Trajectory` of the
    segments that end after it.
    """
    hold_from = trajectory.limits_hold_from
    if hold_from is None:
        return trajectory
    breaks = trajectory.breaks
    slack = BREAK_TOLERANCE * max(1.0, abs(float(hold_from)))
    first = int(np.searchsorted(breaks[1:], float(hold_from) + slack, side="right"))
    if first == 0:
        return trajectory
    if first >= len(breaks) - 1:
        return None
    return Trajectory(breaks[first:], trajectory.coefficients[first:],
                      trajectory.joint_names, method=trajectory.method)


def violations(trajectory, limits):
    """Every (quantity, joint) whose extremum breaks its limit, worst ratio first.

    Each item is ``(ratio, Extremum, limit)``; ratio = |value| / |limit| > 1. Only the part
    from ``trajectory.limits_hold_from`` on is checked (see :func:`checked_part`).
    """
    trajectory = checked_part(trajectory)
    if trajectory is None:
        return []
    found = []
    for quantity in QUANTITIES:
        lower, upper = _bounds(limits, quantity)
        if upper is None:
            continue
        lows, low_times, highs, high_times = extrema(trajectory, quantity)
        for j, name in enumerate(trajectory.joint_names):
            for value, time, bound in ((highs[j], high_times[j], upper[j]),
                                       (lows[j], low_times[j], lower[j])):
                ratio = value / bound
                if ratio > 1 + RELATIVE_TOLERANCE:
                    found.append((ratio, Extremum(quantity, name, float(time), float(value)),
                                  float(bound)))
    found.sort(key=lambda item: -item[0])
    return found


def check_limits(trajectory, limits):
    """Raise :class:`LimitViolationError` naming joint, time and value of the worst violation."""
    found = violations(trajectory, limits)
    if found:
        _, worst, bound = found[0]
        raise LimitViolationError(
            f"{worst.quantity} of joint '{worst.joint}' reaches {worst.value:.6g} at "
            f"t = {worst.time:.6g} s: limit is {bound:.6g}",
            quantity=worst.quantity, joint=worst.joint, time=worst.time, value=worst.value,
            limit=bound,
        )


def required_time_scale(trajectory, limits):
    """The smallest factor s >= 1 such that ``trajectory.time_scaled(s)`` meets the limits.

    Uniform scaling divides velocity by s, acceleration by s², jerk by s³, so the factor is
    the largest of ratio, sqrt(ratio) and cbrt(ratio) over the violations.
    """
    factor = 1.0
    for ratio, extremum, _ in violations(trajectory, limits):
        factor = max(factor, ratio ** (1.0 / ORDER[extremum.quantity]))
    return factor


def stretch_to_limits(trajectory, limits):
    """The trajectory uniformly slowed to the shortest duration that meets the limits.

    Exact for profiles that start and end at rest; a non-zero boundary velocity scales with
    the time (use :func:`traj_node.core.planner.plan` with ``stretch=True`` to re-plan
    instead, which keeps the waypoint velocities).
    """
    factor = required_time_scale(trajectory, limits)
    if factor <= 1.0:
        return trajectory
    # A hair above the exact factor so the stretched plan passes the check after rounding.
    return trajectory.time_scaled(factor * (1 + 1e-12))


__all__ = [
    "Extremum", "check_limits", "checked_part", "extrema", "required_time_scale",
    "stretch_to_limits", "violations", "Trajectory",
]
