r"""
Paths in the configuration space around obstacles: OMPL's RRT-Connect, then shortcutting.

The configuration space :math:`Q` is the box of joint position limits; its free part is
:math:`Q_\text{free} = \{q : A(q) \cap O = \emptyset\}` (Spong ch. 5), here with a margin
:math:`\mu \ge 0` on top of the scene's padding: a state is valid when its clearance
(:mod:`traj_node.collision.scene`) exceeds :math:`\mu`. The margin keeps the path away from
the obstacles by more than the timing's smoothing will cut off at its corners.

**Motion check.** A C-space segment :math:`q(s) = q_a + s (q_b - q_a)`, :math:`s \in [0, 1]`,
moves every robot point at most :math:`w \, \Delta s` for a step :math:`\Delta s`, with
:math:`w = \sum_j r_j |q_{b,j} - q_{a,j}|` (the sweep bound of
:mod:`traj_node.collision.robot`). At a state of clearance :math:`c` (per moving body: a
pair of links counts twice) no pair can touch within a move of :math:`c`, so the check
advances by

.. math:: \Delta s = \max(c - \mu, \delta) / w

(conservative advancement: long steps far from obstacles), never more than the resolution
:math:`\delta` where the clearance is smaller than that, and fails at the first state whose
clearance is :math:`\le \mu`. OMPL calls this check (a Python ``MotionValidator``) for every
tree edge and every shortcut.

**Planner.** OMPL 2 (``pip install ompl``, nanobind bindings): ``RRTConnect`` grows trees
from both ends until they meet, within the time budget. Its path is then shortened with
OMPL's ``PathSimplifier``: ``reduceVertices`` (drop vertices whose neighbours see each
other), ``collapseCloseVertices`` and ``partialShortcutPath`` (shortcuts between points
inside segments), repeated until nothing changes, then one ``ropeShortcutPath`` (the path
pulled taut) and the rounds again; all by step counts rather than time, so that the result
depends on the seed alone. OMPL's random seed is process-wide
(``ompl.util.RNG.setSeed``): it is set before each query, which makes every sampler of the
query draw the same numbers again (OMPL logs that the seed changed after sampling started;
that message is silenced).
"""

from dataclasses import dataclass
import math
import threading
import time

import numpy as np

from ..core import CollisionError, InvalidInputError, Limits

# One OMPL query at a time in a process (find_path).
_OMPL_LOCK = threading.Lock()

# Rounds of (reduceVertices, collapseCloseVertices, partialShortcutPath) at most.
SIMPLIFY_ROUNDS = 10
# States of a segment checked per broad-phase batch.
SEGMENT_CHUNK = 512
# Every COARSE_STRIDE-th state of a segment bounds the clearance of its neighbours.
COARSE_STRIDE = 8


def require_ompl():
    """
    Import OMPL and return its ``(base, geometric, util)``.

    Raise InvalidInputError naming the package if it is missing.
    """
    try:
        from ompl import base, geometric, util
    except ImportError as error:
        raise InvalidInputError(
            f"method 'collision_free' needs OMPL (pip install ompl): {error}") from None
    return base, geometric, util


@dataclass
class CSpacePath:
    """
    A path found in the configuration space.

    ``vertices`` (M, n) after simplification (the raw path when simplification is off),
    ``raw_vertices`` (R, n) as RRT-Connect returned it, ``planning_time`` and
    ``simplification_time`` (s, wall clock), ``margin`` (m) the clearance every state keeps.
    """

    vertices: np.ndarray
    raw_vertices: np.ndarray
    planning_time: float
    simplification_time: float
    margin: float

    @property
    def length(self):
        """Euclidean length in the configuration space (rad or m)."""
        return path_length(self.vertices)


def path_length(vertices):
    r""":math:`\sum_k \lVert q_{k+1} - q_k \rVert` of a polyline (M, n)."""
    vertices = np.asarray(vertices, dtype=float)
    return float(np.linalg.norm(np.diff(vertices, axis=0), axis=1).sum())


class SegmentChecker:
    """
    State and segment checks of a scene with margin ``margin`` (see the module docstring).

    ``travel`` (n, 2): the box the checked configurations stay in (the search bounds), so
    that the sweep bound covers a prismatic joint moved beyond its URDF travel; None: the
    URDF's. ``states`` and ``segments`` count the calls (for the benchmark).
    """

    def __init__(self, scene, margin=0.0, travel=None):
        self.engine = scene.engine
        self.arms = (self.engine.lever_arms if travel is None
                     else self.engine.lever_arms_within(travel))
        self.resolution = scene.resolution
        self.margin = float(margin)
        self.states = 0
        self.segments = 0

    def _robot(self, q):
        """``q`` (n,) as the collision model's configuration."""
        return np.asarray(q, dtype=float)

    def clearance(self, q):
        """Per-body clearance of ``q`` (n,) (pairs of links halved), m."""
        self.states += 1
        return self.engine.clearance_one(self._robot(q), scaled=True)[0]

    def valid(self, q):
        self.states += 1
        return self.engine.clear_of(self._robot(q), self.margin)

    def segment_valid(self, a, b):
        r"""
        Return whether every state of the segment a -> b keeps a clearance above the margin.

        The fine states are :math:`N = \lceil w / \delta \rceil + 1` equally spaced ones,
        so that no robot point moves more than the resolution between two of them. Every
        :data:`COARSE_STRIDE`-th of them first gets the broad phase's lower bound
        :math:`\underline{c}` of its clearance; a state within a sweep of
        :math:`\underline{c} - \mu` of it is clear without a check of its own (no pair
        can close that gap in so short a move). The remaining fine states go through one
        broad phase and fcl (:meth:`Engine.all_clear`).
        """
        self.segments += 1
        if self.engine.n_pairs == 0:  # no pair is checked: nothing can collide
            return True
        a = np.asarray(a, dtype=float)
        delta = np.asarray(b, dtype=float) - a
        sweep = float(np.abs(delta) @ self.arms)
        steps = max(1, int(math.ceil(sweep / self.resolution)))
        fine = np.arange(steps + 1)
        if steps >= 2 * COARSE_STRIDE:
            coarse = np.unique(np.append(fine[::COARSE_STRIDE], steps))
            states = a + (coarse / steps)[:, None] * delta
            self.states += len(coarse)
            reach = (self.engine.lower_bounds(self._robot_batch(states)) - self.margin) \
                * steps / sweep                                 # in fine steps
            # Fine state k is covered when |k - coarse_i| < reach_i for some i.
            covered = np.zeros(steps + 1, dtype=bool)
            for index, radius in zip(coarse, reach):
                if radius > 0:
                    low = int(math.floor(index - radius)) + 1
                    high = int(math.ceil(index + radius)) - 1
                    covered[max(low, 0):min(high, steps) + 1] = True
            fine = fine[~covered]
        for first in range(0, len(fine), SEGMENT_CHUNK):
            s = fine[first:first + SEGMENT_CHUNK] / steps
            states = a + s[:, None] * delta
            self.states += len(states)
            if not self.engine.all_clear(self._robot_batch(states), self.margin):
                return False
        return True

    def _robot_batch(self, q):
        return np.asarray(q, dtype=float)


def _shortcut_rounds(simplifier, path):
    for _ in range(SIMPLIFY_ROUNDS):
        before = path.getStateCount(), path.length()
        simplifier.reduceVertices(path)
        simplifier.collapseCloseVertices(path)
        simplifier.partialShortcutPath(path)
        if (path.getStateCount(), path.length()) == before:
            break


def shorten(simplifier, path):
    """
    Shorten ``path`` (in place) with OMPL's shortcutting, by step counts.

    The steps (see the module docstring): shortcut rounds, one rope shortcut, shortcut rounds
    again.
    """
    _shortcut_rounds(simplifier, path)
    # The rope pass pulls the path taut around the obstacles (on the 6-DoF example it
    # shortens the shortcut path by about 40 % on average over 12 seeds).
    simplifier.ropeShortcutPath(path)
    _shortcut_rounds(simplifier, path)


def _as_list(state, n):
    return [state[j] for j in range(n)]


def find_path(scene, start, goal, bounds, *, time_budget=2.0, seed=0, margin=0.0,
              simplify=True, planner_range=None, checker=None):
    """
    Find a collision-free C-space path from ``start`` to ``goal`` (n,), OMPL's RRT-Connect.

    :param scene: the :class:`~traj_node.collision.scene.Scene` (configurations in its robot's
        joint order).
    :param bounds: (n, 2) lower/upper joint positions (finite).
    :param time_budget: s of wall clock for RRT-Connect.
    :param seed: OMPL's random seed (same seed, same path).
    :param margin: m of clearance every state of the path keeps beyond the padding.
    :param simplify: shorten the path (see the module docstring).
    :param planner_range: RRT-Connect's longest edge (rad or m); None: OMPL's default
        (a fifth of the space's extent).
    :param checker: a :class:`SegmentChecker` to use (to count its calls).
    :raises CollisionError: no path within the budget (naming it).
    """
    ob, og, ou = require_ompl()
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    bounds = np.asarray(bounds, dtype=float)
    n = len(start)
    checker = checker or SegmentChecker(scene, margin, travel=bounds)
    for name, q in (('start', start), ('goal', goal)):
        if not checker.valid(q):
            # RRT-Connect would spend its whole budget on it: say so at once.
            raise CollisionError(
                f'the {name} {np.round(q, 6).tolist()} has no clearance above the margin '
                f'{checker.margin:g} m (clearance {checker.clearance(q):.4g} m)')

    class Validity(ob.StateValidityChecker):
        """OMPL's state validity check: ``checker.valid`` on the state."""

        def isValid(self, state):
            return checker.valid(_as_list(state, n))

    class Motion(ob.MotionValidator):
        """OMPL's motion validation: ``checker.segment_valid`` on the segment a -> b."""

        def checkMotion(self, a, b):
            return checker.segment_valid(_as_list(a, n), _as_list(b, n))

    # OMPL's log level and random generator are process-wide: one query at a time, so that a
    # query's seed and silence are its own (queries can come from two threads of the node).
    with _OMPL_LOCK:
        return _solve(ob, og, ou, Validity, Motion, n, bounds, start, goal, seed,
                      planner_range, time_budget, simplify, margin)


def _solve(ob, og, ou, Validity, Motion, n, bounds, start, goal, seed, planner_range,
           time_budget, simplify, margin):
    """Run one RRT-Connect query with OMPL silenced (:func:`find_path`, under its lock)."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        # OMPL refuses seed 0 (it takes 1 instead): shift so that every seed >= 0 differs.
        ou.RNG.setSeed(int(seed) + 1)
        space = ob.RealVectorStateSpace(n)
        real_bounds = ob.RealVectorBounds(n)
        for j in range(n):
            real_bounds.setLow(j, float(bounds[j, 0]))
            real_bounds.setHigh(j, float(bounds[j, 1]))
        space.setBounds(real_bounds)
        information = ob.SpaceInformation(space)
        # Neither validator keeps a reference to the space information: no reference cycle
        # between Python and C++ objects survives the query.
        information.setStateValidityChecker(Validity(information))
        information.setMotionValidator(Motion(information))
        information.setup()
        setup = og.SimpleSetup(information)
        a, b = space.allocState(), space.allocState()
        for j in range(n):
            a[j] = float(start[j])
            b[j] = float(goal[j])
        setup.setStartAndGoalStates(a, b)
        planner = og.RRTConnect(information)
        if planner_range is not None:
            planner.setRange(float(planner_range))
        setup.setPlanner(planner)
        began = time.perf_counter()
        setup.solve(float(time_budget))
        planning_time = time.perf_counter() - began
        if not setup.haveExactSolutionPath():
            raise CollisionError(
                f'no collision-free path found within options.time_budget = '
                f'{time_budget:g} s (RRT-Connect, seed {seed}, margin {margin:g} m)')
        path = setup.getSolutionPath()
        raw = np.array([_as_list(s, n) for s in path.getStates()])
        began = time.perf_counter()
        if simplify:
            shorten(og.PathSimplifier(information), path)
        simplification_time = time.perf_counter() - began
        vertices = np.array([_as_list(s, n) for s in path.getStates()])
    finally:
        ou.setLogLevel(level)
    # The path's ends are the exact start and goal (OMPL copies them; rounding aside).
    vertices[0], vertices[-1] = start, goal
    return CSpacePath(vertices, raw, planning_time, simplification_time, margin)


def planning_bounds(position_limits, points, joint_names):
    r"""
    Return the (n, 2) finite C-space bounds of the search.

    Per joint the position limits, narrowed to :math:`[\min_k q_k - \pi, \max_k q_k + \pi]`
    over the points (N, n) to pass (a path needs no more than half a turn beyond its ends, and
    a joint of range :math:`\pm 2\pi` would otherwise give RRT-Connect a space :math:`2^n`
    times too large). A point outside the limits is rejected, naming it.
    """
    limits = np.array(position_limits, dtype=float)
    points = np.atleast_2d(points)
    Limits.create(joint_names, min_position=limits[:, 0], max_position=limits[:, 1]) \
        .check_positions(points, 'waypoints', joint_names)
    for j in range(len(joint_names)):
        lower, upper = limits[j]
        # Points within rounding of a limit stay inside (OMPL rejects a start out of bounds).
        low, high = points[:, j].min(), points[:, j].max()
        limits[j] = [min(low, max(lower, low - math.pi)), max(high, min(upper, high + math.pi))]
    return limits
