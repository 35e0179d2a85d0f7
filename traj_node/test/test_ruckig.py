"""Method ruckig: exact agreement with ruckig, synchronisation, offline via points, errors."""

import ast
import pathlib
import re
import socket

import numpy as np
from numpy.testing import assert_allclose
import pytest
import ruckig
from traj_node.core.errors import InfeasibleError, InvalidInputError, LimitViolationError
from traj_node.core.limits import check_limits, checked_part, extrema, violations
from traj_node.core.planner import plan
from traj_node.core.request import Limits, PlanRequest
from traj_node.core.ruckig_convert import (
    phases_of, position_extrema, position_range, RUCKIG_POSITION_PRECISION, to_trajectory)
from traj_node.core.ruckig_method import plan_ruckig

N = 7
NAMES = [f'j{i}' for i in range(N)]
SYNC = {'time': ruckig.Synchronization.Time, 'phase': ruckig.Synchronization.Phase,
        'none': ruckig.Synchronization.No}


def random_problem(rng, n=N, moving_start=True):
    vmax, amax, jmax = rng.uniform(1, 2, n), rng.uniform(2, 6, n), rng.uniform(10, 40, n)
    a0 = rng.uniform(-0.8, 0.8, n) * amax if moving_start else np.zeros(n)
    # |v0| + a0²/(2 jmax) <= vmax: the start state can brake within the velocity limit.
    v0 = rng.uniform(-0.9, 0.9, n) * (vmax - a0 ** 2 / (2 * jmax)) if moving_start else np.zeros(n)
    return {'p0': rng.uniform(-2, 2, n), 'v0': v0, 'a0': a0, 'p1': rng.uniform(-2, 2, n),
            'vmax': vmax, 'amax': amax, 'jmax': jmax}


def request_of(problem, options=None, target_velocity=None, times=None):
    start = {'positions': problem['p0'], 'velocities': problem['v0'],
             'accelerations': problem['a0']}
    goal = {'positions': problem['p1'], 'velocities': target_velocity}
    if times is not None:
        start['time'], goal['time'] = times
    return PlanRequest.create(
        'ruckig', NAMES[:len(problem['p0'])], [start, goal],
        {'max_velocity': problem['vmax'], 'max_acceleration': problem['amax'],
         'max_jerk': problem['jmax']}, options or {})


def ruckig_reference(problem, sync='time', target_velocity=None, period=None, minimum=None):
    n = len(problem['p0'])
    otg = ruckig.Ruckig(n) if period is None else ruckig.Ruckig(n, period)
    inp, out = ruckig.InputParameter(n), ruckig.Trajectory(n)
    inp.current_position, inp.current_velocity = problem['p0'], problem['v0']
    inp.current_acceleration, inp.target_position = problem['a0'], problem['p1']
    if target_velocity is not None:
        inp.target_velocity = target_velocity
    inp.max_velocity, inp.max_acceleration = problem['vmax'], problem['amax']
    inp.max_jerk = problem['jmax']
    inp.synchronization = SYNC[sync]
    if period is not None:
        inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    if minimum is not None:
        inp.minimum_duration = minimum
    assert otg.calculate(inp, out) == ruckig.Result.Working
    return out


def assert_matches_ruckig(trajectory, reference):
    assert abs(trajectory.duration - reference.duration) <= 1e-9
    times = np.linspace(0.0, reference.duration, 41)
    sample = trajectory.sample(times)
    expected = np.array([np.concatenate(reference.at_time(t)) for t in times])
    got = np.hstack([sample.positions, sample.velocities, sample.accelerations])
    assert_allclose(got, expected, atol=1e-9, rtol=0)


@pytest.mark.parametrize('sync', ['time', 'phase', 'none'])
def test_random_7dof_moving_start_equals_ruckig_and_meets_limits(sync):
    rng = np.random.default_rng({'time': 1, 'phase': 2, 'none': 3}[sync])
    for trial in range(40):
        problem = random_problem(rng)
        target_velocity = rng.uniform(-0.4, 0.4, N) * problem['vmax'] if trial % 2 else None
        request = request_of(problem, {'synchronization': sync}, target_velocity)
        trajectory = plan(request)  # plan() checks the limits exactly
        assert trajectory.method == 'ruckig' and trajectory.degree == 3
        assert_matches_ruckig(trajectory, ruckig_reference(problem, sync, target_velocity))


def test_a_plan_ends_where_ruckig_ends_within_its_position_precision_of_the_target():
    rng = np.random.default_rng(11)
    errors = []
    for _ in range(300):
        problem = random_problem(rng, n=3)
        trajectory = plan(request_of(problem))
        reference = ruckig_reference(problem)
        end = trajectory.at_time(trajectory.end_time)[0]
        assert_allclose(end, reference.at_time(reference.duration)[0], atol=1e-12, rtol=0)
        errors.append(np.abs(end - problem['p1']).max())
    # Within ruckig's precision, and not always exact: the bound is a real one.
    assert max(errors) <= RUCKIG_POSITION_PRECISION
    assert max(errors) > 1e-12


def last_motion_times(trajectory):
    """Per joint, the end of the last piece in which it still accelerates or jerks."""
    moving = np.abs(trajectory.coefficients[:, :, 2:]).max(axis=2) > 1e-12  # (K, n)
    last = np.array([np.nonzero(moving[:, j])[0].max() for j in range(trajectory.n_joints)])
    return trajectory.breaks[last + 1]


def test_time_synchronisation_ends_all_joints_together_and_none_does_not():
    rng = np.random.default_rng(11)
    problem = random_problem(rng, moving_start=False)
    synced = plan(request_of(problem))
    assert_allclose(last_motion_times(synced), synced.duration, atol=1e-9)
    independent = plan(request_of(problem, {'synchronization': 'none'}))
    ends = last_motion_times(independent)
    assert ends.min() < independent.duration - 1e-3
    assert_allclose(ends.max(), independent.duration, atol=1e-9)
    # A joint that has finished holds its final state (rest-to-rest: position constant).
    early = int(np.argmin(ends))
    tail = independent.sample(np.linspace(ends[early], independent.duration, 7))
    assert_allclose(tail.positions[:, early], problem['p1'][early], atol=1e-12)
    assert_allclose(tail.velocities[:, early], 0.0, atol=1e-12)


def test_phase_synchronisation_moves_on_a_straight_line_rest_to_rest():
    rng = np.random.default_rng(12)
    problem = random_problem(rng, moving_start=False)
    problem['vmax'][:] = 1.5  # equal limits give phase sync room; ruckig falls back otherwise
    problem['amax'][:] = 4.0
    problem['jmax'][:] = 20.0
    trajectory = plan(request_of(problem, {'synchronization': 'phase'}))
    positions = trajectory.sample(np.linspace(0, trajectory.duration, 101)).positions
    direction = problem['p1'] - problem['p0']
    offsets = positions - problem['p0']
    fraction = offsets @ direction / (direction @ direction)
    assert_allclose(offsets, np.outer(fraction, direction), atol=1e-9)
    assert fraction[0] == pytest.approx(0) and fraction[-1] == pytest.approx(1)


def test_control_period_rounds_the_duration_up_and_minimum_duration_holds():
    rng = np.random.default_rng(13)
    problem = random_problem(rng)
    trajectory = plan(request_of(problem, {'control_period': 0.01}))
    reference = ruckig_reference(problem, period=0.01)
    assert_matches_ruckig(trajectory, reference)
    assert trajectory.duration / 0.01 == pytest.approx(round(trajectory.duration / 0.01),
                                                       abs=1e-6)
    free = ruckig_reference(problem).duration
    assert trajectory.duration >= free
    slow = plan(request_of(problem, {'minimum_duration': free + 1.5}))
    assert_matches_ruckig(slow, ruckig_reference(problem, minimum=free + 1.5))
    assert slow.duration == pytest.approx(free + 1.5, abs=1e-9)


def test_waypoint_times_act_as_minimum_duration():
    rng = np.random.default_rng(14)
    problem = random_problem(rng, moving_start=False)
    free = plan(request_of(problem)).duration
    timed = plan(request_of(problem, times=(1.0, 1.0 + free + 2.0)))
    assert timed.start_time == 1.0
    assert timed.duration == pytest.approx(free + 2.0, abs=1e-9)
    assert plan(request_of(problem, times=(0.0, 0.1))).duration == pytest.approx(free, abs=1e-9)


def test_asymmetric_limits_are_honoured():
    rng = np.random.default_rng(15)
    problem = random_problem(rng, n=3, moving_start=False)
    problem['p1'] = problem['p0'] - 3.0  # all joints move down: the min_* limits bind
    limits = {'max_velocity': 2.0, 'min_velocity': -0.5, 'max_acceleration': 4.0,
              'min_acceleration': -1.0, 'max_jerk': 20.0}
    request = PlanRequest.create(
        'ruckig', NAMES[:3], [{'positions': problem['p0']}, {'positions': problem['p1']}],
        limits)
    trajectory = plan(request)
    check_limits(trajectory, Limits.create(NAMES[:3], **limits))
    assert_allclose(trajectory.sample(trajectory.duration / 2).velocities, -0.5, atol=1e-9)


# -- via points -------------------------------------------------------------------------
def via_request(rng, n=6, count=5, options=None, half_width=2.0):
    limits = {'max_velocity': rng.uniform(1, 2, n), 'max_acceleration': rng.uniform(2, 6, n),
              'max_jerk': rng.uniform(10, 40, n)}
    waypoints = [{'positions': p} for p in rng.uniform(-half_width, half_width, (count, n))]
    return PlanRequest.create('ruckig', NAMES[:n], waypoints, limits, options or {})


def test_via_points_are_passed_exactly_without_stopping_and_within_limits():
    rng = np.random.default_rng(21)
    for _ in range(4):
        request = via_request(rng)
        trajectory = plan(request)
        check_limits(trajectory, request.limits)
        assert len(trajectory.waypoint_times) == 5
        assert_allclose(trajectory(trajectory.waypoint_times), request.positions, atol=1e-9)
        # No stop at any via: some joint moves or accelerates there. (Where every joint
        # reverses, the fastest motion turns with v = 0 and a != 0: not at rest.)
        via = trajectory.sample(trajectory.waypoint_times[1:-1])
        motion = np.maximum(np.abs(via.velocities), np.abs(via.accelerations))
        assert (motion.max(axis=1) > 0.1).all()
        stopping = plan(PlanRequest.create('ruckig', request.joint_names,
                                           list(request.waypoints), request.limits,
                                           {'via_optimisation': False}))
        assert_allclose(stopping.sample(stopping.waypoint_times).velocities, 0.0, atol=1e-9)
        assert trajectory.duration < stopping.duration


def test_optimised_vias_meet_the_target_on_its_calibrated_suite():
    """
    Check that optimised vias meet the target on its calibrated suite.

    Target: mean duration <= 0.82x stopping at every via on random 6-DoF 5-waypoint paths
    (v 1-2, a 2-6, j 10-40). The target names no waypoint distribution but calibrates its suite
    by topp ~ 0.75x stop; waypoints uniform in [-0.25, 0.25]^6 give 0.745x (bench_via.py).
    A budget the search never reaches makes the result independent of the machine's load.
    """
    rng = np.random.default_rng(3)
    ratios = []
    for _ in range(6):
        request = via_request(rng, half_width=0.25, options={'via_time_budget': 30.0})
        trajectory = plan(request)
        assert_valid_via_plan(trajectory, request)
        ratios.append(trajectory.duration / stop_at_every_via(request).duration)
    assert max(ratios) < 0.95
    assert np.mean(ratios) <= 0.82


def test_via_points_never_touch_the_network(monkeypatch):
    def refuse(*args, **kwargs):
        raise OSError('network access attempted')

    monkeypatch.setattr(socket.socket, 'connect', refuse)
    monkeypatch.setattr(socket, 'create_connection', refuse)
    rng = np.random.default_rng(22)
    for count in (3, 6):
        request = via_request(rng, n=3, count=count)
        trajectory = plan(request)
        assert_allclose(trajectory(trajectory.waypoint_times), request.positions, atol=1e-9)


def test_source_never_assigns_intermediate_positions():
    root = pathlib.Path(__file__).resolve().parents[1]
    for path in [*(root / 'traj_node').rglob('*.py'), *(root / 'bench').rglob('*.py')]:
        text = path.read_text()
        compact = text.replace(' ', '')
        assert 'intermediate_positions=' not in compact, path
        # Nor reached any other way: no name, attribute or keyword of that name in the code,
        # and no string of exactly that name (setattr, getattr); docstrings may mention it.
        for node in ast.walk(ast.parse(text)):
            named = (getattr(node, 'id', None), getattr(node, 'attr', None),
                     getattr(node, 'arg', None), getattr(node, 'value', None))
            assert 'intermediate_positions' not in named, (path, getattr(node, 'lineno', 0))


def test_given_via_velocities_are_kept():
    rng = np.random.default_rng(23)
    request = via_request(rng, n=2, count=3)
    waypoints = list(request.waypoints)
    waypoints[1] = {'positions': waypoints[1].positions, 'velocities': [0.3, -0.2]}
    trajectory = plan(PlanRequest.create('ruckig', request.joint_names, waypoints,
                                         request.limits))
    assert_allclose(trajectory.sample(trajectory.waypoint_times[1]).velocities,
                    [[0.3, -0.2]], atol=1e-9)


# -- errors --------------------------------------------------------------------------------
def test_bad_inputs_are_typed_errors_naming_the_joint():
    rng = np.random.default_rng(31)
    problem = random_problem(rng, n=3)
    with pytest.raises(InvalidInputError, match=r"waypoints\[1\].velocities of joint 'j2' is 9"):
        plan(request_of(problem, target_velocity=[0, 0, 9.0]))
    request = request_of(problem)
    w0, w1 = request.waypoints
    too_fast = {'positions': w1.positions, 'accelerations': [0, -50.0, 0]}
    with pytest.raises(InvalidInputError,
                       match=r"waypoints\[1\].accelerations of joint 'j1' is -50"):
        plan(PlanRequest.create('ruckig', NAMES[:3], [w0, too_fast], request.limits))
    with pytest.raises(InvalidInputError, match='limits.max_jerk is missing'):
        plan(PlanRequest.create('ruckig', NAMES[:3], [w0, w1],
                                {'max_velocity': 1, 'max_acceleration': 1}))
    negative = Limits(max_velocity=np.ones(3), max_acceleration=np.ones(3),
                      max_jerk=np.array([1.0, 1.0, -5.0]))
    with pytest.raises(InvalidInputError, match="limits.max_jerk of joint 'j2' is -5.0"):
        plan(PlanRequest('ruckig', NAMES[:3], (w0, w1), negative, {}))
    short = Limits(max_velocity=np.ones(2), max_acceleration=np.ones(3), max_jerk=np.ones(3))
    with pytest.raises(InvalidInputError, match='limits.max_velocity has 2 values: expected 3'):
        plan(PlanRequest('ruckig', NAMES[:3], (w0, w1), short, {}))
    with pytest.raises(InvalidInputError, match=r'waypoints\[1\].positions\[0\] is nan'):
        request_of(dict(problem, p1=np.array([np.nan, 0, 0])))
    with pytest.raises(InvalidInputError, match="options.synchronization is 'fast'"):
        plan(request_of(problem, {'synchronization': 'fast'}))
    with pytest.raises(InvalidInputError, match='options.control_period is 0'):
        plan(request_of(problem, {'control_period': 0}))
    with pytest.raises(InvalidInputError, match='options.speed is not an option'):
        plan(request_of(problem, {'speed': 1}))
    via = via_request(rng, n=3, count=3, options={'synchronization': 'none'})
    with pytest.raises(InvalidInputError, match="'none' cannot pass via points"):
        plan(via)


# -- via search: time budget, never longer than stopping, known optimum --------------------
def stop_at_every_via(request):
    return plan(PlanRequest.create('ruckig', request.joint_names, list(request.waypoints),
                                   request.limits, {'via_optimisation': False}))


def with_options(request, options):
    return PlanRequest.create('ruckig', request.joint_names, list(request.waypoints),
                              request.limits, dict(request.options, **options))


def assert_valid_via_plan(trajectory, request):
    check_limits(trajectory, request.limits)
    assert len(trajectory.waypoint_times) == len(request.waypoints)
    assert_allclose(trajectory(trajectory.waypoint_times), request.positions, atol=1e-9)


def varied_via_requests(seed, count):
    """
    Yield ``count`` seeded via requests.

    1-6 DoF, 3-7 waypoints, some asymmetric limits, moving starts, waypoint times (minimum
    durations) and control periods.
    """
    rng = np.random.default_rng(seed)
    for trial in range(count):
        n, points = int(rng.integers(1, 7)), int(rng.integers(3, 8))
        vmax, amax = rng.uniform(1, 2, n), rng.uniform(2, 6, n)
        limits = {'max_velocity': vmax, 'max_acceleration': amax,
                  'max_jerk': rng.uniform(10, 40, n)}
        if trial % 3 == 1:
            limits.update(min_velocity=-rng.uniform(0.5, 2, n),
                          min_acceleration=-rng.uniform(1, 6, n))
        waypoints = [{'positions': p} for p in rng.uniform(-1.5, 1.5, (points, n))]
        if trial % 4 == 2:
            waypoints[0].update(velocities=0.3 * vmax, accelerations=-0.3 * amax)
        if trial % 5 == 3:
            for i, w in enumerate(waypoints):
                w['time'] = 0.4 * i
        options = {'control_period': 0.01} if trial % 6 == 5 else {}
        yield PlanRequest.create('ruckig', NAMES[:n], waypoints, limits, options)


def test_optimised_vias_are_never_longer_than_stopping_or_than_the_first_guess():
    for request in varied_via_requests(41, 12):
        optimised = plan(request)
        guess = plan(with_options(request, {'via_time_budget': 0}))
        stopping = stop_at_every_via(request)
        for trajectory in (optimised, guess, stopping):
            assert_valid_via_plan(trajectory, request)
        # The search only accepts moves that do not lengthen the chain, from the shortest
        # guess, and resting at every via is one of the guesses.
        assert optimised.duration <= guess.duration + 1e-12
        assert guess.duration <= stopping.duration + 1e-12
        times = request.times
        if times is not None:  # waypoint times are minimum durations
            assert (np.diff(optimised.waypoint_times) >= np.diff(times) - 1e-9).all()


def test_zero_time_budget_still_gives_a_valid_plan_that_beats_stopping():
    rng = np.random.default_rng(42)
    for _ in range(3):
        request = via_request(rng, options={'via_time_budget': 0.0})
        trajectory = plan(request)
        assert_valid_via_plan(trajectory, request)
        assert trajectory.duration < stop_at_every_via(request).duration


class FakeClock:
    """perf_counter that advances 1 ms per reading: the budget in readings, not in load."""

    def __init__(self):
        self.now = 0.0

    def perf_counter(self):
        self.now += 1e-3
        return self.now


def count_segment_calls(monkeypatch, request):
    from traj_node.core import ruckig_via

    calls = []
    original = ruckig_via.ViaChain.segment
    probe = ruckig_via.ViaChain.via_minima
    monkeypatch.setattr(ruckig_via, 'time', FakeClock())
    monkeypatch.setattr(ruckig_via.ViaChain, 'segment',
                        lambda chain, k: calls.append(k) or original(chain, k))
    # A one-joint bound that rejects a move without the segments' calculations counts too.
    monkeypatch.setattr(ruckig_via.ViaChain, 'via_minima',
                        lambda chain, i, j: calls.append(i) or probe(chain, i, j))
    trajectory = plan(request)
    monkeypatch.undo()
    return len(calls), trajectory


def test_time_budget_stops_the_search(monkeypatch):
    rng = np.random.default_rng(43)
    request = via_request(rng, count=6)
    guess_only, _ = count_segment_calls(monkeypatch,
                                        with_options(request, {'via_time_budget': 0.0}))
    # 10 readings of the fake clock: the guesses, then at most 10 moves of 2 trials (2
    # segments each, and a one-joint bound before each) before the budget is spent.
    limited, trajectory = count_segment_calls(monkeypatch,
                                              with_options(request, {'via_time_budget': 0.01}))
    unlimited, best = count_segment_calls(monkeypatch,
                                          with_options(request, {'via_time_budget': 100.0}))
    assert guess_only < limited <= guess_only + 10 * 6 < guess_only + 1000 < unlimited
    assert_valid_via_plan(trajectory, request)
    assert best.duration <= trajectory.duration <= stop_at_every_via(request).duration


def test_time_budget_bounds_the_wall_clock_of_a_long_path():
    import time

    rng = np.random.default_rng(44)
    request = via_request(rng, count=25, options={'via_time_budget': 0.01})
    start = time.perf_counter()
    trajectory = plan_ruckig(request)
    elapsed = time.perf_counter() - start
    # Unlimited, this path's search takes ~0.2 s; the conversion after it takes a few ms.
    assert elapsed < 0.1
    assert_valid_via_plan(trajectory, request)


def test_collinear_via_is_as_fast_as_the_direct_motion():
    # Passing a point on the straight path costs nothing: the direct time-optimal motion
    # is a lower bound and the chain meets it up to the 0.1 % state margin.
    limits = {'max_velocity': [1.5, 1.0], 'max_acceleration': [3.0, 2.0], 'max_jerk': [20.0, 10.0]}
    direct = plan(PlanRequest.create('ruckig', NAMES[:2], [{'positions': [0, 0]},
                                                           {'positions': [2, 0.0]}], limits))
    # Rest to rest over 2 with v 1.5, a 3, j 20: 2/1.5 + 1.5/3 + 3/20 s.
    assert direct.duration == pytest.approx(2 / 1.5 + 1.5 / 3 + 3 / 20, abs=1e-9)
    for middle in (1.0, 0.3, 1.8):
        # A budget the search never reaches: the result does not depend on the load.
        via = plan(PlanRequest.create('ruckig', NAMES[:2], [
            {'positions': [0, 0]}, {'positions': [middle, 0]}, {'positions': [2, 0.0]}],
            limits, {'via_time_budget': 10.0}))
        assert direct.duration - 1e-9 <= via.duration <= direct.duration * (1 + 2e-3)


def test_bad_via_time_budget_is_rejected():
    rng = np.random.default_rng(45)
    request = via_request(rng, n=2, count=3)
    for value, rule in ((-1, 'must be a finite number of seconds >= 0'),
                        (float('nan'), 'must be a finite number of seconds >= 0'),
                        (True, 'must be a finite number of seconds >= 0'),
                        ('soon', 'must be a number of seconds')):
        with pytest.raises(InvalidInputError,
                           match=rf'options.via_time_budget is {re.escape(repr(value))}: {rule}'):
            plan(with_options(request, {'via_time_budget': value}))
    problem = random_problem(rng, n=2)
    with pytest.raises(InvalidInputError, match='options.via_time_budget applies to requests '
                                                'with more than two waypoints'):
        plan(request_of(problem, {'via_time_budget': 0.05}))


# -- start states beyond the limits: ruckig brakes first, the limits hold after --------------
BRAKE_LIMITS = {'max_velocity': 1.0, 'max_acceleration': 1.0, 'max_jerk': 1.0}


def beyond_limits_request(times=None):
    start, goal = {'positions': [0.0], 'velocities': [2.0]}, {'positions': [1.0]}
    if times is not None:
        start['time'], goal['time'] = times
    return PlanRequest.create('ruckig', ['a'], [start, goal], BRAKE_LIMITS)


def test_start_beyond_the_limits_brakes_exactly_like_ruckig_then_meets_the_limits():
    request = beyond_limits_request()
    trajectory = plan(request)  # used to raise LimitViolationError at t = 0
    problem = {'p0': [0.0], 'v0': [2.0], 'a0': [0.0], 'p1': [1.0],
               'vmax': [1.0], 'amax': [1.0], 'jmax': [1.0]}
    reference = ruckig_reference(problem)
    brake = reference.profiles[0][0].brake.duration
    assert brake > 1.0                             # v0 = 2 is twice the limit
    assert_allclose(trajectory.limits_hold_from, brake, rtol=1e-12)
    assert_allclose(trajectory.at_time(0.0)[1], [2.0], atol=1e-15)
    # The braking part (and the rest) is ruckig's, sample for sample.
    braking = np.linspace(0.0, brake, 11)
    expected = np.array([np.concatenate(reference.at_time(t)) for t in braking])
    sample = trajectory.sample(braking)
    assert_allclose(np.hstack([sample.positions, sample.velocities, sample.accelerations]),
                    expected, atol=1e-12, rtol=0)
    assert_matches_ruckig(trajectory, reference)
    # From the end of the brake on, the exact check holds ...
    assert brake in trajectory.breaks
    rest = checked_part(trajectory)
    assert_allclose(rest.start_time, brake, rtol=1e-12)
    check_limits(rest, request.limits)
    # ... and still catches a violation there: tighter limits fail after the brake.
    tight = Limits.create(['a'], max_velocity=0.9, max_acceleration=1.0, max_jerk=1.0)
    with pytest.raises(LimitViolationError, match="velocity of joint 'a'") as error:
        check_limits(trajectory, tight)
    # The worst is ruckig's own |v| = 1 from the brake's end on, not the start's 2.
    assert error.value.time >= brake and abs(error.value.value) == pytest.approx(1.0, rel=1e-9)


def test_braking_start_with_waypoint_times_and_through_vias():
    timed = plan(beyond_limits_request(times=(5.0, 6.0)))
    untimed = plan(beyond_limits_request())
    assert_allclose(timed.limits_hold_from, 5.0 + untimed.limits_hold_from, rtol=1e-12)
    assert_allclose(timed.breaks, untimed.breaks + 5.0, rtol=1e-12)
    limits = {'max_velocity': 1.0, 'max_acceleration': 2.0, 'max_jerk': 10.0}
    via = PlanRequest.create('ruckig', ['a', 'b'], [
        {'positions': [0.0, 0.0], 'velocities': [2.0, -0.5], 'accelerations': [0.0, 3.0]},
        {'positions': [1.0, 1.0]}, {'positions': [0.0, 2.0]}], limits)
    chained = plan(via)
    # Both joints start beyond their limits (a's velocity, b's acceleration): each its own brake.
    hold = chained.limits_hold_from
    assert ((0 < hold) & (hold < chained.waypoint_times[1])).all() and hold[0] > hold[1]
    assert_allclose(chained(chained.waypoint_times), via.positions, atol=1e-9)


def test_each_joint_is_checked_from_the_end_of_its_own_brake():
    # a starts at twice its velocity limit, b above its acceleration limit, c within all.
    problem = {'p0': [0.0, 0.0, 0.0], 'v0': [2.0, 0.5, 0.0], 'a0': [0.0, 3.0, 0.0],
               'p1': [1.0, 1.0, 1.0], 'vmax': [1.0] * 3, 'amax': [2.0] * 3, 'jmax': [10.0] * 3}
    reference = ruckig_reference(problem)
    brakes = np.array([profile.brake.duration for profile in reference.profiles[0]])
    assert brakes[0] > brakes[1] > 0.0 == brakes[2]
    names = ['a', 'b', 'c']
    trajectory = to_trajectory(reference, names, start_time=5.0)
    hold = trajectory.limits_hold_from
    assert_allclose(hold, 5.0 + brakes, rtol=0, atol=1e-12)
    assert hold[2] == 5.0                                    # no brake: checked from the start
    assert np.abs(trajectory.breaks[:, None] - hold).min(axis=0).max() <= 1e-12  # breaks
    assert_matches_ruckig(trajectory.shifted(-5.0), reference)
    limits = Limits.create(names, max_velocity=1.0, max_acceleration=2.0, max_jerk=10.0)
    check_limits(trajectory, limits)
    # c ramps its acceleration to 2 (0 + 10 t) by t = 5.2, inside a's brake (to 5.6): a lower
    # limit for c is caught there, at its exact time and value ...
    tight = Limits.create(names, max_velocity=1.0, max_acceleration=[2.0, 2.0, 1.9],
                          min_acceleration=-2.0, max_jerk=10.0)
    with pytest.raises(LimitViolationError, match=r"acceleration of joint 'c' reaches 2 at "
                                                  r't = 5.2 s: limit is 1.9') as error:
        check_limits(trajectory, tight)
    assert_allclose([error.value.time, error.value.value], [5.2, 2.0], rtol=0, atol=1e-12)
    assert error.value.time < hold[0]
    # ... and missed by one hold time for every joint (the longest brake's end).
    trajectory.limits_hold_from = hold.max()
    assert violations(trajectory, tight) == []


# -- via states: both acceleration ramps must fit; unknown ruckig result codes --------------
VIA_LIMITS = {'max_velocity': 1, 'max_acceleration': 2, 'max_jerk': 10}


def test_a_via_state_whose_departure_ramp_exceeds_the_velocity_limit_is_rejected():
    # v + a|a|/(2 jmax) = 0.95 + 1.5²/20 = 1.0625 > 1: the motion cannot leave the via.
    leaving = {'method': 'ruckig', 'joint_names': ['a'], 'limits': VIA_LIMITS, 'waypoints': [
        {'positions': [0]}, {'positions': [1], 'velocities': [0.95], 'accelerations': [1.5]},
        {'positions': [3]}]}
    with pytest.raises(InvalidInputError,
                       match=r'waypoints\[1\] velocity after the departing acceleration ramp '
                             r"\(v \+ a\|a\|/\(2 max_jerk\)\) of joint 'a' is 1.0625: must be "
                             r'within \[-1, 1\]'):
        plan(leaving)
    # The arrival ramp of a via: v - a|a|/(2 jmax) = 0.95 + 0.1125.
    arriving = dict(leaving, waypoints=[
        {'positions': [0]}, {'positions': [1], 'velocities': [0.95], 'accelerations': [-1.5]},
        {'positions': [3]}])
    with pytest.raises(InvalidInputError, match=r'waypoints\[1\] velocity before the '
                                                r'acceleration ramp .* is 1.0625'):
        plan(arriving)
    # The final target is only arrived in: the same state there is fine.
    final = dict(leaving, waypoints=leaving['waypoints'][:2])
    trajectory = plan(final)
    assert_allclose(trajectory.at_time(trajectory.end_time)[1:3], [[0.95], [1.5]], atol=1e-9)


# Found by a seeded search: ruckig's C++ core returns -101, which its Python enum lacks.
UNNAMED_RESULT = {'positions': [-5.40325154e5, -2.67966451e2],
                  'limits': {'max_velocity': 1.25650961e-4, 'max_acceleration': 7.57916628,
                             'max_jerk': 29.9594243}}


def test_ruckig_failures_are_infeasible_errors_naming_the_code():
    start = {'positions': [0.0, 0.0]}
    goal = {'positions': UNNAMED_RESULT['positions']}
    request = {'method': 'ruckig', 'joint_names': ['a', 'b'], 'waypoints': [start, goal],
               'limits': UNNAMED_RESULT['limits']}
    with pytest.raises(InfeasibleError, match='ruckig found no trajectory: it returned result '
                                              'code -101'):
        plan(request)
    # The via chain treats the code as an impossible trial and names the segment at the end.
    with pytest.raises(InfeasibleError, match=r'on segment 0 \(waypoints\[0\] to waypoints\[1\]'
                                              r'\): it returned result code -101'):
        plan(dict(request, waypoints=[start, goal, start]))
    # Stretching cannot fix it: the time scale is doubled a bounded number of times, then
    # the error is raised with what was tried.
    timed = dict(request, waypoints=[dict(start, time=0.0), dict(goal, time=1.0)])
    with pytest.raises(InfeasibleError, match='result code -101.*stretch: still infeasible '
                                              'with every waypoint time scaled by 1.07374e'):
        plan(timed, stretch=True)
    # A failed profile calculation ("error in step 1") is infeasible too, naming the joint
    # and the limit far too small for its distance (3.47e8 / 0.0965: 3.6e9 s at least).
    far = dict(request, waypoints=[start, {'positions': [3.4713074e8, 1.38167613e4]}],
               limits={'max_velocity': 0.09650197, 'max_acceleration': 0.14992462,
                       'max_jerk': 5.18458745})
    with pytest.raises(InfeasibleError, match=(
            r"^ruckig found no trajectory: joint 'a' moves 3\.47131e\+08 under max_velocity "
            r'0\.096502, max_acceleration 0\.149925 and max_jerk 5\.18459, which takes at '
            r'least 3\.59714e\+09 s from rest to rest: more than the 7600 s ruckig plans \(a '
            r"limit far too small for the motion\?\); ruckig: error in step 1, joint 'a'")):
        plan(far)


@pytest.mark.parametrize('limits, message', [
    ({'max_velocity': [1e-300], 'max_acceleration': [1.0], 'max_jerk': [10.0]},
     "joint 'j' moves 1 under max_velocity 1e-300, max_acceleration 1 and max_jerk 10, which "
     'takes at least 1e+300 s from rest to rest'),
    ({'max_velocity': [1.0], 'max_acceleration': [1e-300], 'max_jerk': [1.0]},
     "joint 'j' moves 1 under max_velocity 1, max_acceleration 1e-300 and max_jerk 1, which "
     'takes at least 2e+150 s from rest to rest'),
    ({'max_velocity': [1e300], 'max_acceleration': [1e300], 'max_jerk': [1e300]},
     'its profile calculation failed on magnitudes far apart (limits far too large for the '
     'motion, or too small; give realistic limits)'),
])
def test_limits_ruckig_cannot_plan_with_are_explained(limits, message):
    request = {'method': 'ruckig', 'joint_names': ['j'],
               'waypoints': [{'positions': [0.0]}, {'positions': [1.0]}], 'limits': limits}
    with pytest.raises(InfeasibleError) as error:
        plan(request)
    assert str(error.value).startswith(f'ruckig found no trajectory: {message}')
    assert '; ruckig: error in step 1' in str(error.value)


@pytest.mark.parametrize('sync', ['time', 'none'])
@pytest.mark.parametrize('braking', [False, True])
def test_position_extrema_of_the_phase_table_are_the_trajectorys_exact_extrema(sync, braking):
    """Equal to the converted trajectory's exact extrema: brakes, tails, turning joints."""
    rng = np.random.default_rng(11)
    turned = 0
    for _ in range(60):
        problem = random_problem(rng)
        if braking:  # some joints start beyond their velocity limit: a brake pre-profile
            problem['v0'] = problem['v0'] + np.where(rng.uniform(size=N) < 0.5,
                                                     2.5 * problem['vmax'], 0.0)
        reference = ruckig_reference(problem, sync=sync, target_velocity=(
            rng.uniform(-0.3, 0.3, N) * problem['vmax']))
        table, brakes, duration = phases_of(reference)
        assert (brakes is not None) == braking
        lows, highs, low_times, high_times = position_extrema(table, duration)
        assert_allclose(position_range(table, duration), (lows, highs), atol=0.0)
        trajectory = to_trajectory(reference, NAMES)
        expected_lows, expected_low_times, expected_highs, expected_high_times = extrema(
            trajectory, 'position')
        assert_allclose(lows, expected_lows, atol=1e-12, rtol=1e-12)
        assert_allclose(highs, expected_highs, atol=1e-12, rtol=1e-12)
        # The times: where the trajectory takes those values (a flat extremum has many).
        assert_allclose(trajectory(low_times)[np.arange(N), np.arange(N)], lows, atol=1e-12)
        assert_allclose(trajectory(high_times)[np.arange(N), np.arange(N)], highs, atol=1e-12)
        ends = np.maximum(np.abs(trajectory(0.0)), np.abs(trajectory(duration)))
        turned += int((np.maximum(np.abs(lows), np.abs(highs)) > ends + 1e-6).sum())
    assert turned > 50  # extrema inside the motion, not only its ends, were compared


def one_phase_table(p, v, a, j, h):
    """Return the phase table of one DoF: one phase of (p, v, a, j) lasting h, then nothing."""
    from traj_node.core.ruckig_convert import PROFILE_PHASES, TABLE_ROWS

    table = np.zeros((TABLE_ROWS, 1, PROFILE_PHASES))
    end = (p + v * h + a * h * h / 2 + j * h ** 3 / 6, v + a * h + j * h * h / 2, a + j * h)
    table[0, 0] = [0.0] + [h] * 7
    for row, start, after in ((1, p, end[0]), (2, v, end[1]), (3, a, end[2])):
        table[row, 0] = [start] + [after] * 7
    table[4, 0, 0] = j
    return table


@pytest.mark.parametrize('v, a, j, h, expected_low, expected_high', [
    # From rest in velocity, accelerating up and jerking back: turns at tau = 2, p = 2/3.
    (0.0, 1.0, -1.0, 3.0, 0.0, 2.0 / 3.0),
    # A jerk of 1e-17: the root at tau = 1 (p = -0.5) is not lost to cancellation.
    (-1.0, 1.0, 1e-17, 2.0, -0.5, 0.0),
    # Constant acceleration turning back inside the phase: p = v^2 / (2 a) at tau = 0.5.
    (1.0, -2.0, 0.0, 2.0, -2.0, 0.25),
])
def test_position_extrema_find_a_turn_inside_a_phase_from_any_start(v, a, j, h, expected_low,
                                                                    expected_high):
    table = one_phase_table(0.0, v, a, j, h)
    lows, highs, _, _ = position_extrema(table, h)
    assert_allclose(position_range(table, h), (lows, highs), atol=1e-15)
    end = v * h + a * h * h / 2 + j * h ** 3 / 6
    assert lows[0] == pytest.approx(min(expected_low, end), abs=1e-12)
    assert highs[0] == pytest.approx(max(expected_high, 0.0), abs=1e-12)


def test_position_extrema_of_a_one_phase_brake_use_no_unset_state():
    """
    Check a brake of one phase (its second phase unset by ruckig: zeros) and the turn in it.

    The start's acceleration is beyond its limit: ruckig brakes in one phase, and the joint
    turns back inside it (from -0.2 rad/s at 3 rad/s^2). The extrema equal the converted
    trajectory's, though the unset phase says position 0.
    """
    problem = {'p0': np.array([1.0, 0.0]), 'v0': np.array([-0.2, 0.0]),
               'a0': np.array([3.0, 0.0]), 'p1': np.array([2.0, 0.0]),
               'vmax': np.array([1.0, 1.0]), 'amax': np.array([2.0, 2.0]),
               'jmax': np.array([10.0, 10.0])}
    reference = ruckig_reference(problem)
    brake = reference.profiles[0][0].brake
    assert brake.duration > 0 and brake.t[1] == 0.0 and brake.p[1] == 0.0
    table, brakes, duration = phases_of(reference)
    lows, highs, _, _ = position_extrema(table, duration)
    assert_allclose(position_range(table, duration), (lows, highs), atol=0.0)
    expected_lows, _, expected_highs, _ = extrema(to_trajectory(reference, NAMES[:2]),
                                                  'position')
    assert_allclose(lows, expected_lows, atol=1e-12)
    assert_allclose(highs, expected_highs, atol=1e-12)
    assert lows[0] == pytest.approx(1.0 - 0.2 ** 2 / (2 * 3.0), abs=2e-3)  # turned near 0.993
