r"""
Velocities (and accelerations) at the via points of a multi-segment spline.

A cubic through N waypoints needs a velocity at every waypoint; a quintic also an acceleration.
The ends come from the request (0 when a waypoint gives none); the vias from a strategy
(option ``via_velocity``):

``given``
    the request's waypoint velocities (every via must have them); for quintic also its
    accelerations (0 where a waypoint gives none).
``zero``
    stop at every via (Spong §5.5.3 "multiple cubics").
``heuristic``
    Craig §7.3 / Mittal & Nagrath eq. 7.14: with the slopes
    :math:`d_k = (q_{k+1} - q_k) / (t_{k+1} - t_k)` of the adjacent segments,

    .. math:: \dot q_k = \begin{cases} 0 & \operatorname{sign} d_{k-1} \ne
              \operatorname{sign} d_k \text{ or } d_{k-1} d_k = 0 \\
              \tfrac12 (d_{k-1} + d_k) & \text{otherwise} \end{cases}

    and zero via accelerations for quintic.
``continuous``
    the clamped C2 cubic spline (Mittal & Nagrath §7.2.2 possibility 3, Spong §5.5.4): with
    :math:`h_k = t_{k+1} - t_k`, :math:`\Delta_k = q_{k+1} - q_k`, continuity of acceleration
    at every via k gives the tridiagonal system

    .. math:: h_k \dot q_{k-1} + 2 (h_{k-1} + h_k) \dot q_k + h_{k-1} \dot q_{k+1}
              = 3 \left( \frac{h_k}{h_{k-1}} \Delta_{k-1} + \frac{h_{k-1}}{h_k} \Delta_k
              \right)

    with the end velocities fixed; quintic takes the spline's via accelerations too, so it is
    C2 as well.

Shapes: ``times`` (N,), ``positions`` (N, n); every result is (N, n). Vectorised over joints
and waypoints (the spline system is solved banded, O(N)).
"""

import numpy as np
from scipy.linalg import solve_banded

from .errors import InvalidInputError
from .methods.cubic import SplineOptions
from .polynomials import hermite_coefficients


def segment_slopes(times, positions):
    """(N - 1, n) mean velocity of every segment."""
    return np.diff(positions, axis=0) / np.diff(times)[:, None]


def heuristic_velocities(times, positions, start_velocity, end_velocity):
    """Craig §7.3 / Mittal eq. 7.14: mean of adjacent slopes, 0 where the sign changes."""
    slopes = segment_slopes(times, positions)
    before, after = slopes[:-1], slopes[1:]
    same_sign = np.sign(before) * np.sign(after) > 0  # false when either slope is zero
    vias = np.where(same_sign, 0.5 * (before + after), 0.0)
    return np.vstack([start_velocity, vias, end_velocity])


def spline_velocities(times, positions, start_velocity, end_velocity):
    """Knot velocities of the clamped C2 cubic spline (the tridiagonal system above)."""
    h = np.diff(times)
    delta = np.diff(positions, axis=0)
    velocities = np.vstack([start_velocity, np.zeros_like(positions[1:-1]), end_velocity])
    if len(times) <= 2:
        return velocities
    h_before, h_after = h[:-1], h[1:]
    rhs = 3.0 * ((h_after / h_before)[:, None] * delta[:-1]
                 + (h_before / h_after)[:, None] * delta[1:])
    # The known end velocities move to the right-hand side of the first and last equations.
    rhs[0] -= h_after[0] * velocities[0]
    rhs[-1] -= h_before[-1] * velocities[-1]
    banded = np.zeros((3, len(h) - 1))
    banded[0, 1:] = h_before[:-1]       # super-diagonal: coefficient of q'_{k+1} in row k
    banded[1] = 2.0 * (h_before + h_after)
    banded[2, :-1] = h_after[1:]        # sub-diagonal: coefficient of q'_{k-1} in row k
    velocities[1:-1] = solve_banded((1, 1), banded, rhs)
    return velocities


def knot_accelerations(times, positions, velocities):
    r"""
    (N, n) accelerations of the cubic Hermite segments at the knots.

    Taken from the segment that starts at each knot (the last knot from the segment ending
    there): for a C2 spline both sides agree, :math:`\ddot q_k = 2 c_{2,k}`.
    """
    h = np.diff(times)[:, None]
    c = hermite_coefficients(h, positions[:-1], velocities[:-1], positions[1:], velocities[1:])
    start = 2.0 * c[..., 2]
    end = 2.0 * c[-1, :, 2] + 6.0 * c[-1, :, 3] * h[-1]
    return np.vstack([start, end])


def strategy_option(request):
    """Return the checked ``via_velocity`` option (default ``heuristic``)."""
    return SplineOptions.parse(request).via_velocity


def _end_values(request, field):
    """(start, end) (n,) arrays of a waypoint field, 0 where the waypoint gives none."""
    first, last = request.waypoints[0], request.waypoints[-1]
    zero = np.zeros(request.n_joints)
    start, end = getattr(first, field), getattr(last, field)
    return (zero if start is None else start), (zero if end is None else end)


def _end_rows(request, field):
    """(2, n): the first and last waypoints' field, 0 where a waypoint gives none."""
    first, last = getattr(request.waypoints[0], field), getattr(request.waypoints[-1], field)
    if first is None and last is None:
        return np.zeros((2, request.n_joints))
    return np.array(_end_values(request, field))


def _reject_via_field(request, field, strategy):
    """
    Raise InvalidInputError for a via value the strategy would overwrite.

    Such a value is an error, not silently dropped.
    """
    for k, waypoint in enumerate(request.waypoints[1:-1], start=1):
        if getattr(waypoint, field) is not None:
            raise InvalidInputError(
                f"waypoints[{k}].{field} is given but options.via_velocity is '{strategy}', "
                f'which computes it: set via_velocity: given to use the waypoint {field}'
            )


def given_velocities(request):
    """(N, n) request velocities; every via must give them, the ends default to 0."""
    for k, waypoint in enumerate(request.waypoints[1:-1], start=1):
        if waypoint.velocities is None:
            raise InvalidInputError(
                f"waypoints[{k}].velocities is missing: options.via_velocity 'given' "
                'needs a velocity at every via point'
            )
    start, end = _end_values(request, 'velocities')
    return np.vstack([start] + [w.velocities for w in request.waypoints[1:-1]] + [end])


def via_states(request, times, *, with_accelerations):
    """
    ``(velocities, accelerations)`` (N, n) at every waypoint for ``request`` timed ``times``.

    ``accelerations`` is None unless ``with_accelerations`` (quintic). Raises
    InvalidInputError for an unknown strategy, a missing ``given`` velocity, or a via value
    the chosen strategy would overwrite.
    """
    strategy = strategy_option(request)
    if len(request.waypoints) == 2:
        # No via: every strategy gives the end states (and has no via value to reject).
        return _end_rows(request, 'velocities'), (
            _end_rows(request, 'accelerations') if with_accelerations else None)
    start_velocity, end_velocity = _end_values(request, 'velocities')
    positions = request.positions
    if strategy == 'given':
        velocities = given_velocities(request)
    else:
        _reject_via_field(request, 'velocities', strategy)
        if strategy == 'zero':
            velocities = np.vstack([start_velocity, np.zeros_like(positions[1:-1]),
                                    end_velocity])
        elif strategy == 'heuristic':
            velocities = heuristic_velocities(times, positions, start_velocity, end_velocity)
        else:
            velocities = spline_velocities(times, positions, start_velocity, end_velocity)
    if not with_accelerations:
        return velocities, None
    start_acceleration, end_acceleration = _end_values(request, 'accelerations')
    if strategy == 'given':
        accelerations = request.accelerations(0.0)
    else:
        _reject_via_field(request, 'accelerations', strategy)
        if strategy == 'continuous':
            accelerations = knot_accelerations(times, positions, velocities)
        else:
            accelerations = np.zeros_like(positions)
    accelerations[0], accelerations[-1] = start_acceleration, end_acceleration
    return velocities, accelerations
