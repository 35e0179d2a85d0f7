r"""
A serial kinematic chain: forward kinematics and the geometric Jacobian.

The chain is the product of fixed transforms and joint motions, base to tip:

.. math:: T(q) = F_0 \, M_1(q_1) \, F_1 \, M_2(q_2) \cdots M_n(q_n) \, F_n

where :math:`F_k` are the fixed parts (URDF joint origins, fixed joints, DH link parameters)
and :math:`M_i` a rotation about (revolute, continuous) or translation along (prismatic) the
joint's unit axis in its own frame. The geometric Jacobian in the base frame (Spong §4.6),
linear rows first, with :math:`z_i` the joint axis and :math:`o_i` the joint frame origin:

.. math:: J_i = \begin{bmatrix} z_i \times (p - o_i) \\ z_i \end{bmatrix} \text{(revolute)},
          \quad J_i = \begin{bmatrix} z_i \\ 0 \end{bmatrix} \text{(prismatic)}

Built from a URDF (:meth:`KinematicChain.from_urdf`, through a
:class:`~.robot_model.RobotModel`) or from standard DH rows (:meth:`KinematicChain.from_dh`,
:math:`A_i = R_z(\theta_i) T_z(d_i) T_x(a_i) R_x(\alpha_i)`).
"""

import numpy as np

from .kernel import ChainKernel
from .poses import origin_transform, rotation_about_axis
from .robot_model import RobotModel
from ..core import finite_array, InvalidInputError

# Samples whose batched FK or Jacobian is computed at once: their joint frames are a few
# megabytes, and stay in the caches.
BATCH = 4096

REVOLUTE, PRISMATIC = 'revolute', 'prismatic'


def _dh_transform(a, alpha, d, theta):
    r"""Return the standard DH link transform :math:`R_z(\theta) T_z(d) T_x(a) R_x(\alpha)`."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


class KinematicChain:
    r"""
    Serial chain of ``n`` movable joints.

    :param fixed: (n + 1, 4, 4) fixed transforms :math:`F_0 \ldots F_n`.
    :param axes: (n, 3) unit joint axes, each in its joint's frame.
    :param joint_types: n of "revolute" / "prismatic" (continuous joints are revolute with
        infinite position limits).
    :param joint_names: the n movable joint names, base to tip.
    :param position_limits: (n, 2) lower/upper, ±inf where unlimited.
    :param velocity_limits: (n,) or None.
    """

    def __init__(self, fixed, axes, joint_types, joint_names, position_limits=None,
                 velocity_limits=None, base_link='base', tip_link='tip'):
        self.fixed = np.asarray(fixed, dtype=float)
        self.axes = np.asarray(axes, dtype=float).reshape(-1, 3)
        n = len(joint_names)
        if n == 0:
            raise InvalidInputError(
                f'chain {base_link} -> {tip_link} has no movable joint: nothing to plan'
            )
        self.joint_types = list(joint_types)
        self.joint_names = list(joint_names)
        self.is_prismatic = np.array([t == PRISMATIC for t in self.joint_types])
        self.position_limits = (np.tile([-np.inf, np.inf], (n, 1)) if position_limits is None
                                else np.asarray(position_limits, dtype=float))
        self.velocity_limits = (None if velocity_limits is None
                                else np.asarray(velocity_limits, dtype=float))
        self.base_link, self.tip_link = base_link, tip_link
        norms = np.maximum(np.linalg.norm(self.axes, axis=1, keepdims=True), 1e-300)
        # Rodrigues needs a unit axis (the batched path normalises in rotation_about_axis).
        unit_axes = np.where(self.is_prismatic[:, None], self.axes, self.axes / norms)
        # One configuration at a time (the IK loop) in plain floats: see :mod:`.kernel`.
        self.kernel = ChainKernel(self.fixed, unit_axes, self.is_prismatic)

    @property
    def n_joints(self):
        return len(self.joint_names)

    # -- construction ----------------------------------------------------------------------
    @classmethod
    def from_dh(cls, rows, joint_names=None):
        """
        Build a chain from standard DH parameters.

        ``rows``: per joint a mapping with ``a``, ``alpha``, ``d``, ``theta`` (offsets) and
        optional ``type`` ("revolute" default, or "prismatic"), or a tuple
        ``(a, alpha, d, theta[, type])``. The joint variable adds to theta (revolute) or d.
        """
        fixed, axes, types = [np.eye(4)], [], []
        for i, row in enumerate(rows):
            if isinstance(row, dict):
                unknown = sorted(set(row) - {'a', 'alpha', 'd', 'theta', 'type'})
                if unknown:
                    raise InvalidInputError(f'dh[{i}].{unknown[0]} is not a DH field '
                                            '(known: a, alpha, d, theta, type)')
                values = [row.get(k, 0.0) for k in ('a', 'alpha', 'd', 'theta')]
                kind = row.get('type', REVOLUTE)
            else:
                values, kind = list(row[:4]), (row[4] if len(row) > 4 else REVOLUTE)
            a, alpha, d, theta = finite_array(values, f'dh[{i}]', shape=(4,))
            if kind not in (REVOLUTE, PRISMATIC):
                raise InvalidInputError(
                    f"dh[{i}].type is '{kind}': must be 'revolute' or 'prismatic'")
            # The joint moves about/along the z of the previous frame, then the link's fixed
            # part follows: A = Rz(theta) Tz(d) [joint motion] Tx(a) Rx(alpha).
            fixed[-1] = fixed[-1] @ _dh_transform(0.0, 0.0, d, theta)
            axes.append([0.0, 0.0, 1.0])
            types.append(kind)
            fixed.append(_dh_transform(a, alpha, 0.0, 0.0))
        names = joint_names or [f'joint{i + 1}' for i in range(len(types))]
        return cls(fixed, axes, types, names)

    @classmethod
    def from_urdf(cls, urdf, base_link, tip_link):
        """
        Build the chain ``base_link`` → ``tip_link`` of a URDF.

        ``urdf``: a :class:`~.robot_model.RobotModel`, or XML text or a file path (parsed
        once, see :meth:`RobotModel.from_urdf`).
        """
        robot = RobotModel.from_urdf(urdf).urdf
        links = {link.name for link in robot.links}
        for field, name in (('base_link', base_link), ('tip_link', tip_link)):
            if not isinstance(name, str):
                raise InvalidInputError(
                    f'robot.{field} is {name!r}: must be a link name (a string)')
            if name not in links:
                raise InvalidInputError(
                    f"robot.{field} is '{name}': not a link of the URDF "
                    f"(links: {', '.join(sorted(links))})")
        parent_joint = {joint.child: joint for joint in robot.joints}
        path, link = [], tip_link
        while link != base_link:
            if link not in parent_joint:
                raise InvalidInputError(
                    f"robot.tip_link '{tip_link}' is not below base_link '{base_link}' "
                    'in the URDF tree')
            joint = parent_joint[link]
            path.append(joint)
            link = joint.parent
        path.reverse()
        fixed, axes, types, names, lower_upper, velocities = [np.eye(4)], [], [], [], [], []
        for joint in path:
            origin = joint.origin
            xyz = [0.0, 0.0, 0.0] if origin is None or origin.xyz is None else origin.xyz
            rpy = [0.0, 0.0, 0.0] if origin is None or origin.rpy is None else origin.rpy
            fixed[-1] = fixed[-1] @ origin_transform(xyz, rpy)
            if joint.type == 'fixed':
                continue
            if joint.type not in ('revolute', 'continuous', 'prismatic'):
                raise InvalidInputError(
                    f"joint '{joint.name}' is of type '{joint.type}': only revolute, "
                    'continuous, prismatic and fixed joints are supported')
            axis = np.asarray(joint.axis if joint.axis is not None else [1.0, 0.0, 0.0], float)
            if np.linalg.norm(axis) == 0:
                raise InvalidInputError(f"joint '{joint.name}' has a zero axis")
            axes.append(axis / np.linalg.norm(axis))
            types.append(PRISMATIC if joint.type == 'prismatic' else REVOLUTE)
            names.append(joint.name)
            limit = joint.limit
            if joint.type == 'continuous' or limit is None or (
                    limit.lower is None and limit.upper is None):
                lower_upper.append([-np.inf, np.inf])
            else:
                lower_upper.append([limit.lower or 0.0, limit.upper or 0.0])
            velocities.append(np.inf if limit is None or not limit.velocity
                              else float(limit.velocity))
            fixed.append(np.eye(4))
        velocity_limits = np.array(velocities) if np.isfinite(velocities).any() else None
        return cls(fixed, axes, types, names, lower_upper, velocity_limits,
                   base_link=base_link, tip_link=tip_link)

    # -- kinematics ------------------------------------------------------------------------
    def check_positions(self, q, field='start_positions'):
        """(n,) or (T, n) joint positions validated for length and finiteness."""
        q = finite_array(q, field)
        if q.shape[-1:] != (self.n_joints,) or q.ndim > 2:
            raise InvalidInputError(
                f'{field} has shape {q.shape}: expected ({self.n_joints},) for the joints '
                f'{self.joint_names}')
        return q

    def _motion(self, i, q_i):
        """(T, 4, 4) joint motion of joint ``i`` for positions (T,)."""
        T = np.tile(np.eye(4), (len(q_i), 1, 1))
        if self.is_prismatic[i]:
            T[:, :3, 3] = np.multiply.outer(q_i, self.axes[i])
        else:
            T[:, :3, :3] = rotation_about_axis(self.axes[i], q_i)
        return T

    def frames(self, q):
        """
        Return the joint frames and the tip transform.

        Joint frames (T, n, 4, 4) (after F_{i-1}, before M_i) and the tip (T, 4, 4).
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        T = np.broadcast_to(self.fixed[0], (len(q), 4, 4)).copy()
        joint_frames = np.empty((len(q), self.n_joints, 4, 4))
        for i in range(self.n_joints):
            joint_frames[:, i] = T
            T = T @ self._motion(i, q[:, i]) @ self.fixed[i + 1]
        return joint_frames, T

    def forward(self, q):
        """
        Tip transform (4, 4) for q (n,), or (T, 4, 4) for q (T, n).

        Many samples are taken :data:`BATCH` at a time (the same numbers): the joint frames
        of all of them at once would be the tips' size times the joint count.
        """
        return self._batched(np.asarray(q, dtype=float), lambda block: self.frames(block)[1],
                             (4, 4))

    def jacobian(self, q):
        """
        Geometric Jacobian (6, n) in the base frame, linear rows first (or (T, 6, n)).

        Many samples are taken :data:`BATCH` at a time, as by :meth:`forward`.
        """
        return self._batched(np.asarray(q, dtype=float), self._jacobian, (6, self.n_joints))

    def _batched(self, q, function, shape):
        """
        Return ``function`` of the samples q (T, n), :data:`BATCH` at a time, (T, *shape).

        One configuration q (n,) gives its ``shape`` result; any other input is handed to
        ``function`` as it is (a 0-d q of a one-joint chain: a batch of one).
        """
        if q.ndim != 2:
            result = function(q)
            return result[0] if q.ndim == 1 else result
        if len(q) <= BATCH:
            return function(q)
        result = np.empty((len(q), *shape))
        for start in range(0, len(q), BATCH):
            result[start:start + BATCH] = function(q[start:start + BATCH])
        return result

    def _jacobian(self, q):
        """Return the Jacobians (T, 6, n) of q (n,) or (T, n)."""
        joint_frames, tip = self.frames(q)
        z = np.einsum('tnij,nj->tni', joint_frames[:, :, :3, :3], self.axes)
        lever = tip[:, None, :3, 3] - joint_frames[:, :, :3, 3]
        linear = np.where(self.is_prismatic[None, :, None], z, np.cross(z, lever))
        angular = np.where(self.is_prismatic[None, :, None], 0.0, z)
        return np.concatenate([linear, angular], axis=2).transpose(0, 2, 1)
