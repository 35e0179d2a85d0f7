r"""
Cartesian goals with IK in the loop: :func:`plan_cartesian_goal` / :func:`plan_cartesian_path`.

Niku 3e §7 "Cartesian-space trajectories": increment the time, compute the hand pose from the
path and its time law, solve the inverse kinematics, send the joints. Here, offline:

1. the path (:mod:`.paths`) from the start pose :math:`T_0 = FK(q_0)` through the segments,
   split into motions at unblended corners (the hand stops there);
2. one time law :math:`s(t)` per motion (:mod:`.timelaw`) with path limits derived from the
   Cartesian ones (below); or, with ``time_law="velocity_profile"``, the fastest
   :math:`s(t)` under limits that vary along the path (:mod:`.speed_profile`: full speed on
   straight parts, :math:`v^2 / \rho \le a` in blends and arcs; C1, no jerk limit);
3. at every control period (:mod:`.ik_loop`): pose, twist :math:`\nu = x'(s) \dot s` and
   its derivative :math:`\dot\nu = x''(s) \dot s^2 + x'(s) \ddot s`; IK warm-started
   from the previous samples (:func:`.ik.solve_dls` on the chain's scalar kernel,
   :mod:`.kernel`); joint velocities :math:`\dot q = J^+ \nu`, accelerations
   :math:`\ddot q = J^+ (\dot\nu - \dot J \dot q)` (batched);
4. a quintic Hermite :class:`Trajectory` through the samples (C2; a cubic one, C1, for the
   cubic, lspb and velocity_profile laws whose path acceleration jumps), checked against
   the joint limits (stretched in time when asked), and its deviation from the ideal path
   measured by forward kinematics at the samples and half-way between them.

Path limits. With :math:`t_1 = \max|p'|`, :math:`k_1 = \max|p''|`, :math:`r_1 =
\max|\omega'|`, :math:`r_2 = \max|\omega''|` over the path (:meth:`Path.rate_bounds`),
the linear acceleration :math:`|p'' \dot s^2 + p' \ddot s| \le k_1 \dot s^2 + t_1 \ddot s`
is split half for the curvature and half for the tangential part when the path is curved:

.. math:: \dot s_{max} = \min\left(\frac{v}{t_1}, \frac{\omega}{r_1},
          \sqrt{\frac{a}{2 k_1}}, \sqrt{\frac{\alpha}{2 r_2}}\right), \quad
          \ddot s_{max} = \min\left(\frac{a}{(1 + [k_1 > 0]) t_1},
          \frac{\alpha}{(1 + [r_2 > 0]) r_1}\right)

With a jerk limit (quintic, ruckig) the path jerk limit is a third of it over :math:`t_1`
(the whole of it on a straight path), and the tool jerk :math:`p''' \dot s^3 + 3 p''
\dot s \ddot s + p' \dddot s` of the planned law is then evaluated along the path
(:func:`_tool_jerk_ratio`); above the limit the law is slowed by the cube root of the excess.
Last, the joint trajectory's own tool rates (velocity, acceleration, and jerk for the C2
laws) are checked at its Hermite pieces (:func:`_commanded_time_scale`): the interpolation
between IK samples can exceed the ideal path's where the path acceleration changes within a
period; every law is then slowed by the factor that meets the limits (the IK is not solved
again).

Failures raise :class:`KinematicsError` naming the sample index, its time and the pose:
unreachable (IK residual above tolerance, joint position limits included), singular (the
smallest singular value of the tracked Jacobian rows below ``singularity_threshold``) and
branch flip (a joint moves between samples by more than its velocity limit allows in one
period beyond what its velocity explains).
"""

from dataclasses import dataclass, replace

import numpy as np

from .ik import ALL_ROWS, POSITION_ROWS
from .ik_loop import joint_speed_limits, solve_samples, Timing
from .jerk_profile import jerk_limited_profile
from .paths import Arc, Line, make_segment, Path
from .poses import (
    axis_angle,
    continuous_quaternions,
    orientation_error,
    quaternion,
    rotation_matrix,
    unit_quaternion,
)
from .speed_profile import velocity_profile
from .timelaw import (
    CARTESIAN_TIME_LAWS,
    JERK_LIMITED_PROFILE,
    law_continuity,
    plan_time_law,
    reach_times,
    VELOCITY_PROFILE,
)
from ..core import (
    check_limits,
    finite_array,
    InfeasibleError,
    InvalidInputError,
    LIMIT_FIELDS,
    Limits,
    LimitViolationError,
    required_time_scale,
    Trajectory,
)

REQUIRED_LIMITS = ('max_linear_velocity', 'max_linear_acceleration', 'max_angular_velocity',
                   'max_angular_acceleration')
OPTIONAL_LIMITS = ('max_linear_jerk', 'max_angular_jerk')
DEFAULT_SINGULARITY_THRESHOLD = 1e-3
MAX_STRETCH_ITERATIONS = 6
# A resume whose held pose is this close (m, and rad) to the next pose is already there.
REACHED_TOLERANCE = 1e-6
# The core time laws (one speed per motion) and the speed profile along s (:mod:`.speed_profile`).


@dataclass(frozen=True)
class CartesianResult:
    """
    The planned joint trajectory and how well it follows the Cartesian path.

    ``t`` (T,) sample times; ``tip_positions`` (T, 3) and ``tip_orientations`` (T, 4, x y z w)
    by forward kinematics of the joint samples; deviations (m, rad) are maxima over the
    samples and the midpoints between them. ``path_positions`` (T, 3) is the ideal path.
    ``pose_times`` (K,): the time (s, trajectory clock) at which the path reaches the end
    pose of each of the K segments (:func:`segment_end_times`; for :func:`plan_cartesian_goal`
    one per pose).
    """

    trajectory: Trajectory
    t: np.ndarray
    tip_positions: np.ndarray
    tip_orientations: np.ndarray
    max_position_deviation: float
    max_orientation_deviation: float
    path_positions: np.ndarray
    path_length: float
    pose_times: np.ndarray = None


def cartesian_limit_values(limits):
    """Validate the Cartesian limits dict and return a dict of floats (optional jerks None)."""
    if not isinstance(limits, dict):
        raise InvalidInputError(f'limits must be a mapping, got {limits!r}')
    unknown = sorted(set(limits) - set(REQUIRED_LIMITS) - set(OPTIONAL_LIMITS))
    if unknown:
        raise InvalidInputError(
            f'limits.{unknown[0]} is not a Cartesian limit (known: '
            f"{', '.join(REQUIRED_LIMITS + OPTIONAL_LIMITS)})")
    values = {}
    for name in REQUIRED_LIMITS + OPTIONAL_LIMITS:
        value = limits.get(name)
        if value is None:
            if name in REQUIRED_LIMITS:
                raise InvalidInputError(f'limits.{name} is missing: Cartesian planning needs it')
            values[name] = None
            continue
        value = float(finite_array(value, f'limits.{name}', ndim=0))
        if not CARTESIAN_LIMIT_RANGE[0] <= value <= CARTESIAN_LIMIT_RANGE[1]:
            raise InvalidInputError(
                f'limits.{name} is {value:g}: must be in [{CARTESIAN_LIMIT_RANGE[0]:g}, '
                f'{CARTESIAN_LIMIT_RANGE[1]:g}] (m or rad, per s^k)')
        values[name] = value
    return values


# The Cartesian limits a goal may give: beyond them the time laws' durations and rates leave
# double precision (a 1e-300 m/s path lasts 1e300 s, a 1e300 m/s one has no time at all).
CARTESIAN_LIMIT_RANGE = (1e-9, 1e9)


# A pose's coordinates are within this (m) of the base: far beyond any arm's reach, and small
# enough that lengths, their squares and the sample counts of a path stay exact floats.
MAX_COORDINATE_M = 1e4


def _vector(value, field, size=3):
    return finite_array(value, field, shape=(size,))


def _point(value, field):
    """Return a (3,) point (m), each coordinate finite and within MAX_COORDINATE_M."""
    point = finite_array(value, field, shape=(3,))
    far = np.abs(point) > MAX_COORDINATE_M
    if far.any():
        name = 'xyz'[int(np.argmax(far))]
        raise InvalidInputError(
            f'{field}.{name} is {point[int(np.argmax(far))]:g} m: must be within '
            f'{MAX_COORDINATE_M:g} m of the base frame')
    return point


SEGMENT_FIELDS = {'type', 'position', 'orientation', 'interim', 'centre', 'axis',
                  'blend_radius'}


def build_paths(start_transform, segments, rotation_scale):
    """
    Paths (one per motion between stops) from segment specs.

    Each spec: ``type`` "line" | "circle", ``position`` (3,), optional ``orientation`` (4,)
    (default: keep the previous one), circle ``interim`` (3,) or ``centre`` + ``axis``,
    optional ``blend_radius`` (m, corner at the end of this segment).
    """
    if not segments:
        raise InvalidInputError('segments is empty: give at least one pose to move to')
    position = start_transform[:3, 3].copy()
    rotation = start_transform[:3, :3].copy()
    groups, current, radii = [], [], []
    for k, spec in enumerate(segments):
        field = f'segments[{k}]'
        if not isinstance(spec, dict):
            raise InvalidInputError(f'{field} must be a mapping of segment fields, got {spec!r}')
        unknown = sorted(set(spec) - SEGMENT_FIELDS)
        if unknown:
            raise InvalidInputError(f'{field}.{unknown[0]} is not a segment field (known: '
                                    f"{', '.join(sorted(SEGMENT_FIELDS))})")
        kind = spec.get('type', 'line')
        if kind not in ('line', 'circle'):
            raise InvalidInputError(f"{field}.type is {kind!r}: must be 'line' or 'circle'")
        end = _point(spec.get('position'), f'{field}.pose.position')
        end_rotation = rotation if spec.get('orientation') is None else rotation_matrix(
            unit_quaternion(spec['orientation'], f'{field}.pose.orientation'))
        if kind == 'line':
            curve = Line(position, end)
        else:  # "circle" (the type was checked above)
            if spec.get('interim') is not None:
                if spec.get('centre') is not None:
                    raise InvalidInputError(f'{field}: give interim or centre, not both')
                curve = Arc.through(position, _point(spec['interim'], f'{field}.interim'),
                                    end, field)
            elif spec.get('centre') is not None:
                if spec.get('axis') is None:
                    raise InvalidInputError(f'{field}.axis is missing: a circle about a centre '
                                            'needs the axis (right-hand rule)')
                curve = Arc.about(position, _point(spec['centre'], f'{field}.centre'),
                                  _vector(spec['axis'], f'{field}.axis'), end, field)
            else:
                raise InvalidInputError(f'{field}: a circle needs interim or centre + axis')
        segment = make_segment(curve, rotation, end_rotation)
        if curve.length < 1e-9 and segment.rotation_angle < 1e-9:
            raise InvalidInputError(
                f'{field}: the pose {end.tolist()} equals the previous pose: the segment does '
                'not move')
        radius = float(finite_array(spec.get('blend_radius') or 0.0, f'{field}.blend_radius',
                                    ndim=0))
        if radius < 0:
            raise InvalidInputError(f'{field}.blend_radius is {radius}: must be >= 0')
        if radius > 0 and k == len(segments) - 1:
            raise InvalidInputError(
                f'{field}.blend_radius is {radius}: the last segment has no corner to blend')
        current.append(segment)
        if radius > 0:
            radii.append(radius)
        else:
            groups.append(Path(current, radii, rotation_scale,
                               first_index=k + 1 - len(current)))
            current, radii = [], []
        position, rotation = end, end_rotation
    return groups


def _path_limits(path, limits):
    t1, k1, r1, r2 = path.rate_bounds()
    v, a = limits['max_linear_velocity'], limits['max_linear_acceleration']
    w, alpha = limits['max_angular_velocity'], limits['max_angular_acceleration']
    speed = [v / t1 if t1 > 0 else np.inf, w / r1 if r1 > 0 else np.inf]
    if k1 > 1e-12:
        speed.append(np.sqrt(a / (2 * k1)))
    if r2 > 1e-12:
        speed.append(np.sqrt(alpha / (2 * r2)))
    acceleration = [a / ((2 if k1 > 1e-12 else 1) * t1) if t1 > 0 else np.inf,
                    alpha / ((2 if r2 > 1e-12 else 1) * r1) if r1 > 0 else np.inf]
    jerk = []
    for limit, rate, curved in ((limits['max_linear_jerk'], t1, k1 > 1e-12),
                                (limits['max_angular_jerk'], r1, r2 > 1e-12)):
        if limit is not None and rate > 0:
            # Curvature adds 3 p'' s' s'' + p''' s'^3 to p' s'''; keep a third for the path term.
            jerk.append(limit / ((3 if curved else 1) * rate))
    return min(speed), min(acceleration), (min(jerk) if jerk else None)


# Tool jerk checked on this many points of a time law (besides its breaks and the times at
# which it reaches the path's own sample points).
JERK_CHECK_SAMPLES = 4001
# A time law or trajectory whose tool rates exceed their limit is slowed to this fraction
# below it (the maxima are taken on samples).
RATE_MARGIN = 1e-3


def _tool_jerk_ratio(path, law, limits):
    r"""
    Return the largest ratio of the tool's linear or angular jerk to its limit along ``law``.

    The tool jerk of :math:`p(s(t))` is :math:`p''' \dot s^3 + 3 p'' \dot s \ddot s + p'
    \dddot s` (the angular one alike, with the derivatives of :math:`\theta`). Taken at
    :data:`JERK_CHECK_SAMPLES` times, on both sides of each break of the law, and at the times
    it reaches each point of :meth:`.paths.Path.rate_bounds`' grid (every blend window's
    own points among them), so a narrow window is not passed between samples.
    """
    grid, _ = path._grid(400)
    start, end = float(law.start_time), float(law.end_time)
    eps = 1e-9 * max(end - start, 1e-9)
    t = np.clip(np.concatenate([np.linspace(start, end, JERK_CHECK_SAMPLES),
                                reach_times(law, grid),
                                law.breaks - eps, law.breaks + eps]), start, end)
    sample = law.sample(t)
    s, v, a, j = (x[:, 0] for x in (sample.positions, sample.velocities,
                                    sample.accelerations, sample.jerks))
    st = path.state(s)
    ratio = 0.0
    rate, second, third = path.angular_derivatives(s)
    for limit, first, curvature, jerk_term in (
            (limits['max_linear_jerk'], st.tangents, st.curvatures, st.third_derivatives),
            (limits['max_angular_jerk'], rate, second, third)):
        if limit is None:
            continue
        tool = (jerk_term * (v ** 3)[:, None] + 3 * curvature * (v * a)[:, None]
                + first * j[:, None])
        ratio = max(ratio, float(np.max(np.linalg.norm(tool, axis=1))) / limit)
    return ratio


def _jerk_limited(path, law, limits):
    """
    Return ``law`` slowed until the tool jerk meets the Cartesian jerk limits.

    Slowing a time law by a factor divides every term of the tool jerk by its cube
    (:func:`_tool_jerk_ratio`), so one factor meets the limits exactly; the speed and
    acceleration only fall.
    """
    if len(path.segments) == 1 and isinstance(path.segments[0].curve, Line):
        # One line: no curvature terms (p'' and the angular second derivative are 0), and the
        # law's own jerk limit (the tool's over the path's rate, _path_limits) bounds p' s'''.
        return law
    ratio = _tool_jerk_ratio(path, law, limits)
    if ratio <= 1.0:
        return law
    return law.time_scaled(np.cbrt(ratio * (1 + RATE_MARGIN)))


# Points per Hermite piece at which the commanded tool rates are checked (fractions of the
# piece: its ends, where a cubic piece's acceleration peaks, and between).
PIECE_FRACTIONS = np.array([1e-9, 0.25, 0.5, 0.75, 1.0 - 1e-9])
# The rates at those points interpolated by one quartic per piece (exact for the joint
# velocity of a quintic Hermite piece, its acceleration and jerk, times a Jacobian that
# varies little over a period), evaluated at these fractions: a peak between the points
# counts (the quadratic jerk of a piece across a jump of the path's can peak about 1 %
# above its values at the points).
PEAK_FRACTIONS = np.linspace(0.0, 1.0, 65)
PEAK_INTERPOLATION = np.vander(PEAK_FRACTIONS, len(PIECE_FRACTIONS), increasing=True) @ \
    np.linalg.inv(np.vander(PIECE_FRACTIONS, len(PIECE_FRACTIONS), increasing=True))
# The quartic is at most this many times the largest of its point values (2.2, its Lebesgue
# constant): pieces whose points stay below a limit by that factor are not interpolated.
PEAK_BOUND = float(np.max(np.abs(PEAK_INTERPOLATION).sum(axis=1)))
# Commanded rates within this fraction above a limit are not slowed (the interpolation between
# IK samples of a path run at its limits overshoots them by parts in 1e4).
RATE_TOLERANCE = 1e-3
# Pieces whose commanded rates are checked together (a few megabytes of Jacobians).
RATE_CHUNK = 2048


def _commanded_time_scale(chain, trajectory, limits, angular, smooth):
    r"""
    Return the factor >= 1 by which to slow ``trajectory`` so its tool rates meet the limits.

    The tool twist of the joint trajectory and its derivatives by the chain rule,

    .. math:: \nu = J \dot q, \quad \dot\nu = J \ddot q + \dot J \dot q, \quad
              \ddot\nu = J \dddot q + 2 \dot J \ddot q + \ddot J \dot q

    (:math:`\dot J`, :math:`\ddot J` the time derivatives of the Jacobian along the
    trajectory), at both ends of each Hermite piece and between (:data:`PIECE_FRACTIONS`),
    and their maxima over each piece from its quartic through these points
    (:data:`PEAK_FRACTIONS`); the jerk only for a C2 (``smooth``) trajectory. The time law
    bounds these rates on the ideal path; the interpolation between IK samples can exceed them
    where the path acceleration or jerk changes within a period (a narrow blend window).
    Slowing by a factor divides the velocity, acceleration and jerk by it, its square and its
    cube.

    The pieces are checked :data:`RATE_CHUNK` at a time: the Jacobians and their derivatives
    at five points of every piece of a long plan are hundreds of megabytes at once.
    """
    breaks = trajectory.breaks
    factor = 1.0
    for first in range(0, len(breaks) - 1, RATE_CHUNK):
        factor = max(factor, _pieces_time_scale(
            chain, trajectory, breaks[first:first + RATE_CHUNK + 1], limits, angular, smooth))
    return factor


def _pieces_time_scale(chain, trajectory, breaks, limits, angular, smooth):
    """Return :func:`_commanded_time_scale` over the pieces between ``breaks``."""
    start, width = breaks[:-1], np.diff(breaks)
    sample = trajectory.sample((start[:, None] + width[:, None] * PIECE_FRACTIONS).ravel())
    q, qd, qdd = sample.positions, sample.velocities, sample.accelerations
    J = chain.jacobian(q)
    # dJ/dt and d2J/dt2 along the trajectory, by second-order differences over each piece's
    # points (one Jacobian per point; the error, of the order of the squared spacing, a
    # quarter period, is far below the tolerance of the check).
    pieces = J.reshape(len(width), len(PIECE_FRACTIONS), *J.shape[1:])
    scale = width[:, None, None, None]
    J_dot = np.gradient(pieces, PIECE_FRACTIONS, axis=1, edge_order=2) / scale
    J_ddot = (np.gradient(J_dot, PIECE_FRACTIONS, axis=1, edge_order=2) / scale).reshape(J.shape)
    J_dot = J_dot.reshape(J.shape)
    rates = [(np.einsum('tij,tj->ti', J, qd), 1),
             (np.einsum('tij,tj->ti', J, qdd) + np.einsum('tij,tj->ti', J_dot, qd), 2)]
    if smooth:
        rates.append((np.einsum('tij,tj->ti', J, sample.jerks)
                      + 2 * np.einsum('tij,tj->ti', J_dot, qdd)
                      + np.einsum('tij,tj->ti', J_ddot, qd), 3))
    names = [('linear', slice(0, 3))] + ([('angular', slice(3, 6))] if angular else [])
    quantities = {1: 'velocity', 2: 'acceleration', 3: 'jerk'}
    factor = 1.0
    for values, order in rates:
        for name, rows in names:
            limit = limits[f'max_{name}_{quantities[order]}']
            if limit is None:
                continue
            per_piece = values[:, rows].reshape(len(width), len(PIECE_FRACTIONS), -1)
            at_points = np.linalg.norm(per_piece, axis=2).max(axis=1)
            ratio = float(np.max(at_points)) / limit
            near = per_piece[at_points * PEAK_BOUND > limit * (1 + RATE_TOLERANCE)]
            if len(near):
                # Per component (one matrix product each), the squared norm at PEAK_FRACTIONS.
                squares = sum((PEAK_INTERPOLATION @ near[:, :, c].T) ** 2
                              for c in range(near.shape[2]))
                ratio = max(ratio, float(np.sqrt(np.max(squares))) / limit)
            if ratio > 1 + RATE_TOLERANCE:
                factor = max(factor, (ratio * (1 + RATE_MARGIN)) ** (1.0 / order))
    return factor


def _require_jerk_limits(path, limits, time_law):
    """
    Raise InvalidInputError unless the jerk limits ``time_law`` (a jerk-limited one) needs.

    The path jerk bound comes from max_linear_jerk where the tip moves and max_angular_jerk
    where it rotates (:func:`_path_limits`); each is needed when that motion is present.
    """
    t1, _, r1, _ = path.rate_bounds()
    for name, rate, motion in (('max_linear_jerk', t1, 'moves'),
                               ('max_angular_jerk', r1, 'rotates')):
        if rate > 0 and limits[name] is None:
            raise InvalidInputError(
                f"limits.{name} is missing: time_law '{time_law}' needs it (the tip {motion} "
                'on this path)')


def plan_cartesian_path(chain, start_positions, segments, *, cartesian_limits,
                        joint_limits=None, period_s=0.01, time_law='quintic',
                        scale_infeasible_timing=False, track_orientation=None, ik=None,
                        singularity_threshold=DEFAULT_SINGULARITY_THRESHOLD):
    """
    Plan a sequence of line/circle segments (specs of :func:`build_paths`) through ``chain``.

    :param track_orientation: follow the orientation too (default: when the chain has at
        least six joints; a shorter chain follows the position only).
    :param ik: optional solver ``ik(target (4, 4), seed (n,), sample) -> q (n,)`` replacing
        damped least squares (e.g. an analytic one).
    :param joint_limits: a core :class:`Limits` or a dict of ``Limits.create`` keywords over
        ``chain.joint_names``; default: the chain's (URDF) velocity limits, a joint without
        a finite one unlimited (:func:`_chain_limits`).
    :param singularity_threshold: the least smallest singular value of the tracked Jacobian
        rows; a finite number >= 0 (0: no singularity test).
    """
    limits = cartesian_limit_values(cartesian_limits)
    if time_law not in CARTESIAN_TIME_LAWS:
        raise InvalidInputError(f"time_law is '{time_law}': must be one of "
                                f"{', '.join(CARTESIAN_TIME_LAWS)}")
    period_s = float(finite_array(period_s, 'period_s', ndim=0))
    if period_s <= 0:
        raise InvalidInputError(f'period_s is {period_s}: must be > 0')
    q_start = chain.check_positions(start_positions)
    if q_start.ndim != 1:
        raise InvalidInputError(f'start_positions must be one joint vector, got {q_start.shape}')
    lower, upper = chain.position_limits.T
    Limits.create(chain.joint_names, min_position=lower, max_position=upper).check_positions(
        q_start, 'start_positions', chain.joint_names)
    if isinstance(joint_limits, dict):
        known = set(LIMIT_FIELDS) | {'scaling_velocity', 'scaling_acceleration'}
        unknown = sorted(set(joint_limits) - known)
        if unknown:
            raise InvalidInputError(f'joint_limits.{unknown[0]} is not a limit (known: '
                                    f"{', '.join(sorted(known))})")
        joint_limits = Limits.create(chain.joint_names, **joint_limits)
    elif joint_limits is None:
        joint_limits = _chain_limits(chain)
    elif not isinstance(joint_limits, Limits):
        raise InvalidInputError(f'joint_limits must be a Limits or a mapping, got '
                                f'{joint_limits!r}')
    if track_orientation is None:
        track_orientation = chain.n_joints >= 6
    elif not isinstance(track_orientation, (bool, np.bool_)):
        raise InvalidInputError(
            f'track_orientation is {track_orientation!r}: must be true or false')
    rows = ALL_ROWS if track_orientation else POSITION_ROWS
    singularity_threshold = _singularity_threshold(singularity_threshold)

    rotation_scale = limits['max_linear_velocity'] / limits['max_angular_velocity']
    paths = build_paths(chain.forward(q_start), segments, rotation_scale)
    laws = []
    for path in paths:
        if time_law == VELOCITY_PROFILE:
            # Grid intervals of about one period at full speed: few knots for the sampler.
            laws.append(velocity_profile(path, limits, limits['max_linear_velocity'] * period_s))
            continue
        if time_law in ('ruckig', JERK_LIMITED_PROFILE):
            _require_jerk_limits(path, limits, time_law)
        v, a, j = _path_limits(path, limits)
        law = plan_time_law(path.length, max_velocity=v, max_acceleration=a, max_jerk=j,
                            law='ruckig' if time_law == JERK_LIMITED_PROFILE else time_law)
        if j is not None and law_continuity(time_law) == 'C2':
            law = _jerk_limited(path, law, limits)
        if time_law == JERK_LIMITED_PROFILE:
            # The zones' law, unless the one-speed ruckig law is faster (where every zone is
            # short, poses a few mm apart, crossing each junction without acceleration costs
            # more than the higher speeds between the corners gain) or the zones' cannot be
            # planned.
            try:
                profile = _jerk_limited(path, jerk_limited_profile(path, limits), limits)
            except InfeasibleError:
                profile = None   # no forward motion found in some zone: one speed
            if profile is not None and profile.duration <= law.duration:
                law = profile
        laws.append(law)
    speed_limits = joint_speed_limits(chain, joint_limits)
    timing = _timing(paths, laws)
    t = timing.sample_times(period_s)
    positions, rotations, twist, twist_rate = timing.states(t)
    q, qd, qdd = solve_samples(chain, q_start, t, (positions, rotations), twist, twist_rate,
                               rows, ik, speed_limits, singularity_threshold)
    # A C1 law's path acceleration jumps (at the stops, at lspb's blend ends): a C1 cubic
    # Hermite through the samples follows it without overshoot; a C2 law gets the C2
    # quintic Hermite with the IK accelerations.
    smooth = law_continuity(time_law) == 'C2'
    trajectory = Trajectory.from_hermite(t, q, qd, qdd if smooth else None,
                                         joint_names=chain.joint_names,
                                         method=f'cartesian/{time_law}')
    # The time law bounds the tool rates on the ideal path; the Hermite pieces through the
    # IK samples may exceed them where the path's acceleration or jerk changes within a
    # period. Slowing the samples (as below) divides them by the factor's powers.
    factor = _commanded_time_scale(chain, trajectory, limits, rows is ALL_ROWS, smooth)
    if factor > 1.0:
        laws = [law.time_scaled(factor) for law in laws]
        timing, t = _timing(paths, laws), t * factor
        trajectory = trajectory.time_scaled(factor)
    for attempt in range(MAX_STRETCH_ITERATIONS + 1):
        try:
            check_limits(trajectory, joint_limits)
            break
        except LimitViolationError:
            if not scale_infeasible_timing or attempt == MAX_STRETCH_ITERATIONS:
                raise
        # Slowing every time law by the factor slows the joints by exactly it: each sample
        # keeps its pose and joints, at the factor times its time, with its joint rates
        # divided by the factor (its accelerations by its square). The Hermite pieces are
        # the same curves in joint space, so the path deviation stays what it was, and the
        # IK is not solved again.
        factor = required_time_scale(trajectory, joint_limits) * 1.001
        laws = [law.time_scaled(factor) for law in laws]
        timing, t = _timing(paths, laws), t * factor
        trajectory = trajectory.time_scaled(factor)
    return _result(chain, trajectory, timing, t, positions, paths)


def _chain_limits(chain):
    """
    Return the chain's (URDF) joint velocity limits as core :class:`Limits`.

    A joint without a finite limit (a continuous joint without ``<limit>``) is unlimited:
    inf in ``max_velocity`` (every check divides by the limit, so it never binds there),
    while the other joints keep theirs. No joint with a limit: no velocity limit at all.
    """
    if chain.velocity_limits is None:
        return Limits()
    velocities = np.asarray(chain.velocity_limits, float)
    if not np.isfinite(velocities).any():
        return Limits()
    if np.isfinite(velocities).all():
        return Limits.create(chain.joint_names, max_velocity=velocities)
    return Limits(max_velocity=np.where(np.isfinite(velocities), velocities, np.inf))


def _singularity_threshold(value):
    """Return the validated singularity threshold: a finite number >= 0 (0: no check)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise InvalidInputError(
            f'singularity_threshold is {value!r}: must be a number >= 0 (the smallest '
            'singular value of the Jacobian allowed)')
    value = float(value)
    if not np.isfinite(value) or value < 0:
        raise InvalidInputError(
            f'singularity_threshold is {value}: must be finite and >= 0 (a negative or NaN '
            'threshold would disable the singularity check)')
    return value


def _timing(paths, laws):
    """Return the :class:`Timing` of the motions ``paths`` timed by ``laws``, one after another."""
    return Timing(paths, laws, np.concatenate([[0.0], np.cumsum(
        [law.duration for law in laws])]))


def segment_end_times(timing, iterations=64):
    r"""
    (K,) time at which the path parameter reaches the end of each of the K segments.

    Motion ``g`` starts at :math:`T_g` (``timing.offsets``) and its segment ``k`` ends at
    :math:`\sigma_{k+1}` (``path.breaks``); with :math:`s_g(t)` non-decreasing, the time is

    .. math:: t_k = T_g + \min\{\tau : s_g(\tau) \ge \sigma_{k+1}\}

    found by bisection (an unblended end, where a motion stops, is exactly :math:`T_{g+1}`).
    At a blended corner the tool does not pass the pose itself but, at :math:`t_k`, is within
    the blend radius of it (:mod:`.paths`).
    """
    times = []
    for path, law, offset, end in zip(timing.paths, timing.laws, timing.offsets[:-1],
                                      timing.offsets[1:]):
        times.extend(offset + reach_times(law, path.breaks[1:-1], iterations))
        times.append(end)
    return np.array(times, dtype=float)


def _result(chain, trajectory, timing, t, path_positions, paths):
    tips = chain.forward(trajectory(t))
    fine = np.sort(np.concatenate([t, 0.5 * (t[1:] + t[:-1])]))
    desired_positions, desired_rotations, _, _ = timing.states(fine)
    actual = chain.forward(trajectory(fine))
    position_deviation = np.linalg.norm(actual[:, :3, 3] - desired_positions, axis=1)
    orientation_deviation = orientation_error(quaternion(actual[:, :3, :3]),
                                              quaternion(desired_rotations))
    return CartesianResult(
        trajectory=trajectory, t=t, tip_positions=tips[:, :3, 3],
        tip_orientations=continuous_quaternions(quaternion(tips[:, :3, :3])),
        max_position_deviation=float(position_deviation.max()),
        max_orientation_deviation=float(orientation_deviation.max()),
        path_positions=path_positions, path_length=float(sum(p.length for p in paths)),
        pose_times=segment_end_times(timing))


def plan_cartesian_goal(chain, start_positions, poses, *, cartesian_limits, joint_limits=None,
                        period_s=0.01, blend_radius=0.0, time_law='quintic',
                        scale_infeasible_timing=False, resuming=False, **options):
    """
    LIN sequence from the start pose (FK of ``start_positions``) through ``poses``.

    :param poses: list of ``(position (3,), quaternion (4,) x y z w)``.
    :param blend_radius: m, the same for every inner corner (0: stop at each pose).
    :param resuming: the start is where a paused goal came to rest, ``poses`` what remained
        of it (:func:`_resumed_segments`): a first pose already reached is skipped, a first
        corner too close to blend is not blended, and the time laws are stretched when the
        joints break a limit (as with ``scale_infeasible_timing``): the pause left a shorter
        first LIN, whose time law, sized by the Cartesian limits, asks more joint jerk.
    :returns: :class:`CartesianResult`; ``trajectory`` starts at rest at ``start_positions``;
        ``pose_times`` (len(poses),), a skipped pose's is 0.
    Further keywords go to :func:`plan_cartesian_path`.
    """
    if poses is None or len(poses) == 0:
        raise InvalidInputError('poses is empty: give at least one pose to move to')
    segments = []
    for k, item in enumerate(poses):
        if not hasattr(item, '__len__') or isinstance(item, (str, bytes)) or len(item) != 2:
            raise InvalidInputError(f'poses[{k}] must be (position, orientation), got {item!r}')
        segments.append({'type': 'line', 'position': item[0], 'orientation': item[1],
                         'blend_radius': blend_radius if k < len(poses) - 1 else 0.0})
    return plan_cartesian_segments(
        chain, start_positions, segments, cartesian_limits=cartesian_limits,
        joint_limits=joint_limits, period_s=period_s, time_law=time_law,
        scale_infeasible_timing=scale_infeasible_timing, resuming=resuming, **options)


def plan_cartesian_segments(chain, start_positions, segments, *, cartesian_limits,
                            joint_limits=None, period_s=0.01, time_law='quintic',
                            scale_infeasible_timing=False, resuming=False, **options):
    """
    Plan a Cartesian path through segment specs, optionally resuming a paused goal.

    :func:`plan_cartesian_path` through the segment specs of :func:`build_paths`, and, with
    ``resuming``, from where a paused goal came to rest through the segments it had left (as
    :func:`plan_cartesian_goal`: a first pose already reached is skipped, a first corner too
    close to blend is not blended, the time laws are stretched to the joint limits).

    The first remaining segment of a resume starts at the held pose: a line goes from there to
    its end pose; a circle the pause interrupted is refused (InvalidInputError): its arc does
    not pass through the held pose, so it cannot be continued from it (one whose start the
    tool holds, its previous pose reached, is planned as given). ``pose_times`` has one entry per
    segment (a skipped one's is 0).
    """
    if not segments:
        raise InvalidInputError('segments is empty: give at least one pose to move to')
    segments = [dict(spec) for spec in segments]
    for spec in segments:
        spec.setdefault('orientation', None)
        spec['blend_radius'] = spec.get('blend_radius') or 0.0
    skipped = 0
    if resuming:
        count = len(segments)
        segments, skipped = _resumed_segments(chain, start_positions, segments,
                                              cartesian_limits, options.get('track_orientation'))
        if not segments:
            return _holding(chain, start_positions, count, period_s, time_law)
        if not skipped and segments[0].get('type', 'line') != 'line':
            raise InvalidInputError(
                f'segments[{skipped}] is a circle and the pause came to rest on it, off its '
                'arc: a circle is not resumed from there; stop and send the goal again (it '
                'starts from here)')
    result = plan_cartesian_path(chain, start_positions, segments,
                                 cartesian_limits=cartesian_limits, joint_limits=joint_limits,
                                 period_s=period_s, time_law=time_law,
                                 scale_infeasible_timing=scale_infeasible_timing or resuming,
                                 **options)
    if skipped:
        result = replace(result, pose_times=np.r_[np.zeros(skipped), result.pose_times])
    return result


def _resumed_segments(chain, start_positions, segments, cartesian_limits, track_orientation):
    r"""
    Return the LIN specs of a resume from the held pose and how many were skipped.

    The LIN specs of a resume from the held pose :math:`T_h = FK(q_h)`, and how many of the
    first were skipped (0 or 1).

    A pause brakes in joint space, so the tool comes to rest near the path, possibly right at
    the next pose: within :data:`REACHED_TOLERANCE` (m, and rad when the orientation is
    followed) it is skipped, not planned as a LIN of (almost) zero length. The first LIN then
    has the path length :math:`S_0 = \max(\ell_0, c\,\theta_0)` (:mod:`.paths`); when it is
    shorter than the blend radius (a pause inside a blend zone) its corner's window does not
    fit on it, so that corner is not blended: the tool stops at the pose, then goes on.
    """
    q_held = chain.check_positions(start_positions)
    held = chain.forward(q_held) if q_held.ndim == 1 else None
    if held is None:
        return segments, 0  # plan_cartesian_path names the bad shape
    if track_orientation is None:
        track_orientation = chain.n_joints >= 6
    limits = cartesian_limit_values(cartesian_limits)
    rotation_scale = limits['max_linear_velocity'] / limits['max_angular_velocity']
    segments = [dict(spec) for spec in segments]
    skipped = 0
    for attempt in range(2):
        first = segments[0]
        position = _vector(first['position'], f'poses[{skipped}].position')
        rotation = held[:3, :3] if first['orientation'] is None else rotation_matrix(
            unit_quaternion(first['orientation'], f'poses[{skipped}].orientation'))
        distance = float(np.linalg.norm(position - held[:3, 3]))
        angle = axis_angle(held[:3, :3].T @ rotation)[1]
        if attempt == 0 and distance < REACHED_TOLERANCE and (
                not track_orientation or angle < REACHED_TOLERANCE):
            skipped, segments = 1, segments[1:]
            if not segments:
                return segments, skipped
            continue
        if max(distance, rotation_scale * angle) < first['blend_radius']:
            first['blend_radius'] = 0.0
        return segments, skipped


def _holding(chain, start_positions, count, period_s, time_law):
    """Return the result of a resume with nothing left to do: one period at rest at the start."""
    q = chain.check_positions(start_positions)
    zeros = np.zeros((2, chain.n_joints))
    trajectory = Trajectory.from_hermite([0.0, period_s], [q, q], zeros, zeros,
                                         joint_names=chain.joint_names,
                                         method=f'cartesian/{time_law}')
    tip = chain.forward(q)
    return CartesianResult(
        trajectory=trajectory, t=np.array([0.0, period_s]),
        tip_positions=np.tile(tip[:3, 3], (2, 1)),
        tip_orientations=np.tile(quaternion(tip[:3, :3]), (2, 1)),
        max_position_deviation=0.0, max_orientation_deviation=0.0,
        path_positions=np.tile(tip[:3, 3], (2, 1)), path_length=0.0,
        pose_times=np.zeros(count))


__all__ = ['CartesianResult', 'plan_cartesian_goal', 'plan_cartesian_path',
           'plan_cartesian_segments', 'build_paths', 'segment_end_times']
