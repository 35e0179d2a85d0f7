r"""
Method ``topp``: time-optimal timing of a smooth path through the waypoints (toppra).

The geometric path is a C2 cubic spline :math:`q(s)` through the waypoints over the
normalised cumulative chord length :math:`s_i = \sum_{k<i} \|q_{k+1} - q_k\| / L` (natural
end conditions). TOPP-RA (Pham & Pham, *A new approach to time-optimal path
parameterization based on reachability analysis*, IEEE T-RO 2018) finds the fastest path
velocity :math:`\dot s(s)` on a grid under

.. math:: |q'(s)\,\dot s| \le v_{max}, \qquad
          |q'(s)\,\ddot s + q''(s)\,\dot s^2| \le a_{max}

with :math:`\ddot s` constant between grid points ("ParametrizeConstAccel"), so the time
between grid points is :math:`\Delta t_k = 2 \Delta s_k / (\dot s_k + \dot s_{k+1})`.

The core trajectory is built from the exact joint states at the grid points (which include
every waypoint, so the waypoints are passed exactly): :math:`\dot q = q'\dot s`,
:math:`\ddot q = q'\ddot s + q''\dot s^2` (the mean of the two one-sided values where
:math:`\ddot s` switches), joined by quintic Hermite segments (C2 inside; without a jerk
limit the start and end keep toppra's one-sided acceleration step, as any
velocity/acceleration-limited profile does; with ``max_jerk`` they start and end at zero
acceleration). Toppra is given the limits times ``limit_margin`` (default 1: the exact
stretch below is what guarantees the limits); the result is then checked exactly and, if
any velocity, acceleration or (optional) jerk limit is still exceeded, uniformly slowed by
the smallest factor that meets every limit (:func:`stretch_to_limits`), so the returned
trajectory provably meets them. Motion is rest to rest.

Options: :class:`traj_node.core.methods.topp.ToppOptions` (``gridpoints``: grid points of
the uniform part of the grid; ``limit_margin``). Waypoint times, velocities and
accelerations are not used (the timing is time-optimal from rest to rest): giving them is
rejected.
"""

import logging

import numpy as np

from .errors import InfeasibleError, InvalidInputError
from .limits import stretch_to_limits
from .methods.topp import ToppOptions
from .trajectory import Trajectory


def _check_rest_to_rest(request):
    if request.times is not None:
        raise InvalidInputError(
            "waypoints[*].time is given: method 'topp' computes the time-optimal timing "
            'itself (remove the times, or use cubic/quintic to honour them)')
    for i, w in enumerate(request.waypoints):
        for field in ('velocities', 'accelerations'):
            value = getattr(w, field)
            if value is not None and np.any(value != 0):
                raise InvalidInputError(
                    f"waypoints[{i}].{field} is {value.tolist()}: method 'topp' plans rest to "
                    'rest along the path and does not take waypoint velocities/accelerations')


def path_parameter(positions):
    """Normalised cumulative chord length (N,) of the (N, n) waypoints, 0 to 1."""
    chords = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    if (chords <= 1e-12).any():
        k = int(np.argmax(chords <= 1e-12))
        raise InvalidInputError(
            f"waypoints[{k + 1}].positions equal waypoints[{k}].positions: method 'topp' "
            'needs distinct consecutive waypoints (the path parameter must increase)')
    s = np.concatenate([[0.0], np.cumsum(chords)])
    return s / s[-1]


def plan_topp(request):
    """Time-optimal rest-to-rest trajectory along the spline through the waypoints."""
    request.require_waypoints(2)
    request.limits.require('max_velocity', 'max_acceleration', method='topp')
    options = ToppOptions.parse(request)
    gridpoints, margin = options.gridpoints, options.limit_margin
    _check_rest_to_rest(request)
    positions = request.positions
    s_waypoints = path_parameter(positions)
    limits = request.limits

    import toppra  # local: heavy, and only this method needs it
    import toppra.algorithm
    import toppra.constraint

    logger = logging.getLogger('toppra')
    if logger.level != logging.ERROR:  # setting it clears every logger's cache: once
        logger.setLevel(logging.ERROR)
    bc_type = 'natural' if len(positions) > 2 else 'not-a-knot'
    path = toppra.SplineInterpolator(s_waypoints, positions, bc_type=bc_type)
    velocity_bounds = np.column_stack([limits.lower_velocity(), limits.max_velocity]) * margin
    acceleration_bounds = np.column_stack(
        [limits.lower_acceleration(), limits.max_acceleration]) * margin
    constraints = _constraints(velocity_bounds, acceleration_bounds)
    grid = np.union1d(np.linspace(0.0, 1.0, gridpoints), s_waypoints)
    grid = grid[np.concatenate([[True], np.diff(grid) > 1e-9])]
    grid[-1] = 1.0
    instance = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid,
                                       parametrizer='ParametrizeConstAccel')
    _, path_velocity, _, _ = instance.compute_parameterization(0.0, 0.0, return_data=True)
    if path_velocity is None or not np.isfinite(path_velocity).all():
        raise InfeasibleError(
            'toppra found no time parameterisation of the path under the velocity and '
            'acceleration limits')
    trajectory = _from_grid(path, grid, np.maximum(path_velocity, 0.0), request.joint_names,
                            s_waypoints, smooth_ends=limits.max_jerk is not None)
    return stretch_to_limits(trajectory, limits)


# toppra's joint constraints for recent limits: building one formats its limits into a
# description string, a good part of a short plan. They hold only the limits (the path and
# grid come with each use), so the same limits can share them.
_CONSTRAINTS = {}
MAX_CACHED_CONSTRAINTS = 32


def _constraints(velocity_bounds, acceleration_bounds):
    """``[JointVelocityConstraint, JointAccelerationConstraint]`` of the (n, 2) bounds."""
    import toppra.constraint

    key = (velocity_bounds.shape, velocity_bounds.tobytes(), acceleration_bounds.tobytes())
    found = _CONSTRAINTS.get(key)
    if found is None:
        if len(_CONSTRAINTS) >= MAX_CACHED_CONSTRAINTS:
            _CONSTRAINTS.clear()
        found = _CONSTRAINTS[key] = (
            toppra.constraint.JointVelocityConstraint(velocity_bounds.copy()),
            toppra.constraint.JointAccelerationConstraint(acceleration_bounds.copy()))
    return list(found)


def _from_grid(path, grid, path_velocity, joint_names, s_waypoints, smooth_ends):
    """Quintic Hermite trajectory through the joint states at the grid points."""
    ds = np.diff(grid)
    sd = path_velocity
    dt = 2 * ds / np.maximum(sd[:-1] + sd[1:], 1e-300)
    times = np.concatenate([[0.0], np.cumsum(dt)])
    # Constant path acceleration per grid interval: sdd_k = (sd_{k+1}^2 - sd_k^2) / (2 ds_k).
    sdd_interval = (sd[1:] ** 2 - sd[:-1] ** 2) / (2 * ds)
    sdd = np.concatenate([[sdd_interval[0]],
                          (sdd_interval[:-1] + sdd_interval[1:]) / 2, [sdd_interval[-1]]])
    q = path(grid)
    dq = path(grid, 1)
    ddq = path(grid, 2)
    velocities = dq * sd[:, None]
    accelerations = dq * sdd[:, None] + ddq * (sd ** 2)[:, None]
    if smooth_ends:
        # A jerk limit forbids the acceleration step at the ends that constant-acceleration
        # timing has: start and end at rest in acceleration too (then stretched for jerk).
        accelerations[0] = accelerations[-1] = 0.0
    pieces = Trajectory.from_hermite(times, q, velocities, accelerations,
                                     joint_names=joint_names)
    waypoint_times = times[np.searchsorted(grid, s_waypoints - 1e-12)]
    return Trajectory._from_checked(pieces.breaks, pieces.coefficients, pieces.joint_names,
                                    method='topp', waypoint_times=waypoint_times)
