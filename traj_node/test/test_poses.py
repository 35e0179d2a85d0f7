"""
Pose maths: transforms, quaternions (x, y, z, w), R = Ti^-1 Tf, single-axis interpolation.

Mittal & Nagrath Example 7.6 (RRP arm, FK T = Rz(theta1) Ry(theta2) Tz(d3), Example 4.4).
The OCR of the printed Ti lost signs; derived from the joint values it is consistent with
(theta1 = 60 deg, theta2 = 45 deg, d3 = 0.30 m; its printed magnitudes 0.354 0.866 0.612 0.5
0.707 0.106 0.184 0.212 all match) and Tf from (50 deg, 25 deg, 0.10 m), which matches the
printed Tf entry for entry (0.583 -0.766 0.272 0.027 / 0.694 0.643 0.324 0.032 / -0.423 0
0.906 0.091).
"""

import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.spatial.transform import Rotation
from traj_node.cartesian import poses
from traj_node.core.errors import InvalidInputError


def rz(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def ry(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rrp(theta1_deg, theta2_deg, d3):
    R = rz(np.radians(theta1_deg)) @ ry(np.radians(theta2_deg))
    return poses.transform(R[:, 2] * d3, R)


MITTAL_TI = rrp(60, 45, 0.30)
MITTAL_TF = rrp(50, 25, 0.10)


def random_transform(rng):
    return poses.transform(rng.uniform(-1, 1, 3), Rotation.random(random_state=rng).as_quat())


def test_mittal_transforms_match_the_printed_magnitudes():
    printed_ti = [[0.354, 0.866, 0.354, 0.106], [0.612, 0.500, 0.612, 0.184],
                  [0.707, 0.0, 0.707, 0.212]]
    printed_tf = [[0.583, -0.766, 0.272, 0.027], [0.694, 0.643, 0.324, 0.032],
                  [-0.423, 0.0, 0.906, 0.091]]
    assert_allclose(np.abs(MITTAL_TI[:3]), printed_ti, atol=6e-4)
    assert_allclose(MITTAL_TF[:3], printed_tf, atol=6e-4)


def test_mittal_total_transformation_axis_and_angle():
    R = poses.relative_transform(MITTAL_TI, MITTAL_TF)
    # Ti R = Tf by definition (Niku: Tf = Ti R).
    assert_allclose(MITTAL_TI @ R, MITTAL_TF, atol=1e-15)
    # R's rotation is Ry(-45) Rz(-10) Ry(25): trace formula and skew part (derived by hand).
    rotation = ry(np.radians(-45)) @ rz(np.radians(-10)) @ ry(np.radians(25))
    assert_allclose(R[:3, :3], rotation, atol=1e-15)
    axis, angle = poses.axis_angle(R[:3, :3])
    expected_angle = np.arccos((np.trace(rotation) - 1) / 2)
    assert_allclose(angle, expected_angle, rtol=1e-12)
    assert_allclose(np.degrees(angle), 22.33790562470982, rtol=1e-12)
    skew = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                     rotation[1, 0] - rotation[0, 1]]) / (2 * np.sin(expected_angle))
    assert_allclose(axis, skew, atol=1e-12)
    assert_allclose(axis, [0.258078, -0.893056, -0.368574], atol=1e-6)
    # The translation of R is in the frame of Ti: Ri^T (pf - pi).
    assert_allclose(R[:3, 3], MITTAL_TI[:3, :3].T @ (MITTAL_TF[:3, 3] - MITTAL_TI[:3, 3]),
                    atol=1e-15)


def test_mittal_pose_halfway_along_the_straight_line():
    half = poses.interpolate_pose(MITTAL_TI, MITTAL_TF, 0.5)
    assert_allclose(half[:3, 3], [0.06661570, 0.10804308, 0.15138141], atol=6e-9)
    # Half the rotation: applying it twice from Ti gives Tf's orientation.
    step = MITTAL_TI[:3, :3].T @ half[:3, :3]
    assert_allclose(MITTAL_TI[:3, :3] @ step @ step, MITTAL_TF[:3, :3], atol=1e-14)
    assert_allclose(poses.axis_angle(step)[1], np.radians(22.33790562470982) / 2, rtol=1e-12)
    assert_allclose(half[3], [0, 0, 0, 1])


def test_interpolation_ends_and_equals_slerp():
    rng = np.random.default_rng(11)
    for _ in range(50):
        Ti, Tf = random_transform(rng), random_transform(rng)
        u = rng.uniform(0, 1, 7)
        path = poses.interpolate_pose(Ti, Tf, np.concatenate([[0.0, 1.0], u]))
        assert_allclose(path[0], Ti, atol=1e-12)
        assert_allclose(path[1], Tf, atol=1e-12)
        qi, qf = poses.quaternion(Ti[:3, :3]), poses.quaternion(Tf[:3, :3])
        expected = poses.rotation_matrix(poses.slerp(qi, qf, u))
        assert_allclose(path[2:, :3, :3], expected, atol=1e-12)
        assert_allclose(path[2:, :3, 3], Ti[:3, 3] + np.outer(u, Tf[:3, 3] - Ti[:3, 3]),
                        atol=1e-14)


def test_quaternion_order_is_x_y_z_w():
    quarter_turn_z = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]
    assert_allclose(poses.rotation_matrix(quarter_turn_z), rz(np.pi / 2), atol=1e-15)
    assert_allclose(poses.quaternion(rz(np.pi / 2)), quarter_turn_z, atol=1e-15)
    # One sign per rotation: w >= 0.
    assert poses.quaternion(rz(3.0))[3] >= 0


def test_transform_inverse_and_pose_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(30):
        T = random_transform(rng)
        assert_allclose(poses.invert(T) @ T, np.eye(4), atol=1e-14)
        position, q = poses.pose(T)
        assert_allclose(poses.transform(position, q), T, atol=1e-14)


def test_axis_angle_round_trip_including_near_pi():
    rng = np.random.default_rng(5)
    angles = np.concatenate([rng.uniform(1e-6, np.pi, 40), [np.pi - 1e-9, 1e-9]])
    for angle in angles:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        got_axis, got_angle = poses.axis_angle(poses.rotation_about_axis(axis, angle))
        assert_allclose(got_angle, angle, atol=1e-9)
        if angle < np.pi - 1e-6:
            assert_allclose(got_axis, axis, atol=1e-6)
        else:  # at pi the axis sign is undefined
            assert_allclose(abs(got_axis @ axis), 1.0, atol=1e-6)
    assert poses.axis_angle(np.eye(3)) == (pytest.approx([0, 0, 1]), 0.0)


def test_rodrigues_formula():
    axis, angle = np.array([1.0, 2.0, 2.0]) / 3.0, 0.7
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    expected = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    assert_allclose(poses.rotation_about_axis(axis, angle), expected, atol=1e-15)


def test_two_rotation_decomposition_reconstructs_the_final_orientation():
    rng = np.random.default_rng(8)
    for _ in range(40):
        Ti, Tf = random_transform(rng), random_transform(rng)
        translation, m, psi, phi = poses.two_rotation_decomposition(Ti, Tf)
        rebuilt = poses.rotation_about_axis(m, psi) @ Ti[:3, :3] @ rz(phi)
        assert_allclose(rebuilt, Tf[:3, :3], atol=1e-12)
        assert_allclose(translation, Tf[:3, 3] - Ti[:3, 3])
        # The first rotation aligns the approach vectors: m is normal to both.
        assert_allclose([m @ Ti[:3, 2], m @ Tf[:3, 2]], [0, 0], atol=1e-12)


def test_mittal_two_rotation_decomposition():
    _, m, psi, phi = poses.two_rotation_decomposition(MITTAL_TI, MITTAL_TF)
    # Approach vectors a = (C1 S2, S1 S2, C2): the angle between them by the dot product.
    assert_allclose(np.cos(psi), MITTAL_TI[:3, 2] @ MITTAL_TF[:3, 2], rtol=1e-14)
    d = np.radians
    expected = np.sin(d(45)) * np.sin(d(25)) * np.cos(d(10)) + np.cos(d(45)) * np.cos(d(25))
    assert_allclose(np.cos(psi), expected, rtol=1e-14)
    assert_allclose(np.degrees(psi), 20.74718, atol=1e-5)
    rebuilt = poses.rotation_about_axis(m, psi) @ MITTAL_TI[:3, :3] @ rz(phi)
    assert_allclose(rebuilt, MITTAL_TF[:3, :3], atol=1e-12)


def test_orientation_error_is_accurate_for_tiny_angles():
    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    for angle in (1e-12, 1e-9, 1e-6, 0.5, 3.0):
        q1 = poses.quaternion(rz(angle))
        assert_allclose(poses.orientation_error(q0, q1), angle, rtol=1e-6)
    # q and -q are the same orientation.
    assert_allclose(poses.orientation_error(q0, -q0), 0.0, atol=1e-15)


def test_slerp_takes_the_shorter_arc():
    q0 = poses.quaternion(rz(0.1))
    q1 = -poses.quaternion(rz(0.5))
    mid = poses.slerp(q0, q1, 0.5)
    assert_allclose(poses.orientation_error(mid, poses.quaternion(rz(0.3))), 0.0, atol=1e-12)


def test_non_unit_quaternion_is_rejected_with_its_norm():
    with pytest.raises(InvalidInputError, match=r'segments\[0\].pose.orientation .* norm 2: '
                                                r'must be a unit quaternion'):
        poses.unit_quaternion([0, 0, 0, 2], 'segments[0].pose.orientation')
    with pytest.raises(InvalidInputError, match='orientation'):
        poses.unit_quaternion([0, 0, np.nan, 1])


def test_continuous_quaternions_keep_the_sign_along_a_sequence():
    # A turn about x through w = 0: quaternion() flips the sign there (w >= 0 per sample).
    angles = np.linspace(2.9, 3.4, 51)
    q = poses.quaternion(np.array([poses.rotation_about_axis([1, 0, 0], a) for a in angles]))
    assert (np.einsum('ij,ij->i', q[1:], q[:-1]) < 0).sum() == 1
    continuous = poses.continuous_quaternions(q)
    assert (np.einsum('ij,ij->i', continuous[1:], continuous[:-1]) > 0.99).all()
    assert_allclose(continuous[0], q[0])
    # The same rotations.
    assert_allclose(poses.orientation_error(continuous, q), 0.0, atol=1e-12)
