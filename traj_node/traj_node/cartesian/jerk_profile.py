r"""
The ``jerk_limited_profile`` time law: jerk-limited :math:`s(t)` whose speed varies along s.

The one-speed laws (cubic, quintic, lspb, ruckig) run a whole motion at the speed of its
tightest curve, so a blend of a tenth of a millimetre slows the whole motion to a crawl. The
``velocity_profile`` law varies the speed but its path acceleration jumps (C1), which a
stream of setpoints cannot play. This law varies the speed and limits the jerk (C2).

**Zones.** The path is cut where the blend windows begin and end (:math:`\sigma_k \pm w_k`)
into zones: the straight (or circular) part of each segment and each blend window. Over the
points of zone i the maxima of :math:`|p'|, |p''|, |p'''|` and of :math:`|\theta'|,
|\theta''|, |\theta'''|` (:math:`t_1, k_1, k_3` and :math:`r_1, r_2, r_3`) bound the tool
rates of :math:`p(s(t))`:

.. math:: |\dot p| \le t_1 \dot s, \quad
          |\ddot p| \le k_1 \dot s^2 + t_1 |\ddot s|, \quad
          |\dddot p| \le k_3 \dot s^3 + 3 k_1 \dot s |\ddot s| + t_1 |\dddot s|

so the zone's path limits

.. math:: \dot s_i = \min\left(\frac{v}{t_1}, \sqrt{\frac{a}{2 k_1}},
          \sqrt[3]{\frac{J}{3 k_3}}\right), \quad
          \ddot s_i = \min\left(\frac{a}{2 t_1}, \frac{J}{9 k_1 \dot s_i}\right), \quad
          \dddot s_i = \frac{J}{3 t_1}

(the angular ones alike; on a straight zone, :math:`k_1 = k_3 = 0`, the whole of a and J
goes to the tangential terms) keep the tool within its limits there: half of the
acceleration for the curvature, a third of the jerk for each of its terms.

**Junctions.** The law crosses the junction of two zones with zero path acceleration and at a
speed within both zones' :math:`\dot s_i`, the fastest that every zone can reach and leave:
changing the speed from :math:`u` to :math:`u'` from and to zero acceleration takes at least
:math:`T = 2 \sqrt{\Delta/J}` (:math:`\Delta = |u' - u| \le A^2 / J`) or :math:`\Delta / A +
A / J`, over the distance :math:`\tfrac12 (u + u') T` (the acceleration pulse is symmetric).
A forward pass from rest lowers each junction speed to what the zone before it can reach, a
backward pass from rest at the end to what the zone after it can brake from (as in
time-optimal path parameterisation).

**Motion.** Within each zone, ruckig plans the time-optimal motion from the state the last
zone ended in to the next junction's speed at zero acceleration, under the zone's limits.
With the distance the passes left it (a margin above ruckig's tolerance) no zone needs to go
back, which is checked; the parts join with continuous position, velocity and acceleration.
Zones shorter than a micrometre join a neighbour.
"""

import math

import numpy as np

from .paths import WINDOW_SAMPLES
from .timelaw import JERK_LIMITED_PROFILE, monotone, PATH_JOINT
from ..core import extrema, InfeasibleError, Limits, plan, PlanRequest, Trajectory

# Points per zone at which its rate bounds are taken: a straight or circular zone has
# constant rates (a few points suffice), a blend window the points of its own sampling
# (:meth:`.paths.Path.window_parameters`: its centre and both edges among them).
PART_SAMPLES = 9
# Curvatures below this are zero (as for the one-speed laws' path limits).
CURVED = 1e-12
# The passes leave each zone this fraction of its length, and at least MARGIN_FLOOR (m), to
# spare: ruckig finds a forward profile between two junction speeds only when the zone is
# longer than the least distance by more than its own tolerance (about 1e-8 m is its
# position precision): a relative margin alone leaves a zone of 10 um 1e-14 m, and ruckig
# then overshoots the zone and comes back.
DISTANCE_MARGIN = 1e-9
MARGIN_FLOOR = 1e-8
BISECTIONS = 60
# A zone shorter than this (m) joins its neighbour (with the larger of their rate bounds):
# ruckig ends within 1e-8 m of a target position, which on a zone this short could start the
# next one beyond its end.
MIN_ZONE_LENGTH = 1e-6
# Speeds this close (relative) are one: a zone entered and left at its speed limit is
# crossed at that speed (ruckig would add phases of nanoseconds to meet the position exactly).
SAME_SPEED = 1e-9


def zone_edges(path):
    """
    Return the zone edges (Z + 1,) of ``path``: 0, every blend window's edges, the length.

    Zone i is ``[edges[i], edges[i + 1]]``; ``windows`` (Z,) bool says which are blend
    windows. (A path has blend windows at all its inner corners: an unblended corner ends
    a path.) Two windows that touch share an edge.
    """
    edges = np.unique(np.concatenate([[0.0, path.length], path.window_edges()]))
    _, radius = path._windows_at(0.5 * (edges[:-1] + edges[1:]))
    return edges, radius > 0


def merged_zones(edges, bounds):
    """
    Return ``(edges, bounds)`` with every zone shorter than :data:`MIN_ZONE_LENGTH` merged.

    Into the zone before it (the first into the one after it), taking the larger of each
    rate bound; a path shorter than that is one zone.
    """
    edges, bounds = list(edges), [list(b) for b in bounds]
    i = 0
    while len(edges) > 2 and i < len(edges) - 1:
        if edges[i + 1] - edges[i] >= MIN_ZONE_LENGTH:
            i += 1
            continue
        other = i - 1 if i > 0 else i + 1   # the neighbour it joins
        for bound in bounds:
            bound[other] = max(bound[other], bound[i])
            del bound[i]
        del edges[i + 1 if i == 0 else i]
        i = max(i - 1, 0)
    return np.array(edges), [np.array(b) for b in bounds]


def _zone_points(edges, windows):
    """Return the sample points of every zone, zone after zone, and each zone's first index."""
    part = np.linspace(0.0, 1.0, PART_SAMPLES)
    window = np.linspace(0.0, 1.0, WINDOW_SAMPLES)
    for fractions in (part, window):
        fractions[[0, -1]] = [1e-9, 1.0 - 1e-9]
    points, starts = [], []
    count = 0
    for low, high, is_window in zip(edges[:-1], edges[1:], windows):
        fractions = window if is_window else part
        starts.append(count)
        points.append(low + (high - low) * fractions)
        count += len(fractions)
    return np.concatenate(points), np.array(starts)


def zone_rate_bounds(path, edges, windows):
    r"""
    Return the per-zone maxima ``(t1, k1, k3, r1, r2, r3)``, each (Z,).

    Of :math:`|p'|, |p''|, |p'''|` and :math:`|\theta'|, |\theta''|, |\theta'''|` over the
    zone's points.
    """
    points, starts = _zone_points(edges, windows)
    state = path.state(points)
    rate, second, third = path.angular_derivatives(points)
    rates = (state.tangents, state.curvatures, state.third_derivatives, rate, second, third)
    norms = [np.linalg.norm(x, axis=1) for x in rates]
    return [np.maximum.reduceat(x, starts) for x in norms]


def _over(limit, rate, factor=1.0):
    """``limit / (factor rate)`` (Z,), inf where the rate is 0 or the limit is None."""
    if limit is None:
        return np.full(len(rate), np.inf)
    with np.errstate(divide='ignore'):
        return np.where(rate > 0, limit / (factor * np.maximum(rate, 1e-300)), np.inf)


def zone_limits(bounds, limits):
    """
    Return each zone's path limits ``(speed, acceleration, jerk)``, each (Z,).

    ``bounds`` from :func:`zone_rate_bounds`, ``limits`` the Cartesian limits dict; see the
    module docstring.
    """
    t1, k1, k3, r1, r2, r3 = bounds
    v, a = limits['max_linear_velocity'], limits['max_linear_acceleration']
    w, alpha = limits['max_angular_velocity'], limits['max_angular_acceleration']
    jl, ja = limits['max_linear_jerk'], limits['max_angular_jerk']
    curved = k1 > CURVED
    turning = r2 > CURVED
    speed = np.minimum.reduce([
        _over(v, t1), _over(w, r1),
        np.sqrt(_over(a, np.where(curved, k1, 0.0), 2.0)),
        np.sqrt(_over(alpha, np.where(turning, r2, 0.0), 2.0)),
        np.cbrt(_over(jl, np.where(k3 > CURVED, k3, 0.0), 3.0)),
        np.cbrt(_over(ja, np.where(r3 > CURVED, r3, 0.0), 3.0))])
    acceleration = np.minimum.reduce([
        _over(a, t1, np.where(curved, 2.0, 1.0)),
        _over(alpha, r1, np.where(turning, 2.0, 1.0)),
        _over(jl, np.where(curved, k1 * speed, 0.0), 9.0),
        _over(ja, np.where(turning, r2 * speed, 0.0), 9.0)])
    jerk = np.minimum(
        _over(jl, t1, np.where(curved | (k3 > CURVED), 3.0, 1.0)),
        _over(ja, r1, np.where(turning | (r3 > CURVED), 3.0, 1.0)))
    return speed, acceleration, jerk


def change_distance(u0, u1, acceleration, jerk):
    r"""
    Return the least distance over which the speed changes from ``u0`` to ``u1``.

    From zero acceleration to zero acceleration, under ``acceleration`` and ``jerk``: the
    mean speed times the least time, :math:`2 \sqrt{\Delta / J}` while the acceleration
    limit is not reached, else :math:`\Delta / A + A / J`.
    """
    change = abs(u1 - u0)
    if change <= acceleration * acceleration / jerk:
        duration = 2.0 * math.sqrt(change / jerk)
    else:
        duration = change / acceleration + acceleration / jerk
    return 0.5 * (u0 + u1) * duration


def reachable_speed(u0, cap, length, acceleration, jerk):
    """
    Return the fastest speed up to ``cap`` that ``u0`` can change to within ``length``.

    By bisection on :func:`change_distance` (which grows with the speed reached); ``cap``
    itself when it is within reach, and never below ``u0``.
    """
    if cap <= u0 or change_distance(u0, cap, acceleration, jerk) <= length:
        return cap
    low, high = u0, cap
    for _ in range(BISECTIONS):
        middle = 0.5 * (low + high)
        if change_distance(u0, middle, acceleration, jerk) <= length:
            low = middle
        else:
            high = middle
    return low


def junction_speeds(lengths, speed, acceleration, jerk):
    """
    Return the speeds (Z + 1,) at which the law crosses the zone edges, from and to rest.

    Each within the speed limits of both zones it joins, then lowered by the forward and the
    backward pass (module docstring), each zone keeping :data:`DISTANCE_MARGIN` of its length
    (at least :data:`MARGIN_FLOOR`) to spare.
    """
    junctions = np.zeros(len(lengths) + 1)
    junctions[1:-1] = np.minimum(speed[:-1], speed[1:])
    usable = lengths - np.maximum(lengths * DISTANCE_MARGIN, MARGIN_FLOOR)
    for i in range(len(lengths)):
        junctions[i + 1] = reachable_speed(junctions[i], junctions[i + 1], usable[i],
                                           acceleration[i], jerk[i])
    for i in range(len(lengths) - 1, -1, -1):
        junctions[i] = reachable_speed(junctions[i + 1], junctions[i], usable[i],
                                       acceleration[i], jerk[i])
    return junctions


def jerk_limited_profile(path, limits):
    """
    Return :math:`s(t)` for ``path`` (a :class:`.paths.Path`) as a one-joint Trajectory ("s").

    From rest at 0 to rest at the path's length (to ruckig's precision, 1e-8), C2, within each
    zone's path limits (module docstring). ``limits`` is the Cartesian limits dict (of
    :mod:`.goal`), with the jerk limits of the motions the path has. Raises InfeasibleError
    if the path speed would go negative (ruckig found no forward motion within a zone).
    """
    edges, windows = zone_edges(path)
    edges, bounds = merged_zones(edges, zone_rate_bounds(path, edges, windows))
    lengths = np.diff(edges)
    speed, acceleration, jerk = zone_limits(bounds, limits)
    junctions = junction_speeds(lengths, speed, acceleration, jerk)
    parts = []
    state = (0.0, 0.0, 0.0)
    clock = 0.0
    for i in range(len(speed)):
        position, velocity, accel = state
        target = float(junctions[i + 1])
        if (velocity > 0 and abs(target - velocity) <= SAME_SPEED * velocity
                and velocity >= speed[i] * (1.0 - SAME_SPEED)):
            # At the zone's speed limit on both ends: constant speed to the zone's end, from
            # where the last zone really ended.
            remaining = float(edges[i + 1]) - position
            if remaining <= 0:
                continue
            part = Trajectory([clock, clock + remaining / velocity],
                              [[[position, velocity, 0.5 * accel, 0.0]]], [PATH_JOINT])
        else:
            part_limits = Limits.create(
                [PATH_JOINT], max_velocity=[max(speed[i], velocity)],
                max_acceleration=[max(acceleration[i], abs(accel))], max_jerk=[jerk[i]])
            request = PlanRequest.create('ruckig', [PATH_JOINT], [
                {'positions': [position], 'velocities': [velocity],
                 'accelerations': [accel]},
                {'positions': [float(edges[i + 1])], 'velocities': [target],
                 'accelerations': [0.0]}], part_limits)
            part = plan(request).shifted(clock)
        clock = part.end_time
        state = tuple(float(x[0]) for x in part.at_time(clock)[:3])
        parts.append(part)
    law = Trajectory.concatenate(parts, method=JERK_LIMITED_PROFILE)
    if not monotone(law):
        low = float(extrema(law, 'velocity')[0][0])
        raise InfeasibleError(
            f'time_law {JERK_LIMITED_PROFILE}: the path speed falls to {low:.3g} m/s (a zone '
            'travelled backwards)')
    return law
