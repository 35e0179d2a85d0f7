"""
Benchmark: ruckig via points against stopping at every via, topp and a multi-start reference.

Ruckig via points (offline chain, optimised vias) against stopping at every via, against topp
(velocity/acceleration only, no jerk) and against a multi-start reference.

Seeded suites of random 6-DoF, 5-waypoint paths; limits per joint v in [1, 2], a in [2, 6],
j in [10, 40] (the suite of the via target). Suites:

- ``box``: waypoints uniform in [-2, 2]^6 (many direction reversals: a joint that reverses at a
  via must nearly stop there, so the saving over stopping is small);
- ``walk``: steps of a random walk whose direction persists (few reversals);
- ``box1``, ``box0.5``, ``box0.25``: the box scaled to [-1, 1]^6, [-0.5, 0.5]^6 and
  [-0.25, 0.25]^6 (short segments, where the time spent stopping is a larger share).

The target gives no waypoint distribution; it calibrates its suite instead: topp "on such a
suite is about 0.75x stop-at-every-waypoint". The last line names the suite whose topp / stop
is nearest that figure and the target's verdict there; every suite's verdict is printed too.

Columns: mean (min, max) of ruckig-via / stop-at-every-via, the mean of topp / stop and
ruckig-via / topp, planning time of plan_ruckig (mean, max; wall clock, so a loaded machine
shows it), and with ``--reference R`` the best of R seeded random restarts of the same
search (how far the default search is from what more search finds). Targets per suite: the
target ratio and 100 ms, planning within 20 ms, and (20 paths) a mean ratio no worse than
the same search reaches in 50 ms without its one-joint bound (SLOW_SEARCH_RATIOS).
Run: python bench/bench_via.py [paths per suite] [--reference R] [--budget S]
(``--budget 0``: the initial guess alone.) One plan before the timings warms up the imports,
as the node does at start-up.
"""

import argparse
import time

import numpy as np
from traj_node.core import ruckig_via
from traj_node.core.planner import plan
from traj_node.core.request import PlanRequest
from traj_node.core.ruckig_convert import check_limits_for_ruckig
from traj_node.core.ruckig_method import plan_ruckig, ruckig_settings

N_JOINTS, N_WAYPOINTS = 6, 5
NAMES = [f'j{i}' for i in range(N_JOINTS)]
SUITES = {'box': ('box', 2.0), 'walk': ('walk', None), 'box1': ('box', 1.0),
          'box0.5': ('box', 0.5), 'box0.25': ('box', 0.25)}
TARGET_RATIO, TARGET_MS = 0.82, 100.0
# Planning time target per path, and the mean via/stop ratios of each suite when the search
# runs without its one-joint bound for 50 ms (default seed, 20 paths): the bounded search in
# its shorter budget must keep them (within SAME_RATIO_SLACK, a cut-off search varies that
# much with the load).
PLANNING_MS = 20.0
SLOW_SEARCH_RATIOS = {'box': 0.865, 'walk': 0.757, 'box1': 0.808, 'box0.5': 0.763,
                      'box0.25': 0.742}
SAME_RATIO_SLACK = 0.002
# The target's calibration of its suite: topp / stop-at-every-waypoint "about 0.75".
CALIBRATION_TOPP_RATIO = 0.75


def suite(kind, count, seed=2024, half_width=2.0):
    """(positions (5, 6), limits dict) of ``count`` seeded random paths."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        limits = {'max_velocity': rng.uniform(1, 2, N_JOINTS),
                  'max_acceleration': rng.uniform(2, 6, N_JOINTS),
                  'max_jerk': rng.uniform(10, 40, N_JOINTS)}
        if kind == 'box':
            positions = rng.uniform(-half_width, half_width, (N_WAYPOINTS, N_JOINTS))
        else:
            direction = rng.choice([-1.0, 1.0], N_JOINTS)
            steps = direction * rng.uniform(0.2, 1.5, (N_WAYPOINTS - 1, N_JOINTS))
            flips = rng.random((N_WAYPOINTS - 1, N_JOINTS)) < 0.15
            steps[flips] *= -1
            positions = np.vstack([rng.uniform(-1, 1, N_JOINTS), steps]).cumsum(axis=0)
        yield positions, limits


def multistart_reference(request, restarts, seed=7):
    """Best total (s) of the default search and ``restarts`` seeded random restarts of it."""
    bounds = check_limits_for_ruckig(request.limits, request.joint_names)
    settings = ruckig_settings(request)
    settings.pop('minimum_duration')
    chain = ruckig_via.ViaChain(request, bounds, settings)
    ruckig_via.best_initial_guess(chain)
    best = ruckig_via.pattern_search(chain, time.perf_counter() + 10.0)
    rng = np.random.default_rng(seed)
    for _ in range(restarts):
        for i in chain.free:
            chain.sv[i] = rng.uniform(-1, 1, chain.n).tolist()
            chain.sa[i] = rng.uniform(-1, 1, chain.n).tolist()
            for j in range(chain.n):
                chain.apply(i, j)
        chain.evaluate()
        best = min(best, ruckig_via.pattern_search(chain, time.perf_counter() + 10.0))
    return best


def run(name, count, restarts, budget=None):
    kind, half_width = SUITES[name]
    rows = {'stop': [], 'topp_stop': [], 'topp': [], 'ms': [], 'reference': []}
    for positions, limits in suite(kind, count, half_width=half_width or 2.0):
        waypoints = [{'positions': p} for p in positions]
        options = {} if budget is None else {'via_time_budget': budget}
        request = PlanRequest.create('ruckig', NAMES, waypoints, limits, options)
        start = time.perf_counter()
        optimised = plan_ruckig(request)
        rows['ms'].append((time.perf_counter() - start) * 1e3)
        plan(request)  # the exact limit check passes too
        stopping = plan_ruckig(PlanRequest.create('ruckig', NAMES, waypoints, limits,
                                                  {'via_optimisation': False}))
        topp_limits = {k: limits[k] for k in ('max_velocity', 'max_acceleration')}
        topp = plan(PlanRequest.create('topp', NAMES, waypoints, topp_limits))
        rows['stop'].append(optimised.duration / stopping.duration)
        rows['topp'].append(optimised.duration / topp.duration)
        rows['topp_stop'].append(topp.duration / stopping.duration)
        if restarts:
            reference = multistart_reference(request, restarts)
            rows['reference'].append(reference / stopping.duration)
    ratio, ms = np.array(rows['stop']), np.array(rows['ms'])
    topp_stop = float(np.mean(rows['topp_stop']))
    ratio_ok = 'met' if ratio.mean() <= TARGET_RATIO else 'NOT met'
    time_ok = 'met' if ms.max() <= TARGET_MS else 'NOT met'
    reference = (f"{np.mean(rows['reference']):9.3f}" if restarts else f"{'-':>9}")
    before = SLOW_SEARCH_RATIOS.get(name)
    same = ('-' if before is None or count != 20 else
            'met' if ratio.mean() <= before + SAME_RATIO_SLACK else 'NOT met')
    fast = 'met' if ms.max() <= PLANNING_MS else 'NOT met'
    print(f'{name:>7} {count:5d} {ratio.mean():7.3f} ({ratio.min():.3f}, {ratio.max():.3f}) '
          f"{np.mean(rows['topp_stop']):9.3f} {np.mean(rows['topp']):9.3f} {reference} "
          f'{ms.mean():8.1f} {ms.max():8.1f}   ratio<={TARGET_RATIO}: {ratio_ok:7s} '
          f'max<={TARGET_MS:.0f}ms: {time_ok:7s} max<={PLANNING_MS:.0f}ms: {fast:7s} '
          f"ratio<=50ms-search {before if before is not None else '-'}: {same}")
    return topp_stop, float(ratio.mean()), float(ms.max())


def warm_up():
    """One untimed plan: the first call pays for imports (~15 ms), as the node's start-up."""
    positions, limits = next(suite('walk', 1))
    plan_ruckig(PlanRequest.create('ruckig', NAMES, [{'positions': p} for p in positions],
                                   limits))


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('count', nargs='?', type=int, default=20, help='paths per suite')
    parser.add_argument('--reference', type=int, default=0, metavar='R',
                        help='random restarts of the reference search (0: skip)')
    parser.add_argument('--budget', type=float, default=None, metavar='S',
                        help="options.via_time_budget (s; default: the planner's)")
    parser.add_argument('--suites', nargs='+', default=list(SUITES), choices=list(SUITES))
    args = parser.parse_args()
    print(f"{'suite':>7} {'paths':>5} {'via/stop (min, max)':>22} {'topp/stop':>9} "
          f"{'via/topp':>9} {'reference':>9} {'mean ms':>8} {'max ms':>8}   targets")
    warm_up()
    results = {name: run(name, args.count, args.reference, args.budget) for name in args.suites}
    name = min(results, key=lambda n: abs(results[n][0] - CALIBRATION_TOPP_RATIO))
    topp_stop, ratio, worst = results[name]
    met = ratio <= TARGET_RATIO and worst <= TARGET_MS
    print(f"suite nearest the target's calibration (topp/stop ~ {CALIBRATION_TOPP_RATIO}): {name} "
          f'(topp/stop {topp_stop:.3f}): via/stop {ratio:.3f}, max {worst:.1f} ms: '
          f"targets {'met' if met else 'NOT met'}")
