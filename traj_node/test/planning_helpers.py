"""Helpers shared by the joint-space method tests (imported by the test modules)."""

import numpy as np
from traj_node.core import PlanRequest
from traj_node.core.trajectory import derivative_coefficients


def request(method, positions, times=None, *, velocities=None, accelerations=None,
            limits=None, **options):
    """Build a PlanRequest from (N, n) positions and optional (N,) times / (N, n) states."""
    positions = np.atleast_2d(np.asarray(positions, float).T).T
    names = [f'j{i + 1}' for i in range(positions.shape[1])]
    waypoints = []
    for k, p in enumerate(positions):
        w = {'positions': p}
        if times is not None:
            w['time'] = float(times[k])
        if velocities is not None and velocities[k] is not None:
            w['velocities'] = np.atleast_1d(velocities[k])
        if accelerations is not None and accelerations[k] is not None:
            w['accelerations'] = np.atleast_1d(accelerations[k])
        waypoints.append(w)
    return PlanRequest.create(method, names, waypoints, limits, options)


def join_jumps(trajectory, order):
    """(K - 1, n) jump of the ``order``-th derivative at every interior break (right - left)."""
    c = derivative_coefficients(trajectory.coefficients, order)
    h = np.diff(trajectory.breaks)
    left = np.polynomial.polynomial.polyval(h[:-1, None], c[:-1].transpose(2, 0, 1),
                                            tensor=False)
    return c[1:, :, 0] - left
