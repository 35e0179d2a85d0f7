r"""
Online setpoint generator: play trajectories cycle by cycle, retarget and stop on the fly.

The ROS node's streaming loop owns the clock and calls :meth:`OnlineGenerator.step` once per
control period; it wraps every call in a lock (thread safety is the caller's). The generator
keeps its own clock ``time`` (s, 0 at construction, ``+period_s`` per step) and the last
commanded state. :meth:`~OnlineGenerator.retarget` and :meth:`~OnlineGenerator.stop` plan
with ruckig from that *commanded* state, so position, velocity and acceleration stay
continuous: consecutive setpoints differ by at most ``max_velocity·T``, ``max_acceleration·T``
and ``max_jerk·T``.

Per-cycle cost: of a followed Trajectory, the position, velocity and acceleration
polynomials of the segment being played are stacked into one ``(d + 1, 3n)`` matrix when the
stream enters it, so a step is one comparison with the segment's end, one powers vector and
one small matrix product, and loading a plan costs the same whatever its length (no table over
all its segments):

.. math:: [q, \dot q, \ddot q](t) = [1, \tau, \tau^2, \dots, \tau^d] \, M_k,
          \quad \tau = t - t_k

What retarget and stop plan is played as ruckig computed it (:mod:`.ruckig_motion`: a step
is one call of ruckig's own ``at_time``), and converted to a core Trajectory only when someone
asks for it (:attr:`OnlineGenerator.trajectory`, or the ``trajectory`` of what they return):
a retarget costs ruckig's calculation and little more, so a client may retarget at every
control period.
"""

from dataclasses import dataclass
import math

import numpy as np

from .errors import InfeasibleError, InvalidInputError
from .request import POSITION_TOLERANCE
from .ruckig_convert import (
    check_limits_for_ruckig, check_state, check_target, phases_of, position_extrema,
    position_range, RuckigProblem, to_trajectory)
from .ruckig_motion import RuckigMotion
from .state import State
from .trajectory import derivative_table, Trajectory
from .validation import finite_array, joint_names_list, joint_vector

# A followed trajectory's start state must equal the commanded state within this (abs).
START_STATE_TOLERANCE = 1e-6
# Below this speed/acceleration the commanded state counts as at rest (hold, delayed start).
REST_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class Setpoint(State):
    """
    What one :meth:`OnlineGenerator.step` commands: a :class:`State` (n,) and when.

    ``time`` is the generator time (s) of the state; ``working`` is True while a motion is
    being played (or a spliced one is still to come).
    """

    time: float
    working: bool


class OnlineGenerator:
    """
    Streams setpoints from followed trajectories, with online ruckig retargeting.

    :param joint_names: the n joints, in column order.
    :param limits: a :class:`~traj_node.core.request.Limits` with max_velocity,
        max_acceleration and max_jerk (min_velocity/min_acceleration optional).
    :param period_s: the control period T, s (> 0).
    :param initial_positions: (n,) the state at rest to start from.
    """

    def __init__(self, joint_names, limits, period_s, initial_positions):
        self.joint_names = joint_names_list(joint_names)
        self.n_joints = len(self.joint_names)
        self.bounds = check_limits_for_ruckig(limits, self.joint_names)
        self.limits = limits
        self._position_bounds = _position_bounds(limits)
        period = float(finite_array(period_s, 'period_s', ndim=0))
        if period <= 0:
            raise InvalidInputError(f'period_s is {period}: must be > 0')
        self.period_s = period
        positions = joint_vector(initial_positions, 'initial_positions', self.joint_names)
        self.state = State.at_rest(positions)
        self.time = 0.0
        self._steps = 0
        self.working = False
        self._motion = None
        # Per joint, the largest jerk limit in force since the motion being played was
        # planned, when limits set since are lower (see set_limits); None otherwise.
        self._carried_jerk = None
        self._problems = _Problems(self.joint_names, self.bounds)
        self._ruckig = self._problems.target.ruckig  # each motion gets an output of its own
        self._clear_cache()

    # -- commands ---------------------------------------------------------------------------
    def follow(self, trajectory, start_time=None, *, limits=None):
        """
        Play ``trajectory`` from generator time ``start_time`` (default: now).

        Its start state must equal the commanded state (1e-6 abs). Before ``start_time`` the
        current state is held, which needs the commanded state to be at rest. ``limits``: the
        limits it was planned with (default: the generator's); a jerk limit above the
        generator's is what brakes from its states use (see :meth:`set_limits`).
        """
        self._check_joints(trajectory)
        start = self.time if start_time is None else float(
            finite_array(start_time, 'start_time', ndim=0))
        if start < self.time - 1e-12:
            raise InvalidInputError(
                f'start_time is {start} s: before the generator time {self.time} s')
        self._check_start(trajectory, self.state)
        if start > self.time + 1e-12:
            self._require_rest('follow(start_time in the future)')
        shifted = trajectory.shifted(start - trajectory.start_time)
        self._load(self.ending_at_rest(shifted))
        self._carried_jerk = self._jerk_above(limits)

    def state_at(self, time):
        """
        Return the commanded state at generator time ``time`` (>= now) if no new command comes.

        Pending splices are included: the state the stream will really reach then.

        Pure look-ahead for planning outside the caller's lock: plan from
        ``state_at(t_switch)``, then :meth:`splice` the plan in at ``t_switch``.
        """
        return self._state_at(float(finite_array(time, 'time', ndim=0)), self._pending)

    def _state_at(self, time, pending):
        """:meth:`state_at` with ``pending`` ([(switch time, trajectory)]) still to come."""
        trajectory = self._playing_at(time, pending)
        if trajectory is None or time < trajectory.start_time:
            return self.state.copy()
        p, v, a, _ = trajectory.at_time(min(time, trajectory.end_time))
        return State(p, v, a)

    def _playing_at(self, time, pending):
        """
        Return the trajectory that will be played at ``time``.

        The latest of ``pending`` due by then, else the one being played (None when holding).
        """
        for at_time, trajectory in reversed(pending):
            if time >= at_time:
                return trajectory
        return self._motion if self._playing else None

    @property
    def pending_switch_times(self):
        """Return the generator times of the splices still to come, in order."""
        return [at_time for at_time, _ in self._pending]

    def splice(self, trajectory, at_time, *, limits=None):
        """
        Switch to ``trajectory`` at generator time ``at_time`` (strictly after now).

        The motion being played, and the splices already pending before ``at_time``, continue
        until then; splices pending at or after ``at_time`` are dropped (they were planned from
        a state this switch replaces). ``trajectory`` (shifted to start at ``at_time``) must
        start at :meth:`state_at` ``(at_time)`` within 1e-6, so the stream stays continuous
        in position, velocity and acceleration whatever the order of the splices. Raises
        InvalidInputError when ``at_time`` has already passed (the caller planned too slowly:
        retry later); nothing changes then. Returns the trajectory as it will be played (on
        the generator clock). ``limits``: as for :meth:`follow` (the jerk carried for brakes
        is the higher of the motion's until the switch and the trajectory's).
        """
        at_time = float(finite_array(at_time, 'at_time', ndim=0))
        if at_time <= self.time + 1e-12:
            raise InvalidInputError(
                f'splice time {at_time:.6f} s has passed (generator time {self.time:.6f} s)')
        self._check_joints(trajectory)
        kept = [entry for entry in self._pending if entry[0] < at_time]
        expected = self._state_at(at_time, kept)
        self._check_start(trajectory, expected)
        shifted = self.ending_at_rest(trajectory.shifted(at_time - trajectory.start_time))
        self._pending = kept + [(at_time, shifted)]
        self.working = True
        carried = self._jerk_above(limits)
        if carried is not None:
            self._carried_jerk = (carried if self._carried_jerk is None
                                  else np.maximum(carried, self._carried_jerk))
        return shifted

    @property
    def trajectory(self):
        """
        Return what is being played (or was last, until :meth:`hold`) as a core Trajectory.

        The Trajectory is on the generator clock; None before the first command. A retarget's
        or stop's is converted from ruckig's phases on first access.
        """
        motion = self._motion
        return motion.trajectory if isinstance(motion, RuckigMotion) else motion

    def retarget(self, positions, velocities=None, accelerations=None):
        """
        Plan with ruckig from the commanded state to the target and follow it at once.

        Returns the :class:`~.ruckig_motion.RuckigMotion` played (generator-clock time:
        ``start_time``, ``end_time``, ``duration``, ``at_time``; its ``trajectory`` is the
        exact core Trajectory). A target with a velocity or acceleration is followed by a
        jerk-limited stop (:meth:`ending_at_rest`); one at rest needs none: ruckig ends
        exactly in the target state. With position limits, a motion that would take a joint
        beyond them (an overshoot on the way, or the stop after a target passed moving) is
        refused with an InfeasibleError naming the joint; the motion in progress goes on.
        """
        motion = self._motion_to(self._commanded(), self.time, positions, velocities,
                                 accelerations, settle=True)
        self._load(motion)
        return motion

    def motion_to(self, state, positions, velocities=None, accelerations=None):
        """
        Return the motion :meth:`retarget` would play from ``state`` (any State), not played.

        Pure look-ahead, like :meth:`stopping_trajectory`: what the generator plays does not
        change. The RuckigMotion starts at time 0, with the tail and the position-limit check
        of :meth:`retarget`. Not thread-safe with the generator's own commands (the two share
        ruckig's input objects): a thread that looks ahead keeps a generator of its own.
        """
        if not isinstance(state, State):
            raise InvalidInputError(f'state must be a State, got {type(state).__name__}')
        start = check_state(state.positions, state.velocities, state.accelerations,
                            self.joint_names, 'state')
        return self._motion_to(start, 0.0, positions, velocities, accelerations)

    def _motion_to(self, start, start_time, positions, velocities, accelerations,
                   settle=False):
        """Plan the motion of :meth:`retarget` from ``start`` ((p, v, a)) at ``start_time``."""
        target = check_target(positions, velocities, accelerations, self.bounds,
                              self.joint_names, 'target')
        problems = self._problems_from(start)
        result = problems.target.calculate(start, target,
                                           output=self._ruckig.Trajectory(self.n_joints))
        motion = RuckigMotion(result, self.joint_names, method='ruckig', start_time=start_time)
        if velocities is not None or accelerations is not None:
            motion = self._motion_ending_at_rest(motion)
        if self._position_bounds is not None:
            self._check_excursion(motion, start[0], target[1])
        if settle:  # played: a carried jerk the new motion no longer needs is dropped
            self._problems_from(start, settle=True)
        return motion

    def _check_excursion(self, motion, start_positions, target_velocities):
        """
        Raise InfeasibleError when ``motion`` takes a joint beyond its position limits.

        Ruckig is not given position limits: from a fast motion the way to a target may
        overshoot it, and a target passed with a velocity is followed by a stop beyond it.
        Each section's exact position range (:func:`~.ruckig_convert.position_range`; the
        extrema's times, :func:`~.ruckig_convert.position_extrema`, only for the message) is
        compared with the bounds, widened to the start position of a joint that starts
        beyond one (a motion may bring it back, not take it further). The error names the
        target's field: its positions for an overshoot on the way, its velocities (or
        accelerations, when the joint passes the target at rest) for the stop after it.
        """
        bounds = self._position_bounds
        start = np.asarray(start_positions, dtype=float)
        lower = np.minimum(bounds[0], start) - POSITION_TOLERANCE
        upper = np.maximum(bounds[1], start) + POSITION_TOLERANCE
        section = motion
        while section is not None:
            table, _, duration = phases_of(section.ruckig_trajectory)
            lows, highs = position_range(table, duration)
            beyond = (lows < lower) | (highs > upper)
            if beyond.any():
                lows, highs, low_times, high_times = position_extrema(table, duration)
                j = int(np.argmax(beyond))
                low = lows[j] < lower[j]
                value, local = (lows[j], low_times[j]) if low else (highs[j], high_times[j])
                bound = bounds[0 if low else 1][j]
                at = section.start_time - motion.start_time + local
                name = self.joint_names[j]
                if section is motion:
                    cause = (f"target.positions of joint '{name}' cannot be reached within "
                             'its position limits from the motion in progress')
                else:
                    field = 'velocities' if target_velocities[j] else 'accelerations'
                    cause = (f"target.{field} of joint '{name}' leave no room to stop after "
                             'the target within its position limits')
                raise InfeasibleError(
                    f'{cause}: the motion reaches {value:.6g} at t = {at:.3f} s, beyond its '
                    f'position limit {bound:.6g}')
            section = section.tail

    def stop(self):
        """
        Jerk-limited stop to rest from the commanded state, followed at once; then holds.

        Ruckig's velocity interface with target velocity and acceleration zero: the
        time-optimal braking profile, the joints synchronised to stop together; when ruckig
        finds no synchronised profile (a state far outside limits lowered during the motion),
        each joint brakes on its own time-optimal profile. Returns the stopping
        :class:`~.ruckig_motion.RuckigMotion` (generator time; its ``trajectory`` is the
        exact core Trajectory).
        """
        start = self._commanded()
        result = self._problems_from(start, settle=True).stop(start, self._ruckig, self.n_joints)
        motion = RuckigMotion(result, self.joint_names, method='ruckig_stop',
                              start_time=self.time)
        self._load(motion)
        return motion

    def _motion_ending_at_rest(self, motion):
        """:meth:`ending_at_rest` for a RuckigMotion: a stop from its end state as its tail."""
        p, v, a, _ = motion.at_time(motion.end_time)
        if max(np.abs(v).max(), np.abs(a).max()) <= REST_TOLERANCE:
            return motion
        result = self._problems.stop((p.tolist(), v.tolist(), a.tolist()), self._ruckig,
                                     self.n_joints)
        return motion.then(RuckigMotion(result, self.joint_names, method='ruckig_stop',
                                        start_time=motion.end_time))

    def set_limits(self, limits):
        """
        Set new limits for what is planned from now on (retarget, stop, look-ahead stops).

        The motion being played keeps its plan. While it moves, a plan from a state that the
        new limits would have to brake back within them (an acceleration beyond the new
        limit, or a velocity that ramping the acceleration to zero at the new jerk limit
        takes beyond its limit) brakes at the jerk limit the motion was planned with, when
        that is higher: with a lower jerk the acceleration would take longer to ramp down,
        and the velocity would overshoot even the limits the motion was planned with (a jerk
        scaled down with ``acceleration_scaling``, say). The jerk carried is the highest of
        the limits the motions played since the stream was last at rest were planned with
        (a trajectory followed or spliced in says its own, ``limits``); it is dropped at rest.
        The stream stays within the higher of the two sets of limits, and within the new ones
        once braked.
        """
        bounds = check_limits_for_ruckig(limits, self.joint_names)
        carried = None
        if self.working:
            carried = self.bounds[4] if self._carried_jerk is None else np.maximum(
                self._carried_jerk, self.bounds[4])
            if not (carried > bounds[4]).any():
                carried = None
        self._carried_jerk = carried
        self.bounds = bounds
        self.limits = limits
        self._position_bounds = _position_bounds(limits)
        self._problems = _Problems(self.joint_names, self.bounds)

    def limits_from(self, state):
        """
        Return the :class:`~traj_node.core.request.Limits` to plan a motion from ``state`` with.

        The limits in force, or, when :meth:`set_limits` lowered the jerk during the motion and
        ``state`` needs a brake under the new limits, the same limits at the jerk the motion was
        planned with: what the generator's own stops and retargets use (see
        :meth:`set_limits`), for a plan made elsewhere from a state of this motion (a goal
        planned from :meth:`state_at` a switch time).
        """
        if not isinstance(state, State):
            raise InvalidInputError(f'state must be a State, got {type(state).__name__}')
        if self._carried_jerk is None or not self._needs_brake(
                state.velocities, state.accelerations):
            return self.limits
        from dataclasses import replace  # local: only after limits changed mid-motion

        return replace(self.limits,
                       max_jerk=np.maximum(self.bounds[4], self._carried_jerk))

    def _jerk_above(self, limits):
        """Return ``limits``' jerk limit (n,) when above the generator's somewhere, else None."""
        if limits is None or limits.max_jerk is None:
            return None
        jerk = np.maximum(np.asarray(limits.max_jerk, dtype=float), self.bounds[4])
        return jerk if (jerk > self.bounds[4]).any() else None

    def _needs_brake(self, velocities, accelerations):
        """
        Return whether a state must be braked back within the limits in force.

        Its acceleration is beyond them, or ramping it to zero at the jerk limit takes the
        velocity beyond them.
        """
        vmax, vmin, amax, amin, jmax = self.bounds
        v = np.asarray(velocities, dtype=float)
        a = np.asarray(accelerations, dtype=float)
        slack = 1e-9 * np.maximum(1.0, np.abs(amax))
        ramp = v + a * np.abs(a) / (2 * jmax)  # the velocity once a is ramped to 0 at jmax
        return bool(((a > amax + slack) | (a < amin - slack) | (ramp > vmax * (1 + 1e-9))
                     | (ramp < vmin * (1 + 1e-9))).any())

    def _problems_from(self, start, settle=False):
        """
        Return the ruckig problems to plan from ``start`` ((p, v, a) lists) with.

        Those of the limits in force, or, when :meth:`set_limits` lowered the jerk during the
        motion and ``start`` needs a brake under the new limits, the same limits at the
        carried jerk. ``settle``: the plan is played from now on; a plan from a state within
        the new limits forgets the carried jerk (all it plays is within them).
        """
        if self._carried_jerk is None:
            return self._problems
        if not self._needs_brake(start[1], start[2]):
            if settle:
                self._carried_jerk = None
            return self._problems
        vmax, vmin, amax, amin, jmax = self.bounds
        jerk = np.maximum(jmax, self._carried_jerk)
        braking = self._problems.braking
        if braking is None or not np.array_equal(braking.bounds[4], jerk):
            braking = self._problems.braking = _Problems(
                self.joint_names, (vmax, vmin, amax, amin, jerk))
        return braking

    def stopping_trajectory(self, state, start_time=0.0):
        """
        Return the jerk-limited stop from ``state`` (any State) as a Trajectory.

        The stop starts at ``start_time``; what the generator plays does not change (for
        look-ahead planning: stop from :meth:`state_at` a switch time, then go on from rest).
        """
        if not isinstance(state, State):
            raise InvalidInputError(f'state must be a State, got {type(state).__name__}')
        start = check_state(state.positions, state.velocities, state.accelerations,
                            self.joint_names, 'state')
        start_time = float(finite_array(start_time, 'start_time', ndim=0))
        result = self._problems_from(start).stop(start, self._ruckig, self.n_joints)
        return to_trajectory(result, self.joint_names, method='ruckig_stop',
                             start_time=start_time)

    def hold(self):
        """Hold the current position from now on (only valid at rest)."""
        self._require_rest('hold()')
        self._carried_jerk = None
        self.state = State.at_rest(self.state.positions)
        self._motion = None
        self.working = False
        self._clear_cache()

    # -- the cycle -------------------------------------------------------------------------
    def step(self, periods=1):
        """
        Advance the clock by ``periods`` control periods and return the setpoint then.

        ``periods`` defaults to one; the setpoint is the one at the new time.

        A caller that missed deadlines passes how many periods really elapsed, so the
        generator clock keeps following the wall clock and the motion is sampled at its real
        time (the setpoints skipped are simply not commanded); the clock stays an exact
        multiple of ``period_s``.
        """
        if periods != 1:
            if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or (
                    periods < 1):
                raise InvalidInputError(f'periods is {periods!r}: must be an integer >= 1')
            periods = int(periods)
        self._steps += periods
        t = self._steps * self.period_s
        self.time = t
        while self._pending and t >= self._pending[0][0]:
            self._load(self._pending.pop(0)[1], keep_pending=True)
        if not self._playing:
            s = self.state
            return Setpoint(s.positions, s.velocities, s.accelerations, t, bool(self._pending))
        if t < self._start:
            # Scheduled start not reached: hold (at rest, checked in follow()).
            s = self.state
            return Setpoint(s.positions, s.velocities, s.accelerations, t, True)
        positions, velocities, accelerations = self._player.sample(t)
        working = t < self._end - 1e-12
        if not working:
            self._playing = False  # past the end: hold the final state from now on
            working = bool(self._pending)  # a spliced motion is still to come
            if not working:
                self._carried_jerk = None  # at rest: no brake needs an earlier jerk
        self.state = State(positions, velocities, accelerations)
        self.working = working
        return Setpoint(positions, velocities, accelerations, t, working)

    # -- internals ---------------------------------------------------------------------------
    def _commanded(self):
        return self.state.lists()

    def ending_at_rest(self, trajectory):
        """
        Return ``trajectory``, followed by a jerk-limited stop when it ends moving.

        ``trajectory``, followed by a jerk-limited stop when it ends moving (e.g. a target
        with a velocity): past the end the generator holds, which needs rest, so the stream
        never shows a fixed position with a non-zero velocity. Runs outside step(). Public so
        that a caller can check what will really be played (e.g. against position limits)
        before :meth:`follow` or :meth:`splice`.
        """
        p, v, a, _ = trajectory.at_time(trajectory.end_time)
        if max(np.abs(v).max(), np.abs(a).max()) <= REST_TOLERANCE:
            return trajectory
        tail = self.stopping_trajectory(State(p, v, a), start_time=trajectory.end_time)
        return Trajectory.concatenate([trajectory, tail], method=trajectory.method)

    def _check_joints(self, trajectory):
        if not isinstance(trajectory, Trajectory):
            raise InvalidInputError(
                f'trajectory must be a core Trajectory, got {type(trajectory).__name__}')
        if trajectory.joint_names != self.joint_names:
            raise InvalidInputError(
                f'trajectory has joints {trajectory.joint_names}: the generator drives '
                f'{self.joint_names}')

    def _check_start(self, trajectory, state):
        """Check that the trajectory's start state equals ``state`` (1e-6 abs) in p, v and a."""
        p, v, a, _ = trajectory.at_time(trajectory.start_time)
        for field, want, got in (('positions', state.positions, p),
                                 ('velocities', state.velocities, v),
                                 ('accelerations', state.accelerations, a)):
            gap = np.abs(got - want)
            if (gap > START_STATE_TOLERANCE).any():
                j = int(np.argmax(gap))
                raise InvalidInputError(
                    f"trajectory start {field} of joint '{self.joint_names[j]}' is {got[j]:.9g}"
                    f' but the commanded state is {want[j]:.9g}: they must match within '
                    f'{START_STATE_TOLERANCE} (plan from the commanded state)')

    def _require_rest(self, what):
        moving = np.maximum(np.abs(self.state.velocities), np.abs(self.state.accelerations))
        if (moving > REST_TOLERANCE).any():
            j = int(np.argmax(moving))
            raise InvalidInputError(
                f"{what} needs the commanded state at rest: joint '{self.joint_names[j]}' has "
                f'velocity {self.state.velocities[j]:.6g} and acceleration '
                f'{self.state.accelerations[j]:.6g} (stop() first)')

    def _clear_cache(self):
        self._pending = []  # [(switch time, trajectory)], in time order
        self._playing = False
        self._player = None
        self._start = self._end = 0.0

    def _load(self, motion, keep_pending=False):
        """
        Start playing ``motion`` (a Trajectory or a RuckigMotion).

        O(1): a Trajectory's segment matrices are built as the stream reaches them. A new
        command (not a due splice) cancels the splices pending.
        """
        self._player = (motion if isinstance(motion, RuckigMotion)
                        else _TrajectoryPlayer(motion))
        self._playing = True
        if not keep_pending:
            self._pending = []
        self._start = motion.start_time
        self._end = motion.end_time
        self._motion = motion
        self.working = True


def _position_bounds(limits):
    """Return ``(lower, upper)`` (n,) of ``limits`` with a finite position bound, else None."""
    if not limits.has_positions:
        return None
    return (np.asarray(limits.min_position, dtype=float),
            np.asarray(limits.max_position, dtype=float))


class _Problems:
    """
    The ruckig problems of one set of limits: a retarget and the stops.

    ``braking`` holds, once needed, those of the same limits at a carried jerk
    (:meth:`OnlineGenerator.set_limits`).
    """

    def __init__(self, joint_names, bounds):
        self.joint_names = joint_names
        self.bounds = bounds
        self.target = RuckigProblem(joint_names, bounds)
        self.synchronised_stop = RuckigProblem(joint_names, bounds, velocity_interface=True)
        self.own_stops = None  # every joint on its own profile: built at the first need
        self.braking = None

    def stop(self, start, ruckig, n):
        """
        Return ruckig's stop from ``start`` ((p, v, a)) into a new ``ruckig.Trajectory``.

        The joints stop together (time synchronisation); when ruckig finds no such profile,
        each joint stops on its own time-optimal one, which exists from any state.
        """
        zeros = [0.0] * n
        try:
            return self.synchronised_stop.calculate(start, (zeros, zeros, zeros),
                                                    output=ruckig.Trajectory(n))
        except InfeasibleError:
            if self.own_stops is None:
                self.own_stops = RuckigProblem(self.joint_names, self.bounds,
                                               synchronization='none', velocity_interface=True)
            return self.own_stops.calculate(start, (zeros, zeros, zeros),
                                            output=ruckig.Trajectory(n))


class _TrajectoryPlayer:
    """
    The segments of a core Trajectory in playing order, for :meth:`OnlineGenerator.step`.

    A monotone index: the stream only moves forward.
    """

    def __init__(self, trajectory):
        self.coefficients = trajectory.coefficients  # (K, n, d + 1)
        self.breaks = trajectory.breaks
        self.end_time = trajectory.end_time
        self.k = 0
        self.start = 0.0
        self.end = -math.inf  # the segment's end: a matrix is built at the first sample
        self.matrix = None
        self.powers = np.empty(self.coefficients.shape[-1])

    def sample(self, time):
        """
        Return ``(3, n)``: positions, velocities and accelerations at ``time``.

        The time is clamped to the trajectory; times only move forward.
        """
        if time >= self.end:
            # (d + 1, 3n): [q, q', q''] of the segment, built once as the stream enters it.
            breaks, k = self.breaks, self.k
            last = len(breaks) - 2
            while k < last and time >= breaks[k + 1]:
                k += 1
            self.k = k
            self.start = float(breaks[k])
            self.end = float(breaks[k + 1]) if k < last else math.inf
            self.matrix = derivative_table(self.coefficients[k:k + 1], (0, 1, 2))[0]
        tau = min(time, self.end_time) - self.start
        powers = self.powers
        power = 1.0
        for i in range(len(powers)):
            powers[i] = power
            power *= tau
        return (powers @ self.matrix).reshape(3, -1)
