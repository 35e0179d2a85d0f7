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


def random_ruckig(rng, joints, *, outside=False, synchronization='time'):
    """Return ruckig's trajectory of a random problem (beyond the limits: it brakes first)."""
    import ruckig
    from traj_node.core import ruckig_convert as rc

    otg, inp, out = ruckig.Ruckig(joints), ruckig.InputParameter(joints), ruckig.Trajectory(
        joints)
    vmax, amax = rng.uniform(0.5, 2, joints), rng.uniform(1, 6, joints)
    inp.max_velocity, inp.max_acceleration = list(vmax), list(amax)
    inp.max_jerk = list(rng.uniform(5, 50, joints))
    scale = 2.0 if outside else 0.5
    inp.current_position = list(rng.uniform(-2, 2, joints))
    inp.current_velocity = list(rng.uniform(-scale, scale, joints) * vmax)
    inp.current_acceleration = list(rng.uniform(-scale, scale, joints) * amax)
    inp.target_position = list(rng.uniform(-2, 2, joints))
    if rng.random() < 0.5:
        inp.target_velocity = list(rng.uniform(-0.3, 0.3, joints) * vmax)
    inp.synchronization = rc.synchronization_enum(synchronization)
    assert otg.calculate(inp, out) in (ruckig.Result.Working, ruckig.Result.Finished)
    return out


def ruckig_reference_conversion(ruckig_trajectory, start_time=0.0):
    """
    Convert one DoF at a time: its phases of positive duration, the sequential merge.

    Returns the breaks, the coefficients and the hold times.
    """
    from traj_node.core import ruckig_convert as rc

    phases = [rc._dof_phases(profile) for profile in ruckig_trajectory.profiles[0]]
    end = max(float(ruckig_trajectory.duration), rc.ZERO_MOTION_DURATION_S)
    end = max(end, 2 * float(np.spacing(abs(start_time) + end)))
    switches = np.concatenate([s for s, *_ in phases] + [[0.0, end]])
    switches = np.unique(switches[(switches >= 0) & (switches <= end)])
    breaks, phase_times = rc._distinct_switches_sequential(switches, start_time)
    breaks[-1] = end
    coefficients = np.zeros((len(breaks) - 1, len(phases), 4))
    for dof, (starts, p, v, a, j) in enumerate(phases):
        # The last phase starting at or before each piece's phase time (with the tolerance).
        passed = starts[None, :] <= phase_times[:-1, None] + rc.MERGE_TOLERANCE_S
        index = np.count_nonzero(passed, axis=1) - 1
        tau = breaks[:-1] - starts[index]
        pj, vj, aj, jj = p[index], v[index], a[index], j[index]
        coefficients[:, dof, 0] = pj + tau * (vj + tau * (aj / 2 + tau * jj / 6))
        coefficients[:, dof, 1] = vj + tau * (aj + tau * jj / 2)
        coefficients[:, dof, 2] = (aj + tau * jj) / 2
        coefficients[:, dof, 3] = jj / 6
    brakes = np.array([max(float(p.brake.duration), 0.0)
                       for p in ruckig_trajectory.profiles[0]])
    return breaks + start_time, coefficients, start_time + np.minimum(brakes, end)
