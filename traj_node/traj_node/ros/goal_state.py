"""
A goal's life as one explicit state machine.

The machine is :class:`GoalState`, :class:`GoalEvent` and the pure :func:`transition`
``(state, event) -> (state, status)``.

Every goal the node hears of (topic, service or action) is one :class:`Goal` record whose
``state`` only ever changes through :func:`transition`; the status it returns, if any, is the
one message published for that change. Final states absorb every later event without a
status, so a goal is reported final exactly once whatever races between the stream, the
planner and the services::

    RECEIVED --plan--> PLANNING --planned--> SCHEDULED --start--> ACTIVE --finish--> SUCCEEDED
       |                 |  (accepted)          | (executing)        |
       |superseded       |fail: REJECTED        +---- pause ----> PAUSED --resume--> RESUMING
       v                 |stop/pause: STOPPED   |                    |                 |
    SUPERSEDED           |                      +-- preempt: PREEMPTED, stop: STOPPED  |
                                                |                  planned (resumed) <-+
                                                +-- arrive --> SETTLING --settled--> SUCCEEDED

A goal checked against tolerances on the measured state (an action goal) does not succeed
when the stream reaches its end: it arrives (``arrive``) in ``SETTLING``, and succeeds once the
measured state is within its goal tolerance (``settled``). ``abort`` (a path or goal
tolerance violated) ends it ``ABORTED`` from ``SCHEDULED``, ``ACTIVE`` or ``SETTLING``;
``cancel`` (its client cancelled it) ends any goal not yet final ``CANCELED``.

``RECEIVED``: in the intake, not yet planned (a newer goal arriving then supersedes it).
``PLANNING``: being planned. ``SCHEDULED``: accepted, spliced in for a later switch time (or
a future header stamp); the running motion goes on until then. ``ACTIVE``: being played.
``PAUSED``: held at rest, its remaining waypoints remembered. ``RESUMING``: a paused goal being
re-planned (a refused resume returns it to ``PAUSED``). ``SETTLING``: the commanded motion
has ended; the measured state is not yet within the goal tolerance.
"""

from dataclasses import dataclass, field
import enum

import numpy as np

OK, WARN, ERROR = 0, 1, 2


class GoalState(enum.Enum):
    RECEIVED = 'received'
    PLANNING = 'planning'
    SCHEDULED = 'scheduled'
    ACTIVE = 'active'
    PAUSED = 'paused'
    RESUMING = 'resuming'
    SETTLING = 'settling'
    SUCCEEDED = 'succeeded'
    PREEMPTED = 'preempted'
    STOPPED = 'stopped'
    REJECTED = 'rejected'
    SUPERSEDED = 'superseded'
    ABORTED = 'aborted'
    CANCELED = 'canceled'

    @property
    def final(self):
        return self in FINAL_STATES


FINAL_STATES = frozenset({GoalState.SUCCEEDED, GoalState.PREEMPTED, GoalState.STOPPED,
                          GoalState.REJECTED, GoalState.SUPERSEDED, GoalState.ABORTED,
                          GoalState.CANCELED})


class GoalEvent(enum.Enum):
    PLAN = 'plan'                # the planner takes the goal
    SUPERSEDE = 'supersede'      # a newer goal arrived before this one was planned
    PLANNED = 'planned'          # the plan is in the stream (now, or at a later switch)
    FAIL = 'fail'                # the goal cannot run (reason)
    START = 'start'              # the stream reached the goal's start
    FINISH = 'finish'            # the stream reached the goal's end
    PREEMPT = 'preempt'          # a newer goal took over
    STOP = 'stop'                # ~/stop, or shutdown
    PAUSE = 'pause'              # ~/pause true
    RESUME = 'resume'            # ~/pause false: re-plan a paused goal
    RESUME_FAILED = 'resume_failed'  # the resume was refused: the goal stays paused
    ARRIVE = 'arrive'            # the stream reached the end of a goal checked on arrival
    SETTLED = 'settled'          # the measured state is within the goal tolerance
    ABORT = 'abort'              # a tolerance on the measured state was violated
    CANCEL = 'cancel'            # the goal's client cancelled it


@dataclass(frozen=True)
class GoalStatus:
    """
    One published change of a goal's state.

    ``state`` is the name clients see on ``~/status``: accepted, rejected, superseded,
    executing, settling, succeeded, preempted, stopped, paused, resumed, aborted, canceled.
    """

    goal_id: str
    state: str
    level: int = OK
    duration: float = None
    reason: str = ''
    # The TrajectoryError behind a rejected plan (its kind, sample and pose give an action's
    # result code), or None; not published.
    error: object = field(default=None, compare=False, repr=False)

    @property
    def message(self):
        return f'{self.state}: {self.reason}' if self.reason else self.state

    @property
    def final(self):
        return self.state in FINAL_STATUS_NAMES


FINAL_STATUS_NAMES = frozenset(state.value for state in FINAL_STATES)

S, E = GoalState, GoalEvent
# (state, event) -> (next state, published name or None, level). Pairs not listed are
# programming errors (TransitionError); final states absorb everything (no status).
TABLE = {
    (S.RECEIVED, E.PLAN): (S.PLANNING, None, OK),
    (S.RECEIVED, E.SUPERSEDE): (S.SUPERSEDED, 'superseded', WARN),
    (S.RECEIVED, E.FAIL): (S.REJECTED, 'rejected', ERROR),
    (S.RECEIVED, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.RECEIVED, E.PAUSE): (S.STOPPED, 'stopped', WARN),
    (S.PLANNING, E.PLANNED): (S.SCHEDULED, 'accepted', OK),
    (S.PLANNING, E.FAIL): (S.REJECTED, 'rejected', ERROR),
    (S.PLANNING, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.PLANNING, E.PAUSE): (S.STOPPED, 'stopped', WARN),
    (S.SCHEDULED, E.START): (S.ACTIVE, 'executing', OK),
    (S.SCHEDULED, E.PREEMPT): (S.PREEMPTED, 'preempted', WARN),
    (S.SCHEDULED, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.SCHEDULED, E.PAUSE): (S.PAUSED, 'paused', OK),
    (S.ACTIVE, E.FINISH): (S.SUCCEEDED, 'succeeded', OK),
    (S.ACTIVE, E.PREEMPT): (S.PREEMPTED, 'preempted', WARN),
    (S.ACTIVE, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.ACTIVE, E.PAUSE): (S.PAUSED, 'paused', OK),
    (S.PAUSED, E.RESUME): (S.RESUMING, None, OK),
    (S.PAUSED, E.PREEMPT): (S.PREEMPTED, 'preempted', WARN),
    (S.PAUSED, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.PAUSED, E.PAUSE): (S.PAUSED, None, OK),
    (S.RESUMING, E.PLANNED): (S.SCHEDULED, 'resumed', OK),
    (S.RESUMING, E.RESUME_FAILED): (S.PAUSED, None, OK),
    (S.RESUMING, E.PAUSE): (S.PAUSED, None, OK),  # it never moved again: still paused
    (S.RESUMING, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.RESUMING, E.PREEMPT): (S.PREEMPTED, 'preempted', WARN),
    (S.ACTIVE, E.ARRIVE): (S.SETTLING, 'settling', OK),
    (S.SETTLING, E.SETTLED): (S.SUCCEEDED, 'succeeded', OK),
    (S.SETTLING, E.PREEMPT): (S.PREEMPTED, 'preempted', WARN),
    (S.SETTLING, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.SETTLING, E.PAUSE): (S.SETTLING, None, OK),  # at rest already: nothing to pause
    (S.SCHEDULED, E.ABORT): (S.ABORTED, 'aborted', ERROR),
    (S.ACTIVE, E.ABORT): (S.ABORTED, 'aborted', ERROR),
    (S.SETTLING, E.ABORT): (S.ABORTED, 'aborted', ERROR),
}
# A client's cancel ends any goal that is not final yet.
TABLE.update({(state, E.CANCEL): (S.CANCELED, 'canceled', WARN)
              for state in S if state not in FINAL_STATES})
del S, E


class TransitionError(RuntimeError):
    """An event that cannot happen in a state: a bug in the caller, never a bad input."""


def transition(state, event, goal_id, reason='', duration=None):
    """
    ``(next state, GoalStatus or None)`` for ``event`` in ``state``.

    Pure: no clock, no threads. The status carries ``reason`` and ``duration`` (the planned
    duration, for accepted/resumed/executing/succeeded). A final state absorbs any event:
    ``(state, None)``.
    """
    if state.final:
        return state, None
    try:
        following, name, level = TABLE[(state, event)]
    except KeyError:
        raise TransitionError(
            f"goal {goal_id}: event '{event.value}' cannot happen in state "
            f"'{state.value}'") from None
    if name is None:
        return following, None
    return following, GoalStatus(goal_id, name, level, duration=duration, reason=reason)


@dataclass(eq=False)
class Goal:
    """
    The one record of a goal: its state and what playing, pausing and resuming it need.

    ``start_time``/``end_time`` (generator clock, s) and ``waypoint_times`` (N,) are set when
    it is planned; ``waypoints`` holds its N full-joint waypoints (positions, given
    velocities/accelerations, and for a Cartesian goal its poses and their planner) so that a
    pause can remember the ones not yet passed; ``resume`` is what a resume re-plans.
    """

    goal_id: str
    kind: str = 'joint'          # "joint" or "cartesian"
    state: GoalState = GoalState.RECEIVED
    request: object = None       # the JointGoal, or the Cartesian poses, as received
    start_time: float = None
    end_time: float = None
    waypoints: object = None
    waypoint_times: np.ndarray = field(default=None, repr=False)
    resume: object = None
    status: GoalStatus = None    # the last status published for it
    outcome: GoalStatus = None   # what a cancelled planning of it returns to its planner
    tolerances: object = None    # checked against the measured state (an action goal), or None
    listener: object = None      # called with each of its statuses (under the runner's lock)

    @property
    def duration(self):
        if self.start_time is None or self.end_time is None:
            return None
        return self.end_time - self.start_time

    def fire(self, event, reason='', duration=None):
        """Apply ``event``; returns the status to publish (or None)."""
        self.state, status = transition(self.state, event, self.goal_id, reason,
                                        self.duration if duration is None else duration)
        if status is not None:
            self.status = status
        return status
