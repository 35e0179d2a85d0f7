r"""
The robot's collision geometry: URDF ``<collision>`` elements placed by forward kinematics.

Every link below ``base_link`` gets its frame from the product of the joint origins and
motions on its path from the base, as in :mod:`traj_node.cartesian.chain` (whose tip frame
this reproduces), but for *every* link of the tree, branches included:

.. math:: {}^{0}T_{l}(q) = {}^{0}T_{p(l)}(q) \; O_l \; M_l(q_{j(l)})

with :math:`p(l)` the parent link, :math:`O_l` the origin of the joint above :math:`l` and
:math:`M_l` its motion (identity for a fixed joint, or for a movable joint the caller does
not plan: that one is held at 0). A collision element :math:`e` on link :math:`l` sits at
:math:`{}^{0}T_l(q) \, E_e` (its ``<origin>``).

**Sweep bound.** Between two configurations every point of the robot moves at most

.. math:: \lVert \Delta p \rVert \le \sum_j r_j \, |\Delta q_j|

along the straight segment (and, for a trajectory, with :math:`|\Delta q_j|` replaced by
:math:`\int |\dot q_j| \, dt`). For a revolute joint the point's velocity due to it is
:math:`\dot q_j \, z_j \times (p - o_j)`, so :math:`r_j` is any bound on the distance from
joint :math:`j`'s origin to the points it moves: here the sum of the joint-origin offsets
from it to the element, the element's offset and its bounding radius (plus the travel of
prismatic joints in between), maximised over the elements below it; :math:`r_j = 1` for a
prismatic joint. The checker and the planner step by this bound (:attr:`RobotGeometry.lever_arms`).
"""

import math
import os

import numpy as np

from . import geometry
from ..cartesian.poses import origin_transform
from ..cartesian.robot_model import RobotModel
from ..core import InvalidInputError, joint_names_list

FIXED, REVOLUTE, PRISMATIC = 'fixed', 'revolute', 'prismatic'


def _pose_of(origin):
    xyz = [0.0, 0.0, 0.0] if origin is None or origin.xyz is None else origin.xyz
    rpy = [0.0, 0.0, 0.0] if origin is None or origin.rpy is None else origin.rpy
    return origin_transform(xyz, rpy)


def resolve_mesh_path(filename, directory, link):
    """
    Resolve a URDF mesh ``filename`` to a local path.

    ``package://`` through the ament index, ``file://`` as it is, a relative path from
    ``directory``.
    """
    if filename.startswith('package://'):
        package, _, rest = filename[len('package://'):].partition('/')
        try:
            from ament_index_python.packages import get_package_share_directory

            return os.path.join(get_package_share_directory(package), rest)
        except Exception as error:  # not installed, or no ament index here
            raise InvalidInputError(
                f"link '{link}': mesh '{filename}' cannot be found: package '{package}' "
                f'is not in the ament index ({type(error).__name__})') from None
    if filename.startswith('file://'):
        return filename[len('file://'):]
    return filename if os.path.isabs(filename) else os.path.join(directory, filename)


def _shape_of(urdf_geometry, link, directory):
    from urdf_parser_py import urdf as model

    field = f"link '{link}' collision"
    if isinstance(urdf_geometry, model.Box):
        return geometry.box(urdf_geometry.size, f'{field} box size')
    if isinstance(urdf_geometry, model.Sphere):
        return geometry.sphere(urdf_geometry.radius, f'{field} sphere radius')
    if isinstance(urdf_geometry, model.Cylinder):
        return geometry.cylinder(urdf_geometry.radius, urdf_geometry.length,
                                 f'{field} cylinder')
    if isinstance(urdf_geometry, model.Mesh):
        path = resolve_mesh_path(urdf_geometry.filename, directory, link)
        scale = urdf_geometry.scale if urdf_geometry.scale is not None else 1.0
        return geometry.mesh_from_file(path, scale, f'{field} mesh', f'{field} mesh scale')
    raise InvalidInputError(
        f'{field} has geometry {type(urdf_geometry).__name__}: only box, sphere, cylinder '
        'and mesh are supported')


class CollisionElement:
    """One ``<collision>`` of a link: ``shape`` at ``origin`` (4, 4) in the link frame."""

    __slots__ = ('link', 'shape', 'origin')

    def __init__(self, link, shape, origin):
        self.link = link
        self.shape = shape
        self.origin = np.asarray(origin, dtype=float)

    def __repr__(self):
        return f'CollisionElement({self.link!r}, {self.shape!r})'


class RobotGeometry:
    """
    The links of a robot below ``base_link``, their joints and collision elements.

    :param link_names: the L links, base first, every parent before its children.
    :param parents: (L,) index of each link's parent link (-1 for the base).
    :param origins: (L, 4, 4) origin of the joint above each link (identity for the base).
    :param joint_types: L of "fixed" / "revolute" / "prismatic" (a joint not planned counts
        as fixed at 0).
    :param axes: (L, 3) unit joint axes in the joint frame (zeros where fixed).
    :param joint_columns: (L,) column of the link's joint in the planned configuration
        vector, -1 where fixed.
    :param joint_names: the n planned joints, in configuration order.
    :param position_limits: (n, 2) lower/upper (±inf where unlimited).
    :param elements: the :class:`CollisionElement` s.
    :param base_link: the frame every pose is given in.
    """

    def __init__(self, link_names, parents, origins, joint_types, axes, joint_columns,
                 joint_names, position_limits, elements, base_link):
        self.link_names = list(link_names)
        self.parents = np.asarray(parents, dtype=int)
        self.origins = np.asarray(origins, dtype=float)
        self.joint_types = list(joint_types)
        self.axes = np.asarray(axes, dtype=float)
        self.joint_columns = np.asarray(joint_columns, dtype=int)
        self.joint_names = list(joint_names)
        self.position_limits = np.asarray(position_limits, dtype=float).reshape(-1, 2)
        self.elements = list(elements)
        self.base_link = base_link
        self._index = {name: i for i, name in enumerate(self.link_names)}
        self.element_links = np.array([self._index[e.link] for e in self.elements], dtype=int)
        self._build_tables()

    # -- construction ----------------------------------------------------------------------
    @classmethod
    def from_urdf(cls, urdf, base_link, joint_names=None):
        """
        Build the geometry of the URDF below ``base_link``.

        ``urdf``: a :class:`~traj_node.cartesian.robot_model.RobotModel`, or XML text or a
        file path (parsed once, see :meth:`RobotModel.from_urdf`).

        :param joint_names: the planned joints, in configuration order; each must be a
            revolute, continuous or prismatic joint below ``base_link``. Other movable joints
            are held at 0. None: every movable joint below the base, in URDF order.
        """
        model = RobotModel.from_urdf(urdf)
        robot, directory = model.urdf, model.directory
        links = {link.name: link for link in robot.links}
        if base_link not in links:
            raise InvalidInputError(
                f"robot.base_link is '{base_link}': not a link of the URDF "
                f"(links: {', '.join(sorted(links))})")
        children = {}
        for joint in robot.joints:
            children.setdefault(joint.parent, []).append(joint)
        order, joints_above = [base_link], [None]
        k = 0
        while k < len(order):
            for joint in children.get(order[k], []):
                order.append(joint.child)
                joints_above.append(joint)
            k += 1
        movable = [j.name for j in joints_above[1:] if j.type in ('revolute', 'continuous',
                                                                  'prismatic')]
        if joint_names is None:
            joint_names = movable
        joint_names = joint_names_list(joint_names)
        for name in joint_names:
            if name not in movable:
                raise InvalidInputError(
                    f"joint '{name}' is not a revolute, continuous or prismatic joint below "
                    f"'{base_link}' in the URDF (movable joints: {', '.join(movable) or 'none'})")
        column = {name: i for i, name in enumerate(joint_names)}
        index = {name: i for i, name in enumerate(order)}
        parents, origins, types, axes, columns = [-1], [np.eye(4)], [FIXED], [np.zeros(3)], [-1]
        limits = np.tile([-np.inf, np.inf], (len(joint_names), 1))
        for joint in joints_above[1:]:
            if joint.type not in ('revolute', 'continuous', 'prismatic', 'fixed'):
                raise InvalidInputError(
                    f"joint '{joint.name}' is of type '{joint.type}': only revolute, "
                    'continuous, prismatic and fixed joints are supported')
            parents.append(index[joint.parent])
            origins.append(_pose_of(joint.origin))
            if joint.name not in column:
                types.append(FIXED)
                axes.append(np.zeros(3))
                columns.append(-1)
                continue
            axis = np.asarray(joint.axis if joint.axis is not None else [1.0, 0.0, 0.0], float)
            if np.linalg.norm(axis) == 0:
                raise InvalidInputError(f"joint '{joint.name}' has a zero axis")
            types.append(PRISMATIC if joint.type == 'prismatic' else REVOLUTE)
            axes.append(axis / np.linalg.norm(axis))
            columns.append(column[joint.name])
            limit = joint.limit
            if joint.type != 'continuous' and limit is not None and (
                    limit.lower is not None or limit.upper is not None):
                limits[column[joint.name]] = [limit.lower or 0.0, limit.upper or 0.0]
        elements = []
        for name in order:
            for collision in links[name].collisions or []:
                if collision.geometry is None:
                    continue
                elements.append(CollisionElement(
                    name, _shape_of(collision.geometry, name, directory),
                    _pose_of(collision.origin)))
        return cls(order, parents, origins, types, axes, columns, joint_names, limits, elements,
                   base_link)

    # -- state -----------------------------------------------------------------------------
    def __getstate__(self):
        return {key: getattr(self, key) for key in (
            'link_names', 'parents', 'origins', 'joint_types', 'axes', 'joint_columns',
            'joint_names', 'position_limits', 'elements', 'base_link')}

    def __setstate__(self, state):
        self.__init__(**state)

    @property
    def n_joints(self):
        return len(self.joint_names)

    def link_index(self, name):
        return self._index[name]

    def has_link(self, name):
        return name in self._index

    # -- kinematics ------------------------------------------------------------------------
    def _build_tables(self):
        r"""
        Build the three (L, 4, 4) tables of the links' poses :math:`O_l M_l(q)`.

        Each link's :math:`O_l M_l(q)` as :math:`A_l + \sin q \, B_l + (1 - \cos q) C_l`
        (Rodrigues, :math:`M = I + \sin q K + (1 - \cos q) K^2` with :math:`K` the axis'
        cross-product matrix) or :math:`A_l + q B_l` (prismatic): three (L, 4, 4) tables,
        so a configuration costs a few small products, not a rotation built per call.
        """
        count = len(self.link_names)
        A = self.origins.copy()
        B = np.zeros((count, 4, 4))
        C = np.zeros((count, 4, 4))
        for link in range(count):
            if self.joint_columns[link] < 0:
                continue
            x, y, z = self.axes[link]
            if self.joint_types[link] == PRISMATIC:
                P = np.zeros((4, 4))
                P[:3, 3] = self.axes[link]
                B[link] = self.origins[link] @ P
            else:
                K = np.zeros((4, 4))
                K[:3, :3] = [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]
                B[link] = self.origins[link] @ K
                C[link] = self.origins[link] @ K @ K
        self._tables = A, B, C
        self._revolute = [self.joint_types[link] == REVOLUTE for link in range(count)]
        self._element_origins = (np.stack([e.origin for e in self.elements]) if self.elements
                                 else np.zeros((0, 4, 4)))

    def link_frames(self, q):
        """(T, L, 4, 4) frame of every link in ``base_link`` for q (T, n) (or (n,) -> (1, ...))."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        count = len(q)
        A, B, C = self._tables
        frames = np.empty((count, len(self.link_names), 4, 4))
        frames[:, 0] = A[0]
        for link in range(1, len(self.link_names)):
            column = self.joint_columns[link]
            if column < 0:
                local = A[link]
            elif self._revolute[link]:
                angle = q[:, column, None, None]
                local = A[link] + np.sin(angle) * B[link] + (1.0 - np.cos(angle)) * C[link]
            else:
                local = A[link] + q[:, column, None, None] * B[link]
            frames[:, link] = frames[:, self.parents[link]] @ local
        return frames

    def element_transforms(self, q):
        """(T, E, 4, 4) pose of every collision element in ``base_link``."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 1 or len(q) == 1:
            return self.element_transforms_one(q.reshape(-1))[None]
        frames = self.link_frames(q)
        return frames[:, self.element_links] @ self._element_origins

    def element_transforms_one(self, q):
        """
        Return the (E, 4, 4) element poses of one configuration q (n,).

        The same products on 4x4 matrices, without the batch axis (the planner asks one state
        at a time).
        """
        A, B, C = self._tables
        frames = [A[0]]
        for link in range(1, len(self.link_names)):
            column = self.joint_columns[link]
            if column < 0:
                local = A[link]
            elif self._revolute[link]:
                angle = q[column]
                local = A[link] + math.sin(angle) * B[link] + (1.0 - math.cos(angle)) * C[link]
            else:
                local = A[link] + q[column] * B[link]
            frames.append(frames[self.parents[link]] @ local)
        if not self.elements:
            return np.zeros((0, 4, 4))
        return np.stack([frames[link] for link in self.element_links]) @ self._element_origins

    # -- structure -------------------------------------------------------------------------
    def path_to_base(self, link):
        """Link indices from ``link`` (index) up to the base, ``link`` first."""
        path = [link]
        while self.parents[path[-1]] >= 0:
            path.append(int(self.parents[path[-1]]))
        return path

    def moves_between(self, a, b):
        """
        Return whether a planned joint lies between links ``a`` and ``b`` (indices).

        False for links welded together by fixed (or held) joints, whose relative pose never
        changes.
        """
        up_a, up_b = self.path_to_base(a), self.path_to_base(b)
        common = set(up_a) & set(up_b)
        for path in (up_a, up_b):
            for link in path:
                if link in common:
                    break
                if self.joint_columns[link] >= 0:
                    return True
        return False

    def geometry_parent(self, link):
        """Return the nearest link above ``link`` (index) that has collision geometry, or -1."""
        with_geometry = set(self.element_links.tolist())
        parent = self.parents[link]
        while parent >= 0 and parent not in with_geometry:
            parent = self.parents[parent]
        return int(parent)

    def prismatic_reach(self, travel=None):
        """
        Return the (n,) farthest a prismatic joint carries the links below it, m (0 elsewhere).

        That is max(abs(lower), abs(upper)) of its travel: the URDF's position limits, or,
        with ``travel`` (n, 2) (the range the configurations are confined to, in the robot's
        joint order), the larger of the two, so that configurations beyond the URDF's travel
        (wider position limits given to a planner) are covered too. ``inf`` where the travel
        has no bound.
        """
        prismatic = self.prismatic_joints
        reach = np.where(prismatic, np.abs(self.position_limits).max(axis=1), 0.0)
        if travel is not None:
            given = np.abs(np.asarray(travel, dtype=float).reshape(-1, 2)).max(axis=1)
            # A URDF joint without limits would be bounded by the travel alone (the engine
            # refuses a prismatic joint without limits before it asks, so none reaches here).
            reach = np.where(prismatic, np.where(np.isfinite(reach), np.maximum(reach, given),
                                                 given), 0.0)
        return reach

    @property
    def prismatic_joints(self):
        """(n,) bool: True for the planned joints that are prismatic."""
        mask = np.zeros(self.n_joints, dtype=bool)
        for link, column in enumerate(self.joint_columns):
            if column >= 0 and self.joint_types[link] == PRISMATIC:
                mask[column] = True
        return mask

    def lever_arms(self, padding=0.0, travel=None):
        """
        (n,) :math:`r_j` of the module docstring: m/rad (revolute) or 1 (prismatic).

        ``padding`` grows every bounding radius. A joint that moves no geometry gets 0. The
        travel of each prismatic joint is :meth:`prismatic_reach` (of ``travel`` if given).
        """
        travels = self.prismatic_reach(travel)
        arms = np.zeros(self.n_joints)
        for e, element in enumerate(self.elements):
            centre, radius = element.shape.bounding_sphere()
            reach = float(np.linalg.norm(element.origin[:3, :3] @ centre
                                         + element.origin[:3, 3])) + radius + padding
            # Walk up from the element's link: every planned joint passed gets the reach so
            # far; the offset of the joint above each link (and a prismatic joint's travel)
            # adds to the reach of the joints higher up.
            for link in self.path_to_base(int(self.element_links[e])):
                column = self.joint_columns[link]
                if column >= 0:
                    if self.joint_types[link] == PRISMATIC:
                        arms[column] = 1.0
                        reach += travels[column]
                    else:
                        arms[column] = max(arms[column], reach)
                reach += float(np.linalg.norm(self.origins[link][:3, 3]))
        return arms
