"""
The plans the goal runner hands to its executor (:mod:`.plan_executor`).

They are module-level functions of plain data, so that they run the same in the node's
process or in a worker.

Each returns what will really be played: a plan that ends moving gets its jerk-limited stop
appended, and the whole of it is checked against the joints' position limits.
"""

import dataclasses

import numpy as np

from ..core import (check_limits, get_method, InvalidInputError, plan, PlanRequest, State,
                    Trajectory)

_stoppers = {}


def _stopper(config):
    """
    Return an OnlineGenerator for ``config``'s joints and limits, used only for its stops.

    Its ruckig problems are built once per configuration and process.
    """
    from ..core import OnlineGenerator  # lazily: the node module loads without ruckig

    limits = config.limits
    key = (tuple(config.joint_names), config.period_s) + tuple(
        None if value is None else np.asarray(value).tobytes() for value in (
            limits.max_velocity, limits.max_acceleration, limits.max_jerk,
            limits.min_velocity, limits.min_acceleration))
    stopper = _stoppers.get(key)
    if stopper is None:
        _stoppers.clear()
        stopper = _stoppers[key] = OnlineGenerator(
            config.joint_names, limits, config.period_s, np.zeros(len(config.joint_names)))
    return stopper


def finish(trajectory, config):
    """
    Return ``trajectory`` as it will be played.

    That is at rest at its end, within the position limits, and clear of the obstacles when
    the node has a scene.
    """
    trajectory = _stopper(config).ending_at_rest(trajectory)
    check_limits(trajectory, config.limits.positions_only())
    check_scene(trajectory, config)
    return trajectory


def check_scene(trajectory, config):
    """
    Reject a plan that collides with ``config.scene``.

    The CollisionError names the time, the link and the obstacle; see :mod:`.obstacles`.
    """
    scene = getattr(config, 'scene', None)
    if scene is not None:
        from ..collision import check_collisions

        check_collisions(trajectory, scene)


def plan_joint(method, state, positions, velocities, accelerations, times, config):
    """
    Plan with the core from ``state`` through a goal's points (N, n) (local time 0), finished.

    ``times`` (N,) after the start, or None for ``method`` to time the goal. A timed goal
    passes its waypoints with the goal's velocities when it gives them, else with
    continuous velocities, by the options the method declares for that
    (``MethodOptions.for_via_velocities``).
    """
    timed = times is not None
    around = get_method(method).capabilities.needs_scene
    if not timed and (getattr(config, 'avoid_collisions', False) or around):
        from .collision_jobs import AVOIDING_METHOD, plan_joint_around  # around the obstacles

        return plan_joint_around(state, positions, velocities, accelerations, config,
                                 method if around else AVOIDING_METHOD)
    waypoints = [{'positions': state.positions, 'velocities': state.velocities,
                  'accelerations': state.accelerations, 'time': 0.0 if timed else None}]
    for k in range(len(positions)):
        waypoints.append({
            'positions': positions[k],
            'velocities': None if velocities is None else velocities[k],
            'accelerations': None if accelerations is None else accelerations[k],
            'time': float(times[k]) if timed else None,
        })
    options = {}
    if timed:
        options = get_method(method).options.for_via_velocities(velocities is not None)
    request = PlanRequest.create(method, config.joint_names, waypoints, config.limits, options)
    trajectory = plan(request, stretch=timed and config.scale_infeasible_timing)
    return finish(trajectory, config)


def warm_up(config):
    """
    Plan one small joint goal with ``config`` and drop it: a planning worker's warm-up.

    A fresh worker's first plan otherwise pays for what every later one finds ready:
    ruckig's problem objects for these joints and limits, and the stopper that
    :func:`finish` builds (a few milliseconds, against a fraction of one for the same plan
    afterwards). The goal moves every joint 1 mrad (at most a quarter of its range) from the
    middle of its position range (from 0 where a bound is infinite) with the node's method.
    A failure is the worker's to ignore: the first real plan raises it again if it matters.
    It never plans around obstacles (a search costs far more than it warms up): with
    ``avoid_collisions``, a scene, or a method that needs one, it plans with ``ruckig`` and no
    scene, and imports OMPL (when installed) instead. A cancel interrupts a plan at its next
    bytecode, except inside an import (an extension's init cannot unwind), which the first
    search would otherwise run.
    """
    method = config.method
    around = get_method(method).capabilities.needs_scene
    if around or getattr(config, 'avoid_collisions', False) or getattr(config, 'scene', None):
        from ..collision.cspace import require_ompl

        try:
            require_ompl()
        except InvalidInputError:  # not installed: the first search says so; warm up the rest
            pass
    if around:
        method = 'ruckig'
    config = dataclasses.replace(config, method=method, avoid_collisions=False, scene=None)
    lower, upper = config.position_limits.T  # +-inf where unbounded
    finite = np.isfinite(lower) & np.isfinite(upper)
    lower, upper = np.where(finite, lower, 0.0), np.where(finite, upper, 0.0)
    start = 0.5 * (lower + upper)
    offset = np.where(finite, np.minimum(1e-3, 0.25 * (upper - lower)), 1e-3)
    zeros = np.zeros(len(config.joint_names))
    plan_joint(config.method, State(start, zeros, zeros), (start + offset)[None, :], None,
               None, None, config)


def plan_from_rest(state, config, plan_poses, poses, resuming):
    """
    Plan a motion that must begin at rest (Cartesian goals), finished, with its waypoints.

    When ``state`` moves, the jerk-limited stop from it comes first and the path starts where
    it comes to rest. ``plan_poses(config, rest, poses, resuming)`` gets those (n,) joint
    positions and returns ``(trajectory over a subset of the joints starting at rest there,
    pose_times (M,) or None)`` (:func:`plan_cartesian_poses` in the node).
    Returns ``(trajectory, waypoint_positions (M, n), waypoint_times (M,))`` on the
    trajectory's clock: at the pose times, or its end when there are none.
    """
    moving = max(np.abs(state.velocities).max(), np.abs(state.accelerations).max())
    stop = _stopper(config).stopping_trajectory(state) if moving > 1e-9 else None
    rest = (stop.at_time(stop.end_time)[0] if stop is not None
            else np.asarray(state.positions, dtype=float))
    path, pose_times = plan_poses(config, rest.copy(), poses, resuming)
    full = expand_trajectory(path, config.joint_names, rest)
    full = full.shifted(-full.start_time)
    if stop is not None:
        full = Trajectory.concatenate([stop, full.shifted(stop.end_time)], method=full.method)
    full = finish(full, config)
    if pose_times is None:
        times = np.array([full.end_time])
    else:
        # On the clock of ``full``: the path starts where the stop (if any) ends.
        times = (np.asarray(pose_times, dtype=float) - path.start_time
                 + (stop.end_time if stop is not None else 0.0))
    return full, np.atleast_2d(full(times)), times


def expand_trajectory(trajectory, joint_names, hold_positions):
    """
    Return ``trajectory`` over a subset of ``joint_names`` as one over all of them.

    The joints it does not name hold ``hold_positions`` (n,) (constant polynomials).
    """
    index = {name: j for j, name in enumerate(trajectory.joint_names)}
    unknown = [name for name in trajectory.joint_names if name not in joint_names]
    if unknown:
        raise InvalidInputError(
            f"trajectory joint '{unknown[0]}' is not a joint of this node "
            f"(known: {', '.join(joint_names)})"
        )
    source = trajectory.coefficients
    coefficients = np.zeros((source.shape[0], len(joint_names), source.shape[2]))
    for j, name in enumerate(joint_names):
        if name in index:
            coefficients[:, j, :] = source[:, index[name], :]
        else:
            coefficients[:, j, 0] = hold_positions[j]
    return Trajectory(trajectory.breaks, coefficients, joint_names, method=trajectory.method,
                      waypoint_times=trajectory.waypoint_times)


def plan_cartesian_poses(config, start_positions, poses, resuming=False):
    """
    Plan the LIN sequence through ``poses`` from a standing pose at ``start_positions`` (n,).

    The sequence is planned with ``config`` (blend radius, limits, time law); returns
    ``(trajectory over the chain's joints, pose_times)``. ``resuming``: re-planning a paused
    goal from where it came to rest (:func:`traj_node.cartesian.goal.plan_cartesian_goal`).
    """
    from ..cartesian.goal import plan_cartesian_goal  # lazily: only Cartesian users pay

    chain, columns, subset = _chain_and_limits(config)
    result = plan_cartesian_goal(
        chain, np.asarray(start_positions)[columns], poses,
        cartesian_limits=config.cartesian_limits, joint_limits=subset,
        period_s=config.period_s, blend_radius=config.blend_radius,
        time_law=config.cartesian_time_law,
        scale_infeasible_timing=config.scale_infeasible_timing, resuming=resuming)
    return result.trajectory, result.pose_times


def plan_cartesian_segments(config, start_positions, segments, resuming=False, *,
                            time_law=None, velocity_scaling=1.0, acceleration_scaling=1.0):
    """
    Plan through line/circle ``segments`` like :func:`plan_cartesian_poses` through poses.

    ``segments`` are the specs of :func:`traj_node.cartesian.goal.build_paths`, each with its
    own blend radius; the plan uses ``time_law`` (None: ``config.cartesian_time_law``) and the
    Cartesian limits scaled (:func:`scaled_cartesian_limits`). Returns ``(trajectory over the
    chain's joints, pose_times (one per segment))``. ``resuming``:
    :func:`traj_node.cartesian.goal.plan_cartesian_segments`. Bind the keywords with
    functools.partial to get a ``plan_poses`` that pickles.
    """
    from ..cartesian.goal import plan_cartesian_segments as plan

    chain, columns, subset = _chain_and_limits(config)
    result = plan(
        chain, np.asarray(start_positions)[columns], list(segments),
        cartesian_limits=scaled_cartesian_limits(config.cartesian_limits, velocity_scaling,
                                                 acceleration_scaling),
        joint_limits=subset, period_s=config.period_s,
        time_law=time_law or config.cartesian_time_law,
        scale_infeasible_timing=config.scale_infeasible_timing, resuming=resuming)
    return result.trajectory, result.pose_times


def scaled_cartesian_limits(limits, velocity_scaling, acceleration_scaling):
    """
    Return ``limits`` (the node's Cartesian limits) scaled.

    The velocities are multiplied by ``velocity_scaling`` and the accelerations (and jerks)
    by ``acceleration_scaling``.
    """
    scaled = {}
    for name, value in limits.items():
        factor = velocity_scaling if name.endswith('_velocity') else acceleration_scaling
        scaled[name] = None if value is None else float(value) * factor
    return scaled


def _chain_and_limits(config):
    """
    Return the chain, its joints' columns and the joint limits over them.

    The columns are those among the node's joints; the limits are the node's joint limits.
    """
    chain = kinematic_chain(config)
    columns = [config.joint_names.index(name) for name in chain.joint_names]
    return chain, columns, config.limits.subset(columns)


_chains = {}


def kinematic_chain(config):
    """
    Return the KinematicChain base_link -> tip_link of ``config.robot_description``.

    The chain is parsed once per process and model. Raises InvalidInputError when a chain
    joint is not a node joint.
    """
    from ..cartesian.robot_model import RobotModel

    key = (config.robot_description, config.base_link, config.tip_link)
    chain = _chains.get(key)
    if chain is None:
        model = RobotModel.from_urdf(config.robot_description, 'robot_description')
        chain = model.chain(config.base_link, config.tip_link)
        missing = [name for name in chain.joint_names if name not in config.joint_names]
        if missing:
            raise InvalidInputError(
                f"chain joint '{missing[0]}' ({config.base_link} -> {config.tip_link}) is "
                'not in joint_names')
        _chains.clear()
        _chains[key] = chain
    return chain
