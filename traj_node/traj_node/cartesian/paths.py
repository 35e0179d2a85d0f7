r"""
Cartesian paths on one parameter: lines, circular arcs and blended sequences.

Each segment ``k`` is a curve :math:`P_k(u)`, :math:`u \in [0, 1]`, travelled at constant
speed (a line :math:`p_0 + u (p_1 - p_0)`, or an arc :math:`c + \rho (\cos(u\varphi) e_1 +
\sin(u\varphi) e_2)`, Mittal & Nagrath §7.3.2-7.3.3), plus a single-axis rotation from the
segment's start orientation to its end orientation (Niku's :math:`R = T_i^{-1} T_f`).

**Path parameter.** One parameter ``s`` drives position and orientation together. Segment
``k`` takes the length

.. math:: S_k = \max(\ell_k, \; c \, \theta_k), \quad c = v_{max} / \omega_{max} \;
          \text{(m/rad)}

so ``s`` is the arc length where translation dominates and the rotation angle mapped to
metres where rotation dominates (a pure rotation about a fixed point is a segment with
:math:`\ell_k = 0`). Then :math:`|dp/ds| \le 1` and :math:`|d\theta/ds| \le 1/c`, so
:math:`\dot s \le v_{max}` bounds both the linear and the angular speed.

**Progress and blending.** Segment ``k`` occupies :math:`[\sigma_k, \sigma_{k+1}]` and its
progress is :math:`u_k(s) = (r(s - \sigma_k; w_k) - r(s - \sigma_{k+1}; w_{k+1})) / S_k`
with the smoothed ramp (its slope a smoothstep, so the path is C2 and the jerk stays finite)

.. math:: r(x; w) = \begin{cases} 0 & x \le -w \\ 2w (\tau^3 - \tau^4 / 2),
          \; \tau = \frac{x + w}{2w} & |x| < w \\ x & x \ge w \end{cases},
          \quad r' = 3\tau^2 - 2\tau^3, \quad r'' = \frac{3 \tau (1 - \tau)}{w}

(:math:`r(x; 0) = \max(x, 0)`). The path is the sum of the segments' displacements,

.. math:: p(s) = p_0 + \sum_k \left(P_k(u_k(s)) - P_k(0)\right), \quad
          R(s) = R_0 \prod_k \mathrm{Rot}(a_k, \theta_k u_k(s))

so inside the blend window :math:`|s - \sigma_k| < w_k` of corner ``k`` (``w_k`` = the
corner's blend radius) segment ``k-1`` fades out while segment ``k`` fades in: the velocity
direction turns continuously (no stop), the path leaves each segment tangentially, and every
point of the blend stays within the blend radius of the corner (the remaining and the started
displacements have lengths :math:`a + b = 2 r(x) - x \le w`, convex in x and equal to w at
both window edges). Outside blend windows ``s`` is exactly the
arc length (translation-dominated segments); inside, :math:`|dp/ds| \le 1`.
"""

from dataclasses import dataclass

import numpy as np

from .poses import axis_angle, rotation_about_axis
from ..core import InvalidInputError

# Points closer than this (m) are the same point; cross products below it are collinear.
GEOMETRY_EPSILON = 1e-9
# A circle whose end is this close (m) to its start is a full circle (a request's rounding).
SAME_POINT = 1e-6
# Conditioning of a circle through three points, relative to their longest distance L: the
# least distance between two of them, and the least distance of the interim point from the
# line through the others (:func:`_check_conditioning`).
MIN_SEPARATION = 1e-3
MIN_SAGITTA = 1e-4
# Samples of each blend window of its own (odd: the centre is one of them).
WINDOW_SAMPLES = 65
# A blend radius below this (times the path length, when above 1 m) is refused: its window's
# finite-difference steps would round to nothing on the path parameter.
BLEND_RESOLUTION = 1e-9


@dataclass(frozen=True)
class Line:
    """Straight line from ``start`` to ``end`` (3,)."""

    start: np.ndarray
    end: np.ndarray

    @property
    def length(self):
        return float(np.linalg.norm(self.end - self.start))

    @property
    def curvature(self):
        return 0.0

    def point(self, u):
        """(T, 3) points, first and second derivatives in u, for u (T,)."""
        delta = self.end - self.start
        u = np.asarray(u, float)[:, None]
        return self.start + u * delta, np.broadcast_to(delta, u.shape[:1] + (3,)), \
            np.zeros(u.shape[:1] + (3,))

    def third(self, u):
        """(T, 3) third derivatives in u: zero."""
        return np.zeros((len(np.asarray(u)), 3))


@dataclass(frozen=True)
class Arc:
    """
    Circular arc.

    Centre (3,), radius, in-plane unit vectors e1 (centre → start) and e2 (direction of travel
    at the start), swept angle (rad, > 0).
    """

    centre: np.ndarray
    radius: float
    e1: np.ndarray
    e2: np.ndarray
    angle: float

    @property
    def length(self):
        return self.radius * self.angle

    @property
    def curvature(self):
        return 1.0 / self.radius

    @property
    def start(self):
        return self.centre + self.radius * self.e1

    @property
    def end(self):
        return self.point(np.array([1.0]))[0][0]

    @property
    def axis(self):
        return np.cross(self.e1, self.e2)

    def point(self, u):
        phase = np.asarray(u, float)[:, None] * self.angle
        c, s = np.cos(phase), np.sin(phase)
        radial = c * self.e1 + s * self.e2
        tangent = -s * self.e1 + c * self.e2
        return (self.centre + self.radius * radial, self.radius * self.angle * tangent,
                -self.radius * self.angle ** 2 * radial)

    def third(self, u):
        """(T, 3) third derivatives in u."""
        phase = np.asarray(u, float)[:, None] * self.angle
        tangent = -np.sin(phase) * self.e1 + np.cos(phase) * self.e2
        return -self.radius * self.angle ** 3 * tangent

    @classmethod
    def through(cls, start, interim, end, field='segment'):
        """Build the arc from ``start`` through ``interim`` to ``end`` (their circumcircle)."""
        start, interim, end = (np.asarray(x, float) for x in (start, interim, end))
        if np.linalg.norm(end - start) < SAME_POINT:
            raise InvalidInputError(
                f'{field}: the circle ends where it starts: a full circle through an interim '
                'point is ambiguous (give centre and axis instead)')
        a, b = interim - start, end - start
        _check_conditioning(start, interim, end, field)
        normal = np.cross(a, b)
        area = np.linalg.norm(normal)
        # Circumcentre of a triangle (start, interim, end) relative to start.
        centre = start + (np.dot(a, a) * np.cross(b, normal)
                          + np.dot(b, b) * np.cross(normal, a)) / (2.0 * area ** 2)
        axis = normal / area
        radius = float(np.linalg.norm(start - centre))
        e1 = (start - centre) / radius
        e2 = np.cross(axis, e1)
        return cls(centre, radius, e1, e2, _swept_angle(e1, e2, (end - centre) / radius))

    @classmethod
    def about(cls, start, centre, axis, end, field='segment'):
        """
        Build the arc about ``centre`` and ``axis`` (right-hand rule) from ``start`` to ``end``.

        ``end`` equal to ``start`` is a full circle.
        """
        start, centre, end, axis = (np.asarray(x, float) for x in (start, centre, end, axis))
        # Only the direction counts: scaled by its largest component first, an axis of any
        # finite length (1e-160 or 1e160) has a norm between 1 and sqrt(3).
        largest = float(np.abs(axis).max())
        if largest == 0.0:
            raise InvalidInputError(f'{field}.axis is {axis.tolist()}: must be non-zero')
        axis = axis / largest
        axis = axis / np.linalg.norm(axis)
        radial_start = start - centre
        radial_start = radial_start - np.dot(radial_start, axis) * axis
        radius = float(np.linalg.norm(radial_start))
        if radius < GEOMETRY_EPSILON or abs(np.dot(start - centre, axis)) > 1e-6:
            raise InvalidInputError(
                f'{field}.centre {centre.tolist()}: the start {start.tolist()} must lie in the '
                'plane through the centre normal to the axis, away from the centre')
        radial_end = end - centre
        if abs(np.dot(radial_end, axis)) > 1e-6 or \
                abs(np.linalg.norm(radial_end) - radius) > 1e-6:
            raise InvalidInputError(
                f'{field}: the end {end.tolist()} is not on the circle of radius {radius:.6g} '
                f'about {centre.tolist()} (distance {np.linalg.norm(radial_end):.6g})')
        e1 = radial_start / radius
        e2 = np.cross(axis, e1)
        angle = _swept_angle(e1, e2, radial_end / radius)
        full = np.linalg.norm(end - start) < SAME_POINT
        return cls(centre, radius, e1, e2, 2 * np.pi if full else angle)


def _check_conditioning(start, interim, end, field):
    r"""
    Raise InvalidInputError when three points determine their circle poorly.

    Both tests are relative to the triangle's longest side :math:`L`, so they hold at any
    scale. The points must be apart by at least :data:`MIN_SEPARATION` :math:`L` (two nearly
    coinciding points leave the circle's direction there to their rounding), and the
    triangle's height over its longest side (twice its area over :math:`L`) at least
    :data:`MIN_SAGITTA` :math:`L`. Below that the circle is nearly a
    line (an interim point half-way gives a radius of about :math:`L^2 / (8 h)`, 1250 L at
    the bound, for the offset :math:`h`), and a rounding of the interim point by
    :math:`\delta` changes the curvature by the ratio :math:`\delta / h`.
    """
    sides = {'interim and start': np.linalg.norm(interim - start),
             'interim and end': np.linalg.norm(interim - end),
             'start and end': np.linalg.norm(end - start)}
    longest = max(sides.values())
    name, shortest = min(sides.items(), key=lambda item: item[1])
    if shortest < MIN_SEPARATION * longest:
        raise InvalidInputError(
            f'{field}.interim {interim.tolist()}: the {name} are {shortest:.3g} m apart, '
            f'less than {MIN_SEPARATION:g} of the {longest:.3g} m between the farthest two '
            'points: the circle through start, interim and end is ill-conditioned (move '
            'the interim point away from the others)')
    offset = np.linalg.norm(np.cross(interim - start, end - start)) / longest
    if offset < MIN_SAGITTA * longest:
        product = sides['interim and start'] * sides['interim and end'] * sides['start and end']
        radius = f'radius {product / (2 * offset * longest):.3g} m' if offset > 0 else \
            'no circle'
        raise InvalidInputError(
            f'{field}.interim {interim.tolist()}: start {start.tolist()}, interim and end '
            f'{end.tolist()} are within {offset:.3g} m of one line, less than '
            f'{MIN_SAGITTA:g} of their {longest:.3g} m span: nearly collinear, the circle '
            f'through them is ill-conditioned ({radius}); use a line, or an '
            'interim point farther off it')


def _swept_angle(e1, e2, radial_end):
    """Angle from e1 to ``radial_end`` turning towards e2, in [0, 2 pi)."""
    return float(np.mod(np.arctan2(np.dot(radial_end, e2), np.dot(radial_end, e1)), 2 * np.pi))


@dataclass(frozen=True)
class Segment:
    """
    A curve with its orientation change.

    The change is ``rotation_axis`` (in the frame of the segment's start orientation) and
    ``rotation_angle`` (rad); the segment also holds the orientation at its end.
    """

    curve: object
    start_rotation: np.ndarray
    end_rotation: np.ndarray
    rotation_axis: np.ndarray
    rotation_angle: float


def make_segment(curve, start_rotation, end_rotation):
    axis, angle = axis_angle(np.asarray(start_rotation).T @ np.asarray(end_rotation))
    return Segment(curve, np.asarray(start_rotation, float), np.asarray(end_rotation, float),
                   axis, angle)


def _smooth_ramp(x, w, right_continuous=True):
    """r(x; w) and its first three derivatives (see the module docstring), vectorised over x."""
    if w <= 0:
        # At a sharp break the next segment's rate holds; at the path end the last one's.
        slope = (x >= 0) if right_continuous else (x > 0)
        zeros = np.zeros_like(x)
        return np.maximum(x, 0.0), slope.astype(float), zeros, zeros
    tau = np.clip((x + w) / (2 * w), 0.0, 1.0)
    inside = np.abs(x) < w
    value = np.where(x >= w, x, 2 * w * (tau ** 3 - tau ** 4 / 2))
    slope = 3 * tau ** 2 - 2 * tau ** 3
    return (value, slope, np.where(inside, 3 * tau * (1 - tau) / w, 0.0),
            np.where(inside, 3 * (1 - 2 * tau) / (2 * w ** 2), 0.0))


@dataclass(frozen=True)
class PathState:
    """
    Path quantities at parameters s (T,).

    Positions (T, 3), rotations (T, 3, 3), d/ds, d²/ds² and d³/ds³ of position (T, 3),
    angular rate d(theta)/ds in the base frame (T, 3).
    """

    s: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    tangents: np.ndarray
    curvatures: np.ndarray
    angular_rates: np.ndarray
    third_derivatives: np.ndarray = None


class Path:
    """
    A sequence of segments on one parameter with blend windows at the inner corners.

    :param segments: :class:`Segment` list (each starting where the previous ends).
    :param blend_radii: one per inner corner (len(segments) - 1), m of path parameter.
    :param rotation_scale: c in m/rad (see the module docstring).
    :param first_index: the request's index of the first segment (errors name segments by
        it).
    """

    def __init__(self, segments, blend_radii, rotation_scale, first_index=0):
        self.segments = list(segments)
        self.rotation_scale = float(rotation_scale)
        self.lengths = np.array([
            max(seg.curve.length, self.rotation_scale * seg.rotation_angle)
            for seg in self.segments])
        self.breaks = np.concatenate([[0.0], np.cumsum(self.lengths)])
        self.windows = np.concatenate([[0.0], np.asarray(blend_radii, float), [0.0]])
        resolution = BLEND_RESOLUTION * max(1.0, float(self.breaks[-1]))
        for k, radius in enumerate(self.windows[1:-1]):
            if 0 < radius < resolution:
                raise InvalidInputError(
                    f'segments[{first_index + k}].blend_radius is {radius:.3g} m: below '
                    f'{resolution:.3g} m, a corner this sharp cannot be sampled on this path '
                    'in double precision (0 stops at the corner)')
        for k, length in enumerate(self.lengths):
            if self.windows[k] + self.windows[k + 1] > length * (1 + 1e-12):
                raise InvalidInputError(
                    f'segments[{first_index + k}] has length {length:.6g} m: the blend zones '
                    f'of its corners (radii {self.windows[k]:.6g} + '
                    f'{self.windows[k + 1]:.6g}) overlap on it; '
                    'reduce the blend radii')
        self.start_position = self.segments[0].curve.start
        self.start_rotation = self.segments[0].start_rotation

    @property
    def length(self):
        return float(self.breaks[-1])

    def _progress(self, k, s):
        """u_k(s) of segment ``k`` and its first three derivatives in s, each (T,)."""
        a = _smooth_ramp(s - self.breaks[k], self.windows[k])
        b = _smooth_ramp(s - self.breaks[k + 1], self.windows[k + 1],
                         right_continuous=k + 1 < len(self.segments))
        return [(a[order] - b[order]) / self.lengths[k] for order in range(4)]

    def _whole_segments(self):
        """
        Return each segment's whole displacement (K, 3) and the rotations before each (K + 1).

        ``rotations_before[k]`` is the orientation once segments 0 .. k-1 are travelled
        (``[0]`` the start's, ``[K]`` the end's). Made on first use and kept.
        """
        found = self.__dict__.get('_wholes')
        if found is None:
            wholes = np.array([seg.curve.point(np.ones(1))[0][0] - seg.curve.start
                               for seg in self.segments])
            rotations = np.empty((len(self.segments) + 1, 3, 3))
            rotations[0] = self.start_rotation
            for k, seg in enumerate(self.segments):
                whole = (rotation_about_axis(seg.rotation_axis, seg.rotation_angle)
                         if seg.rotation_angle > 0 else np.eye(3))
                rotations[k + 1] = rotations[k] @ whole
            found = self._wholes = (wholes, rotations)
        return found

    def state(self, s):
        r"""
        :class:`PathState` at s (T,) (clipped to [0, length]).

        Segment ``k`` is partly travelled only on :math:`[\sigma_k - w_k, \sigma_{k+1} +
        w_{k+1}]` (its span): before it :math:`u_k = 0`, after it :math:`u_k = 1`, and all
        derivatives are zero on both sides. So each segment is evaluated on its span alone (the
        sorted samples there) and counted whole after it: the cost grows with the number of
        samples, not with samples times segments (a path of many blended poses).
        """
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, self.length)
        count = len(s)
        # One segment spans the whole path: nothing to sort, nothing is past it.
        spans = len(self.segments) > 1
        if spans:
            order = np.argsort(s, kind='stable')
            ordered = s[order]
            first = np.searchsorted(ordered, self.breaks[:-1] - self.windows[:-1], 'left')
            after = np.searchsorted(ordered, self.breaks[1:] + self.windows[1:], 'right')
            # After its span a segment adds its whole displacement and its whole rotation.
            wholes, rotations_before = self._whole_segments()
            displacement = np.zeros((count + 1, 3))
            np.add.at(displacement, after, wholes)
            positions = self.start_position + np.cumsum(displacement, axis=0)[:count]
            # At each sample: the rotation of the segments it is past (spans are in order).
            rotation = rotations_before[np.searchsorted(after, np.arange(count), 'right')]
        else:
            ordered, first, after = s, (0,), (count,)
            positions = np.tile(self.start_position, (count, 1))
            rotation = np.tile(self.start_rotation, (count, 1, 1))
        tangents = np.zeros((count, 3))
        curvatures = np.zeros((count, 3))
        third = np.zeros((count, 3))
        angular = np.zeros((count, 3))
        for k, seg in enumerate(self.segments):
            i, j = first[k], after[k]
            if i >= j:
                continue
            u, du, ddu, dddu = self._progress(k, ordered[i:j])
            p, dp, ddp = seg.curve.point(u)
            positions[i:j] += p - seg.curve.start
            tangents[i:j] += dp * du[:, None]
            curvatures[i:j] += ddp * du[:, None] ** 2 + dp * ddu[:, None]
            third[i:j] += (seg.curve.third(u) * du[:, None] ** 3
                           + 3 * ddp * (du * ddu)[:, None] + dp * dddu[:, None])
            if seg.rotation_angle > 0:
                # Rot(a, .) leaves a fixed, so segment k's rate is the accumulated rotation
                # applied to its axis.
                before = rotation[i:j]
                angular[i:j] += (before @ seg.rotation_axis) * (seg.rotation_angle * du)[:, None]
                rotation[i:j] = before @ rotation_about_axis(seg.rotation_axis,
                                                             seg.rotation_angle * u)
        if not spans:
            return PathState(s, positions, rotation, tangents, curvatures, angular, third)
        back = np.empty(count, dtype=int)
        back[order] = np.arange(count)
        state = PathState(s, positions[back], rotation[back], tangents[back], curvatures[back],
                          angular[back], third[back])
        unknown = np.isnan(s)
        if unknown.any():  # sorted last, as if past every span: NaN, as the sum would give
            for values in (state.positions, state.rotations, state.tangents, state.curvatures,
                           state.angular_rates, state.third_derivatives):
                values[unknown] = np.nan
        return state

    def window_parameters(self, count=None):
        r"""
        Return sample parameters inside every blend window and their difference steps.

        ``(s (M,), delta (M,))``: ``count`` (:data:`WINDOW_SAMPLES`) points across each
        window :math:`|s - \sigma_k| < w_k`, at its centre (where :math:`r''` peaks), just
        inside both edges (where :math:`|r'''|` peaks) and evenly between; ``delta`` a step
        for finite differences well inside the window (a small part of its width, which may
        be far below the path length).
        """
        fractions = np.linspace(0.0, 1.0, count or WINDOW_SAMPLES)
        fractions[[0, -1]] = [1e-9, 1.0 - 1e-9]
        s, delta = [], []
        for corner, width in zip(self.breaks[1:-1], self.windows[1:-1]):
            if width > 0:
                s.append(corner + width * (2 * fractions - 1))
                delta.append(np.full(len(fractions), 1e-4 * width))
        if not s:
            return np.zeros(0), np.zeros(0)
        return np.concatenate(s), np.concatenate(delta)

    def derivative_norms(self, s, delta):
        r"""
        Return :math:`|p'|, |p''|, |\theta'|, |\theta''|` at s (T,), each (T,).

        The angular rate's s-derivative by central differences of step ``delta`` (T,) (one
        sided at the path ends, where :meth:`state` clips s; the rates are continuous inside
        a path: blends are C1).
        """
        s, delta = np.asarray(s, float), np.asarray(delta, float)
        st, lo, hi = self.state(s), self.state(s - delta), self.state(s + delta)
        angular_second = (hi.angular_rates - lo.angular_rates) / (hi.s - lo.s)[:, None]
        return [np.linalg.norm(x, axis=1) for x in (st.tangents, st.curvatures,
                                                    st.angular_rates, angular_second)]

    def _grid(self, samples_per_segment):
        """Parameters (T,) strictly inside every segment and every window's own points."""
        grid = np.concatenate([
            a + (b - a) * (np.arange(samples_per_segment) + 0.5) / samples_per_segment
            for a, b in zip(self.breaks[:-1], self.breaks[1:])])
        inside, inside_delta = self.window_parameters()
        delta = np.full(len(grid), 1e-7 * max(self.length, 1e-9))
        return np.concatenate([grid, inside]), np.concatenate([delta, inside_delta])

    def rate_bounds(self, samples_per_segment=400):
        r"""
        Return the maxima of :math:`|p'|, |p''|, |\theta'|, |\theta''|` over the path.

        The last two are the angular rate and its s-derivative. Taken over a dense grid
        strictly inside every segment and over every blend window's own points
        (:meth:`window_parameters`), however narrow the window: between lines the curvature
        is zero outside the windows and :math:`|e_k - e_{k-1}| \, r''` inside the window of
        corner k, largest at the window's centre, which is one of its points.
        """
        found = self.__dict__.get('_rate_bounds', {}).get(samples_per_segment)
        if found is None:
            norms = self.derivative_norms(*self._grid(samples_per_segment))
            found = tuple(float(np.max(x)) for x in norms)
            self.__dict__.setdefault('_rate_bounds', {})[samples_per_segment] = found
        return found

    def jerk_bounds(self, samples_per_segment=400):
        r"""
        Return the maxima of :math:`|p'''|` and :math:`|\theta'''|` over the path.

        :math:`p'''` is exact (:attr:`PathState.third_derivatives`), on the points of
        :meth:`rate_bounds`: :math:`1 / \rho^2` on an arc of radius :math:`\rho`,
        :math:`|e_k - e_{k-1}| \, |r'''|` in a window between lines, largest at the window's
        edges (sampled just inside them). :math:`\theta'''` is zero outside the blend
        windows (the angular rate is constant along a segment) and taken inside them by
        second differences.
        """
        grid, _ = self._grid(samples_per_segment)
        linear = float(np.max(np.linalg.norm(self.state(grid).third_derivatives, axis=1)))
        inside, _ = self.window_parameters()
        if not len(inside):
            return linear, 0.0
        _, _, third = self.angular_derivatives(inside)
        return linear, float(np.max(np.linalg.norm(third, axis=1)))

    def window_edges(self):
        r"""
        Return the parameters (M,) at which the path enters and leaves its blend windows.

        :math:`\sigma_k \pm w_k`, sorted: there :math:`r'''` jumps between 0 and
        :math:`\pm 3 / (2 w^2)`, so the third derivatives of position and orientation (and the
        tool jerk) jump, while the lower ones are continuous.
        """
        corners, radii = self.breaks[1:-1], self.windows[1:-1]
        blended = radii > 0
        return np.sort(np.concatenate([corners[blended] - radii[blended],
                                       corners[blended] + radii[blended]]))

    def _windows_at(self, s):
        """
        Return ``(corner, radius)`` (T,) of the blend window containing each s (T,).

        0 and 0 outside the windows. The windows do not overlap, so the one containing s
        (if any) is that of the corner just below or just above it.
        """
        corners, radii = self.breaks[1:-1], self.windows[1:-1]
        corner, radius = np.zeros(len(s)), np.zeros(len(s))
        if not len(corners):
            return corner, radius
        above = np.searchsorted(corners, s)
        for k in (np.maximum(above - 1, 0), np.minimum(above, len(corners) - 1)):
            inside = np.abs(s - corners[k]) < radii[k]
            corner = np.where(inside, corners[k], corner)
            radius = np.where(inside, radii[k], radius)
        return corner, radius

    def angular_derivatives(self, s):
        r"""
        Return :math:`\theta', \theta'', \theta'''` at s (T,), each (T, 3) in the base frame.

        :math:`\theta'` exact (:attr:`PathState.angular_rates`), the others by central
        differences of a step well inside the blend window containing s (zero outside the
        windows: there the angular rate is constant along the segment). Near a window's
        edge the stencil is centred two steps inside it, so that it never reaches out of the
        window (where the rate is constant and the differences would halve the peak of
        :math:`|\theta'''|` at the edge).
        """
        s = np.asarray(s, float)
        corner, width = self._windows_at(s)
        delta = np.where(width > 0, 1e-4 * width, 1.0)[:, None]
        margin = 2e-4 * width
        centre = np.where(width > 0, np.clip(s, corner - width + margin, corner + width - margin),
                          s)
        rates = [self.state(centre + k * delta[:, 0]).angular_rates for k in (-1, 0, 1)]
        inside = (width > 0)[:, None]
        second = np.where(inside, (rates[2] - rates[0]) / (2 * delta), 0.0)
        third = np.where(inside, (rates[0] - 2 * rates[1] + rates[2]) / delta ** 2, 0.0)
        return rates[1], second, third
