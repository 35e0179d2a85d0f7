"""
Benchmark: our planners against their peers (a script, not a test; no assertions).

Run: ``python bench/bench_planners.py [--quick] [--repeats R] [--targets-only]``. Prints
markdown tables:

0. The targets: each workload against its peer on the same inputs in the same run, timed in
   alternating batches (medians; also the ratio of the fastest batches), with ours, the
   peer, the ratio, the target and met / NOT met: quintic rest-to-rest 7-DoF planned from
   a dict request and sampled (p, v, a) at 1000 times vs roboticstoolbox ``jtraj`` (its
   formula in numpy when roboticstoolbox-python is not installed; the row names the peer);
   the clamped C2 cubic through 10 x 7 waypoints vs ``CubicSpline``; sampling each method
   family's trajectory at 1000 sorted and unsorted times vs scipy ``PPoly`` on the same
   coefficients, and one instant vs three ``PPoly`` calls; ``ruckig`` from a moving state
   vs raw ``Ruckig.calculate``; ``topp`` vs raw toppra.
1. ``cubic`` (``via_velocity: continuous``, ends at rest) against
   ``scipy.interpolate.CubicSpline(bc_type="clamped")`` — the same C2 clamped spline — for
   N = 10, 100, 1000 waypoints x 6 joints: planning time (ours with and without building the
   validated request), the ratio, and the max |difference| of positions, velocities and
   accelerations at 10 000 sample times; then sampling time of ``Trajectory.sample`` (all of
   p, v, a, j) against ``PPoly`` evaluation (position only, and the four derivatives).
2. ``topp`` against raw toppra (same spline path, constraints, grid): overhead ratio of the
   exact conversion to a core Trajectory plus the exact limit stretch, and the durations.
3. ``ruckig`` (2 waypoints, 7 DoF, random states inside the limits) against raw
   ``ruckig.Ruckig.calculate``: overhead of validation and the exact conversion.
4. ``lspb`` minimum time against ruckig with a huge jerk limit (1e4 x the acceleration
   limit, so its profile is a trapezoid up to 1e-4 s ramps): the duration ratio should be 1.

Times are medians over repeats (``time.perf_counter``). A comparison whose method module (or
peer library) is not installed is reported as ``skipped: <reason>``.
"""

import argparse
import importlib
import importlib.util
import statistics
import time

import numpy as np

N_JOINTS = 6
SAMPLES = 10_000


def median_time(function, repeats):
    """Median wall time (s) of ``function()`` over ``repeats`` calls (after one warm-up)."""
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def missing(*modules):
    """
    Return the first of ``modules`` that cannot be imported, or None.

    A module that cannot be imported means its method is not written yet.
    """
    for module in modules:
        try:
            if importlib.util.find_spec(module) is None:
                return module
        except ModuleNotFoundError:
            return module
    return None


def method_module(name):
    from traj_node.core import get_method

    return get_method(name).implementation


def table(header, rows):
    print('| ' + ' | '.join(header) + ' |')
    print('|' + '|'.join('---:' for _ in header) + '|')
    for row in rows:
        print('| ' + ' | '.join(row) + ' |')
    print()


# -- 0. the targets: each workload against its peer, same inputs, same process -------------
TARGET_JOINTS = 7
TARGET_TIMES = 1000


def paired_times(ours, peer, repeats, best=False):
    """
    Median seconds per call of ``ours()`` and ``peer()``, timed in alternating batches.

    Each repeat times a batch of calls of one, then of the other (a batch lasts ~2 ms, so
    that the clock's resolution and one-off stalls do not count), so a change of machine
    load hits both alike. With ``best`` also the fastest batch of each (a loaded machine
    shows in the medians first): ``(ours, peer, ours best, peer best)``.
    """
    ours(), peer()
    start = time.perf_counter()
    ours(), peer()
    inner = max(1, int(2e-3 / max(time.perf_counter() - start, 1e-7)))
    ours_times, peer_times = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(inner):
            ours()
        middle = time.perf_counter()
        for _ in range(inner):
            peer()
        ours_times.append((middle - start) / inner)
        peer_times.append((time.perf_counter() - middle) / inner)
    medians = statistics.median(ours_times), statistics.median(peer_times)
    return medians + (min(ours_times), min(peer_times)) if best else medians


def jtraj_peer():
    """
    Return ``(function, label)``: roboticstoolbox's jtraj, or the same quintic in numpy.

    The numpy stand-in is jtraj's formula line for line (normalised time, three products
    with the power matrix), for machines where roboticstoolbox-python does not install.
    """
    try:
        from roboticstoolbox import jtraj

        def peer(q0, qf, t):
            result = jtraj(q0, qf, t)
            return result.q, result.qd, result.qdd

        return peer, 'roboticstoolbox jtraj'
    except Exception:  # not installed, or its import fails: use the formula
        pass

    def peer(q0, qf, t):
        tv = np.asarray(t, dtype=float).flatten()
        tscal = float(np.max(tv))
        ts = tv / tscal
        q0, qf = np.asarray(q0, dtype=float), np.asarray(qf, dtype=float)
        qd0 = qd1 = np.zeros(q0.shape)
        a = 6 * (qf - q0) - 3 * (qd1 + qd0) * tscal
        b = -15 * (qf - q0) + (8 * qd0 + 7 * qd1) * tscal
        c = 10 * (qf - q0) - (6 * qd0 + 4 * qd1) * tscal
        e, f, zero = qd0 * tscal, q0, np.zeros(a.shape)
        tt = np.array([ts**5, ts**4, ts**3, ts**2, ts, np.ones(ts.shape)]).T
        q = tt @ np.array([a, b, c, zero, e, f])
        qd = tt @ np.array([zero, 5 * a, 4 * b, 3 * c, zero, e]) / tscal
        qdd = tt @ np.array([zero, zero, 20 * a, 12 * b, 6 * c, zero]) / tscal**2
        return q, qd, qdd

    return peer, 'jtraj formula in numpy (roboticstoolbox-python not installed)'


def toppra_peer(positions, vmax, amax):
    """
    Run raw toppra on the same path as the ``topp`` method.

    A natural cubic spline through ``positions`` (N, n) on its path parameter, velocity and
    acceleration bounds, 100 grid points plus the waypoints, constant-acceleration
    parametrisation.
    """
    import toppra
    import toppra.algorithm
    import toppra.constraint
    from traj_node.core.topp import path_parameter

    s = path_parameter(positions)
    path = toppra.SplineInterpolator(s, positions, bc_type='natural')
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.column_stack([-vmax, vmax])),
        toppra.constraint.JointAccelerationConstraint(np.column_stack([-amax, amax]))]
    grid = np.union1d(np.linspace(0, 1, 100), s)
    instance = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid,
                                       parametrizer='ParametrizeConstAccel')
    return instance.compute_trajectory(0, 0)


def ppoly_of(trajectory):
    """Return scipy's PPoly of a Trajectory (same breaks and coefficients, descending powers)."""
    from scipy.interpolate import PPoly

    return PPoly(np.transpose(trajectory.coefficients[..., ::-1], (2, 0, 1)),
                 trajectory.breaks)


def pva(sample):
    """Touch positions, velocities and accelerations of a Sample (jerk is not asked for)."""
    return sample.positions, sample.velocities, sample.accelerations


def method_trajectories(rng):
    """One Trajectory of every method family, 7 joints: {label: Trajectory}."""
    from traj_node.core.planner import plan
    from traj_node.core.request import PlanRequest

    names = [f'j{i}' for i in range(TARGET_JOINTS)]
    positions = np.cumsum(rng.normal(0, 0.5, (10, TARGET_JOINTS)), axis=0)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, 9))])
    limits = {'max_velocity': rng.uniform(1, 2, TARGET_JOINTS),
              'max_acceleration': rng.uniform(2, 6, TARGET_JOINTS),
              'max_jerk': rng.uniform(10, 40, TARGET_JOINTS)}
    timed = [{'positions': p, 'time': t} for p, t in zip(positions, times)]
    untimed = [{'positions': p} for p in positions]
    requests = {
        'cubic C2 (10 wp)': ('cubic', timed, None, {'via_velocity': 'continuous'}),
        'quintic (10 wp)': ('quintic', timed, None, {'via_velocity': 'continuous'}),
        'lspb_via (10 wp)': ('lspb_via', timed, None, {'acceleration': 200.0}),
        'poly434 (4 wp)': ('poly434', timed[:4], None, {}),
        'ruckig (2 wp)': ('ruckig', untimed[:2], limits, {}),
        'topp (10 wp)': ('topp', untimed, {k: limits[k] for k in
                                           ('max_velocity', 'max_acceleration')}, {}),
    }
    found = {}
    for label, (method, waypoints, method_limits, options) in requests.items():
        try:
            found[label] = plan(PlanRequest.create(method, names, waypoints, method_limits,
                                                   options))
        except Exception as error:  # a method's own limits: report, do not stop the bench
            print(f'({label}: not planned: {error})')
    return found


def moving_ruckig_problem(rng, names):
    """
    Return a random ``ruckig`` request from a moving state, and its raw peer.

    ``(request, (Ruckig, InputParameter, Trajectory))``: the same problem for the method and
    for a raw ``Ruckig.calculate``, over the joints ``names``.
    """
    from traj_node.core.request import PlanRequest

    n = len(names)
    vmax, amax, jmax = rng.uniform(1, 2, n), rng.uniform(2, 6, n), rng.uniform(10, 40, n)
    start = {'positions': rng.uniform(-1, 1, n), 'velocities': rng.uniform(-0.5, 0.5, n),
             'accelerations': rng.uniform(-1, 1, n)}
    target = {'positions': rng.uniform(-1, 1, n)}
    request = PlanRequest.create('ruckig', names, [start, target], limits={
        'max_velocity': vmax, 'max_acceleration': amax, 'max_jerk': jmax})
    return request, raw_ruckig(start, target, vmax, amax, jmax)


def raw_ruckig(start, target, vmax, amax, jmax):
    """
    Return ruckig's ``(Ruckig, InputParameter, Trajectory)`` of the request's problem.

    The same problem as a ``ruckig`` request from the state ``start`` to ``target`` (dicts of
    positions, velocities, accelerations) under these limits: the raw peer of the method.
    """
    import ruckig

    n = len(start['positions'])
    otg, parameters, output = ruckig.Ruckig(n), ruckig.InputParameter(n), ruckig.Trajectory(n)
    parameters.current_position = list(start['positions'])
    parameters.current_velocity = list(start['velocities'])
    parameters.current_acceleration = list(start['accelerations'])
    parameters.target_position = list(target['positions'])
    parameters.max_velocity, parameters.max_acceleration = list(vmax), list(amax)
    parameters.max_jerk = list(jmax)
    return otg, parameters, output


def bench_targets(repeats, rng):
    """Every target row: ours, the peer, the ratio and whether the target is met."""
    print('## targets: ours against the peer on the same inputs, same process\n')
    from scipy.interpolate import CubicSpline
    from traj_node.core.planner import plan
    from traj_node.core.request import PlanRequest

    n = TARGET_JOINTS
    names = [f'j{i}' for i in range(n)]
    rows = []

    def row(label, peer_label, times, target):
        ours, peer, ours_best, peer_best = times
        ratio = ours / peer
        rows.append([label, f'{ours * 1e6:.1f}', peer_label, f'{peer * 1e6:.1f}',
                     f'{ratio:.2f}', f'{ours_best / peer_best:.2f}', f'<= {target:g}',
                     'met' if ratio <= target else 'NOT met'])

    def paired(ours, peer, count=repeats):
        return paired_times(ours, peer, count, best=True)

    # Quintic rest-to-rest from a dict request, sampled at 1000 times, against jtraj.
    jtraj, jtraj_label = jtraj_peer()
    q0, qf = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    duration = 2.0
    t = np.linspace(0.0, duration, TARGET_TIMES)
    data = {'method': 'quintic', 'joint_names': names,
            'waypoints': [{'positions': q0.tolist(), 'time': 0.0},
                          {'positions': qf.tolist(), 'time': duration}]}
    row('quintic 7-DoF: plan(dict) + sample p,v,a x1000', jtraj_label,
        paired(lambda: pva(plan(data).sample(t)), lambda: jtraj(q0, qf, t)),
        1.0)

    # Clamped C2 cubic through 10 x 7 waypoints against CubicSpline.
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, 9))])
    positions = np.cumsum(rng.normal(0, 0.3, (10, n)), axis=0)
    request = PlanRequest.create('cubic', names,
                                 [{'positions': p, 'time': s} for p, s in zip(positions, times)],
                                 options={'via_velocity': 'continuous'})
    row('C2 cubic 10x7: plan(request)', 'CubicSpline clamped',
        paired(lambda: plan(request),
               lambda: CubicSpline(times, positions, bc_type='clamped')), 1.0)

    # Sampling every method's trajectory against PPoly on the same coefficients.
    sorted_t = np.linspace(times[0] - 0.1, times[-1] + 0.1, TARGET_TIMES)
    for label, trajectory in method_trajectories(rng).items():
        spline = ppoly_of(trajectory)
        start, end = trajectory.start_time, trajectory.end_time
        sorted_t = np.linspace(start - 0.01 * (end - start), end * 1.01, TARGET_TIMES)
        shuffled = rng.permutation(sorted_t)
        for order, samples in (('sorted', sorted_t), ('unsorted', shuffled)):
            row(f'{label}: sample p,v,a x1000 {order}', 'PPoly x3',
                paired(lambda: pva(trajectory.sample(samples)),
                       lambda: [spline(samples, d) for d in range(3)]), 1.0)
        row(f'{label}: sample p,v,a,j x1000 sorted', 'PPoly x4',
            paired(lambda: trajectory.sample(sorted_t).jerks,
                   lambda: [spline(sorted_t, d) for d in range(4)]), 1.0)
        instant = float(start + 0.37 * (end - start))
        row(f'{label}: at_time p,v,a,j', 'PPoly x3 at one t',
            paired(lambda: trajectory.at_time(instant),
                   lambda: [spline(instant, d) for d in range(3)]), 1.0)

    # Ruckig from a moving state against raw Ruckig.calculate.
    ruckig_request, (otg, parameters, output) = moving_ruckig_problem(rng, names)
    row('ruckig 7-DoF from a moving state: plan(request)', 'Ruckig.calculate',
        paired(lambda: plan(ruckig_request), lambda: otg.calculate(parameters, output)),
        10.0)

    # Topp through 10 x 7 waypoints against raw toppra (N = 100, constant acceleration),
    # under the ruckig row's velocity and acceleration limits.
    vmax, amax = ruckig_request.limits.max_velocity, ruckig_request.limits.max_acceleration
    import logging

    logging.getLogger('toppra').setLevel(logging.ERROR)
    path_positions = np.cumsum(rng.normal(0, 0.5, (10, n)), axis=0)
    topp_request = PlanRequest.create(
        'topp', names, [{'positions': p} for p in path_positions],
        limits={'max_velocity': vmax, 'max_acceleration': amax})

    def raw_toppra():
        return toppra_peer(path_positions, vmax, amax)

    row('topp 10x7: plan(request)', 'toppra N=100 ConstAccel',
        paired(lambda: plan(topp_request), raw_toppra, max(5, repeats // 3)), 1.5)

    table(['workload', 'ours us', 'peer', 'peer us', 'ratio', 'ratio of best batches',
           'target', ''], rows)
    print('(ours and peer: medians of alternating batches; the verdict is on their ratio. '
          'The ratio of the fastest batches is less sensitive to other load on the '
          'machine.)\n')
    missed = [r[0] for r in rows if r[-1] != 'met']
    print(f'targets met: {len(rows) - len(missed)} of {len(rows)}'
          + (f"; NOT met: {'; '.join(missed)}" if missed else '') + '\n')
    print('(via points: bench/bench_via.py, target <= 20 ms per 6-DoF 5-waypoint plan)\n')


# -- 1. cubic vs scipy CubicSpline ---------------------------------------------------------
def bench_cubic(sizes, repeats, rng):
    print('## cubic (via_velocity continuous) vs scipy CubicSpline (clamped), 6 joints\n')
    reason = missing(method_module('cubic'), 'scipy')
    if reason:
        print(f'skipped: {reason} is not available\n')
        return
    from scipy.interpolate import CubicSpline
    from traj_node.core.planner import plan
    from traj_node.core.request import PlanRequest

    names = [f'j{i}' for i in range(N_JOINTS)]
    plan_rows, sample_rows = [], []
    for count in sizes:
        times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, count - 1))])
        positions = np.cumsum(rng.normal(0, 0.3, (count, N_JOINTS)), axis=0)
        waypoints = [{'positions': p, 'time': t} for p, t in zip(positions, times)]

        def build():
            return PlanRequest.create('cubic', names, waypoints,
                                      options={'via_velocity': 'continuous'})

        request = build()
        ours = median_time(lambda: plan(request), repeats)
        ours_with_request = median_time(lambda: plan(build()), repeats)
        peer = median_time(lambda: CubicSpline(times, positions, bc_type='clamped'), repeats)
        trajectory = plan(request)
        spline = CubicSpline(times, positions, bc_type='clamped')
        t = np.linspace(times[0], times[-1], SAMPLES)
        sample = trajectory.sample(t)
        difference = max(np.abs(sample.positions - spline(t)).max(),
                         np.abs(sample.velocities - spline(t, 1)).max(),
                         np.abs(sample.accelerations - spline(t, 2)).max())
        plan_rows.append([f'{count}', f'{ours * 1e3:.3f}', f'{ours_with_request * 1e3:.3f}',
                          f'{peer * 1e3:.3f}', f'{ours / peer:.2f}', f'{difference:.1e}'])
        ours_sample = median_time(lambda: trajectory.sample(t), repeats)
        peer_position = median_time(lambda: spline(t), repeats)
        peer_all = median_time(lambda: [spline(t, d) for d in range(4)], repeats)
        sample_rows.append([f'{count}', f'{ours_sample * 1e3:.3f}', f'{peer_position * 1e3:.3f}',
                            f'{peer_all * 1e3:.3f}', f'{ours_sample / peer_all:.2f}'])
    table(['N waypoints', 'ours plan ms', 'ours incl. request ms', 'scipy ms',
           'ratio ours/scipy', 'max abs diff p,v,a'], plan_rows)
    print(f'Sampling {SAMPLES} times:\n')
    table(['N waypoints', 'ours sample (p,v,a,j) ms', 'PPoly p ms', 'PPoly p,v,a,j ms',
           'ratio ours/PPoly(p,v,a,j)'], sample_rows)


# -- 2. topp vs raw toppra -----------------------------------------------------------------
def bench_topp(repeats, rng):
    print('## topp vs raw toppra (6 joints, 10 waypoints, 100 grid points)\n')
    reason = missing(method_module('topp'), 'toppra')
    if reason:
        print(f'skipped: {reason} is not available\n')
        return
    import logging

    from traj_node.core.planner import plan
    from traj_node.core.request import PlanRequest

    logging.getLogger('toppra').setLevel(logging.ERROR)
    names = [f'j{i}' for i in range(N_JOINTS)]
    positions = np.cumsum(rng.normal(0, 0.5, (10, N_JOINTS)), axis=0)
    vmax, amax = rng.uniform(1, 2, N_JOINTS), rng.uniform(2, 6, N_JOINTS)
    request = PlanRequest.create('topp', names, [{'positions': p} for p in positions],
                                 limits={'max_velocity': vmax, 'max_acceleration': amax})

    def raw():
        return toppra_peer(positions, vmax, amax)

    ours = median_time(lambda: plan(request), repeats)
    peer = median_time(raw, repeats)
    print('(ours = toppra + quintic Hermite conversion + exact check and stretch to the '
          "limits, which toppra's constant-acceleration discretisation slightly exceeds)\n")
    table(['ours ms', 'toppra ms', 'overhead ratio', 'ours duration s', 'toppra duration s'],
          [[f'{ours * 1e3:.2f}', f'{peer * 1e3:.2f}', f'{ours / peer:.2f}',
            f'{plan(request).duration:.4f}', f'{raw().duration:.4f}']])


# -- 3. ruckig method vs raw ruckig --------------------------------------------------------
def bench_ruckig(repeats, rng):
    print('## ruckig method vs raw Ruckig.calculate (2 waypoints, 7 DoF)\n')
    reason = missing(method_module('ruckig'), 'ruckig')
    if reason:
        print(f'skipped: {reason} is not available\n')
        return
    from traj_node.core.planner import plan

    dofs = 7
    request, (otg, parameters, result) = moving_ruckig_problem(
        rng, [f'j{i}' for i in range(dofs)])

    def raw():
        otg.calculate(parameters, result)
        return result

    method = importlib.import_module(method_module('ruckig')).plan_ruckig
    ours_method = median_time(lambda: method(request), repeats * 10)
    ours = median_time(lambda: plan(request), repeats * 10)
    peer = median_time(raw, repeats * 10)
    table(['ours plan() ms', 'of it plan_ruckig ms', 'ruckig ms', 'overhead ratio',
           'ours duration s', 'ruckig duration s'],
          [[f'{ours * 1e3:.3f}', f'{ours_method * 1e3:.3f}', f'{peer * 1e3:.3f}',
            f'{ours / peer:.0f}', f'{plan(request).duration:.6f}', f'{raw().duration:.6f}']])
    print('(plan() = plan_ruckig (validation, ruckig, exact conversion) + the exact limit '
          'check)\n')


# -- 4. lspb minimum time vs ruckig with a huge jerk limit ---------------------------------
def bench_lspb(problems, rng):
    print(f'## lspb minimum time vs ruckig with jerk limit 1e4 x acceleration '
          f'({problems} random rest-to-rest problems)\n')
    reason = missing(method_module('lspb'), method_module('ruckig'), 'ruckig')
    if reason:
        print(f'skipped: {reason} is not available\n')
        return
    from traj_node.core.planner import plan
    from traj_node.core.request import PlanRequest

    rows = []
    for joints in (1, N_JOINTS):
        names = [f'j{i}' for i in range(joints)]
        ratios = []
        for _ in range(problems):
            # Short moves give triangles (bang-bang), long ones trapezoids: both covered.
            start, goal = rng.uniform(-2, 2, joints), rng.uniform(-2, 2, joints)
            vmax, amax = rng.uniform(0.5, 2, joints), rng.uniform(1, 6, joints)
            waypoints = [{'positions': start}, {'positions': goal}]
            lspb = plan(PlanRequest.create('lspb', names, waypoints, limits={
                'max_velocity': vmax, 'max_acceleration': amax}))
            jerky = plan(PlanRequest.create('ruckig', names, waypoints, limits={
                'max_velocity': vmax, 'max_acceleration': amax, 'max_jerk': 1e4 * amax}))
            ratios.append(lspb.duration / jerky.duration)
        ratios = np.array(ratios)
        rows.append([f'{joints}', f'{ratios.min():.6f}', f'{np.median(ratios):.6f}',
                     f'{ratios.max():.6f}'])
    table(['joints', 'min ratio lspb/ruckig', 'median', 'max'], rows)
    print("(ruckig's jerk ramps of a/j = 1e-4 s add at most ~2e-4 s: ratios just below 1)\n")


def main(argv=None):
    parser = argparse.ArgumentParser(description='our planners against their peers')
    parser.add_argument('--quick', action='store_true', help='fewer repeats and problems')
    parser.add_argument('--repeats', type=int, help='timing repeats (default 15, quick 3)')
    parser.add_argument('--seed', type=int, default=2024)
    parser.add_argument('--targets-only', action='store_true',
                        help='only the targets table (ours against each peer)')
    args = parser.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 15)
    rng = np.random.default_rng(args.seed)
    print(f'median of {repeats} repeats; numpy {np.__version__}\n')
    bench_targets(max(repeats, 11), rng)
    if args.targets_only:
        return 0
    bench_cubic((10, 100, 1000), repeats, rng)
    bench_topp(repeats, rng)
    bench_ruckig(repeats, rng)
    bench_lspb(20 if args.quick else 200, rng)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
