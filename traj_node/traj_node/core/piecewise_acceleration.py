r"""
A :class:`Trajectory` from piecewise-constant accelerations (the LSPB family's common form).

Each joint ``j`` is described by its own switch times :math:`s_{j,0} < \dots < s_{j,m_j}`
(the same first and last time for every joint), one constant acceleration :math:`a_{j,k}` per
interval, and its start position; it starts at rest. Integrating twice gives the exact state at
every switch,

.. math:: v_{j,k+1} = v_{j,k} + a_{j,k} h_{j,k}, \qquad
          q_{j,k+1} = q_{j,k} + v_{j,k} h_{j,k} + \tfrac12 a_{j,k} h_{j,k}^2,

and the trajectory's breaks are the union of every joint's switch times, so that each piece is
one parabola (degree 2) for every joint and velocity is continuous by construction.
"""

import numpy as np

from .trajectory import Trajectory

# Switch times of different joints closer than this (relative to the duration) are one break:
# a sliver piece of 1e-12 T would only carry rounding noise.
MERGE_TOLERANCE = 1e-12


def trajectory_from_accelerations(joint_names, start_positions, switch_times, accelerations,
                                  *, method, waypoint_times, switch_states=None):
    """
    Degree-2 trajectory, from rest, of per-joint constant-acceleration pieces.

    :param start_positions: (n,) positions at the common start time.
    :param switch_times: n arrays, joint ``j``'s (m_j + 1,) non-decreasing absolute times;
        zero-width intervals are allowed (a triangle's empty cruise) and skipped.
    :param accelerations: n arrays, joint ``j``'s (m_j,) signed accelerations.
    :param switch_states: None, or n pairs ``(positions, velocities)`` (m_j + 1,) of joint
        ``j`` at its switch times, known in closed form (each piece then starts from its own
        switch's state instead of the sum of the pieces before it, whose rounding grows
        with the number of pieces and the clock's magnitude). None: integrated from rest.
    :returns: a :class:`Trajectory` with coefficients (K, n, 3).
    """
    start = float(switch_times[0][0])
    end = float(switch_times[0][-1])
    tolerance = MERGE_TOLERANCE * max(end - start, 1.0)
    union = np.unique(np.concatenate([np.asarray(s, dtype=float) for s in switch_times]))
    union = union[(union > start + tolerance) & (union < end - tolerance)]
    if union.size:
        keep = np.concatenate([[True], np.diff(union) > tolerance])
        union = union[keep]
    breaks = np.concatenate([[start], union, [end]])

    piece_starts = breaks[:-1]
    piece_middles = 0.5 * (breaks[:-1] + breaks[1:])
    coefficients = np.zeros((len(breaks) - 1, len(joint_names), 3))
    for j, (times, accel) in enumerate(zip(switch_times, accelerations)):
        times = np.asarray(times, dtype=float)
        accel = np.asarray(accel, dtype=float)
        if switch_states is not None:
            position_at_switch, velocity_at_switch = switch_states[j]
        else:
            widths = np.diff(times)
            velocity_at_switch = np.concatenate([[0.0], np.cumsum(accel * widths)])
            position_at_switch = start_positions[j] + np.concatenate(
                [[0.0], np.cumsum(velocity_at_switch[:-1] * widths + 0.5 * accel * widths**2)])
        # The interval containing each piece's middle: never a zero-width one.
        k = np.clip(np.searchsorted(times, piece_middles, side='right') - 1, 0, len(accel) - 1)
        tau = piece_starts - times[k]
        coefficients[:, j, 0] = (position_at_switch[k] + velocity_at_switch[k] * tau
                                 + 0.5 * accel[k] * tau**2)
        coefficients[:, j, 1] = velocity_at_switch[k] + accel[k] * tau
        coefficients[:, j, 2] = 0.5 * accel[k]
    return Trajectory(breaks, coefficients, joint_names, method=method,
                      waypoint_times=waypoint_times)
