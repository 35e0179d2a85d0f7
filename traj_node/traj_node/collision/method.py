r"""
Method ``collision_free``: a path around the obstacles in C-space, timed under the limits.

Steps, for a request of waypoints :math:`q_0` (the start, at rest) … :math:`q_N`:

1. Every waypoint is checked against the scene: one in collision is rejected at once,
   naming the waypoint, the link and the obstacle.
2. Between consecutive waypoints, the straight C-space segment when it is free (with the
   planning margin), else OMPL's RRT-Connect and shortcutting (:mod:`.cspace`) within
   ``time_budget``; no path in time is rejected naming the budget.
3. The polyline through all of them (every request waypoint a vertex) is timed by the core
   planner with ``timing`` (``ruckig``: jerk-limited through the vertices, or ``topp``) under
   the request's limits.
4. The timed trajectory is checked against the scene (:func:`.check.find_collision`). Timing
   rounds the polyline's corners; where that cuts into an obstacle, the polyline is
   densified around the contact (midpoints on the segments at that corner, so the curve
   hugs the checked polyline more closely) and timed again, up to
   :data:`MAX_REFINEMENTS` times. Then, as a last resort, every segment is timed on its
   straight line (rest to rest at each vertex: a 1-D profile :math:`s(t)` on
   :math:`q_k + s (q_{k+1} - q_k)`), which is exactly the polyline the planner checked.

The planning margin :math:`\mu` (default twice the scene's resolution) is what the path
keeps beyond the padding, so that rounding a corner by less than :math:`\mu` cannot
collide; near a start or goal closer than that to an obstacle it shrinks to half their
clearance.

Options: :class:`traj_node.core.methods.collision_free.CollisionFreeOptions` (declared with
the method: ``robot``, ``scene``, ``time_budget``, ``seed``, ``timing``, ``planning_margin``,
``simplify``, ``position_limits``, ``planner_range``, each with its rule and default).
"""

import math

import numpy as np

from .check import collision_error, find_collision
from .cspace import CSpacePath, find_path, path_length, planning_bounds, SegmentChecker
from .robot import RobotGeometry
from .scene import load_scene, Scene
from ..core import CollisionError, get_method, InvalidInputError, PlanRequest, Trajectory

# Densify-and-retime rounds before the straight-line fallback.
MAX_REFINEMENTS = 3
# ruckig's via-search budget (s) when timing a path (see _timed).
RUCKIG_VIA_BUDGET = 1.0

_robots = {}


def robot_from_options(robot, joint_names):
    """
    Return a :class:`RobotGeometry` from ``options.robot``.

    It is parsed once per model and process.
    """
    if isinstance(robot, RobotGeometry):
        return robot
    if not isinstance(robot, dict):
        raise InvalidInputError(
            f'options.robot must be a mapping {{urdf, base_link}}, got {robot!r}')
    unknown = sorted(set(robot) - {'urdf', 'base_link', 'tip_link'})
    if unknown:
        raise InvalidInputError(
            f'robot.{unknown[0]} is not a robot field (known: urdf, base_link, tip_link)')
    for key in ('urdf', 'base_link'):
        if not robot.get(key):
            raise InvalidInputError(f'robot.{key} is missing')
    key = (str(robot['urdf']), robot['base_link'], tuple(joint_names))
    model = _robots.get(key)
    if model is None:
        model = RobotGeometry.from_urdf(robot['urdf'], robot['base_link'], list(joint_names))
        _robots.clear()
        _robots[key] = model
    return model


def scene_from_options(options, joint_names):
    """Return the :class:`Scene` of ``options`` (``scene``, with ``robot`` unless a Scene)."""
    source = options.get('scene')
    if source is None:
        raise InvalidInputError("options.scene is missing: method 'collision_free' needs the "
                                'obstacles (a scene file, mapping or Scene)')
    if isinstance(source, Scene):
        return source
    if options.get('robot') is None:
        raise InvalidInputError("options.robot is missing: a scene file needs the robot's "
                                "URDF {urdf, base_link} for the robot's collision geometry")
    return load_scene(source, robot_from_options(options['robot'], joint_names))


def _bound(x):
    """Return ``x`` as a float, or NaN where it is no number (text, a boolean, None, NaN)."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer,
                                                             np.floating)):
        return math.nan
    try:
        return float(x)
    except OverflowError:  # an integer beyond the float range
        return math.nan


def position_limits_option(value, joint_names):
    """
    Return ``options.position_limits`` as (n, 2) floats, checked.

    One row ``[lower, upper]`` per joint of ``joint_names``: numbers (``inf`` for no bound;
    no NaN, no booleans or text), lower <= upper. InvalidInputError names the entry and the
    rule.
    """
    field = 'options.position_limits'
    n = len(joint_names)
    rule = f'one [lower, upper] row per joint of {list(joint_names)}'
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise InvalidInputError(f'{field} is {value!r}: must be a list of {n} rows, {rule}')
    if len(value) != n:
        raise InvalidInputError(f'{field} gives {len(value)} row(s): expected {n}, {rule}')
    bounds = np.empty((n, 2))
    for j, (name, row) in enumerate(zip(joint_names, value)):
        where = f"{field}[{j}] (joint '{name}')"
        if not isinstance(row, (list, tuple)) or len(row) != 2:
            raise InvalidInputError(f'{where} is {row!r}: must be a pair [lower, upper]')
        for i, x in enumerate(row):
            number = _bound(x)
            if math.isnan(number):
                raise InvalidInputError(
                    f"{field}[{j}][{i}] (the {('lower', 'upper')[i]} bound of joint '{name}') "
                    f'is {x!r}: must be a number (rad or m; inf for no bound)')
            bounds[j, i] = number
        if bounds[j, 0] > bounds[j, 1]:
            raise InvalidInputError(
                f'{where} is [{bounds[j, 0]:g}, {bounds[j, 1]:g}]: lower must be <= upper')
    return bounds


class _Settings:
    """The checked options of a ``collision_free`` request, with their defaults resolved."""

    def __init__(self, request):
        parsed = get_method('collision_free').options.parse(request)
        options = request.options
        self.scene = scene_from_options(options, request.joint_names)
        self.time_budget = parsed.time_budget
        self.seed = parsed.seed
        default_timing = 'ruckig' if request.limits.max_jerk is not None else 'topp'
        self.timing = parsed.timing or default_timing
        self.margin = (2.0 * self.scene.resolution if parsed.planning_margin is None
                       else parsed.planning_margin)
        self.simplify = parsed.simplify
        self.planner_range = parsed.planner_range
        names = request.joint_names
        robot = self.scene.robot
        self.scene.robot_columns(names, f"a joint of the request ({', '.join(names)})")
        index = {name: j for j, name in enumerate(robot.joint_names)}
        if options.get('position_limits') is not None:
            bounds = position_limits_option(options['position_limits'], names)
        else:
            bounds = np.tile([-np.inf, np.inf], (len(names), 1))
            for j, name in enumerate(names):
                if name in index:
                    bounds[j] = robot.position_limits[index[name]]
        self.position_limits = bounds


class _RequestChecker(SegmentChecker):
    """
    A :class:`SegmentChecker` on configurations in the request's joint order.

    Joints the collision model does not have move nothing: lever arm 0.
    """

    def __init__(self, scene, margin, columns, n, travel=None):
        super().__init__(scene, margin, None if travel is None else np.asarray(travel)[columns])
        self.columns = columns
        arms = np.zeros(n)
        arms[columns] = self.arms
        self.arms = arms

    def _robot(self, q):
        return np.asarray(q, dtype=float)[self.columns]

    def _robot_batch(self, q):
        return np.asarray(q, dtype=float)[:, self.columns]


def _check_waypoints(request, scene, columns):
    last = len(request.waypoints) - 1
    for k, waypoint in enumerate(request.waypoints):
        contact = scene.contact(np.asarray(waypoint.positions)[columns])
        if contact is not None:
            role = 'the start' if k == 0 else ('the goal' if k == last else 'a via point')
            raise CollisionError(
                f'waypoints[{k}] ({role}) is in collision: {contact.describe()} '
                f'(clearance {contact.clearance:.4f} m)',
                link=contact.link, obstacle=contact.obstacle, other_link=contact.other_link)
    for k, waypoint in enumerate(request.waypoints):
        for name, value in (('velocities', waypoint.velocities),
                            ('accelerations', waypoint.accelerations)):
            if value is not None and np.any(np.asarray(value) != 0):
                raise InvalidInputError(
                    f'waypoints[{k}].{name} is {np.asarray(value).tolist()}: method '
                    "'collision_free' plans from rest to rest (give no velocities or "
                    'accelerations)')
    if request.times is not None:
        raise InvalidInputError(
            "waypoints[*].time is given: method 'collision_free' times the path it finds "
            'from the limits (give no times)')


def plan_paths(request, settings=None):
    """
    Plan the C-space polyline of ``request``.

    Returns ``(vertices (M, n), via_indices (N + 1,), paths)`` with ``paths`` the
    :class:`CSpacePath` of each waypoint pair (None where the straight segment was free).
    """
    settings = settings or _Settings(request)
    scene = settings.scene
    names = request.joint_names
    columns = [names.index(name) for name in scene.robot.joint_names]
    _check_waypoints(request, scene, columns)
    points = request.positions
    bounds = planning_bounds(settings.position_limits, points, names)
    vertices, vias, paths = [points[0]], [0], []
    for k in range(len(points) - 1):
        a, b = points[k], points[k + 1]
        if np.array_equal(a, b):
            vias.append(len(vertices) - 1)
            paths.append(None)
            continue
        # Every configuration checked lies in the search box: its prismatic travel bounds the
        # sweep (it may exceed the URDF's when options.position_limits are wider).
        probe = _RequestChecker(scene, 0.0, columns, len(names), bounds)
        margin = min(settings.margin, 0.5 * probe.clearance(a), 0.5 * probe.clearance(b))
        checker = _RequestChecker(scene, margin, columns, len(names), bounds)
        if checker.segment_valid(a, b):
            vertices.append(b)
            paths.append(None)
        else:
            try:
                path = find_path(scene, a, b, bounds, time_budget=settings.time_budget,
                                 seed=settings.seed + k, margin=margin,
                                 simplify=settings.simplify,
                                 planner_range=settings.planner_range, checker=checker)
            except CollisionError as error:
                raise CollisionError(
                    f'waypoints[{k}] -> waypoints[{k + 1}]: {error}') from None
            vertices.extend(path.vertices[1:])
            paths.append(path)
        vias.append(len(vertices) - 1)
    return np.array(vertices), np.array(vias), paths


def _timed(request, vertices, timing):
    """Return the core plan of ``vertices`` with method ``timing`` under the request's limits."""
    from ..core import plan

    # ruckig's via search stops at a wall-clock budget: one it does not reach (it settles in
    # well under 0.2 s on the examples' paths) keeps the result a function of the seed alone.
    options = ({'via_time_budget': RUCKIG_VIA_BUDGET}
               if timing == 'ruckig' and len(vertices) > 2 else {})
    return plan(PlanRequest.create(timing, request.joint_names,
                                   [{'positions': v} for v in vertices], request.limits,
                                   options))


def _densified(vertices, vias, segment):
    """
    Add midpoints on segments ``segment - 1 .. segment + 1`` of ``vertices``.

    Returns the new vertices and the new indices of the vias.
    """
    split = {k for k in (segment - 1, segment, segment + 1) if 0 <= k < len(vertices) - 1}
    out, new_index = [], []
    for k, vertex in enumerate(vertices):
        new_index.append(len(out))
        out.append(vertex)
        if k in split:
            out.append(0.5 * (vertex + vertices[k + 1]))
    return np.array(out), np.array(new_index)[vias]


def straight_line_trajectory(request, vertices):
    r"""
    Each segment of ``vertices`` on its straight line, rest to rest at every vertex.

    A 1-D profile :math:`s(t)` from 0 to 1 (ruckig when ``max_jerk`` is given, else lspb)
    under the limits scaled to the segment, :math:`v_s = \min_j v_j / |\Delta q_j|` (alike
    for acceleration and jerk, with the tighter of the two signs), then
    :math:`q(t) = q_k + \Delta q \, s(t)`.
    """
    from ..core import plan

    limits = request.limits
    limits.require('max_velocity', 'max_acceleration', method='collision_free')

    def symmetric(upper, lower):
        return upper if lower is None else np.minimum(upper, -lower)

    velocity = symmetric(limits.max_velocity, limits.lower_velocity())
    acceleration = symmetric(limits.max_acceleration, limits.lower_acceleration())
    parts, start, times = [], 0.0, [0.0]
    for a, b in zip(vertices[:-1], vertices[1:]):
        delta = b - a
        moving = np.abs(delta) > 0
        if not moving.any():
            times.append(start)
            continue
        scale = np.abs(delta[moving])
        one = {'max_velocity': float(np.min(velocity[moving] / scale)),
               'max_acceleration': float(np.min(acceleration[moving] / scale))}
        method = 'lspb'
        if limits.max_jerk is not None:
            one['max_jerk'] = float(np.min(limits.max_jerk[moving] / scale))
            method = 'ruckig'
        profile = plan(PlanRequest.create(method, ['s'], [{'positions': [0.0]},
                                                          {'positions': [1.0]}], one))
        s = profile.coefficients[:, 0, :]                                  # (K, d + 1)
        coefficients = s[:, None, :] * delta[None, :, None]
        coefficients[:, :, 0] += a
        parts.append(Trajectory(profile.breaks - profile.start_time + start, coefficients,
                                request.joint_names, method='collision_free',
                                waypoint_times=[start, start + profile.duration]))
        start += profile.duration
        times.append(start)
    if not parts:  # nowhere to go: hold the first vertex for an instant
        return Trajectory([0.0, 1e-9], np.asarray(vertices[:1])[:, :, None],
                          request.joint_names, method='collision_free',
                          waypoint_times=np.zeros(len(vertices)))
    trajectory = Trajectory.concatenate(parts, method='collision_free')
    trajectory.waypoint_times = np.array(times)  # one per vertex, zero-length ones included
    return trajectory


class CollisionFreePlan:
    """
    What :func:`plan_collision_free_detailed` found.

    ``trajectory``; ``vertices`` (M, n) the polyline it was timed through (after any
    densification) and ``via_indices`` the request waypoints among them; ``paths`` the
    :class:`CSpacePath` per waypoint pair (None: straight); ``refinements`` the densify
    rounds; ``straight`` whether the straight-line fallback timed it.
    """

    def __init__(self, trajectory, vertices, via_indices, paths, refinements, straight):
        self.trajectory = trajectory
        self.vertices = vertices
        self.via_indices = via_indices
        self.paths = paths
        self.refinements = refinements
        self.straight = straight

    @property
    def path_length(self):
        return path_length(self.vertices)


def plan_collision_free_detailed(request):
    """
    Return the ``collision_free`` plan of ``request`` with its path.

    See the module docstring.
    """
    settings = _Settings(request)
    request.require_waypoints(2)
    scene = settings.scene
    vertices, vias, paths = plan_paths(request, settings)
    if len(vertices) == 1:  # every waypoint the same: stay there
        trajectory = straight_line_trajectory(request, vertices)
        return CollisionFreePlan(trajectory, vertices, vias, paths, 0, True)
    for refinement in range(MAX_REFINEMENTS + 1):
        trajectory = _timed(request, vertices, settings.timing)
        hit = find_collision(trajectory, scene)
        if hit is None:
            trajectory.waypoint_times = np.asarray(trajectory.waypoint_times)[vias]
            trajectory.method = 'collision_free'  # timed by settings.timing
            return CollisionFreePlan(trajectory, vertices, vias, paths, refinement, False)
        # The segment being traversed at the contact: its corners get the midpoints.
        segment = int(np.clip(np.searchsorted(trajectory.waypoint_times, hit[0]) - 1, 0,
                              len(vertices) - 2))
        vertices, vias = _densified(vertices, vias, segment)
    trajectory = straight_line_trajectory(request, vertices)
    hit = find_collision(trajectory, scene)
    if hit is not None:
        raise collision_error(*hit, prefix='the straight-line timing of the planned path: ')
    trajectory.waypoint_times = np.asarray(trajectory.waypoint_times)[vias]
    return CollisionFreePlan(trajectory, vertices, vias, paths, MAX_REFINEMENTS, True)


def plan_collision_free(request):
    """
    Plan ``request`` with method ``collision_free`` (see the module docstring).

    Returns a Trajectory whose ``waypoint_times`` are the times it passes the request's
    waypoints.
    """
    return plan_collision_free_detailed(request).trajectory


__all__ = ['CSpacePath', 'CollisionFreePlan', 'plan_collision_free',
           'plan_collision_free_detailed', 'plan_paths', 'straight_line_trajectory']
