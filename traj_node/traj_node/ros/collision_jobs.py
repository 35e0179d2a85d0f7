"""
Joint goals planned around the node's obstacles.

Planned for ``avoid_collisions`` (by method ``collision_free``), or for a ``method`` that
declares it plans around a scene (capability ``needs_scene``), in the planning worker like
every plan (:mod:`.plan_jobs`).

Such a method plans from rest to rest, so a goal that arrives during motion first
gets the jerk-limited stop from the state it starts at, and the path around the obstacles
starts where that stop comes to rest (:func:`.plan_jobs.plan_from_rest`, as for Cartesian
goals). The whole of it, stop included, is then checked against the scene.
"""

from functools import partial

import numpy as np

from . import plan_jobs
from ..core import InvalidInputError

# RRT-Connect's budget per goal point (s): planning happens outside the stream's lock, but
# the goal waits for it.
TIME_BUDGET = 2.0
# The method that plans untimed goals when avoid_collisions is set.
AVOIDING_METHOD = 'collision_free'


def _plan_points(config, rest, points, resuming=False, method=AVOIDING_METHOD):
    """
    Plan with ``method`` from ``rest`` (n,) through ``points`` (N, n) around the scene.

    Returns ``(trajectory over the node's joints, times it passes the points (N,))``.
    """
    from ..core import plan, PlanRequest

    waypoints = [{'positions': rest}] + [{'positions': p} for p in points]
    request = PlanRequest.create(
        method, config.joint_names, waypoints, config.limits,
        {'scene': config.scene, 'position_limits': config.position_limits,
         'time_budget': TIME_BUDGET, 'seed': 0})
    trajectory = plan(request)
    return trajectory, np.asarray(trajectory.waypoint_times)[1:]


def plan_joint_around(state, positions, velocities, accelerations, config,
                      method=AVOIDING_METHOD):
    """
    Plan an untimed joint goal around the obstacles with ``method`` and return the plan.

    Its ``waypoint_times`` are the start and the time each goal point is reached.
    """
    if getattr(config, 'scene', None) is None:
        raise InvalidInputError(f"method '{method}' needs obstacles: set scene_file")
    for name, values in (('velocities', velocities), ('accelerations', accelerations)):
        if values is not None and np.any(np.asarray(values) != 0):
            raise InvalidInputError(
                f'goal {name} are given: planning around obstacles goes from rest to rest '
                'through the goal points (give no velocities or accelerations)')
    full, _, times = plan_jobs.plan_from_rest(state, config, partial(_plan_points, method=method),
                                              np.atleast_2d(positions), False)
    full.waypoint_times = np.concatenate([[full.start_time], times])
    return full
