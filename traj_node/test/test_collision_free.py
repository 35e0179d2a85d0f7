"""
The method ``collision_free``.

OMPL RRT-Connect around the obstacles in C-space, timed under the limits, and verified along
the whole timed trajectory.

Seeded throughout: a seed fixes the path (OMPL's samplers and the shortcutting), so the
figures asserted here do not depend on the machine's speed; the budgets are generous so
that a loaded machine does not fail a search that a seed makes succeed.
"""

import time

from conftest import ARM6_JOINTS, JOINTS_2R, LIMITS_2R, SCENE_2R, URDF_2R
import numpy as np
from numpy.testing import assert_allclose
import pytest
from traj_node.collision import (
    check_collisions,
    find_collision,
    load_scene,
    min_clearance,
    Scene,
)
from traj_node.collision import method as cf
from traj_node.collision.cspace import path_length
from traj_node.core import plan, PlanRequest
from traj_node.core.errors import CollisionError, InvalidInputError
from traj_node.core.limits import check_limits

pytest.importorskip('fcl')
pytest.importorskip('ompl')

LIMITS_6 = {'max_velocity': 1.5, 'max_acceleration': 4.0, 'max_jerk': 30.0}
START_2R, GOAL_2R = [-1.2, 0.6], [1.2, -0.6]
# The arm6 example: the tool 0.2 m above the table on either side of the box.
START_6 = [-0.391, -2.031, -1.782, -0.9, 1.571, -1.961]
GOAL_6 = [0.831, -2.031, -1.782, -0.9, 1.571, -0.74]
BUDGET = 20.0


def request(points, scene, limits=LIMITS_2R, names=JOINTS_2R, **options):
    options.setdefault('time_budget', BUDGET)
    return PlanRequest.create('collision_free', names, [{'positions': p} for p in points],
                              limits, {'scene': scene, **options})


def doorway(robot2, low=0.18, high=0.32):
    """Return a wall at x = 0.75..0.85 across the arm's reach, with a door at y = low..high."""
    return load_scene({'padding': 0.01, 'obstacles': [
        {'name': 'wall_low', 'type': 'box', 'size': [0.1, 1.2, 0.5],
         'position': [0.8, low - 0.6, 0]},
        {'name': 'wall_high', 'type': 'box', 'size': [0.1, 1.2, 0.5],
         'position': [0.8, high + 0.6, 0]}]}, robot2)


# -- around the block of the 2R example -------------------------------------------------------
@pytest.mark.parametrize('timing', ['ruckig', 'topp'])
def test_2r_goes_around_the_block_with_clearance_along_the_timed_trajectory(scene2, timing):
    straight = plan(PlanRequest.create('ruckig', JOINTS_2R, [{'positions': START_2R},
                                                             {'positions': GOAL_2R}],
                                       LIMITS_2R))
    with pytest.raises(CollisionError) as caught:
        check_collisions(straight, scene2)
    assert (caught.value.link, caught.value.obstacle) == ('link2', 'block')
    limits = LIMITS_2R if timing == 'ruckig' else {k: v for k, v in LIMITS_2R.items()
                                                   if k != 'max_jerk'}
    result = cf.plan_collision_free_detailed(request([START_2R, GOAL_2R], scene2, limits,
                                                     seed=1, timing=timing))
    trajectory = result.trajectory
    assert_allclose(trajectory(trajectory.start_time), START_2R, atol=1e-9)
    assert_allclose(trajectory(trajectory.end_time), GOAL_2R, atol=1e-9)
    clearance = min_clearance(trajectory, scene2)
    # beyond the padding by more than the check resolution: free between the checks too
    assert clearance.value > scene2.resolution, clearance.describe()
    check_limits(trajectory, PlanRequest.create('ruckig', JOINTS_2R, [{'positions': [0, 0]}],
                                                limits).limits)
    assert len(result.vertices) >= 3  # it went around (the straight line collides)
    # the planner's own entry point gives the same trajectory
    again = plan(request([START_2R, GOAL_2R], scene2, limits, seed=1, timing=timing))
    assert_allclose(again.coefficients, trajectory.coefficients, atol=0)
    assert_allclose(again.breaks, trajectory.breaks, atol=0)


def test_seeds_make_results_reproducible(scene2):
    one = cf.plan_collision_free_detailed(request([START_2R, GOAL_2R], scene2, seed=4))
    two = cf.plan_collision_free_detailed(request([START_2R, GOAL_2R], scene2, seed=4))
    assert_allclose(one.vertices, two.vertices, atol=0)
    assert_allclose(one.trajectory.coefficients, two.trajectory.coefficients, atol=0)
    other = cf.plan_collision_free_detailed(request([START_2R, GOAL_2R], scene2, seed=5))
    assert other.vertices.shape != one.vertices.shape or not np.allclose(other.vertices,
                                                                         one.vertices)


def test_shortcutting_shortens_the_raw_rrt_connect_path(scene2):
    shortened = cf.plan_collision_free_detailed(request([START_2R, GOAL_2R], scene2, seed=2))
    raw = cf.plan_collision_free_detailed(request([START_2R, GOAL_2R], scene2, seed=2,
                                                  simplify=False))
    path = shortened.paths[0]
    assert path_length(path.raw_vertices) == pytest.approx(raw.path_length)
    assert shortened.path_length < 0.9 * raw.path_length
    assert min_clearance(raw.trajectory, scene2).value > 0


def test_a_free_straight_segment_is_used_as_it_is(scene2):
    result = cf.plan_collision_free_detailed(request([[-1.2, 0.6], [-0.6, 0.9]], scene2))
    assert result.paths == [None] and len(result.vertices) == 2


def test_via_points_are_passed_at_their_waypoint_times(scene2):
    points = [START_2R, [-0.2, 2.0], GOAL_2R]
    trajectory = plan(request(points, scene2, seed=3))
    assert len(trajectory.waypoint_times) == 3
    assert_allclose(trajectory(trajectory.waypoint_times), points, atol=1e-9)
    assert find_collision(trajectory, scene2) is None


# -- narrow passage, blocked ends, no path -----------------------------------------------------
def test_a_narrow_doorway_is_found(robot2):
    """
    Check that a narrow doorway is found.

    The tip reaches beyond a wall through a door 0.14 m wide (link 0.06 m, padding 0.01
    m: 0.03 m to spare on each side); configurations through it are a sliver of C-space.
    """
    scene = doorway(robot2)
    start, goal = [-1.2, 1.5], [np.pi / 6, -np.pi / 6]
    grid = np.linspace(-np.pi, np.pi, 121)
    q = np.stack(np.meshgrid(grid, grid, indexing='ij'), axis=-1).reshape(-1, 2)
    tip_x = 0.5 * np.cos(q[:, 0]) + 0.5 * np.cos(q[:, 0] + q[:, 1])
    through = ~scene.in_collision(q) & (tip_x > 0.86)
    assert through.mean() < 0.005
    trajectory = plan(request([start, goal], scene, seed=3))
    clearance = min_clearance(trajectory, scene)
    assert clearance.value > 0, clearance.describe()
    assert_allclose(trajectory(trajectory.end_time), goal, atol=1e-9)


def test_a_start_or_goal_in_collision_is_rejected_at_once(scene2):
    began = time.perf_counter()
    with pytest.raises(CollisionError, match=r'waypoints\[1\] \(the goal\) is in collision: '
                                             r"link 'link2' collides with obstacle 'block'"):
        plan(request([START_2R, [0.0, 0.0]], scene2))
    with pytest.raises(CollisionError, match=r'waypoints\[0\] \(the start\) is in collision: '
                                             r"link '(link2|base_link)' collides with link"):
        plan(request([[0.0, 3.1], GOAL_2R], scene2))
    assert time.perf_counter() - began < 2.0  # no search was started


def test_an_enclosed_goal_is_rejected_within_the_budget(robot2):
    """Two posts either side of link1 at the goal leave it no way out: no path exists."""
    goal = [1.0, 0.3]
    posts = [{'name': f'post_{side}', 'type': 'sphere', 'radius': 0.08,
              'position': [0.3 * np.cos(1.0 + side * 0.5), 0.3 * np.sin(1.0 + side * 0.5), 0]}
             for side in (-1, 1)]
    scene = load_scene({'padding': 0.01, 'obstacles': posts}, robot2)
    assert scene.contact(goal) is None and scene.contact(START_2R) is None
    began = time.perf_counter()
    with pytest.raises(CollisionError, match=r'waypoints\[0\] -> waypoints\[1\]: no '
                                             r'collision-free path found within '
                                             r'options.time_budget = 0.5 s'):
        plan(request([START_2R, goal], scene, time_budget=0.5))
    elapsed = time.perf_counter() - began
    assert 0.5 <= elapsed < 5.0


# -- the densify and straight-line fallbacks ---------------------------------------------------
def test_densified_polylines_keep_their_vias():
    vertices = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0]])
    out, vias = cf._densified(vertices, np.array([0, 3]), 1)
    assert_allclose(out, [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1], [1.5, 1], [2, 1]])
    assert vias.tolist() == [0, 6]


def test_straight_line_timing_follows_the_polyline_within_the_limits():
    req = PlanRequest.create('collision_free', JOINTS_2R, [{'positions': [0, 0]}], LIMITS_2R)
    vertices = np.array([[0.0, 0.0], [1.0, 0.5], [1.0, 2.0], [-0.5, 2.0]])
    trajectory = cf.straight_line_trajectory(req, vertices)
    assert_allclose(trajectory(trajectory.waypoint_times), vertices, atol=1e-12)
    check_limits(trajectory, req.limits)
    for k in range(3):
        t = np.linspace(trajectory.waypoint_times[k], trajectory.waypoint_times[k + 1], 50)
        q = trajectory(t)
        direction = vertices[k + 1] - vertices[k]
        offsets = q - vertices[k]
        cross = offsets[:, 0] * direction[1] - offsets[:, 1] * direction[0]
        assert np.abs(cross).max() < 1e-12  # on the segment's line
        assert (trajectory.sample(trajectory.waypoint_times[k]).velocities == 0).all()


def test_a_timing_that_cuts_a_corner_is_densified_then_straightened(scene2, monkeypatch):
    """
    Check that a timing that cuts a corner is densified, then straightened.

    A timing whose curve leaves the checked polyline into the block: the method densifies
    and re-times, then falls back to the straight segments, which are free.
    """
    cutting = plan(PlanRequest.create('ruckig', JOINTS_2R, [{'positions': START_2R},
                                                            {'positions': GOAL_2R}],
                                      LIMITS_2R))
    calls = []

    def corner_cutting_timing(req, vertices, timing):
        calls.append(len(vertices))
        return cutting  # straight through the block, whatever the vertices

    monkeypatch.setattr(cf, '_timed', corner_cutting_timing)
    result = cf.plan_collision_free_detailed(request([START_2R, GOAL_2R], scene2, seed=1))
    assert len(calls) == cf.MAX_REFINEMENTS + 1
    assert calls == sorted(calls) and calls[-1] > calls[0]  # densified each round
    assert result.straight and find_collision(result.trajectory, scene2) is None


# -- the 6-DoF example --------------------------------------------------------------------------
def test_arm6_reaches_past_the_box_onto_the_table(scene6):
    straight = plan(PlanRequest.create('ruckig', ARM6_JOINTS, [{'positions': START_6},
                                                               {'positions': GOAL_6}],
                                       LIMITS_6))
    with pytest.raises(CollisionError) as caught:
        check_collisions(straight, scene6)
    assert caught.value.obstacle == 'box'
    trajectory = plan(request([START_6, GOAL_6], scene6, LIMITS_6, ARM6_JOINTS, seed=3))
    clearance = min_clearance(trajectory, scene6)
    assert clearance.value > 0, clearance.describe()
    check_limits(trajectory, PlanRequest.create('ruckig', ARM6_JOINTS,
                                                [{'positions': START_6}], LIMITS_6).limits)


# -- options ------------------------------------------------------------------------------------
@pytest.mark.parametrize('options, message', [
    ({'scene': None}, 'options.scene is missing'),
    ({'scene': {'obstacles': []}}, 'options.robot is missing'),
    ({'seed': -1}, 'options.seed is -1'),
    ({'seed': 1.5}, 'options.seed is 1.5'),
    ({'time_budget': 0}, 'options.time_budget is 0'),
    ({'time_budget': 1e10}, r'options.time_budget is 10000000000.0: must be in \(0, 3600\]'),
    ({'seed': 2 ** 31}, r'options.seed is 2147483648: must be an integer in \[0, 1073741824\]'),
    ({'planner_range': 1e-6}, 'options.planner_range is 1e-06: must be a finite number '
                              '.*>= 0.001'),
    ({'timing': 'cubic'}, "options.timing is 'cubic'"),
    ({'simplify': 'yes'}, "options.simplify is 'yes'"),
    ({'colour': 1}, "options.colour is not an option of method 'collision_free'"),
    ({'position_limits': [[0, 1]]}, r'options.position_limits gives 1 row\(s\): expected 2'),
])
def test_bad_options_are_rejected_naming_them(scene2, options, message):
    merged = {'scene': scene2, **options}
    with pytest.raises(InvalidInputError, match=message):
        plan(PlanRequest.create('collision_free', JOINTS_2R,
                                [{'positions': START_2R}, {'positions': GOAL_2R}], LIMITS_2R,
                                merged))


def test_a_request_without_a_joint_of_the_collision_model_is_refused(scene2):
    with pytest.raises(InvalidInputError, match=(
            r"joint 'beta' of the collision model is not a joint of the request "
            r'\(alpha, gamma\)')):
        plan(PlanRequest.create('collision_free', ['alpha', 'gamma'],
                                [{'positions': START_2R}, {'positions': GOAL_2R}], LIMITS_2R,
                                {'scene': scene2}))


def test_a_waypoint_beyond_the_position_limits_is_refused_naming_it(scene2):
    with pytest.raises(InvalidInputError, match=(
            r"waypoints\[1\] position of joint 'beta' is -0.6: beyond its position limits "
            r'\[-0.5, 3\]')):
        plan(PlanRequest.create('collision_free', JOINTS_2R,
                                [{'positions': START_2R}, {'positions': GOAL_2R}], LIMITS_2R,
                                {'scene': scene2, 'position_limits': [[-3, 3], [-0.5, 3]]}))


def test_times_and_velocities_are_refused(scene2):
    with pytest.raises(InvalidInputError, match=r'waypoints\[\*\]\.time is given'):
        plan(PlanRequest.create('collision_free', JOINTS_2R,
                                [{'positions': START_2R, 'time': 0},
                                 {'positions': GOAL_2R, 'time': 2}], LIMITS_2R,
                                {'scene': scene2}))
    with pytest.raises(InvalidInputError, match=r'waypoints\[0\]\.velocities is \[0.1, 0.0\]'):
        plan(PlanRequest.create('collision_free', JOINTS_2R,
                                [{'positions': START_2R, 'velocities': [0.1, 0]},
                                 {'positions': GOAL_2R}], LIMITS_2R, {'scene': scene2}))


def test_the_robot_option_builds_the_scene_from_the_urdf(scene2):
    trajectory = plan(PlanRequest.create(
        'collision_free', JOINTS_2R, [{'positions': START_2R}, {'positions': GOAL_2R}],
        LIMITS_2R, {'robot': {'urdf': URDF_2R, 'base_link': 'base_link'},
                    'scene': SCENE_2R, 'seed': 1, 'time_budget': BUDGET}))
    assert min_clearance(trajectory, scene2).value > 0
    assert isinstance(scene2, Scene)


def test_segment_checks_agree_with_a_dense_scan(scene2):
    """
    Check that segment checks agree with a dense scan.

    A segment passes only if every state on it keeps a clearance above the margin less
    the resolution (1 mm scan), and fails whenever a state is below it by more: the coarse
    bounds skip checks only where no pair can come that close.
    """
    from traj_node.collision.cspace import SegmentChecker

    checker = SegmentChecker(scene2, margin=0.01)
    rng = np.random.default_rng(7)
    verdicts = []
    for _ in range(40):
        a = rng.uniform(-3, 3, 2)
        b = a + rng.normal(scale=1.0, size=2)
        if not (checker.valid(a) and checker.valid(b)):
            continue
        sweep = np.abs(b - a) @ checker.arms
        s = np.linspace(0, 1, max(2, int(sweep / 0.001)))[:, None]
        states = a + s * (b - a)
        lowest = scene2.engine.clearances(states, scaled=True)[0].min()
        passed = checker.segment_valid(a, b)
        verdicts.append(passed)
        if passed:
            assert lowest > checker.margin - scene2.resolution
        if lowest < checker.margin - scene2.resolution:
            assert not passed
    assert 3 < sum(verdicts) < len(verdicts)  # both kinds of segment were tried


# -- prismatic joints beyond the URDF's travel, and scenes with nothing to check -------------
@pytest.mark.parametrize('angle', [0.21, 0.27, 0.33, 0.39])
def test_wider_position_limits_than_the_urdf_travel_still_keep_clear(angle):
    from test_collision import slider_scene

    scene = slider_scene(0.01, angle)  # the URDF slides 0 .. 0.01 m; the plan holds it at 2 m
    trajectory = plan(PlanRequest.create(
        'collision_free', ['yaw', 'ext'], [{'positions': [0.0, 2.0]}, {'positions': [0.5, 2.0]}],
        {'max_velocity': 1.0, 'max_acceleration': 2.0},
        {'scene': scene, 'position_limits': [[-3, 3], [0, 2.5]], 'seed': 1,
         'time_budget': BUDGET}))
    samples = trajectory(np.linspace(trajectory.start_time, trajectory.end_time, 20001))
    assert not scene.in_collision(samples).any()


def test_a_scene_with_no_pair_to_check_takes_the_straight_segment(robot2):
    empty = load_scene({'disable_collisions': [['base_link', 'link2']]}, robot2)
    assert empty.engine.n_pairs == 0
    result = cf.plan_collision_free_detailed(request([START_2R, GOAL_2R], empty))
    assert result.paths == [None]  # nothing can collide: the straight segment
    assert_allclose(result.vertices, [START_2R, GOAL_2R])


@pytest.mark.parametrize('limits, message', [
    ([['a', 'b'], [0, 1]], r'options.position_limits\[0\]\[0\] \(the lower bound of joint '
                           r"'alpha'\) is 'a': must be a number"),
    ([[-3, 3], [0]], r"options.position_limits\[1\] \(joint 'beta'\) is \[0\]: must be a pair"),
    ([[None, 1], [-3, 3]], r'options.position_limits\[0\]\[0\] .* is None: must be a number'),
    ([[-3, float('nan')], [-3, 3]], r'options.position_limits\[0\]\[1\] \(the upper bound .* '
                                    'is nan: must be a number'),
    ([[-3, 3], [True, 3]], r'options.position_limits\[1\]\[0\] .* is True: must be a number'),
    ([[-3, 3], [2, 1]], r"options.position_limits\[1\] \(joint 'beta'\) is \[2, 1\]: lower "
                        'must be <= upper'),
    (3, r'options.position_limits is 3: must be a list of 2 rows'),
])
def test_bad_position_limits_are_refused_naming_the_entry_and_the_rule(scene2, limits, message):
    with pytest.raises(InvalidInputError, match=message):
        plan(request([START_2R, GOAL_2R], scene2, position_limits=limits))
