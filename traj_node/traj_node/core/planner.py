r"""
One entry point for every joint-space method: ``plan(request) -> Trajectory``.

Methods are looked up by name in the registry of :mod:`traj_node.core.methods` (one module
per method; each imports its implementation when it first plans, so that e.g. toppra is only
loaded when ``topp`` is asked for). An unknown method name is rejected, never replaced by a
default.

Every method function takes a validated :class:`PlanRequest` and returns a
:class:`Trajectory`. After it returns, :func:`plan` checks the result exactly against the
request's limits; on a violation it raises :class:`LimitViolationError`, or with
``stretch=True`` re-plans with all waypoint times scaled by a uniform factor that meets them.

Stretching has two paths. The fast one: the plan exists but breaks a limit by a ratio r, so
a uniform time scale :math:`s = \max(r_v, \sqrt{r_a}, \sqrt[3]{r_j})` meets it
(velocity scales by 1/s, acceleration by 1/s², jerk by 1/s³); re-planning keeps given
waypoint velocities and a blend acceleration taken from the limits, so the profile does not
scale exactly: a few iterations may be needed to pass, and the passing factor may overshoot.
So the plan just below it (by :data:`STRETCH_RELATIVE_TOLERANCE`) is tried: when it fails
the factor is returned (the exact, rest-to-rest case: one extra plan), else the factor is
bisected down to the last one that failed. When no iteration passes, the scales between 1
and the last factor are scanned in steps of :data:`STRETCH_SCAN_STEP` and the first passing
one is bisected down. The robust path: the method itself raises :class:`InfeasibleError`
because the given times are too short (``lspb`` checks :math:`|a| \ge 4|\Delta q| / t_f^2`
before planning, Mittal eq. 7.21): the scale is bracketed by doubling, then bisected to
:data:`STRETCH_RELATIVE_TOLERANCE`.

The factor returned passes the exact check and one less than a relative
STRETCH_RELATIVE_TOLERANCE below it failed: the smallest feasible factor when feasibility is
monotone in the bracket searched, otherwise a lower boundary of the feasible factors below the
first feasible one found (a feasible window narrower than a scan step, or between two
doublings, may be missed).
"""

import math

import numpy as np

from .errors import InfeasibleError, InvalidInputError, LimitViolationError
from .limits import check_limits, required_time_scale
from .methods import get_method
from .request import MAX_MAGNITUDE, PlanRequest, Waypoint

MAX_STRETCH_ITERATIONS = 8
# Robust stretch: at most this many doublings of the time scale to find a feasible one ...
MAX_STRETCH_DOUBLINGS = 30
# ... then bisection until the bracket is this narrow relative to the feasible end.
STRETCH_RELATIVE_TOLERANCE = 1e-6
# When no fast-path factor passes, the scales below the last one tried are scanned in steps of
# this ratio (a feasible window narrower than one step may be missed), in at most this many
# plans (a wider range in correspondingly wider steps).
STRETCH_SCAN_STEP = 1.01
MAX_STRETCH_SCAN_STEPS = 400


def _bounded(function, name):
    """
    Wrap a method's ``function`` so that what it returns and raises stays within bounds.

    A plan longer than :data:`MAX_MAGNITUDE` seconds (limits far too small for the motion,
    whose samples would be NaN) and an arithmetic overflow (values or limits too extreme for
    double precision) raise InfeasibleError naming the method instead.
    """
    def bounded(request):
        try:
            with np.errstate(over='raise', divide='raise', invalid='raise'):
                trajectory = function(request)
        except (OverflowError, ZeroDivisionError, FloatingPointError) as error:
            raise InfeasibleError(
                f"method '{name}' failed in its arithmetic ({type(error).__name__}: {error}): "
                'a value or limit of the request is too extreme for double precision'
            ) from None
        except np.linalg.LinAlgError as error:
            raise InfeasibleError(
                f"method '{name}' failed in its linear algebra ({error}): waypoint times or "
                'values too extreme for double precision (times far too close together?)'
            ) from None
        duration = trajectory.duration
        if not duration <= MAX_MAGNITUDE:
            raise InfeasibleError(
                f"method '{name}' planned a motion of {duration:.3g} s: more than "
                f'{MAX_MAGNITUDE:.0e} s (a limit far too small for the motion, or waypoint '
                'times too far apart?)')
        return trajectory

    return bounded


def _span(request):
    """Return the time (s) from ``request``'s first waypoint to its last."""
    return request.waypoints[-1].time - request.waypoints[0].time


def _too_long(request, factor):
    """
    Return the InfeasibleError of scaling ``request``'s times by ``factor``, or None.

    A scale is refused when the stretched motion would last more than :data:`MAX_MAGNITUDE`
    seconds (or the scale is not finite), as a method's plan that long is.
    """
    span = _span(request) * factor
    if math.isfinite(span) and span <= MAX_MAGNITUDE:
        return None
    return InfeasibleError(
        f'stretch: meeting the limits needs every waypoint time scaled by {factor:.3g}, a '
        f'motion of {span:.3g} s: more than {MAX_MAGNITUDE:.0e} s (a limit far too small for '
        'the motion?)')


def _with_scaled_times(request, factor):
    too_long = _too_long(request, factor)
    if too_long is not None:
        raise too_long
    t0 = request.waypoints[0].time
    waypoints = tuple(
        Waypoint(w.positions, w.velocities, w.accelerations, t0 + (w.time - t0) * factor)
        for w in request.waypoints
    )
    return PlanRequest(request.method, request.joint_names, waypoints, request.limits,
                       request.options)


def _feasible_plan(function, request, factor):
    """Return the checked plan of ``request`` with times scaled by ``factor``, or None if none."""
    try:
        trajectory = function(_with_scaled_times(request, factor))
        check_limits(trajectory, request.limits)
    except InfeasibleError:  # includes LimitViolationError
        return None
    return trajectory


def _lower_edge(function, request, low, high, best):
    """
    Bisect between an infeasible scale ``low`` and a feasible ``high`` (plan ``best``).

    Returns the plan at the feasible end once the bracket is narrower than
    STRETCH_RELATIVE_TOLERANCE of it: a boundary of the feasible set in the bracket (the
    smallest feasible scale when feasibility is monotone there).
    """
    while high - low > STRETCH_RELATIVE_TOLERANCE * high:
        middle = 0.5 * (low + high)
        trajectory = _feasible_plan(function, request, middle)
        if trajectory is None:
            low = middle
        else:
            high, best = middle, trajectory
    return best


def _scanned_stretch(function, request, low, high):
    """
    Return the plan at the lower edge of the first feasible scale between ``low`` and ``high``.

    Both ends are known to fail. The scales between are tried in geometric steps of
    STRETCH_SCAN_STEP (at most MAX_STRETCH_SCAN_STEPS of them: a wider range in steps as
    much wider), and the first that passes is bisected down to the last that failed.
    Returns None when none passes.
    """
    steps = min(MAX_STRETCH_SCAN_STEPS,
                math.ceil(math.log(high / low) / math.log(STRETCH_SCAN_STEP)))
    ratio = (high / low) ** (1.0 / steps) if steps > 0 else 1.0
    previous = low
    for k in range(1, steps):
        scale = low * ratio ** k
        trajectory = _feasible_plan(function, request, scale)
        if trajectory is not None:
            return _lower_edge(function, request, previous, scale, trajectory)
        previous = scale
    return None


def _bisected_stretch(function, request, infeasible_factor, error, scanned=None):
    """
    Return the plan at the lowest feasible time scale found above ``infeasible_factor``.

    Doubles the scale until a plan exists and meets the limits (at most
    MAX_STRETCH_DOUBLINGS times, else raises InfeasibleError on ``error`` saying which
    scales were tried, ``scanned`` the description of those tried below), then bisects the
    last doubling's bracket.
    """
    low = infeasible_factor
    high = 2.0 * low
    best = _feasible_plan(function, request, high)
    doublings = 1
    while best is None:
        if doublings >= MAX_STRETCH_DOUBLINGS:
            tried = f'{scanned}, then ' if scanned else ''
            raise InfeasibleError(
                f'{error} (stretch: still infeasible with every waypoint time scaled by '
                f'{high:.6g}; scales from 1 to {high:.6g} tried: {tried}doubling from '
                f'{infeasible_factor:.6g})'
            ) from error
        low, high = high, 2.0 * high
        best = _feasible_plan(function, request, high)
        doublings += 1
    return _lower_edge(function, request, low, high, best)


def _stretched(function, request, trajectory):
    """
    Return the plan at the lowest uniform time scale found that meets the limits.

    ``trajectory``, the plan at scale 1, exists but breaks a velocity, acceleration or jerk
    limit. The fast path rescales by :func:`required_time_scale` until a plan passes (a few
    iterations when given waypoint velocities keep the profile from scaling exactly), then
    looks just below: when the plan at 1 / (1 + STRETCH_RELATIVE_TOLERANCE) of that factor
    fails, it is returned (rest-to-rest profiles scale exactly: one extra plan); else the
    factor overshot (e.g. a blend acceleration fixed by the limits, so the cruise speed falls
    faster than 1/s) and is bisected down to the last failing one. When no factor passes,
    the scales between 1 and the last one tried are scanned, then those above it doubled.
    """
    failing = factor = 1.0
    error = None
    for _ in range(MAX_STRETCH_ITERATIONS):
        factor = failing * required_time_scale(trajectory, request.limits) * (1 + 1e-9)
        if factor <= failing:  # only a position breaks its bound, which no scale changes
            factor = failing * (1 + STRETCH_RELATIVE_TOLERANCE)
        too_long = _too_long(request, factor)
        if too_long is not None:
            # Beyond the longest plan: search the scales up to the largest one allowed instead.
            error = too_long
            factor = min(factor, MAX_MAGNITUDE / _span(request))
            break
        try:
            trajectory = function(_with_scaled_times(request, factor))
            check_limits(trajectory, request.limits)
        except InfeasibleError as failure:  # includes LimitViolationError
            error = failure
            if not isinstance(failure, LimitViolationError) or failure.quantity == 'position':
                break  # no plan at this factor to measure: search around it instead
            failing = factor
            continue
        below = factor / (1 + STRETCH_RELATIVE_TOLERANCE)
        closer = _feasible_plan(function, request, below) if below > failing else None
        if closer is None:
            return trajectory
        return _lower_edge(function, request, failing, below, closer)
    found = _scanned_stretch(function, request, 1.0, factor)
    if found is not None:
        return found
    return _bisected_stretch(function, request, factor, error, f'scanned up to {factor:.6g}')


def plan(request, *, stretch=False):
    """
    Plan ``request`` (a :class:`PlanRequest` or its dict form) with its method.

    :param stretch: when the given waypoint times break a limit, slow the plan down to the
        shortest uniformly scaled timing that meets every limit instead of raising. This
        also applies when the method finds the given times too short (InfeasibleError).
    """
    if isinstance(request, dict):
        request = PlanRequest.from_dict(request)
    elif not isinstance(request, PlanRequest):
        raise InvalidInputError(
            f'request must be a PlanRequest or a mapping, got {type(request).__name__}')
    method = get_method(request.method)
    if method.capabilities.needs_times:
        request.require_times()
    if not method.capabilities.accepts_vias:
        request.require_waypoints(2, 2)
    function = _bounded(method.function, request.method)
    if stretch and request.limits.has_positions:
        # No time scale moves the start or the goal (every method passes through both) back
        # within its position bounds: said at once, not after a search over ever longer plans.
        # (Interior vias are not judged here: a blend may cut a corner beyond a bound.)
        for k in (0, len(request.waypoints) - 1):
            request.limits.check_positions(request.waypoints[k].positions, f'waypoints[{k}]',
                                           request.joint_names)
    try:
        trajectory = function(request)
    except InfeasibleError as error:
        # A method that finds the given times too short (a LimitViolationError it raises is
        # its own check, not a timing it refused): no plan to measure, so double the scale.
        if not stretch or request.times is None or isinstance(error, LimitViolationError):
            raise
        return _bisected_stretch(function, request, 1.0, error)
    try:
        check_limits(trajectory, request.limits)
    except LimitViolationError as violation:
        if not stretch or request.times is None or violation.quantity == 'position':
            raise  # (slowing down moves no position back within its bounds)
        return _stretched(function, request, trajectory)
    return trajectory
