"""
Exact limit checks on piecewise polynomials, and uniform time scaling to meet limits.

The check is analytic, not sampled: on each segment the extrema of a derivative polynomial lie
at the segment ends or at the real roots of the next derivative inside the segment.

A trajectory may carry ``limits_hold_from``: per joint ``j`` an absolute time :math:`h_j` (s;
a break) from which that joint's limits are checked. Ruckig plans from *any* current state;
a joint that starts beyond its limits is first braked back into them (Berscheid & Kröger,
RSS 2021, §III-A) and :func:`traj_node.core.ruckig_convert.to_trajectory` sets :math:`h_j`
to the end of *that joint's* brake (its start when it needs none), so the other joints stay
checked while one brakes. Joint ``j`` is checked on the segments :math:`[t_k, t_{k+1}]` with
:math:`t_{k+1} > h_j`: a (K, n) segment mask (:func:`checked_segments`) that
:func:`extrema` applies to all joints at once, used by :func:`violations`,
:func:`check_limits` and :func:`required_time_scale`. Without holds every segment is checked.
"""

from dataclasses import dataclass

import numpy as np

from .errors import InvalidInputError, LimitViolationError
from .request import POSITION_TOLERANCE
from .trajectory import derivative_coefficients, polyval_ascending, Trajectory

QUANTITIES = ('velocity', 'acceleration', 'jerk')
ORDER = {'velocity': 1, 'acceleration': 2, 'jerk': 3}
# Relative slack so that a profile planned exactly at a limit is not flagged by rounding.
RELATIVE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Extremum:
    """The largest excursion of one quantity of one joint."""

    quantity: str
    joint: str
    time: float
    value: float


# A coefficient whose term over its piece, |c_k| h^k, is below this times the largest term
# is rounding: it does not raise the piece's degree.
NEGLIGIBLE_TERM = 1e-14
# A cubic whose top term over its piece is below this times its largest term is solved by
# its companion matrix: the closed form's monic division by c3 loses the smaller roots.
CUBIC_CLOSED_FORM_MIN = 1e-4


def _term_magnitudes(coefficients, widths):
    """Return (M, m + 1) log |c_k| h^k of each row's terms over its piece (-inf for 0)."""
    powers = np.arange(coefficients.shape[-1])
    with np.errstate(divide='ignore', over='ignore', invalid='ignore'):
        return np.log(np.abs(coefficients)) + powers * np.log(widths)[:, None]


def _effective_degrees(coefficients, widths):
    """
    Per row, the index of the highest coefficient that is not negligible (0 for constants).

    Judged on the terms over the piece, |c_k| h^k (a polynomial over a minute has its top
    coefficients far below the others, and they still count): a term counts when it is above
    NEGLIGIBLE_TERM times the largest. In logarithms, so that no power of h overflows.
    """
    logs = _term_magnitudes(coefficients, widths)
    significant = logs > logs.max(axis=-1, keepdims=True) + np.log(NEGLIGIBLE_TERM)
    powers = np.arange(coefficients.shape[-1])
    return np.max(np.where(significant, powers, 0), axis=-1)


def _interior_critical_points(derivative, widths):
    """
    Real roots of each row's ``derivative`` polynomial strictly inside (0, width).

    ``derivative``: (M, m + 1) ascending; ``widths``: (M,). Rows are grouped by their true
    degree and each group solved at once: in closed form for degrees 1 and 2 (the velocity of
    cubic pieces, as ruckig and cubic plans make) and 3 (:func:`cubic_roots`), through the
    eigenvalues of the companion matrices above (:func:`companion_roots`). Returns
    (rows, taus): flat arrays of the row index and local time of every root found.
    """
    degrees = _effective_degrees(derivative, widths)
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
            with np.errstate(divide='ignore', invalid='ignore'):
                roots = np.stack([q / a, np.where(q != 0, c0 / q, 0.0)], axis=1)
            real = np.repeat((discriminant >= 0)[:, None], 2, axis=1) & np.isfinite(roots)
        elif degree == 3:    # closed form (the velocity of quintic pieces, as topp makes)
            logs = _term_magnitudes(c[:, :4], widths[rows])
            steep = logs[:, 3] < logs.max(axis=1) + np.log(CUBIC_CLOSED_FORM_MIN)
            roots = np.full((len(c), 3), np.nan)
            if (~steep).any():
                roots[~steep] = cubic_roots(c[~steep])
            real = np.isfinite(roots)
            if steep.any():  # a nearly quadratic cubic: its large root spoils the closed form
                roots[steep], real[steep] = companion_roots(c[steep], 3)
        else:
            roots, real = companion_roots(c, degree)
        h = widths[rows, None]
        inside = real & (roots > 0) & (roots < h)
        r, k = np.nonzero(inside)
        rows_out.append(rows[r])
        taus_out.append(roots[r, k])
    if not rows_out:
        return np.zeros(0, dtype=int), np.zeros(0)
    return np.concatenate(rows_out), np.concatenate(taus_out)


def companion_roots(c, degree):
    """
    ``(roots, real)`` (M, degree): the eigenvalues of the rows' companion matrices.

    ``c``: (M, >= degree + 1) ascending with c[:, degree] != 0. ``roots`` the real parts,
    ``real`` where the imaginary part is negligible (relative 1e-9).
    """
    monic = c[:, :degree] / c[:, degree, None]
    companion = np.zeros((len(c), degree, degree))
    companion[:, 0, :] = -monic[:, ::-1]
    companion[:, np.arange(1, degree), np.arange(degree - 1)] = 1.0
    eigenvalues = np.linalg.eigvals(companion)
    real = np.abs(eigenvalues.imag) <= 1e-9 * np.maximum(1.0, np.abs(eigenvalues.real))
    return eigenvalues.real, real


def cubic_roots(c):
    r"""
    (M, 3) real roots of :math:`c_0 + c_1 x + c_2 x^2 + c_3 x^3` (c3 != 0), NaN for none.

    With :math:`x = t - a/3` for the monic :math:`x^3 + a x^2 + b x + d`, the depressed
    :math:`t^3 + p t + q`, :math:`p = b - a^2/3`, :math:`q = d - ab/3 + 2a^3/27` and
    :math:`\Delta = (q/2)^2 + (p/3)^3`: for :math:`\Delta > 0` one real root
    (Cardano, in the cancellation-free form :math:`u = \sqrt[3]{-q/2 - \operatorname{sgn}(q)
    \sqrt\Delta}`, :math:`t = u - p / (3u)`) and, as a further candidate, the real part
    :math:`-t/2` of the complex pair (so a double root that rounding turned complex is still
    tried); otherwise three (Viète):

    .. math:: t_k = 2\sqrt{-p/3}\cos\left(\tfrac13 \arccos\frac{-q/2}{(-p/3)^{3/2}}
              - \tfrac{2\pi k}{3}\right)

    Each root is then polished by two Newton steps on the original polynomial (a step is kept
    only when it does not increase the residual). Extra candidates are harmless to
    :func:`extrema`: every candidate is evaluated exactly, so the largest value found never
    exceeds the true maximum; a missed root is what would matter.
    """
    a, b, d = (c[:, i] / c[:, 3] for i in (2, 1, 0))
    shift = a / 3
    p = b - a * shift
    q = d - shift * b + 2 * shift**3
    discriminant = (q / 2) ** 2 + (p / 3) ** 3
    roots = np.full((len(c), 3), np.nan)
    with np.errstate(divide='ignore', invalid='ignore'):
        one = discriminant > 0
        u = np.cbrt(-q / 2 - np.copysign(np.sqrt(np.maximum(discriminant, 0.0)), q))
        single = np.where(u != 0, u - p / (3 * u), 0.0)
        roots[one, 0] = single[one]
        roots[one, 1] = -single[one] / 2
        three = ~one
        third = -p[three] / 3
        cosine = np.clip(-q[three] / 2 / np.sqrt(third**3), -1.0, 1.0)
        angle = np.arccos(np.where(third > 0, cosine, 0.0)) / 3
        radius = 2 * np.sqrt(np.maximum(third, 0.0))
        for k in range(3):
            roots[three, k] = radius * np.cos(angle - 2 * np.pi * k / 3)
        roots -= shift[:, None]
        a, b, d = a[:, None], b[:, None], d[:, None]
        for _ in range(2):
            value = ((roots + a) * roots + b) * roots + d
            slope = (3 * roots + 2 * a) * roots + b
            polished = roots - value / slope
            better = np.abs(((polished + a) * polished + b) * polished + d) <= np.abs(value)
            roots = np.where(np.isfinite(polished) & better, polished, roots)
    return roots


def extrema(trajectory, quantity, mask=None):
    """
    Per joint ``(min, t_min, max, t_max)`` of a quantity over the (masked) trajectory.

    Returns four (n,) arrays. ``quantity`` is "position", "velocity", "acceleration" or "jerk".
    ``mask``: optional (K, n) bool (or 2-D and broadcastable to it, e.g. (K, 1): every joint),
    True where segment k of joint j counts (None: all); a joint with no segment left gets
    NaN in all four. Candidates are every counted segment's two ends and the interior real
    roots of the next derivative, evaluated exactly; the whole trajectory is handled in a
    few batched numpy calls.
    """
    order = 0 if quantity == 'position' else ORDER[quantity]
    coefficients = _derivative(trajectory, order)
    segments, n, width = coefficients.shape
    if mask is None:
        selected = np.arange(segments * n)
    else:
        mask = np.asarray(mask, dtype=bool)
        try:
            if mask.ndim != 2:  # a (K,) mask would be read per joint when K == n
                raise ValueError
            mask = np.broadcast_to(mask, (segments, n))
        except ValueError:
            raise InvalidInputError(
                f'mask has shape {mask.shape}: expected ({segments}, {n}) (segments, joints) '
                'or a shape that broadcasts to it') from None
        selected = np.flatnonzero(mask)       # row k * n + j of the flattened (K * n) pieces
    found = _candidates(trajectory, order, coefficients, selected)
    if found is None:
        missing = np.full(n, np.nan)
        return missing, missing.copy(), missing.copy(), missing.copy()
    return _per_joint_extremes(trajectory, n, *found)


def _candidates(trajectory, order, coefficients, selected):
    """
    ``(values, joints, source, taus)`` of every candidate extremum, or None if none.

    The values of the ``order``-th derivative (its coefficients (K, n, d + 1)) at the two
    ends of every selected piece (flat index k n + j) and at the interior real roots of the
    next derivative; ``joints`` and ``source`` (the flat piece) and local times ``taus`` of
    each.
    """
    if len(selected) == 0:
        return None
    segments, n, width = coefficients.shape
    flat = coefficients.reshape(segments * n, width)[selected]
    flat_widths = np.repeat(np.diff(trajectory.breaks), n)[selected]
    # The critical points of every piece are kept on the trajectory (a time-scaled copy
    # inherits them scaled: see Trajectory.time_scaled); only for all pieces (no mask).
    cache = getattr(trajectory, '_cache', None) if len(selected) == segments * n else None
    found = None if cache is None else cache.get(('critical', order))
    if found is None:
        next_derivative = _derivative(trajectory, order + 1).reshape(segments * n, width)
        rows, taus = _interior_critical_points(next_derivative[selected], flat_widths)
        if cache is not None:
            cache[('critical', order)] = (rows, taus)
    else:
        rows, taus = found
        inside = (taus > 0) & (taus < flat_widths[rows])  # scaled: still inside its piece
        if not inside.all():
            rows, taus = rows[inside], taus[inside]
    pieces = np.arange(len(selected))
    all_rows = np.concatenate([pieces, pieces, rows])
    all_taus = np.concatenate([np.zeros(len(selected)), flat_widths, taus])
    values = polyval_ascending(flat[all_rows][:, None, :], all_taus)[:, 0]
    source = selected[all_rows]
    return values, source % n, source, all_taus


def _per_joint_extremes(trajectory, n, values, joints, source, all_taus):
    """Per joint ``(min, t_min, max, t_max)`` of the candidates (NaN for a joint without)."""
    times = trajectory.breaks[source // n] + all_taus
    # Stable sorts by (joint, value) and (joint, -value): each joint's group starts at its
    # minimum (resp. maximum), its earliest occurrence on ties. A joint without candidates
    # has an empty group (its start index is clipped, then its result set to NaN).
    starts = np.minimum(np.searchsorted(np.sort(joints), np.arange(n)), len(values) - 1)
    low_index = np.lexsort((values, joints))[starts]
    high_index = np.lexsort((-values, joints))[starts]
    empty = np.bincount(joints, minlength=n) == 0
    results = [values[low_index], times[low_index], values[high_index], times[high_index]]
    for result in results:
        result[empty] = np.nan
    return tuple(results)


def _derivative(trajectory, order):
    """Coefficients of the ``order``-th derivative; the trajectory caches orders 0..3."""
    cached = getattr(trajectory, '_derivatives', None)
    if cached is not None and order < len(cached):
        return cached[order]
    return derivative_coefficients(trajectory.coefficients, order)


def _bounds(limits, quantity):
    """(lower, upper) (n,) arrays or (None, None)."""
    if quantity == 'velocity':
        return limits.lower_velocity(), limits.max_velocity
    if quantity == 'acceleration':
        return limits.lower_acceleration(), limits.max_acceleration
    return (None if limits.max_jerk is None else -limits.max_jerk), limits.max_jerk


# Two breaks closer than this (relative to the time scale) are the same instant.
BREAK_TOLERANCE = 1e-12


def checked_segments(trajectory):
    """
    (K, n) bool: True where segment k of joint j ends after that joint's hold time.

    None when the trajectory has no ``limits_hold_from`` (every segment is checked). A hold
    time inside a segment keeps that segment checked; breaks within :data:`BREAK_TOLERANCE`
    (relative) of a hold time count as equal to it.
    """
    hold_from = trajectory.limits_hold_from
    if hold_from is None:
        return None
    slack = BREAK_TOLERANCE * np.maximum(1.0, np.abs(hold_from))
    return trajectory.breaks[1:, None] > (hold_from + slack)[None, :]


def _all_held_before_first_break(trajectory):
    """
    Whether every joint's hold time (and its slack) lies before the first inner break.

    Then :func:`checked_segments` counts every segment. The slack of a hold time ``t`` is
    ``BREAK_TOLERANCE * max(1, |t|)``; ``t`` plus it never decreases as ``t`` grows (the
    slack changes by at most the tolerance times the change of ``t``, and rounding keeps
    the order), so the latest hold has the latest end: it alone is tested.
    """
    hold_from = trajectory.limits_hold_from
    if hold_from is None:
        return False
    latest = float(hold_from.max())
    return latest + BREAK_TOLERANCE * max(1.0, abs(latest)) < float(trajectory.breaks[1])


def checked_part(trajectory):
    """
    Return the part of ``trajectory`` any joint's limits apply to: from the earliest hold on.

    Returns the trajectory itself when it has no ``limits_hold_from`` (or the earliest is at
    the start), None when every segment of every joint ends by its hold time, otherwise a
    :class:`Trajectory` of the segments from the first one that some joint checks, carrying
    the same per-joint ``limits_hold_from`` (so joints that brake longer stay unchecked there).
    """
    mask = checked_segments(trajectory)
    if mask is None:
        return trajectory
    checked = np.flatnonzero(mask.any(axis=1))
    if len(checked) == 0:
        return None
    first = int(checked[0])
    if first == 0:
        return trajectory
    return Trajectory(trajectory.breaks[first:], trajectory.coefficients[first:],
                      trajectory.joint_names, method=trajectory.method,
                      limits_hold_from=trajectory.limits_hold_from)


# The screen passes a plan only this far (relative) inside the tolerance, so that its own
# rounding (a few ulps) can never pass what the full check would flag.
SCREEN_MARGIN = 1e-12


def within_limits_cubic(trajectory, limits, mask=None):
    r"""
    Whether a plan of degree <= 3 certainly meets ``limits``: True, or None (undecided).

    The exact extrema of a cubic piece :math:`q = c_0 + c_1\tau + c_2\tau^2 +
    c_3\tau^3` in closed form, every piece and joint at once: the acceleration
    :math:`a(\tau) = 2 c_2 + 6 c_3 \tau` at both ends, the jerk :math:`6 c_3`, the
    velocity at both ends, :math:`v(h) = c_1 + \tfrac{h}{2} (a(0) + a(h))`, and at its
    vertex :math:`\tau^* = -c_2 / (3 c_3)` when inside the piece (where the acceleration
    changes sign, :math:`a(0) a(h) < 0`; where either is 0 the vertex is an end),

    .. math:: v(\tau^*) = c_1 - \frac{c_2^2}{3 c_3} = v(0) - \frac{a(0)^2 / 2}{6 c_3}.

    These include every candidate of :func:`extrema` (which may drop a vertex whose leading
    coefficient is negligible), so a plan this passes has no violation; one it does not
    pass goes to :func:`violations` for the verdict and the message. ``mask`` as in
    :func:`extrema`. Elementwise on (K, n) rows, each contiguous: some twenty array
    operations in all, whatever the number of pieces.
    """
    c = trajectory.coefficients
    segments, n, width = c.shape
    if width > 4:
        return None
    if width < 4:
        c = np.concatenate([c, np.zeros((segments, n, 4 - width))], axis=-1)
    breaks = trajectory.breaks
    h = (breaks[1:] - breaks[:-1])[:, None]
    # Rows: velocity at 0 and at h, acceleration at 0 and at h, jerk, velocity vertex.
    values = np.empty((6, segments, n))
    values[0] = c[:, :, 1]
    np.multiply(c[:, :, 2], _TWO, out=values[2])
    np.multiply(c[:, :, 3], _SIX, out=values[4])
    return within_limits_screen(values, h, limits, mask)


def within_limits_screen(values, h, limits, mask=None):
    """
    Return :func:`within_limits_cubic` of cubic pieces given by their rows: True, or None.

    ``values`` is (6, K, n): per piece and joint the velocity at 0 and at h, the
    acceleration at 0 and at h, the jerk and the velocity vertex, of which the caller fills
    in the velocity and acceleration at 0 and the jerk (the other rows are computed here);
    ``h`` the (K, 1) piece durations. For a planner that has these values at hand as it
    builds a plan (the coefficients 1, 2 and 6 times over). Overwrites ``values``.

    Every operation runs on whole (K, n) rows or on constants, not on rows broadcast
    against smaller arrays (which costs a small plan about three times as much): the
    reciprocal bounds come laid out for K pieces.
    """
    # (Indexing six times costs less than unpacking the array.)
    v0, vh, a0, ah = values[0], values[1], values[2], values[3]
    jerk, vertex = values[4], values[5]
    np.multiply(jerk, h, out=ah)
    ah += a0
    np.add(a0, ah, out=vh)
    vh *= h * _HALF
    vh += v0
    # The vertex row: where the acceleration changes sign inside the piece (a change that
    # needs a jerk, the divisor) the velocity there, elsewhere the velocity at 0. A zero
    # (or underflowing) product puts the vertex at an end of the piece, a row already.
    inside = np.multiply(a0, ah, out=vertex) < _ZERO
    vertex.fill(0.0)
    square = a0 * a0
    square *= _HALF
    np.divide(square, jerk, out=vertex, where=inside)
    np.subtract(v0, vertex, out=vertex)
    upper, lower = _screen_reciprocals(limits, values.shape[1], values.shape[2])
    if lower is None:
        # Symmetric limits: max(v / u, v / -u) is |v| / u (negating is exact).
        ratio = np.abs(values, out=values)
        ratio *= upper
    else:
        ratio = np.maximum(values * upper, values * lower)             # (6, K, n)
    if mask is not None:
        ratio = np.where(mask, ratio, -np.inf)
    # A NaN fails too (a non-finite value times a zero reciprocal, unlimited, is NaN).
    return True if ratio.max() <= 1 + RELATIVE_TOLERANCE - SCREEN_MARGIN else None


# Reciprocal bounds are kept laid out for plans of up to this many pieces (a few dozen per
# Limits object, each at most 6 x this x n floats); longer plans, whose arithmetic outweighs
# the cost of broadcasting, use them as (6, 1, n).
RECIPROCALS_KEPT_PIECES = 256
RECIPROCALS_KEPT = 32


def _screen_reciprocals(limits, pieces, n):
    """
    Return the reciprocals of :func:`_screen_bounds`, (6, pieces, n) or (6, 1, n).

    ``(upper, lower)`` with ``lower`` None for symmetric limits; 0 where unlimited. Kept on
    the Limits object per number of pieces (up to :data:`RECIPROCALS_KEPT` of them).
    """
    if pieces > RECIPROCALS_KEPT_PIECES:
        upper, lower = _screen_bounds(limits, n)
        return 1.0 / upper, (None if lower is None else 1.0 / lower)
    derived = limits.derived()
    kept = derived.get('screen_reciprocals')
    if kept is None or kept[0] != n:
        kept = derived['screen_reciprocals'] = (n, {})
    found = kept[1].get(pieces)
    if found is None:
        upper, lower = _screen_bounds(limits, n)
        shape = (6, pieces, n)
        found = (np.ascontiguousarray(np.broadcast_to(1.0 / upper, shape)),
                 None if lower is None else np.ascontiguousarray(
                     np.broadcast_to(1.0 / lower, shape)))
        if len(kept[1]) >= RECIPROCALS_KEPT:
            kept[1].clear()
        kept[1][pieces] = found
    return found


# How far (s) the pieces of a plan made of constant-jerk phases may run beyond the phases
# they follow, for each layout of a PhaseScreen: the first allowing a plan's extension judges
# it (plans from 0 lasting up to two minutes whose switches merged only where they repeat:
# the first, whose bounds are narrowed by 1e-13 s of acceleration or jerk, parts in 1e12 for
# limit ratios of about ten; longer plans, to 16384 s on the clock, or merged switches: the
# second). A plan beyond the last is left to the exact check.
PHASE_SCREEN_EXTENSIONS_S = (1e-13, 1e-11)
# Limits up to this magnitude are moderate: a plan of at most a few hours within them has
# no term of its polynomials anywhere near overflowing a double.
MODERATE_LIMIT = 1e100


class PhaseScreen:
    r"""
    The limit screen of plans made of constant-jerk phases (ruckig's), for one set of limits.

    ``bounds`` is ``(vmax, vmin, amax, amin, jmax)``, finite (n,) arrays with maxima > 0 and
    minima < 0; ``phases`` the number P of phases per joint. :meth:`passes` judges the
    (4, n, P) rows of a plan's phases: per joint and phase the velocity and acceleration at
    its start, its jerk, and the further velocity it reaches (its vertex, or the velocity
    at the end of the motion). Those hold every value the phases take; the pieces of the
    plan follow them, each up to an extension :math:`\delta` beyond its phase's ends (a
    merged switch, the rounding of the clock), over which, on a plan whose phases pass, the
    acceleration moves by at most :math:`j_{max} \delta` and the velocity by at most
    :math:`(|a|_{max} + \tfrac{3}{2} j_{max} \delta)\,\delta`, plus the relative tolerance;
    the jerk does not move. Each bound is narrowed by that and by :data:`SCREEN_MARGIN` (the
    rounding of re-expanding the phases into pieces), so that a plan this passes has no
    violation. ``moderate``: every limit is at most :data:`MODERATE_LIMIT` in magnitude.
    """

    def __init__(self, bounds, phases):
        self.bounds = bounds
        self.phases = phases
        self.moderate = bool(max(np.abs(bound).max() for bound in bounds) <= MODERATE_LIMIT)
        self._layouts = {}

    @staticmethod
    def allowance(extension):
        """Return the extension (s) of the layout judging plans of ``extension``, or None."""
        for allowed in PHASE_SCREEN_EXTENSIONS_S:
            if extension <= allowed:
                return allowed
        return None

    def passes(self, rows, allowed):
        """
        Whether the phase ``rows`` certainly meet the limits: True, or None (undecided).

        ``allowed`` is an extension of :data:`PHASE_SCREEN_EXTENSIONS_S` (from
        :meth:`allowance`). Three array operations; a NaN fails.
        """
        layout = self._layouts.get(allowed)
        if layout is None:
            layout = self._layouts[allowed] = self._layout(allowed)
        upper, lower, closed = layout
        if closed:
            # A bound narrowed past 0 is an infinite reciprocal: its product with a 0 is NaN,
            # which fails, as it should; numpy is not to warn about it.
            with np.errstate(invalid='ignore'):
                return self._passes(rows, upper, lower)
        return self._passes(rows, upper, lower)

    @staticmethod
    def _passes(rows, upper, lower):
        if lower is None:
            ratio = np.abs(rows)
            ratio *= upper
        else:
            ratio = np.maximum(rows * upper, rows * lower)
        return True if ratio.max() <= 1.0 else None

    def _layout(self, extension):
        r"""
        Return the reciprocal bounds ``(upper, lower, closed)`` for pieces ``extension`` beyond.

        (4, n, P) each, for the rows velocity, acceleration, jerk, velocity: a value x
        passes when :math:`\max(x u, x l) \le 1`. ``lower`` is None for symmetric limits;
        ``closed``: some bound was narrowed past 0 (an infinite reciprocal), so that no
        value passes it.
        """
        vmax, vmin, amax, amin, jmax = self.bounds
        slack = 1.0 + RELATIVE_TOLERANCE
        velocity_drift = extension * (np.maximum(amax, -amin) * slack
                                      + 1.5 * jmax * extension)
        acceleration_drift = extension * jmax * slack
        keep = 1.0 + RELATIVE_TOLERANCE - SCREEN_MARGIN
        rows = [(_reciprocal(high * keep - drift, 1.0), _reciprocal(low * keep + drift, -1.0))
                for high, low, drift in ((vmax, vmin, velocity_drift),
                                         (amax, amin, acceleration_drift),
                                         (jmax, -jmax, 0.0),
                                         (vmax, vmin, velocity_drift))]
        shape = (4, len(vmax), self.phases)
        upper = np.array([u for u, _ in rows])[:, :, None]
        lower = np.array([lo for _, lo in rows])[:, :, None]
        symmetric = bool((lower == -upper).all())
        closed = not (np.isfinite(upper).all() and np.isfinite(lower).all())
        upper = np.ascontiguousarray(np.broadcast_to(upper, shape))
        return upper, (None if symmetric
                       else np.ascontiguousarray(np.broadcast_to(lower, shape))), closed


def _reciprocal(bound, side):
    """
    Return 1 / ``bound`` (n,), ``side`` (±1) times inf where the bound is not on its side.

    A bound narrowed past 0 lets no value of that sign pass (nor 0: a NaN product).
    """
    with np.errstate(divide='ignore'):
        return np.where(bound * side > 0, 1.0 / bound, side * np.inf)


def record_within_limits(trajectory, limits):
    """
    Record that ``trajectory`` meets the velocity, acceleration and jerk ``limits``.

    For a planner that screened the plan as it built it (:func:`within_limits_screen` on
    every piece and joint, or :class:`PhaseScreen` on the phases the pieces follow, the
    plan's limits applying from its start): :func:`violations` for these limits then finds
    nothing without computing it again. Positions are still checked.
    """
    trajectory._cache['violations'] = (limits, [])


# Array constants: an operation with a 0-d array costs less than one with a Python float.
_ZERO, _TWO, _SIX, _HALF = np.array(0.0), np.array(2.0), np.array(6.0), np.array(0.5)


def _screen_bounds(limits, n):
    """
    (6, 1, n) upper and lower bounds of the rows of the screen (inf where unlimited).

    The lower bounds are None when they are the negated upper ones. Kept with the (frozen)
    Limits object (:meth:`~traj_node.core.request.Limits.derived`): a plan and its check
    use the same one.
    """
    derived = limits.derived()
    found = derived.get('screen_bounds')
    if found is not None and found[0].shape[-1] == n:
        return found
    rows = []
    for quantity, count in (('velocity', 2), ('acceleration', 2), ('jerk', 1),
                            ('velocity', 1)):
        lower, upper = _bounds(limits, quantity)
        if upper is None:
            lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
        rows += [(upper, lower)] * count
    upper = np.array([u for u, _ in rows])[:, None, :]
    lower = np.array([lo for _, lo in rows])[:, None, :]
    found = derived['screen_bounds'] = upper, (None if (lower == -upper).all() else lower)
    return found


def violations(trajectory, limits):
    """
    Every (quantity, joint) whose extremum breaks its limit, worst ratio first.

    Each item is ``(ratio, Extremum, limit)``; ratio = |value| / |limit| > 1. Each joint is
    checked from its own ``trajectory.limits_hold_from`` on (see :func:`checked_segments`).
    Plans of degree <= 3 are first screened by :func:`within_limits_cubic`. The result is
    kept on the trajectory for these limits (a method's own stretch and the planner's check
    look at the same plan): asked again, it is not computed again.
    """
    if limits.max_velocity is None and limits.max_acceleration is None and (
            limits.max_jerk is None):
        return []  # nothing to break
    cache = getattr(trajectory, '_cache', None)
    if cache is not None:
        found = cache.get('violations')
        if found is not None and found[0] is limits:
            return list(found[1])
    if _all_held_before_first_break(trajectory):
        mask = None  # every joint's hold is before the first break: all segments count
    else:
        mask = checked_segments(trajectory)
    mask, none_checked = _reduced_mask(mask)
    if none_checked:
        return []
    if within_limits_cubic(trajectory, limits, mask):
        found = []
    else:
        found = _exact_violations(trajectory, limits, mask)
    if cache is not None:
        cache['violations'] = (limits, list(found))
    return found


def exact_violations(trajectory, limits):
    """:func:`violations` from the batched extrema alone, without the cubic screen."""
    mask, none_checked = _reduced_mask(checked_segments(trajectory))
    return [] if none_checked else _exact_violations(trajectory, limits, mask)


def _reduced_mask(mask):
    """
    Reduce a segment mask and tell whether no segment counts.

    ``(mask, none_checked)``: a (K, n) segment mask (or None) with None for "every
    segment counts", and whether no segment counts at all.
    """
    if mask is None:
        return None, False
    if not mask.any():
        return None, True
    return (None if mask.all() else mask), False


def _exact_violations(trajectory, limits, mask):
    found = []
    n = trajectory.n_joints
    selected = (np.arange(len(trajectory.breaks[1:]) * n) if mask is None
                else np.flatnonzero(np.broadcast_to(mask, (len(trajectory.breaks) - 1, n))))
    for quantity in QUANTITIES:
        lower, upper = _bounds(limits, quantity)
        if upper is None:
            continue
        order = ORDER[quantity]
        candidates = _candidates(trajectory, order, _derivative(trajectory, order), selected)
        if candidates is None:
            continue
        values, joints = candidates[0], candidates[1]
        # The extremes break a limit only if some candidate does: the per-joint reduction
        # (two sorts) only then.
        ratio = np.maximum(values / upper[joints], values / lower[joints])
        breaking = ratio > 1 + RELATIVE_TOLERANCE
        if not breaking.any():
            continue
        # A joint's maximum (minimum) breaks the upper (lower) limit only if it is itself a
        # breaking candidate: reducing those alone gives the same reported extremes (the
        # other side of such a joint, if it holds, is not reported).
        lows, low_times, highs, high_times = _per_joint_extremes(
            trajectory, n, *(part[breaking] for part in candidates))
        for j, name in enumerate(trajectory.joint_names):
            if np.isnan(highs[j]):
                continue                     # every segment of this joint is before its hold
            for value, time, bound in ((highs[j], high_times[j], upper[j]),
                                       (lows[j], low_times[j], lower[j])):
                ratio = value / bound
                if ratio > 1 + RELATIVE_TOLERANCE:
                    found.append((ratio, Extremum(quantity, name, float(time), float(value)),
                                  float(bound)))
    found.sort(key=lambda item: -item[0])
    return found


# Relative to the magnitudes of a piece: above the rounding of evaluating it (2 d ulps, d <= 20).
ROUNDING_ALLOWANCE = 1e-14


def within_position_bounds(trajectory, limits):
    r"""
    Whether every piece certainly stays within the position bounds: True, or None (undecided).

    On a piece :math:`q(\tau) = \sum_k c_k \tau^k`, :math:`0 \le \tau \le h`, the
    position stays within :math:`c_0 \pm \sum_{k \ge 1} |c_k| h^k`. When that interval lies
    inside every joint's bounds, widened by only half of
    :data:`~traj_node.core.request.POSITION_TOLERANCE`, and narrowed by
    :data:`ROUNDING_ALLOWANCE` of the piece's magnitudes (what the exact check's own
    evaluation can err by), no position can be beyond a bound by more than the tolerance, and
    the exact extrema (eigenvalues of companion matrices for pieces of degree 5 and more) are
    not needed. A piece near a bound leaves the verdict to :func:`position_violation`'s exact
    check.
    Elementwise on (K, n) rows: a dozen array operations. Limits without position bounds
    are always met.
    """
    if limits.min_position is None or not limits.has_positions:
        return True
    c = trajectory.coefficients
    h = (trajectory.breaks[1:] - trajectory.breaks[:-1])[:, None]
    reach = np.zeros(c.shape[:2])
    for k in range(c.shape[2] - 1, 0, -1):  # Horner's rule on |c_k|: sum_k |c_k| h^k
        reach += np.abs(c[:, :, k])
        reach *= h
    reach *= 1.0 + 1e-9
    margin = 0.5 * POSITION_TOLERANCE
    lower = limits.min_position - margin
    upper = limits.max_position + margin
    center = c[:, :, 0]
    # Rounding grows with the magnitudes: the exact check's evaluation of a degree-d piece
    # errs by about 2 d ulps of |c_0| + reach; this allowance covers it at any position.
    reach += ROUNDING_ALLOWANCE * (np.abs(center) + reach)
    inside = (center - reach >= lower) & (center + reach <= upper)
    return True if inside.all() else None


def position_violation(trajectory, limits):
    """
    Return the first position violation beyond the tolerance, or None.

    The first ``(Extremum, bound)`` of a joint whose position goes beyond its bound by more
    than :data:`~traj_node.core.request.POSITION_TOLERANCE` (exact extrema), or None. Plans
    far enough from every bound are passed by :func:`within_position_bounds` first.
    """
    if within_position_bounds(trajectory, limits):
        return None
    lows, low_times, highs, high_times = extrema(trajectory, 'position')
    for j, name in enumerate(trajectory.joint_names):
        for value, time, bound, beyond in (
                (lows[j], low_times[j], limits.min_position[j],
                 lows[j] < limits.min_position[j] - POSITION_TOLERANCE),
                (highs[j], high_times[j], limits.max_position[j],
                 highs[j] > limits.max_position[j] + POSITION_TOLERANCE)):
            if beyond:
                return Extremum('position', name, float(time), float(value)), float(bound)
    return None


def check_limits(trajectory, limits):
    """
    Raise :class:`LimitViolationError` naming joint, time and value of the worst violation.

    Positions first (a position bound is crossed or not: no time scaling helps), then the
    velocity, acceleration and jerk violation of the largest ratio.
    """
    position = position_violation(trajectory, limits)
    if position is not None:
        worst, bound = position
        raise LimitViolationError(
            f"planned position of joint '{worst.joint}' reaches {worst.value:.6g} at "
            f't = {worst.time:.3f} s: beyond its position limit {bound:.6g}',
            quantity='position', joint=worst.joint, time=worst.time, value=worst.value,
            limit=bound)
    found = violations(trajectory, limits)
    if found:
        _, worst, bound = found[0]
        raise LimitViolationError(
            f"{worst.quantity} of joint '{worst.joint}' reaches {worst.value:.6g} at "
            f't = {worst.time:.6g} s: limit is {bound:.6g}',
            quantity=worst.quantity, joint=worst.joint, time=worst.time, value=worst.value,
            limit=bound,
        )


def required_time_scale(trajectory, limits):
    """
    Return the smallest factor s >= 1 such that ``trajectory.time_scaled(s)`` meets the limits.

    Uniform scaling divides velocity by s, acceleration by s², jerk by s³, so the factor is
    the largest of ratio, sqrt(ratio) and cbrt(ratio) over the violations.
    """
    factor = 1.0
    for ratio, extremum, _ in violations(trajectory, limits):
        factor = max(factor, ratio ** (1.0 / ORDER[extremum.quantity]))
    return factor


def stretch_to_limits(trajectory, limits):
    """
    Return the trajectory uniformly slowed to the shortest duration that meets the limits.

    Exact for profiles that start and end at rest; a non-zero boundary velocity scales with
    the time (use :func:`traj_node.core.planner.plan` with ``stretch=True`` to re-plan
    instead, which keeps the waypoint velocities).
    """
    factor = required_time_scale(trajectory, limits)
    if factor <= 1.0:
        return trajectory
    # A hair above the exact factor so the stretched plan passes the check after rounding;
    # checked again, since scaled breaks far along the clock round a short piece's width by
    # up to an ulp of the time (a quintic's jerk at its end then moves by parts in 1e9).
    for _ in range(STRETCH_ATTEMPTS):
        stretched = trajectory.time_scaled(factor * (1 + 1e-12))
        again = required_time_scale(stretched, limits)
        if again <= 1.0:
            return stretched
        factor *= again
    return stretched


# How many times stretch_to_limits scales a plan whose rounding still breaks a limit.
STRETCH_ATTEMPTS = 4


__all__ = [
    'Extremum', 'check_limits', 'checked_part', 'checked_segments', 'exact_violations',
    'extrema', 'PhaseScreen', 'record_within_limits', 'within_limits_cubic',
    'within_limits_screen',
    'within_position_bounds',
    'required_time_scale', 'stretch_to_limits', 'violations', 'Trajectory',
]
