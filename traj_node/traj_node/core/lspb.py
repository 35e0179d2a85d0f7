r"""
Linear segment with parabolic blends (trapezoid) and minimum-time bang-bang, rest to rest.

One joint moving :math:`\Delta = q_f - q_0` in :math:`t_f` with blend time :math:`t_b` and
blend acceleration :math:`a` (Spong §5.5.3; Mittal & Nagrath eqs. 7.16-7.23):

.. math:: q(t) = \begin{cases}
              q_0 + \tfrac12 a t^2 & 0 \le t \le t_b \\
              \tfrac12 (q_0 + q_f - V t_f) + V t & t_b < t \le t_f - t_b \\
              q_f - \tfrac12 a (t_f - t)^2 & t_f - t_b < t \le t_f
          \end{cases}, \qquad V = a t_b

Given :math:`t_f` and :math:`a` (Mittal eq. 7.21), :math:`a t_b^2 - a t_f t_b + |\Delta| = 0`:

.. math:: t_b = \frac{t_f}{2} - \frac{\sqrt{a^2 t_f^2 - 4 a |\Delta|}}{2 a},
          \qquad a \ge \frac{4 |\Delta|}{t_f^2}

Given :math:`t_f` and the cruise velocity :math:`V` (Spong eq. 5.24):
:math:`t_b = (q_0 - q_f + V t_f)/V`, feasible iff :math:`|\Delta|/t_f < |V| \le 2|\Delta|/t_f`.

Minimum time under :math:`|v| \le v_{max}`, :math:`|a| \le a_{max}`: a trapezoid
:math:`t_b = v_{max}/a_{max}`, :math:`t_f = |\Delta|/v_{max} + v_{max}/a_{max}` when
:math:`|\Delta| \ge v_{max}^2/a_{max}`, otherwise the triangle (bang-bang, Spong §5.5.4)
:math:`t_s = \sqrt{|\Delta|/a_{max}}`, :math:`t_f = 2 t_s`, peak velocity :math:`a_{max} t_s`.

Several joints are synchronised: the slowest sets :math:`t_f`, every other joint keeps its own
acceleration and gets the trapezoid of that duration from eq. 7.21 (a lower cruise velocity),
so all start and stop together. Bang-bang joints instead keep the triangle shape with the
acceleration :math:`4|\Delta|/t_f^2`.

Asymmetric limits: a rest-to-rest move both accelerates and decelerates, so the blend
acceleration bound is :math:`\min(a_{max}, |a_{min}|)`; the cruise bound is ``max_velocity``
for a positive move and ``|min_velocity|`` for a negative one.
"""

from dataclasses import dataclass

import numpy as np

from .errors import InfeasibleError, InvalidInputError
from .lspb_via import require_rest
from .methods.bangbang import BangBangOptions
from .methods.lspb import LspbOptions
from .piecewise_acceleration import trajectory_from_accelerations

# A goal equal to the start still gives a valid (stationary) trajectory of this length, s.
ZERO_MOTION_DURATION = 1e-3
# Relative slack on feasibility bounds so a value planned exactly at a bound is accepted.
BOUND_TOLERANCE = 1e-12


@dataclass(frozen=True)
class TrapezoidProfile:
    """
    Rest-to-rest LSPB of n joints over one common duration; each field (n,) but the times.

    ``accelerations`` are signed (the sign of Δ; 0 for a holding joint) and a triangle is a
    trapezoid with ``blend_times == duration / 2``.
    """

    start_time: float
    duration: float
    start_positions: np.ndarray
    deltas: np.ndarray
    blend_times: np.ndarray
    accelerations: np.ndarray

    @property
    def cruise_velocities(self):
        """(n,) signed velocity of the linear part (the peak velocity of a triangle)."""
        return self.accelerations * self.blend_times


# -- pure per-joint maths (vectorised over joints) ----------------------------------------------
def minimum_acceleration(delta, duration):
    """Smallest blend acceleration of an LSPB moving ``delta`` in ``duration``: 4|Δ|/t_f²."""
    return 4 * np.abs(delta) / duration**2


def blend_time_from_acceleration(delta, duration, acceleration):
    r"""
    Mittal eq. 7.21, :math:`t_b = t_f/2 - \sqrt{t_f^2/4 - |\Delta|/a}`.

    Written as :math:`(|\Delta|/a) / (t_f/2 + \sqrt{\cdot})` to avoid cancellation; the
    radicand is clipped at 0 (the triangle), so check :func:`minimum_acceleration` first.
    """
    ratio = np.abs(delta) / acceleration
    return ratio / (duration / 2 + np.sqrt(np.maximum(duration**2 / 4 - ratio, 0.0)))


def blend_time_from_velocity(delta, duration, cruise_speed):
    r"""Spong eq. 5.24, :math:`t_b = (q_0 - q_f + V t_f)/V = t_f - |\Delta|/|V|`."""
    return duration - np.abs(delta) / cruise_speed


def minimum_time(delta, max_speed, max_acceleration):
    """Per joint ``(duration, blend_time)`` of the fastest trapezoid or triangle."""
    distance = np.abs(delta)
    cruises = distance >= max_speed**2 / max_acceleration
    blend = np.where(cruises, max_speed / max_acceleration,
                     np.sqrt(distance / max_acceleration))
    duration = np.where(cruises, distance / max_speed + max_speed / max_acceleration, 2 * blend)
    return duration, blend


def switching_time(delta, acceleration):
    r"""Spong's bang-bang switching time :math:`t_s = \sqrt{|\Delta|/\alpha}`."""
    return np.sqrt(np.abs(delta) / acceleration)


# -- request handling ----------------------------------------------------------------------
def _two_points(request):
    """(t0, t_f or None, q0 (n,), Δ (n,)) of a 2-waypoint rest-to-rest request."""
    request.require_waypoints(2, 2)
    require_rest(request)
    start, goal = request.waypoints
    t0 = 0.0 if start.time is None else float(start.time)
    duration = None if goal.time is None else float(goal.time) - t0
    return t0, duration, start.positions, goal.positions - start.positions


def _speed_and_acceleration_bounds(request, deltas):
    """
    Return the cruise speed bound and the blend acceleration bound of each joint.

    (n,) cruise speed bound for each joint's direction and (n,) blend acceleration bound;
    either is None when that limit is not set.
    """
    limits = request.limits
    speed = acceleration = None
    if limits.max_velocity is not None:
        speed = np.where(deltas >= 0, limits.max_velocity, -limits.lower_velocity())
    if limits.max_acceleration is not None:
        acceleration = np.minimum(limits.max_acceleration, -limits.lower_acceleration())
    return speed, acceleration


def _profile(t0, duration, q0, deltas, blend_times):
    """
    Build the profile whose accelerations follow from the blend times.

    a = |Δ| / (t_b (t_f - t_b)).
    """
    moving = np.abs(deltas) > 0
    safe_blend = np.where(moving, blend_times, 1.0)
    accel = np.where(moving, deltas / (safe_blend * (duration - safe_blend)), 0.0)
    return TrapezoidProfile(t0, duration, q0.copy(), deltas, np.where(moving, blend_times, 0.0),
                            accel)


def _hold(t0, q0, deltas):
    n = len(q0)
    return TrapezoidProfile(t0, ZERO_MOTION_DURATION, q0.copy(), deltas, np.zeros(n),
                            np.zeros(n))


def lspb_profile(request):
    """
    Return the :class:`TrapezoidProfile` of an ``lspb`` request (see the module docstring).

    Options (per joint, scalar broadcast; only with waypoint times): ``acceleration`` (blend
    acceleration magnitude) or ``velocity`` (cruise speed). With times and neither option,
    ``limits.max_acceleration`` is the blend acceleration. Without times: minimum time from
    ``limits.max_velocity`` and ``limits.max_acceleration``, synchronised.
    """
    options = LspbOptions.parse(request)
    t0, duration, q0, deltas = _two_points(request)
    names = request.joint_names
    acceleration, speed = options.acceleration, options.velocity
    if acceleration is not None and speed is not None:
        raise InvalidInputError(
            'options.acceleration and options.velocity are both given: an LSPB of a given '
            'duration is fixed by one of them'
        )
    if duration is None:
        if acceleration is not None or speed is not None:
            key = 'acceleration' if acceleration is not None else 'velocity'
            raise InvalidInputError(
                f"options.{key} needs waypoint times: without times method 'lspb' plans the "
                'minimum time from limits.max_velocity and limits.max_acceleration'
            )
        return _minimum_time_lspb(request, t0, q0, deltas)

    if speed is not None:
        distance = np.abs(deltas)
        moving = distance > 0
        low, high = distance / duration, 2 * distance / duration
        bad = moving & ((speed <= low) | (speed > high * (1 + BOUND_TOLERANCE)))
        if bad.any():
            j = int(np.argmax(bad))
            raise InfeasibleError(
                f"options.velocity of joint '{names[j]}' is {speed[j]:.6g}: moving "
                f'{deltas[j]:.6g} in {duration:.6g} s needs |Δ|/t_f = {low[j]:.6g} < |V| <= '
                f'2|Δ|/t_f = {high[j]:.6g}'
            )
        blend = np.minimum(blend_time_from_velocity(deltas, duration, speed), duration / 2)
        return _profile(t0, duration, q0, deltas, blend)

    source = 'options.acceleration'
    if acceleration is None:
        source = 'limits.max_acceleration'
        if request.limits.max_acceleration is None:
            raise InvalidInputError(
                "options.acceleration is missing: method 'lspb' with waypoint times needs "
                'options.acceleration, options.velocity or limits.max_acceleration'
            )
        _, acceleration = _speed_and_acceleration_bounds(request, deltas)
    need = minimum_acceleration(deltas, duration)
    bad = acceleration < need * (1 - BOUND_TOLERANCE)
    if bad.any():
        j = int(np.argmax(bad))
        raise InfeasibleError(
            f"{source} of joint '{names[j]}' is {acceleration[j]:.6g}: moving "
            f'{deltas[j]:.6g} in {duration:.6g} s needs at least 4|Δ|/t_f² = {need[j]:.6g} '
            '(LSPB, Mittal eq. 7.21)'
        )
    blend = blend_time_from_acceleration(deltas, duration, acceleration)
    return _with_accelerations(t0, duration, q0, deltas, blend, acceleration)


def _with_accelerations(t0, duration, q0, deltas, blend, acceleration):
    """Profile with the given magnitudes kept exactly (not re-derived from the blend times)."""
    moving = np.abs(deltas) > 0
    return TrapezoidProfile(t0, duration, q0.copy(), deltas, np.where(moving, blend, 0.0),
                            np.sign(deltas) * acceleration)


def _minimum_time_lspb(request, t0, q0, deltas):
    request.limits.require('max_velocity', 'max_acceleration', method=request.method)
    speed, acceleration = _speed_and_acceleration_bounds(request, deltas)
    durations, _ = minimum_time(deltas, speed, acceleration)
    duration = float(durations.max())
    if duration <= 0:
        return _hold(t0, q0, deltas)
    # Every joint keeps its acceleration bound and stretches to the common duration (eq. 7.21);
    # the slowest joint's blend comes out as its own minimum-time blend.
    blend = blend_time_from_acceleration(deltas, duration, acceleration)
    return _with_accelerations(t0, duration, q0, deltas, blend, acceleration)


def bangbang_profile(request):
    r"""
    Return the :class:`TrapezoidProfile` (triangles) of a ``bangbang`` request.

    Without times: minimum time :math:`t_f = 2\sqrt{|\Delta|/\alpha}` with
    :math:`\alpha` = ``options.acceleration`` or the acceleration limit, synchronised on the
    slowest joint, whose peak velocity :math:`\alpha t_s` must not exceed ``max_velocity``
    (bang-bang has no cruise: use ``lspb``). With times: every joint's acceleration is
    :math:`4|\Delta|/t_f^2` (``profile.accelerations`` reports it).
    """
    options = BangBangOptions.parse(request)
    t0, duration, q0, deltas = _two_points(request)
    names = request.joint_names
    if duration is not None:
        if 'acceleration' in options.given:
            raise InvalidInputError(
                'options.acceleration is not used with waypoint times: a bang-bang move of '
                'duration t_f has acceleration 4|Δ|/t_f²'
            )
        return _triangles(t0, duration, q0, deltas)
    alpha = options.acceleration
    if alpha is None:
        request.limits.require('max_acceleration', method=request.method)
        _, alpha = _speed_and_acceleration_bounds(request, deltas)
    switch = switching_time(deltas, alpha)
    duration = float(2 * switch.max())
    if duration <= 0:
        return _hold(t0, q0, deltas)
    profile = _triangles(t0, duration, q0, deltas)
    if request.limits.max_velocity is not None:
        speed, _ = _speed_and_acceleration_bounds(request, deltas)
        peak = np.abs(profile.cruise_velocities)
        bad = peak > speed * (1 + BOUND_TOLERANCE)
        if bad.any():
            j = int(np.argmax(peak / speed))
            raise InfeasibleError(
                f"bang-bang peak velocity of joint '{names[j]}' is {peak[j]:.6g} "
                f'(acceleration {abs(profile.accelerations[j]):.6g} for '
                f't_s = {duration / 2:.6g} s): above its velocity limit {speed[j]:.6g}; '
                "bang-bang has no cruise phase by definition, use method 'lspb'"
            )
    return profile


def _triangles(t0, duration, q0, deltas):
    accel = 4 * deltas / duration**2
    blend = np.where(deltas != 0, duration / 2, 0.0)
    return TrapezoidProfile(t0, duration, q0.copy(), deltas, blend, accel)


def trajectory_from_profile(profile, joint_names, method):
    """Degree-2 :class:`Trajectory`: breaks at every joint's blend start and end."""
    t0, tf = profile.start_time, profile.start_time + profile.duration
    switch_times = [np.array([t0, t0 + b, tf - b, tf]) for b in profile.blend_times]
    accelerations = [np.array([a, 0.0, -a]) for a in profile.accelerations]
    return trajectory_from_accelerations(
        joint_names, profile.start_positions, switch_times, accelerations,
        method=method, waypoint_times=np.array([t0, tf]))


def plan_lspb(request):
    """Plan an ``lspb`` request (2 waypoints, rest to rest): see :func:`lspb_profile`."""
    return trajectory_from_profile(lspb_profile(request), request.joint_names, request.method)


def plan_bangbang(request):
    """Plan a ``bangbang`` request (2 waypoints, rest to rest): see :func:`bangbang_profile`."""
    return trajectory_from_profile(bangbang_profile(request), request.joint_names,
                                   request.method)
