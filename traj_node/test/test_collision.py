"""
The collision scene and checks (traj_node.collision).

Robot geometry from the URDF, the scene YAML, padding and ignored pairs, the broad phase's
bounds, and checks along trajectories that are dense enough (no robot point moves more than the
resolution between two checks).

Every figure is against an independent reference: KinematicChain's forward kinematics,
fcl distances measured directly, or brute-force sampling of the trajectory.
"""

import pickle
import re

from conftest import ARM6_JOINTS, LIMITS_2R, SCENE_2R, URDF_2R, URDF_6
import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.cartesian.chain import KinematicChain
from traj_node.collision import (
    check_collisions,
    find_collision,
    geometry,
    load_scene,
    min_clearance,
    Obstacle,
    RobotGeometry,
    Scene,
)
from traj_node.collision.check import check_times
from traj_node.core import plan, PlanRequest
from traj_node.core.errors import CollisionError, InvalidInputError

fcl = pytest.importorskip('fcl')


def shape_points(shape, count, rng):
    """(count, 3) points on the surface (box corners and faces, cylinder rims) of a shape."""
    if shape.kind == 'box':
        points = rng.uniform(-0.5, 0.5, (count, 3)) * shape.dimensions
        axis = rng.integers(0, 3, count)
        points[np.arange(count), axis] = np.sign(rng.uniform(-1, 1, count)) * (
            0.5 * np.asarray(shape.dimensions)[axis])
        return points
    if shape.kind == 'cylinder':
        radius, length = shape.dimensions
        angle = rng.uniform(0, 2 * np.pi, count)
        return np.column_stack([radius * np.cos(angle), radius * np.sin(angle),
                                rng.uniform(-0.5, 0.5, count) * length])
    direction = rng.normal(size=(count, 3))
    return shape.dimensions[0] * direction / np.linalg.norm(direction, axis=1, keepdims=True)


def world_points(robot, q, local):
    """(T, E * m, 3) the element points ``local`` (E, m, 3) at configurations q (T, n)."""
    transforms = robot.element_transforms(q)
    world = np.einsum('teij,emj->temi', transforms[..., :3, :3], local) \
        + transforms[:, :, None, :3, 3]
    return world.reshape(len(q), -1, 3)


# -- robot geometry ----------------------------------------------------------------------------
@pytest.mark.parametrize('urdf, tip', [(URDF_2R, 'tool'), (URDF_6, 'tool0')])
def test_link_frames_reproduce_the_kinematic_chain(urdf, tip):
    robot = RobotGeometry.from_urdf(urdf, 'base_link')
    chain = KinematicChain.from_urdf(urdf, 'base_link', tip)
    assert robot.joint_names == chain.joint_names
    q = np.random.default_rng(1).uniform(-3, 3, (50, chain.n_joints))
    frames = robot.link_frames(q)[:, robot.link_index(tip)]
    assert_allclose(frames, chain.forward(q), atol=1e-12)
    # the one-configuration path is the same arithmetic
    for k in range(5):
        assert_allclose(robot.element_transforms_one(q[k]),
                        robot.element_transforms(q[k:k + 2])[0], atol=1e-12)


def test_urdf_collision_elements_and_limits(robot2, robot6):
    assert [(e.link, e.shape.kind) for e in robot2.elements] == [
        ('base_link', 'cylinder'), ('link1', 'box'), ('link2', 'box')]
    assert_allclose(robot2.elements[1].shape.dimensions, [0.5, 0.06, 0.06])
    assert_allclose(robot2.elements[1].origin[:3, 3], [0.25, 0, 0])
    assert_allclose(robot2.position_limits, [[-3.14159, 3.14159]] * 2)
    assert len(robot6.elements) == 8  # wrist_1 has two, wrist_3 none
    with pytest.raises(InvalidInputError, match="joint 'gamma' is not a revolute"):
        RobotGeometry.from_urdf(URDF_2R, 'base_link', ['alpha', 'gamma'])
    with pytest.raises(InvalidInputError, match="base_link is 'world'"):
        RobotGeometry.from_urdf(URDF_2R, 'world')


def test_sweep_bound_holds_for_every_point_of_every_link(robot6):
    """
    Check that the sweep bound holds for every point of every link.

    The largest |p(q_b) - p(q_a)| over points of every shape <= sum_j r_j |q_b,j - q_a,j|, along
    the whole segment (the bound the checker and planner step by).
    """
    rng = np.random.default_rng(2)
    local = np.stack([shape_points(e.shape, 40, rng) for e in robot6.elements])
    local = np.einsum('eij,emj->emi', np.stack([e.origin[:3, :3] for e in robot6.elements]),
                      local) + np.stack([e.origin[:3, 3] for e in robot6.elements])[:, None]
    arms = robot6.lever_arms()
    worst = 0.0
    for _ in range(30):
        a = rng.uniform(-np.pi, np.pi, 6)
        b = a + rng.normal(scale=0.3, size=6)
        s = np.linspace(0, 1, 200)[:, None]
        points = world_points(robot6, a + s * (b - a), local)
        moved = np.linalg.norm(points - points[0], axis=2).max()
        bound = np.abs(b - a) @ arms
        worst = max(worst, moved / bound)
    assert 0.3 < worst <= 1.0  # a bound, and not a vacuous one


def test_covering_spheres_contain_their_shape_and_point_bounds_are_exact():
    rng = np.random.default_rng(3)
    for shape in (geometry.box([0.5, 0.06, 0.08]), geometry.cylinder(0.055, 0.425),
                  geometry.box([0.2, 0.2, 0.2]), geometry.sphere(0.1)):
        centres, radii = shape.covering_spheres()
        inside = rng.uniform(-0.5, 0.5, (3000, 3)) * np.max(shape.dimensions) * 2
        inside = inside[shape.distance_bound(inside) == 0]
        gaps = np.linalg.norm(inside[:, None] - centres[None], axis=2) - radii
        assert (gaps.min(axis=1) <= 1e-12).all()
        # the point-to-shape distance equals fcl's (a tiny sphere at the point)
        outside = rng.uniform(-1, 1, (20, 3))
        body = fcl.CollisionObject(shape.fcl_geometry(), fcl.Transform())
        for point, bound in zip(outside, shape.distance_bound(outside)):
            probe = fcl.CollisionObject(fcl.Sphere(1e-9), fcl.Transform(np.eye(3), point))
            exact = fcl.distance(body, probe, fcl.DistanceRequest(), fcl.DistanceResult())
            assert bound == pytest.approx(max(exact, 0.0), abs=1e-6)
    long_box = geometry.box([0.5, 0.06, 0.06]).covering_spheres()
    assert len(long_box[1]) == 6 and long_box[1][0] < 0.07  # one bounding sphere is 0.25


def test_broad_phase_bounds_never_exceed_the_exact_clearance(scene6):
    engine = scene6.engine
    q = np.random.default_rng(4).uniform(-np.pi, np.pi, (60, 6))
    transforms = scene6.robot.element_transforms(q)
    bounds = engine.bounds(transforms)
    placed = engine._placement()
    exact = np.array([[engine._clearance(transforms, t, k, placed)
                       for k in range(engine.n_pairs)] for t in range(len(q))])
    assert (bounds <= exact + 1e-9).all()
    # tight enough to decide most pairs without fcl
    assert np.mean(bounds > 0) > 0.5


# -- scene YAML and semantics ---------------------------------------------------------------------
def test_scene_file_loads_every_shape_and_pose(robot2, tmp_path):
    data = {'padding': 0.02, 'resolution': 0.004, 'disable_collisions': [['base_link', 'link2']],
            'obstacles': [
                {'name': 'b', 'type': 'box', 'size': [0.1, 0.2, 0.3], 'position': [1, 2, 3],
                 'rpy': [0, 0, np.pi / 2]},
                {'name': 's', 'type': 'sphere', 'radius': 0.1},
                {'name': 'c', 'type': 'cylinder', 'radius': 0.05, 'length': 0.4,
                 'orientation': [0, 0, 0.7071068, 0.7071068]}]}
    scene = load_scene(data, robot2)
    assert scene.obstacle_names == ['b', 's', 'c'] and scene.padding == 0.02
    assert_allclose(scene.obstacle('b').pose[:3, :2], [[0, -1], [1, 0], [0, 0]], atol=1e-12)
    assert_allclose(scene.obstacle('b').pose[:3, 3], [1, 2, 3])
    assert scene.disable_collisions == {frozenset(('base_link', 'link2'))}
    # YAML text and files give the same scene
    import yaml

    path = tmp_path / 'scene.yaml'
    path.write_text(yaml.safe_dump(data))
    assert load_scene(str(path), robot2).key == scene.key
    assert load_scene(yaml.safe_dump(data), robot2).key == scene.key
    # plain data: pickles, same content and same answers
    copy = pickle.loads(pickle.dumps(scene))
    assert copy.key == scene.key
    assert copy.clearance([0.3, 0.2]) == scene.clearance([0.3, 0.2])


@pytest.mark.parametrize('data, message', [
    ({'obstacles': [{'name': 'x', 'type': 'cone'}]}, r"obstacles\[0\]\.type is 'cone'"),
    ({'obstacles': [{'name': 'x', 'type': 'box'}]}, r'obstacles\[0\]\.size is missing'),
    ({'obstacles': [{'name': 'x', 'type': 'box', 'size': [1, -1, 1]}]},
     r'obstacles\[0\]\.size\[1\] is -1.0: must be > 0'),
    ({'obstacles': [{'name': 'x', 'type': 'sphere', 'radius': 1, 'colour': 'red'}]},
     r'obstacles\[0\]\.colour is not a field of a sphere'),
    ({'obstacles': [{'type': 'sphere', 'radius': 1}]}, r'obstacles\[0\]\.name is None'),
    ({'obstacles': [{'name': 'x', 'type': 'sphere', 'radius': 1}] * 2},
     "obstacle 'x' is given twice"),
    ({'obstacles': [{'name': 'link1', 'type': 'sphere', 'radius': 1}]},
     "obstacle 'link1' has the name of a robot link"),
    ({'frame': 'world'}, "scene.frame is 'world'"),
    ({'padding': -0.1}, 'padding is -0.1'),
    ({'disable_collisions': [['table', 'chair']]}, 'at least one must be a robot link'),
    ({'disable_collisions': [['link1']]}, r"disable_collisions\[0\] is \['link1'\]"),
    ({'obstacle': []}, 'scene.obstacle is not a scene field'),
    ({'obstacles': [{'name': 'm', 'type': 'mesh', 'file': 'missing.stl'}]},
     "missing.stl' does not exist"),
])
def test_bad_scenes_are_rejected_naming_the_field(robot2, data, message):
    with pytest.raises(InvalidInputError, match=message):
        load_scene(data, robot2)


@pytest.mark.parametrize('entry', [5, None, 'link1', {'link1': 'link2', 'base_link': 'x'}])
def test_a_disable_collisions_entry_that_is_no_list_is_refused_naming_it(robot2, entry):
    rule = 'must be a pair of names [a, b]: two links, or a link and an obstacle'
    with pytest.raises(InvalidInputError, match=re.escape(
            f'scene.disable_collisions[1] is {entry!r}: {rule}')):
        load_scene({'disable_collisions': [['link1', 'base_link'], entry]}, robot2)
    with pytest.raises(InvalidInputError, match=re.escape(
            f'disable_collisions[0] is {entry!r}: {rule}')):
        Scene(robot2, [], disable_collisions=[entry])
    # a list and a tuple of two names are pairs
    assert Scene(robot2, [], disable_collisions=[('link1', 'x')]).disable_collisions == {
        frozenset(('link1', 'x'))}


def _arm_along_x_with_ball(robot2, gap, padding):
    """
    Return the scene of the 2R arm and a ball ``gap`` beyond its tip.

    The arm straight along x has its tip face at x = 1.0; the ball is ``gap`` beyond it.
    """
    ball = Obstacle('ball', geometry.sphere(0.05),
                    np.array([[1, 0, 0, 1.0 + gap + 0.05], [0, 1, 0, 0], [0, 0, 1, 0],
                              [0, 0, 0, 1.0]]))
    return Scene(robot2, [ball], padding=padding)


def test_padding_sets_the_contact_distance(robot2):
    for padding, expected in ((0.0, 0.03), (0.02, 0.01)):
        value, contact = _arm_along_x_with_ball(robot2, 0.03, padding).clearance([0.0, 0.0])
        assert value == pytest.approx(expected, abs=1e-6)
        assert (contact.link, contact.obstacle) == ('link2', 'ball')
    assert _arm_along_x_with_ball(robot2, 0.03, 0.029).contact([0.0, 0.0]) is None
    contact = _arm_along_x_with_ball(robot2, 0.03, 0.031).contact([0.0, 0.0])
    assert (contact.link, contact.obstacle) == ('link2', 'ball')
    assert contact.clearance == pytest.approx(-0.001, abs=1e-6)


def test_self_collision_skips_adjacent_links_and_ignored_pairs(robot2):
    scene = Scene(robot2, [])
    # link1 and link2 overlap at the elbow in every configuration: adjacent, never checked
    assert scene.contact([0.4, 0.0]) is None and scene.contact([0.4, 2.5]) is None
    # folded back, link2 lies over the base: a self-collision naming both links
    contact = scene.contact([0.0, 3.1])
    assert {contact.link, contact.other_link} == {'base_link', 'link2'}
    assert contact.obstacle is None and 'collides with link' in contact.describe()
    ignoring = Scene(robot2, [], disable_collisions=[['link2', 'base_link']])
    assert ignoring.contact([0.0, 3.1]) is None
    # a link-obstacle pair can be ignored too
    scene = _arm_along_x_with_ball(robot2, -0.02, 0.0)
    assert scene.contact([0.0, 0.0]).obstacle == 'ball'
    ignoring = Scene(robot2, scene.obstacles, disable_collisions=[['link2', 'ball']])
    assert ignoring.contact([0.0, 0.0]) is None


def test_scene_changes_make_new_scenes(scene2):
    moved = scene2.with_obstacles([Obstacle('block', geometry.sphere(0.05),
                                            np.diag([1.0, 1, 1, 1]))])
    assert moved.obstacle_names == ['block'] and moved.key != scene2.key
    assert scene2.obstacle('block').shape.kind == 'box'  # the original is unchanged
    assert scene2.without_obstacles(['block', 'unknown']).obstacle_names == []


def test_mesh_obstacles_load_with_trimesh(robot2, tmp_path):
    trimesh = pytest.importorskip('trimesh')
    trimesh.creation.box((0.2, 0.2, 0.5)).export(tmp_path / 'block.stl')
    (tmp_path / 'scene.yaml').write_text(
        'obstacles:\n  - {name: part, type: mesh, file: block.stl, position: [0.75, 0, 0]}\n')
    meshed = load_scene(str(tmp_path / 'scene.yaml'), robot2)
    boxed = load_scene(SCENE_2R, robot2)
    q = np.random.default_rng(5).uniform(-3, 3, (300, 2))
    # the same block as a mesh and as a box: the same verdicts, clearances within 1e-6 m
    same = Scene(robot2, boxed.obstacles, padding=0.0)
    assert (meshed.in_collision(q) == same.in_collision(q)).all()
    for k in range(20):
        assert meshed.clearance(q[k])[0] == pytest.approx(same.clearance(q[k])[0], abs=1e-6)


def test_a_mesh_is_a_surface_a_robot_inside_it_is_clear(robot2, tmp_path):
    """
    A robot inside a mesh obstacle does not collide with it (fcl measures to its triangles).

    The same 3 m cube around the whole arm: as a box primitive (a solid) every link collides;
    as a mesh the clearance is the distance to the nearest face (the tip face of link2 at
    x = 1.0 m, the cube's face at 1.5 m). A link that crosses the faces collides with both.
    """
    trimesh = pytest.importorskip('trimesh')
    trimesh.creation.box((3.0, 3.0, 3.0)).export(tmp_path / 'cube.stl')
    ignore_self = [['base_link', 'link2']]
    solid = load_scene({'disable_collisions': ignore_self, 'obstacles': [
        {'name': 'cube', 'type': 'box', 'size': [3.0, 3.0, 3.0]}]}, robot2)
    surface = load_scene({'disable_collisions': ignore_self, 'obstacles': [
        {'name': 'cube', 'type': 'mesh', 'file': str(tmp_path / 'cube.stl')}]}, robot2)
    q = np.zeros((1, 2))
    assert solid.in_collision(q)[0] and solid.clearance(q[0])[0] == 0.0
    assert not surface.in_collision(q)[0]
    value, contact = surface.clearance(q[0])
    assert value == pytest.approx(0.5, abs=1e-6) and (contact.link, contact.obstacle) == (
        'link2', 'cube')
    # moved so that its face at x = 0.75 m cuts link2: both collide
    for scene in (solid, surface):
        moved = scene.with_obstacles([Obstacle('cube', scene.obstacle('cube').shape,
                                               np.array([[1, 0, 0, 2.25], [0, 1, 0, 0],
                                                         [0, 0, 1, 0], [0, 0, 0, 1.0]]))])
        assert moved.contact(q[0]).obstacle == 'cube'


# -- checks along trajectories ----------------------------------------------------------------
def straight_2r(method='ruckig'):
    return plan(PlanRequest.create(method, ['alpha', 'beta'],
                                   [{'positions': [-1.2, 0.6]}, {'positions': [1.2, -0.6]}],
                                   LIMITS_2R))


def test_straight_path_of_the_2r_example_collides_naming_link_and_obstacle(scene2):
    trajectory = straight_2r()
    with pytest.raises(CollisionError) as caught:
        check_collisions(trajectory, scene2)
    error = caught.value
    assert (error.link, error.obstacle, error.other_link) == ('link2', 'block', None)
    assert re.fullmatch(r"at t = \d+\.\d{3} s link 'link2' collides with obstacle 'block'",
                        str(error))
    # the first contact of a brute-force scan (every 0.1 ms) is within one check step
    t = np.arange(trajectory.start_time, trajectory.end_time, 1e-4)
    first = t[np.argmax(scene2.in_collision(trajectory(t)))]
    times = check_times(trajectory, scene2)
    step = np.diff(times).max()
    assert first - 1e-4 <= error.time <= first + step
    assert step < 0.01


def test_checks_are_dense_enough_for_the_resolution(scene6):
    """
    Check that the checks are dense enough for the resolution.

    Between consecutive check times no point of any link moves more than the resolution
    (measured on surface points every 1/20 of a step).
    """
    rng = np.random.default_rng(6)
    robot = scene6.robot
    local = np.stack([shape_points(e.shape, 30, rng) for e in robot.elements])
    local = np.einsum('eij,emj->emi', np.stack([e.origin[:3, :3] for e in robot.elements]),
                      local) + np.stack([e.origin[:3, 3] for e in robot.elements])[:, None]
    start = [-0.39, -2.03, -1.78, -0.9, 1.57, -1.96]
    trajectory = plan(PlanRequest.create(
        'ruckig', ARM6_JOINTS,
        [{'positions': start}, {'positions': [0.8, -1.5, -1.2, -1.5, 1.0, 0]},
         {'positions': start}],
        {'max_velocity': 1.5, 'max_acceleration': 4.0, 'max_jerk': 30.0}))
    times = check_times(trajectory, scene6)
    fine = np.unique(np.concatenate([times, (times[:-1, None] + np.diff(times)[:, None]
                                             * np.linspace(0, 1, 20)[None]).ravel()]))
    points = world_points(robot, trajectory(fine), local)
    owner = np.searchsorted(times, fine, side='right') - 1
    owner[-1] = len(times) - 2
    anchor = world_points(robot, trajectory(times), local)[np.clip(owner, 0, len(times) - 1)]
    moved = np.linalg.norm(points - anchor, axis=2).max()
    assert moved <= scene6.resolution
    assert moved > 0.2 * scene6.resolution  # the steps are not needlessly small (1.5 mm)
    assert len(times) < 4000


def test_min_clearance_matches_a_brute_force_scan(scene2):
    trajectory = plan(PlanRequest.create(
        'ruckig', ['alpha', 'beta'],
        [{'positions': [-1.2, 0.6]}, {'positions': [-1.2, 2.0]}, {'positions': [1.2, 2.0]}],
        LIMITS_2R))
    assert find_collision(trajectory, scene2) is None
    result = min_clearance(trajectory, scene2)
    t = np.linspace(trajectory.start_time, trajectory.end_time, 3000)
    values = [scene2.clearance(q)[0] for q in trajectory(t)]
    assert result.value == pytest.approx(min(values), abs=scene2.resolution)
    assert result.contact.obstacle == 'block' and result.value > 0
    assert re.match(r"min clearance 0\.\d{4} m at t = \d+\.\d{3} s between link 'link2' and "
                    r"obstacle 'block'", result.describe())


def test_a_trajectory_must_name_every_joint_of_the_model(scene2):
    trajectory = plan(PlanRequest.create('ruckig', ['alpha'], [{'positions': [0]},
                                                               {'positions': [1]}],
                                         {'max_velocity': 1, 'max_acceleration': 1,
                                          'max_jerk': 1}))
    with pytest.raises(InvalidInputError, match="joint 'beta' of the collision model"):
        check_collisions(trajectory, scene2)


def test_the_collision_package_never_imports_rclpy():
    import subprocess
    import sys

    modules = ['traj_node.collision', 'traj_node.collision.cspace', 'traj_node.collision.method',
               'traj_node.collision.engine', 'traj_node.tools.collision_cli',
               'traj_node.tools.collision_plot']
    code = ('import importlib, sys\n'
            f'for name in {modules!r}:\n'
            '    importlib.import_module(name)\n'
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', "
            "'visualization_msgs', 'std_msgs')))\n")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == '[]'


@pytest.mark.parametrize('resolution', [0.0, 1e-9, 9.9e-5])
def test_a_resolution_finer_than_a_tenth_of_a_millimetre_is_refused(robot2, resolution):
    with pytest.raises(InvalidInputError, match=f'^resolution is {resolution:g}: must be at '
                                                'least 0.0001 m$'):
        Scene(robot2, [], resolution=resolution)
    assert Scene(robot2, [], resolution=1e-4).resolution == 1e-4


@pytest.mark.parametrize('resolution', [0.11, 5])
def test_a_resolution_coarser_than_a_tenth_of_a_metre_is_refused(robot2, resolution):
    # 5 (meant as 5 mm) would check the straight 2R line through the block in 10 checks and
    # pass it
    with pytest.raises(InvalidInputError, match=re.escape(
            f'resolution is {resolution:g}: must be at most 0.1 m (the largest move of any '
            'robot point between two checks, in metres: 5 mm is 0.005)')):
        load_scene({'resolution': resolution}, robot2)
    assert Scene(robot2, [], resolution=0.1).resolution == 0.1


def test_too_many_checks_from_a_huge_padding_name_the_padding(robot2):
    # link2 folded over the base is the only self pair: ignored, nothing collides
    scene = Scene(robot2, [], padding=5000.0, disable_collisions=[['base_link', 'link2']])
    with pytest.raises(InvalidInputError, match=(
            r'^the trajectory needs 4\.2\d+e\+06 collision checks at resolution 0\.005 m \(more '
            r'than 2000000\): its robot points travel up to 2\.11\d+e\+04 m, 3\.5\d+ m without '
            r'the padding: padding 5000 m is too large \(it lengthens the lever arm of every '
            r'joint by as much\)$')):
        check_times(straight_2r(), scene)
    # without the padding the same motion needs few checks
    assert len(check_times(straight_2r(), Scene(robot2, []))) < 2000
    with pytest.raises(InvalidInputError, match=r'^padding is 1e\+07: must be at most 1e\+06 m$'):
        Scene(robot2, [], padding=1e7)


@pytest.mark.parametrize('obstacle, message', [
    ({'type': 'sphere', 'radius': 0.1, 'position': [1e200, 0, 0]},
     r'scene.obstacles[1].position[0] is 1e+200: every coordinate must be within +-1e+06 m'),
    ({'type': 'box', 'size': [0.1, 2e6, 0.1]},
     r'scene.obstacles[1].size[1] is 2e+06: must be at most 1e+06 m'),
    ({'type': 'sphere', 'radius': 1e300}, 'scene.obstacles[1].radius[0] is 1e+300: must be at '
                                          'most 1e+06 m'),
    ({'type': 'cylinder', 'radius': 0.1, 'length': 1e7},
     'scene.obstacles[1].length[0] is 1e+07: must be at most 1e+06 m'),
])
def test_obstacles_beyond_a_million_metres_are_refused_naming_the_field(robot2, obstacle,
                                                                        message):
    block = {'name': 'block', 'type': 'box', 'size': [0.2, 0.2, 0.5], 'position': [0.75, 0, 0]}
    with pytest.raises(InvalidInputError, match=re.escape(message)):
        load_scene({'obstacles': [block, dict(obstacle, name='far')]}, robot2)


def test_norms_of_one_off_sizes_do_not_overflow():
    vectors = np.array([[3e200, 4e200, 0.0], [0.0, 0.0, 0.0], [-3.0, 0.0, 4.0]])
    assert_allclose(geometry.norm(vectors), [5e200, 0.0, 5.0], rtol=1e-15)
    with np.errstate(over='ignore'):
        assert np.isinf(np.linalg.norm(vectors[0]))  # what the squares of the components give


def test_mesh_vertices_and_obstacle_poses_beyond_a_million_metres_are_refused(robot2, tmp_path):
    trimesh = pytest.importorskip('trimesh')
    trimesh.creation.box((0.2, 0.2, 0.5)).export(tmp_path / 'block.stl')
    with pytest.raises(InvalidInputError, match=re.escape(
            'scene.obstacles[0].scale[0] is 1e+08: must be at most 1e+06 m')):
        load_scene({'obstacles': [{'name': 'm', 'type': 'mesh', 'file': 'block.stl',
                                   'scale': [1e8, 1, 1]}]}, robot2, directory=str(tmp_path))
    # a scale within the bound that carries the vertices beyond it
    moved = trimesh.creation.box((0.2, 0.2, 0.5))
    moved.apply_translation([5.0, 0, 0])
    moved.export(tmp_path / 'moved.stl')
    with pytest.raises(InvalidInputError, match=re.escape(
            'scene.obstacles[0].file (' + str(tmp_path / 'moved.stl') + ') has vertex ')) as error:
        load_scene({'obstacles': [{'name': 'm', 'type': 'mesh', 'file': 'moved.stl',
                                   'scale': [1e6, 1, 1]}]}, robot2, directory=str(tmp_path))
    assert 'every vertex coordinate must be within +-1e+06 m' in str(error.value)
    far = np.eye(4)
    far[0, 3] = -2e6
    with pytest.raises(InvalidInputError, match=re.escape(
            "obstacle 'ball' position[0] is -2e+06: every coordinate must be within +-1e+06 m")):
        Obstacle('ball', geometry.sphere(0.1), far)


def test_an_obstacle_a_million_metres_away_leaves_planning_and_checks_exact(robot2):
    """At the bound the squared distances stay finite under the planner's raised FP errors."""
    block = {'name': 'block', 'type': 'box', 'size': [0.2, 0.2, 0.5], 'position': [0.75, 0, 0]}
    far = {'name': 'far', 'type': 'sphere', 'radius': 0.1, 'position': [-1e6, 1e6, 1e6]}
    scene = load_scene({'obstacles': [block, far]}, robot2)
    alone = load_scene({'obstacles': [block]}, robot2)
    trajectory = plan(PlanRequest.create(
        'collision_free', ['alpha', 'beta'], [{'positions': [-1.2, 0.6]},
                                              {'positions': [1.2, -0.6]}],
        LIMITS_2R, {'scene': scene, 'seed': 1}))
    assert min_clearance(trajectory, scene).value > 0
    with pytest.raises(CollisionError, match="link 'link2' collides with obstacle 'block'"):
        check_collisions(straight_2r(), scene)
    q = np.random.default_rng(2).uniform(-3, 3, (50, 2))
    assert (scene.in_collision(q) == alone.in_collision(q)).all()


def _far_spheres(count):
    """``count`` 5 mm spheres on the x axis from 5 m out, beyond the 2R arm's reach."""
    obstacles = []
    for i in range(count):
        pose = np.eye(4)
        pose[0, 3] = 5.0 + 0.01 * i
        obstacles.append(Obstacle(f'm/{i}', geometry.sphere(0.005), pose))
    return obstacles


def test_a_scene_holds_at_most_a_thousand_obstacles(robot2):
    from traj_node.collision.scene import MAX_OBSTACLES

    assert MAX_OBSTACLES == 1000
    assert len(Scene(robot2, _far_spheres(1000)).obstacles) == 1000
    with pytest.raises(InvalidInputError, match=re.escape(
            'the scene has 1001 obstacles: at most 1000 (every check compares each robot '
            'shape with each obstacle)')):
        Scene(robot2, _far_spheres(1001))
    entries = [{'name': f'b{i}', 'type': 'sphere', 'radius': 0.01, 'position': [5, 0, i]}
               for i in range(1001)]
    with pytest.raises(InvalidInputError, match=re.escape(
            'scene.obstacles has 1001 entries: at most 1000')):
        load_scene({'obstacles': entries}, robot2)


def test_a_thousand_obstacles_check_in_bounded_memory(robot2):
    """One check of 1520 configurations: its broad phase goes in batches of ~16 MB tables."""
    import tracemalloc

    from traj_node.collision.engine import BATCH_FLOATS

    # link2 folded over the base ignored: the nearest pair is a link and a sphere
    scene = Scene(robot2, _far_spheres(1000), disable_collisions=[['base_link', 'link2']])
    engine = scene.engine
    assert engine.batch * (engine.n_elements * 1000 + 3 * engine.n_pairs) <= BATCH_FLOATS
    trajectory = plan(PlanRequest.create(
        'ruckig', ['alpha', 'beta'], [{'positions': [-2.5, 2.0]}, {'positions': [2.5, -2.0]}],
        LIMITS_2R))
    tracemalloc.start()
    try:
        assert check_collisions(trajectory, scene) == 1520
        nearest = min_clearance(trajectory, scene)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert 3.9 < nearest.value < 4.0 and nearest.contact.obstacle == 'm/0'
    # one pass over the 1520 configurations held 150 MB of tables
    assert peak < 50e6, f'{peak / 1e6:.0f} MB'


def test_batches_of_configurations_give_the_results_of_one_pass(scene6):
    engine = scene6.engine
    q = np.random.default_rng(4).uniform(-np.pi, np.pi, (300, 6))
    batch = engine.batch
    assert batch >= len(q)  # the arm's table scene: one batch
    whole = (engine.first_collision(q), engine.collision_mask(q), engine.clearances(q),
             engine.clearances(q, scaled=True, cap=0.05), engine.lower_bounds(q),
             engine.all_clear(q[:40], 0.01), engine.all_clear(q[~engine.collision_mask(q)], 0.0))
    try:
        engine.batch = 7
        batched = (engine.first_collision(q), engine.collision_mask(q), engine.clearances(q),
                   engine.clearances(q, scaled=True, cap=0.05), engine.lower_bounds(q),
                   engine.all_clear(q[:40], 0.01),
                   engine.all_clear(q[~engine.collision_mask(q)], 0.0))
    finally:
        engine.batch = batch
    assert whole[0] == batched[0] and whole[0] is not None
    assert (whole[1] == batched[1]).all() and 0 < whole[1].sum() < len(q)
    for k in (2, 3):
        assert (whole[k][0] == batched[k][0]).all() and whole[k][1] == batched[k][1]
    assert (whole[4] == batched[4]).all()
    assert whole[5:] == batched[5:] == (False, True)


# -- prismatic travel and the sweep bound -------------------------------------------------------
def slider_urdf(upper):
    """Return a URDF: a yaw joint carrying a slider (travel 0 .. ``upper`` m), a 0.1 m bar."""
    return f"""<?xml version="1.0"?>
<robot name="slider">
  <link name="base_link"/>
  <link name="carriage"/>
  <link name="arm"><collision><origin xyz="0 0 0" rpy="0 0 0"/>
    <geometry><box size="0.1 0.02 0.02"/></geometry></collision></link>
  <joint name="yaw" type="revolute"><parent link="base_link"/><child link="carriage"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="ext" type="prismatic"><parent link="carriage"/><child link="arm"/>
    <origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="{upper}" effort="1" velocity="1"/></joint>
</robot>"""


def wall_at(angle):
    """Return a scene: a 1 mm radial wall at yaw ``angle``, 1.9 .. 2.1 m from the axis."""
    return {'obstacles': [{'name': 'wall', 'type': 'box', 'size': [0.2, 0.001, 0.2],
                           'position': [2.0 * np.cos(angle), 2.0 * np.sin(angle), 0.0],
                           'rpy': [0.0, 0.0, angle]}]}


def slider_scene(upper, angle=0.27):
    return load_scene(wall_at(angle),
                      RobotGeometry.from_urdf(slider_urdf(upper), 'base_link', ['yaw', 'ext']))


def sweep_through_the_wall():
    """Swing the bar 2 m out from yaw 0 to 0.5 rad (through the wall at 0.27 rad)."""
    return plan(PlanRequest.create('lspb', ['yaw', 'ext'], [{'positions': [0.0, 2.0]},
                                                            {'positions': [0.5, 2.0]}],
                                   {'max_velocity': 1.0, 'max_acceleration': 2.0}))


def test_the_engine_cache_tells_robots_apart_by_their_prismatic_travel():
    from traj_node.collision import scene as scene_module

    short, long_ = slider_scene(0.01), slider_scene(2.5)
    assert short.key != long_.key
    scene_module._engines.clear()
    bar = np.sqrt(0.05 ** 2 + 2 * 0.01 ** 2)  # the bar's bounding radius
    assert short.engine.lever_arms[0] == pytest.approx(0.01 + bar)
    # built after the short slider's: its own lever arm, 2.5 m of travel out
    assert long_.engine.lever_arms[0] == pytest.approx(2.5 + bar)
    assert long_.contact([0.27, 2.0]) is not None
    time, contact = find_collision(sweep_through_the_wall(), long_)
    assert contact.obstacle == 'wall' and 0.4 < time < 0.6


def test_checks_cover_a_prismatic_joint_beyond_its_urdf_travel():
    # The URDF says 0 .. 0.01 m; the trajectory holds the slider at 2 m.
    scene = slider_scene(0.01)
    trajectory = sweep_through_the_wall()
    times = check_times(trajectory, scene)
    yaw = trajectory(times)[:, 0]
    # The bar's farthest point from the yaw axis is 2.05 m out (plus its half section).
    reach = np.hypot(2.05, np.sqrt(2) * 0.01)
    assert np.abs(np.diff(yaw)).max() * reach <= scene.resolution
    time, contact = find_collision(trajectory, scene)
    assert contact.obstacle == 'wall' and 0.4 < time < 0.6
    # within the URDF's travel nothing changes: the bound of the URDF
    inside = plan(PlanRequest.create('lspb', ['yaw', 'ext'], [{'positions': [0.0, 0.005]},
                                                              {'positions': [0.5, 0.005]}],
                                     {'max_velocity': 1.0, 'max_acceleration': 2.0}))
    engine = scene.engine
    assert engine.lever_arms_within([[0.0, 0.5], [0.0, 0.005]]) is engine.lever_arms
    assert len(check_times(inside, scene)) < len(times) / 10


@pytest.mark.parametrize('data, message', [
    ({'obstacles': [{'name': 'x', 'type': ['box'], 'size': [1, 1, 1]}]},
     r"obstacles\[0\]\.type is \['box'\] \(obstacle 'x'\): must be one of box, sphere"),
    ({'padding': True}, 'padding is True: must be a number'),
    ({'resolution': False}, 'resolution is False: must be a number'),
])
def test_booleans_and_lists_are_no_scene_values(robot2, data, message):
    with pytest.raises(InvalidInputError, match=message):
        load_scene(data, robot2)


def test_threads_sharing_an_engine_measure_their_own_configurations(scene6):
    import sys
    import threading

    engine = scene6.engine
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, (4000, 6))
    q = q[engine.lower_bounds(q, scaled=False) <= 0][:200]  # fcl decides these
    truth = [engine.clearance_one(x)[0] for x in q]
    wrong = []

    def measure(order):
        for _ in range(10):
            for i in order:
                value = engine.clearance_one(q[i])[0]
                if value != truth[i]:
                    wrong.append((i, value))

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as possible
    try:
        threads = [threading.Thread(target=measure, args=(order,))
                   for order in (range(len(q)), range(len(q) - 1, -1, -1))]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        sys.setswitchinterval(interval)
    assert wrong == []
