"""The trajectory type every method returns: piecewise polynomials per joint.

A trajectory of ``n`` joints over ``K`` segments is the break times ``t_0 < t_1 < ... < t_K``
and one polynomial per segment and joint in the local time :math:`\\tau = t - t_k`:

.. math:: q_j(t) = \\sum_{i=0}^{d} c_{k,j,i} \\, \\tau^i, \\quad t_k \\le t \\le t_{k+1}

``coefficients`` has shape ``(K, n, d + 1)``, ascending powers. Sampling is a pure function of
the times passed in (the caller owns the clock), vectorised over times and joints:

- before ``t_0`` it returns the start state (position, velocity, acceleration at ``t_0``),
- exactly on a break it returns the later segment's value (equal to the earlier one's at a
  continuous join),
- after ``t_K`` it returns the final state,
- outside ``[t_0, t_K]`` the jerk is zero.
"""

from dataclasses import dataclass

import numpy as np

from .errors import InvalidInputError
from .validation import finite_array, increasing_times, joint_names_list


@dataclass(frozen=True)
class Sample:
    """Samples at ``t`` (shape ``(T,)``); every other field has shape ``(T, n_joints)``."""

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    jerks: np.ndarray


def derivative_coefficients(coefficients, order=1):
    """Coefficients (ascending powers, last axis) of the ``order``-th derivative, same shape."""
    c = np.asarray(coefficients, dtype=float)
    degree = c.shape[-1] - 1
    for _ in range(order):
        powers = np.arange(1, degree + 1, dtype=float)
        c = np.concatenate([c[..., 1:] * powers, np.zeros(c.shape[:-1] + (1,))], axis=-1)
    return c


def polyval_ascending(coefficients, tau):
    """Evaluate ascending-power polynomials by Horner's rule.

    ``coefficients``: (T, n, d + 1); ``tau``: (T,) → (T, n).
    """
    result = coefficients[..., -1].copy()
    tau_column = tau[:, None]
    for i in range(coefficients.shape[-1] - 2, -1, -1):
        result *= tau_column
        result += coefficients[..., i]
    return result


def hold_times(value, joint_names, field="limits_hold_from"):
    """``value`` as a read-only (n,) array of finite times (a scalar is broadcast), or None."""
    if value is None:
        return None
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{field} must be a time or one time per joint (s), "
                                f"got {value!r}") from None
    if array.ndim == 0:
        array = np.full(len(joint_names), float(array))
    if array.shape != (len(joint_names),):
        raise InvalidInputError(
            f"{field} has shape {array.shape}: expected a scalar or ({len(joint_names)},), "
            f"one time per joint of {list(joint_names)}"
        )
    bad = ~np.isfinite(array)
    if bad.any():
        j = int(np.argmax(bad))
        raise InvalidInputError(
            f"{field} of joint '{joint_names[j]}' is {array[j]}: must be a finite time (s)"
        )
    array.flags.writeable = False  # a copy, read-only: set a new value to change it
    return array


class Trajectory:
    """Piecewise-polynomial joint trajectory (see the module docstring for the contract).

    :param breaks: (K + 1,) strictly increasing segment boundary times, s.
    :param coefficients: (K, n, d + 1) ascending-power coefficients in local time.
    :param joint_names: the ``n`` joint names, in column order.
    :param method: the planner method that made it (informative).
    :param waypoint_times: the times at which the waypoints are passed, when they differ from
        the breaks (e.g. ruckig adds breaks at every jerk switch); defaults to the breaks.
    :param limits_hold_from: per joint, the absolute time (s; a break) from which that joint's
        kinematic limits apply, when it starts beyond them (ruckig first brakes the joint back
        into its limits); (n,) or a scalar for every joint; None: every joint from the start.
        Stored as a read-only (n,) float array or None; carried through shifting, scaling and
        concatenation.
    """

    def __init__(self, breaks, coefficients, joint_names, *, method="", waypoint_times=None,
                 limits_hold_from=None):
        self.joint_names = joint_names_list(joint_names)
        self.breaks = increasing_times(breaks, "breaks")
        coefficients = finite_array(coefficients, "coefficients", ndim=3)
        if coefficients.shape[:2] != (len(self.breaks) - 1, len(self.joint_names)):
            raise InvalidInputError(
                f"coefficients must have shape ({len(self.breaks) - 1}, {len(self.joint_names)}, "
                f"degree + 1) for {len(self.breaks)} breaks and {len(self.joint_names)} joints, "
                f"got {coefficients.shape}"
            )
        self.coefficients = coefficients
        self.method = method
        self.waypoint_times = (
            self.breaks.copy() if waypoint_times is None else np.asarray(waypoint_times, float)
        )
        self.limits_hold_from = limits_hold_from
        self._derivatives = [coefficients] + [
            derivative_coefficients(coefficients, order) for order in (1, 2, 3)
        ]

    # -- where the limits apply -------------------------------------------------------------
    @property
    def limits_hold_from(self):
        """(n,) absolute times from which each joint's limits are checked, or None (all)."""
        return self._limits_hold_from

    @limits_hold_from.setter
    def limits_hold_from(self, value):
        self._limits_hold_from = hold_times(value, self.joint_names)

    # -- shape and timing ------------------------------------------------------------------
    @property
    def n_joints(self):
        return len(self.joint_names)

    @property
    def start_time(self):
        return float(self.breaks[0])

    @property
    def end_time(self):
        return float(self.breaks[-1])

    @property
    def duration(self):
        return float(self.breaks[-1] - self.breaks[0])

    @property
    def knot_times(self):
        """The segment boundaries (all breaks)."""
        return self.breaks.copy()

    @property
    def degree(self):
        return self.coefficients.shape[-1] - 1

    # -- sampling --------------------------------------------------------------------------
    def sample(self, times):
        """Positions, velocities, accelerations and jerks at ``times`` ((T,) or scalar).

        Returns a :class:`Sample` whose arrays are ``(T, n_joints)``.
        """
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if t.ndim != 1:
            raise InvalidInputError(f"times must be a scalar or 1-D, got shape {t.shape}")
        if not np.isfinite(t).all():
            raise InvalidInputError("times must be finite (no NaN or inf)")
        clamped = np.clip(t, self.breaks[0], self.breaks[-1])
        segment = np.clip(
            np.searchsorted(self.breaks, clamped, side="right") - 1, 0, len(self.breaks) - 2
        )
        tau = clamped - self.breaks[segment]
        values = [polyval_ascending(c[segment], tau) for c in self._derivatives]
        outside = (t < self.breaks[0]) | (t > self.breaks[-1])
        values[3][outside] = 0.0
        return Sample(t, *values)

    def at_time(self, t):
        """``(position, velocity, acceleration, jerk)`` at scalar ``t``, each of shape (n,)."""
        s = self.sample(float(t))
        return s.positions[0], s.velocities[0], s.accelerations[0], s.jerks[0]

    def __call__(self, times):
        """Positions only: (T, n) for an array, (n,) for a scalar."""
        positions = self.sample(times).positions
        return positions[0] if np.ndim(times) == 0 else positions

    def sample_uniform(self, dt):
        """Samples every ``dt`` seconds from start to end, the end time always included."""
        dt = float(dt)
        if not np.isfinite(dt) or dt <= 0:
            raise InvalidInputError(f"dt is {dt}: must be a finite number > 0")
        count = int(np.floor(self.duration / dt + 1e-9))
        if count > 10_000_000:
            raise InvalidInputError(
                f"dt = {dt} over {self.duration} s gives {count} samples: at most 10000000"
            )
        t = self.start_time + dt * np.arange(count + 1)
        if self.end_time - t[-1] > 1e-9 * max(1.0, self.duration):
            t = np.append(t, self.end_time)
        else:
            t[-1] = self.end_time
        return self.sample(t)

    # -- transformations -------------------------------------------------------------------
    def time_scaled(self, factor):
        """The same path slowed down by ``factor`` (> 0): ``q'(t0 + s) = q(t0 + s / factor)``.

        Velocities scale by 1/factor, accelerations by 1/factor², jerks by 1/factor³.
        """
        factor = float(factor)
        if not np.isfinite(factor) or factor <= 0:
            raise InvalidInputError(f"time scale factor is {factor}: must be a finite number > 0")
        powers = factor ** -np.arange(self.degree + 1, dtype=float)
        breaks = self.breaks[0] + (self.breaks - self.breaks[0]) * factor
        waypoint_times = self.breaks[0] + (self.waypoint_times - self.breaks[0]) * factor
        hold_from = (None if self.limits_hold_from is None
                     else self.breaks[0] + (self.limits_hold_from - self.breaks[0]) * factor)
        return Trajectory(
            breaks, self.coefficients * powers, self.joint_names,
            method=self.method, waypoint_times=waypoint_times, limits_hold_from=hold_from,
        )

    def shifted(self, offset):
        """The same trajectory starting ``offset`` seconds later."""
        return Trajectory(
            self.breaks + float(offset), self.coefficients, self.joint_names,
            method=self.method, waypoint_times=self.waypoint_times + float(offset),
            limits_hold_from=(None if self.limits_hold_from is None
                              else self.limits_hold_from + float(offset)),
        )

    @staticmethod
    def concatenate(parts, *, method=None):
        """Join trajectories end to start (each part's start time must equal the previous end).

        Parts may have different degrees (lower ones are zero-padded) but the same joints.
        Only the first part may start beyond the limits: its ``limits_hold_from`` is kept.
        """
        parts = list(parts)
        if not parts:
            raise InvalidInputError("concatenate needs at least one trajectory")
        names = parts[0].joint_names
        degree = max(p.degree for p in parts)
        breaks = [parts[0].breaks]
        coefficients = []
        waypoints = [parts[0].waypoint_times]
        for k, part in enumerate(parts):
            if part.joint_names != names:
                raise InvalidInputError(
                    f"part {k} has joints {part.joint_names}, expected {names}"
                )
            if k > 0:
                gap = part.start_time - parts[k - 1].end_time
                if abs(gap) > 1e-9 * max(1.0, abs(part.start_time)):
                    raise InvalidInputError(
                        f"part {k} starts at {part.start_time} s, not where part {k - 1} ends "
                        f"({parts[k - 1].end_time} s)"
                    )
                breaks.append(part.breaks[1:] - gap)
                waypoints.append(part.waypoint_times[1:] - gap)
            pad = degree - part.degree
            coefficients.append(np.pad(part.coefficients, ((0, 0), (0, 0), (0, pad))))
        return Trajectory(
            np.concatenate(breaks), np.concatenate(coefficients), names,
            method=parts[0].method if method is None else method,
            waypoint_times=np.concatenate(waypoints),
            limits_hold_from=parts[0].limits_hold_from,
        )

    @classmethod
    def from_hermite(cls, times, positions, velocities, accelerations, jerks=None, *,
                     joint_names, method=""):
        """Piecewise cubic (or quintic with accelerations) through sampled states.

        With ``accelerations`` None: cubic Hermite segments matching position and velocity at
        both ends of each interval (C1). With accelerations: quintic segments matching position,
        velocity and acceleration at both ends (C2). Arrays are (N, n), ``times`` (N,).
        """
        from .polynomials import hermite_coefficients  # local: polynomials imports this module

        times = increasing_times(times, "times")
        n = len(joint_names)
        p = finite_array(positions, "positions", shape=(len(times), n))
        v = finite_array(velocities, "velocities", shape=(len(times), n))
        a = None if accelerations is None else finite_array(
            accelerations, "accelerations", shape=(len(times), n))
        h = np.diff(times)[:, None]
        if a is None:
            coefficients = hermite_coefficients(h, p[:-1], v[:-1], p[1:], v[1:])
        else:
            coefficients = hermite_coefficients(h, p[:-1], v[:-1], p[1:], v[1:], a[:-1], a[1:])
        return cls(times, coefficients, joint_names, method=method)

    def __repr__(self):
        return (
            f"Trajectory(method={self.method!r}, joints={self.joint_names}, "
            f"duration={self.duration:.6g} s, segments={len(self.breaks) - 1}, "
            f"degree={self.degree})"
        )
