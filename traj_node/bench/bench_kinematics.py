"""
Forward kinematics and Jacobian per call: the numpy chain against pinocchio.

The numpy chain (:class:`traj_node.cartesian.chain.KinematicChain`) against pinocchio (the
``pin`` wheel, when installed: ``pip install pin``) on the 6-DoF arm of ``urdf/arm6.urdf``,
base_link -> tool0, over the same seeded random configurations, measured in this run:

- per call: one configuration at a time (the IK loop's use: one pose per iteration);
- batched: the numpy chain's (T, n) form, per configuration (the sampled path's use).

It first checks that the two agree (tip transform and geometric Jacobian in the base frame,
linear rows first) and prints the largest difference.

    python bench/bench_kinematics.py [--calls N]
"""

import argparse
import os
import time

import numpy as np
from traj_node.cartesian.chain import KinematicChain

URDF = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'urdf',
                    'arm6.urdf')


def per_call_us(function, configurations, repeats=3):
    """Best of ``repeats`` mean wall-clock time per call (µs) over ``configurations``."""
    best = np.inf
    for _ in range(repeats):
        started = time.perf_counter()
        for q in configurations:
            function(q)
        best = min(best, (time.perf_counter() - started) / len(configurations))
    return best * 1e6


def pinocchio_peer(tip):
    """``(forward(q) -> (4, 4), jacobian(q) -> (6, n))`` with pinocchio, or None."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    model = pin.buildModelFromUrdf(URDF)
    data = model.createData()
    frame = model.getFrameId(tip)

    def forward(q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[frame].homogeneous

    def jacobian(q):
        return pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)

    return forward, jacobian, pin.__version__


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--calls', type=int, default=2000, help='configurations per figure')
    args = parser.parse_args(argv)
    chain = KinematicChain.from_urdf(URDF, 'base_link', 'tool0')
    rng = np.random.default_rng(0)
    configurations = rng.uniform(-np.pi, np.pi, (args.calls, chain.n_joints))
    rows = [('numpy chain', per_call_us(chain.forward, configurations),
             per_call_us(chain.jacobian, configurations))]
    batched = [per_call_us(chain.forward, [configurations]) / len(configurations),
               per_call_us(chain.jacobian, [configurations]) / len(configurations)]
    peer = pinocchio_peer('tool0')
    if peer is None:
        print('pinocchio is not installed (pip install pin): numpy chain alone')
    else:
        forward, jacobian, version = peer
        worst_pose = max(np.abs(forward(q) - chain.forward(q)).max() for q in configurations)
        worst_jacobian = max(np.abs(jacobian(q) - chain.jacobian(q)).max()
                             for q in configurations)
        print(f'pinocchio {version}: largest difference to the numpy chain over '
              f'{len(configurations)} configurations: tip transform {worst_pose:.2e}, '
              f'Jacobian {worst_jacobian:.2e}')
        rows.append((f'pinocchio {version}', per_call_us(forward, configurations),
                     per_call_us(jacobian, configurations)))
    print(f'\n6-DoF arm6, {len(configurations)} configurations, µs per configuration:\n')
    print('| back end | FK per call | Jacobian per call | FK / numpy | Jacobian / numpy |')
    print('|---|---:|---:|---:|---:|')
    for name, fk, jac in rows:
        print(f'| {name} | {fk:.2f} | {jac:.2f} | {fk / rows[0][1]:.3f} | '
              f'{jac / rows[0][2]:.3f} |')
    print(f'| numpy chain, batched ({len(configurations)} at once) | {batched[0]:.2f} | '
          f'{batched[1]:.2f} | {batched[0] / rows[0][1]:.3f} | {batched[1] / rows[0][2]:.3f} |')


if __name__ == '__main__':
    main()
