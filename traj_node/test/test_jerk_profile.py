"""The ``jerk_limited_profile`` time law: jerk-limited, its speed varying from zone to zone."""

import os
from types import SimpleNamespace

import numpy as np
from numpy.testing import assert_allclose
import pytest
from test_cartesian_limits import corner, motion_rates, piece_jerks, Q_START, turning_blend
from traj_node.cartesian.chain import KinematicChain
from traj_node.cartesian.goal import build_paths, plan_cartesian_goal, plan_cartesian_path
from traj_node.cartesian.ik_loop import MIN_KNOT_GAP_S, Timing
from traj_node.cartesian.jerk_profile import (
    change_distance,
    DISTANCE_MARGIN,
    jerk_limited_profile,
    junction_speeds,
    MARGIN_FLOOR,
    merged_zones,
    reachable_speed,
    zone_edges,
    zone_limits,
    zone_rate_bounds,
)
from traj_node.cartesian.poses import pose
from traj_node.core import extrema, InvalidInputError, Trajectory

FIXTURES = os.path.join(os.path.dirname(__file__), os.pardir, 'urdf')
LIMITS = {'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
          'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0,
          'max_linear_jerk': 10.0, 'max_angular_jerk': 40.0}


@pytest.fixture(scope='module')
def arm6():
    return KinematicChain.from_urdf(os.path.join(FIXTURES, 'arm6.urdf'), 'base_link', 'tool0')


def line_arc_line(arm6):
    """Return a line, a half circle of radius 0.05 and a line, both corners blended."""
    p0 = arm6.forward(Q_START)[:3, 3]
    return [{'position': (p0 + [0, 0.1, 0]).tolist(), 'blend_radius': 0.01},
            {'type': 'circle', 'centre': (p0 + [0.05, 0.1, 0]).tolist(), 'axis': [0, 0, -1],
             'position': (p0 + [0.1, 0.1, 0]).tolist(), 'blend_radius': 0.002},
            {'position': (p0 + [0.1, 0.0, 0]).tolist()}]


def test_the_least_distance_of_a_speed_change():
    # 0 -> 1 m/s under a 1 m/s^2, j 10 m/s^3: the acceleration limit is reached (1 > a^2/j),
    # T = 1/1 + 1/10 = 1.1 s at a mean speed of 0.5 m/s.
    assert change_distance(0.0, 1.0, 1.0, 10.0) == pytest.approx(0.55, rel=1e-15)
    # 0.2 -> 0.25 m/s: 0.05 <= 0.1, T = 2 sqrt(0.05 / 10); symmetric in the two speeds.
    expected = 0.225 * 2 * np.sqrt(0.005)
    assert change_distance(0.2, 0.25, 1.0, 10.0) == pytest.approx(expected, rel=1e-15)
    assert change_distance(0.25, 0.2, 1.0, 10.0) == pytest.approx(expected, rel=1e-15)
    # From rest over 0.01 m: u sqrt(u / 10) = 0.01 at u = 0.1 (within the bisection).
    assert reachable_speed(0.0, 1.0, 0.01, 1.0, 10.0) == pytest.approx(0.1, rel=1e-12)
    assert change_distance(0.0, reachable_speed(0.0, 1.0, 0.01, 1.0, 10.0), 1.0, 10.0) <= 0.01
    # A cap within reach is the speed; a cap below the start speed too.
    assert reachable_speed(0.0, 0.05, 0.01, 1.0, 10.0) == 0.05
    assert reachable_speed(0.3, 0.2, 1e-9, 1.0, 10.0) == 0.2


def test_junction_speeds_are_the_fastest_every_zone_can_reach_and_leave():
    ones = np.ones(3)
    # A slow short zone between long ones: both its junctions at its own limit.
    speeds = junction_speeds(np.array([1.0, 0.001, 1.0]), np.array([1.0, 0.1, 1.0]), ones,
                             10 * ones)
    assert_allclose(speeds, [0.0, 0.1, 0.1, 0.0], rtol=0, atol=0)
    # A first zone of 0.01 m reaches 0.1 m/s at most, less its margin: 1e-8 m of 0.01 m.
    speeds = junction_speeds(np.array([0.01, 1.0]), np.ones(2), np.ones(2), 10 * np.ones(2))
    assert speeds[1] == pytest.approx(0.1 * (1 - MARGIN_FLOOR / 0.01) ** (2 / 3), rel=1e-9)
    assert change_distance(0.0, speeds[1], 1.0, 10.0) <= 0.01 - MARGIN_FLOOR
    # The backward pass: the last zone of 0.01 m must brake to rest from its start.
    speeds = junction_speeds(np.array([1.0, 0.01]), np.ones(2), np.ones(2), 10 * np.ones(2))
    assert speeds[1] == pytest.approx(0.1, rel=1e-5) and speeds[2] == 0.0
    # A long zone keeps its relative margin.
    speeds = junction_speeds(np.array([100.0, 100.0]), 100 * np.ones(2), np.ones(2),
                             10 * np.ones(2))
    assert change_distance(0.0, speeds[1], 1.0, 10.0) == pytest.approx(
        100.0 * (1 - DISTANCE_MARGIN), rel=1e-12)


def test_a_zone_shorter_than_a_micrometre_joins_its_neighbour():
    edges = np.array([0.0, 0.5e-6, 0.1, 0.1 + 0.3e-6, 0.2, 0.2 + 1e-7])
    bounds = [np.array([1.0, 5.0, 2.0, 7.0, 3.0]), np.array([0.0, 1.0, 0.0, 4.0, 0.5])]
    merged, (first, second) = merged_zones(edges, bounds)
    # The first joins the one after it, the others the one before (which then ends where
    # they ended), with the larger bounds.
    assert_allclose(merged, [0.0, 0.1 + 0.3e-6, 0.2 + 1e-7], rtol=0, atol=0)
    assert first.tolist() == [5.0, 7.0] and second.tolist() == [1.0, 4.0]


def test_a_narrow_blend_is_crossed_at_its_own_speed_and_the_lines_at_full_speed(arm6):
    start, segments = corner(arm6, 0.2, 1e-4)
    path = build_paths(start, segments, 0.25)[0]
    edges, windows = zone_edges(path)
    assert_allclose(edges, [0.0, 0.2 - 1e-4, 0.2 + 1e-4, 0.4], rtol=0, atol=1e-15)
    assert windows.tolist() == [False, True, False]
    speed, acceleration, jerk = zone_limits(zone_rate_bounds(path, edges, windows), LIMITS)
    # In the window: |p''| peaks at sqrt(2) 3 / (4 w), |p'''| at sqrt(2) 3 / (2 w^2); the
    # speed keeps v^2 |p''| within half of a and v^3 |p'''| within a third of the jerk.
    k1, k3 = np.sqrt(2) * 0.75 / 1e-4, np.sqrt(2) * 1.5 / 1e-8
    cap = min(np.sqrt(1.0 / (2 * k1)), np.cbrt(10.0 / (3 * k3)))
    assert speed[1] == pytest.approx(cap, rel=1e-6)
    assert_allclose([speed[0], speed[2], acceleration[0], jerk[0]], [0.25, 0.25, 1.0, 10.0],
                    rtol=1e-12)
    law = jerk_limited_profile(path, LIMITS)
    t = np.linspace(0.0, law.duration, 200001)
    sample = law.sample(t)
    s, v = sample.positions[:, 0], sample.velocities[:, 0]
    inside = np.abs(s - 0.2) < 1e-4
    # Through the window at its speed, at zero path acceleration; the lines at 0.25 m/s.
    assert_allclose(v[inside], speed[1], rtol=1e-9)
    assert np.abs(sample.accelerations[inside, 0]).max() < 1e-9
    assert v.max() == pytest.approx(0.25, rel=1e-9)
    result = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=LIMITS,
                                 time_law='jerk_limited_profile')
    one_speed = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=LIMITS,
                                    time_law='ruckig')
    # 2.37 s, against 110.9 s at the window's speed all the way.
    assert result.trajectory.duration < 2.5 < 100.0 < one_speed.trajectory.duration
    assert result.trajectory.method == 'cartesian/jerk_limited_profile'
    assert result.max_position_deviation < 1e-9
    # The tool by FK (finite differences of 2e-4 s read up to 1e-4 high).
    tool_speed, tool_acceleration, tool_jerk = motion_rates(arm6, result.trajectory, 2e-4)
    assert tool_speed.max() <= 0.25 * (1 + 1e-3)
    assert tool_acceleration.max() <= 1.0 * (1 + 1e-3)
    assert tool_jerk.max() <= 10.0 * (1 + 2e-3)
    assert tool_jerk.max() > 0.99 * 10.0   # and it is used


def test_the_law_is_c2_within_its_zone_limits_and_never_goes_back(arm6):
    path = build_paths(arm6.forward(Q_START), line_arc_line(arm6), 0.25)[0]
    law = jerk_limited_profile(path, LIMITS)
    assert law.method == 'jerk_limited_profile'
    # From rest at 0 to rest at the length (ruckig's precision).
    assert_allclose([x[0] for x in law.at_time(law.start_time)[:3]], 0.0, atol=0)
    end = law.at_time(law.end_time)
    assert end[0][0] == pytest.approx(path.length, abs=1e-8)
    assert_allclose([end[1][0], end[2][0]], 0.0, atol=1e-12)
    # Position, velocity and acceleration continuous at every break.
    inner = law.breaks[1:-1]
    before, after = law.sample(inner - 1e-12), law.sample(inner + 1e-12)
    for name in ('positions', 'velocities', 'accelerations'):
        assert np.abs(getattr(before, name) - getattr(after, name)).max() < 1e-9, name
    assert extrema(law, 'velocity')[0][0] >= 0.0
    # Every zone's own limits, where the law is in it (away from the zone edges, which a
    # zone's motion may pass by ruckig's 1e-8 m).
    edges, windows = zone_edges(path)
    speed, acceleration, jerk = zone_limits(zone_rate_bounds(path, edges, windows), LIMITS)
    sample = law.sample(np.linspace(0.0, law.duration, 100001))
    s = sample.positions[:, 0]
    away = np.abs(s[:, None] - edges[None, :]).min(axis=1) > 1e-7
    zone = np.searchsorted(edges, s[away], 'right') - 1
    assert (sample.velocities[away, 0] <= speed[zone] * (1 + 1e-9)).all()
    assert (np.abs(sample.accelerations[away, 0]) <= acceleration[zone] * (1 + 1e-9)).all()
    assert (np.abs(sample.jerks[away, 0]) <= jerk[zone] * (1 + 1e-9)).all()
    # The arc (zone 2, radius 0.05 m): v^2 / rho within half the acceleration limit, and
    # the tangential acceleration within J / (9 v / rho).
    assert windows.tolist() == [False, True, False, True, False]
    assert speed[2] == pytest.approx(np.sqrt(1.0 / (2 * 20.0)), rel=1e-9)
    assert acceleration[2] == pytest.approx(10.0 / (9 * 20.0 * speed[2]), rel=1e-9)
    assert jerk[2] == pytest.approx(10.0 / 3, rel=1e-9)
    # It runs at that speed on the arc, and at 0.25 m/s on the first line.
    on_arc = (s > edges[2] + 1e-3) & (s < edges[3] - 1e-3)
    assert sample.velocities[on_arc, 0].max() == pytest.approx(speed[2], rel=1e-9)
    assert sample.velocities[:, 0].max() == pytest.approx(0.25, rel=1e-9)


def test_the_tool_keeps_every_limit_on_a_line_an_arc_and_two_blends(arm6):
    result = plan_cartesian_path(arm6, Q_START, line_arc_line(arm6), cartesian_limits=LIMITS,
                                 time_law='jerk_limited_profile')
    one_speed = plan_cartesian_path(arm6, Q_START, line_arc_line(arm6),
                                    cartesian_limits=LIMITS, time_law='ruckig')
    # 2.63 s against 4.83 s with one speed.
    assert result.trajectory.duration < 0.6 * one_speed.trajectory.duration
    tool_speed, tool_acceleration, tool_jerk = motion_rates(arm6, result.trajectory, 5e-4)
    assert tool_speed.max() == pytest.approx(0.25, rel=1e-3)
    assert tool_acceleration.max() <= 1.0 * (1 + 1e-3)
    assert tool_jerk.max() <= 10.0 * (1 + 2e-3)


def test_the_law_is_never_slower_than_one_speed_and_keeps_it_where_every_zone_is_short(arm6):
    # Poses 1.6 mm apart on a circle, corners blended with 0.5 mm. Over 40 poses the zones
    # gain (2.53 s against 2.67 s); over 200 crossing each junction without acceleration
    # costs more than the speed between the corners gains (12.2 s against 9.3 s), and the
    # one-speed ruckig law is the plan.
    q0 = np.array(Q_START)
    centre, quaternion = pose(arm6.forward(q0))
    for count in (40, 200):
        angles = np.arange(1, count + 1) * 2 * np.pi / 200
        circle = np.asarray(centre) + 0.05 * np.stack(
            [np.cos(angles) - 1, np.sin(angles), np.zeros(len(angles))], axis=1)
        one_speed, profile = [
            plan_cartesian_goal(arm6, q0, [(p, quaternion) for p in circle],
                                cartesian_limits=LIMITS, blend_radius=5e-4,
                                time_law=law).trajectory.duration
            for law in ('ruckig', 'jerk_limited_profile')]
        if count == 40:
            assert profile < 0.96 * one_speed
        else:
            assert profile == one_speed


def zigzag(arm6, blend, tail=0.01):
    """Return lines of 10 mm turning 90 and then 45 degrees, both corners blended by blend."""
    p0 = arm6.forward(Q_START)[:3, 3]
    second = p0 + [0.01, 0.01, 0]
    return [{'position': (p0 + [0, 0.01, 0]).tolist(), 'blend_radius': blend},
            {'position': second.tolist(), 'blend_radius': blend},
            {'position': (second + tail * np.array([np.sqrt(0.5), np.sqrt(0.5), 0])).tolist()}]


# Five lines in space from the arm's start tip, blended from 0.5 um to 10 mm: the straight
# part between the 4th and 5th blends is 10 um long.
SHORT_STRAIGHT = [
    ([-0.6350204360548839, -0.11494567731151764, 0.33878637803580475], 5.000000000000111e-07),
    ([-0.635963991443312, -0.11512975434841202, 0.33906173030737086], 5.000000000000111e-05),
    ([-0.624809155045867, -0.13117393771351635, 0.3433224585424437], 0.009999999999999997),
    ([-0.6183243126621917, -0.14934612778420978, 0.3485872783203164], 0.009989999999999997),
    ([-0.635846829478601, -0.1480773193734767, 0.35814507773417226], 0.009999999999999998),
    ([-0.6948374368995961, -0.22732379578753675, 0.342649781284673], 0.0)]


def test_a_short_straight_part_between_two_blends_is_planned_forward(arm6):
    # 10 um between two blends of different speeds: with only a relative margin the passes
    # left the zone 1e-14 m to spare, and ruckig overshot it by 3.5 mm and came back.
    segments = [{'position': p, 'blend_radius': r} if r else {'position': p}
                for p, r in SHORT_STRAIGHT]
    path = build_paths(arm6.forward(Q_START), segments, 0.25)[0]
    law = jerk_limited_profile(path, LIMITS)
    assert extrema(law, 'velocity')[0][0] >= 0.0
    assert law.at_time(law.end_time)[0][0] == pytest.approx(path.length, abs=1e-8)
    assert law.duration < 3.0   # (2.49 s; the one-speed law takes 1688 s)


def test_a_short_straight_part_between_two_corners_keeps_the_limits(arm6):
    # 5 um between a 90 and a 45 degree blend.
    segments = zigzag(arm6, 0.005 - 2.5e-6)
    law = jerk_limited_profile(build_paths(arm6.forward(Q_START), segments, 0.25)[0], LIMITS)
    result = plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=LIMITS,
                                 time_law='jerk_limited_profile')
    # The zones' law, slowed by 0.03 % for the interpolation between the IK samples.
    assert law.duration <= result.trajectory.duration < 1.001 * law.duration
    _, tool_acceleration, tool_jerk = motion_rates(arm6, result.trajectory, 2e-4)
    assert tool_acceleration.max() <= 1.0 * (1 + 1e-3)
    assert tool_jerk.max() <= 10.0 * (1 + 2e-3)


def test_a_tail_shorter_than_a_micrometre_joins_the_blend_before_it(arm6):
    # The last line leaves 0.5 um after the blend: a zone of its own, it forced a stop
    # before it and was then crossed at the 1e-17 m/s left of the stop (a law of 5e9 s).
    segments = zigzag(arm6, 0.005 - 2.5e-7, tail=0.005)
    path = build_paths(arm6.forward(Q_START), segments, 0.25)[0]
    law = jerk_limited_profile(path, LIMITS)
    longer = jerk_limited_profile(build_paths(arm6.forward(Q_START), zigzag(
        arm6, 0.005 - 2.5e-7, tail=0.005 + 5e-6), 0.25)[0], LIMITS)
    # Braking in the blend instead of within 5 um after it: 0.856 s against 0.869 s.
    assert law.duration < longer.duration < 1.0


def test_the_angular_jerk_limit_holds_through_a_blend_that_turns_the_tool(arm6):
    limits = dict(LIMITS, max_linear_jerk=1000.0, max_angular_jerk=20.0)
    result = plan_cartesian_path(arm6, Q_START, turning_blend(arm6, 0.002),
                                 cartesian_limits=limits, time_law='jerk_limited_profile')
    one_speed = plan_cartesian_path(arm6, Q_START, turning_blend(arm6, 0.002),
                                    cartesian_limits=limits, time_law='ruckig')
    # 2.09 s against 12.90 s with one speed.
    assert result.trajectory.duration < 0.2 * one_speed.trajectory.duration
    _, angular = piece_jerks(arm6, result.trajectory)
    assert 0.95 * 20.0 < angular <= 20.0 * (1 + 2e-3)


def test_the_law_needs_the_jerk_limits_of_the_motion(arm6):
    start, segments = corner(arm6, 0.2, 1e-3)
    limits = dict(LIMITS, max_linear_jerk=None)
    message = (r'^limits\.max_linear_jerk is missing: '
               r"time_law 'jerk_limited_profile' needs it \(the tip moves on this path\)$")
    with pytest.raises(InvalidInputError, match=message):
        plan_cartesian_path(arm6, Q_START, segments, cartesian_limits=limits,
                            time_law='jerk_limited_profile')


def test_law_breaks_nanoseconds_apart_are_one_sample():
    # A law with a phase of 1e-8 s (as ruckig gives to meet a speed to the last digit): a
    # Hermite piece that short would amplify the IK residual into its jerk.
    breaks = [0.0, 0.5, 0.5 + 1e-8, 1.0]
    law = Trajectory(breaks, np.zeros((3, 1, 4)), ['s'])
    no_windows = SimpleNamespace(window_edges=lambda: np.zeros(0))
    times = Timing([no_windows], [law], np.array([0.0, 1.0])).sample_times(0.1)
    assert np.diff(times).min() > MIN_KNOT_GAP_S
    assert 0.5 in times and 0.5 + 1e-8 not in times
    assert times[0] == 0.0 and times[-1] == 1.0


def test_stops_and_the_start_stay_samples_beside_a_break_within_a_microsecond():
    # Breaks 0.5 us after the start and after the stop between two motions: the start and
    # the stop stay, the breaks go.
    law = Trajectory([0.0, 5e-7, 0.5, 1.0], np.zeros((3, 1, 4)), ['s'])
    no_windows = SimpleNamespace(window_edges=lambda: np.zeros(0))
    times = Timing([no_windows] * 2, [law, law], np.array([0.0, 1.0, 2.0])).sample_times(0.1)
    assert times[0] == 0.0 and 1.0 in times and times[-1] == 2.0
    assert 5e-7 not in times and 1.0 + 5e-7 not in times
    assert np.diff(times).min() > MIN_KNOT_GAP_S
