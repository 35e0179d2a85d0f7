"""Kinematic chains (URDF, DH), geometric Jacobian, damped-least-squares and analytic 2R IK."""

import os

import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.spatial.transform import Rotation
from traj_node.cartesian.chain import KinematicChain
from traj_node.cartesian.ik import ALL_ROWS, planar_2r_ik, pose_error, POSITION_ROWS, solve_dls
from traj_node.core.errors import InvalidInputError, KinematicsError

FIXTURES = os.path.join(os.path.dirname(__file__), os.pardir, 'urdf')
ARM6 = os.path.join(FIXTURES, 'arm6.urdf')
# UR5e standard DH (Universal Robots' published table): (a, alpha, d, theta offset).
UR5E_DH = [(0, np.pi / 2, 0.1625, 0), (-0.425, 0, 0, 0), (-0.3922, 0, 0, 0),
           (0, np.pi / 2, 0.1333, 0), (0, -np.pi / 2, 0.0997, 0), (0, 0, 0.0996, 0)]


def test_urdf_chain_attributes(arm6, rrp):
    assert arm6.joint_names == ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint',
                                'wrist_1_joint', 'wrist_2_joint', 'wrist_3_joint']
    assert_allclose(arm6.position_limits, np.tile([-2 * np.pi, 2 * np.pi], (6, 1)))
    assert_allclose(arm6.velocity_limits, 3.1416)
    assert rrp.joint_names == ['theta1', 'theta2', 'd3']
    assert_allclose(rrp.position_limits[0], [-np.inf, np.inf])   # continuous
    assert_allclose(rrp.position_limits[2], [0.05, 0.5])
    assert rrp.joint_types == ['revolute', 'revolute', 'prismatic']


def test_urdf_arm_equals_the_published_dh_table(arm6):
    dh = KinematicChain.from_dh(UR5E_DH)
    rng = np.random.default_rng(1)
    q = rng.uniform(-np.pi, np.pi, (50, 6))
    assert_allclose(arm6.forward(q), dh.forward(q), atol=1e-14)
    # UR5e at zero: the arm stretched along -x, tool at x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
    assert_allclose(arm6.forward(np.zeros(6))[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12)


def test_rrp_forward_kinematics_is_rz_ry_tz(rrp):
    t1, t2, d3 = np.radians(60), np.radians(45), 0.3
    T = rrp.forward([t1, t2, d3])
    assert_allclose(T[:3, 3], d3 * np.array([np.cos(t1) * np.sin(t2), np.sin(t1) * np.sin(t2),
                                             np.cos(t2)]), atol=1e-15)


def numerical_jacobian(chain, q, h=1e-6):
    J = np.zeros((6, chain.n_joints))
    for i in range(chain.n_joints):
        dq = np.zeros(chain.n_joints)
        dq[i] = h
        plus, minus = chain.forward(q + dq), chain.forward(q - dq)
        J[:3, i] = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
        J[3:, i] = Rotation.from_matrix(plus[:3, :3] @ minus[:3, :3].T).as_rotvec() / (2 * h)
    return J


@pytest.mark.parametrize('name', ['arm6', 'rrp', 'planar'])
def test_jacobian_matches_finite_differences(name, request):
    chain = request.getfixturevalue(name)
    rng = np.random.default_rng(7)
    for _ in range(25):
        q = rng.uniform(-2, 2, chain.n_joints)
        if name == 'rrp':
            q[2] = rng.uniform(0.1, 0.4)
        assert_allclose(chain.jacobian(q), numerical_jacobian(chain, q), atol=1e-8)
    batch = rng.uniform(-2, 2, (5, chain.n_joints))
    assert_allclose(chain.jacobian(batch)[3], chain.jacobian(batch[3]))


def test_dh_prismatic_and_offsets():
    chain = KinematicChain.from_dh([{'a': 0.2, 'alpha': 0.0, 'd': 0.0, 'theta': np.pi / 2},
                                    {'type': 'prismatic', 'theta': 0.0, 'd': 0.1}])
    T = chain.forward([0.0, 0.05])
    assert_allclose(T[:3, 3], [0.0, 0.2, 0.15], atol=1e-15)
    with pytest.raises(InvalidInputError, match=r"dh\[0\].type is 'screw'"):
        KinematicChain.from_dh([{'type': 'screw'}])


def test_ik_round_trips_from_perturbed_seeds(arm6):
    rng = np.random.default_rng(12)
    for _ in range(30):
        q = rng.uniform(-2.5, 2.5, 6)
        target = arm6.forward(q)
        solution = solve_dls(arm6, target, q + rng.normal(scale=0.1, size=6))
        assert solution.residual < 1e-10
        assert_allclose(arm6.forward(solution.positions), target, atol=1e-10)


def reference_dls(chain, target, seed, rows, tolerance=1e-11, damping=1e-4):
    r"""
    Damped least squares as the module docstring writes it, one numpy call per step.

    The Levenberg-Marquardt damping, the clipping to the position limits and the LU solve of
    :math:`(J J^T + \lambda^2 I) x = e`, on the chain's batched FK and Jacobian.
    """
    lower, upper = chain.position_limits.T
    q = np.clip(np.asarray(seed, float), lower, upper)

    def error_of(q):
        return pose_error(chain, q, target, rows)

    error, lam = error_of(q), damping
    for iteration in range(1, 201):
        if np.linalg.norm(error) < tolerance:
            return q, iteration - 1
        J = chain.jacobian(q)[rows]
        step = J.T @ np.linalg.solve(J @ J.T + lam ** 2 * np.eye(len(rows)), error)
        candidate = np.clip(q + step, lower, upper)
        candidate_error = error_of(candidate)
        if np.linalg.norm(candidate_error) < np.linalg.norm(error):
            q, error, lam = candidate, candidate_error, max(lam * 0.3, 1e-9)
        else:
            lam *= 5.0
    return q, 200


@pytest.mark.parametrize('rows', [ALL_ROWS, POSITION_ROWS, np.array([0, 1, 2, 5])],
                         ids=['pose', 'position', 'position and yaw'])
def test_ik_steps_are_the_reference_steps(arm6, rows):
    """
    Check that the solver takes the steps of the plain damped least squares.

    The scalar kernel, the Cholesky solve and the row shortcuts give the reference's
    positions to 1e-12 rad, in as many iterations, from seeds near and far.
    """
    rng = np.random.default_rng(31)
    for scale in (1e-3, 0.1, 0.5):
        for _ in range(10):
            q = rng.uniform(-2.0, 2.0, 6)
            target = arm6.forward(q)
            seed = q + rng.normal(scale=scale, size=6)
            solution = solve_dls(arm6, target, seed, rows=rows)
            positions, iterations = reference_dls(arm6, target, seed, rows)
            assert solution.iterations == iterations
            assert_allclose(solution.positions, positions, rtol=0, atol=1e-12)


def test_ik_solves_by_lu_where_cholesky_fails(arm6, monkeypatch):
    """A system that Cholesky finds not positive definite is solved by LU, to the same q."""
    from traj_node.cartesian import ik

    q = np.array([0.3, -1.1, 1.4, -1.8, -1.5, 0.2])
    target, seed = arm6.forward(q), q + 0.05
    expected = solve_dls(arm6, target, seed)
    calls = []

    def failing(system, error):
        calls.append(system.shape)
        return None, None, 1   # LAPACK's info > 0: a leading minor is not positive

    monkeypatch.setattr(ik, '_cholesky_solve', failing)
    solution = solve_dls(arm6, target, seed)
    assert calls and all(shape == (6, 6) for shape in calls)
    assert solution.iterations == expected.iterations
    assert solution.residual < 1e-11
    assert_allclose(solution.positions, expected.positions, rtol=0, atol=1e-12)


def test_ik_at_a_singular_pose_damps_instead_of_failing(arm6):
    """
    Check that an exactly singular step system is a rejected step, not a LinAlgError.

    The target has the elbow straight and the wrist's axes aligned (q3 = q5 = 0); from this
    far seed a step's system came out exactly singular once the damping had shrunk to
    1e-9 (its square lost in rounding), and LU raised "Singular matrix". Damped more,
    the solver reaches the pose.
    """
    q = np.array([-1.3335034745516756, -2.3987031195215405, 0.0, -1.5573563303904465, 0.0,
                  0.19279512895780027])
    seed = [-0.9846917698926294, -0.43246902298154266, -0.6466430785455639,
            -0.28150756774539243, 1.6116768376174528, 0.14235553552618985]
    solution = solve_dls(arm6, arm6.forward(q), seed)
    assert solution.residual < 1e-11
    assert_allclose(arm6.forward(solution.positions), arm6.forward(q), atol=1e-10)


def test_ik_respects_joint_limits(rrp):
    # d3 is limited to [0.05, 0.5]: a point 0.7 m away is out of reach.
    target = rrp.forward([0.3, 0.4, 0.3])
    target[:3, 3] *= 0.7 / 0.3
    solution = solve_dls(rrp, target, [0.3, 0.4, 0.3], rows=POSITION_ROWS)
    assert solution.residual > 0.1
    assert solution.positions[2] == pytest.approx(0.5)


def test_analytic_2r_ik_round_trip(planar):
    rng = np.random.default_rng(4)
    q = np.column_stack([rng.uniform(-3, 3, 40), rng.uniform(0.05, 3.0, 40)])
    tips = planar.forward(q)[:, :3, 3]
    solved = planar_2r_ik(tips[:, 0], tips[:, 1], 0.5, 0.5)
    assert_allclose(np.angle(np.exp(1j * (solved - q))), 0.0, atol=1e-9)   # modulo 2 pi
    negative = planar_2r_ik(tips[:, 0], tips[:, 1], 0.5, 0.5, elbow='negative')
    assert_allclose(planar.forward(negative)[:, :3, 3], tips, atol=1e-12)
    with pytest.raises(KinematicsError, match=r'point 0 \(1.2, 0\) is unreachable .* '
                                              r'outside \[0, 1\]'):
        planar_2r_ik([1.2], [0.0], 0.5, 0.5)


def niku_line_points():
    """Niku's straight line from A (alpha, beta) = (20, 30) deg to B = (40, 80) deg, 5 parts."""
    a = np.radians([20.0, 30.0])
    b = np.radians([40.0, 80.0])
    link = 1.0

    def tip(q):
        return link * np.array([np.cos(q[0]) + np.cos(q[0] + q[1]),
                                np.sin(q[0]) + np.sin(q[0] + q[1])])
    u = np.linspace(0, 1, 6)
    return tip(a) + np.outer(u, tip(b) - tip(a))


def test_niku_two_link_straight_line_joint_values():
    points = niku_line_points()
    q = np.degrees(planar_2r_ik(points[:, 0], points[:, 1], 1.0, 1.0))
    # Derived exactly (equal links, beta relative to link 1); Niku prints the rounded,
    # partly hand-read table 20/30, 13/56, 15/69, 19/78, 28/82, 40/80.
    expected = [[20.0, 30.0], [14.5968, 54.8260], [15.8295, 68.7866], [21.0076, 77.0931],
                [29.2918, 80.7562], [40.0, 80.0]]
    assert_allclose(q, expected, atol=1e-4)
    # Independent check: the law of cosines, |OP|^2 = 2 + 2 cos(beta) for unit links.
    assert_allclose(np.cos(np.radians(q[:, 1])), (np.sum(points ** 2, axis=1) - 2) / 2,
                    atol=1e-12)
    printed = [[20, 30], [13, 56], [15, 69], [19, 78], [28, 82], [40, 80]]
    assert np.abs(q - printed).max() < 2.5
    # beta grows monotonically towards B's 80 deg but overshoots it on the way (81 at 4/5).
    assert q[4, 1] > 80.0


def test_urdf_errors_name_the_field():
    with pytest.raises(InvalidInputError, match="robot.tip_link is 'flange': not a link"):
        KinematicChain.from_urdf(ARM6, 'base_link', 'flange')
    with pytest.raises(InvalidInputError, match='is not below base_link'):
        KinematicChain.from_urdf(ARM6, 'tool0', 'base_link')
    with pytest.raises(InvalidInputError, match='neither URDF XML text nor an existing file'):
        KinematicChain.from_urdf('/nonexistent/arm.urdf', 'a', 'b')
    with pytest.raises(InvalidInputError, match='cannot be parsed'):
        KinematicChain.from_urdf("<robot name='x'><link", 'a', 'b')


def test_urdf_text_parses_quietly(capfd):
    with open(ARM6, encoding='utf-8') as stream:
        text = stream.read()   # holds a <gazebo> tag urdf_parser_py warns about
    chain = KinematicChain.from_urdf(text, 'base_link', 'tool0')
    assert chain.n_joints == 6
    assert capfd.readouterr().err == ''


# -- the scalar kernel (plain floats, one configuration) -------------------------------------
def _kernel_forward_jacobian(chain, q):
    from traj_node.cartesian.kernel import matrix

    tip, columns = chain.kernel.forward_jacobian(list(q))
    return matrix(tip), np.array(columns).T


def _mixed_axes_chain():
    """Return five joints about +z, -z, x, an oblique axis and y, with offset frames."""
    rng = np.random.default_rng(5)
    fixed = np.tile(np.eye(4), (6, 1, 1))
    for k in range(6):
        angle = rng.uniform(-1, 1)
        fixed[k, :3, :3] = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0],
                            [0, 0, 1]]
        fixed[k, :3, 3] = rng.uniform(-0.3, 0.3, 3)
    axes = [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0], [0.6, 0, 0.8], [0, 1.0, 0]]
    return KinematicChain(fixed, axes, ['revolute'] * 5, ['a', 'b', 'c', 'd', 'e'])


@pytest.mark.parametrize('name', ['arm6', 'rrp', 'planar', 'dh', 'mixed'])
def test_kernel_equals_the_batched_chain(name, arm6, rrp, planar):
    # Joints about their frame's +-z axis take the kernel's column rotation, the others
    # Rodrigues' formula: both against the batched numpy chain.
    chain = {'arm6': arm6, 'rrp': rrp, 'planar': planar,
             'dh': KinematicChain.from_dh(UR5E_DH[:3] + [(0.1, 0.3, 0.2, 0.5, 'prismatic')]),
             'mixed': _mixed_axes_chain()}[name]
    if name == 'mixed':
        assert [link[-1] for link in chain.kernel.links] == [1.0, -1.0, 0.0, 0.0, 0.0]
    rng = np.random.default_rng(21)
    for q in rng.uniform(-3, 3, (40, chain.n_joints)):
        tip, J = _kernel_forward_jacobian(chain, q)
        assert_allclose(tip, chain.forward(q), atol=1e-14)
        assert_allclose(J, chain.jacobian(q), atol=1e-14)


def test_kernel_normalises_a_revolute_axis_like_the_batched_chain():
    # A URDF may give a non-unit axis; the rotation is about its direction either way.
    fixed = np.tile(np.eye(4), (3, 1, 1))
    fixed[1, :3, 3] = [0.3, 0.0, 0.0]
    chain = KinematicChain(fixed, [[0, 0, 2.0], [0, 1.0, 1.0]], ['revolute'] * 2, ['a', 'b'])
    tip, _ = _kernel_forward_jacobian(chain, [0.4, -0.7])
    assert_allclose(tip, chain.forward([0.4, -0.7]), atol=1e-14)


def test_kernel_pose_error_equals_the_rotation_vector():
    from traj_node.cartesian.kernel import pose_error, transform12
    from traj_node.cartesian.poses import rotation_error_vector

    rng = np.random.default_rng(5)
    for angle in [0.0, 1e-9, 1e-4, 0.3, 1.5, 2.0, 3.1]:   # both sides of the 90° switch
        actual = np.eye(4)
        actual[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        actual[:3, 3] = rng.normal(size=3)
        axis = rng.normal(size=3)
        desired = np.eye(4)
        desired[:3, :3] = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix() \
            @ actual[:3, :3]
        desired[:3, 3] = actual[:3, 3] + [0.1, -0.2, 0.3]
        error = pose_error(transform12(actual), transform12(desired))
        assert_allclose(error[:3], [0.1, -0.2, 0.3], atol=1e-15)
        assert_allclose(error[3:], rotation_error_vector(actual[:3, :3], desired[:3, :3]),
                        atol=1e-12)
        assert_allclose(np.linalg.norm(error[3:]), angle, atol=1e-12)
        assert pose_error(transform12(actual), transform12(desired), orientation=False) == \
            error[:3]


def test_warm_started_ik_converges_in_at_most_two_steps(arm6):
    # Along a smooth joint path sampled at 100 Hz (the IK loop's case) the previous sample
    # extrapolated is within O(dt^2): Gauss-Newton needs one or two steps to 1e-11.
    t = np.arange(0.0, 2.0, 0.01)
    q_path = np.array([0.0, -1.2, 1.5, -1.87, -1.5708, 0.0]) + 0.3 * np.sin(
        np.outer(t, [1.0, 0.7, 1.3, 0.5, 0.9, 1.1]))
    iterations = []
    for k in range(2, len(t)):
        seed = 2 * q_path[k - 1] - q_path[k - 2]
        solution = solve_dls(arm6, arm6.forward(q_path[k]), seed)
        assert solution.residual < 1e-11
        assert_allclose(solution.positions, q_path[k], atol=1e-9)
        iterations.append(solution.iterations)
    assert max(iterations) <= 2


@pytest.mark.parametrize('base, tip, message', [
    (['base_link'], 'tool0', r"robot.base_link is \['base_link'\]: must be a link name"),
    ('base_link', {'name': 'tool0'}, r"robot.tip_link is \{'name': 'tool0'\}: must be a link"),
])
def test_link_names_that_are_not_strings_are_refused(base, tip, message):
    with pytest.raises(InvalidInputError, match=message):
        KinematicChain.from_urdf(ARM6, base, tip)


@pytest.mark.parametrize('shape', [(6, 6), (3, 6), (4, 6), (6, 3)], ids=str)
def test_the_pseudo_inverse_from_one_svd_is_numpys(shape):
    """
    Check that the IK loop's pseudo-inverse from the SVD it also takes is np.linalg.pinv's.

    Full rank, rank-deficient (a repeated row or column) and with a singular value below the
    cut-off: the same numbers (the same operations on the same decomposition).
    """
    from traj_node.cartesian.ik_loop import pseudo_inverse

    rng = np.random.default_rng(17)
    matrices = rng.normal(size=(40, *shape))
    matrices[10:20, -1] = matrices[10:20, 0]          # a repeated row: rank-deficient
    matrices[20:30, :, -1] = matrices[20:30, :, 0]    # a repeated column
    u, s, vt = np.linalg.svd(matrices[30:], full_matrices=False)
    s[:, -1] = s[:, 0] * 1e-16                        # below numpy's cut-off (1e-15)
    matrices[30:] = u @ (s[..., None] * vt)
    u, s, vt = np.linalg.svd(matrices, full_matrices=False)
    ours = pseudo_inverse(u, s, vt)
    expected = np.linalg.pinv(matrices)
    assert ours.shape == expected.shape == (40, shape[1], shape[0])
    assert np.array_equal(ours, expected)


def test_the_pseudo_inverse_drops_singular_values_below_1e_15_of_the_largest():
    """Of singular values 1.5e-15 and 0.5e-15 of the largest, only the first is inverted."""
    from traj_node.cartesian.ik_loop import pseudo_inverse

    rng = np.random.default_rng(23)
    u = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    vt = np.linalg.qr(rng.normal(size=(6, 6)))[0].T
    singular_values = np.array([2.0, 1.0, 0.5, 0.1, 3e-15, 1e-15])   # the largest 2
    inverse = np.array([0.5, 1.0, 2.0, 10.0, 1 / 3e-15, 0.0])
    ours = pseudo_inverse(u[None], singular_values[None], vt[None])[0]
    assert_allclose(ours, vt.T @ np.diag(inverse) @ u.T, rtol=1e-12, atol=0)


@pytest.mark.parametrize('count', [1, 6, 7, 8, 20])
def test_batched_kinematics_in_blocks_are_the_same_numbers(arm6, monkeypatch, count):
    """Many samples' FK and Jacobians taken in blocks of 7 are those of one batch, bit for bit."""
    from traj_node.cartesian import chain

    q = np.random.default_rng(3).uniform(-2.0, 2.0, (count, 6))
    whole = arm6.forward(q), arm6.jacobian(q)
    monkeypatch.setattr(chain, 'BATCH', 7)
    blocks = arm6.forward(q), arm6.jacobian(q)
    assert blocks[0].shape == (count, 4, 4) and blocks[1].shape == (count, 6, 6)
    assert np.array_equal(blocks[0], whole[0]) and np.array_equal(blocks[1], whole[1])
    # One configuration alone: its (4, 4) and (6, n), as the rows of the batch.
    assert np.array_equal(arm6.forward(q[-1]), whole[0][-1])
    assert np.array_equal(arm6.jacobian(q[-1]), whole[1][-1])
