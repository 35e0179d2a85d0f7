"""The goal state machine from its table: every (state, event) pair, without threads or rclpy."""

import itertools

import pytest
from traj_node.ros.goal_state import (
    ERROR,
    FINAL_STATES,
    Goal,
    GoalEvent,
    GoalState,
    OK,
    transition,
    TransitionError,
    WARN,
)

S, E = GoalState, GoalEvent

# (state, event) -> (next state, status published or None, its level): the whole lifecycle.
EXPECTED = {
    (S.RECEIVED, E.PLAN): (S.PLANNING, None, None),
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
    (S.PAUSED, E.RESUME): (S.RESUMING, None, None),
    (S.PAUSED, E.PREEMPT): (S.PREEMPTED, 'preempted', WARN),
    (S.PAUSED, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.PAUSED, E.PAUSE): (S.PAUSED, None, None),
    (S.RESUMING, E.PLANNED): (S.SCHEDULED, 'resumed', OK),
    (S.RESUMING, E.RESUME_FAILED): (S.PAUSED, None, None),
    (S.RESUMING, E.PAUSE): (S.PAUSED, None, None),
    (S.RESUMING, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.RESUMING, E.PREEMPT): (S.PREEMPTED, 'preempted', WARN),
    (S.ACTIVE, E.ARRIVE): (S.SETTLING, 'settling', OK),
    (S.SETTLING, E.SETTLED): (S.SUCCEEDED, 'succeeded', OK),
    (S.SETTLING, E.PREEMPT): (S.PREEMPTED, 'preempted', WARN),
    (S.SETTLING, E.STOP): (S.STOPPED, 'stopped', WARN),
    (S.SETTLING, E.PAUSE): (S.SETTLING, None, None),
    (S.SCHEDULED, E.ABORT): (S.ABORTED, 'aborted', ERROR),
    (S.ACTIVE, E.ABORT): (S.ABORTED, 'aborted', ERROR),
    (S.SETTLING, E.ABORT): (S.ABORTED, 'aborted', ERROR),
    (S.RECEIVED, E.CANCEL): (S.CANCELED, 'canceled', WARN),
    (S.PLANNING, E.CANCEL): (S.CANCELED, 'canceled', WARN),
    (S.SCHEDULED, E.CANCEL): (S.CANCELED, 'canceled', WARN),
    (S.ACTIVE, E.CANCEL): (S.CANCELED, 'canceled', WARN),
    (S.PAUSED, E.CANCEL): (S.CANCELED, 'canceled', WARN),
    (S.RESUMING, E.CANCEL): (S.CANCELED, 'canceled', WARN),
    (S.SETTLING, E.CANCEL): (S.CANCELED, 'canceled', WARN),
}


@pytest.mark.parametrize('state, event', list(EXPECTED), ids=lambda x: x.value)
def test_each_transition_of_the_table(state, event):
    following, name, level = EXPECTED[(state, event)]
    new_state, status = transition(state, event, '7', reason='why', duration=1.25)
    assert new_state is following
    if name is None:
        assert status is None
    else:
        assert (status.goal_id, status.state, status.level, status.reason, status.duration) == (
            '7', name, level, 'why', 1.25)
        assert status.message == f'{name}: why'
        assert status.final == following.final


@pytest.mark.parametrize('state, event',
                         [(s, e) for s, e in itertools.product(S, E)
                          if not s.final and (s, e) not in EXPECTED],
                         ids=lambda x: x.value)
def test_every_other_event_of_a_live_goal_is_a_programming_error(state, event):
    with pytest.raises(TransitionError,
                       match=f"goal 7: event '{event.value}' cannot happen in state "
                             f"'{state.value}'"):
        transition(state, event, '7')


@pytest.mark.parametrize('state', sorted(FINAL_STATES, key=lambda s: s.value),
                         ids=lambda s: s.value)
def test_a_final_state_absorbs_every_event_without_a_status(state):
    for event in E:
        assert transition(state, event, '7') == (state, None)


def test_the_final_states_are_the_ends_of_the_table():
    ends = {following for following, _, _ in EXPECTED.values()} - {s for s, _ in EXPECTED}
    assert ends == set(FINAL_STATES) == {S.SUCCEEDED, S.PREEMPTED, S.STOPPED, S.REJECTED,
                                         S.SUPERSEDED, S.ABORTED, S.CANCELED}


def test_every_path_through_the_table_publishes_one_first_and_at_most_one_final_status():
    """
    Check that every path publishes one first and at most one final status.

    Every sequence of up to eight legal events from RECEIVED (pause/resume cycles included):
    the first status is accepted, rejected, superseded or stopped, and once a final status is
    out nothing more is published.
    """
    firsts = {'accepted', 'rejected', 'superseded', 'stopped', 'canceled'}
    finals = {'succeeded', 'preempted', 'stopped', 'rejected', 'superseded', 'aborted',
              'canceled'}
    paths = 0

    def walk(state, published, depth):
        nonlocal paths
        if published:
            assert published[0] in firsts
            ends = [k for k, name in enumerate(published) if name in finals]
            assert len(ends) <= 1 and (not ends or ends[0] == len(published) - 1)
        if depth == 0 or state.final:
            paths += 1
            return
        for event in E:
            if (state, event) in EXPECTED:
                following, status = transition(state, event, '1')
                walk(following, published + ([status.state] if status else []), depth - 1)

    walk(S.RECEIVED, [], 8)
    assert paths > 200  # every branch of the table, pause/resume cycles included


def test_a_goal_record_carries_its_planned_duration_into_its_statuses():
    goal = Goal('3', start_time=2.0, end_time=3.5)
    goal.fire(E.PLAN)
    accepted = goal.fire(E.PLANNED)
    assert (accepted.state, accepted.duration) == ('accepted', 1.5)
    assert goal.fire(E.START).duration == 1.5
    assert goal.fire(E.FINISH).state == 'succeeded' and goal.state is S.SUCCEEDED
    assert goal.status.state == 'succeeded'
    assert goal.fire(E.STOP) is None and goal.status.state == 'succeeded'
