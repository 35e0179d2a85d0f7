"""
Benchmark: OnlineGenerator per-cycle cost (step), retarget and stop against raw ruckig.

Each retarget and stop is followed at once by raw ``Ruckig.calculate`` on the very input the
generator just gave ruckig (the peer: what the call costs at least), so ours and the peer are
measured on the same problems, interleaved, in the same run. Targets: ``retarget()`` and
``stop()`` <= 100 µs for 7 joints; a servo client (a retarget and a step every period) fits
in a 500 Hz period.

Run: python bench/bench_online.py [--quick]
"""

import argparse
import time

import numpy as np
import ruckig
from traj_node.core.online import OnlineGenerator
from traj_node.core.request import Limits

N_JOINTS = 7
NAMES = [f'j{i}' for i in range(N_JOINTS)]
PERIOD_S = 0.001
SERVO_PERIOD_S = 0.002
TARGET_US = 100.0


def limits(rng, positions=False):
    """Return random limits; with ``positions``, bounds of +-1 rad (the targets reach 0.8)."""
    bounds = {'min_position': [-1.0] * N_JOINTS, 'max_position': [1.0] * N_JOINTS}
    return Limits.create(NAMES, max_velocity=rng.uniform(1, 2, N_JOINTS),
                         max_acceleration=rng.uniform(2, 6, N_JOINTS),
                         max_jerk=rng.uniform(10, 40, N_JOINTS), **(bounds if positions else {}))


def raw_calculate(problem, output):
    """Time the peer (µs): ruckig's own calculation of the input ``problem`` was just given."""
    start = time.perf_counter()
    problem.calculator.calculate(problem.input, output)
    return (time.perf_counter() - start) * 1e6


def streaming(rng, cycles):
    """
    Time a stream: step every period, retarget every 400, stop every 2000.

    Returns (step, retarget, raw for the retargets, stop, raw for the stops) in µs.
    """
    generator = OnlineGenerator(NAMES, limits(rng), PERIOD_S, np.zeros(N_JOINTS))
    output = ruckig.Trajectory(N_JOINTS)
    step_us, retarget_us, retarget_raw, stop_us, stop_raw = [], [], [], [], []
    for cycle in range(cycles):
        if cycle % 400 == 0:
            if cycle % 2000 == 1200:
                start = time.perf_counter()
                generator.stop()
                stop_us.append((time.perf_counter() - start) * 1e6)
                stop_raw.append(raw_calculate(generator._problems.synchronised_stop, output))
            else:
                target = rng.uniform(-2, 2, N_JOINTS)
                start = time.perf_counter()
                generator.retarget(target)
                retarget_us.append((time.perf_counter() - start) * 1e6)
                retarget_raw.append(raw_calculate(generator._problems.target, output))
        start = time.perf_counter()
        generator.step()
        step_us.append((time.perf_counter() - start) * 1e6)
    return (np.array(step_us), np.array(retarget_us), np.array(retarget_raw),
            np.array(stop_us), np.array(stop_raw))


def servo(rng, cycles, positions=False):
    """
    Time a servo client: a retarget and a step every 2 ms period.

    The target moves smoothly (a teleoperated tool). With ``positions`` the limits have
    position bounds, and every retarget's motion is checked against them. Returns
    (retarget + step, raw calculate) in µs per period.
    """
    generator = OnlineGenerator(NAMES, limits(rng, positions), SERVO_PERIOD_S,
                                np.zeros(N_JOINTS))
    output = ruckig.Trajectory(N_JOINTS)
    phase = rng.uniform(0, 2 * np.pi, N_JOINTS)
    ours, raw = [], []
    for cycle in range(cycles):
        target = 0.8 * np.sin(2 * np.pi * 0.5 * cycle * SERVO_PERIOD_S + phase)
        start = time.perf_counter()
        generator.retarget(target)
        generator.step()
        ours.append((time.perf_counter() - start) * 1e6)
        raw.append(raw_calculate(generator._problems.target, output))
    return np.array(ours), np.array(raw)


def verdict(value, target):
    return 'met' if value <= target else 'NOT met'


def main():
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='fewer cycles')
    args = parser.parse_args()
    rng = np.random.default_rng(5)
    cycles = 10_000 if args.quick else 40_000
    step_us, retarget_us, retarget_raw, stop_us, stop_raw = streaming(rng, cycles)
    servo_us, servo_raw = servo(rng, cycles // 8)
    bounded_us, bounded_raw = servo(rng, cycles // 8, positions=True)
    print(f'{N_JOINTS} joints, period {PERIOD_S * 1e3:g} ms, {len(step_us)} steps, '
          f'{len(retarget_us)} retargets, {len(stop_us)} stops (medians; raw = Ruckig.calculate '
          'on the same input, right after)\n')
    print('| call | ours µs | raw calculate µs | ratio | target | |')
    print('|---|---|---|---|---|---|')
    for label, ours, raw in (('retarget()', retarget_us, retarget_raw),
                             ('stop()', stop_us, stop_raw),
                             (f'servo: retarget() + step() every {SERVO_PERIOD_S * 1e3:g} ms',
                              servo_us, servo_raw),
                             ('servo, with position limits (each motion checked)',
                              bounded_us, bounded_raw)):
        median = float(np.median(ours))
        print(f'| {label} | {median:.1f} | {np.median(raw):.1f} | '
              f'{np.median(ours / raw):.1f} | <= {TARGET_US:g} µs | '
              f'{verdict(median, TARGET_US)} |')
    print(f'\n  step()    : mean {step_us.mean():.1f} µs, '
          f'p99 {np.percentile(step_us, 99):.1f} µs, max {step_us.max():.1f} µs')
    budget = PERIOD_S * 1e6
    fits = np.percentile(step_us, 99) < 0.1 * budget
    print(f'  1 kHz: step p99 is {np.percentile(step_us, 99) / budget:.1%} of the period -> '
          f"{'fits' if fits else 'does NOT fit'}; servo at 500 Hz: retarget + step p99 "
          f'{np.percentile(servo_us, 99):.0f} µs = '
          f'{np.percentile(servo_us, 99) / (SERVO_PERIOD_S * 1e6):.1%} of the period')


if __name__ == '__main__':
    main()
