"""
Cartesian planning speed and fidelity on examples/cartesian_*.yaml.

Per example: planning time (best of R), IK samples, time per sample, peak tip speed by FK
(m/s, against the linear speed limit), the path deviation. Then the raw per-sample cost of
FK + Jacobian and of a warm-started DLS solve on the 6-DoF arm. Prints a markdown table.
"""

import argparse
import glob
import os
import time

import numpy as np
from traj_node.cartesian.ik import solve_dls
from traj_node.core.errors import InvalidInputError
from traj_node.tools.cartesian_cli import plan_request
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def best_of(function, repeats):
    best, value = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        value = function()
        best = min(best, time.perf_counter() - start)
    return best, value


def peak_tip_speed(chain, result, dt=1e-3):
    t = np.arange(result.trajectory.start_time, result.trajectory.end_time, dt)
    tips = chain.forward(result.trajectory(t))[:, :3, 3]
    return float(np.max(np.linalg.norm(np.diff(tips, axis=0), axis=1)) / dt)


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--quick', action='store_true')
    args = parser.parse_args()
    repeats = 1 if args.quick else 3
    print('| example | plan time (s) | samples | ms/sample | duration (s) | peak tip speed '
          '(m/s) / limit | max deviation (m) |')
    print('|---|---|---|---|---|---|---|')
    chain = None
    for path in sorted(glob.glob(os.path.join(ROOT, 'examples', 'cartesian_*.yaml'))):
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
        directory = os.path.dirname(path)
        try:
            seconds, (chain, result) = best_of(lambda: plan_request(data, directory), repeats)
        except InvalidInputError as error:   # e.g. a time law this version does not know
            print(f'| {os.path.basename(path)} | n/a: {error} | | | | | |')
            continue
        samples = len(result.t)
        print(f'| {os.path.basename(path)} | {seconds:.3f} | {samples} | '
              f'{1e3 * seconds / samples:.3f} | {result.trajectory.duration:.3f} | '
              f'{peak_tip_speed(chain, result):.4f} / '
              f"{data['limits']['max_linear_velocity']} | "
              f'{result.max_position_deviation:.2e} |')
    # Raw kernels on the 6-DoF arm along a seeded random walk in joint space.
    rng = np.random.default_rng(0)
    q0 = np.array([0.0, -1.2, 1.5, -1.87, -1.5708, 0.0])
    walk = q0 + np.cumsum(rng.normal(scale=2e-3, size=(500, 6)), axis=0)
    fk = best_of(lambda: [chain.forward(q) for q in walk], repeats)[0] / len(walk)
    jac = best_of(lambda: [chain.jacobian(q) for q in walk], repeats)[0] / len(walk)
    kernel = getattr(chain, 'kernel', None)   # the scalar kernel (absent before it existed)
    scalar = (best_of(lambda: [kernel.forward_jacobian(q.tolist()) for q in walk],
                      repeats)[0] / len(walk)) if kernel is not None else np.nan
    targets = [chain.forward(q) for q in walk]

    def track():
        q, iterations = walk[0], 0
        for target in targets:
            solution = solve_dls(chain, target, q)
            q, iterations = solution.positions, iterations + solution.iterations
        return iterations

    ik, iterations = best_of(track, repeats)
    print()
    print(f'batched-path FK {1e6 * fk:.1f} us, Jacobian {1e6 * jac:.1f} us, scalar kernel '
          f'FK + Jacobian {1e6 * scalar:.1f} us, warm-started DLS '
          f'{1e6 * ik / len(walk):.1f} us/sample ({iterations / len(walk):.2f} iterations)')
    blended_poses(chain, q0, [25, 100] if args.quick else [50, 200, 800])
    poses_with_stops(chain, q0, [50] if args.quick else [200, 1000])
    narrow_blends(chain, q0, [1e-3, 5e-2] if args.quick else [1e-4, 1e-3, 5e-3, 5e-2])


def blended_poses(chain, q0, counts):
    """
    Print the plan time of many blended poses: it should grow with their number, not faster.

    Poses 1.6 mm apart on a 5 cm circle through the tool's start position, every corner
    blended with 0.5 mm (one Path of that many segments), the quintic law, the Cartesian
    limits alone; milliseconds per pose alongside.
    """
    from traj_node.cartesian.goal import plan_cartesian_goal

    limits = {'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
              'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0}
    print()
    print('| blended poses | plan time (s) | ms per pose | duration (s) |')
    print('|---:|---:|---:|---:|')
    for count in counts:
        start = time.perf_counter()
        result = plan_cartesian_goal(chain, q0, circle_poses(chain, q0, count),
                                     cartesian_limits=limits, blend_radius=5e-4,
                                     scale_infeasible_timing=True)
        seconds = time.perf_counter() - start
        print(f'| {count} | {seconds:.2f} | {1e3 * seconds / count:.1f} | '
              f'{result.trajectory.duration:.2f} |')


def circle_poses(chain, q0, count):
    """Return ``count`` poses 1.6 mm apart on a 5 cm circle through the tool's start position."""
    from traj_node.cartesian.poses import pose

    centre, quaternion = pose(chain.forward(q0))
    angles = np.arange(1, count + 1) * 2 * np.pi / 200
    circle = np.asarray(centre) + 0.05 * np.stack(
        [np.cos(angles) - 1, np.sin(angles), np.zeros(count)], axis=1)
    return [(p, quaternion) for p in circle]


def poses_with_stops(chain, q0, counts):
    """
    Print the plan time of many poses the tool stops at: it should grow with their number.

    The circle's poses without blends (a motion of its own to each, from rest to rest), the
    quintic law, 2 ms knots, the Cartesian limits and the arm's joint velocity limits; every
    motion's samples are IK-solved and checked, so the time per sample is the figure.
    """
    from traj_node.cartesian.goal import plan_cartesian_goal

    limits = {'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
              'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0}
    print()
    print('| poses with stops | plan time (s) | ms per pose | samples | us per sample | '
          'duration (s) |')
    print('|---:|---:|---:|---:|---:|---:|')
    for count in counts:
        start = time.perf_counter()
        result = plan_cartesian_goal(chain, q0, circle_poses(chain, q0, count),
                                     cartesian_limits=limits, period_s=0.002,
                                     scale_infeasible_timing=True)
        seconds = time.perf_counter() - start
        print(f'| {count} | {seconds:.2f} | {1e3 * seconds / count:.1f} | {len(result.t)} | '
              f'{1e6 * seconds / len(result.t):.0f} | {result.trajectory.duration:.2f} |')


def narrow_blends(chain, q0, radii):
    """
    Print the durations of a blended right-angle corner with one speed and with zones.

    Two 0.2 m lines, the corner blended with each radius, ``ruckig`` (one speed, the blend's)
    against ``jerk_limited_profile`` (full speed on the lines), jerk limits 10 m/s^3 and
    40 rad/s^3; the peak tool jerk by FK differences (2e-4 s) over its limit.
    """
    from traj_node.cartesian.goal import plan_cartesian_path
    from traj_node.cartesian.timelaw import CARTESIAN_TIME_LAWS

    if 'jerk_limited_profile' not in CARTESIAN_TIME_LAWS:
        print('\njerk_limited_profile: n/a (this version has no such time law)')
        return
    limits = {'max_linear_velocity': 0.25, 'max_linear_acceleration': 1.0,
              'max_angular_velocity': 1.0, 'max_angular_acceleration': 4.0,
              'max_linear_jerk': 10.0, 'max_angular_jerk': 40.0}
    start = chain.forward(q0)[:3, 3]
    print()
    print('| blend radius (m) | ruckig duration (s) | jerk_limited_profile duration (s) | '
          'ratio | its plan time (s) | its peak tool jerk / limit |')
    print('|---:|---:|---:|---:|---:|---:|')
    for radius in radii:
        segments = [{'position': (start + [0, 0.2, 0]).tolist(), 'blend_radius': radius},
                    {'position': (start + [0.2, 0.2, 0]).tolist()}]
        one_speed = plan_cartesian_path(chain, q0, segments, cartesian_limits=limits,
                                        time_law='ruckig')
        began = time.perf_counter()
        zones = plan_cartesian_path(chain, q0, segments, cartesian_limits=limits,
                                    time_law='jerk_limited_profile')
        seconds = time.perf_counter() - began
        dt = 2e-4
        tips = chain.forward(zones.trajectory(np.arange(0.0, zones.trajectory.duration,
                                                        dt)))[:, :3, 3]
        jerk = np.linalg.norm(np.diff(tips, 3, axis=0), axis=1).max() / dt ** 3
        print(f'| {radius:g} | {one_speed.trajectory.duration:.2f} | '
              f'{zones.trajectory.duration:.2f} | '
              f'{zones.trajectory.duration / one_speed.trajectory.duration:.3f} | '
              f'{seconds:.3f} | {jerk / limits["max_linear_jerk"]:.4f} |')


if __name__ == '__main__':
    main()
