"""
The goal lifecycle behind the node: plan from the commanded state, play, pause, stop.

Pure Python (no rclpy, no messages) so that it is testable on its own; the node converts
messages to :class:`JointGoal` and publishes the :class:`GoalStatus` events it emits.

**One record per goal, one state machine.** Every goal is a :class:`~.goal_state.Goal` whose
state changes only through :func:`~.goal_state.transition` (received, planning, scheduled,
active, paused, resuming, and the final states succeeded, preempted, stopped, rejected,
superseded); the status each change returns is the one published for it, so every goal gets
exactly one first status (accepted, rejected or superseded) and exactly one final status.

**Intake.** :meth:`GoalRunner.enqueue_joint_goal` / :meth:`enqueue_cartesian_goal` only
number the goal and queue it; the planning thread (:meth:`start`) takes every goal queued,
converts them (a malformed one is ``rejected``) and plans the newest valid one. The older
valid ones are ``superseded`` (never planned): under a burst of goals the newest is planned,
and the intake never falls behind.

**Planning off the stream.** One lock guards the online generator: the planner, the services
and :meth:`step` (streaming thread) each take it only briefly. Plans run outside it, in the
runner's executor (:mod:`.plan_executor`): in the node a worker process, so that a long plan
cannot hold the interpreter lock the streaming thread needs. While moving, the runner picks a
switch time a little ahead (``lead``: a few control periods, more when recent plans were
slow), plans from the state the generator will command then (:meth:`OnlineGenerator.state_at`,
which includes the splices already pending) and splices the plan in at that time, so position,
velocity and acceleration stay continuous. A plan that comes back after its switch time is
re-planned with a lead of twice its own planning time (at least twice the lead); another
change of what the generator plays meanwhile (the ``epoch`` changes) makes the runner plan
again from the new state.

Plans run one at a time, while :meth:`GoalRunner.stop` and :meth:`GoalRunner.pause` never wait
for one: a stop or pause that lands while a goal is being planned CANCELS it (the executor
kills the worker's plan) and reports it ``stopped`` (its only status); a resume being planned
is dropped, and a pause leaves its goal paused. A planning is decided (started, cancelled or
failed) in one lock section, so a stop or pause after a goal started meets it running.
Statuses are handed to ``emit`` under the lock, in the order their transitions happened
(the node queues them for a publisher thread, off the streaming path).

A goal spliced in at a later switch time is ``scheduled``; goals scheduled at earlier switch
times still play until it (a newer goal switching before them replaces them: preempted). The
running goal is reported preempted at the switch (by :meth:`step`) if it is still running
then, else it succeeds. A pause before the switch pauses the newest scheduled goal (the others
are preempted), so a resume drives the newer goal.
"""

import collections
from dataclasses import dataclass, fields, KW_ONLY, replace
import threading
import time

import numpy as np

from . import plan_jobs
from .goal_state import ERROR, Goal, GoalEvent, GoalState, GoalStatus, OK, WARN
from .plan_executor import InlineExecutor, PlanCancelled
from ..core import (
    InfeasibleError,
    InvalidInputError,
    POSITION_TOLERANCE,
    State,
    TrajectoryError,
)

__all__ = ['GoalRunner', 'GoalStatus', 'JointGoal', 'OK', 'WARN', 'ERROR']

# Planning attempts before a goal is rejected as "planning too slow" (the lead at least
# doubles each).
MAX_PLAN_ATTEMPTS = 5
# Switch-time lead: at least this many control periods, and this multiple of recent plan times.
MIN_LEAD_PERIODS = 2
LEAD_PLAN_TIME_FACTOR = 2.0
# ... but a first attempt looks at most this far ahead (s): one slow plan (a worker that was
# still starting, a loaded machine) must not push every later switch seconds away. A plan
# that comes back too late is planned again with a lead of twice its planning time.
MAX_FIRST_LEAD_S = 0.25
# joint_states older than this are not used as a start state (a stale message would make the
# commanded stream jump); the commanded state is kept instead.
JOINT_STATES_FRESH_S = 0.5
# Without position limits, a measured position beyond this (rad or m) is not plausible.
MAX_PLAUSIBLE_POSITION = 1e4
# A header stamp further ahead than this is rejected (a stamp in the wrong clock or units).
MAX_START_DELAY_S = 3600.0


@dataclass(frozen=True, eq=False)
class JointGoal(State):
    """
    A joint-space goal as the message gave it (validated shapes, finite values).

    Its N points are a State of N rows over the m ``joint_names`` (a subset of the node's
    joints, in any order): ``positions`` (N, m), ``velocities``/``accelerations`` (N, m) or
    None; ``times`` (N,) seconds after the start, strictly increasing and > 0 (but for a
    first point at 0: the start state, see :func:`without_start_point`), or None when
    the planner is to time the goal; ``start_stamp`` ROS time (s) to start at, or None for
    now.
    """

    velocities: np.ndarray = None
    accelerations: np.ndarray = None
    _: KW_ONLY
    joint_names: tuple
    times: np.ndarray = None
    start_stamp: float = None
    tolerances: object = None  # a .tolerances.Tolerances checked on the measured state, or None


@dataclass(frozen=True, eq=False)
class _Waypoints(State):
    """
    A goal's waypoints over every joint, as a resume re-plans them: a State of N rows.

    ``positions`` (N, n); ``velocities``/``accelerations`` (N, n) as the goal gave them, or
    None; ``timed``: the goal carried times (a resume keeps its timing, see
    :meth:`GoalRunner.resume`). A Cartesian goal's are its N ``poses`` (the joint positions:
    where the plan reaches them) and the ``plan_poses`` callable that planned them (see
    :meth:`GoalRunner.submit_cartesian_goal`).
    """

    velocities: np.ndarray = None
    accelerations: np.ndarray = None
    timed: bool = False
    poses: tuple = None
    plan_poses: object = None

    def from_index(self, k):
        """Return the waypoints from index ``k`` on."""
        def rows(values):
            return None if values is None else values[k:]

        return _Waypoints(self.positions[k:], rows(self.velocities), rows(self.accelerations),
                          self.timed, rows(self.poses), self.plan_poses)


@dataclass(frozen=True, eq=False, kw_only=True)
class _PausedGoal(_Waypoints):
    """
    What a resume re-plans: the waypoints of goal ``goal_id`` not yet passed (M rows).

    Their velocities/accelerations are the goal's given ones there, or None; ``kind`` is
    "joint" or "cartesian" (re-planned through its ``poses`` by ``plan_poses``); ``times``
    (M,), for a timed joint goal, are the waypoints' times after the resume's start (None:
    the planner times them). ``start_stamp`` is the ROS time a joint goal's ``header.stamp``
    asked it to start at, when it was paused before it had started (waiting for its stamp or
    for its switch): the resume starts there too, or at once when that time has passed.
    """

    goal_id: str
    kind: str
    times: np.ndarray = None
    start_stamp: float = None


class GoalRunner:
    """
    Owns the :class:`~traj_node.core.online.OnlineGenerator` and the goal lifecycle.

    :param config: a :class:`~traj_node.ros.parameters.NodeConfig`.
    :param emit: called with every :class:`GoalStatus` (under the runner's lock: it must only
        hand the status on, e.g. to a queue).
    :param ros_now: returns the ROS time (s); maps header stamps onto a new generator's clock
        before its first step (without it, the first step does).
    :param executor: where plans run (:mod:`.plan_executor`); default in the calling thread.
    :param on_measurement: called with a reason (str) when joint_states are refused as a
        start state, and with None when they are plausible again.
    :param on_plan: called (under the lock, to hand on) with every plan started or scheduled
        and the ROS-minus-generator clock offset then: ``on_plan(trajectory, offset)``.
    """

    def __init__(self, config, emit, ros_now=None, executor=None, on_measurement=None,
                 on_plan=None):
        self.lock = threading.Lock()
        self.emit = emit
        self.ros_now = ros_now
        self.config = config
        self.executor = executor or InlineExecutor()
        self.on_measurement = on_measurement
        self.on_plan = on_plan
        self.generator = None
        self.measured_positions = None   # (n,) last plausible joint_states, in config order
        self.measured_velocities = None  # (n,) their velocities, or None when not given
        self.measured_at = None          # clock_s() when they arrived
        # The clock joint_states age on (s): the monotonic clock, or with simulated time the
        # stream's own (ClockStreamer.clock_s: it stands still while the simulation is paused,
        # as the readings and the motion do).
        self.clock_s = time.monotonic
        self.measurement_problem = None  # why the last joint_states were refused, or None
        self._plausible = None           # (config, lower, upper): the plausible positions
        self._measurement_kind = None    # its (joint, rule): what is reported on a change
        self.clock_offset = 0.0          # ROS time - generator time, s (updated every step)
        self.active = None               # the Goal whose motion the generator plays
        self.scheduled = []              # Goals spliced in for later switch times, in order
        self.paused_goal = None          # the Goal held by a pause (PAUSED or RESUMING)
        self.settling = []               # Goals whose motion ended, checked for their tolerance
        self._goal_count = 0
        self.last_trajectory = None      # the latest plan (generator clock), for publishing
        self._epoch = 0                  # bumped by every change of what the generator plays
        self._plan_time_s = 0.0          # recent planning time (decaying maximum), s
        # (time.monotonic() at the end, s taken) of the latest plans, for the diagnostics
        self.plan_times = collections.deque(maxlen=256)
        self._planning_lock = threading.Lock()  # held by the one plan in progress, never by
        # stop/pause/step; it is always taken before self.lock, never while holding it
        self._plans = []                 # the Goals in the planner's hands
        self._building = None            # the one of them whose plan the executor runs
        self._intake = []                # goals received, waiting for the planning thread
        self._parsing = []               # goals the planning thread is converting
        self._intake_ready = threading.Condition(self.lock)
        self._planner_thread = None
        self._closed = False             # close(): shutting down, no new motion
        self._refusing = None            # why new goals are refused (refuse_goals), or None
        self.servo = None                # a ServoInput (.servo) taken at every step, or None
        if config.initial_positions is not None:
            self._new_generator(config.initial_positions)

    # -- views ------------------------------------------------------------------------------
    @property
    def queued(self):
        """Return the next goal scheduled for a later switch time, or None."""
        return self.scheduled[0] if self.scheduled else None

    @property
    def paused(self):
        """Return what a resume re-plans (a :class:`_PausedGoal`), or None when not paused."""
        return None if self.paused_goal is None else self.paused_goal.resume

    @paused.setter
    def paused(self, resume):
        self.paused_goal.resume = resume

    @property
    def moving(self):
        return self.generator is not None and self.generator.working

    def use_clock(self, clock_s):
        """
        Age joint_states on ``clock_s`` (s) from now on, keeping the age of the reading held.

        A reading taken on the previous clock keeps the age it had there (the clocks' origins
        differ: a new simulated-time stream starts at 0), so it neither turns fresh nor
        ages at once.
        """
        with self.lock:
            if self.measured_at is not None:
                age = max(0.0, self.clock_s() - self.measured_at)
                self.measured_at = clock_s() - age
            self.clock_s = clock_s

    @property
    def motion_epoch(self):
        """
        Return a count that every change of what the generator plays raises.

        A new plan, a stop or pause, a servo target: a client of one motion (a canceled
        goal waiting for its stop) sees with it that the motion was replaced.
        """
        return self._epoch

    @property
    def idle(self):
        """
        Return True between goals.

        Between goals nothing moves, is scheduled, planned, or waits in the intake.
        """
        with self.lock:
            return not (self.moving or self.scheduled or self._plans or self._intake
                        or self._parsing)

    def _fire(self, goal, event, reason='', duration=None, error=None):
        """
        Apply ``event`` to ``goal`` and emit its status, if the transition has one.

        The status also goes to the goal's own listener; ``error``: the TrajectoryError it
        carries.
        """
        status = goal.fire(event, reason, duration)
        if status is not None:
            if error is not None:
                status = goal.status = replace(status, error=error)
            self.emit(status)
            if goal.listener is not None:
                goal.listener(status)
        return status

    # -- configuration and state ------------------------------------------------------------
    def _new_generator(self, positions):
        from ..core import OnlineGenerator  # lazily: the node module loads without ruckig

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
        """
        Apply ``config``'s limits and methods at once to what is planned next.

        What is planned next: goals, stops, pauses; the motion in progress keeps its plan.
        """
        with self.lock:
            self.config = config
            if self.generator is not None:
                self.generator.set_limits(config.limits)

    def update_measured(self, names, positions, age_s=0.0, velocities=None):
        """
        Remember measured positions when they are plausible.

        The positions are a JointState's names/positions; extra joints are ignored.
        Plausible: finite, within the position limits (or :data:`MAX_PLAUSIBLE_POSITION`
        without limits). Refused ones are reported through
        ``on_measurement`` and never become a start state. ``age_s``: how old the reading
        was when it arrived (from its header stamp), so that one stamped long ago is stale.
        """
        index = {name: i for i, name in enumerate(names)}
        if len(positions) != len(names) or any(n not in index for n in self.config.joint_names):
            return
        measured = np.array([positions[index[n]] for n in self.config.joint_names], dtype=float)
        speeds = None
        if velocities is not None and len(velocities) == len(names):
            speeds = np.array([velocities[index[n]] for n in self.config.joint_names], float)
            if not np.isfinite(speeds).all():
                speeds = None
        problem, kind = self._implausible(measured)
        with self.lock:
            if problem is None:
                self.measured_positions = measured
                self.measured_velocities = speeds
                self.measured_at = self.clock_s() - max(0.0, age_s)
            # Reported once per kind of problem (joint and rule), not once per message.
            changed = kind != self._measurement_kind
            self.measurement_problem, self._measurement_kind = problem, kind
        if changed and self.on_measurement is not None:
            self.on_measurement(problem)

    def _implausible(self, measured):
        """
        Return why ``measured`` (n,) cannot be a start state, or None.

        ``(why measured (n,) cannot be a start state, (joint, rule))``, or (None, None).
        """
        config = self.config
        found = self._plausible
        if found is None or found[0] is not config:
            # The bounds of this configuration, computed once (joint_states arrive at up to
            # the robot's rate), not for every message.
            lower, upper = config.position_limits.T
            found = self._plausible = (
                config,
                np.where(np.isinf(lower), -MAX_PLAUSIBLE_POSITION, lower - POSITION_TOLERANCE),
                np.where(np.isinf(upper), MAX_PLAUSIBLE_POSITION, upper + POSITION_TOLERANCE))
        _, lower, upper = found
        names = config.joint_names
        bad = ~np.isfinite(measured) | (measured < lower) | (measured > upper)
        if not bad.any():
            return None, None
        j = int(np.argmax(bad))
        rule = ('not finite' if not np.isfinite(measured[j]) else
                f'outside [{lower[j]:.6g}, {upper[j]:.6g}]')
        return (f"joint_states position of joint '{names[j]}' is {measured[j]:.6g}: {rule}; "
                'not used as a start state'), (names[j], rule)

    def _new_id(self):
        self._goal_count += 1
        return str(self._goal_count)

    def resync_positions(self, joints=None):
        """
        Return the measured positions a motion starting now would start from, or None.

        None while moving, without fresh, plausible joint_states, or with joint_states within
        ``min_resync_distance`` of the commanded positions (the commanded state is the
        start). Raises InvalidInputError when they are further than
        ``max_resync_distance`` from the commanded positions at rest. ``joints``: an (n,)
        boolean mask of the joints the start is taken for (default all; the others' gaps do
        not count). Changes nothing; call under the lock.
        """
        if self.moving or self._measured() is None:  # moving, or no fresh reading
            return None
        if self.generator is not None:
            gap = np.abs(self.measured_positions - self.generator.state.positions)
            if joints is not None:
                gap = np.where(joints, gap, 0.0)
            limit = self.config.max_resync_distance
            if gap.max() > limit:
                j = int(np.argmax(gap))
                raise InvalidInputError(
                    f"joint_states position of joint '{self.config.joint_names[j]}' is "
                    f'{self.measured_positions[j]:.6g}, {gap[j]:.6g} from the commanded '
                    f'{self.generator.state.positions[j]:.6g}: more than '
                    f'max_resync_distance = {limit:g}, so the robot is not where it was '
                    'commanded; no motion starts (the stream holds the commanded state)')
            if gap.max() <= self.config.min_resync_distance:
                return None  # a tracking error: the stream goes on from the commanded state
        return self.measured_positions.copy()

    def resync_unnamed(self, names):
        """
        Return :meth:`resync_positions` for the joints ``names`` does not name, or None.

        None as well when ``names`` names every joint, or before any commanded state. For a
        plan service whose request gives some joints' start: the others start where a goal
        would. Takes the lock.
        """
        named = np.isin(self.config.joint_names, list(names))
        if named.all():
            return None
        with self.lock:
            return None if self.generator is None else self.resync_positions(~named)

    def _start_state(self):
        """
        Return the commanded state, at rest re-synchronised to fresh, plausible joint_states.

        The joint_states must be within ``max_resync_distance`` of it (the robot's measured
        position is where a new motion really starts; a stale one is ignored; one further
        away is refused), and further than ``min_resync_distance`` to move it (a tracking
        error leaves the commanded state): :meth:`resync_positions`.
        """
        positions = self.resync_positions()
        if positions is not None:
            self._new_generator(positions)
        if self.generator is None:
            topic = self.config.joint_states_topic
            if self.measured_positions is None:
                heard = ('nothing received' if self.measurement_problem is None else
                         f'nothing plausible received ({self.measurement_problem})')
            else:
                heard = (f'the last message is {self.clock_s() - self.measured_at:.3g} s old '
                         f'(at most {JOINT_STATES_FRESH_S:g} s)')
            raise InvalidInputError(
                f"no start state: {heard} on '{topic}' and initial_positions is not set")
        return self.generator.state

    # -- intake -----------------------------------------------------------------------------
    def start(self):
        """Start the planning thread that takes goals from the intake (:meth:`enqueue_...`)."""
        if self._planner_thread is None:
            self._planner_thread = threading.Thread(target=self._plan_intake, daemon=True,
                                                    name='traj_node_goal_planner')
            self._planner_thread.start()
        return self

    def enqueue_joint_goal(self, goal, listener=None):
        """
        Give a joint goal its number and hand it to the planning thread; return its id at once.

        ``goal`` is a :class:`JointGoal`, or a callable that returns one (or raises
        InvalidInputError): the message's conversion then runs on the planning thread, not
        in the caller's (the node's executor stays free for stop and pause however large the
        goal). ``listener``: called with each of the goal's statuses, under the runner's lock
        (it must only hand them on).
        """
        return self._enqueue('joint', goal, listener)

    def enqueue_cartesian_goal(self, poses, plan_poses, listener=None):
        """
        Enqueue a Cartesian goal through ``poses`` like :meth:`enqueue_joint_goal`.

        ``poses`` may also be a callable returning them; the goal is planned by
        ``plan_poses`` (see :meth:`submit_cartesian_goal`).
        """
        return self._enqueue('cartesian', (poses, plan_poses), listener)

    def refuse_goals(self, reason):
        """
        Refuse every goal enqueued from now on with ``reason`` (None: take them again).

        For a node that is not active: a goal its callbacks let through just before it was
        deactivated is refused here instead of being planned after the stop.
        """
        with self.lock:
            self._refusing = reason

    def _enqueue(self, kind, request, listener=None):
        with self.lock:
            goal = Goal(self._new_id(), kind, request=request, listener=listener)
            if self._closed or self._refusing:
                self._fire(goal, GoalEvent.FAIL, self._refusing or 'the node is shutting '
                           'down: no new motion starts')
                return goal.goal_id
            self._intake.append(goal)
            self._intake_ready.notify()
            return goal.goal_id

    def _plan_intake(self):
        """
        Run the planning thread, which plans the newest valid goal of those received.

        It takes every goal received, converts them (a malformed one is rejected), supersedes
        all but the newest valid one, plans that one; again. When more goals came in during
        the conversion, the newest valid one is kept and converted with them first, so a goal
        overtaken before it was planned is never planned.
        """
        while True:
            with self.lock:
                while not self._intake and not self._closed:
                    self._intake_ready.wait()
                if self._closed:
                    return
                batch, self._intake = self._intake, []
                self._parsing = batch  # a stop from now on cancels them
            parsed = [(goal, _parse(goal)) for goal in batch]
            with self.lock:
                self._parsing = []
                valid = []
                for goal, (request, error) in parsed:
                    if goal.state is not GoalState.RECEIVED:
                        continue  # cancelled by a stop or pause meanwhile
                    if error is not None:
                        self._fire(goal, GoalEvent.FAIL, error)
                    else:
                        goal.request = request
                        goal.tolerances = getattr(request, 'tolerances', None)
                        valid.append(goal)
                if not valid:
                    continue
                goal = valid[-1]
                for older in valid[:-1]:
                    self._fire(older, GoalEvent.SUPERSEDE,
                               f'goal {goal.goal_id} arrived before it was planned')
                if self._intake:
                    # Newer goals came in while these were converted: the newest valid one of
                    # them all is planned. This one goes back ahead of them (its conversion is
                    # kept: converting it again returns it as it is).
                    self._intake.insert(0, goal)
                    continue
                # In the same section: a stop from now on finds it among the plans.
                self._take_for_planning(goal)
            if goal.kind == 'joint':
                self._submit(goal, lambda: self._start_joint_goal(goal, goal.request))
            else:
                poses, plan_poses = goal.request
                self._submit(goal, lambda: self._start_from_rest(goal, plan_poses, poses))

    # -- goals ------------------------------------------------------------------------------
    def submit_joint_goal(self, goal, goal_id=None):
        """
        Plan and start ``goal`` in this thread.

        Emits accepted (and preempted for the previous goal) or rejected. Never raises for a
        bad goal. Returns the status.
        """
        with self.lock:
            record = Goal(goal_id or self._new_id(), 'joint', request=goal)
            record.tolerances = getattr(goal, 'tolerances', None)
        return self._submit(record, lambda: self._start_joint_goal(record, goal))

    def _submit(self, goal, start):
        """Return ``start()``'s status, or the goal rejected (emitted here) when it raises."""
        failure = None
        try:
            return start()
        except TrajectoryError as error:
            reason, failure = str(error), error
        except Exception as error:  # a bug must not take the node down; say what happened
            reason = f'internal error: {type(error).__name__}: {error}'
        with self.lock:
            return self._fire(goal, GoalEvent.FAIL, reason, error=failure) or goal.status

    def _start_joint_goal(self, goal, request):
        """
        Start a joint goal through :meth:`_plan_outside_lock`.

        Its points over every joint are checked under the lock, the executor plans it
        outside.
        """
        def prepare():
            return (self.start_time(request.start_stamp),
                    lambda state: self.goal_points(request, state))

        def build(state, config, payload):
            (positions, velocities, accelerations), times = payload
            method = config.method if times is None else config.timed_method
            trajectory, waypoint_times = self._run_plan(
                _plan_joint_job, method, state, positions, velocities, accelerations,
                times, config)
            waypoints = _Waypoints(positions, velocities, accelerations,
                                   timed=times is not None)
            return trajectory, waypoints, waypoint_times

        return self._plan_outside_lock(goal, prepare, build)

    def _plan_outside_lock(self, goal, prepare, build):
        """
        Plan outside the lock, splice in under it (see the module docstring).

        ``prepare()`` runs under the lock once the start state is known and returns
        ``(start_time or None, payload_from)``; ``payload_from(state)``, under the lock too, is
        given the state the plan starts from (the commanded state, or the state at the switch
        time when moving) and returns the payload; ``build(state, config, payload)`` runs
        outside it from the state the motion will start from and returns ``(trajectory (at
        rest at its end, checked), waypoints (a _Waypoints of N), waypoint_times (N,) on the
        trajectory's clock)``. ``goal`` is RECEIVED (a new goal) or RESUMING (a paused goal
        re-planned). Raises TrajectoryError for a goal that cannot run. A stop or pause while
        it plans cancels it: the status they set (already emitted by them) is returned,
        nothing is started.
        """
        with self.lock:
            if self._closed:
                if goal in self._plans:  # taken by the planning thread just before close()
                    self._plans.remove(goal)
                raise InvalidInputError('the node is shutting down: no new motion starts')
            self._take_for_planning(goal)
        try:
            with self._planning_lock:
                return self._plan_and_splice(goal, prepare, build)
        except BaseException as error:
            with self.lock:
                if self._building is goal:
                    self._building = None
                if goal in self._plans:  # not yet decided under the lock: it failed
                    self._plans.remove(goal)
                cancelled = goal.state not in (GoalState.PLANNING, GoalState.RESUMING)
            if cancelled and isinstance(error, Exception):
                return goal.outcome or goal.status  # a stop or pause: reported already
            raise

    def _run_plan(self, function, *args):
        """
        Run ``function(*args)`` in the executor for the goal being built (planning thread).

        The executor asks whether the goal is still to be planned once its job counts as
        running: a cancel, stop or pause that took the goal out of planning just before then
        finds no job to cancel, so the job is not started at all.
        """
        goal = self._building
        return self.executor.run(
            function, *args,
            wanted=lambda: goal.state in (GoalState.PLANNING, GoalState.RESUMING))

    def _plan_and_splice(self, goal, prepare, build):
        """Run the attempts of :meth:`_plan_outside_lock` (its planning lock held)."""
        lead = None
        for _ in range(MAX_PLAN_ATTEMPTS):
            with self.lock:
                if self._cancelled(goal):
                    return goal.outcome or goal.status
                state = self._start_state()
                start_time, payload_from = prepare()
                if lead is None:
                    lead = max(MIN_LEAD_PERIODS * self.config.period_s,
                               min(LEAD_PLAN_TIME_FACTOR * self._plan_time_s,
                                   MAX_FIRST_LEAD_S))
                switch_time = None
                if self.moving:
                    # The running motion goes on until the switch: the goal's own start time
                    # when it is later than the planning lead (as a joint_trajectory_controller
                    # keeps its trajectory until a future-stamped one begins), else now + lead.
                    switch_time = self.generator.time + lead
                    if start_time is not None and start_time > switch_time:
                        switch_time = start_time
                    state = self.generator.state_at(switch_time)
                payload = payload_from(state)  # the goal's points from where the plan starts
                epoch, config = self._epoch, self.config
                if switch_time is not None:
                    # After limits lowered mid-motion, a state they must brake back within is
                    # braked at the jerk the motion was planned with (OnlineGenerator.set_limits).
                    limits = self.generator.limits_from(state)
                    if limits is not config.limits:
                        config = replace(config, limits=limits)
                self._building = goal  # a cancel of this goal (only) cancels the executor's job
            began = time.perf_counter()
            try:
                trajectory, waypoints, waypoint_times = build(state, config, payload)
            except PlanCancelled:
                with self.lock:
                    self._building = None
                    self._plans.remove(goal)
                return goal.outcome or goal.status
            elapsed = time.perf_counter() - began
            with self.lock:
                self._building = None
                # A decaying maximum: one slow plan raises the lead, fast ones lower it again.
                self._plan_time_s = max(elapsed, 0.9 * self._plan_time_s)
                self.plan_times.append((time.monotonic(), elapsed))
                if self._cancelled(goal):
                    return goal.outcome or goal.status  # a stop or pause: never start it
                if epoch != self._epoch:
                    continue  # the generator changed meanwhile (a new generator): plan again
                if switch_time is None:
                    if start_time is not None and start_time <= self.generator.time + 1e-12:
                        start_time = None  # the stamp passed while planning: start now
                    self.generator.follow(trajectory, start_time, limits=config.limits)
                    played = self.generator.trajectory
                elif switch_time <= self.generator.time + 1e-12:
                    # The plan came back too late for its switch time: the next attempt plans
                    # the same goal, so it looks ahead by what this one took (with margin).
                    lead = max(2 * lead, LEAD_PLAN_TIME_FACTOR * elapsed)
                    continue
                else:
                    played = self.generator.splice(trajectory, switch_time,
                                                   limits=config.limits)
                # The plan runs on the generator clock now; its waypoints shift with it.
                times = np.asarray(waypoint_times) + (played.start_time - trajectory.start_time)
                # Started: no longer the planner's. A stop or pause after this section meets
                # the running goal, not a planning to cancel.
                self._plans.remove(goal)
                return self._activate(goal, played, waypoints, times, switch_time)
        raise InfeasibleError(
            f'planning did not keep up with the motion: {MAX_PLAN_ATTEMPTS} plans each came '
            f'back after their switch time (last lead {lead:.3f} s)')

    def _take_for_planning(self, goal):
        """
        Put ``goal`` (RECEIVED, or RESUMING) in the planner's hands, under the lock.

        From now on a stop or pause cancels it.
        """
        if goal not in self._plans:
            if goal.state is GoalState.RECEIVED:
                goal.fire(GoalEvent.PLAN)
            self._plans.append(goal)

    def _cancelled(self, goal):
        """
        Return True when a stop, a pause or a newer goal took ``goal`` out of planning.

        Called under the lock; a goal for which it returns True is also taken out of the
        planner's hands.
        """
        if goal.state in (GoalState.PLANNING, GoalState.RESUMING):
            return False
        self._plans.remove(goal)
        return True

    def _cancel_plans(self, service):
        """
        Cancel every goal in the planner's hands and the one waiting in the intake.

        Called under the lock, for ``service`` ("stop" or "pause"); the executor's plan is
        killed. Returns
        the cancelled goals; a resume cancelled by a pause stays paused (not reported again),
        every other one is ``stopped``.
        """
        cancelled = []
        for goal in self._intake + self._parsing:
            if goal.state is GoalState.RECEIVED:
                goal.outcome = self._fire(
                    goal, GoalEvent.STOP,
                    f'{service} requested before it was planned: not started')
                cancelled.append(goal)
        self._intake = []
        for goal in self._plans:
            if goal.state is GoalState.RESUMING:
                reason = f'{service} requested while its resume was being planned'
                event = GoalEvent.PAUSE if service == 'pause' else GoalEvent.STOP
                status = self._fire(goal, event, reason)
                goal.outcome = status or GoalStatus(goal.goal_id, 'paused', OK, reason=reason)
            elif goal.state is GoalState.PLANNING:
                goal.outcome = self._fire(
                    goal, GoalEvent.STOP,
                    f'{service} requested while it was being planned: not started')
            else:
                continue
            cancelled.append(goal)
        if cancelled:
            self.executor.cancel()
        return cancelled

    def reject(self, reason, goal_id=None):
        """Emit a rejected status for a goal that never reached planning (bad message)."""
        with self.lock:
            goal = Goal(goal_id or self._new_id())
            return self._fire(goal, GoalEvent.FAIL, reason)

    def goal_points(self, goal, state):
        """
        Return ``(points, times)`` of a joint goal planned from ``state``, over every joint.

        ``points`` are (positions, velocities, accelerations) (N, n), without the goal's
        start point (:func:`without_start_point`, checked on the joints it names). The joints
        the goal does not name hold where they come to rest: at ``state``'s positions when it
        is at rest, else where the jerk-limited stop from it ends (not where they were when
        the goal came, which they would turn back to). Call under the lock: a moving state's
        stop is planned with the generator's limits.
        """
        hold = state.positions
        if max(np.abs(state.velocities).max(), np.abs(state.accelerations).max()) > 1e-9:
            from ..core import OnlineGenerator  # a stop before any generator: one of its own

            stopper = self.generator or OnlineGenerator(
                self.config.joint_names, self.config.limits, self.config.period_s,
                state.positions)
            stop = stopper.stopping_trajectory(state)
            hold = stop.at_time(stop.end_time)[0]
        points = self._full_points(goal, hold)
        named = np.isin(self.config.joint_names, list(goal.joint_names))
        return without_start_point(goal.times, points, state.positions, self.config, named)

    def _full_points(self, goal, start_positions):
        """Return (N, n) positions/velocities/accelerations over every joint; others hold."""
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
            raise InvalidInputError('points is empty: a goal needs at least one point')
        if count > self.config.max_goal_points:
            raise InvalidInputError(
                f'points has {count} points: at most max_goal_points = '
                f'{self.config.max_goal_points}'
            )
        columns = [index[name] for name in goal.joint_names]
        positions = np.tile(start_positions, (count, 1))
        positions[:, columns] = goal.positions
        self.config.limits.check_positions(positions, 'points', names)

        def full(values):
            if values is None:
                return None
            result = np.zeros((count, len(names)))
            result[:, columns] = values
            return result

        return positions, full(goal.velocities), full(goal.accelerations)

    def start_time(self, stamp):
        """
        Return the generator-clock start time of a future header stamp, else None (now).

        InvalidInputError for a stamp more than MAX_START_DELAY_S ahead (before any
        generator: ahead of the ROS time now, and None). Call under the lock.
        """
        if not stamp:
            return None
        if self.generator is None:
            # Before any generator (a plan asked for, no commanded state yet): the stamp's
            # delay from the ROS time now, refused as it will be once a goal starts.
            if self.ros_now is not None:
                _check_start_delay(stamp - self.ros_now())
            return None
        start = stamp - self.clock_offset
        if start <= self.generator.time + self.config.period_s:
            return None
        _check_start_delay(start - self.generator.time)
        return start

    def _activate(self, goal, trajectory, waypoints, waypoint_times, switch_time=None):
        """
        Make the planned goal the one played now, or schedule it.

        ``switch_time``: the motion being played, and the goals scheduled before the switch,
        go on until then; :meth:`step` reports the running goal preempted at the switch, or
        succeeded if it ends first. Emits accepted (or resumed), then preempted for the goals
        it replaced.
        """
        self._epoch += 1
        self.last_trajectory = trajectory
        if self.on_plan is not None:
            self.on_plan(trajectory, self.clock_offset)
        goal.start_time, goal.end_time = trajectory.start_time, trajectory.end_time
        goal.waypoints = waypoints
        goal.waypoint_times = np.asarray(waypoint_times, dtype=float)
        if switch_time is None:
            replaced = self._take_over()
            self.active = goal
        else:
            # The generator dropped the splices pending at or after this switch.
            replaced = [g for g in self.scheduled if g.start_time >= switch_time - 1e-12]
            self.scheduled = [g for g in self.scheduled if g not in replaced] + [goal]
            if self.paused_goal is not None:
                replaced.append(self.paused_goal)
                self.paused_goal = None
        status = self._fire(goal, GoalEvent.PLANNED, duration=trajectory.duration)
        for previous in replaced:
            if previous is not goal:  # a resumed goal replaces its own paused self
                self._fire(previous, GoalEvent.PREEMPT, f'goal {goal.goal_id} took over')
        return status

    def _take_over(self):
        """
        Clear the goals a new motion replaces and return them.

        They are the settling, running, scheduled and paused goals.
        """
        replaced = [g for g in self.settling + [self.active] + self.scheduled
                    + [self.paused_goal] if g is not None]
        self.active, self.scheduled, self.paused_goal, self.settling = None, [], None, []
        return replaced

    def submit_from_rest(self, goal_id, plan_from_rest):
        """
        Start a motion that must begin at rest (Cartesian goals), in this thread.

        The path is planned from a standing pose, in this thread with an inline executor
        (``plan_from_rest`` need not pickle). Never raises for a bad goal; emits and returns
        its status.

        ``plan_from_rest(positions)`` gets the (n,) joint positions the motion will start from
        and returns a Trajectory over a subset of the joints that starts at rest there; a
        TrajectoryError it raises rejects the goal (its message is the reason) and leaves the
        running motion untouched. While moving, the motion in progress is stopped jerk-limited
        from the state at a switch time (planned and spliced like a joint goal) and the new
        motion starts where that stop comes to rest; at rest it starts at once. A pause holds
        such a motion, but without its poses (:meth:`submit_cartesian_goal`) it cannot resume.
        """
        with self.lock:
            goal = Goal(goal_id, 'cartesian')
        return self._submit(goal, lambda: self._start_from_rest(
            goal, lambda config, rest, poses, resuming: (plan_from_rest(rest), None)))

    def submit_cartesian_goal(self, goal_id, poses, plan_poses):
        """
        Start a Cartesian goal through ``poses`` (M) like :meth:`submit_from_rest`.

        Its poses are remembered so that a pause can resume it through those not yet passed.

        ``plan_poses(config, positions, poses, resuming)`` plans with ``config`` (the node's
        configuration when the plan is made: blend radius, limits, time law) from the (n,)
        joint positions (at rest) through the poses and returns ``(trajectory, pose_times)``:
        a Trajectory over a subset of the joints starting at rest there, and the (M,) times on
        its clock at which it reaches each pose. ``resuming`` is False for the goal, True for a
        resume (the positions are then where the pause came to rest, near the path:
        :func:`traj_node.cartesian.goal.plan_cartesian_goal`). With a process executor it must
        pickle (:func:`.plan_jobs.plan_cartesian_poses`).
        """
        with self.lock:
            goal = Goal(goal_id, 'cartesian')
        return self._submit(goal, lambda: self._start_from_rest(goal, plan_poses, tuple(poses)))

    def _start_from_rest(self, goal, plan_poses, poses=None):
        """
        Start a motion from rest through :meth:`_plan_outside_lock`.

        Its waypoints are the poses (at their times), else the motion's end.
        """
        resuming = goal.state is GoalState.RESUMING

        def build(state, config, _):
            full, positions, times = self._run_plan(
                plan_jobs.plan_from_rest, state, config, plan_poses, poses, resuming)
            if poses is None:
                return full, _Waypoints(positions), times
            return full, _Waypoints(positions, poses=poses, plan_poses=plan_poses), times

        return self._plan_outside_lock(goal, lambda: (None, lambda state: None), build)

    # -- services ---------------------------------------------------------------------------
    def close(self):
        """
        Shut the runner down: refuse new goals and resumes, cancel plans, stop the motion.

        From now on every goal and resume is refused, the goals being planned are cancelled
        and the motion is stopped (:meth:`stop`). The stream must keep running until
        :attr:`moving` is False for the brake to be played.
        """
        with self.lock:
            self._closed = True
            self._intake_ready.notify_all()
        result = self.stop()
        self.executor.close()
        return result

    def stop(self):
        """
        Stop the motion jerk-limited.

        The running (or paused, scheduled) goals are reported ``stopped``, and a goal being
        planned or waiting for the planner is cancelled (``stopped``, never started). Never
        waits for a plan.

        The statuses are emitted under the lock (``emit`` only hands them on), so that nothing
        a later call reports (a resume, the stream's events) can be published before them.
        """
        with self.lock:
            replaced = []
            braking = False
            if self.generator is not None:
                replaced = self._take_over()
                self._epoch += 1
                braking = self.generator.working
                if braking:
                    self.generator.stop()  # also cancels the motions spliced in for later
            for previous in replaced:
                if previous not in self._plans:  # a resume being planned: reported below
                    self._fire(previous, GoalEvent.STOP, 'stop requested')
            cancelled = self._cancel_plans('stop')
            if self.generator is None and not cancelled:
                return False, 'nothing to stop: no start state yet'
        notes = [f"stopping goal {', '.join(g.goal_id for g in replaced)}"] if replaced else []
        notes += [f'goal {g.goal_id} was being planned: cancelled' for g in cancelled
                  if g not in replaced]
        if braking and not replaced:
            # A motion of no goal: servo targets, or the brake after a cancel or a stop.
            notes.append('stopping the motion in progress (no goal was running)')
        return True, '; '.join(notes) if notes else 'at rest: nothing was running'

    def pause(self):
        """
        Decelerate to rest and remember the waypoints not yet passed (see :func:`_paused_goal`).

        A goal being planned is cancelled (``stopped``, never started); a resume being planned
        is dropped and its goal stays paused (not reported again). Never waits for a plan.

        The goal paused is the one the motion was heading for: the newest goal scheduled for a
        later switch time (accepted, not yet started), with all its waypoints, else the
        running goal; the goals it was to take over from are reported ``preempted`` (their
        waypoints are not remembered), and a resume drives the newer goal. The statuses are
        emitted under the lock, like :meth:`stop`'s. A motion without a goal (servo targets)
        stops, with nothing to resume.
        """
        notes = []
        with self.lock:
            goal = self.scheduled[-1] if self.scheduled else self.active
            if (goal is not None and self.generator is not None and goal is self.active
                    and not (goal.waypoint_times > self.generator.time + 1e-9).any()):
                # Every waypoint is passed: only the stop after a final velocity is left. The
                # goal is done; nothing to resume (a resume would back up to pass it again).
                self.generator.stop()
                self._epoch += 1
                self.active = None
                notes.append(f'goal {goal.goal_id} had passed all its waypoints: stopping')
                self._ended(goal, 'paused in its final stop: every waypoint passed')
            elif goal is not None and self.generator is not None:
                superseded = [g for g in [self.active] + self.scheduled
                              if g is not None and g is not goal]
                goal.resume = _paused_goal(goal, self.generator.time)
                self.generator.stop()  # also cancels the switches to goals scheduled later
                self._epoch += 1
                self.active, self.scheduled, self.paused_goal = None, [], goal
                notes.append(f'pausing goal {goal.goal_id}')
                for previous in superseded:
                    notes[-1] += f' (queued to take over; goal {previous.goal_id} preempted)'
                    self._fire(previous, GoalEvent.PREEMPT,
                               f'goal {goal.goal_id} took over (paused before its switch '
                               'time)')
                self._fire(goal, GoalEvent.PAUSE,
                           f'{len(goal.resume.positions)} waypoint(s) remain')
            elif (self.generator is not None and self.generator.working
                  and self.paused_goal is None):
                # A motion without a goal (servo targets): it stops, with nothing to resume.
                self.generator.stop()
                self._epoch += 1
                notes.append('no goal to pause: the motion stops (nothing to resume)')
            cancelled = self._cancel_plans('pause')
            for planned in cancelled:
                if planned.state is GoalState.PAUSED:
                    notes.append(f'goal {planned.goal_id} stays paused: its resume was being '
                                 'planned')
                else:
                    notes.append(f'goal {planned.goal_id} was being planned: cancelled')
        if not notes:
            return False, 'nothing to pause: no goal is running'
        return True, '; '.join(notes)

    def resume(self):
        """
        Re-plan from the held state through the remembered waypoints (or poses).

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
        One resume at a time: another while one is planned, or while a cancelled one has not
        yet come back from the planner, is refused at once.
        """
        with self.lock:
            goal = self.paused_goal
            if goal is None:
                return False, 'not paused'
            paused = goal.resume
            if paused.kind == 'cartesian' and paused.plan_poses is None:
                return False, (f'cannot resume goal {goal.goal_id}: a motion from rest without '
                               'its poses is not re-planned; send it again (it starts from '
                               'here)')
            if goal.state is GoalState.RESUMING:
                return False, f'goal {goal.goal_id} is already being resumed'
            if goal in self._plans:
                # A resume that a pause cancelled and whose plan has not yet come back: its
                # planning thread still owns the goal's place among the plans.
                return False, (f'cannot resume goal {goal.goal_id}: its previous resume is '
                               'still being cancelled; resume again in a moment')
            goal.fire(GoalEvent.RESUME)
            self._take_for_planning(goal)
        try:
            if paused.kind == 'cartesian':
                status = self._start_from_rest(goal, paused.plan_poses, paused.poses)
            else:
                request = JointGoal(paused.positions, paused.velocities,
                                    paused.accelerations,
                                    joint_names=tuple(self.config.joint_names),
                                    times=paused.times, start_stamp=paused.start_stamp)
                status = self._start_joint_goal(goal, request)
        except TrajectoryError as error:
            self._resume_failed(goal)
            return False, f'cannot resume goal {goal.goal_id}: {error}'
        except BaseException:
            self._resume_failed(goal)
            raise
        if status is None or status.state != 'resumed':  # a stop or pause came in meanwhile
            return False, f'cannot resume goal {goal.goal_id}: {status.reason}'
        return True, f'resumed goal {goal.goal_id} ({status.duration:.3f} s)'

    def _resume_failed(self, goal):
        with self.lock:
            if goal.state is GoalState.RESUMING:
                goal.fire(GoalEvent.RESUME_FAILED)

    # -- streaming --------------------------------------------------------------------------
    def step(self, ros_now, periods=1):
        """
        Run one control cycle: return the next setpoint (or None before a start state exists).

        ``ros_now``: the ROS time (s) this setpoint is for, to map header stamps onto the
        generator clock; ``periods``: control periods elapsed since the last cycle (more than
        one after missed deadlines: the motion is sampled at its real time). Emits the goals'
        executing/succeeded/preempted changes.
        """
        with self.lock:
            if self.servo is not None:
                self.servo.apply_locked(ros_now)  # the newest servo target, if one came
            if self.generator is None:
                # A first generator starts its clock at 0 about now: map stamps from now on.
                self.clock_offset = ros_now
                return None
            setpoint = self.generator.step(periods)
            self.clock_offset = ros_now - setpoint.time
            while self.scheduled and setpoint.time >= self.scheduled[0].start_time - 1e-9:
                goal = self.scheduled.pop(0)
                previous, self.active = self.active, goal
                if previous is not None:
                    if previous.end_time <= goal.start_time + 1e-9:
                        self._ended(previous)  # it ended before the switch (within this tick)
                    else:
                        self._fire(previous, GoalEvent.PREEMPT,
                                   f'goal {goal.goal_id} took over')
                # A goal still settling cannot settle while the next motion plays: taken
                # over, as a joint_trajectory_controller preempts its goal for a new one.
                for settling in self.settling:
                    self._fire(settling, GoalEvent.PREEMPT, f'goal {goal.goal_id} took over')
                self.settling = []
            goal = self.active
            if goal is not None:
                if goal.state is GoalState.SCHEDULED and setpoint.time >= goal.start_time - 1e-9:
                    self._fire(goal, GoalEvent.START)
                if goal.tolerances is not None and goal.state is GoalState.ACTIVE:
                    self._check_path(goal, setpoint)
            goal = self.active
            if goal is not None and setpoint.time >= goal.end_time - 1e-9:
                self.active = None
                self._ended(goal)
            for goal in list(self.settling):
                self._check_settled(goal, setpoint)
        return setpoint

    def _ended(self, goal, reason=''):
        """
        Report that ``goal``'s commanded motion has ended, under the lock.

        It succeeds, or, checked against tolerances on the measured state, it is settling
        until :meth:`_check_settled` decides. A goal canceled by its client while a newer
        one was to take over (still played until then) is not reported again.
        """
        if goal.state.final:
            return
        if goal.state is GoalState.SCHEDULED:
            self._fire(goal, GoalEvent.START)
        if goal.tolerances is None:
            self._fire(goal, GoalEvent.FINISH, reason)
        else:
            self._fire(goal, GoalEvent.ARRIVE, reason)
            self.settling.append(goal)

    # -- tolerances on the measured state -----------------------------------------------------
    def _measured(self):
        """
        Return ``(positions, velocities or None, None)`` of fresh joint_states, or None.

        Called under the lock; None when there are none (stale, refused or never received).
        """
        if self.measured_positions is None or (
                self.clock_s() - self.measured_at > JOINT_STATES_FRESH_S):
            return None
        return self.measured_positions, self.measured_velocities, None

    def _no_fresh_state(self, purpose):
        """Say, under the lock, that no fresh joint_states arrive to check ``purpose``."""
        if self.measured_positions is None:
            heard = 'none plausible received'
        else:
            heard = (f'the last one is {self.clock_s() - self.measured_at:.3g} s old, at '
                     f'most {JOINT_STATES_FRESH_S:g} s')
        return (f"no fresh joint_states on '{self.config.joint_states_topic}' to check "
                f'{purpose} ({heard})')

    def _check_path(self, goal, setpoint):
        actual = self._measured()
        if actual is None:
            # A goal accepted with a path tolerance (fresh joint_states then) whose robot
            # state is lost: its path can no longer be watched, so it is not played blind.
            if (goal.tolerances.path[0] > 0).any():
                self._abort(goal, 'PATH_TOLERANCE_VIOLATED: '
                            + self._no_fresh_state('the path tolerance'))
            return
        desired = (setpoint.positions, setpoint.velocities, setpoint.accelerations)
        violation = goal.tolerances.path_violation(desired, actual)
        if violation is not None:
            self._abort(goal, f'PATH_TOLERANCE_VIOLATED: {violation}')

    def _check_settled(self, goal, setpoint):
        """
        Check a goal whose motion ended against its goal tolerance.

        The goal succeeds once the measured state is within its goal tolerance of the
        commanded rest; past ``goal_time`` it is aborted. Without fresh joint_states a goal
        with a position goal tolerance is aborted past ``goal_time``, or at once when it has
        no time limit (it would otherwise wait for ever for a state that does not come).
        """
        tolerances = goal.tolerances
        actual = self._measured()
        late = tolerances.goal_time > 0 and (
            setpoint.time > goal.end_time + tolerances.goal_time + 1e-9)
        if actual is None:
            if not tolerances.checked:
                self.settling.remove(goal)
                self._fire(goal, GoalEvent.SETTLED, 'goal tolerance not checked: no fresh '
                           f"joint_states on '{self.config.joint_states_topic}'")
            elif late or tolerances.goal_time <= 0:
                self.settling.remove(goal)
                within = (f' within goal_time_tolerance {tolerances.goal_time:g} s' if late
                          else '')
                self._fire(goal, GoalEvent.ABORT, 'GOAL_TOLERANCE_VIOLATED: '
                           + self._no_fresh_state('the goal tolerance' + within))
            return
        rest = np.zeros_like(setpoint.positions)
        violation = tolerances.goal_violation((setpoint.positions, rest, rest), actual)
        if violation is None:
            self.settling.remove(goal)
            self._fire(goal, GoalEvent.SETTLED)
        elif late:
            self.settling.remove(goal)
            self._fire(goal, GoalEvent.ABORT,
                       f'GOAL_TOLERANCE_VIOLATED: {violation} {tolerances.goal_time:g} s after '
                       "the trajectory's end (goal_time_tolerance)")

    def _abort(self, goal, reason):
        """
        End ``goal`` aborted, under the lock.

        The motion stops jerk-limited, and so do the goals scheduled after it; but a goal
        that a newer goal already replaces at a later switch ends alone, and the motion goes
        on into the newer one (accepted with its own tolerances, as a
        joint_trajectory_controller's new goal replaces the old goal's tolerances).
        """
        newest = next((g for g in reversed(self.scheduled) if not g.state.final), None)
        if newest is not None and goal is not newest:
            self._fire(goal, GoalEvent.ABORT,
                       f'{reason}; goal {newest.goal_id} takes over at its switch time')
            return
        replaced = self._take_over()
        self._epoch += 1
        if self.generator.working:
            self.generator.stop()
        for previous in replaced:
            if previous is goal:
                self._fire(goal, GoalEvent.ABORT, reason)
            elif previous not in self._plans:
                self._fire(previous, GoalEvent.STOP, f'goal {goal.goal_id} was aborted')

    def cancel(self, goal_id):
        """
        Cancel goal ``goal_id`` at its client's request: it ends ``canceled``.

        Waiting or being planned, it never starts (only its own plan is cancelled in the
        executor); a paused goal being resumed stays at rest. Scheduled, running or paused
        as the newest goal of the motion, the motion stops jerk-limited (the other goals it
        was to play are stopped). A goal that a newer goal already replaces at a later
        switch ends ``canceled`` and the motion goes on into the newer one, untouched: the
        newer goal's client did not cancel it. Returns False when the goal is not live.
        """
        with self.lock:
            waiting = [g for g in self._intake + self._parsing + self._plans
                       if g.goal_id == goal_id and not g.state.final]
            if waiting:
                goal = waiting[0]
                if goal in self._intake:
                    self._intake.remove(goal)
                resuming = goal.state is GoalState.RESUMING
                if resuming and self.paused_goal is goal:
                    self.paused_goal = None  # held at rest: nothing to resume any more
                goal.outcome = self._fire(
                    goal, GoalEvent.CANCEL,
                    'canceled by its client while its resume was planned' if resuming
                    else 'canceled by its client before it started')
                if self._building is goal:
                    self.executor.cancel()
                return True
            if any(g.goal_id == goal_id for g in self.settling):
                goal = next(g for g in self.settling if g.goal_id == goal_id)
                self.settling.remove(goal)
                self._fire(goal, GoalEvent.CANCEL, 'canceled by its client')
                return True
            moving = [g for g in [self.active] + self.scheduled + [self.paused_goal]
                      if g is not None and not g.state.final]
            goal = next((g for g in moving if g.goal_id == goal_id), None)
            if goal is None:
                return False
            if moving[-1] is not goal:
                # Replaced at a later switch: the schedule plays on (a final goal absorbs
                # what the stream reports of it later).
                self._fire(goal, GoalEvent.CANCEL,
                           f'canceled by its client; goal {moving[-1].goal_id} takes over at '
                           'its switch time')
                return True
            replaced = self._take_over()
            self._epoch += 1
            if self.generator.working:
                self.generator.stop()
            for previous in replaced:
                if previous.goal_id == goal_id:
                    self._fire(previous, GoalEvent.CANCEL, 'canceled by its client')
                elif previous not in self._plans:
                    self._fire(previous, GoalEvent.STOP, f'goal {goal_id} was canceled')
            return True

    def progress(self, goal_id):
        """
        Return ``(generator time, start_time, end_time, waypoint_times (M,))`` of a goal.

        That of goal ``goal_id`` while it is scheduled, running or settling (generator clock,
        s; the waypoints not yet re-planned away by a resume), else None.
        """
        with self.lock:
            for goal in self.settling + [self.active] + self.scheduled:
                if goal is not None and goal.goal_id == goal_id:
                    return (self.generator.time, goal.start_time, goal.end_time,
                            goal.waypoint_times.copy())
            return None

    def commanded_and_measured(self):
        """
        Return the commanded and the measured state now, for feedback.

        ``(the commanded State (a copy) or None, measured (positions, velocities or None) or
        None)``.
        """
        with self.lock:
            commanded = None if self.generator is None else self.generator.state.copy()
            measured = self._measured()
            return commanded, None if measured is None else measured[:2]


def _parse(goal):
    """
    Return the request of a received goal, its message converted if it came as a callable.

    ``(request, None)``, or ``(None, reason)`` when the conversion refuses it.
    """
    def convert(request):
        return request() if callable(request) else request

    try:
        if goal.kind == 'joint':
            return convert(goal.request), None
        poses, plan_poses = goal.request
        return (tuple(convert(poses)), plan_poses), None
    except TrajectoryError as error:
        return None, str(error)
    except Exception as error:  # a bug must not take the node down; say what happened
        return None, f'internal error: {type(error).__name__}: {error}'


def _check_start_delay(delay):
    """Refuse a header stamp ``delay`` s ahead beyond MAX_START_DELAY_S."""
    if delay > MAX_START_DELAY_S:
        raise InvalidInputError(
            f'header.stamp is {delay:.6g} s in the future: at most {MAX_START_DELAY_S:g} s '
            '(a stamp in another clock?)')


def without_start_point(times, points, start_positions, config, named=None):
    """
    Return ``(points, times)`` of a goal without its start point, if it gives one.

    A timed goal whose first point is at ``time_from_start`` 0 gives the state the motion
    starts from (a MoveIt trajectory starts with the robot's current state): that point is
    checked against ``start_positions`` (the commanded state, over every joint) and dropped,
    and the motion starts from the commanded state. ``points`` are the goal's
    (positions, velocities, accelerations) over every joint, ``times`` its (N,) times or None.
    InvalidInputError when a joint of that point is further from the commanded state than
    ``max_resync_distance`` (no motion can be at two places at 0). ``named``: (n,) bool, the
    joints the goal gives (default all); only those are checked, the others were filled in.
    """
    if times is None or times[0] > 0 or len(times) < 2:
        return points, times  # (a lone point at 0 is refused by the planner: no time to move)
    positions, velocities, accelerations = points
    gap = np.abs(positions[0] - start_positions)
    if named is not None:
        gap = np.where(named, gap, 0.0)
    j = int(np.argmax(gap))
    if gap[j] > config.max_resync_distance:
        raise InvalidInputError(
            'points[0] is at time_from_start 0 (the start state), but joint '
            f"'{config.joint_names[j]}' is at {positions[0, j]:.6g} there, {gap[j]:.6g} from "
            f'the commanded {start_positions[j]:.6g}: more than max_resync_distance = '
            f'{config.max_resync_distance:g}')

    def rest(values):
        return None if values is None else values[1:]

    return (positions[1:], rest(velocities), rest(accelerations)), times[1:]


def _plan_joint_job(method, state, positions, velocities, accelerations, times, config):
    """Return :func:`.plan_jobs.plan_joint` and the plan's waypoint times (N,) (its own clock)."""
    trajectory = plan_jobs.plan_joint(method, state, positions, velocities, accelerations,
                                      times, config)
    return trajectory, trajectory.waypoint_times[1:len(positions) + 1]


def _paused_goal(goal, now):
    r"""
    Return the :class:`_PausedGoal` of ``goal`` (an _ActiveGoal) paused at generator time ``now``.

    The remaining waypoints are those not yet passed (the last one if all were: a pause in
    the final stop) with the velocities/accelerations the goal gave there (timed or not: an
    untimed goal is re-timed by ``method`` through them); a Cartesian goal keeps its poses
    (passed: the plan reached them at or before ``now``) and their planner. A goal queued for
    a later switch time (``now`` before its start) keeps all its waypoints, and for a timed
    one :math:`k_0 = 0`, so :math:`T_0` is its first segment's time. For a timed goal with
    waypoint times :math:`t_k` (generator clock) and first remaining waypoint :math:`k_0`,
    the resume's times are, after its start,

    .. math::

        \tau_k = t_k - t_{k_0 - 1}, \quad k \ge k_0, \qquad t_{-1} = t_\text{start},

    i.e. :math:`T_0 = \tau_{k_0}` is the FULL original duration of the segment the pause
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
    # A Cartesian goal is re-planned through its poses; an untimed joint goal is re-timed by
    # ``method`` through its waypoints (its given velocities/accelerations hold there either
    # way); a timed one keeps its intervals.
    resume_times = None
    if remaining.poses is None and remaining.timed:
        before = times[first - 1] if first > 0 else goal.start_time
        resume_times = times[first:] - before
    # A goal paused before the start its header.stamp asked for still starts then (or at once
    # when the resume comes later).
    stamp = getattr(goal.request, 'start_stamp', None)
    if not stamp or now >= goal.start_time - 1e-9:
        stamp = None
    return _PausedGoal(**{f.name: getattr(remaining, f.name) for f in fields(_Waypoints)},
                       goal_id=goal.goal_id, kind=goal.kind, times=resume_times,
                       start_stamp=stamp)
