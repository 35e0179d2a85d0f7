r"""
One entry point for every joint-space method: ``plan(request) -> Trajectory``.

Methods are looked up by name in the registry of :mod:`traj_node.core.methods` (one module
per method; each imports its implementation when it first plans, so that e.g. toppra is only
loaded when ``topp`` is asked for). An unknown method name is rejected, never replaced by a
default.

Every method function takes a validated :class:`PlanRequest` and returns a
:class:`Trajectory`. After it returns, :func:`plan` checks the result exactly against the
request's limits; on a violation it raises :class:`LimitViolationError`, or with
``stretch=True`` re-plans with all waypoint times scaled by the smallest factor that meets them.

Stretching has two paths. The fast one: the plan exists but breaks a limit by a ratio r, so
a uniform time scale :math:`s = \max(r_v, \sqrt{r_a}, \sqrt[3]{r_j})` meets it
(velocity scales by 1/s, acceleration by 1/s², jerk by 1/s³); re-planning keeps given
waypoint velocities, so a few iterations may be needed. The robust one: the method itself
raises :class:`InfeasibleError` because the given times are too short (``lspb`` checks
:math:`|a| \ge 4|\Delta q| / t_f^2` before planning, Mittal eq. 7.21): the scale is
bracketed by doubling, then bisected to :data:`STRETCH_RELATIVE_TOLERANCE` for the
shortest scale whose plan exists and passes the exact limit check.
"""

from .errors import InfeasibleError, InvalidInputError, LimitViolationError
from .limits import check_limits, required_time_scale
from .methods import get_method
from .request import MAX_MAGNITUDE, PlanRequest, Waypoint

MAX_STRETCH_ITERATIONS = 8
# Robust stretch: at most this many doublings of the time scale to find a feasible one ...
MAX_STRETCH_DOUBLINGS = 30
# ... then bisection until the bracket is this narrow relative to the feasible end.
STRETCH_RELATIVE_TOLERANCE = 1e-6


def _bounded(function, name):
    """
    Wrap a method's ``function`` so that what it returns and raises stays within bounds.

    A plan longer than :data:`MAX_MAGNITUDE` seconds (limits far too small for the motion,
    whose samples would be NaN) and an arithmetic overflow (values or limits too extreme for
    double precision) raise InfeasibleError naming the method instead.
    """
    def bounded(request):
        try:
            trajectory = function(request)
        except (OverflowError, ZeroDivisionError) as error:
            raise InfeasibleError(
                f"method '{name}' failed in its arithmetic ({type(error).__name__}: {error}): "
                'a value or limit of the request is too extreme for double precision'
            ) from None
        duration = trajectory.duration
        if not duration <= MAX_MAGNITUDE:
            raise InfeasibleError(
                f"method '{name}' planned a motion of {duration:.3g} s: more than "
                f'{MAX_MAGNITUDE:.0e} s (a limit far too small for the motion, or waypoint '
                'times too far apart?)')
        return trajectory

    return bounded


def _with_scaled_times(request, factor):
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


def _bisected_stretch(function, request, infeasible_factor, error):
    """
    Return the plan at the shortest feasible time scale above ``infeasible_factor``.

    Doubles the scale until a plan exists and meets the limits (at most
    MAX_STRETCH_DOUBLINGS times, else re-raises ``error``), then bisects the bracket.
    """
    low = infeasible_factor
    high = 2.0 * low
    best = _feasible_plan(function, request, high)
    doublings = 1
    while best is None:
        if doublings >= MAX_STRETCH_DOUBLINGS:
            raise InfeasibleError(
                f'{error} (stretch: still infeasible with every waypoint time scaled by '
                f'{high:.6g})'
            ) from error
        low, high = high, 2.0 * high
        best = _feasible_plan(function, request, high)
        doublings += 1
    while high - low > STRETCH_RELATIVE_TOLERANCE * high:
        middle = 0.5 * (low + high)
        trajectory = _feasible_plan(function, request, middle)
        if trajectory is None:
            low = middle
        else:
            high, best = middle, trajectory
    return best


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
    original = request
    factor = 1.0
    try:
        trajectory = function(request)
        for _ in range(MAX_STRETCH_ITERATIONS):
            try:
                check_limits(trajectory, request.limits)
                return trajectory
            except LimitViolationError as violation:
                if not stretch or request.times is None or violation.quantity == 'position':
                    raise  # (slowing down moves no position back within its bounds)
            # Re-planning with scaled times keeps given waypoint velocities, so the profile
            # shape changes a little and one step may not suffice; rest-to-rest needs one.
            factor *= required_time_scale(trajectory, request.limits) * (1 + 1e-9)
            request = _with_scaled_times(original, factor)
            trajectory = function(request)
        check_limits(trajectory, request.limits)
        return trajectory
    except InfeasibleError as error:
        if not stretch or original.times is None:
            raise
        if isinstance(error, LimitViolationError) and factor == 1.0:
            raise  # the plan's own check, not a timing the method refused: nothing to bisect
        return _bisected_stretch(function, original, factor, error)
