"""
Joint goals planned around the node's obstacles.

Planned for ``avoid_collisions``, or ``method: collision_free``, in the planning worker like
every plan (:mod:`.plan_jobs`).

Method ``collision_free`` plans from rest to rest, so a goal that arrives during motion first
gets the jerk-limited stop from the state it starts at, and the path around the obstacles
starts where that stop comes to rest (:func:`.plan_jobs.plan_from_rest`, as for Cartesian
goals). The whole of it, stop included, is then checked against the scene.
"""

import numpy as np

from . import plan_jobs
from ..core import InvalidInputError

# RRT-Connect's budget per goal point (s): planning happens outside the stream's lock, but
# the goal waits for it.
TIME_BUDGET = 2.0


def _plan_points(config, rest, points, resuming=False):
    """
    Plan ``collision_free`` from ``rest`` (n,) through ``points`` (N, n).

    Returns ``(trajectory over the node's joints, times it passes the points (N,))``.
    """
    from ..core import plan, PlanRequest

    waypoints = [{'positions': rest}] + [{'positions': p} for p in points]
    request = PlanRequest.create(
        'collision_free', config.joint_names, waypoints, config.limits,
        {'scene': config.scene, 'position_limits': config.position_limits,
         'time_budget': TIME_BUDGET, 'seed': 0})
    trajectory = plan(request)
    return trajectory, np.asarray(trajectory.waypoint_times)[1:]


def plan_joint_around(state, positions, velocities, accelerations, config):
    """
    Plan an untimed joint goal around the obstacles and return the finished plan.

    Its ``waypoint_times`` are the start and the time each goal point is reached.
    """
    if getattr(config, 'scene', None) is None:
        raise InvalidInputError("method 'collision_free' needs obstacles: set scene_file")
    for name, values in (('velocities', velocities), ('accelerations', accelerations)):
        if values is not None and np.any(np.asarray(values) != 0):
            raise InvalidInputError(
                f'goal {name} are given: planning around obstacles goes from rest to rest '
                'through the goal points (give no velocities or accelerations)')
    full, _, times = plan_jobs.plan_from_rest(state, config, _plan_points,
                                              np.atleast_2d(positions), False)
    full.waypoint_times = np.concatenate([[full.start_time], times])
    return full
