r"""
Multi-segment cubic and quintic splines through waypoints (methods ``cubic``, ``quintic``).

Each segment k is a Hermite polynomial in the local time :math:`\tau = t - t_k` matching the
positions and the via velocities (cubic, Spong eq. 5.9, C1) or velocities and accelerations
(quintic, Craig eq. 7.19, C2) at both ends; the via values come from the ``via_velocity``
strategy (:mod:`traj_node.core.via_velocities`).

Timing. With waypoint times they are honoured (the planner checks the limits afterwards).
Without, each segment gets the shortest rest-to-rest duration that meets the limits for its
slowest joint, so all joints start and stop together (synchronisation). With
:math:`D = |q_{k+1} - q_k|` the rest-to-rest peaks of a segment of duration T are (Spong
§5.5, Niku §7):

=========  ===================  ==========================  ==============
profile    peak velocity        peak acceleration           peak jerk
=========  ===================  ==========================  ==============
cubic      :math:`3D / (2T)`    :math:`6D / T^2`            :math:`12D/T^3`
quintic    :math:`15D / (8T)`   :math:`10D / (\sqrt3 T^2)`  :math:`60D/T^3`
=========  ===================  ==========================  ==============

Non-zero via velocities change the peaks (up or down), so the plan is then measured exactly
and all durations are scaled uniformly to the shortest scale found that meets every limit
(one step for the ``zero``, ``heuristic`` and ``continuous`` strategies with the ends at rest,
whose whole plan scales with the timing; bracketing and bisection with given velocities; a
scan in steps of 1 % with given accelerations, see :func:`retime_to_limits`).
Only the slowest segment then touches a limit: a uniform scale keeps the duration ratios of
the rest-to-rest estimate.

A waypoint equal to the previous one for every joint cannot be timed from limits (the segment
would last 0 s): without times that is an InvalidInputError naming both waypoints.
"""

import numpy as np

from .errors import InfeasibleError, InvalidInputError
from .limits import extrema, ORDER, RELATIVE_TOLERANCE
from .methods.cubic import SplineOptions
from .polynomials import (
    CUBIC_MAP,
    CUBIC_POWERS,
    hermite_batched,
    hermite_coefficients,
    PEAK_FACTORS,
    QUINTIC_MAP,
    QUINTIC_POWERS,
)
from .request import MAX_MAGNITUDE
from .trajectory import Trajectory
from .via_velocities import strategy_option, via_states

MAX_BRACKET_STEPS = 40
BISECTION_TOLERANCE = 1e-6
# Scaling a hair beyond the exact factor so rounding cannot leave a plan just over a limit.
RETIME_MARGIN = 1 + 1e-9
# The scan of retime_to_limits: scales of the rest-to-rest timing in steps of this ratio (a
# feasible window narrower than one step may be missed) ...
RETIME_SCAN_STEP = 1.01
# ... up to this multiple of it (or a plan of MAX_MAGNITUDE seconds) ...
RETIME_SCAN_MAX_SCALE = 1e3
# ... screened at this many instants per segment before the exact check, with this slack
# for the rounding of the two evaluations.
SCAN_SAMPLES = 16
SCREEN_SLACK = 1e-9


def plan_cubic(request):
    """Cubic segments (C1) through every waypoint; via velocities by ``via_velocity``."""
    return _plan_spline(request, quintic=False)


def plan_quintic(request):
    """Quintic segments (C2 when the via accelerations are continuous) through every waypoint."""
    return _plan_spline(request, quintic=True)


def spline_coefficients(times, positions, velocities, accelerations=None):
    """(N - 1, n, 4) cubic or (N - 1, n, 6) quintic Hermite coefficients, all segments at once."""
    h = (times[1:] - times[:-1])[:, None]
    if positions.shape == velocities.shape and (
            accelerations is None or accelerations.shape == positions.shape):
        # The request's arrays: (N, n) floats already, straight to the batched product,
        # the boundary values stacked as (p0, v0, [a0,] delta, v1[, a1]) per segment.
        if accelerations is None:
            states, matrix, powers = [positions, velocities], CUBIC_MAP, CUBIC_POWERS
        else:
            states = [positions, velocities, accelerations]
            matrix, powers = QUINTIC_MAP, QUINTIC_POWERS
        states = np.array(states)
        values = np.concatenate([states[:, :-1], states[:, 1:]])
        values[len(states)] -= positions[:-1]       # p1 -> delta = p1 - p0
        return hermite_batched(h, values, matrix, powers)
    if accelerations is None:
        return hermite_coefficients(h, positions[:-1], velocities[:-1], positions[1:],
                                    velocities[1:])
    return hermite_coefficients(h, positions[:-1], velocities[:-1], positions[1:],
                                velocities[1:], accelerations[:-1], accelerations[1:])


def rest_to_rest_durations(positions, limits, profile):
    """
    (N - 1,) shortest per-segment durations meeting the limits, the slowest joint deciding.

    ``positions`` (N, n); ``profile`` "cubic" or "quintic". The velocity bound is taken in the
    direction of travel (asymmetric limits); the acceleration of a rest-to-rest profile takes
    both signs, so the tighter of the two acceleration bounds applies.
    """
    velocity_factor, acceleration_factor, jerk_factor = PEAK_FACTORS[profile]
    delta = np.diff(positions, axis=0)
    distance = np.abs(delta)
    speed = np.where(delta >= 0, limits.max_velocity, -limits.lower_velocity())
    acceleration = np.minimum(limits.max_acceleration, -limits.lower_acceleration())
    durations = np.maximum(velocity_factor * distance / speed,
                           np.sqrt(acceleration_factor * distance / acceleration))
    if limits.max_jerk is not None:
        durations = np.maximum(durations, np.cbrt(jerk_factor * distance / limits.max_jerk))
    return durations.max(axis=1)


def _reject_accelerations(request):
    """Reject waypoint accelerations, which a cubic cannot honour, rather than drop them."""
    for k, waypoint in enumerate(request.waypoints):
        if waypoint.accelerations is not None and np.any(waypoint.accelerations != 0):
            raise InvalidInputError(
                f'waypoints[{k}].accelerations is {waypoint.accelerations.tolist()}: method '
                "'cubic' cannot honour accelerations (use 'quintic')"
            )


def _check_fixed_states(request, velocities, accelerations):
    """Auto-timing cannot slow a velocity the request fixes: reject one beyond the limits."""
    limits = request.limits
    checks = [('velocities', velocities, limits.lower_velocity(), limits.max_velocity)]
    if accelerations is not None:
        checks.append(('accelerations', accelerations, limits.lower_acceleration(),
                       limits.max_acceleration))
    for field, values, lower, upper in checks:
        bad = (values < lower * (1 + 1e-12)) | (values > upper * (1 + 1e-12))
        if bad.any():
            k, j = (int(i) for i in np.argwhere(bad)[0])
            raise InfeasibleError(
                f"waypoints[{k}].{field} of joint '{request.joint_names[j]}' is "
                f'{values[k, j]:.6g}: outside the limits [{lower[j]:.6g}, {upper[j]:.6g}]'
            )


def _auto_times(request, profile):
    """(N,) waypoint times from the limits (start at the first waypoint's time, or 0)."""
    request.limits.require('max_velocity', 'max_acceleration', method=request.method)
    durations = rest_to_rest_durations(request.positions, request.limits, profile)
    if (durations <= 0).any():
        k = int(np.argmax(durations <= 0)) + 1
        raise InvalidInputError(
            f'waypoints[{k}].positions equal waypoints[{k - 1}].positions for every joint: '
            'a zero-length segment cannot be timed from limits (remove the duplicate or give '
            'waypoint times)'
        )
    start = request.waypoints[0].time or 0.0
    return start + np.concatenate([[0.0], np.cumsum(durations)])


def _plan_spline(request, *, quintic):
    SplineOptions.parse(request)
    request.require_waypoints(2)
    if not quintic:
        _reject_accelerations(request)
    profile = 'quintic' if quintic else 'cubic'
    positions = request.positions

    def build(times):
        velocities, accelerations = via_states(request, times, with_accelerations=quintic)
        coefficients = spline_coefficients(times, positions, velocities, accelerations)
        # The request checked the names and times: only the coefficients are checked here.
        return Trajectory._from_checked(times, coefficients, request.joint_names,
                                        method=request.method, waypoint_times=times)

    times = request.times
    if times is not None:
        return build(times)
    times = _auto_times(request, profile)
    # Only the end states and 'given' vias are fixed; computed vias scale with the timing.
    fixed_velocities = request.velocities(0.0)
    fixed_accelerations = request.accelerations(0.0) if quintic else None
    _check_fixed_states(request, fixed_velocities, fixed_accelerations)
    fixed_acceleration = fixed_accelerations is not None and fixed_accelerations.any()
    scales_exactly = (strategy_option(request) != 'given' and not fixed_velocities.any()
                      and not fixed_acceleration)
    return retime_to_limits(build, times, request.limits, request.method,
                            scales_exactly=scales_exactly, monotone=not fixed_acceleration,
                            lowest_scale=shortest_scale(times, positions, request.limits))


def _usage_and_ratio(trajectory, limits):
    r"""
    Return ``(usage, ratio)``: the plan's limit usage and its largest peak / limit ratio.

    The usage is the uniform time scale s at which the plan would just touch its tightest
    limit,

    .. math:: s = \max_{\text{quantity}, j} (|\text{peak}_j| / \text{limit}_j)^{1/r}

    with r = 1, 2, 3 for velocity, acceleration, jerk (a uniform stretch by s divides the
    r-th derivative by :math:`s^r`); below 1 the plan is slower than it needs to be.
    The plan meets its limits exactly when the ratio itself is at most 1 +
    RELATIVE_TOLERANCE, the planner's check; the usage (a root of a ratio) would pass an
    acceleration ratio of up to 1 + 2 RELATIVE_TOLERANCE.
    """
    usage = worst = 0.0
    for quantity, lower, upper in _limit_bounds(limits):
        lows, _, highs, _ = extrema(trajectory, quantity)
        ratio = np.maximum(highs / upper, lows / lower).max()
        worst = max(worst, ratio)
        usage = max(usage, ratio ** (1.0 / ORDER[quantity]))
    return usage, worst


def _limit_bounds(limits):
    """(quantity, lower, upper) of every limited quantity of velocity, acceleration, jerk."""
    return [(quantity, lower, upper) for quantity, lower, upper in (
        ('velocity', limits.lower_velocity(), limits.max_velocity),
        ('acceleration', limits.lower_acceleration(), limits.max_acceleration),
        ('jerk', None if limits.max_jerk is None else -limits.max_jerk, limits.max_jerk))
        if upper is not None]


def _sampled_ratio(trajectory, limits):
    r"""
    Return the largest peak / limit ratio at SCAN_SAMPLES evenly spaced instants per segment.

    A sampled value is never beyond the exact extremum, so a plan this rejects (a ratio above
    1 + RELATIVE_TOLERANCE, beyond the rounding of SCREEN_SLACK) is rejected by the exact
    check too. One matrix product for all segments, joints and orders: in the normalised
    time :math:`u = \tau / h` the r-th derivative is
    :math:`h^{-r} \sum_k c_k h^k \, k! / (k - r)! \, u^{k - r}`.
    """
    coefficients = trajectory.coefficients
    width = coefficients.shape[2]
    h = np.diff(trajectory.breaks)
    normalised = coefficients * (h[:, None] ** np.arange(width))[:, None, :]
    values = normalised @ _sample_basis(width)              # (K, n, 3 * SCAN_SAMPLES)
    worst = 0.0
    for quantity, lower, upper in _limit_bounds(limits):
        order = ORDER[quantity]
        part = values[:, :, (order - 1) * SCAN_SAMPLES:order * SCAN_SAMPLES]
        part = part / (h**order)[:, None, None]
        worst = max(worst, (part / upper[:, None]).max(), (part / lower[:, None]).max())
    return worst


_SAMPLE_BASES = {}


def _sample_basis(width):
    """(width, 3 SCAN_SAMPLES) values of d^r u^k / du^r, r = 1, 2, 3, at the sample instants."""
    found = _SAMPLE_BASES.get(width)
    if found is None:
        u = np.linspace(0.0, 1.0, SCAN_SAMPLES)
        k = np.arange(width)[:, None]
        blocks = []
        for order in (1, 2, 3):
            factor = np.ones((width, 1))
            for i in range(order):
                factor = factor * (k - i)
            blocks.append(factor * u ** np.maximum(k - order, 0))  # factor 0 where k < r
        found = _SAMPLE_BASES[width] = np.concatenate(blocks, axis=1)
    return found


def shortest_scale(times, positions, limits):
    """
    Return a scale of ``times`` below which no plan through ``positions`` meets the limits.

    A segment of duration T moves each joint by at most T times its velocity bound in the
    direction of travel, so its duration is at least the largest |Δq| / bound: the scale
    must give every segment at least that.
    """
    delta = np.diff(positions, axis=0)
    speed = np.where(delta >= 0, limits.max_velocity, -limits.lower_velocity())
    with np.errstate(divide='ignore', invalid='ignore'):  # a zero bound: no scale suffices
        needed = np.where(delta == 0, 0.0, np.abs(delta) / speed).max(axis=1)
    return float((needed / np.diff(times)).max())


def retime_to_limits(build, times, limits, method, *, scales_exactly, monotone=True,
                     lowest_scale=None):
    """
    ``build(times')`` for the smallest uniform stretch s of ``times`` found to meet the limits.

    When the whole plan scales with the timing (via velocities computed from it, ends at
    rest), one step of the usage of :func:`_usage_and_ratio` is exact. With fixed velocities only
    (``monotone``) a peak changes more slowly than the estimate — a term like :math:`v_0 / T`
    in the acceleration scales as 1/s, not 1/s² — so s is bracketed between a failing and a
    passing stretch (stepping by :math:`u^3`, u the usage) and bisected to a relative 1e-6,
    assuming that slower does not fail again.

    With fixed accelerations (not ``monotone``), or when that bracket does not close within
    MAX_BRACKET_STEPS steps short of a plan of MAX_MAGNITUDE seconds, feasibility need not be
    monotone in s (a fixed start acceleration makes the velocity grow with the duration, and
    the terms of a peak may cancel at some scales only): s is scanned upward from
    ``lowest_scale`` (see :func:`shortest_scale`) to RETIME_SCAN_MAX_SCALE in steps of
    RETIME_SCAN_STEP, and the first window that meets the limits is bisected to its lower
    edge. A window narrower than one step may be missed.
    Raises InfeasibleError, naming the scanned range, when no scanned scale meets the limits.
    A timing that must last more than MAX_MAGNITUDE seconds is returned as it is, for the
    planner to reject naming its duration. A plan is accepted only when its largest peak /
    limit ratio is within the planner's own tolerance, so the planner's check passes it.
    """
    start, span = times[0], times - times[0]
    # No search beyond a plan of MAX_MAGNITUDE seconds (whose samples lose all precision).
    too_long = MAX_MAGNITUDE / span[-1]
    largest = min(RETIME_SCAN_MAX_SCALE, too_long)

    def build_at(scale):
        return build(start + span * scale)

    def judge(trajectory):
        """Return (the plan's usage, whether it meets the limits)."""
        usage, ratio = _usage_and_ratio(trajectory, limits)
        return usage, ratio <= 1.0 + RELATIVE_TOLERANCE

    def attempt(scale):
        """(plan, its usage, whether it meets the limits) at stretch ``scale``."""
        trajectory = build_at(scale)
        return (trajectory, *judge(trajectory))

    if monotone:
        found = _bracketed(build_at, attempt, scales_exactly, too_long)
        if found is not None:
            return found
    if lowest_scale is None or not 0.0 < lowest_scale < np.inf:
        lowest_scale = largest / RETIME_SCAN_MAX_SCALE
    if lowest_scale >= too_long:
        return build_at(lowest_scale)
    return _scanned(build_at, judge, attempt, limits, method, lowest_scale, largest)


def _bracketed(build_at, attempt, scales_exactly, too_long):
    """
    Retime by bracketing and bisection (:func:`retime_to_limits`); None if it fails.

    A scale from ``too_long`` on gives a plan longer than MAX_MAGNITUDE seconds: the one
    step of the estimate may return it, the bracket stops before it.
    """
    high = attempt(1.0)[1] * RETIME_MARGIN
    if not np.isfinite(high) or high <= 0.0:
        return None
    if high >= too_long:
        return build_at(high)
    passing, usage, passes = attempt(high)
    if passes and scales_exactly:
        return passing
    low = None  # the largest stretch known to fail
    for _ in range(MAX_BRACKET_STEPS):
        if passes and low is not None:
            break
        if passes:  # look below for a failing stretch
            scale = high * min(max(usage, 0.5), 1.0) ** 3 / (1 + BISECTION_TOLERANCE)
            candidate, candidate_usage, candidate_passes = attempt(scale)
            if not candidate_passes:
                low = scale
                break
            high, passing, usage = scale, candidate, candidate_usage
        else:       # look above for a passing stretch, short of ``too_long``
            if not np.isfinite(usage):
                return None
            low, high = high, high * min(usage, 1e3) ** 3 * RETIME_MARGIN
            if high >= too_long:
                return None
            passing, usage, passes = attempt(high)
    else:
        return None
    return _bisected(attempt, low, high, passing)


def _scanned(build_at, judge, attempt, limits, method, lowest, largest):
    """
    Retime by a scan from ``lowest`` upward, then bisection (:func:`retime_to_limits`).

    Each scanned plan is built once and judged as built (``judge``); the bisection builds
    its own (``attempt``).
    """
    steps = int(np.ceil(np.log(largest / lowest) / np.log(RETIME_SCAN_STEP)))
    previous = None  # the last scanned scale, which failed
    for k in range(steps + 1):
        scale = min(lowest * RETIME_SCAN_STEP ** k, largest)
        trajectory = build_at(scale)
        # The screen first (exact extrema only where the samples pass).
        if _sampled_ratio(trajectory, limits) <= 1.0 + RELATIVE_TOLERANCE + SCREEN_SLACK:
            if judge(trajectory)[1]:
                break
        previous = scale
    else:
        raise InfeasibleError(
            f"method '{method}' found no timing within the limits: every uniform scale of "
            f'the rest-to-rest timing from {lowest:.3g} to {largest:.3g} (in steps of '
            f'{RETIME_SCAN_STEP - 1:.0%}) breaks one; the fixed waypoint velocities/'
            'accelerations leave no room (relax the limits or give waypoint times)'
        )
    if previous is None:
        return trajectory
    return _bisected(attempt, previous, scale, trajectory)


def _bisected(attempt, low, high, passing):
    """
    Bisect (geometrically) between a failing scale ``low`` and a passing ``high``.

    ``passing`` is the plan at ``high``; returns the plan at the passing end once the two are
    within 2 BISECTION_TOLERANCE of each other.
    """
    while high / low > 1 + 2 * BISECTION_TOLERANCE:
        middle = np.sqrt(low * high)
        trajectory, _, passes = attempt(middle)
        if passes:
            high, passing = middle, trajectory
        else:
            low = middle
    return passing
