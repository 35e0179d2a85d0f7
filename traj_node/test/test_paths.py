"""Paths on one parameter: lines, arcs, pure rotations and blended corners (cartesian.paths)."""

import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.cartesian import poses
from traj_node.cartesian.goal import build_paths
from traj_node.cartesian.paths import Arc, Line, make_segment, Path
from traj_node.core.errors import InvalidInputError

I3 = np.eye(3)


def line_path(points, radii, rotations=None, scale=0.5):
    points = [np.asarray(p, float) for p in points]
    rotations = rotations or [I3] * len(points)
    segments = [make_segment(Line(a, b), ra, rb)
                for a, b, ra, rb in zip(points[:-1], points[1:], rotations[:-1], rotations[1:])]
    return Path(segments, radii, scale)


def test_line_parameter_is_arc_length_with_synchronised_rotation():
    end_rotation = poses.rotation_about_axis([0, 0, 1], 0.4)
    path = line_path([[0, 0, 0], [0.3, 0.4, 0]], [], [I3, end_rotation], scale=0.5)
    assert path.length == pytest.approx(0.5)           # max(0.5 m, 0.5 m/rad * 0.4 rad)
    s = np.linspace(0, 0.5, 11)
    st = path.state(s)
    assert_allclose(st.positions, np.outer(s / 0.5, [0.3, 0.4, 0]), atol=1e-15)
    assert_allclose(np.linalg.norm(st.tangents, axis=1), 1.0, atol=1e-15)
    expected = poses.interpolate_pose(poses.transform([0, 0, 0], I3),
                                      poses.transform([0.3, 0.4, 0], end_rotation), s / 0.5)
    assert_allclose(st.rotations, expected[:, :3, :3], atol=1e-14)
    assert_allclose(st.angular_rates[:-1], np.tile([0, 0, 0.4 / 0.5], (10, 1)), atol=1e-14)


def test_pure_rotation_about_a_fixed_point():
    end_rotation = poses.rotation_about_axis([1, 0, 0], 1.2)
    path = line_path([[0.1, 0.2, 0.3], [0.1, 0.2, 0.3]], [], [I3, end_rotation], scale=0.25)
    assert path.length == pytest.approx(0.25 * 1.2)   # the angle mapped to metres
    st = path.state(np.linspace(0, path.length, 9))
    assert_allclose(st.positions, np.tile([0.1, 0.2, 0.3], (9, 1)), atol=0)
    assert_allclose(st.rotations[-1], end_rotation, atol=1e-14)
    # |dtheta/ds| = 1 / c keeps the angular speed at max_angular_velocity when s' = v.
    assert_allclose(np.linalg.norm(st.angular_rates[:-1], axis=1), 1 / 0.25, rtol=1e-12)


def test_arc_through_interim_point_lies_on_its_circle():
    arc = Arc.through([1, 0, 0], [0, 1, 0], [-1, 0, 0])
    assert_allclose(arc.centre, [0, 0, 0], atol=1e-15)
    assert arc.radius == pytest.approx(1.0) and arc.angle == pytest.approx(np.pi)
    rng = np.random.default_rng(21)
    for _ in range(20):
        centre = rng.uniform(-1, 1, 3)
        radius = rng.uniform(0.05, 1.0)
        e1, e2 = np.linalg.qr(rng.normal(size=(3, 2)))[0].T
        a, b, c = np.sort(rng.uniform(0, 2 * np.pi - 0.1, 3))
        points = [centre + radius * (np.cos(x) * e1 + np.sin(x) * e2) for x in (0, b - a,
                                                                                c - a)]
        arc = Arc.through(*points)
        assert_allclose(arc.centre, centre, atol=1e-9)
        assert_allclose(arc.radius, radius, rtol=1e-9)
        assert_allclose(arc.angle, c - a, rtol=1e-9)
        p, dp, _ = arc.point(np.linspace(0, 1, 50))
        assert_allclose(np.linalg.norm(p - centre, axis=1), radius, rtol=1e-9)
        assert_allclose(np.linalg.norm(dp, axis=1), arc.length, rtol=1e-12)
        assert_allclose(p[-1], points[2], atol=1e-9)
        # The arc passes through the interim point.
        assert np.min(np.linalg.norm(arc.point(np.linspace(0, 1, 20001))[0] - points[1],
                                     axis=1)) < 2e-4 * radius * 2 * np.pi


def test_arc_about_centre_and_axis_allows_the_full_circle():
    arc = Arc.about([0.5, 0, 0.2], [0, 0, 0.2], [0, 0, 1], [0.5, 0, 0.2])
    assert arc.angle == pytest.approx(2 * np.pi)
    quarter = Arc.about([0.5, 0, 0.2], [0, 0, 0.2], [0, 0, -1], [0, -0.5, 0.2])
    assert quarter.angle == pytest.approx(np.pi / 2)   # right-hand rule about -z
    assert_allclose(quarter.point(np.array([0.5]))[0][0],
                    [0.5 * np.cos(np.pi / 4), -0.5 * np.sin(np.pi / 4), 0.2], atol=1e-15)


def test_circle_errors_name_the_reason():
    with pytest.raises(InvalidInputError, match='full circle through an interim point is '
                                                'ambiguous'):
        Arc.through([1, 0, 0], [0, 1, 0], [1, 0, 0], 'segments[2]')
    with pytest.raises(InvalidInputError, match=r'segments\[1\].*collinear'):
        Arc.through([0, 0, 0], [1, 1, 1], [2, 2, 2], 'segments[1]')
    with pytest.raises(InvalidInputError, match='not on the circle of radius 0.5'):
        Arc.about([0.5, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0.6, 0])


def test_blend_is_tangent_continuous_never_stops_and_stays_in_the_radius():
    corners = np.array([[0, 0, 0], [0.4, 0, 0], [0.4, 0.3, 0.1], [0.0, 0.3, 0.1]], float)
    radii = [0.05, 0.08]
    path = line_path(corners, radii)
    s = np.linspace(0, path.length, 20001)
    st = path.state(s)
    speed = np.linalg.norm(st.tangents, axis=1)
    assert speed[1:-1].min() > 0.7                     # no stop anywhere inside
    assert speed.max() <= 1 + 1e-12                    # s is at least the distance travelled
    # Tangent continuity: finite-difference direction never jumps.
    steps = np.diff(st.positions, axis=0)
    directions = steps / np.linalg.norm(steps, axis=1, keepdims=True)
    turn = np.arccos(np.clip(np.sum(directions[1:] * directions[:-1], axis=1), -1, 1))
    assert turn.max() < 0.01
    for k, radius in enumerate(radii, start=1):
        window = np.abs(s - path.breaks[k]) < radius
        distance = np.linalg.norm(st.positions[window] - corners[k], axis=1)
        assert distance.max() <= radius * (1 + 1e-9)
        # It cuts the corner (does not pass through it) and leaves the segments at +-r.
        assert distance.min() > 0.1 * radius
        lines_before = st.positions[~window & (s < path.breaks[k])][-1]
        assert_allclose(np.linalg.norm(lines_before - corners[k]), radius, rtol=1e-3)
    # Outside the blend windows the path is exactly on the polyline.
    outside = np.abs(s - path.breaks[1]) > radii[0]
    outside &= np.abs(s - path.breaks[2]) > radii[1]
    first = outside & (s < path.breaks[1])
    assert_allclose(st.positions[first], np.outer(s[first], [1, 0, 0]), atol=1e-14)


def test_blend_of_orientations_has_a_continuous_angular_rate():
    rotations = [I3, poses.rotation_about_axis([0, 0, 1], 0.5),
                 poses.rotation_about_axis([0, 0, 1], 0.5)
                 @ poses.rotation_about_axis([1, 0, 0], 0.4)]
    path = line_path([[0, 0, 0], [0.3, 0, 0], [0.3, 0.3, 0]], [0.05], rotations)
    s = np.linspace(0, path.length, 4001)
    st = path.state(s)
    jumps = np.linalg.norm(np.diff(st.angular_rates[:-1], axis=0), axis=1)
    assert jumps.max() < 1e-2
    assert_allclose(st.rotations[-1], rotations[-1], atol=1e-13)
    # The rotation matrices stay orthonormal through the blend.
    assert_allclose(np.einsum('tij,tkj->tik', st.rotations, st.rotations),
                    np.broadcast_to(I3, st.rotations.shape), atol=1e-13)
    # The angular rate never exceeds the faster of the two segments' rates.
    segment_rates = [seg.rotation_angle / length
                     for seg, length in zip(path.segments, path.lengths)]
    assert np.linalg.norm(st.angular_rates, axis=1).max() <= max(segment_rates) * (1 + 1e-9)


def test_overlapping_blend_zones_are_rejected_with_the_reason():
    with pytest.raises(InvalidInputError, match=r'segments\[1\] has length 0.1 m: the blend '
                                                r'zones of its corners \(radii 0.06 \+ 0.05\) '
                                                'overlap'):
        line_path([[0, 0, 0], [0.3, 0, 0], [0.3, 0.1, 0], [0, 0.1, 0]], [0.06, 0.05])


def test_rate_bounds_of_a_blend():
    path = line_path([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [0.2])
    tangent, curvature, angular, angular_rate = path.rate_bounds()
    assert tangent == pytest.approx(1.0)
    # |e2 - e1| max r'' = sqrt(2) * 3/4 / w for a right angle (r'' peaks mid-window).
    assert curvature == pytest.approx(np.sqrt(2) * 0.75 / 0.2, rel=1e-4)
    assert angular == 0.0 and angular_rate == 0.0


def test_overlapping_blend_zones_name_the_request_segment():
    # A stop after segments[0] starts a new motion: the error still names segments[2].
    points = [[0, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0], [0.1, 0.12, 0], [0, 0.12, 0]]
    specs = [{'position': points[1]}, {'position': points[2], 'blend_radius': 0.01},
             {'position': points[3], 'blend_radius': 0.015}, {'position': points[4]}]
    start = np.eye(4)
    with pytest.raises(InvalidInputError, match=r'^segments\[2\] has length 0.02 m: the blend '
                                                r'zones of its corners \(radii 0.01 \+ 0.015\)'):
        build_paths(start, specs, 0.25)


@pytest.mark.parametrize('interim, message', [
    ([1e-7, 1e-7, 0], r'segments\[3\].interim \[1e-07, 1e-07, 0.0\]: the interim and start are '
                      r'1.41e-07 m apart, less than 0.001 of the 0.1 m'),
    ([1e-7, -1e-7, 0], 'the interim and start are 1.41e-07 m apart'),
    ([0.1, 1e-7, 0], 'the interim and end are 1e-07 m apart'),
    ([0.2, 1e-6, 0], r'segments\[3\].interim \[0.2, 1e-06, 0.0\]: .* are within 5e-07 m of one '
                     r'line, less than 0.0001 of their 0.2 m span: nearly collinear, the circle '
                     r'through them is ill-conditioned \(radius 1e\+04 m\)'),
    ([0.05, 1e-6, 0], r'within 1e-06 m of one line.*\(radius 1.25e\+03 m\)'),
])
def test_ill_conditioned_interim_points_are_refused_at_any_scale(interim, message):
    start, end = np.zeros(3), np.array([0.1, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match=message):
        Arc.through(start, np.array(interim, float), end, 'segments[3]')
    # The same triangle a thousand times larger or smaller is refused alike.
    for scale in (1e-3, 1e3):
        with pytest.raises(InvalidInputError, match='ill-conditioned'):
            Arc.through(start * scale, np.array(interim) * scale, end * scale, 'segments[3]')
    # A well-conditioned arc of the same chord is planned: 1 mm off its middle.
    arc = Arc.through(start, np.array([0.05, 1e-3, 0]), end)
    assert arc.radius == pytest.approx((0.05 ** 2 + 1e-3 ** 2) / 2e-3)


def test_third_derivative_of_arcs_and_blends():
    arc = Arc.through([0.2, 0, 0], [0, 0.2, 0], [-0.2, 0, 0])
    path = Path([make_segment(arc, I3, I3)], [], 0.5)
    st = path.state(np.linspace(0, path.length, 101)[1:-1])
    # Unit speed on a circle: |p'''| = 1 / rho^2 (and -p' / rho^2 in direction).
    assert_allclose(st.third_derivatives, -st.tangents / 0.2 ** 2, atol=1e-9)
    assert path.jerk_bounds()[0] == pytest.approx(25.0)
    blend = line_path([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [0.2])
    s = np.linspace(0.8 + 1e-6, 1.2 - 1e-6, 2001)
    numeric = np.gradient(blend.state(s).curvatures, s, axis=0)
    assert_allclose(blend.state(s).third_derivatives[5:-5], numeric[5:-5], atol=1e-3)
    assert blend.jerk_bounds()[0] == pytest.approx(np.sqrt(2) * 1.5 / 0.2 ** 2, rel=1e-6)
