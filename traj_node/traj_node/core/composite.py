r"""
Composite 4-3-4 / 3-5-3 polynomials and one polynomial through all waypoints.

``poly434``, ``poly353`` (Niku §7, "higher-order polynomials"; Mittal & Nagrath §7.2.1):
four waypoints — start, lift-off, set-down, goal — joined by three segments of degrees
(4, 3, 4) or (3, 5, 3), each in its own local time :math:`\tau \in [0, h_s]`. The 14
coefficients per joint satisfy

- start: :math:`q_1(0) = q_0,\ \dot q_1(0) = v_0,\ \ddot q_1(0) = a_0`;
- lift-off: :math:`q_1(h_1) = q_2(0) = q_1`, and :math:`\dot q`, :math:`\ddot q` continuous;
- set-down: :math:`q_2(h_2) = q_3(0) = q_2`, and :math:`\dot q`, :math:`\ddot q` continuous;
- goal: :math:`q_3(h_3) = q_3,\ \dot q_3(h_3) = v_3,\ \ddot q_3(h_3) = a_3`;

one 14×14 linear system shared by all joints (the times are common), solved with a (14, n)
right-hand side. End velocities and accelerations come from the request (0 when not given);
the lift-off and set-down velocities are outcomes, so a waypoint giving them is rejected.

``polynomial``: one polynomial of degree N + 3 through N waypoints with the end velocities and
accelerations (N + 4 conditions), solved in the normalised time
:math:`s = (t - t_0) / (t_f - t_0)` for conditioning and converted to the local power basis:
with :math:`T = t_f - t_0`, :math:`q = \sum b_i s^i = \sum (b_i / T^i) \tau^i`.
"""

from math import factorial

import numpy as np

from .errors import InvalidInputError
from .methods.options import MethodOptions
from .trajectory import Trajectory

COMPOSITE_DEGREES = {'poly434': (4, 3, 4), 'poly353': (3, 5, 3)}
# Beyond this many points a single interpolating polynomial oscillates between them (Runge's
# phenomenon) and its monomial coefficients are ill-conditioned: measured on seeded random
# timings (times 0.5-1.5 s apart), the waypoints are met to ~1e-10 at 6-8 points, ~4e-7 at
# 10, ~6e-6 at 12 and ~4e-4 at 14 (relative to unit positions), the system's condition number
# growing tenfold per point (8e10 at 10 points). Ten points keeps every waypoint to 1e-6.
MAX_POLYNOMIAL_WAYPOINTS = 10
# Clustered times make the system worse than the even spacing above: reject those too.
MAX_CONDITION_NUMBER = 1e12


def derivative_row(degree, order, tau):
    r"""
    (degree + 1,) row: the ``order``-th derivative of :math:`\sum c_i \tau^i` at ``tau``.

    .. math:: \frac{d^r}{d\tau^r} \tau^i = \frac{i!}{(i - r)!} \tau^{i - r}
    """
    row = np.zeros(degree + 1)
    for i in range(order, degree + 1):
        row[i] = factorial(i) / factorial(i - order) * tau ** (i - order)
    return row


def composite_system(degrees, durations):
    """
    Return the 14×14 (in general square) matrix of the three-segment conditions.

    Columns: the ascending coefficients of segment 1, then 2, then 3. Row order matches
    :func:`composite_rhs`.
    """
    offsets = np.concatenate([[0], np.cumsum(np.add(degrees, 1))])
    size = offsets[-1]
    rows = []

    def condition(*terms):
        # terms: (segment, order, tau, sign); the row equates their sum to the right-hand side.
        row = np.zeros(size)
        for segment, order, tau, sign in terms:
            d = degrees[segment]
            row[offsets[segment]:offsets[segment + 1]] += sign * derivative_row(d, order, tau)
        rows.append(row)

    h1, h2, h3 = durations
    for order in range(3):                       # start state
        condition((0, order, 0.0, 1))
    condition((0, 0, h1, 1))                     # lift-off position reached by segment 1
    condition((1, 0, 0.0, 1))                    # segment 2 leaves from lift-off
    for order in (1, 2):                         # continuous velocity, acceleration
        condition((0, order, h1, 1), (1, order, 0.0, -1))
    condition((1, 0, h2, 1))                     # set-down reached by segment 2
    condition((2, 0, 0.0, 1))                    # segment 3 leaves from set-down
    for order in (1, 2):
        condition((1, order, h2, 1), (2, order, 0.0, -1))
    for order in range(3):                       # goal state
        condition((2, order, h3, 1))
    matrix = np.array(rows)
    if matrix.shape != (size, size):
        raise InvalidInputError(
            f'segment degrees {degrees} give {size} coefficients for {len(rows)} conditions'
        )
    return matrix


def composite_rhs(positions, start_velocity, start_acceleration, end_velocity,
                  end_acceleration):
    """(14, n) right-hand side in the row order of :func:`composite_system`."""
    zero = np.zeros_like(positions[0])
    return np.vstack([
        positions[0], start_velocity, start_acceleration,
        positions[1], positions[1], zero, zero,
        positions[2], positions[2], zero, zero,
        positions[3], end_velocity, end_acceleration,
    ])


def composite_coefficients(degrees, times, positions, start_velocity, start_acceleration,
                           end_velocity, end_acceleration):
    """(3, n, max degree + 1) local-time coefficients (zero-padded) of the three segments."""
    durations = np.diff(times)
    solution = np.linalg.solve(
        composite_system(degrees, durations),
        composite_rhs(positions, start_velocity, start_acceleration, end_velocity,
                      end_acceleration),
    )
    width = max(degrees) + 1
    offsets = np.concatenate([[0], np.cumsum(np.add(degrees, 1))])
    coefficients = np.zeros((3, positions.shape[1], width))
    for s in range(3):
        coefficients[s, :, :degrees[s] + 1] = solution[offsets[s]:offsets[s + 1]].T
    return coefficients


def _end_states(request):
    """(start velocity, start acceleration, end velocity, end acceleration), 0 when not given."""
    velocities, accelerations = request.velocities(0.0), request.accelerations(0.0)
    return velocities[0], accelerations[0], velocities[-1], accelerations[-1]


def _reject_via_derivatives(request):
    """Via velocities/accelerations are outcomes of these methods; giving one is an error."""
    for k, waypoint in enumerate(request.waypoints[1:-1], start=1):
        for field in ('velocities', 'accelerations'):
            if getattr(waypoint, field) is not None:
                raise InvalidInputError(
                    f"waypoints[{k}].{field} is given: method '{request.method}' passes via "
                    f'points with the {field} its continuity conditions decide (remove them)'
                )


def _plan_composite(request, degrees):
    MethodOptions.parse(request)
    request.require_waypoints(4, 4)
    times = request.require_times()
    _reject_via_derivatives(request)
    coefficients = composite_coefficients(degrees, times, request.positions,
                                          *_end_states(request))
    return Trajectory(times, coefficients, request.joint_names, method=request.method,
                      waypoint_times=times)


def plan_poly434(request):
    """4th-, 3rd-, 4th-degree segments through start, lift-off, set-down, goal (C2)."""
    return _plan_composite(request, COMPOSITE_DEGREES['poly434'])


def plan_poly353(request):
    """3rd-, 5th-, 3rd-degree segments through start, lift-off, set-down, goal (C2)."""
    return _plan_composite(request, COMPOSITE_DEGREES['poly353'])


def polynomial_system(normalised_times):
    """
    (N + 4, N + 4) conditions in s: positions at every s_k, then s' and s'' at s = 0 and 1.

    The derivative rows are in s; the right-hand side scales them by T and T² (chain rule:
    :math:`dq/dt = (1/T) dq/ds`).
    """
    degree = len(normalised_times) + 3
    rows = [derivative_row(degree, 0, s) for s in normalised_times]
    rows += [derivative_row(degree, 1, 0.0), derivative_row(degree, 2, 0.0),
             derivative_row(degree, 1, 1.0), derivative_row(degree, 2, 1.0)]
    return np.array(rows)


def plan_polynomial(request):
    """One polynomial of degree N + 3 through all N waypoints (times required)."""
    MethodOptions.parse(request)
    request.require_waypoints(2)
    count = len(request.waypoints)
    if count > MAX_POLYNOMIAL_WAYPOINTS:
        raise InvalidInputError(
            f"waypoints has {count} points: method 'polynomial' takes at most "
            f'{MAX_POLYNOMIAL_WAYPOINTS} (a single polynomial of degree {count + 3} oscillates '
            "between the points (Runge) and its system is ill-conditioned; use 'cubic' or "
            "'quintic' splines)"
        )
    times = request.require_times()
    _reject_via_derivatives(request)
    duration = times[-1] - times[0]
    matrix = polynomial_system((times - times[0]) / duration)
    condition_number = np.linalg.cond(matrix)
    if condition_number > MAX_CONDITION_NUMBER:
        raise InvalidInputError(
            f'waypoints[*].time gives a polynomial system with condition number '
            f'{condition_number:.3g} (> {MAX_CONDITION_NUMBER:.0e}): waypoints too close in '
            "time for one polynomial; use 'cubic' or 'quintic' splines"
        )
    v0, a0, v1, a1 = _end_states(request)
    rhs = np.vstack([request.positions, v0 * duration, a0 * duration**2, v1 * duration,
                     a1 * duration**2])
    normalised = np.linalg.solve(matrix, rhs)                     # (degree + 1, n) in s
    local = normalised / duration ** np.arange(len(normalised))[:, None]
    return Trajectory(times[[0, -1]], local.T[None], request.joint_names,
                      method=request.method, waypoint_times=times)
