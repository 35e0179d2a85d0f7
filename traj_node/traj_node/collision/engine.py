r"""
The collision engine of one scene: a numpy broad phase and python-fcl's exact distances.

Objects ``0 .. E-1`` are the robot's collision elements, ``E .. E+O-1`` the obstacles. The
checked pairs (see :mod:`.scene`) come first link-obstacle, then link-link.

**Broad phase** (all pairs and configurations at once). Each robot element is covered by a
few spheres (:meth:`~.geometry.Shape.covering_spheres`: centres :math:`m_s`, radii
:math:`\rho_s`). A lower bound of a pair's clearance :math:`c = d - p_{ab}` is

.. math::

    \underline{c}_{e,o} = \min_{s \in e} \big(\operatorname{dist}(m_s, o) - \rho_s\big)
        - p, \qquad
    \underline{c}_{a,b} = \min_{s \in a,\, u \in b}
        \big(\lVert m_s - m_u \rVert - \rho_s - \rho_u\big) - 2p,

with :math:`\operatorname{dist}(m, o)` the exact distance from a point to a box, sphere or
cylinder obstacle (to the bounding box of a mesh). A pair whose bound is positive cannot
touch; fcl's exact distance is asked only for the others, in the order of their bounds, and
only as far as the question needs (any contact; the smallest clearance; a clearance above
a cap).

**Memory.** The broad phase's tables are (configurations x pairs): with :math:`E` robot
elements and :math:`O` obstacles a configuration costs about :math:`E \cdot O` floats (4000
obstacles made one check of 2048 configurations take over 500 MB). The queries therefore go
through the configurations in batches of :attr:`Engine.batch` rows, sized so that a batch's
tables hold about :data:`BATCH_FLOATS` floats; the results are those of one pass.

**Threads.** fcl measures a pair at the poses its objects were last moved to, so each thread
has its own robot objects (:meth:`Engine._placement`; the geometries and the obstacles, which
never move, are shared): two threads checking with one engine, e.g. a plan in the node's
planning thread and one in a service callback, never measure each other's poses.
"""

import threading

import numpy as np

from . import geometry
from ..core import InvalidInputError

# Floats of broad-phase tables per batch of configurations (8 bytes each: 16 MB).
BATCH_FLOATS = 1 << 21


class _Placement:
    """
    One thread's fcl ``objects`` (robot elements, then obstacles) during one query.

    ``at[e]``: the sample robot object ``e`` has been moved to in this query (None: not yet).
    """

    __slots__ = ('objects', 'at')

    def __init__(self, objects, count):
        self.objects = objects
        self.at = [None] * count


class Engine:
    """
    fcl objects, covering spheres and pair tables of a :class:`~.scene.Scene`.

    Per checked pair ``k``: objects ``first[k]`` (always a robot element) and ``second[k]``,
    the clearance threshold ``padding[k]`` (p, or 2p for two links) and ``movers[k]``: 1
    for a link and an obstacle, 2 for two links (both move, so their distance shrinks at
    most twice as fast as a single robot point moves). ``lever_arms`` (n,) is the robot's
    sweep bound with the padding (:meth:`~.robot.RobotGeometry.lever_arms`).
    """

    def __init__(self, scene):
        fcl = geometry.require_fcl()
        self._fcl = fcl
        robot = scene.robot
        self.scene = scene
        self.robot = robot
        elements = robot.elements
        obstacles = scene.obstacles
        self.n_elements = len(elements)
        # Covering spheres of the robot's elements, grouped by element.
        centres, radii, owners = [], [], []
        for e, element in enumerate(elements):
            c, r = element.shape.covering_spheres()
            centres.append(c)
            radii.append(r)
            owners.append(np.full(len(r), e))
        self.sphere_centres = np.concatenate(centres) if centres else np.zeros((0, 3))
        self.sphere_radii = np.concatenate(radii) if radii else np.zeros(0)
        self.sphere_owner = np.concatenate(owners) if owners else np.zeros(0, dtype=int)
        self.element_start = np.searchsorted(self.sphere_owner, np.arange(self.n_elements))
        self.obstacles = obstacles
        self._obstacle_frames = [(o.pose[:3, :3].copy(), o.pose[:3, 3].copy())
                                 for o in obstacles]
        self._element_geometries = [e.shape.fcl_geometry() for e in elements]
        self._obstacle_objects = [
            fcl.CollisionObject(obstacle.shape.fcl_geometry(),
                                fcl.Transform(rotation, translation))
            for obstacle, (rotation, translation) in zip(obstacles, self._obstacle_frames)]
        self._threads = threading.local()
        self.link_of = [e.link for e in elements]
        self.obstacle_of = [None] * self.n_elements + [o.name for o in obstacles]
        disabled = scene.disable_collisions
        env_e, env_o, self_a, self_b = [], [], [], []
        links = robot.element_links
        for a in range(self.n_elements):
            for o, obstacle in enumerate(obstacles):
                if frozenset((self.link_of[a], obstacle.name)) not in disabled:
                    env_e.append(a)
                    env_o.append(o)
        for a in range(self.n_elements):
            for b in range(a + 1, self.n_elements):
                la, lb = int(links[a]), int(links[b])
                if (la == lb or frozenset((self.link_of[a], self.link_of[b])) in disabled
                        or robot.geometry_parent(la) == lb or robot.geometry_parent(lb) == la
                        or not robot.moves_between(la, lb)):
                    continue
                self_a.append(a)
                self_b.append(b)
        self.env_element = np.array(env_e, dtype=int)
        self.env_obstacle = np.array(env_o, dtype=int)
        self.first = np.array(env_e + self_a, dtype=int)
        self.second = np.array([self.n_elements + o for o in env_o] + self_b, dtype=int)
        self.n_env = len(env_e)
        self.padding = np.array([scene.padding] * len(env_e) + [2.0 * scene.padding]
                                * len(self_a), dtype=float)
        self.movers = np.array([1.0] * len(env_e) + [2.0] * len(self_a))
        # The same as Python numbers, for the narrow phase's per-pair loop.
        self._pairs = list(zip(self.first.tolist(), self.second.tolist()))
        self._pair_padding = self.padding.tolist()
        # Every (sphere of a, sphere of b) of the link pairs, grouped by pair.
        combos_s, combos_u, starts, total = [], [], [], 0
        for a, b in zip(self_a, self_b):
            sa = np.flatnonzero(self.sphere_owner == a)
            sb = np.flatnonzero(self.sphere_owner == b)
            starts.append(total)
            total += len(sa) * len(sb)
            combos_s.append(np.repeat(sa, len(sb)))
            combos_u.append(np.tile(sb, len(sa)))
        self.combo_s = np.concatenate(combos_s) if combos_s else np.zeros(0, dtype=int)
        self.combo_u = np.concatenate(combos_u) if combos_u else np.zeros(0, dtype=int)
        self.combo_start = np.array(starts, dtype=int)
        self.combo_radii = self.sphere_radii[self.combo_s] + self.sphere_radii[self.combo_u]
        self._request = fcl.DistanceRequest()
        # Floats per configuration of the broad phase: element poses (16 per sphere), sphere
        # centres, the element x obstacle table, the pair bounds (three arrays) and the
        # sphere pairs of the link pairs.
        per_row = (16 * self.n_elements + 19 * len(self.sphere_radii)
                   + self.n_elements * len(obstacles) + 3 * len(self.first)
                   + 4 * len(self.combo_s))
        self.batch = max(1, BATCH_FLOATS // max(1, per_row))
        arms = robot.lever_arms(scene.padding)
        if not np.isfinite(arms).all():
            j = int(np.argmax(~np.isfinite(arms)))
            raise InvalidInputError(
                f"joint '{robot.joint_names[j]}' is prismatic without position limits: the "
                'sweep of the links below it has no bound (give it <limit lower upper>)')
        self.lever_arms = arms
        self._reach = robot.prismatic_reach()
        self.has_prismatic = bool(robot.prismatic_joints.any())

    def lever_arms_within(self, travel):
        """
        Return the sweep bound (n,) of configurations confined to ``travel`` (n, 2).

        ``travel`` is in the robot's joint order. :attr:`lever_arms` where no prismatic joint
        goes beyond its URDF travel there; else the bound with that travel (a link carried
        farther out sweeps more per radian of the joints above it).
        """
        if not self.has_prismatic:
            return self.lever_arms
        reach = self.robot.prismatic_reach(travel)
        if (reach <= self._reach).all():
            return self.lever_arms
        if not np.isfinite(reach).all():
            j = int(np.argmax(~np.isfinite(reach)))
            raise InvalidInputError(
                f"joint '{self.robot.joint_names[j]}' is prismatic and its positions have no "
                'bound: the sweep of the links below it has none (bound its position limits)')
        return self.robot.lever_arms(self.scene.padding, travel)

    def _placement(self):
        """
        Return a :class:`_Placement` of the calling thread's fcl objects.

        Their robot objects are built on the thread's first query (sharing the geometries).
        """
        objects = getattr(self._threads, 'objects', None)
        if objects is None:
            fcl = self._fcl
            objects = [fcl.CollisionObject(g, fcl.Transform()) for g in self._element_geometries]
            objects += self._obstacle_objects
            self._threads.objects = objects
        return _Placement(objects, self.n_elements)

    @property
    def n_pairs(self):
        return len(self.first)

    def pair_contact(self, k, clearance):
        """Return the :class:`~.scene.Contact` of pair ``k`` with ``clearance`` (m)."""
        from .scene import Contact

        a, b = int(self.first[k]), int(self.second[k])
        if b >= self.n_elements:
            return Contact(self.link_of[a], obstacle=self.obstacle_of[b],
                           clearance=float(clearance))
        return Contact(self.link_of[a], other_link=self.link_of[b], clearance=float(clearance))

    # -- broad phase -----------------------------------------------------------------------
    def bounds(self, transforms):
        """(T, P) lower bounds of every pair's clearance for element poses (T, E, 4, 4)."""
        count = len(transforms)
        poses = transforms[:, self.sphere_owner]
        spheres = (np.einsum('tsij,sj->tsi', poses[..., :3, :3], self.sphere_centres)
                   + poses[..., :3, 3])
        parts = []
        if self.n_env:
            table = np.empty((count, self.n_elements, len(self.obstacles)))
            for o, obstacle in enumerate(self.obstacles):
                rotation, translation = self._obstacle_frames[o]
                local = (spheres - translation) @ rotation
                gaps = obstacle.shape.distance_bound(local) - self.sphere_radii
                table[:, :, o] = np.minimum.reduceat(gaps, self.element_start, axis=1)
            parts.append(table[:, self.env_element, self.env_obstacle])
        if len(self.combo_start):
            difference = spheres[:, self.combo_s] - spheres[:, self.combo_u]
            gaps = np.sqrt(np.einsum('tci,tci->tc', difference, difference)) - self.combo_radii
            parts.append(np.minimum.reduceat(gaps, self.combo_start, axis=1))
        if not parts:
            return np.zeros((count, 0))
        return np.concatenate(parts, axis=1) - self.padding

    # -- narrow phase ----------------------------------------------------------------------
    def _clearance(self, transforms, t, k, placed):
        """
        Return the exact clearance of pair ``k`` at sample ``t``.

        The fcl distance minus padding; fcl measures no depth, so overlapping shapes count as
        distance 0. ``placed`` (:meth:`_placement`) holds this thread's objects and the ones
        already moved to sample ``t``.
        """
        objects, at = placed.objects, placed.at
        first, second = self._pairs[k]
        for obj in (first, second):
            if obj < self.n_elements and at[obj] != t:
                T = transforms[t, obj]
                objects[obj].setRotation(T[:3, :3])
                objects[obj].setTranslation(T[:3, 3])
                at[obj] = t
        distance = self._fcl.distance(objects[first], objects[second], self._request,
                                      self._fcl.DistanceResult())
        return max(distance, 0.0) - self._pair_padding[k]

    def _transforms(self, q):
        return self.robot.element_transforms(np.atleast_2d(q))

    def _batches(self, q):
        """Yield ``(first row, element transforms)`` of ``q`` (T, n) in :attr:`batch` rows."""
        q = np.atleast_2d(q)
        for start in range(0, len(q), self.batch):
            yield start, self._transforms(q[start:start + self.batch])

    def _collisions(self, q):
        """
        Yield ``(sample index, pair, clearance)`` of each colliding configuration of ``q``.

        ``q`` is (T, n). The configurations come in order, each with the first colliding pair
        found, pairs tried from the smallest bound (the fcl distance only where the first pass
        cannot decide).
        """
        if self.n_pairs == 0:
            return
        for start, transforms in self._batches(q):
            bounds = self.bounds(transforms)
            placed = self._placement()
            for t in np.flatnonzero((bounds <= 0).any(axis=1)):
                candidates = np.flatnonzero(bounds[t] <= 0)
                for k in candidates[np.argsort(bounds[t, candidates])]:
                    clearance = self._clearance(transforms, t, k, placed)
                    if clearance <= 0:
                        yield start + int(t), k, clearance
                        break

    def first_collision(self, q):
        """
        Return ``(sample index, Contact)`` of the first colliding configuration, or None.

        The configurations are the rows of ``q`` (T, n).
        """
        for t, k, clearance in self._collisions(q):
            return t, self.pair_contact(k, clearance)
        return None

    def collision_mask(self, q):
        """(T,) True where configuration ``q[t]`` collides."""
        mask = np.zeros(len(np.atleast_2d(q)), dtype=bool)
        for t, _, _ in self._collisions(q):
            mask[t] = True
        return mask

    def clearances(self, q, scaled=False, cap=np.inf):
        """
        (T,) clearance of each configuration and its (T,) Contact pairs.

        ``scaled``: each pair's clearance divided by its ``movers`` (1 or 2): how far any
        robot point may move before that pair can touch (the planner's step). ``cap``: where
        every remaining lower bound is at least ``cap``, the smallest bound is reported (with
        its pair) instead of an exact value: the caller needs no more than that.
        """
        count = len(np.atleast_2d(q))
        values = np.full(count, np.inf)
        contacts = [None] * count
        if self.n_pairs == 0:
            return values, contacts
        scale = self.movers if scaled else np.ones(self.n_pairs)
        for start, transforms in self._batches(q):
            bounds = self.bounds(transforms) / scale
            order = np.argsort(bounds, axis=1)
            placed = self._placement()
            for t in range(len(transforms)):
                best, pair = self._smallest(transforms, t, bounds[t], order[t], scale, cap,
                                            placed)
                values[start + t] = best
                contacts[start + t] = self.pair_contact(pair, best * scale[pair])
        return values, contacts

    def _smallest(self, transforms, t, bounds, order, scale, cap, placed):
        best, pair = np.inf, -1
        for k in order:
            if bounds[k] >= min(best, cap):
                if pair < 0 or bounds[k] < best:
                    best, pair = float(bounds[k]), int(k)
                break
            clearance = self._clearance(transforms, t, k, placed) / scale[k]
            if clearance < best:
                best, pair = clearance, int(k)
                if clearance <= 0:
                    break
        return best, pair

    def clearance_one(self, q, scaled=False, cap=np.inf):
        """
        Return ``(clearance, pair)`` of one configuration q (n,) (see :meth:`clearances`).

        ``pair`` is -1 when no pair is checked.
        """
        if self.n_pairs == 0:
            return np.inf, -1
        transforms = self.robot.element_transforms_one(np.asarray(q, dtype=float))[None]
        bounds = self.bounds(transforms)[0]
        scale = self.movers if scaled else np.ones(self.n_pairs)
        if scaled:
            bounds = bounds / scale
        return self._smallest(transforms, 0, bounds, np.argsort(bounds), scale, cap,
                              self._placement())

    def clear_of(self, q, margin, scaled=True):
        """
        Return whether configuration q (n,) has a (scaled) clearance above ``margin``.

        The clearance must be above ``margin`` on every pair: fcl is asked only about the
        pairs whose bound does not exceed the margin.
        """
        if self.n_pairs == 0:
            return True
        transforms = self.robot.element_transforms_one(np.asarray(q, dtype=float))[None]
        bounds = self.bounds(transforms)[0]
        scale = self.movers if scaled else np.ones(self.n_pairs)
        if scaled:
            bounds = bounds / scale
        candidates = np.flatnonzero(bounds <= margin)
        placed = self._placement()
        for k in candidates[np.argsort(bounds[candidates])]:
            if self._clearance(transforms, 0, k, placed) / scale[k] <= margin:
                return False
        return True

    def all_clear(self, q, margin, scaled=True):
        """
        Return whether every configuration of ``q`` (T, n) clears ``margin``.

        Each must have a (scaled) clearance above ``margin``: one broad phase for all of them
        (per batch of :attr:`batch` rows), then fcl on the undecided (sample, pair)
        candidates, the most doubtful (smallest bound) first, stopping at the first that
        fails.
        """
        if self.n_pairs == 0:
            return True
        scale = self.movers if scaled else np.ones(self.n_pairs)
        for _, transforms in self._batches(q):
            bounds = self.bounds(transforms)
            if scaled:
                bounds = bounds / scale
            rows, pairs = np.nonzero(bounds <= margin)
            if len(rows) == 0:
                continue
            placed = self._placement()
            for k in np.argsort(bounds[rows, pairs], kind='stable'):
                t, pair = int(rows[k]), int(pairs[k])
                if self._clearance(transforms, t, pair, placed) / scale[pair] <= margin:
                    return False
        return True

    def lower_bounds(self, q, scaled=True):
        """
        Return the (T,) lower bound of each configuration's (scaled) clearance.

        From the broad phase alone (no fcl): at most the exact value.
        """
        if self.n_pairs == 0:
            return np.full(len(np.atleast_2d(q)), np.inf)
        lowest = []
        for _, transforms in self._batches(q):
            bounds = self.bounds(transforms)
            if scaled:
                bounds = bounds / self.movers
            lowest.append(bounds.min(axis=1))
        return np.concatenate(lowest)
