r"""
Point-to-point polynomial segments (Spong §5.5, Niku §7, Craig §7.3).

All solvers are vectorised over leading axes: positions/velocities/accelerations of shape
``(..., n)`` with durations ``h`` broadcastable to them give coefficients ``(..., n, d + 1)``
in ascending powers of the local time :math:`\tau \in [0, h]`.
"""

import numpy as np

# Hermite segments as one linear map per segment. With the scaled boundary values
# y = (p0, v0 h, a0 h^2, Delta, v1 h, a1 h^2) (quintic; cubic: (p0, v0 h, Delta, v1 h)), the
# coefficients are c_i = sum_m H[i, m] y_m / h^i, the rows of H being the formulas of
# :func:`hermite_coefficients_reference` (Craig eq. 7.19, Spong eq. 5.9).
# (velocity, acceleration, jerk) peak of a rest-to-rest cubic or quintic segment moving D in
# T, times D / T^order (Spong §5.5, Niku §7).
PEAK_FACTORS = {
    'cubic': (1.5, 6.0, 12.0),
    'quintic': (15.0 / 8.0, 10.0 / np.sqrt(3.0), 60.0),
}

QUINTIC_MAP = np.array([
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
    [0.0, -6.0, -1.5, 10.0, -4.0, 0.5],
    [0.0, 8.0, 1.5, -15.0, 7.0, -1.0],
    [0.0, -3.0, -0.5, 6.0, -3.0, 0.5],
])
CUBIC_MAP = np.array([
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, -2.0, 3.0, -1.0],
    [0.0, 1.0, -2.0, 1.0],
])
# Power of h in G[i, m] = H[i, m] h^(s_m - i), s the power of h in y_m.
QUINTIC_POWERS = np.array([0, 1, 2, 0, 1, 2])[None, :] - np.arange(6)[:, None]
CUBIC_POWERS = np.array([0, 1, 0, 1])[None, :] - np.arange(4)[:, None]


def hermite_coefficients(h, p0, v0, p1, v1, a0=None, a1=None):
    r"""
    Cubic (without accelerations) or quintic (with) Hermite segment coefficients.

    The formulas of :func:`hermite_coefficients_reference`, evaluated for the usual shapes
    (``h`` (K, 1), states (K, n)) as one batched product: per segment the (d + 1, d + 1)
    matrix :math:`G_k = H \circ h_k^{E}` maps the unscaled boundary values
    :math:`(p_0, v_0, a_0, \Delta, v_1, a_1)` of every joint to its coefficients. Other
    shapes (scalars, any broadcasting) take the reference formulas. Same result to rounding.
    """
    h = np.asarray(h, dtype=float)
    p0, v0, p1, v1 = (np.asarray(x, dtype=float) for x in (p0, v0, p1, v1))
    if a0 is None and a1 is None:
        states, matrix, powers = (p0, v0, p1 - p0, v1), CUBIC_MAP, CUBIC_POWERS
    else:
        a0 = np.zeros_like(p0) if a0 is None else np.asarray(a0, dtype=float)
        a1 = np.zeros_like(p0) if a1 is None else np.asarray(a1, dtype=float)
        states, matrix, powers = (p0, v0, a0, p1 - p0, v1, a1), QUINTIC_MAP, QUINTIC_POWERS
    shape = p0.shape
    if len(shape) != 2 or h.shape != (shape[0], 1) or len(
            {x.shape for x in states} | {p1.shape}) != 1:
        return hermite_coefficients_reference(h, p0, v0, p1, v1, a0, a1)
    return hermite_batched(h, states, matrix, powers)


def hermite_batched(h, states, matrix, powers):
    r"""
    Return the batched product of :func:`hermite_coefficients` for checked shapes.

    ``h`` (K, 1); ``states`` the (K, n) boundary values in the order of ``matrix``'s
    columns, :math:`(p_0, v_0, [a_0,] \Delta, v_1[, a_1])`; returns (K, n, d + 1).
    """
    values = np.asarray(states)                   # (d + 1, K, n)
    maps = matrix * h[:, :, None] ** powers       # (K, d + 1, d + 1)
    coefficients = np.matmul(maps, values.transpose(1, 0, 2))  # (K, d + 1, n)
    return np.ascontiguousarray(coefficients.transpose(0, 2, 1))


def hermite_coefficients_reference(h, p0, v0, p1, v1, a0=None, a1=None):
    r"""
    Cubic (without accelerations) or quintic (with) Hermite segment coefficients.

    Cubic, from :math:`q(0)=p_0, \dot q(0)=v_0, q(h)=p_1, \dot q(h)=v_1` (Spong eq. 5.9):

    .. math:: c_2 = \frac{3\Delta - (2 v_0 + v_1) h}{h^2}, \quad
              c_3 = \frac{-2\Delta + (v_0 + v_1) h}{h^3}, \quad \Delta = p_1 - p_0

    Quintic, adding :math:`\ddot q(0)=a_0, \ddot q(h)=a_1` (Craig eq. 7.19):

    .. math:: c_3 = \frac{20\Delta - (8 v_1 + 12 v_0) h - (3 a_0 - a_1) h^2}{2 h^3}, \;
              c_4 = \frac{-30\Delta + (14 v_1 + 16 v_0) h + (3 a_0 - 2 a_1) h^2}{2 h^4}, \;
              c_5 = \frac{12\Delta - 6 (v_1 + v_0) h + (a_1 - a_0) h^2}{2 h^5}
    """
    p0, v0, p1, v1 = (np.asarray(x, dtype=float) for x in (p0, v0, p1, v1))
    h = np.asarray(h, dtype=float)
    delta = p1 - p0
    if a0 is None and a1 is None:
        c2 = (3 * delta - (2 * v0 + v1) * h) / h**2
        c3 = (-2 * delta + (v0 + v1) * h) / h**3
        return np.stack(np.broadcast_arrays(p0, v0, c2, c3), axis=-1)
    a0 = np.zeros_like(p0) if a0 is None else np.asarray(a0, dtype=float)
    a1 = np.zeros_like(p0) if a1 is None else np.asarray(a1, dtype=float)
    c3 = (20 * delta - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h**2) / (2 * h**3)
    c4 = (-30 * delta + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h**2) / (2 * h**4)
    c5 = (12 * delta - 6 * (v1 + v0) * h + (a1 - a0) * h**2) / (2 * h**5)
    return np.stack(np.broadcast_arrays(p0, v0, a0 / 2, c3, c4, c5), axis=-1)
