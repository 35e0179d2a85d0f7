"""The goal lifecycle behind the node: plan from the commanded state, play, pause, stop.

Pure Python (no rclpy, no messages) so that it is testable on its own; the node converts
messages to :class:`JointGoal` and publishes the :class:`GoalStatus` events it emits.

One lock guards the online generator: goal callbacks (executor thread) and :meth:`step`
(streaming thread) both take it, each only briefly. Planning happens OUTSIDE the lock, so a
slow plan never stalls the setpoint stream: while moving, the runner picks a switch time a
little ahead (``lead``: a few control periods, more when recent plans were slow), plans from
the state the generator will command then (:meth:`OnlineGenerator.state_at`) and splices the
plan in at that time, so position, velocity and acceleration stay continuous. A plan that comes
back after its switch time is re-planned with twice the lead; another change of what the
generator plays meanwhile (the ``epoch`` changes) makes the runner plan again from the new
state.

Plans run one at a time (a second lock, held only by planners, serialises goals and resumes
whatever thread they come from), while :meth:`GoalRunner.stop` and :meth:`GoalRunner.pause`
never wait for one: a stop or pause that lands while a goal is being planned (or waits to be)
CANCELS it. The goal is reported ``stopped`` at once (by the stop or pause: its only status)
and is never started; a resume being planned is dropped, and a pause leaves its goal paused.
A planning is decided (started, cancelled or failed) and leaves the planner's hands in one
lock section, so a stop or pause after a goal started meets it running, never as a plan.
Stop and pause emit their statuses under the lock, like the stream and an acceptance, so the
statuses are published in the order their transitions happened.

Goal states, each emitted once as a :class:`GoalStatus`: ``accepted`` (with the planned
duration) or ``rejected`` (with the reason); then ``executing``; then ``succeeded``,
``preempted`` (a newer goal took over), ``stopped`` (~/stop), ``paused`` / ``resumed``.
A goal spliced in at a later switch time waits in ``queued``; the running goal is reported
preempted at the switch (by :meth:`step`) if it is still running then, else it succeeds. A
pause before the switch pauses the queued goal (the running one is reported preempted), so a
resume drives the newer goal.
"""

import threading
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..core.errors import InfeasibleError, InvalidInputError, TrajectoryError
from ..core.limits import extrema
from ..core.planner import plan
from ..core.request import PlanRequest
from ..core.trajectory import Trajectory

OK, WARN, ERROR = 0, 1, 2
POSITION_TOLERANCE = 1e-9
# Planning attempts before a goal is rejected as "planning too slow" (the lead doubles each).
MAX_PLAN_ATTEMPTS = 5
# Switch-time lead: at least this many control periods, and this multiple of recent plan times.
MIN_LEAD_PERIODS = 2
LEAD_PLAN_TIME_FACTOR = 2.0
# joint_states older than this are not used as a start state (a stale message would make the
# commanded stream jump); the commanded state is kept instead.
JOINT_STATES_FRESH_S = 0.5
# A header stamp further ahead than this is rejected (a stamp in the wrong clock or units).
MAX_START_DELAY_S = 3600.0


@dataclass(frozen=True)
class JointGoal:
    """A joint-space goal as the message gave it (validated shapes, finite values).

    ``joint_names`` (m,) a subset of the node's joints in any order; ``positions`` (N, m);
    ``velocities``/``accelerations`` (N, m) or None; ``times`` (N,) seconds after the start,
    strictly increasing and > 0, or None when the planner is to time the goal;
    ``start_stamp`` ROS time (s) to start at, or None for now.
    """

    joint_names: tuple
    positions: np.ndarray
    velocities: np.ndarray = None
    accelerations: np.ndarray = None
    times: np.ndarray = None
    start_stamp: float = None


@dataclass(frozen=True)
class GoalStatus:
    """One event of a goal's life (see the module docstring for the states)."""

    goal_id: str
    state: str
    level: int = OK
    duration: float = None
    reason: str = ""

    @property
    def message(self):
        return f"{self.state}: {self.reason}" if self.reason else self.state


@dataclass(frozen=True)
class _Waypoints:
    """A goal's waypoints over every joint, as a resume re-plans them: ``positions`` (N, n);
    ``velocities``/``accelerations`` (N, n) as the goal gave them, or None; ``timed``: the
    goal carried times (a resume keeps its timing, see :meth:`GoalRunner.resume`). A
    Cartesian goal's are its N ``poses`` (the joint positions: where the plan reaches them)
    and the ``plan_poses`` callable that planned them (see
    :meth:`GoalRunner.submit_cartesian_goal`)."""

    positions: np.ndarray
    velocities: np.ndarray = None
    accelerations: np.ndarray = None
    timed: bool = False
    poses: tuple = None
    plan_poses: object = None

    def from_index(self, k):
        """The waypoints from index ``k`` on."""
        def rows(values):
            return None if values is None else values[k:]

        return _Waypoints(self.positions[k:], rows(self.velocities), rows(self.accelerations),
                          self.timed, rows(self.poses), self.plan_poses)


class _PausedGoal(NamedTuple):
    """What a resume re-plans: the waypoints not yet passed (M rows, with the goal's given
    velocities/accelerations there or None) and, for a timed goal, their times (M,) after the
    resume's start (None: the planner times them)."""

    goal_id: str
    positions: np.ndarray        # (M, n)
    kind: str                    # "joint" or "cartesian"
    velocities: np.ndarray = None
    accelerations: np.ndarray = None
    times: np.ndarray = None
    poses: tuple = None          # a Cartesian goal's M remaining poses
    plan_poses: object = None    # and its planner (GoalRunner.submit_cartesian_goal)


@dataclass
class _ActiveGoal:
    goal_id: str
    start_time: float        # generator clock, s
    end_time: float
    waypoints: _Waypoints    # N full-joint waypoints of the goal
    waypoint_times: np.ndarray  # (N,) generator clock time each waypoint is passed
    executing: bool = False
    kind: str = "joint"      # "joint" or "cartesian"


@dataclass
class _Planning:
    """A goal in the planner's hands (planned outside the lock, or waiting for the plan before
    it); ``cancelled`` is set, under the lock, by a stop or pause that lands meanwhile: the
    status the planner returns instead of starting it."""

    goal_id: str
    outcome: str             # "accepted", or "resumed" for a paused goal being re-planned
    cancelled: GoalStatus = None


class GoalRunner:
    """Owns the :class:`~traj_node.core.online.OnlineGenerator` and the goal lifecycle.

    :param config: a :class:`~traj_node.ros.parameters.NodeConfig`.
    :param emit: called with every :class:`GoalStatus` (from either thread).
    :param ros_now: returns the ROS time (s); maps header stamps onto a new generator's clock
        before its first step (without it, the first step does).
    """

    def __init__(self, config, emit, ros_now=None):
        self.lock = threading.Lock()
        self.emit = emit
        self.ros_now = ros_now
        self.config = config
        self.generator = None
        self.measured_positions = None   # (n,) last joint_states, in config joint order
        self.measured_at = None          # time.monotonic() when they arrived
        self.clock_offset = 0.0          # ROS time - generator time, s (updated every step)
        self.active = None
        self.paused = None               # a _PausedGoal (goal_id, remaining, kind, ...)
        self._goal_count = 0
        self.last_trajectory = None      # the latest plan (generator clock), for publishing
        self.queued = None               # a goal spliced in at a future switch time
        self._preempted = []             # ids of the goals the last accepted one replaced
        self._epoch = 0                  # bumped by every change of what the generator plays
        self._plan_time_s = 0.0          # recent planning time (decaying maximum), s
        self._planning_lock = threading.Lock()  # held by the one plan in progress, never by
        # stop/pause/step; it is always taken before self.lock, never while holding it
        self._plans = []                 # the _Planning of every goal in the planner's hands
        self._resuming = False           # a resume is waiting for or in planning
        self._closed = False             # close(): shutting down, no new motion
        if config.initial_positions is not None:
            self._new_generator(config.initial_positions)

    # -- configuration and state ------------------------------------------------------------
    def _new_generator(self, positions):
        from ..core.online import OnlineGenerator  # lazily: the node module loads without ruckig

        generator = OnlineGenerator(self.config.joint_names, self.config.limits,
                                    self.config.period_s, np.asarray(positions, dtype=float))
        if self.generator is not None:
            # Keep the mapping ROS time <-> generator time monotonic across generators.
            self.clock_offset += self.generator.time - generator.time
        elif self.ros_now is not None:
            self.clock_offset = self.ros_now()  # the first generator's clock starts now
        self.generator = generator
        self._epoch += 1

    def reconfigure(self, config):
        """New limits and methods apply at once to what is planned next (goals, stops, pauses);
        the motion in progress keeps its plan."""
        with self.lock:
            self.config = config
            if self.generator is not None:
                self.generator.set_limits(config.limits)

    def update_measured(self, names, positions):
        """Remember measured positions (a JointState's names/positions; extra joints ignored)."""
        index = {name: i for i, name in enumerate(names)}
        if len(positions) != len(names) or any(n not in index for n in self.config.joint_names):
            return
        measured = np.array([positions[index[n]] for n in self.config.joint_names], dtype=float)
        if np.isfinite(measured).all():
            with self.lock:
                self.measured_positions = measured
                self.measured_at = time.monotonic()

    def next_goal_id(self):
        with self.lock:
            self._goal_count += 1
            return str(self._goal_count)

    @property
    def moving(self):
        return self.generator is not None and self.generator.working

    def _start_state(self):
        """The commanded state; at rest re-synchronised to fresh joint_states (the robot's
        measured position is where a new motion really starts; a stale one is ignored)."""
        if not self.moving and self.measured_positions is not None and (
                time.monotonic() - self.measured_at <= JOINT_STATES_FRESH_S):
            self._new_generator(self.measured_positions)
        if self.generator is None:
            topic = self.config.joint_states_topic
            heard = ("nothing received" if self.measured_positions is None else
                     f"the last message is {time.monotonic() - self.measured_at:.3g} s old "
                     f"(at most {JOINT_STATES_FRESH_S:g} s)")
            raise InvalidInputError(
                f"no start state: {heard} on '{topic}' and initial_positions is not set")
        return self.generator.state

    # -- goals ------------------------------------------------------------------------------
    def submit_joint_goal(self, goal, goal_id=None):
        """Plan and start ``goal``; emits accepted (and preempted for the previous goal) or
        rejected. Never raises for a bad goal. Returns the emitted status."""
        goal_id = goal_id or self.next_goal_id()
        return self._submit(goal_id, lambda: self._start_joint_goal(goal, goal_id, "accepted"))

    def _submit(self, goal_id, start):
        """``start()``'s status, or a rejected status (emitted here) when it raises."""
        try:
            return start()
        except TrajectoryError as error:
            status = GoalStatus(goal_id, "rejected", ERROR, reason=str(error))
        except Exception as error:  # a bug must not take the node down; say what happened
            status = GoalStatus(goal_id, "rejected", ERROR,
                                reason=f"internal error: {type(error).__name__}: {error}")
        self.emit(status)
        return status

    def _start_joint_goal(self, goal, goal_id, outcome):
        """A joint goal through :meth:`_plan_outside_lock`: its points over every joint are
        checked under the lock, the core plans it outside."""
        def prepare(state):
            points = self._full_points(goal, state.positions)
            return self._start_time(goal.start_stamp), points

        def build(state, config, generator, points):
            positions, velocities, accelerations = points
            method = config.method if goal.times is None else config.timed_method
            trajectory = self._plan(method, state, positions, velocities, accelerations,
                                    goal.times, config)
            waypoints = _Waypoints(positions, velocities, accelerations,
                                   timed=goal.times is not None)
            return trajectory, waypoints, trajectory.waypoint_times[1:]

        return self._plan_outside_lock(goal_id, prepare, build, outcome)

    def _plan_outside_lock(self, goal_id, prepare, build, outcome, kind="joint"):
        """Plan outside the lock, splice in under it (see the module docstring).

        ``prepare(state)`` runs under the lock with the commanded state and returns
        ``(start_time or None, payload)``; ``build(state, config, generator, payload)`` runs
        outside it from the state the motion will start from and returns ``(trajectory,
        waypoints (a _Waypoints of N), waypoint_times (N,) on the trajectory's clock)``.
        ``outcome`` is the status on success ("accepted", or "resumed" when re-planning a
        paused goal). Raises TrajectoryError for a goal that cannot run. A stop or pause while
        it plans cancels it: the status they set (already emitted by them) is returned,
        nothing is started.

        The planning leaves ``self._plans`` in the same lock section that decides its outcome
        (started, cancelled, or failed): a stop or pause is served either before it (and
        cancels it) or after it (and meets the started goal, or none), never in between.
        """
        planning = _Planning(goal_id, outcome)
        with self.lock:
            if self._closed:
                raise InvalidInputError("the node is shutting down: no new motion starts")
            self._plans.append(planning)  # a stop or pause from now on cancels it
        try:
            with self._planning_lock:
                return self._plan_and_splice(planning, prepare, build, kind)
        except BaseException as error:
            with self.lock:
                if planning in self._plans:  # not yet decided under the lock: it failed
                    self._plans.remove(planning)
                cancelled = planning.cancelled
            if cancelled is not None and isinstance(error, Exception):
                return cancelled  # a failed plan of a cancelled goal: it is stopped already
            raise

    def _plan_and_splice(self, planning, prepare, build, kind):
        """The attempts of :meth:`_plan_outside_lock` (its planning lock held)."""
        goal_id, outcome = planning.goal_id, planning.outcome
        lead = None
        for _ in range(MAX_PLAN_ATTEMPTS):
            with self.lock:
                if planning.cancelled is not None:
                    self._plans.remove(planning)
                    return planning.cancelled
                if outcome == "resumed" and (self.paused is None or self.paused[0] != goal_id):
                    # It waited for another plan (a goal) that took over, or a stop came.
                    raise InvalidInputError(f"goal {goal_id} is no longer paused")
                state = self._start_state()
                start_time, payload = prepare(state)
                if lead is None:
                    lead = max(MIN_LEAD_PERIODS * self.config.period_s,
                               LEAD_PLAN_TIME_FACTOR * self._plan_time_s)
                switch_time = None
                if self.moving:
                    # The running motion goes on until the switch: the goal's own start time
                    # when it is later than the planning lead (as a joint_trajectory_controller
                    # keeps its trajectory until a future-stamped one begins), else now + lead.
                    switch_time = self.generator.time + lead
                    if start_time is not None and start_time > switch_time:
                        switch_time = start_time
                    state = self.generator.state_at(switch_time)
                epoch, config, generator = self._epoch, self.config, self.generator
            began = time.perf_counter()
            trajectory, waypoints, waypoint_times = build(state, config, generator, payload)
            # What will really be played: a plan ending in motion gets its stop appended here
            # (follow/splice then find it at rest), and that brake must stay within the
            # position limits too.
            trajectory = generator.ending_at_rest(trajectory)
            self._check_positions(trajectory, config)
            elapsed = time.perf_counter() - began
            with self.lock:
                # A decaying maximum: one slow plan raises the lead, fast ones lower it again.
                self._plan_time_s = max(elapsed, 0.9 * self._plan_time_s)
                if planning.cancelled is not None:
                    self._plans.remove(planning)
                    return planning.cancelled  # a stop or pause came in: never start it
                if epoch != self._epoch:
                    continue  # the generator changed meanwhile (a new generator): plan again
                if switch_time is None:
                    if start_time is not None and start_time <= self.generator.time + 1e-12:
                        start_time = None  # the stamp passed while planning: start now
                    self.generator.follow(trajectory, start_time)
                    played = self.generator.trajectory
                elif switch_time <= self.generator.time + 1e-12:
                    lead *= 2  # the plan came back too late for its switch time
                    continue
                else:
                    played = self.generator.splice(trajectory, switch_time)
                # The plan runs on the generator clock now; its waypoints shift with it.
                times = np.asarray(waypoint_times) + (played.start_time - trajectory.start_time)
                status = self._activate(goal_id, played, waypoints, times, outcome, kind,
                                        switch_time)
                # Started: no longer the planner's. A stop or pause after this section meets
                # the running goal, not a planning to cancel (it must not report it "not
                # started").
                self._plans.remove(planning)
                # Under the lock, so that the stream's "executing" cannot overtake "accepted"
                # (nor a stop's "stopped" come before it).
                self._emit_accepted(status)
                return status
        raise InfeasibleError(
            f"planning did not keep up with the motion: {MAX_PLAN_ATTEMPTS} plans each came "
            f"back after their switch time (last lead {lead:.3f} s)")

    def _cancel_plans(self, service):
        """Under the lock: cancel every goal in the planner's hands (each once) for ``service``
        ("stop" or "pause"); their statuses. A resume cancelled by a pause is ``paused`` (its
        goal stays paused: not to be reported again), every other one ``stopped``."""
        cancelled = []
        for planning in self._plans:
            if planning.cancelled is not None:
                continue
            if planning.outcome != "resumed":
                planning.cancelled = GoalStatus(
                    planning.goal_id, "stopped", WARN,
                    reason=f"{service} requested while it was being planned: not started")
            else:
                planning.cancelled = GoalStatus(
                    planning.goal_id, "paused" if service == "pause" else "stopped",
                    OK if service == "pause" else WARN,
                    reason=f"{service} requested while its resume was being planned")
            cancelled.append(planning.cancelled)
        return cancelled

    def reject(self, reason, goal_id=None):
        """Emit a rejected status for a goal that never reached planning (bad message)."""
        status = GoalStatus(goal_id or self.next_goal_id(), "rejected", ERROR, reason=reason)
        self.emit(status)
        return status

    def _full_points(self, goal, start_positions):
        """(N, n) positions/velocities/accelerations over every joint; others hold."""
        names = self.config.joint_names
        index = {name: i for i, name in enumerate(names)}
        seen = set()
        for j, name in enumerate(goal.joint_names):
            if name not in index:
                raise InvalidInputError(
                    f"joint_names[{j}] '{name}' is not a joint of this node (known: "
                    f"{', '.join(names)})"
                )
            if name in seen:
                raise InvalidInputError(f"joint_names has '{name}' twice: names must be unique")
            seen.add(name)
        count = len(goal.positions)
        if count == 0:
            raise InvalidInputError("points is empty: a goal needs at least one point")
        if count > self.config.max_goal_points:
            raise InvalidInputError(
                f"points has {count} points: at most max_goal_points = "
                f"{self.config.max_goal_points}"
            )
        columns = [index[name] for name in goal.joint_names]
        positions = np.tile(start_positions, (count, 1))
        positions[:, columns] = goal.positions
        lower, upper = self.config.position_limits.T
        outside = ((positions < lower - POSITION_TOLERANCE)
                   | (positions > upper + POSITION_TOLERANCE))
        if outside.any():
            k, j = np.argwhere(outside)[0]
            raise InvalidInputError(
                f"points[{k}] position of joint '{names[j]}' is {positions[k, j]:.6g}: beyond "
                f"its position limits [{lower[j]:.6g}, {upper[j]:.6g}]"
            )

        def full(values):
            if values is None:
                return None
            result = np.zeros((count, len(names)))
            result[:, columns] = values
            return result

        return positions, full(goal.velocities), full(goal.accelerations)

    def _start_time(self, stamp):
        """Generator-clock start time for a header stamp in the future, else None (now)."""
        if not stamp:
            return None
        start = stamp - self.clock_offset
        if start <= self.generator.time + self.config.period_s:
            return None
        if start - self.generator.time > MAX_START_DELAY_S:
            raise InvalidInputError(
                f"header.stamp is {start - self.generator.time:.6g} s in the future: at most "
                f"{MAX_START_DELAY_S:g} s (a stamp in another clock?)")
        return start

    def _plan(self, method, state, positions, velocities, accelerations, times, config):
        """Core plan from ``state`` through the goal's points (local time 0)."""
        timed = times is not None
        waypoints = [{"positions": state.positions, "velocities": state.velocities,
                      "accelerations": state.accelerations, "time": 0.0 if timed else None}]
        for k in range(len(positions)):
            waypoints.append({
                "positions": positions[k],
                "velocities": None if velocities is None else velocities[k],
                "accelerations": None if accelerations is None else accelerations[k],
                "time": float(times[k]) if timed else None,
            })
        options = {}
        if timed and method in ("cubic", "quintic"):
            options["via_velocity"] = "given" if velocities is not None else "continuous"
        request = PlanRequest.create(method, config.joint_names, waypoints, config.limits,
                                     options)
        return plan(request, stretch=timed and config.scale_infeasible_timing)

    def _check_positions(self, trajectory, config=None):
        """Reject a plan that overshoots a joint's position limits between waypoints."""
        lower, upper = (config or self.config).position_limits.T
        if np.isinf(lower).all() and np.isinf(upper).all():
            return
        lows, low_times, highs, high_times = extrema(trajectory, "position")
        for j, name in enumerate(trajectory.joint_names):
            for value, when, limit, beyond in ((lows[j], low_times[j], lower[j],
                                                lows[j] < lower[j]),
                                               (highs[j], high_times[j], upper[j],
                                                highs[j] > upper[j])):
                if beyond and abs(value - limit) > POSITION_TOLERANCE:
                    raise InvalidInputError(
                        f"planned position of joint '{name}' reaches {value:.6g} at "
                        f"t = {when - trajectory.start_time:.3f} s: beyond its position limit "
                        f"{limit:.6g}"
                    )

    def _activate(self, goal_id, trajectory, waypoints, waypoint_times, outcome="accepted",
                  kind="joint", switch_time=None):
        """Make the planned goal the active one (now), or the queued one (``switch_time``: the
        running goal goes on until then and :meth:`step` reports it preempted at the switch,
        or succeeded if it ends first). Replaced goals are reported after this goal's status
        (see :meth:`_emit_accepted`)."""
        self._epoch += 1
        self.last_trajectory = trajectory
        new = _ActiveGoal(goal_id, trajectory.start_time, trajectory.end_time,
                          waypoints, np.asarray(waypoint_times, dtype=float), kind=kind)
        if switch_time is None:
            replaced = self._take_over()
            self.active = new
        else:
            replaced = [goal.goal_id for goal in (self.queued,) if goal is not None]
            if self.paused is not None:
                replaced.append(self.paused[0])
                self.paused = None
            self.queued = new
        # A resumed goal replaces its own paused self: nothing to report as preempted.
        self._preempted = [previous for previous in replaced if previous != goal_id]
        return GoalStatus(goal_id, outcome, OK, duration=trajectory.duration)

    def _emit_accepted(self, status):
        self.emit(status)
        replaced, self._preempted = self._preempted, []
        for previous in replaced if status.state in ("accepted", "resumed") else ():
            self.emit(GoalStatus(previous, "preempted", WARN,
                                 reason=f"goal {status.goal_id} took over"))

    def _take_over(self):
        """The ids of the goals a new motion replaces (running, queued, paused); clears them."""
        replaced = [goal.goal_id for goal in (self.active, self.queued) if goal is not None]
        if self.paused is not None:
            replaced.append(self.paused[0])
        self.active = self.queued = self.paused = None
        return replaced

    def submit_from_rest(self, goal_id, plan_from_rest):
        """Start a motion that must begin at rest (Cartesian goals: the path is planned from a
        standing pose). Never raises for a bad goal; emits and returns its status.

        ``plan_from_rest(positions)`` gets the (n,) joint positions the motion will start from
        and returns a Trajectory over a subset of the joints that starts at rest there; a
        TrajectoryError it raises rejects the goal (its message is the reason) and leaves the
        running motion untouched. While moving, the motion in progress is stopped jerk-limited
        from the state at a switch time (planned and spliced like a joint goal) and the new
        motion starts where that stop comes to rest; at rest it starts at once. A pause holds
        such a motion, but without its poses (:meth:`submit_cartesian_goal`) it cannot resume.
        """
        return self._submit(goal_id, lambda: self._start_from_rest(
            goal_id, lambda rest: (plan_from_rest(rest), None), "accepted"))

    def submit_cartesian_goal(self, goal_id, poses, plan_poses):
        """Start a Cartesian goal through ``poses`` (M) like :meth:`submit_from_rest`, and
        remember its poses so that a pause can resume it through those not yet passed.

        ``plan_poses(positions, poses, resuming)`` plans from the (n,) joint positions (at
        rest) through the poses and returns ``(trajectory, pose_times)``: a Trajectory over a
        subset of the joints starting at rest there, and the (M,) times on its clock at which
        it reaches each pose. ``resuming`` is False for the goal, True for a resume (the
        positions are then where the pause came to rest, near the path:
        :func:`traj_node.cartesian.goal.plan_cartesian_goal`). It must read the current
        configuration (blend radius, limits, time law) each time it is called.
        """
        return self._submit(goal_id, lambda: self._start_cartesian(
            goal_id, tuple(poses), plan_poses, "accepted"))

    def _start_cartesian(self, goal_id, poses, plan_poses, outcome):
        resuming = outcome == "resumed"
        return self._start_from_rest(goal_id, lambda rest: plan_poses(rest, poses, resuming),
                                     outcome, poses, plan_poses)

    def _start_from_rest(self, goal_id, plan_from_rest, outcome, poses=None, plan_poses=None):
        """A motion from rest through :meth:`_plan_outside_lock`. ``plan_from_rest(rest)``
        returns ``(trajectory, pose_times or None)``; its waypoints are the poses (at their
        times), else the motion's end."""
        def build(state, config, generator, _):
            moving = max(np.abs(state.velocities).max(), np.abs(state.accelerations).max())
            stop = generator.stopping_trajectory(state) if moving > 1e-9 else None
            rest = (stop.at_time(stop.end_time)[0] if stop is not None
                    else np.asarray(state.positions, dtype=float))
            path, pose_times = plan_from_rest(rest.copy())
            full = expand_trajectory(path, config.joint_names, rest)
            full = full.shifted(-full.start_time)
            if stop is not None:
                full = Trajectory.concatenate([stop, full.shifted(stop.end_time)],
                                              method=full.method)
            if pose_times is None:
                return full, _Waypoints(full(full.end_time)[None, :]), [full.end_time]
            # On the clock of ``full``: the path starts where the stop (if any) ends.
            times = (np.asarray(pose_times, dtype=float) - path.start_time
                     + (stop.end_time if stop is not None else 0.0))
            return full, _Waypoints(full(times), poses=poses, plan_poses=plan_poses), times

        return self._plan_outside_lock(goal_id, lambda state: (None, None), build, outcome,
                                       kind="cartesian")

    # -- services ---------------------------------------------------------------------------
    def close(self):
        """Shutting down: from now on every goal and resume is refused, the goals being
        planned are cancelled and the motion is stopped (:meth:`stop`). The stream must keep
        running until :attr:`moving` is False for the brake to be played."""
        with self.lock:
            self._closed = True
        return self.stop()

    def stop(self):
        """Jerk-limited stop; the running (or paused, queued) goal is reported ``stopped``, and
        a goal being planned is cancelled (``stopped``, never started). Never waits for a plan.

        The statuses are emitted under the lock (``emit`` only publishes), so that nothing a
        later call reports (a resume, the stream's events) can be published before them.
        """
        with self.lock:
            cancelled = self._cancel_plans("stop")
            replaced = []
            if self.generator is not None:
                replaced = self._take_over()
                self._epoch += 1
                if self.generator.working:
                    self.generator.stop()  # also cancels a motion spliced in for later
            elif not cancelled:
                return False, "nothing to stop: no start state yet"
            planned = [status.goal_id for status in cancelled]
            # A paused goal whose resume was being planned is reported once, as cancelled.
            for previous in replaced:
                if previous not in planned:
                    self.emit(GoalStatus(previous, "stopped", WARN, reason="stop requested"))
            for status in cancelled:
                self.emit(status)
        notes = [f"stopping goal {', '.join(replaced)}"] if replaced else []
        notes += [f"goal {goal_id} was being planned: cancelled" for goal_id in planned
                  if goal_id not in replaced]
        return True, "; ".join(notes) if notes else "at rest: nothing was running"

    def pause(self):
        """Decelerate to rest and remember the waypoints not yet passed (see
        :func:`_paused_goal`). A goal being planned is cancelled (``stopped``, never started);
        a resume being planned is dropped and its goal stays paused (not reported again).
        Never waits for a plan.

        The goal paused is the one the motion was heading for: the running goal, or, when a
        newer goal is queued for its switch time (accepted, not yet started), that newer
        goal, with all its waypoints; the running goal is then reported ``preempted`` (the
        newer one took over; its waypoints are not remembered), and a resume drives the newer
        goal. The statuses are emitted under the lock, like :meth:`stop`'s.
        """
        notes = []
        with self.lock:
            cancelled = self._cancel_plans("pause")
            # The goal the motion was heading for: one queued to take over at a later switch
            # time (accepted: the running goal was going to end there), else the running one.
            goal = self.queued if self.queued is not None else self.active
            if (goal is not None and self.generator is not None and goal is self.active
                    and not (goal.waypoint_times > self.generator.time + 1e-9).any()):
                # Every waypoint is passed: only the stop after a final velocity is left. The
                # goal is done; nothing to resume (a resume would back up to pass it again).
                self.generator.stop()
                self._epoch += 1
                self.active = None
                notes.append(f"goal {goal.goal_id} had passed all its waypoints: stopping")
                self.emit(GoalStatus(goal.goal_id, "succeeded", OK,
                                     duration=goal.end_time - goal.start_time,
                                     reason="paused in its final stop: every waypoint passed"))
            elif goal is not None and self.generator is not None:
                self.paused = _paused_goal(goal, self.generator.time)
                self.generator.stop()  # also cancels the switch to a goal queued for later
                self._epoch += 1
                superseded = self.active if self.active is not goal else None
                self.active = self.queued = None
                notes.append(f"pausing goal {goal.goal_id}")
                if superseded is not None:
                    notes[-1] += f" (queued to take over; goal {superseded.goal_id} preempted)"
                    self.emit(GoalStatus(superseded.goal_id, "preempted", WARN,
                                         reason=f"goal {goal.goal_id} took over (paused before "
                                                "its switch time)"))
                self.emit(GoalStatus(goal.goal_id, "paused", OK,
                                     reason=f"{len(self.paused.positions)} waypoint(s) remain"))
            for status in cancelled:
                if status.state == "stopped":
                    notes.append(f"goal {status.goal_id} was being planned: cancelled")
                    self.emit(status)
                else:
                    notes.append(f"goal {status.goal_id} stays paused: its resume was being "
                                 "planned")
        if not notes:
            return False, "nothing to pause: no goal is running"
        return True, "; ".join(notes)

    def resume(self):
        """Re-plan from the held state through the remembered waypoints (or poses).

        An untimed goal is timed by ``method`` again, through its remaining waypoints with
        the velocities/accelerations it gave there. A timed goal keeps its timing and is
        planned by ``timed_method``: the first remaining waypoint :math:`T_0` after the
        resume's start, then the goal's own intervals between the remaining waypoints, with
        its given velocities/accelerations there (see :func:`_paused_goal` for :math:`T_0`).
        Like any timed goal, a timing that breaks a limit is stretched when
        ``scale_infeasible_timing`` is set, else the resume is refused with the planner's
        reason and the goal stays paused (resume it later, e.g. with scaling on, or stop it).

        A Cartesian goal is planned again by its ``plan_poses`` from the held joint state,
        through the poses not yet passed (those it reaches after the pause's time): a LIN from
        the held tool pose to the first of them, then as before, with the current blend radius,
        limits and time law (:meth:`submit_cartesian_goal`; its time laws are stretched when
        the shorter first LIN would break a joint limit). A remaining path that is unreachable
        or singular refuses the resume with the reason; the goal stays paused.

        Planned like a new goal (outside the lock); reported ``resumed`` under its own id.
        One resume at a time: another while one is planned is refused at once.
        """
        with self.lock:
            if self.paused is None:
                return False, "not paused"
            paused = self.paused
            goal_id, kind = paused.goal_id, paused.kind
            if kind == "cartesian" and paused.plan_poses is None:
                return False, (f"cannot resume goal {goal_id}: a motion from rest without its "
                               "poses is not re-planned; send it again (it starts from here)")
            if self._resuming:
                return False, f"goal {goal_id} is already being resumed"
            self._resuming = True
        try:
            if kind == "cartesian":
                status = self._start_cartesian(goal_id, paused.poses, paused.plan_poses,
                                               "resumed")
            else:
                goal = JointGoal(tuple(self.config.joint_names), paused.positions,
                                 paused.velocities, paused.accelerations, paused.times)
                status = self._start_joint_goal(goal, goal_id, "resumed")
        except TrajectoryError as error:
            return False, f"cannot resume goal {goal_id}: {error}"
        finally:
            with self.lock:
                self._resuming = False
        if status.state != "resumed":  # a stop or pause came in while it was planned
            return False, f"cannot resume goal {goal_id}: {status.reason}"
        return True, f"resumed goal {goal_id} ({status.duration:.3f} s)"

    # -- streaming --------------------------------------------------------------------------
    def step(self, ros_now):
        """One control cycle: the next setpoint (or None before a start state exists).

        ``ros_now``: the ROS time (s) this setpoint is for, to map header stamps onto the
        generator clock. Emits executing/succeeded for the active goal.
        """
        events = []
        with self.lock:
            if self.generator is None:
                # A first generator starts its clock at 0 about now: map stamps from now on.
                self.clock_offset = ros_now
                return None
            setpoint = self.generator.step()
            self.clock_offset = ros_now - setpoint.time
            queued = self.queued
            if queued is not None and setpoint.time >= queued.start_time - 1e-9:
                if self.active is not None:
                    events.append(GoalStatus(self.active.goal_id, "preempted", WARN,
                                             reason=f"goal {queued.goal_id} took over"))
                self.active, self.queued = queued, None
            goal = self.active
            if goal is not None:
                if not goal.executing and setpoint.time >= goal.start_time - 1e-9:
                    goal.executing = True
                    events.append(GoalStatus(goal.goal_id, "executing", OK,
                                             duration=goal.end_time - goal.start_time))
                if setpoint.time >= goal.end_time - 1e-9:
                    self.active = None
                    events.append(GoalStatus(goal.goal_id, "succeeded", OK,
                                             duration=goal.end_time - goal.start_time))
            # Under the lock (rarely: on a state change), so a stop or a new goal handled by
            # the executor meanwhile cannot report its status before this one.
            for event in events:
                self.emit(event)
        return setpoint


def _paused_goal(goal, now):
    """The :class:`_PausedGoal` of ``goal`` (an _ActiveGoal) paused at generator time ``now``.

    The remaining waypoints are those not yet passed (the last one if all were: a pause in
    the final stop) with the velocities/accelerations the goal gave there (timed or not: an
    untimed goal is re-timed by ``method`` through them); a Cartesian goal keeps its poses
    (passed: the plan reached them at or before ``now``) and their planner. A goal queued for
    a later switch time (``now`` before its start) keeps all its waypoints, and for a timed
    one :math:`k_0 = 0`, so :math:`T_0` is its first segment's time. For a timed goal with
    waypoint times :math:`t_k` (generator clock) and first remaining waypoint :math:`k_0`,
    the resume's times are, after its start,

    .. math::

        \\tau_k = t_k - t_{k_0 - 1}, \\quad k \\ge k_0, \\qquad t_{-1} = t_\\text{start},

    i.e. :math:`T_0 = \\tau_{k_0}` is the FULL original duration of the segment the pause
    interrupted, and the original intervals follow (the resume's start is its plan's start:
    now at rest, or its switch time when resumed while still braking). Why the full
    duration: the robot braked to rest close to where it was and restarts that segment from
    rest, so the time the segment was given is the natural budget, and a conservative one:
    more than the part of it left took originally, which a standing start needs. Should even
    that break a limit (a long brake, lowered limits), the plan is stretched or refused like
    any infeasible timing (:meth:`GoalRunner.resume`).
    """
    times = goal.waypoint_times
    ahead = np.flatnonzero(times > now + 1e-9)
    first = int(ahead[0]) if len(ahead) else len(times) - 1
    remaining = goal.waypoints.from_index(first)
    if remaining.poses is not None:  # a Cartesian goal: re-planned through its poses
        return _PausedGoal(goal.goal_id, remaining.positions, goal.kind,
                           poses=remaining.poses, plan_poses=remaining.plan_poses)
    # Its given via velocities/accelerations hold at the waypoints either way.
    velocities, accelerations = remaining.velocities, remaining.accelerations
    if not remaining.timed:  # re-timed by ``method`` through the waypoints
        return _PausedGoal(goal.goal_id, remaining.positions, goal.kind, velocities,
                           accelerations)
    before = times[first - 1] if first > 0 else goal.start_time
    return _PausedGoal(goal.goal_id, remaining.positions, goal.kind, velocities, accelerations,
                       times[first:] - before)


def expand_trajectory(trajectory, joint_names, hold_positions):
    """``trajectory`` over a subset of ``joint_names`` as one over all of them; the joints
    it does not name hold ``hold_positions`` (n,) (constant polynomials)."""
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
