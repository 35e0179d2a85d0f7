"""
What the node's action servers share: their goals are goals of the runner.

``~/follow_joint_trajectory`` (:mod:`.follow_trajectory`) and ``~/execute_cartesian``
(:mod:`.cartesian_action`) each turn an action goal into a runner goal and the runner's final
status into the action's result. The sequence around that is the same for both, and lives here
in :class:`GoalActionServer`:

1. the goal callback refuses every goal while a lifecycle node is not active, and otherwise
   asks the server's :meth:`~GoalActionServer.refusal` (the checks of the message alone); a
   refused goal is REJECTED, with its reason on ``~/status``;
2. the execute callback makes the goal's :class:`ActionGoal` record first (so that a cancel
   from then on finds it), asks the server to :meth:`~GoalActionServer.prepare` the goal again
   (what may have changed since it was accepted), enqueues it in the runner, waits for its
   final status and sets the result from it (:meth:`~GoalActionServer.result`); a goal the
   second check refuses is ABORTED (CANCELED when its cancel is pending), with its reason on
   ``~/status``;
3. a cancel is accepted for any goal not yet ended, also one the runner does not have yet;
4. feedback is published at ``feedback_rate`` for the goals executing
   (:meth:`~GoalActionServer.feedback`).
"""

import threading

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import RCLError
from rclpy.task import Future

# Why a lifecycle node that is not active refuses goals (see .lifecycle_node).
NOT_ACTIVE = 'the node is not active: goals are taken in the active state only'


class ActionGoal:
    """
    What the server knows of one accepted goal.

    The runner's id, its final status (a Future completed from the runner's lock by
    :meth:`listen`), and its statuses so far. A cancel that comes before the runner has the
    goal is accepted and applied once it has it (:meth:`started`).
    """

    def __init__(self, handle, executor):
        self.handle = handle
        self.goal_id = None
        self.final = Future(executor=executor)
        # A done callback makes completing the Future wake the executor at once.
        self.final.add_done_callback(lambda _: None)
        self.due = None  # a canceled goal's wait for its result (see outcome)
        self.stop_epoch = None  # the runner's motion epoch when the goal ended canceled
        self.runner = None  # the runner the goal is enqueued in (set before it is)
        self.executing = False
        self.in_motion = False  # accepted (scheduled, playing or paused), not settling
        self.cancel_pending = False
        self.lock = threading.Lock()  # goal_id and cancel_pending

    def listen(self, status):
        if status.state in ('accepted', 'resumed'):
            self.in_motion = True
        elif status.state == 'settling':
            self.in_motion = False
        if status.state in ('executing', 'settling'):
            self.executing = True
        if status.final and not self.final.done():
            if status.state == 'canceled' and self.runner is not None:
                # Emitted under the runner's lock, right after the cancel's stop: the epoch
                # of that stop, before anything else can replace it.
                self.stop_epoch = self.runner.motion_epoch
            self.final.set_result(status)

    async def outcome(self, runner, executor):
        """
        Return the final status of the goal once its result may be set.

        A canceled goal's result waits for rclpy to have taken the cancel (the handle is
        canceling: only then can it end CANCELED) and, when the cancel stopped the motion the
        goal was in, for that stop to be over: at rest, or something else has taken over the
        motion (a newer goal, servo targets, another stop). The feedback timer's
        :meth:`wants_feedback` sees both.
        """
        final = await self.final
        if self.stop_epoch is None:
            self.stop_epoch = runner.motion_epoch
        if final.state == 'canceled' and not self._result_due(runner):
            self.due = Future(executor=executor)
            self.due.add_done_callback(lambda _: None)
            await self.due
        return final

    def _result_due(self, runner):
        """Return whether a canceled goal's result may be set (see :meth:`outcome`)."""
        if not self.handle.is_cancel_requested:
            return False
        # A cancel that stops the motion clears its goals (no goal is active while it brakes):
        # an active goal is a newer one that took over, or one the motion still plays (the
        # canceled goal was replaced at a later switch: no stop to wait for). A servo target
        # takes over with no goal: the motion epoch moves on.
        return (not self.in_motion or not runner.moving or runner.active is not None
                or runner.motion_epoch != self.stop_epoch)

    def wants_feedback(self, runner, commanded):
        """
        Return whether to publish feedback now (executing, not final).

        Called from the feedback timer; completes the wait of :meth:`outcome`.
        """
        if self.due is not None:
            if not self.due.done() and self._result_due(runner):
                self.due.set_result(True)
            return False
        return self.executing and commanded is not None and not self.final.done()

    def started(self, goal_id, runner):
        """Take the runner's id of the goal, and apply a cancel that came before it."""
        with self.lock:
            self.goal_id = goal_id
            pending = self.cancel_pending
        if pending:
            runner.cancel(goal_id)

    def cancel(self, runner):
        """
        Return the CancelResponse to a client's cancel of this goal.

        A goal the runner does not have yet is always canceled (by :meth:`started`), as a
        joint_trajectory_controller accepts the cancel of any goal of its own.
        """
        with self.lock:
            goal_id = self.goal_id
            if goal_id is None:
                self.cancel_pending = True
                return CancelResponse.ACCEPT
        return CancelResponse.ACCEPT if runner.cancel(goal_id) else CancelResponse.REJECT


class ActionGoals:
    """
    An action server's records of its goals (:class:`ActionGoal`), by goal id.

    A record is made by whichever comes first: the goal's execute callback or a cancel of it
    (a client may cancel a goal as soon as it is accepted, before the execute callback has
    run). It is dropped once the goal's result is set, so that a later cancel finds the
    handle no longer active and is refused.
    """

    def __init__(self, make):
        self.make = make  # handle -> a new record
        self.lock = threading.Lock()
        self.by_id = {}

    def get(self, handle):
        """Return the record of ``handle``, made now if it has none and is active, or None."""
        key = bytes(handle.goal_id.uuid)
        with self.lock:
            record = self.by_id.get(key)
            if record is None and handle.is_active:
                record = self.by_id[key] = self.make(handle)
            return record

    def drop(self, handle):
        with self.lock:
            self.by_id.pop(bytes(handle.goal_id.uuid), None)

    def records(self):
        with self.lock:
            return list(self.by_id.values())


class Rejected(Exception):
    """
    The execute callback's second check refused the goal.

    ``result`` is its Result; ``reason`` what ``~/status`` says after the goal's name, as for a
    goal the goal callback refuses.
    """

    def __init__(self, result, reason):
        super().__init__(reason)
        self.result = result
        self.reason = reason


class GoalActionServer:
    """
    An action server on ``node`` (a TrajNode) whose goals are runner goals.

    Subclasses give ``goal_name`` (how ``~/status`` names a refused goal) and the four hooks
    :meth:`refusal`, :meth:`prepare`, :meth:`result` and :meth:`feedback`; ``record`` makes
    the :class:`ActionGoal` (or subclass) of a goal handle.
    """

    goal_name = 'action goal'

    def __init__(self, node, action_type, name, callback_group, record=ActionGoal):
        self.node = node
        self.action_type = action_type
        self.goals = ActionGoals(lambda handle: record(handle, node.executor))
        self.server = ActionServer(
            node, action_type, name, execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=self._on_cancel,
            handle_accepted_callback=self._on_accepted, callback_group=callback_group)
        period = 1.0 / node.config.feedback_rate
        self.timer = node.create_timer(period, self._feedback, callback_group=callback_group)

    # -- the hooks -------------------------------------------------------------------------
    def refusal(self, request):
        """Return why the goal callback refuses ``request`` (the text after its name), or None."""
        return None

    def prepare(self, request, record):
        """
        Check ``request`` again and return how to enqueue it: ``enqueue(runner, listener)``.

        ``enqueue`` returns the runner's goal id. Raises :class:`Rejected` with the result of
        a goal refused now.
        """
        raise NotImplementedError

    def result(self, handle, final):
        """End ``handle`` (succeed, canceled, abort) by the ``final`` status; return its Result."""
        raise NotImplementedError

    def feedback(self, record, commanded, measured):
        """Publish the feedback of an executing goal (``record.handle``)."""

    # -- the callbacks ---------------------------------------------------------------------
    def _on_goal(self, request):
        refusal = NOT_ACTIVE if not self.node.streaming_expected else self.refusal(request)
        if refusal is not None:
            self.node.runner.reject(f'{self.goal_name}: {refusal}')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_accepted(self, handle):
        """
        Start the execute callback of an accepted goal.

        rclpy's own start checks whether the goal was canceled, then moves it to EXECUTING; a
        cancel taken on another executor thread in between makes that transition invalid
        (CANCELING to EXECUTING), and the goal would never get its result. The execute
        callback then runs all the same: it meets the pending cancel and ends the goal
        CANCELED.
        """
        try:
            handle.execute()
        except RCLError:
            if not handle.is_cancel_requested:
                raise
            self.server.notify_execute(handle, None)

    async def _execute(self, handle):
        record = self.goals.get(handle)  # first: a cancel from now on finds it
        try:
            enqueue = self.prepare(handle.request, record)
        except Rejected as rejected:
            # It never reaches the runner: ~/status says why, as for a goal refused at once.
            # A cancel the client sent meanwhile is honoured: the goal ends CANCELED (its
            # result still says why it would not have run), as any goal canceled before it
            # ends.
            self.node.runner.reject(f'{self.goal_name}: {rejected.reason}')
            if handle.is_cancel_requested:
                handle.canceled()
            else:
                handle.abort()
            self.goals.drop(handle)
            return rejected.result
        runner = self.node.runner
        record.runner = runner
        record.started(enqueue(runner, record.listen), runner)
        final = await record.outcome(runner, self.node.executor)
        result = self.result(handle, final)
        self.goals.drop(handle)  # after the result: a cancel now is refused
        return result

    def _on_cancel(self, handle):
        record = self.goals.get(handle)
        return CancelResponse.REJECT if record is None else record.cancel(self.node.runner)

    def _feedback(self):
        records = self.goals.records()
        if not records:
            return
        commanded, measured = self.node.runner.commanded_and_measured()
        for record in records:
            if record.wants_feedback(self.node.runner, commanded):
                self.feedback(record, commanded, measured)

    def destroy(self):
        self.timer.cancel()
        self.server.destroy()
