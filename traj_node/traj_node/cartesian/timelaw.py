r"""
The time law on the path parameter: a 1-D profile :math:`s(t)` from 0 to the path length.

Mittal & Nagrath §7.3.4: once the path is a function of one parameter, the motion is planned
for that parameter alone, "by a cubic polynomial or a linear segment with parabolic blends" as
in joint space. Here the core planner does it: a one-joint :class:`PlanRequest` on ``s`` with
the path limits, planned by ``cubic``, ``quintic``, ``lspb`` or ``ruckig`` through
:func:`traj_node.core.plan`. The start may be in motion (``start_velocity`` > 0 along the path).

Polynomial laws (cubic/quintic) need a duration; the shortest rest-to-rest one follows from
the peak velocity and acceleration of the normalised profiles (Spong §5.5):

.. math:: \text{cubic: } \dot s_{max} = \tfrac{3}{2} \tfrac{S}{T}, \;
          \ddot s_{max} = 6 \tfrac{S}{T^2} \qquad
          \text{quintic: } \dot s_{max} = \tfrac{15}{8} \tfrac{S}{T}, \;
          \ddot s_{max} = \tfrac{10}{\sqrt 3} \tfrac{S}{T^2}, \;
          \dddot s_{max} = 60 \tfrac{S}{T^3}

With a moving start the core re-plans with stretched times until the limits hold.
"""

import numpy as np

from ..core import (
    check_limits,
    extrema,
    get_method,
    InvalidInputError,
    Limits,
    PEAK_FACTORS,
    plan,
    PlanRequest,
    required_time_scale,
)

# The joint-space methods that time a path, each as a one-joint plan of s(t) ...
TIME_LAWS = ('cubic', 'quintic', 'lspb', 'ruckig')
# ... and the Cartesian law that is not a joint-space method: the fastest s(t) under the
# path's own velocity and acceleration bounds (traj_node.cartesian.speed_profile).
VELOCITY_PROFILE = 'velocity_profile'
# ... and the jerk-limited law whose speed varies along the path
# (traj_node.cartesian.jerk_profile).
JERK_LIMITED_PROFILE = 'jerk_limited_profile'
CARTESIAN_TIME_LAWS = TIME_LAWS + (VELOCITY_PROFILE, JERK_LIMITED_PROFILE)
PATH_JOINT = 's'
MAX_RETIMING = 30


def law_continuity(law):
    """
    Return the continuity of the time law ``law``, "C1" or "C2", as its method declares it.

    A C1 law's path acceleration jumps; the velocity profile's acceleration jumps too.
    """
    if law == VELOCITY_PROFILE:
        return 'C1'
    if law == JERK_LIMITED_PROFILE:
        return 'C2'
    return get_method(law).capabilities.continuity


def _polynomial_duration(law, length, velocity, acceleration, jerk):
    peak_v, peak_a, peak_j = PEAK_FACTORS[law]
    duration = max(peak_v * length / velocity, np.sqrt(peak_a * length / acceleration))
    if jerk is not None and law == 'quintic':
        duration = max(duration, np.cbrt(peak_j * length / jerk))
    return float(duration)


def _polynomial_request(law, length, start_velocity, duration, limits):
    waypoints = [{'positions': [0.0], 'velocities': [start_velocity], 'time': 0.0},
                 {'positions': [length], 'velocities': [0.0], 'time': duration}]
    if law == 'quintic':
        for w in waypoints:
            w['accelerations'] = [0.0]
    return PlanRequest.create(law, [PATH_JOINT], waypoints, limits,
                              {'via_velocity': 'given'})


def plan_time_law(length, *, max_velocity, max_acceleration, max_jerk=None, law='quintic',
                  start_velocity=0.0):
    """
    Plan the time law s(t) from 0 to ``length`` within the path limits.

    :math:`s(t)` as a one-joint core Trajectory (joint ``"s"``) from 0 at rest (or at
    ``start_velocity``) to ``length`` at rest, within the path limits.

    :param length: path length S > 0 (path-parameter units, m).
    :param law: "cubic", "quintic", "lspb" or "ruckig".
    """
    if law not in TIME_LAWS:
        raise InvalidInputError(f"time_law is '{law}': must be one of {', '.join(TIME_LAWS)}")
    length = float(length)
    if not np.isfinite(length) or length <= 0:
        raise InvalidInputError(f'path length is {length}: must be > 0 (the path is empty)')
    start_velocity = float(start_velocity)
    if not (np.isfinite(start_velocity) and 0 <= start_velocity <= max_velocity * (1 + 1e-9)):
        raise InvalidInputError(
            f'start path velocity is {start_velocity}: must be in [0, {max_velocity}]')
    if law == 'ruckig' and max_jerk is None:
        raise InvalidInputError(
            "max_jerk is missing: time_law 'ruckig' needs a path jerk limit")
    # A C1 law's acceleration jumps: a jerk limit cannot apply to it.
    limits = Limits.create([PATH_JOINT], max_velocity=max_velocity,
                           max_acceleration=max_acceleration,
                           max_jerk=max_jerk if law_continuity(law) == 'C2' else None)
    if law in ('lspb', 'ruckig'):
        waypoints = [{'positions': [0.0], 'velocities': [start_velocity]},
                     {'positions': [length], 'velocities': [0.0]}]
        if law == 'ruckig':
            waypoints[0]['accelerations'] = [0.0]
        request = PlanRequest.create(law, [PATH_JOINT], waypoints, limits)
        return plan(request)
    duration = _polynomial_duration(law, length, max_velocity, max_acceleration,
                                    None if limits.max_jerk is None else limits.max_jerk[0])
    if start_velocity > 0:
        # A moving start shortens the rest-to-rest time: begin from the distance at the start
        # speed and let the limit check lengthen it.
        duration = min(duration, max(2.0 * length / max(start_velocity, 1e-12), 1e-6))
    for _ in range(MAX_RETIMING):
        trajectory = get_method(law).plan(_polynomial_request(
            law, length, start_velocity, duration, limits))
        factor = required_time_scale(trajectory, limits)
        if factor <= 1.0 and monotone(trajectory):
            return trajectory
        duration *= max(factor, 1.05) * (1 + 1e-9)
    check_limits(trajectory, limits)
    return trajectory


def monotone(trajectory):
    """Return True when the path velocity never goes negative (no travelling backwards)."""
    low = extrema(trajectory, 'velocity')[0]
    return bool(low[0] >= -1e-9)


def reach_times(law, positions, iterations=64):
    """
    Return the earliest times (M,) at which ``law`` reaches each of ``positions`` (M,).

    By bisection between the law's start and end, which a time law's position never goes
    back over: the least time, to the clock's resolution, whose position is at least the
    target (a target beyond the end gives the end).
    """
    positions = np.asarray(positions, dtype=float)
    low = np.full(len(positions), float(law.start_time))
    high = np.full(len(positions), float(law.end_time))
    for _ in range(iterations if len(positions) else 0):
        middle = 0.5 * (low + high)
        below = law.sample(middle).positions[:, 0] < positions
        low, high = np.where(below, middle, low), np.where(below, high, middle)
    return high
