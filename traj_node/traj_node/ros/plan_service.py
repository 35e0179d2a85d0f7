"""
``~/plan`` (traj_node_interfaces/srv/PlanTrajectory): plan a joint goal without moving.

The request's ``goal`` is read as a ``~/joint_goal`` is (a subset of the joints in any order,
the others holding; all ``time_from_start`` zero lets the planner time it), planned with
``method`` (empty: the node's ``method``, or ``timed_method`` for a timed goal) from
``start`` (empty: where the goal would start, the commanded state, re-synchronised at rest
to fresh joint_states within ``max_resync_distance`` and refused beyond it, as the goal would
be; else its positions, and velocities/accelerations when given, for the joints it names,
the others from that state). The response carries
the plan's knots with positions, velocities and accelerations, exact as
``~/joint_trajectory`` publishes them, and its duration; ``success`` false with the reason
(the field and the rule) otherwise.

Planning runs in a worker process of its own (started at the first request), so that a
large plan neither holds the interpreter lock the stream needs nor waits for the goals'
planner; the robot never moves and the call never waits for a motion.
"""

import threading

import numpy as np

from .conversions import joint_goal_from_msg, trajectory_to_msg
from .goal_runner import _plan_joint_job
from .plan_executor import ProcessExecutor
from ..core import InvalidInputError, State, TrajectoryError


class PlanService:
    """The ``~/plan`` service on ``node`` (a TrajNode)."""

    def __init__(self, node, service_type, callback_group):
        self.node = node
        self._executor = None
        self._lock = threading.Lock()
        self.service = node.create_service(service_type, '~/plan', self._on_plan,
                                           callback_group=callback_group)

    def _worker(self):
        with self._lock:
            if self._executor is None:
                self._executor = ProcessExecutor().start()
            return self._executor

    def _on_plan(self, request, response):
        try:
            trajectory = self.plan(request)
        except TrajectoryError as error:
            response.success, response.message = False, str(error)
            return response
        except Exception as error:  # a bug must not take the node down: say what happened
            response.success = False
            response.message = f'internal error: {type(error).__name__}: {error}'
            return response
        config = self.node.config
        response.success = True
        response.trajectory = trajectory_to_msg(trajectory, 0.0, 0.0, config.period_s)
        response.duration = float(trajectory.duration)
        response.message = (f'planned {len(trajectory.joint_names)} joints over '
                            f'{trajectory.duration:.6g} s')
        return response

    def plan(self, request):
        """
        Plan a PlanTrajectory request and return the finished core Trajectory.

        TrajectoryError names the field and the reason.
        """
        config = self.node.config
        goal = joint_goal_from_msg(request.goal, config.max_goal_points)
        state = self._start_state(request.start)
        runner = self.node.runner
        with runner.lock:
            runner.start_time(goal.start_stamp)  # a stamp refused as the goal's would be
            points, times = runner.goal_points(goal, state)
        method = request.method or (config.method if times is None else config.timed_method)
        positions, velocities, accelerations = points
        trajectory, _ = self._worker().run(_plan_joint_job, method, state, positions,
                                           velocities, accelerations, times, config)
        return trajectory

    def _start_state(self, start):
        """
        Return the start state of a request.

        Where a goal sent now would start: the commanded state, at rest re-synchronised to
        fresh joint_states beyond ``min_resync_distance`` (refused beyond
        ``max_resync_distance``, as the goal would be), or the measured / initial one before
        any; with the joints the request's JointState names replaced (their measured gaps do
        not count).
        """
        config = self.node.config
        runner = self.node.runner
        commanded, measured = runner.commanded_and_measured()
        n = len(config.joint_names)
        # At rest a goal starts from fresh joint_states (re-synchronised, or refused beyond
        # max_resync_distance): the plan starts where the goal would, for the joints start
        # does not name.
        resync = None if commanded is None else runner.resync_unnamed(start.name)
        if resync is not None:
            p, v, a = resync, np.zeros(n), np.zeros(n)
        elif commanded is not None:
            p, v, a = commanded.positions, commanded.velocities, commanded.accelerations
        elif measured is not None:
            p, v, a = np.array(measured[0], dtype=float), np.zeros(n), np.zeros(n)
        elif config.initial_positions is not None:
            p, v, a = np.array(config.initial_positions, dtype=float), np.zeros(n), np.zeros(n)
        elif not start.name:
            raise InvalidInputError('start is empty and there is no commanded state yet: give '
                                    'the start state')
        else:
            p, v, a = np.full(n, np.nan), np.zeros(n), np.zeros(n)
        index = {name: j for j, name in enumerate(config.joint_names)}
        names = list(start.name)
        for field, values in (('position', start.position), ('velocity', start.velocity)):
            if len(values) not in (0, len(names)):
                raise InvalidInputError(f'start.{field} has {len(values)} values: expected '
                                        f'{len(names)} (one per start.name entry) or none')
        if names and len(start.position) == 0:
            raise InvalidInputError('start.position is empty: give the start positions of '
                                    'the joints start.name lists')
        for k, name in enumerate(names):
            if name not in index:
                raise InvalidInputError(
                    f"start.name[{k}] '{name}' is not a joint of this node (known: "
                    f"{', '.join(config.joint_names)})")
            if names.count(name) > 1:
                raise InvalidInputError(f"start.name has '{name}' twice: names must be unique")
            j = index[name]
            p[j] = start.position[k]
            v[j] = start.velocity[k] if len(start.velocity) else 0.0
            a[j] = 0.0
        for field, values in (('position', p), ('velocity', v)):
            if not np.isfinite(values).all():
                j = int(np.argmax(~np.isfinite(values)))
                raise InvalidInputError(
                    f"start.{field} of joint '{config.joint_names[j]}' is {values[j]}: must be "
                    'finite (name every joint when there is no commanded state)')
        return State(p, v, a)

    def destroy(self):
        with self._lock:
            if self._executor is not None:
                self._executor.close()
                self._executor = None
