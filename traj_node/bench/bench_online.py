"""Benchmark: OnlineGenerator per-cycle cost (step) and retarget/stop cost; does 1 kHz fit?

Run: python bench/bench_online.py
"""

import time

import numpy as np

from traj_node.core.online import OnlineGenerator
from traj_node.core.request import Limits

N_JOINTS = 7
NAMES = [f"j{i}" for i in range(N_JOINTS)]
PERIOD_S = 0.001


def main():
    rng = np.random.default_rng(5)
    limits = Limits.create(NAMES, max_velocity=rng.uniform(1, 2, N_JOINTS),
                           max_acceleration=rng.uniform(2, 6, N_JOINTS),
                           max_jerk=rng.uniform(10, 40, N_JOINTS))
    generator = OnlineGenerator(NAMES, limits, PERIOD_S, np.zeros(N_JOINTS))
    step_us, retarget_us, stop_us = [], [], []
    for cycle in range(40_000):
        if cycle % 400 == 0:
            start = time.perf_counter()
            if cycle % 2000 == 1200:
                generator.stop()
                stop_us.append((time.perf_counter() - start) * 1e6)
            else:
                generator.retarget(rng.uniform(-2, 2, N_JOINTS))
                retarget_us.append((time.perf_counter() - start) * 1e6)
        start = time.perf_counter()
        generator.step()
        step_us.append((time.perf_counter() - start) * 1e6)
    step_us = np.array(step_us)
    print(f"{N_JOINTS} joints, period {PERIOD_S * 1e3:g} ms, {len(step_us)} steps")
    print(f"  step()    : mean {step_us.mean():.1f} µs, p99 {np.percentile(step_us, 99):.1f} µs, "
          f"max {step_us.max():.1f} µs")
    print(f"  retarget(): mean {np.mean(retarget_us):.0f} µs, "
          f"p99 {np.percentile(retarget_us, 99):.0f} µs")
    print(f"  stop()    : mean {np.mean(stop_us):.0f} µs")
    budget = PERIOD_S * 1e6
    fits = np.percentile(step_us, 99) < 0.1 * budget
    print(f"  1 kHz: step p99 is {np.percentile(step_us, 99) / budget:.1%} of the period -> "
          f"{'fits' if fits else 'does NOT fit'} (retarget "
          f"{np.mean(retarget_us) / budget:.0%} of one period)")


if __name__ == "__main__":
    main()
