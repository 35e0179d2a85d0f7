r"""
Pose maths: homogeneous transforms, unit quaternions (x, y, z, w), axis-angle.

A Cartesian straight line between hand frames :math:`T_i` and :math:`T_f` (Niku 3e §7, "Straight-
Line Trajectory"; Mittal & Nagrath §7.3) is described by the total transformation

.. math:: T_f = T_i R \quad\Rightarrow\quad R = T_i^{-1} T_f

whose rotation part is one rotation by :math:`\theta` about a unit axis :math:`k` (expressed in
the hand frame of :math:`T_i`). Niku's third alternative executes the translation and this
single rotation simultaneously:

.. math:: T(u) = \begin{bmatrix} R_i \,\mathrm{Rot}(k, u\theta) & p_i + u (p_f - p_i) \\
          0 & 1 \end{bmatrix}, \quad u \in [0, 1]

which is exactly the quaternion slerp between the two orientations. Niku's second alternative
(Paul's drive transform) splits the rotation into one that aligns the approach vector ``a``
and one about the (new) approach vector: :func:`two_rotation_decomposition`.
Shapes: positions (3,), quaternions (4,) x, y, z, w, rotations (3, 3), transforms (4, 4);
functions marked "vectorised" accept a leading (T,) axis.
"""

import numpy as np
from scipy.spatial.transform import Rotation

from ..core import finite_array, InvalidInputError

# Below this the rotation axis of a (near) identity rotation is undefined; we report z.
ANGLE_EPSILON = 1e-12


def origin_transform(xyz, rpy):
    """
    Return the URDF origin transform (4, 4).

    Translation, then fixed-axis roll-pitch-yaw :math:`R_z(y) R_y(p) R_x(r)`.
    """
    roll, pitch, yaw = rpy
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    T = np.eye(4)
    T[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    T[:3, 3] = xyz
    return T


def unit_quaternion(quaternion, field='orientation'):
    """Return a validated (4,) unit quaternion (x, y, z, w); a norm far from 1 is rejected."""
    q = finite_array(quaternion, field, shape=(4,))
    norm = np.linalg.norm(q)
    if abs(norm - 1.0) > 1e-3:
        raise InvalidInputError(
            f'{field} is {q.tolist()} with norm {norm:.6g}: must be a unit quaternion '
            '(x, y, z, w)'
        )
    return q / norm


def rotation_matrix(quaternion):
    """(3, 3) rotation matrix of a quaternion (x, y, z, w); vectorised over (T, 4)."""
    return Rotation.from_quat(quaternion).as_matrix()


def quaternion(rotation):
    """Quaternion (x, y, z, w) of a (3, 3) rotation (vectorised over (T, 3, 3)), w >= 0."""
    q = Rotation.from_matrix(rotation).as_quat()
    # One sign per rotation so outputs are comparable sample to sample.
    return np.where(q[..., 3:4] < 0, -q, q)


def continuous_quaternions(quaternions):
    """
    Return a (T, 4) quaternion sequence with the sign of each chosen next to its predecessor.

    q and -q are the same rotation; :func:`quaternion` picks w >= 0 per rotation, which flips
    the whole quaternion between neighbouring samples whose w changes sign. Here the first
    keeps its sign and each next one is negated when its dot product with the previous one
    (as output) is negative, so the sequence is continuous along a path.
    """
    q = np.array(quaternions, dtype=float)
    if q.ndim != 2 or len(q) < 2:
        return q
    flips = np.einsum('ij,ij->i', q[1:], q[:-1]) < 0
    signs = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
    return q * signs[:, None]


def transform(position, orientation=None):
    """(4, 4) homogeneous transform from a position (3,) and a quaternion (4,) or (3, 3) matrix."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(position, dtype=float)
    if orientation is not None:
        orientation = np.asarray(orientation, dtype=float)
        T[:3, :3] = orientation if orientation.shape == (3, 3) else rotation_matrix(orientation)
    return T


def invert(T):
    """Inverse of a homogeneous transform: :math:`[R^T, -R^T p]`."""
    T = np.asarray(T, dtype=float)
    inverse = np.eye(4)
    inverse[:3, :3] = T[:3, :3].T
    inverse[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inverse


def pose(T):
    """``(position (3,), quaternion (4,))`` of a homogeneous transform."""
    T = np.asarray(T, dtype=float)
    return T[:3, 3].copy(), quaternion(T[:3, :3])


def axis_angle(rotation):
    r"""
    ``(axis (3,), angle)`` of a rotation matrix, angle in [0, pi].

    .. math:: \cos\theta = \frac{\operatorname{tr} R - 1}{2}, \quad
              k = \frac{1}{2 \sin\theta} (r_{32} - r_{23}, r_{13} - r_{31}, r_{21} - r_{12})

    (Niku eq. 2.xx / Craig eq. 2.80; computed through the rotation vector for accuracy near 0
    and pi). For the identity the axis is arbitrary and (0, 0, 1) is returned.
    """
    rotation_vector = Rotation.from_matrix(rotation).as_rotvec()
    angle = float(np.linalg.norm(rotation_vector))
    if angle < ANGLE_EPSILON:
        return np.array([0.0, 0.0, 1.0]), 0.0
    return rotation_vector / angle, angle


def rotation_about_axis(axis, angle):
    r"""
    Rodrigues: :math:`\mathrm{Rot}(k, \theta) = I + \sin\theta K + (1 - \cos\theta) K^2`.

    Vectorised over ``angle`` (T,) → (T, 3, 3).
    """
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    return Rotation.from_rotvec(np.multiply.outer(np.asarray(angle, float), k)).as_matrix()


def relative_transform(initial, final):
    """Niku's total transformation :math:`R = T_i^{-1} T_f` (4, 4)."""
    return invert(initial) @ np.asarray(final, dtype=float)


def single_axis_rotation(initial, final):
    """
    ``(axis, angle)`` of the rotation part of :math:`T_i^{-1} T_f`.

    The axis is expressed in the frame of :math:`T_i`.
    """
    return axis_angle(relative_transform(initial, final)[:3, :3])


def interpolate_pose(initial, final, u):
    """
    Niku's straight line: translation and the single-axis rotation on one parameter ``u``.

    ``u`` scalar → (4, 4); (T,) → (T, 4, 4). Equal to slerp of the orientations (see
    :func:`slerp`) and to linear interpolation of the positions.
    """
    initial = np.asarray(initial, dtype=float)
    final = np.asarray(final, dtype=float)
    axis, angle = single_axis_rotation(initial, final)
    u_array = np.atleast_1d(np.asarray(u, dtype=float))
    result = np.tile(np.eye(4), (len(u_array), 1, 1))
    result[:, :3, :3] = initial[:3, :3] @ rotation_about_axis(axis, u_array * angle)
    result[:, :3, 3] = initial[:3, 3] + np.multiply.outer(u_array, final[:3, 3] - initial[:3, 3])
    return result[0] if np.ndim(u) == 0 else result


def slerp(q0, q1, u):
    r"""
    Spherical linear interpolation of quaternions (x, y, z, w) along the shorter arc.

    .. math:: q(u) = \frac{\sin((1-u)\Omega)}{\sin\Omega} q_0
              + \frac{\sin(u\Omega)}{\sin\Omega} q_1,
              \quad \cos\Omega = |q_0 \cdot q_1|

    ``u`` scalar → (4,), (T,) → (T, 4).
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    if np.dot(q0, q1) < 0:
        q1 = -q1
    u_array = np.atleast_1d(np.asarray(u, dtype=float))[:, None]
    cos_omega = np.clip(np.dot(q0, q1), -1.0, 1.0)
    omega = np.arccos(cos_omega)
    if omega < 1e-9:
        q = (1 - u_array) * q0 + u_array * q1
    else:
        q = (np.sin((1 - u_array) * omega) * q0 + np.sin(u_array * omega) * q1) / np.sin(omega)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q[0] if np.ndim(u) == 0 else q


def orientation_error(q_actual, q_desired):
    r"""
    Angle (rad) of the rotation between two orientations; vectorised over (T, 4).

    :math:`2 \operatorname{atan2}(|\vec q|, |q_w|)` of :math:`q_a^{-1} q_d`, accurate near zero
    (an arccos of the dot product would lose half the digits there).
    """
    relative = Rotation.from_quat(q_actual).inv() * Rotation.from_quat(q_desired)
    vector = relative.as_quat()
    return 2.0 * np.arctan2(np.linalg.norm(vector[..., :3], axis=-1), np.abs(vector[..., 3]))


def rotation_error_vector(rotation_actual, rotation_desired):
    """Base-frame rotation vector taking ``actual`` to ``desired`` (for the IK update)."""
    return Rotation.from_matrix(
        np.asarray(rotation_desired) @ np.swapaxes(np.asarray(rotation_actual), -1, -2)
    ).as_rotvec()


def two_rotation_decomposition(initial, final):
    r"""
    Niku's second alternative (Paul's drive transform): a translation and two rotations.

    The first rotation (about an axis perpendicular to both approach vectors, by the angle
    between them) aligns the approach vector :math:`a_i` with :math:`a_f`; the second turns
    the hand about its own (now final) approach vector onto the final orientation:

    .. math:: R_f = \mathrm{Rot}(m, \psi) \, R_i \, \mathrm{Rot}(z, \phi), \quad
              m = \frac{a_i \times a_f}{|a_i \times a_f|}, \; \cos\psi = a_i \cdot a_f

    Returns ``(translation (3,), align_axis (3,), align_angle, twist_angle)``; the align axis
    is in the base frame, the twist is about the hand's own z (approach) axis.
    """
    initial = np.asarray(initial, dtype=float)
    final = np.asarray(final, dtype=float)
    a_i, a_f = initial[:3, 2], final[:3, 2]
    cross = np.cross(a_i, a_f)
    sine, cosine = np.linalg.norm(cross), float(np.clip(np.dot(a_i, a_f), -1, 1))
    align_angle = float(np.arctan2(sine, cosine))
    if sine < ANGLE_EPSILON:
        # Parallel approach vectors: no alignment needed (or a half turn about the hand x).
        align_axis = initial[:3, 0] if cosine < 0 else np.array([0.0, 0.0, 1.0])
    else:
        align_axis = cross / sine
    aligned = rotation_about_axis(align_axis, align_angle) @ initial[:3, :3]
    twist = aligned.T @ final[:3, :3]
    twist_angle = float(np.arctan2(twist[1, 0], twist[0, 0]))
    return final[:3, 3] - initial[:3, 3], align_axis, align_angle, twist_angle
