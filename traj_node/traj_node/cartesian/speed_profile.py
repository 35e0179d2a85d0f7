r"""
The ``velocity_profile`` time law: the fastest :math:`s(t)` under limits that vary along s.

The other time laws take one path speed and acceleration for a whole motion, set by its
tightest curve. Here, as in time-optimal path parameterisation (Bobrow, Dubowsky & Gibson
1985; Shin & McKay 1985; Pham's TOPP-RA), the state is :math:`x = \dot s^2` on a grid
:math:`s_0 .. s_N` in s, with the path acceleration constant on each interval,
:math:`\ddot s = \tfrac12 dx/ds`. For the linear part (the angular one is alike, with
:math:`\omega`, :math:`\alpha` and the angular rates :math:`r_1 = |\theta'|`,
:math:`r_2 = |\theta''|`):

.. math:: |\dot p| = |p'| \dot s \le v, \qquad
          |\ddot p| = |p'' \dot s^2 + p' \ddot s| \le k_1 x + t_1 |\ddot s| \le a

with :math:`t_1, k_1` the maxima of :math:`|p'|, |p''|` over the interval (sampled densely,
and across every blend window that overlaps it, however narrow).
So on a line (:math:`k_1 = 0`) the hand runs at :math:`v` and accelerates at :math:`a`, and
on an arc of radius :math:`\rho` (:math:`k_1 = 1/\rho`) the speed tends to
:math:`\min(v, \sqrt{a \rho})`, i.e. :math:`v^2 / \rho \le a` (accelerating along the
arc, :math:`x(s) = a \rho (1 - e^{-2 s / \rho})`: the tangential share shrinks as the
centripetal one grows). The bound is linear in the larger end of the interval, so the
forward pass (accelerating, from :math:`x_0 = 0`) and the backward pass (decelerating, from
:math:`x_N = 0`) are closed-form:

.. math:: x_{i+1} \le \frac{x_i + 2 \Delta s \, a / t_1}{1 + 2 \Delta s \, k_1 / t_1},
          \qquad x_i \le \frac{x_{i+1} + 2 \Delta s \, a / t_1}{1 + 2 \Delta s \, k_1 / t_1}

and every node also obeys the speed cap :math:`x \le \min(v / t_1, \omega / r_1)^2` and
:math:`k_1 x \le a`, :math:`r_2 x \le \alpha` of both neighbouring intervals. After both
passes each interval meets its bound (an accelerating one has its start untouched by the
backward pass), so the limits hold everywhere up to the density of the geometry samples.
:math:`s(t)` is then piecewise quadratic (C1; jerk limits do not apply), intervals with the
same :math:`\ddot s` merged: on interval i, :math:`\Delta t_i = 2 \Delta s /
(\sqrt{x_i} + \sqrt{x_{i+1}})`.
"""

import numpy as np

from ..core import Trajectory

PATH_JOINT = 's'
SUBSAMPLES = 8        # geometry samples per grid interval (both ends included)
MIN_INTERVALS = 32
MAX_INTERVALS = 20_000


def _interval_maxima(path, grid):
    """
    Per interval (N,): maxima of |p'|, |p''|, |theta'|, |theta''|.

    Over SUBSAMPLES points of each interval and over the points of every blend window
    (:meth:`.paths.Path.window_parameters`) that fall in it: a window narrower than an
    interval is still sampled across its width.
    """
    fractions = np.linspace(0.0, 1.0, SUBSAMPLES)
    points = (grid[:-1, None] + np.diff(grid)[:, None] * fractions).ravel()
    delta = np.full(len(points), 1e-7 * max(path.length, 1e-9))
    maxima = [v.reshape(len(grid) - 1, SUBSAMPLES).max(axis=1)
              for v in path.derivative_norms(points, delta)]
    inside, inside_delta = path.window_parameters()
    if len(inside):
        interval = np.clip(np.searchsorted(grid, inside, side='right') - 1, 0, len(grid) - 2)
        for found, values in zip(maxima, path.derivative_norms(inside, inside_delta)):
            np.maximum.at(found, interval, values)
    return maxima


def _ratio(numerator, denominator):
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(denominator > 1e-12, numerator / np.maximum(denominator, 1e-300), np.inf)


def velocity_profile(path, limits, grid_step):
    """
    :math:`s(t)` for ``path`` (a :class:`.paths.Path`) as a one-joint Trajectory ("s").

    :param limits: the Cartesian limits dict (``max_linear_velocity`` ... of :mod:`.goal`).
    :param grid_step: target grid spacing in s (m); clipped to [S / 20000, S / 32].
    """
    length = path.length
    count = int(np.clip(np.ceil(length / grid_step), MIN_INTERVALS, MAX_INTERVALS))
    grid = np.linspace(0.0, length, count + 1)
    step = length / count
    t1, k1, r1, r2 = _interval_maxima(path, grid)
    v, a = limits['max_linear_velocity'], limits['max_linear_acceleration']
    w, alpha = limits['max_angular_velocity'], limits['max_angular_acceleration']
    # Speed cap per interval: x = s-dot^2.
    cap = np.minimum.reduce([_ratio(v, t1) ** 2, _ratio(w, r1) ** 2, _ratio(a, k1),
                             _ratio(alpha, r2)])
    node_cap = np.minimum(np.concatenate([cap, [np.inf]]), np.concatenate([[np.inf], cap]))
    node_cap[[0, -1]] = 0.0
    # Per interval and constraint: x_next <= (x + gain) / (1 + decay), gain = 2 ds A / T.
    constraints = [(a, t1, k1), (alpha, r1, r2)]

    def reachable(x_from, i):
        best = np.inf
        for limit, rate, curvature in constraints:
            if rate[i] > 1e-12:
                best = min(best, (x_from + 2 * step * limit / rate[i])
                           / (1 + 2 * step * curvature[i] / rate[i]))
        return best

    x = node_cap.copy()
    for i in range(count):
        x[i + 1] = min(x[i + 1], reachable(x[i], i))
    for i in range(count - 1, -1, -1):
        x[i] = min(x[i], reachable(x[i + 1], i))
    speed = np.sqrt(np.maximum(x, 0.0))
    acceleration = np.diff(x) / (2 * step)
    durations = 2 * step / (speed[:-1] + speed[1:])
    breaks = np.concatenate([[0.0], np.cumsum(durations)])
    # Merge runs of equal acceleration (same parabola): fewer knots for the IK sampler.
    scale = max(float(np.max(np.abs(acceleration))), 1e-300)
    keep = np.concatenate([[True], np.abs(np.diff(acceleration)) > 1e-9 * scale])
    first = np.flatnonzero(keep)
    coefficients = np.stack([grid[first], speed[first], 0.5 * acceleration[first]],
                            axis=-1)[:, None, :]
    return Trajectory(np.concatenate([breaks[first], [breaks[-1]]]), coefficients,
                      [PATH_JOINT], method='velocity_profile')
