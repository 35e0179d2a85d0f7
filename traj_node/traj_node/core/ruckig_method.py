"""
Method ``ruckig``: jerk-limited, time-optimal motion from any state to a target state.

The first waypoint is the current state (positions, and any velocities/accelerations); the
last is the target (positions, optional velocities/accelerations, default 0). Per-joint
``max_velocity``, ``max_acceleration`` and ``max_jerk`` are required; ``min_velocity`` and
``min_acceleration`` give asymmetric limits. Ruckig (Berscheid & Kröger, RSS 2021) finds,
per joint, the time-optimal seven-phase constant-jerk profile and synchronises the joints.

With more than two waypoints the motion is chained offline through the vias
(:mod:`ruckig_via`); ruckig's cloud-backed ``intermediate_positions`` is never used.

Options: :class:`traj_node.core.methods.ruckig.RuckigOptions` (declared with the method).

Waypoint times are not needed (the motion is time-optimal). When they are given they are
used as *minimum* durations: each segment lasts at least its time difference, so a waypoint
is passed no earlier than its time (later if the limits demand it).
"""

import threading

from .errors import InvalidInputError
from .methods.ruckig import RuckigOptions
from .ruckig_convert import (
    check_limits_for_ruckig,
    check_state,
    check_target,
    RuckigProblem,
    to_trajectory,
)


def ruckig_settings(request):
    """Return the checked ruckig options of ``request`` as keyword arguments of RuckigProblem."""
    return _settings(RuckigOptions.parse(request))


def _settings(options):
    """Return parsed :class:`RuckigOptions` as keyword arguments of RuckigProblem."""
    return {
        'synchronization': options.synchronization,
        'minimum_duration': options.minimum_duration,
        'control_period_s': options.control_period,
    }


# Per thread, the last problem built: (key, joint names, RuckigProblem).
_PROBLEMS = threading.local()


def _problem(names, bounds, settings, minimum):
    """
    Return a RuckigProblem for these joints, limits and settings.

    This thread's last one when they are the same: building one (ruckig's calculator, input
    and output objects, the limits set) costs about as much as ruckig's calculation, and a
    planner is usually asked again for the same joints and limits. Per thread, since every
    calculation overwrites the problem's input and output; keyed by the limit values
    themselves (their bytes), not by the objects holding them.
    """
    key = (settings['synchronization'], settings['control_period_s'], minimum,
           b''.join([bound.tobytes() for bound in bounds]))
    found = getattr(_PROBLEMS, 'last', None)
    if found is not None and found[0] == key and found[1] == names:
        return found[2]
    problem = RuckigProblem(names, bounds, minimum_duration=minimum, **settings)
    _PROBLEMS.last = (key, list(names), problem)
    return problem


def plan_ruckig(request):
    """Plan ``request`` with ruckig; see the module docstring. Returns a cubic Trajectory."""
    request.require_waypoints(2)
    names = request.joint_names
    bounds = check_limits_for_ruckig(request.limits, names)
    options = RuckigOptions.parse(request)
    settings = _settings(options)
    if len(request.waypoints) > 2:
        from .ruckig_via import plan_ruckig_via  # local: only via paths need the optimiser

        if settings['minimum_duration'] is not None:
            raise InvalidInputError(
                'options.minimum_duration applies to two-waypoint requests only: give '
                'waypoint times for per-segment minimum durations'
            )
        return plan_ruckig_via(request, bounds, settings, optimise=options.via_optimisation)
    for name in ('via_optimisation', 'via_time_budget'):
        if name in options.given:
            raise InvalidInputError(
                f'options.{name} applies to requests with more than two waypoints')
    first, last = request.waypoints
    checked = request.waypoints_checked
    start = check_state(first.positions, first.velocities, first.accelerations, names,
                        'waypoints[0]', checked=checked)
    target = check_target(last.positions, last.velocities, last.accelerations, bounds, names,
                          'waypoints[1]', checked=checked)
    minimum = settings.pop('minimum_duration')
    times = request.times
    if times is not None:
        minimum = max(minimum or 0.0, float(times[1] - times[0]))
    problem = _problem(names, bounds, settings, minimum)
    result = problem.calculate(start, target)
    start_time = 0.0 if times is None else float(times[0])
    return to_trajectory(result, names, method='ruckig', start_time=start_time,
                         limits=request.limits, screen=problem.screen())
