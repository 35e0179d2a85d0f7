"""
Benchmark: method ``collision_free`` against plain RRT-Connect and the straight line.

Method ``collision_free`` on the two examples, over seeds, against OMPL's plain
RRT-Connect (no shortcutting) and against the straight joint-space line.

Problems:

- ``2r``: examples/collision_free_2r.yaml (planar 2R arm around a block);
- ``arm6``: examples/collision_free_arm6.yaml (6-DoF arm reaching past a box on a table);
- ``2r-free``: the 2R arm between two configurations the straight line joins without
  touching the block (the method must return that line, at once).

Per problem and variant, over the seeds: successes, planning time (wall clock of the whole
method: search, shortcutting, timing, verification; mean / max), C-space path length (rad,
mean / max) and the timed trajectory's duration (s, mean), and the smallest clearance
along the timed trajectories (m). ``ours`` is the method as shipped; ``plain`` is the same
RRT-Connect query with ``simplify: false`` (its raw path, timed the same way). The straight
line's length is the lower bound of any path; it is reported with whether it collides.

Run: python bench/bench_collision.py [--seeds N] [--quick] [--budget S]
"""

import argparse
import os
import sys
import time

import numpy as np
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from traj_node.collision import find_collision, min_clearance  # noqa: E402, I100
from traj_node.collision.method import plan_collision_free_detailed  # noqa: E402
from traj_node.core import plan, PlanRequest  # noqa: E402
from traj_node.tools.collision_cli import prepare  # noqa: E402


def problem(name):
    """``(request mapping with the Scene in options, scene)`` of a benchmark problem."""
    file = {'2r': 'collision_free_2r.yaml', '2r-free': 'collision_free_2r.yaml',
            'arm6': 'collision_free_arm6.yaml'}[name]
    path = os.path.join(ROOT, 'examples', file)
    with open(path, encoding='utf-8') as stream:
        data = yaml.safe_load(stream)
    if name == '2r-free':
        data['waypoints'] = [{'positions': [-1.2, 0.6]}, {'positions': [-1.2, 2.0]}]
    setup = prepare(data, path)
    return data, setup.scene


def straight_line(data, scene):
    """``(length, collides)`` of the straight joint-space line, timed by ruckig."""
    points = np.array([w['positions'] for w in data['waypoints']], dtype=float)
    trajectory = plan(PlanRequest.create('ruckig', data['joint_names'],
                                         data['waypoints'], data['limits']))
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()), (
        find_collision(trajectory, scene) is not None)


def run(data, scene, seeds, budget, simplify):
    rows = []
    for seed in seeds:
        options = dict(data.get('options') or {}, seed=seed, time_budget=budget,
                       simplify=simplify)
        request = PlanRequest.create('collision_free', data['joint_names'], data['waypoints'],
                                     data['limits'], options)
        began = time.perf_counter()
        try:
            result = plan_collision_free_detailed(request)
        except Exception as error:  # a failed search counts as a failure, with its reason
            rows.append({'ok': False, 'time': time.perf_counter() - began,
                         'error': str(error)})
            continue
        elapsed = time.perf_counter() - began
        rows.append({'ok': True, 'time': elapsed, 'length': result.path_length,
                     'duration': result.trajectory.duration,
                     'clearance': min_clearance(result.trajectory, scene).value,
                     'refinements': result.refinements, 'straight': result.straight})
    return rows


def summary(rows):
    done = [r for r in rows if r['ok']]
    times = np.array([r['time'] for r in rows])
    if not done:
        return f'0/{len(rows)} | {times.mean():.2f} / {times.max():.2f} s | - | - | -'
    lengths = np.array([r['length'] for r in done])
    return (f'{len(done)}/{len(rows)} | {times.mean():.2f} / {times.max():.2f} s | '
            f'{lengths.mean():.2f} / {lengths.max():.2f} | '
            f"{np.mean([r['duration'] for r in done]):.2f} s | "
            f"{min(r['clearance'] for r in done):.4f} m")


def main(argv=None):
    parser = argparse.ArgumentParser(description='collision_free against plain RRT-Connect')
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--quick', action='store_true', help='5 seeds')
    parser.add_argument('--budget', type=float, default=10.0,
                        help='RRT-Connect budget per query, s (default 10)')
    parser.add_argument('--problems', default='2r,arm6,2r-free')
    args = parser.parse_args(argv)
    seeds = range(5 if args.quick else args.seeds)
    # One plan before the timings: imports (fcl, OMPL, ruckig) and the scene's engine.
    data, scene = problem('2r')
    run(data, scene, [0], args.budget, True)
    print('| problem | variant | solved | planning mean / max | C-space length mean / max '
          '| duration mean | min clearance |')
    print('|---|---|---|---|---|---|---|')
    for name in args.problems.split(','):
        data, scene = problem(name)
        length, collides = straight_line(data, scene)
        ours = run(data, scene, seeds, args.budget, True)
        plain = run(data, scene, seeds, args.budget, False)
        print(f'| {name} | ours (RRT-Connect + shortcut) | {summary(ours)} |')
        print(f'| {name} | plain RRT-Connect | {summary(plain)} |')
        print(f'| {name} | straight line | - | - | {length:.2f} | - | '
              f"{'collides' if collides else 'free'} |")
        done = [(o, p) for o, p in zip(ours, plain) if o['ok'] and p['ok']]
        if done:
            ratio = np.mean([o['length'] / p['length'] for o, p in done])
            print(f'|  | ours / plain length (mean over seeds) | {ratio:.3f} | | '
                  f"ours / straight {np.mean([o['length'] for o, _ in done]) / length:.3f} "
                  f'| | |')
        failures = [r['error'] for r in ours + plain if not r['ok']]
        for error in failures[:3]:
            print(f'<!-- {name}: {error} -->')


if __name__ == '__main__':
    main()
