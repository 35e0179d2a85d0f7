r"""
Forward kinematics and the Jacobian of ONE configuration, in plain Python floats.

The IK loop solves one sample after the other, each from the previous one, so it evaluates a
single 6-joint chain thousands of times. On 4x4 matrices every numpy call costs about a
microsecond of overhead for a few dozen flops; plain floats do the same work in a fraction.
The batched numpy path (:meth:`KinematicChain.frames`) stays the one for many samples at once.

Precomputed per joint ``i`` (the chain :math:`T = F_0 \prod_i M_i(q_i) F_{i+1}`, see
:mod:`.chain`): with Rodrigues' :math:`M_i = I + \sin q \, K_i + (1 - \cos q) K_i^2`
(:math:`K_i` the cross-product matrix of the unit axis; Murray, Li & Sastry eq. 2.14) the
link transform is affine in :math:`(\sin q, 1 - \cos q)`:

.. math:: M_i(q) F_{i+1} = A_i + \sin q \, B_i + (1 - \cos q) \, C_i, \quad
          A_i = F_{i+1}, \; B_i = K_i F_{i+1}, \; C_i = K_i^2 F_{i+1}

(:math:`K_i` padded to 4x4 with zeros, so the translation column rotates too); a prismatic
joint is :math:`A_i + q \, B_i` with :math:`B_i` the axis in the translation column. A joint
about its frame's :math:`\pm z` axis (every joint of a DH chain) is taken as
:math:`(T R_z(\pm q)) F_{i+1}` instead: :math:`T R_z` only turns the first two rotation
columns of the transform before it (FK and Jacobian of the shipped 6-DoF arm: 6.3 µs a call,
against 9.7 µs through :math:`M_i F_{i+1}`).
Transforms are 12-tuples: the top 3x4 block, row-major. The Jacobian is the geometric one of
:mod:`.chain` (Spong §4.6), returned as n columns of 6 floats (linear, then angular).
"""

import math

import numpy as np

from .poses import rotation_error_vector


def _affine12(T):
    return tuple(float(x) for x in np.asarray(T)[:3, :4].ravel())


def _cross_matrix(k):
    return np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])


def compose(t, r):
    """Return the product of two 12-tuple transforms ``t @ r``."""
    t00, t01, t02, t03, t10, t11, t12, t13, t20, t21, t22, t23 = t
    r00, r01, r02, r03, r10, r11, r12, r13, r20, r21, r22, r23 = r
    return (t00 * r00 + t01 * r10 + t02 * r20, t00 * r01 + t01 * r11 + t02 * r21,
            t00 * r02 + t01 * r12 + t02 * r22, t00 * r03 + t01 * r13 + t02 * r23 + t03,
            t10 * r00 + t11 * r10 + t12 * r20, t10 * r01 + t11 * r11 + t12 * r21,
            t10 * r02 + t11 * r12 + t12 * r22, t10 * r03 + t11 * r13 + t12 * r23 + t13,
            t20 * r00 + t21 * r10 + t22 * r20, t20 * r01 + t21 * r11 + t22 * r21,
            t20 * r02 + t21 * r12 + t22 * r22, t20 * r03 + t21 * r13 + t22 * r23 + t23)


def transform12(T):
    """(4, 4) array → 12-tuple."""
    return _affine12(T)


def matrix(t):
    """12-tuple → (4, 4) array."""
    return np.vstack([np.reshape(t, (3, 4)), [0.0, 0.0, 0.0, 1.0]])


class ChainKernel:
    """
    Scalar FK and Jacobian of a chain.

    Scalar FK + Jacobian of a chain given its fixed transforms (n + 1, 4, 4), unit axes
    (n, 3) and prismatic flags (n,).
    """

    def __init__(self, fixed, axes, is_prismatic):
        self.base = _affine12(fixed[0])
        self.links = []
        for i, (axis, prismatic) in enumerate(zip(axes, is_prismatic)):
            following = np.asarray(fixed[i + 1], float)
            if prismatic:
                B = np.zeros((4, 4))
                B[:3, 3] = axis
                C = np.zeros((4, 4))
            else:
                K = np.zeros((4, 4))
                K[:3, :3] = _cross_matrix(axis)
                B, C = K @ following, K @ K @ following
            # A revolute joint about its frame's z axis (every joint of a DH chain, and of
            # most URDF arms) rotates the columns of the transform before it in place.
            about_z = 0.0
            if not prismatic and axis[0] == 0.0 and axis[1] == 0.0 and abs(axis[2]) == 1.0:
                about_z = float(axis[2])
            self.links.append((_affine12(following), _affine12(B), _affine12(C),
                               bool(prismatic), tuple(float(x) for x in axis), about_z))

    def forward_jacobian(self, q):
        """
        Return the tip transform and the Jacobian columns for ``q``.

        ``(tip 12-tuple, columns)`` for q (n,) floats; ``columns[i]`` is the 6-tuple
        Jacobian column of joint i (base frame, linear rows first).
        """
        t, frames = self.base, []
        sin, cos = math.sin, math.cos
        for (A, B, C, prismatic, _, about_z), q_i in zip(self.links, q):
            frames.append(t)
            if about_z:
                # t R_z(q): the first two rotation columns turn by q, the rest stays.
                s, c = sin(about_z * q_i), cos(about_z * q_i)
                t00, t01, t02, t03, t10, t11, t12, t13, t20, t21, t22, t23 = t
                t = compose((t00 * c + t01 * s, t01 * c - t00 * s, t02, t03,
                             t10 * c + t11 * s, t11 * c - t10 * s, t12, t13,
                             t20 * c + t21 * s, t21 * c - t20 * s, t22, t23), A)
                continue
            if prismatic:
                link = [a + q_i * b for a, b in zip(A, B)]
            else:
                s, c = sin(q_i), 1.0 - cos(q_i)
                link = [a + s * b + c * cc for a, b, cc in zip(A, B, C)]
            t = compose(t, link)
        px, py, pz = t[3], t[7], t[11]
        columns = []
        for f, (_, _, _, prismatic, (kx, ky, kz), _) in zip(frames, self.links):
            zx = f[0] * kx + f[1] * ky + f[2] * kz
            zy = f[4] * kx + f[5] * ky + f[6] * kz
            zz = f[8] * kx + f[9] * ky + f[10] * kz
            if prismatic:
                columns.append((zx, zy, zz, 0.0, 0.0, 0.0))
            else:
                dx, dy, dz = px - f[3], py - f[7], pz - f[11]
                columns.append((zy * dz - zz * dy, zz * dx - zx * dz, zx * dy - zy * dx,
                                zx, zy, zz))
        return t, columns


def pose_error(tip, target, orientation=True):
    r"""
    Return the task error of 12-tuples ``tip`` → ``target``.

    Position (m) and, when ``orientation``, the base-frame rotation vector of :math:`R_d R^T`
    (rad), as a list.

    .. math:: \cos\theta = \frac{\operatorname{tr} E - 1}{2}, \quad
              v = \tfrac12 (e_{21} - e_{12}, e_{02} - e_{20}, e_{10} - e_{01})
              = \sin\theta \, k, \quad \mathrm{rotvec} = \frac{\theta}{\sin\theta} v

    (:math:`E = R_d R^T`, Craig eq. 2.80). Exact to rounding for small errors, which is where
    IK works; beyond 90° (where :math:`\sin\theta` loses the axis) scipy does it.
    """
    error = [target[3] - tip[3], target[7] - tip[7], target[11] - tip[11]]
    if not orientation:
        return error
    r00, r01, r02, _, r10, r11, r12, _, r20, r21, r22, _ = tip
    d00, d01, d02, _, d10, d11, d12, _, d20, d21, d22, _ = target
    # E = Rd R^T: E[i][j] = row i of Rd . row j of R.
    e00 = d00 * r00 + d01 * r01 + d02 * r02
    e11 = d10 * r10 + d11 * r11 + d12 * r12
    e22 = d20 * r20 + d21 * r21 + d22 * r22
    cosine = 0.5 * (e00 + e11 + e22 - 1.0)
    if cosine < 0.0:
        rotation = rotation_error_vector(np.reshape(tip, (3, 4))[:, :3],
                                         np.reshape(target, (3, 4))[:, :3])
        return error + [float(x) for x in rotation]
    e01 = d00 * r10 + d01 * r11 + d02 * r12
    e02 = d00 * r20 + d01 * r21 + d02 * r22
    e10 = d10 * r00 + d11 * r01 + d12 * r02
    e12 = d10 * r20 + d11 * r21 + d12 * r22
    e20 = d20 * r00 + d21 * r01 + d22 * r02
    e21 = d20 * r10 + d21 * r11 + d22 * r12
    vx, vy, vz = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
    sine = math.sqrt(vx * vx + vy * vy + vz * vz)
    scale = 1.0 if sine < 1e-12 else math.atan2(sine, cosine) / sine
    return error + [vx * scale, vy * scale, vz * scale]
