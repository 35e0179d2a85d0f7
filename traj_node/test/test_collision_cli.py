"""
``traj-plan plan`` with ``robot`` and ``scene``.

Every plan checked against the obstacles, ``min_clearance`` in the output, method
``collision_free``, and the scene and C-space plots.

Through the real console script (its stderr must stay one line: no OMPL or nanobind chatter).
"""

import json
from pathlib import Path
import re

import numpy as np
import pytest
from test_cli import assert_one_line_error, PNG_MAGIC, run_script, write_request
import yaml

pytest.importorskip('fcl')
pytest.importorskip('ompl')

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
ROBOT = {'urdf': str(ROOT / 'urdf' / 'planar_2r_collision.urdf'), 'base_link': 'base_link'}
STRAIGHT = {
    'method': 'ruckig', 'joint_names': ['alpha', 'beta'],
    'waypoints': [{'positions': [-1.2, 0.6]}, {'positions': [1.2, -0.6]}],
    'limits': {'max_velocity': 2.0, 'max_acceleration': 4.0, 'max_jerk': 20.0},
    'robot': ROBOT, 'scene': str(EXAMPLES / 'scene_planar_2r.yaml'),
}


def test_the_2r_example_goes_around_the_block_and_draws_both_pictures(tmp_path):
    scene_png, cspace_png = tmp_path / 'scene.png', tmp_path / 'cspace.png'
    status, out, err = run_script('plan', EXAMPLES / 'collision_free_2r.yaml', '--dt', '0.05',
                                  '--plot-scene', scene_png, '--plot-cspace', cspace_png)
    assert status == 0 and err == '', err
    result = json.loads(out)
    assert result['method'] == 'collision_free'
    assert result['min_clearance'] > 0.005
    assert result['min_clearance_link'] == 'link2' and result['min_clearance_with'] == 'block'
    assert 0 <= result['min_clearance_time'] <= result['duration']
    positions = np.array(result['positions'])
    assert np.allclose(positions[0], [-1.2, 0.6]) and np.allclose(positions[-1], [1.2, -0.6])
    for png in (scene_png, cspace_png):
        assert png.read_bytes()[:8] == PNG_MAGIC


def test_any_method_is_checked_against_the_scene(tmp_path):
    assert_one_line_error(
        *run_script('plan', write_request(tmp_path, STRAIGHT)),
        r"at t = \d+\.\d{3} s link 'link2' collides with obstacle 'block'$")


def test_a_free_plan_reports_its_clearance_with_an_inline_scene(tmp_path):
    data = dict(STRAIGHT, waypoints=[{'positions': [-1.2, 0.6]}, {'positions': [-0.4, 1.2]}],
                scene={'padding': 0.02, 'obstacles': [
                    {'name': 'ball', 'type': 'sphere', 'radius': 0.1,
                     'position': [-0.7, 0.0, 0.0]}]})
    status, out, err = run_script('plan', write_request(tmp_path, data), '--format', 'json')
    assert status == 0, err
    result = json.loads(out)
    # the nearest pair is link2 folded over the base; the clearance is positive
    assert result['min_clearance'] > 0
    assert (result['min_clearance_link'], result['min_clearance_with']) == ('base_link', 'link2')
    # CSV rows are samples: the scalar clearance is JSON only
    status, out, _ = run_script('plan', write_request(tmp_path, data), '--format', 'csv')
    assert status == 0 and 'min_clearance' not in out.splitlines()[0]


def test_the_scene_file_is_relative_to_the_request(tmp_path):
    (tmp_path / 'scene.yaml').write_text(yaml.safe_dump(
        {'obstacles': [{'name': 'ball', 'type': 'sphere', 'radius': 0.1,
                        'position': [0.75, 0.0, 0.0]}]}))
    data = dict(STRAIGHT, scene='scene.yaml')
    assert_one_line_error(*run_script('plan', write_request(tmp_path, data)),
                          "collides with obstacle 'ball'")


@pytest.mark.parametrize('changes, argv, pattern', [
    ({'scene': None}, [], 'robot is given without scene'),
    ({'robot': None}, [], 'scene is given without robot'),
    ({'scene': 'missing.yaml'}, [], r"scene file '.*missing\.yaml' does not exist"),
    ({'robot': {'urdf': ROBOT['urdf']}}, [], 'robot.base_link is missing'),
    ({'scene': {'obstacles': [{'name': 'b', 'type': 'box'}]}}, [],
     r'scene\.obstacles\[0\]\.size is missing'),
    ({'scene': {'disable_collisions': [5]}}, [],
     re.escape('scene.disable_collisions[0] is 5: must be a pair of names [a, b]: two links, '
               'or a link and an obstacle')),
    ({'scene': {'disable_collisions': [None]}}, [],
     re.escape('scene.disable_collisions[0] is None: must be a pair of names')),
    ({'method': 'collision_free', 'waypoints': [{'positions': [-1.2, 0.6]},
                                                {'positions': [0.0, 0.0]}]}, [],
     r"waypoints\[1\] \(the goal\) is in collision: link 'link2' collides with obstacle "
     r"'block'"),
])
def test_bad_collision_requests_are_one_line_errors(tmp_path, changes, argv, pattern):
    data = {k: v for k, v in dict(STRAIGHT, **changes).items() if v is not None}
    assert_one_line_error(*run_script('plan', write_request(tmp_path, data), *argv), pattern)


def test_a_robot_file_that_is_not_utf8_is_a_one_line_error(tmp_path):
    binary = tmp_path / 'robot.urdf'
    binary.write_bytes(b'<robot name="x">\xff\xfe</robot>')
    data = dict(STRAIGHT, robot={'urdf': str(binary), 'base_link': 'base_link'})
    assert_one_line_error(*run_script('plan', write_request(tmp_path, data)), re.escape(
        f"robot.urdf is '{binary}': the file is not UTF-8 text (byte 16: invalid start byte)"))


def test_collision_plots_need_a_scene(tmp_path):
    data = {k: v for k, v in STRAIGHT.items() if k not in ('robot', 'scene')}
    assert_one_line_error(
        *run_script('plan', write_request(tmp_path, data), '--plot-cspace', tmp_path / 'c.png'),
        '--plot-cspace needs a scene')


def test_the_c_space_grid_shades_the_block_and_the_folded_arm():
    """The C-obstacle of the 2R example: the straight line crosses it, the plan does not."""
    from traj_node.collision import load_scene, RobotGeometry
    from traj_node.tools.collision_plot import cspace_grid

    robot = RobotGeometry.from_urdf(ROBOT['urdf'], 'base_link', ['alpha', 'beta'])
    scene = load_scene(str(EXAMPLES / 'scene_planar_2r.yaml'), robot)
    axes, collides = cspace_grid(scene, ['alpha', 'beta'], [0.0, 0.0], grid=61)
    assert collides.shape == (61, 61)
    alpha, beta = axes
    # the straight arm (beta = 0) at alpha = 0 points into the block; folded back (|beta| near
    # pi) link2 lies over the base
    assert collides[30, 30] and collides[10, 0] and collides[50, 60]
    assert not collides[0, 30]
    assert 0.05 < collides.mean() < 0.3
    assert re.match(r'^-?\d', f'{alpha[0]:.3f}')


@pytest.mark.parametrize('plane', [(0, 1), (1, 2), (0, 2)])
def test_a_sphere_is_drawn_as_a_circle_of_its_radius_in_every_view(plane):
    from traj_node.collision import geometry
    from traj_node.tools.collision_plot import _footprint

    pose = np.eye(4)
    pose[:3, :3] = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]  # rotated: a sphere looks the same
    pose[:3, 3] = [0.3, -0.2, 0.5]
    outline = _footprint(geometry.sphere(0.1), pose, plane)
    centre = pose[list(plane), 3]
    distances = np.linalg.norm(outline - centre, axis=1)
    assert np.allclose(distances, 0.1)
    # the polygon spans the diameter both ways (the flat outline spanned 0 m in y-z)
    assert np.ptp(outline[:, 0]) > 0.199 and np.ptp(outline[:, 1]) > 0.199


def test_a_scene_plot_of_an_unsupported_format_is_a_one_line_error(tmp_path):
    scene = tmp_path / 'scene.txt'
    assert_one_line_error(
        *run_script('plan', EXAMPLES / 'collision_free_2r.yaml', '--plot-scene', scene),
        r"--plot-scene '.*scene\.txt' cannot be written: format 'txt' is not supported")
    assert not scene.exists()
