"""OnlineGenerator: continuous setpoint streams through retargets and stops, exact playback."""

import re

import numpy as np
from numpy.testing import assert_allclose
import pytest
import ruckig
from traj_node.core.errors import InfeasibleError, InvalidInputError
from traj_node.core.limits import check_limits, extrema, position_violation
from traj_node.core.online import OnlineGenerator, Setpoint, State
from traj_node.core.request import Limits
from traj_node.core.trajectory import Trajectory

NAMES = ['a', 'b', 'c']
VMAX = np.array([1.0, 1.5, 2.0])
AMAX = np.array([3.0, 4.0, 5.0])
JMAX = np.array([20.0, 30.0, 40.0])
PERIOD = 0.002


def limits():
    return Limits.create(NAMES, max_velocity=VMAX, max_acceleration=AMAX, max_jerk=JMAX)


def generator(start=(0.0, 0.0, 0.0)):
    return OnlineGenerator(NAMES, limits(), PERIOD, np.array(start))


def run(gen, steps):
    return [gen.step() for _ in range(steps)]


def stream_arrays(setpoints):
    return (np.array([s.positions for s in setpoints]),
            np.array([s.velocities for s in setpoints]),
            np.array([s.accelerations for s in setpoints]))


def assert_continuous(setpoints):
    """Consecutive setpoints differ by at most limit × period (plus rounding)."""
    p, v, a = stream_arrays(setpoints)
    assert (np.abs(np.diff(p, axis=0)) <= VMAX * PERIOD + 1e-12).all()
    assert (np.abs(np.diff(v, axis=0)) <= AMAX * PERIOD + 1e-12).all()
    assert (np.abs(np.diff(a, axis=0)) <= JMAX * PERIOD + 1e-9).all()
    assert (np.abs(v) <= VMAX * (1 + 1e-9)).all()
    assert (np.abs(a) <= AMAX * (1 + 1e-9)).all()


def test_initial_state_clock_and_idle_step():
    gen = generator((0.1, 0.2, 0.3))
    assert gen.time == 0.0 and not gen.working and gen.trajectory is None
    assert isinstance(gen.state, State)
    setpoint = gen.step()
    assert isinstance(setpoint, Setpoint)
    assert setpoint.time == pytest.approx(PERIOD) and not setpoint.working
    assert_allclose(setpoint.positions, [0.1, 0.2, 0.3])
    assert_allclose(setpoint.velocities, 0.0)


def test_retarget_plays_ruckig_exactly_and_ends_at_target():
    gen = generator()
    run(gen, 3)
    trajectory = gen.retarget([1.0, -0.5, 2.0])
    assert trajectory.start_time == pytest.approx(3 * PERIOD)
    otg, inp, out = ruckig.Ruckig(3), ruckig.InputParameter(3), ruckig.Trajectory(3)
    inp.current_position, inp.target_position = [0, 0, 0], [1.0, -0.5, 2.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = VMAX, AMAX, JMAX
    otg.calculate(inp, out)
    assert trajectory.duration == pytest.approx(out.duration, abs=1e-9)
    setpoints = []
    while gen.working:
        setpoints.append(gen.step())
    for s in setpoints[::25]:
        p, v, a = out.at_time(s.time - trajectory.start_time)
        assert_allclose(s.positions, p, atol=1e-9)
        assert_allclose(s.velocities, v, atol=1e-9)
        assert_allclose(s.accelerations, a, atol=1e-9)
    assert not setpoints[-1].working and all(s.working for s in setpoints[:-1])
    assert setpoints[-1].time >= trajectory.end_time - 1e-12
    assert_allclose(setpoints[-1].positions, [1.0, -0.5, 2.0], atol=1e-12)
    held = gen.step()
    assert_allclose(held.positions, [1.0, -0.5, 2.0], atol=1e-12) and not held.working
    assert_continuous(setpoints)


def test_random_retargets_mid_motion_keep_the_stream_continuous():
    rng = np.random.default_rng(7)
    gen = generator()
    setpoints = []
    for _ in range(12):
        target_v = rng.uniform(-0.3, 0.3, 3) * VMAX
        trajectory = gen.retarget(rng.uniform(-2, 2, 3), target_v)
        check_limits(trajectory.trajectory, limits())
        setpoints.extend(run(gen, int(rng.integers(5, 150))))
    assert_continuous(setpoints)


def test_stop_reaches_rest_within_ruckig_stopping_time():
    gen = generator()
    gen.retarget([3.0, -3.0, 3.0])
    moving = run(gen, 150)
    assert np.abs(moving[-1].velocities).max() > 0.5
    stopping = gen.stop()
    check_limits(stopping.trajectory, limits())
    stop_steps = int(np.ceil(stopping.duration / PERIOD)) + 1
    rest = run(gen, stop_steps)
    assert not rest[-1].working
    assert_allclose(rest[-1].velocities, 0.0, atol=1e-9)
    assert_allclose(rest[-1].accelerations, 0.0, atol=1e-9)
    reached = next(i for i, s in enumerate(rest) if not s.working)
    assert rest[reached].time <= stopping.end_time + PERIOD
    assert_continuous(moving + rest)
    after = run(gen, 5)
    assert_allclose([s.positions for s in after], [rest[-1].positions] * 5, atol=1e-12)
    gen.hold()  # valid now: at rest
    assert not gen.working and gen.trajectory is None


def test_follow_default_start_is_now_and_next_step_is_one_period_in():
    gen = generator()
    run(gen, 10)
    trajectory = Trajectory.from_hermite(
        [5.0, 6.0], [[0, 0, 0], [0.1, 0.2, 0.3]], np.zeros((2, 3)), np.zeros((2, 3)),
        joint_names=NAMES)
    gen.follow(trajectory)
    assert gen.trajectory.start_time == pytest.approx(10 * PERIOD)
    setpoint = gen.step()
    assert_allclose(setpoint.positions, trajectory(5.0 + PERIOD), atol=1e-12)


def test_follow_in_the_future_holds_until_start():
    gen = generator()
    trajectory = Trajectory.from_hermite(
        [0.0, 0.5], [[0, 0, 0], [0.1, 0.1, 0.1]], np.zeros((2, 3)), np.zeros((2, 3)),
        joint_names=NAMES)
    gen.follow(trajectory, start_time=0.1)
    before = run(gen, 49)
    assert all(s.working for s in before)
    assert_allclose([s.positions for s in before], np.zeros((49, 3)))
    later = run(gen, 10)
    assert_allclose(later[-1].positions, trajectory(later[-1].time - 0.1), atol=1e-12)


def test_follow_rejects_a_start_state_mismatch_naming_the_joint():
    gen = generator()
    trajectory = Trajectory.from_hermite(
        [0.0, 1.0], [[0, 0.01, 0], [1, 1, 1]], np.zeros((2, 3)), None, joint_names=NAMES)
    with pytest.raises(InvalidInputError, match=r"start positions of joint 'b' is 0\.01"):
        gen.follow(trajectory)


def test_follow_in_the_future_while_moving_is_rejected():
    gen = generator()
    gen.retarget([1.0, 1.0, 1.0])
    run(gen, 50)
    s = gen.state
    trajectory = Trajectory(
        [0.0, 1.0],
        np.stack([s.positions, s.velocities, s.accelerations / 2, np.zeros(3)], axis=-1)[None],
        NAMES)
    gen.follow(trajectory)  # now: fine, continuous
    with pytest.raises(InvalidInputError, match="at rest: joint '.*' has velocity"):
        gen.follow(trajectory, start_time=gen.time + 1.0)
    with pytest.raises(InvalidInputError, match=r'hold\(\) needs the commanded state at rest'):
        gen.hold()


def test_bad_inputs_are_typed_errors_naming_the_joint():
    with pytest.raises(InvalidInputError, match='limits.max_jerk is missing'):
        OnlineGenerator(NAMES, Limits.create(NAMES, max_velocity=1, max_acceleration=1),
                        PERIOD, np.zeros(3))
    with pytest.raises(InvalidInputError, match='period_s is 0.0: must be > 0'):
        OnlineGenerator(NAMES, limits(), 0.0, np.zeros(3))
    with pytest.raises(InvalidInputError, match='initial_positions has 2 values: expected 3'):
        OnlineGenerator(NAMES, limits(), PERIOD, np.zeros(2))
    bad = Limits(max_velocity=VMAX, max_acceleration=AMAX, max_jerk=np.array([1.0, -2.0, 1.0]))
    with pytest.raises(InvalidInputError, match="max_jerk of joint 'b' is -2.0: must be > 0"):
        OnlineGenerator(NAMES, bad, PERIOD, np.zeros(3))
    gen = generator()
    with pytest.raises(InvalidInputError, match=r"target.velocities of joint 'c' is 2\.5"):
        gen.retarget([1, 1, 1], [0, 0, 2.5])
    with pytest.raises(InvalidInputError, match=r"target.accelerations of joint 'a' is -3\.5"):
        gen.retarget([1, 1, 1], None, [-3.5, 0, 0])
    with pytest.raises(InvalidInputError, match=r'target.positions\[1\] is nan'):
        gen.retarget([1, np.nan, 1])
    with pytest.raises(InvalidInputError, match='trajectory has joints'):
        gen.follow(Trajectory([0, 1], np.zeros((1, 1, 2)), ['x']))
    assert not gen.working  # a rejected command leaves the generator untouched


def plan_from(state, target):
    """Plan with ruckig (core planner) from ``state`` to rest at ``target``."""
    from traj_node.core import plan
    return plan({'method': 'ruckig', 'joint_names': NAMES,
                 'waypoints': [{'positions': state.positions, 'velocities': state.velocities,
                                'accelerations': state.accelerations},
                               {'positions': target}],
                 'limits': {'max_velocity': VMAX, 'max_acceleration': AMAX, 'max_jerk': JMAX}})


def test_state_at_predicts_what_step_will_command():
    gen = generator()
    gen.retarget([0.5, -0.4, 0.8])
    predicted = gen.state_at(40 * PERIOD)
    setpoints = run(gen, 40)
    assert_allclose(setpoints[-1].positions, predicted.positions, atol=1e-12)
    assert_allclose(setpoints[-1].velocities, predicted.velocities, atol=1e-12)
    assert_allclose(setpoints[-1].accelerations, predicted.accelerations, atol=1e-12)
    # Past the end it predicts the held final state.
    assert_allclose(gen.state_at(1e3).positions, [0.5, -0.4, 0.8], atol=1e-12)


def test_splice_switches_at_the_given_time_and_keeps_the_stream_continuous():
    gen = generator()
    gen.retarget([0.8, 0.6, -0.9])
    before = run(gen, 30)
    switch = gen.time + 7 * PERIOD  # planning happens "meanwhile", from the predicted state
    new = plan_from(gen.state_at(switch), [-0.3, 0.2, 0.4])
    gen.splice(new, switch)
    after = run(gen, int(new.duration / PERIOD) + 20)
    assert_continuous(before + after)
    # The old motion runs until the switch, the new one from then on.
    assert gen.trajectory.start_time == pytest.approx(switch)
    assert_allclose(after[-1].positions, [-0.3, 0.2, 0.4], atol=1e-9)
    assert not after[-1].working


def test_splice_too_late_or_from_the_wrong_state_is_rejected():
    gen = generator()
    gen.retarget([0.8, 0.6, -0.9])
    run(gen, 10)
    stale = plan_from(gen.state_at(gen.time + PERIOD), [0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match='splice time .* has passed'):
        gen.splice(stale, gen.time)
    wrong = plan_from(gen.state_at(gen.time + 5 * PERIOD), [0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError,
                       match=r"trajectory start positions of joint 'c' is .* "
                             r'but the commanded state is'):
        gen.splice(wrong, gen.time + 9 * PERIOD)


def test_stop_cancels_a_pending_splice():
    gen = generator()
    gen.retarget([0.8, 0.6, -0.9])
    run(gen, 10)
    switch = gen.time + 20 * PERIOD
    gen.splice(plan_from(gen.state_at(switch), [0.0, 0.0, 0.0]), switch)
    stopping = gen.stop()
    setpoints = run(gen, int(stopping.duration / PERIOD) + 40)
    assert gen.trajectory is stopping.trajectory
    assert_allclose(setpoints[-1].velocities, 0.0, atol=1e-12)


def test_a_target_with_velocity_is_passed_then_the_stream_comes_to_rest():
    gen = generator()
    trajectory = gen.retarget([0.6, 0.3, -0.4], velocities=[0.5, 0.0, -0.2])
    setpoints = run(gen, int(trajectory.duration / PERIOD) + 20)
    assert_continuous(setpoints)
    p, v, _ = stream_arrays(setpoints)
    # The target state is passed (position and velocity), and the stream ends at rest.
    k = int(np.argmin(np.abs(p[:, 0] - 0.6) + np.abs(p[:, 2] + 0.4)))
    assert_allclose(v[k], [0.5, 0.0, -0.2], atol=0.02)
    assert not setpoints[-1].working
    assert_allclose(setpoints[-1].velocities, 0.0, atol=1e-12)
    assert_allclose(setpoints[-1].accelerations, 0.0, atol=1e-12)
    gen.hold()  # valid: at rest


def test_working_stays_true_while_a_splice_is_pending_after_the_motion_ended():
    gen = generator()
    first = gen.retarget([0.05, 0.0, 0.0])
    switch = first.duration + 30 * PERIOD
    gen.splice(plan_from(gen.state_at(switch), [0.3, 0.3, 0.3]), switch)
    run(gen, int(first.duration / PERIOD) + 5)       # the first motion is over
    assert gen.working
    gen.stop()                                        # a stop cancels what was to come
    setpoints = run(gen, int(switch / PERIOD) + 20)
    assert_allclose(setpoints[-1].positions, [0.05, 0.0, 0.0], atol=1e-9)


def test_set_limits_applies_to_the_next_stop():
    def stop_after_lowering(factor):
        gen = generator()
        gen.retarget([1.0, 1.0, 1.0])
        run(gen, 150)
        gen.set_limits(Limits.create(NAMES, max_velocity=VMAX, max_acceleration=AMAX * factor,
                                     max_jerk=JMAX))
        return gen.stop()

    old, new = stop_after_lowering(1.0), stop_after_lowering(0.25)
    lows, _, _, _ = extrema(new.trajectory, 'acceleration')
    # Braking (negative acceleration: the joints move forward) respects the new, lower limit,
    # so the stop takes longer than with the old limits.
    assert (lows >= -AMAX * 0.25 * (1 + 1e-9)).all()
    assert new.duration > old.duration * 1.2


def test_lowering_one_joints_limit_mid_motion_holds_only_that_joint():
    gen = generator()
    gen.retarget([1.0, 1.0, 1.0])
    run(gen, 300)                                     # a cruises at its limit 1 by now
    state, now = gen.state, gen.time
    assert state.velocities[0] == pytest.approx(1.0, abs=1e-9)
    lowered = VMAX * np.array([0.5, 1.0, 1.0])        # a at twice its new limit, b, c within
    gen.set_limits(Limits.create(NAMES, max_velocity=lowered, max_acceleration=AMAX,
                                 max_jerk=JMAX))
    trajectory = gen.retarget([1.0, 1.0, 1.0]).trajectory
    # The same problem in ruckig itself: only a needs a brake pre-profile.
    otg, inp, out = ruckig.Ruckig(3), ruckig.InputParameter(3), ruckig.Trajectory(3)
    inp.current_position = state.positions.tolist()
    inp.current_velocity = state.velocities.tolist()
    inp.current_acceleration = state.accelerations.tolist()
    inp.target_position = [1.0, 1.0, 1.0]
    inp.max_velocity, inp.max_acceleration = lowered.tolist(), AMAX.tolist()
    inp.max_jerk = JMAX.tolist()
    assert otg.calculate(inp, out) == ruckig.Result.Working
    brakes = np.array([profile.brake.duration for profile in out.profiles[0]])
    assert brakes[0] > 0.0 and (brakes[1:] == 0.0).all()
    assert_allclose(trajectory.limits_hold_from, now + brakes, rtol=0, atol=1e-12)
    assert (trajectory.limits_hold_from[1:] == now).all()   # b, c checked while a brakes
    check_limits(trajectory, gen.limits)
    # The stream: b and c within their limits throughout, a within its new one after its brake.
    setpoints = run(gen, int(trajectory.duration / PERIOD) + 5)
    times = np.array([s.time for s in setpoints])
    _, velocities, accelerations = stream_arrays(setpoints)
    assert (np.abs(velocities) <= VMAX * (1 + 1e-9)).all()
    assert (np.abs(accelerations) <= AMAX * (1 + 1e-9)).all()
    after = times >= trajectory.limits_hold_from[0]
    assert (np.abs(velocities[after, 0]) <= lowered[0] * (1 + 1e-9)).all()
    assert_allclose(setpoints[-1].positions, [1.0, 1.0, 1.0], atol=1e-9)


@pytest.mark.parametrize('clock', [0.0, 100.0, 16568.87, 1.0e6])
def test_stop_after_hours_of_generator_clock_keeps_its_tiny_phases(clock):
    """
    Check that a stop after hours of generator clock keeps its tiny phases.

    A held state keeps a rounding-level acceleration (here -1.455e-10, captured from the
    node's own stream); its stop starts with a phase of a/j = 3.6e-12 s. Above 1e-12 s it is a
    break of its own, but after 16384 s of generator clock one ulp of the time is 3.6e-12 s:
    merged on local times only, the two breaks became one absolute time and the stop raised
    ("breaks[2] ... is not after breaks[1]"). Breaks are merged on the absolute clock now.
    """
    names = ['j1', 'j2', 'j3']
    limits = Limits.create(names, max_velocity=[1.0, 1.0, 1.5],
                           max_acceleration=[4.0, 4.0, 6.0], max_jerk=[40.0, 40.0, 60.0])
    gen = OnlineGenerator(names, limits, 0.005, [0.00402, 0.0, 0.0])
    gen.time = clock
    gen.state = State(np.array([0.00402, 0.0, 0.0]), np.zeros(3),
                      np.array([-1.45519152e-10, 0.0, 0.0]))
    stop = gen.stop().trajectory
    assert (np.diff(stop.breaks) > 0).all()
    end = stop.sample([stop.end_time])
    assert_allclose(end.velocities, 0.0, atol=1e-12)
    assert_allclose(end.accelerations, 0.0, atol=1e-12)
    assert_allclose(end.positions, [[0.00402, 0.0, 0.0]], atol=1e-12)


def test_a_stop_at_rest_converts_even_after_half_a_year_of_generator_clock():
    """
    Check that a stop at rest converts even after half a year of generator clock.

    At 2**24 s (~194 days) the 1e-9 s of a zero-duration motion is below half an ulp of the
    clock: the end is kept apart from the start by the clock's own resolution.
    """
    names = ['j1']
    limits = Limits.create(names, max_velocity=1.0, max_acceleration=4.0, max_jerk=40.0)
    gen = OnlineGenerator(names, limits, 0.005, [0.3])
    gen.time = 2.0e7
    stop = gen.stop().trajectory
    assert stop.end_time > stop.start_time == 2.0e7
    assert_allclose(stop.sample([stop.end_time]).positions, [[0.3]], atol=0)


def test_a_later_splice_keeps_the_pending_one_and_starts_where_it_will_be():
    """
    Check that a later splice keeps the pending one and starts where it will be.

    Two splices pending in order: the second was planned from state_at its switch time,
    which includes the first, and both are played: no step in the stream.
    """
    gen = generator()
    gen.retarget([0.9, -0.7, 0.8])
    before = run(gen, 300)
    now = gen.time
    first_switch, second_switch = now + 10.5 * PERIOD, now + 60.5 * PERIOD
    first = plan_from(gen.state_at(first_switch), [-0.6, 0.5, -0.9])
    gen.splice(first, first_switch)
    second = plan_from(gen.state_at(second_switch), [0.2, 0.1, 0.3])
    played = gen.splice(second, second_switch)
    assert gen.pending_switch_times == [first_switch, second_switch]
    after = run(gen, int((second_switch + played.duration - now) / PERIOD) + 20)
    assert_continuous(before + after)
    # The first splice was played from its switch to the second one, then the second.
    k = int(np.ceil((0.5 * (first_switch + second_switch) - now) / PERIOD)) - 1
    assert_allclose(after[k].positions, first(after[k].time - first_switch),
                    atol=1e-12)
    assert_allclose(after[-1].positions, [0.2, 0.1, 0.3], atol=1e-9)


def test_an_earlier_splice_drops_the_ones_pending_after_it():
    gen = generator()
    gen.retarget([0.9, -0.7, 0.8])
    before = run(gen, 100)
    late = gen.time + 60.5 * PERIOD
    gen.splice(plan_from(gen.state_at(late), [-0.6, 0.5, -0.9]), late)
    early = gen.time + 10.5 * PERIOD
    gen.splice(plan_from(gen.state_at(early), [0.1, 0.1, 0.1]), early)
    assert gen.pending_switch_times == [early]
    after = run(gen, 1500)
    assert_continuous(before + after)
    assert_allclose(after[-1].positions, [0.1, 0.1, 0.1], atol=1e-9)


def test_a_splice_that_disagrees_with_a_pending_one_is_refused_and_changes_nothing():
    gen = generator()
    gen.retarget([0.9, -0.7, 0.8])
    run(gen, 100)
    first = gen.time + 10.5 * PERIOD
    gen.splice(plan_from(gen.state_at(first), [-0.6, 0.5, -0.9]), first)
    later = gen.time + 60.5 * PERIOD
    # Planned from the motion being played, ignoring the pending splice: refused.
    p, v, a, _ = gen.trajectory.at_time(later)
    stale = plan_from(State(p, v, a), [0.2, 0.1, 0.3])
    with pytest.raises(InvalidInputError, match='trajectory start .* commanded state'):
        gen.splice(stale, later)
    assert gen.pending_switch_times == [first]


def test_a_multi_period_step_samples_the_motion_at_its_real_time():
    """
    Check that a multi-period step samples the motion at its real time.

    A late caller steps several periods at once: the generator clock follows the wall
    clock and the sample is the plan's value at that time, not a delayed one.
    """
    gen = generator()
    trajectory = gen.retarget([0.5, -0.4, 0.8])
    run(gen, 10)
    setpoint = gen.step(7)
    assert setpoint.time == pytest.approx(17 * PERIOD, abs=1e-15)
    p, v, a, _ = trajectory.at_time(17 * PERIOD)
    assert_allclose(setpoint.positions, p, atol=1e-12)
    assert_allclose(setpoint.velocities, v, atol=1e-12)
    assert_allclose(setpoint.accelerations, a, atol=1e-12)
    for bad in (0, -3, 2.5, '2', None):
        with pytest.raises(InvalidInputError, match=f'^periods is {re.escape(repr(bad))}: '
                                                    'must be an integer >= 1$'):
            gen.step(bad)


def test_bad_arguments_of_the_generator_are_named():
    gen = generator()
    with pytest.raises(InvalidInputError, match=(
            r'^limits must be a Limits \(Limits.create\(joint_names, ...\)\), got dict$')):
        OnlineGenerator(NAMES, {'max_velocity': 1.0}, PERIOD, [0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match='^limits must be a Limits .*got NoneType$'):
        gen.set_limits(None)
    with pytest.raises(InvalidInputError, match=r'^time is nan: must be finite'):
        gen.state_at(float('nan'))
    with pytest.raises(InvalidInputError, match="^time must be numbers, got 'x'$"):
        gen.state_at('x')
    with pytest.raises(InvalidInputError, match='^state must be a State, got NoneType$'):
        gen.stopping_trajectory(None)
    with pytest.raises(InvalidInputError, match=r'^state.positions has 1 values: expected 3'):
        gen.stopping_trajectory(State.at_rest(np.array([0.0])))
    with pytest.raises(InvalidInputError, match=r'^state.velocities\[1\] is nan'):
        gen.stopping_trajectory(State(np.zeros(3), np.array([0.0, np.nan, 0.0]), np.zeros(3)))
    stop = gen.stopping_trajectory(State(np.zeros(3), np.array([0.5, 0.0, 0.0]), np.zeros(3)),
                                   start_time=2.0)
    assert stop.start_time == 2.0 and np.allclose(stop.sample(
        np.array([stop.end_time])).velocities, 0.0, atol=1e-12)


def test_a_multi_period_step_across_pending_switches_loads_the_last_one_due():
    gen = generator()
    gen.retarget([0.9, -0.7, 0.8])
    run(gen, 100)
    first, second = gen.time + 3 * PERIOD, gen.time + 6 * PERIOD
    gen.splice(plan_from(gen.state_at(first), [-0.6, 0.5, -0.9]), first)
    last = gen.splice(plan_from(gen.state_at(second), [0.2, 0.1, 0.3]), second)
    setpoint = gen.step(10)
    assert gen.trajectory is last and gen.pending_switch_times == []
    assert_allclose(setpoint.positions, last.at_time(setpoint.time)[0], atol=1e-12)


def test_the_stream_of_a_retarget_equals_its_converted_trajectory():
    """
    Check that the stream of a retarget equals its converted trajectory.

    Retarget and stop are played from ruckig's phases, piece by piece: every setpoint
    equals the exact conversion (motion.trajectory) at its time, to 1e-12.
    """
    rng = np.random.default_rng(11)
    gen = generator()
    for _ in range(6):
        motion = gen.retarget(rng.uniform(-2, 2, 3))
        setpoints = run(gen, int(rng.integers(20, 400)))
        if rng.random() < 0.5:
            motion = gen.stop()
            setpoints += run(gen, 300)
        trajectory = motion.trajectory
        assert trajectory.start_time == motion.start_time
        assert trajectory.end_time == motion.end_time
        played = [s for s in setpoints if s.time >= motion.start_time]
        sample = trajectory.sample(np.minimum([s.time for s in played], trajectory.end_time))
        p, v, a = stream_arrays(played)
        assert_allclose(p, sample.positions, rtol=0, atol=1e-12)
        assert_allclose(v, sample.velocities, rtol=0, atol=1e-12)
        assert_allclose(a, sample.accelerations, rtol=0, atol=1e-12)


def test_a_retarget_to_rest_ends_in_the_target_state_without_a_tail():
    """
    Check that a retarget to rest ends in the target state without a tail.

    Ruckig ends exactly in a target at rest: nothing is appended (the motion lasts
    ruckig's duration), and its last state is the target with zero velocity and
    acceleration.
    """
    gen = generator()
    run(gen, 5)
    motion = gen.retarget([0.7, -0.2, 1.1])
    assert motion.tail is None
    assert motion.duration == pytest.approx(motion.ruckig_duration, abs=1e-12)
    p, v, a = motion.sample(motion.end_time + 1.0)
    assert_allclose(p, [0.7, -0.2, 1.1], atol=1e-12)
    assert_allclose(v, 0.0, atol=1e-12)
    assert_allclose(a, 0.0, atol=1e-12)


def test_a_target_with_velocity_gets_the_same_stop_as_ending_at_rest():
    """
    Check that a target with velocity gets the same stop as ending at rest.

    A moving target is followed by the jerk-limited stop from its end state: the same
    motion as ending_at_rest of the converted plan, played continuously into rest.
    """
    gen = generator()
    motion = gen.retarget([0.6, 0.3, -0.4], velocities=[0.5, 0.0, -0.2])
    assert motion.tail is not None and motion.tail.start_time == motion.own_end_time
    reference = generator()
    result = reference._problems.target.calculate(
        ([0.0] * 3, [0.0] * 3, [0.0] * 3), ([0.6, 0.3, -0.4], [0.5, 0.0, -0.2], [0.0] * 3))
    from traj_node.core.ruckig_convert import to_trajectory

    expected = reference.ending_at_rest(to_trajectory(result, NAMES))
    trajectory = motion.trajectory
    assert_allclose(trajectory.breaks, expected.breaks, rtol=0, atol=1e-12)
    assert_allclose(trajectory.coefficients, expected.coefficients, rtol=0, atol=1e-12)
    setpoints = run(gen, int(motion.duration / PERIOD) + 5)
    assert_continuous(setpoints)
    assert not setpoints[-1].working
    check_limits(trajectory, limits())


def scaled_limits(velocity_scaling, acceleration_scaling):
    return Limits.create(NAMES, max_velocity=VMAX, max_acceleration=AMAX, max_jerk=JMAX,
                         scaling_velocity=velocity_scaling,
                         scaling_acceleration=acceleration_scaling)


def test_a_stop_from_far_outside_the_limits_always_brakes_to_rest():
    """
    Check the stop from a state far outside the generator's limits.

    The generator follows a motion to [-3, -3, 3] planned at the full limits, but streams
    with velocity and acceleration scalings of 0.055 and 0.228 (the jerk scaled too): 18
    periods in, every joint's acceleration is beyond the generator's limit. Ruckig finds no
    time-synchronised braking profile from there ("error in step 2"); each joint then
    brakes on its own time-optimal profile (unsynchronised ruckig), to rest, continuously.
    """
    from traj_node.core.ruckig_convert import RuckigProblem, to_trajectory

    zeros = [0.0] * 3
    full = RuckigProblem(NAMES, (VMAX, -VMAX, AMAX, -AMAX, JMAX)).calculate(
        (zeros, zeros, zeros), ([-3.0, -3.0, 3.0], zeros, zeros))
    gen = OnlineGenerator(NAMES, scaled_limits(0.055306473870157205, 0.22770599144903556),
                          PERIOD, np.zeros(3))
    gen.follow(to_trajectory(full, NAMES))
    run(gen, 18)
    start = gen.state.lists()
    synchronised = RuckigProblem(NAMES, gen.bounds, velocity_interface=True)
    with pytest.raises(InfeasibleError, match='error in step 2'):
        synchronised.calculate(start, (zeros, zeros, zeros))
    motion = gen.stop()
    setpoints = run(gen, int(motion.duration / PERIOD) + 3)
    assert not setpoints[-1].working
    assert_allclose(setpoints[-1].velocities, 0.0, atol=1e-9)
    assert_allclose(setpoints[-1].accelerations, 0.0, atol=1e-9)
    assert_continuous(setpoints)


@pytest.mark.parametrize('command', ['stop', 'retarget'])
def test_lowering_acceleration_scaling_mid_motion_never_overshoots_the_planned_velocity(
        command):
    """
    Check the brake after acceleration_scaling (which scales the jerk too) is lowered.

    Joint a accelerates at its limit 3 at 0.6 rad/s. With the jerk scaled from 20 to 2, the
    acceleration takes 1.5 s to ramp down and the velocity reaches 2.85 rad/s, beyond the
    1 rad/s the motion was planned with. Braked at the jerk the motion was planned with, the
    velocity stays within 1 and the acceleration returns within its new limit 0.3; what is
    planned from a state within the new limits uses them alone.
    """
    gen = generator()
    gen.retarget([5.0, 0.0, 0.0])
    while not (gen.state.accelerations[0] >= AMAX[0] - 1e-9 and gen.state.velocities[0] > 0.6):
        gen.step()
    gen.set_limits(scaled_limits(1.0, 0.1))
    if command == 'stop':
        motion = gen.stop()
    else:
        motion = gen.retarget([5.0, 0.0, 0.0])
    setpoints = run(gen, int(motion.duration / PERIOD) + 3)
    assert not setpoints[-1].working
    _, v, a = stream_arrays(setpoints)
    assert np.abs(v[:, 0]).max() <= VMAX[0] * (1 + 1e-9)
    assert np.abs(np.diff(a[:, 0])).max() <= JMAX[0] * PERIOD + 1e-9
    settled = np.argmax(np.abs(a[:, 0]) <= 0.1 * AMAX[0] + 1e-9)
    assert (np.abs(a[settled:, 0]) <= 0.1 * AMAX[0] + 1e-9).all()
    # The old code braked at the scaled jerk 2: the velocity reached 2.85.
    assert np.abs(v[:, 0]).max() < 1.01
    # From rest the new limits alone apply: jerk 2 (20 x 0.1).
    again = gen.retarget([4.0, 0.0, 0.0])
    assert_allclose(np.abs(np.asarray(again.ruckig_trajectory.profiles[0][0].j)).max(),
                    0.1 * JMAX[0], rtol=1e-12)


def test_the_carried_jerk_is_that_of_the_motion_played_since_rest():
    """
    Check that a jerk carried for a brake does not outlive its motion.

    Jerk 20 lowered to 10 while speeding up: the stop brakes at 20. At rest that is dropped:
    a new motion followed at the limits in force (jerk 10), braked after a second lowering
    (jerk 1), brakes at 10, the jerk it was planned with, not 20.
    """
    names = ['a']

    def scaled(scaling):  # acceleration_scaling scales acceleration and jerk
        return Limits.create(names, max_velocity=[1.0], max_acceleration=[3.0],
                             max_jerk=[20.0], scaling_acceleration=scaling)

    def speed_up(gen, acceleration, velocity):
        while not (gen.state.accelerations[0] >= acceleration - 1e-9
                   and gen.state.velocities[0] > velocity):
            gen.step()

    def brake_jerk(motion):
        return np.abs(np.asarray(motion.ruckig_trajectory.profiles[0][0].j)).max()

    def follow_from_rest(gen, scaling):
        # From rest, a motion 3 rad on planned elsewhere at the limits of ``scaling``.
        while gen.working:
            gen.step()
        planner = OnlineGenerator(names, scaled(scaling), PERIOD, gen.state.positions.copy())
        gen.follow(planner.retarget(gen.state.positions + 3.0).trajectory,
                   limits=scaled(scaling))

    gen = OnlineGenerator(names, scaled(1.0), PERIOD, np.zeros(1))
    gen.retarget([5.0])
    speed_up(gen, 3.0, 0.6)
    gen.set_limits(scaled(0.5))
    assert brake_jerk(gen.stop()) == pytest.approx(20.0, rel=1e-12)
    follow_from_rest(gen, 0.5)
    speed_up(gen, 1.5, 0.3)
    gen.set_limits(scaled(0.05))
    assert brake_jerk(gen.stop()) == pytest.approx(10.0, rel=1e-12)
    # A trajectory planned at a jerk above the generator's carries it for brakes from it.
    follow_from_rest(gen, 1.0)
    speed_up(gen, 3.0, 0.6)
    assert brake_jerk(gen.stop()) == pytest.approx(20.0, rel=1e-12)


def bounded_generator(lower, upper, start=(0.0, 0.0, 0.0)):
    bounded = Limits.create(NAMES, max_velocity=VMAX, max_acceleration=AMAX, max_jerk=JMAX,
                            min_position=lower, max_position=upper)
    return OnlineGenerator(NAMES, bounded, PERIOD, np.array(start))


def test_a_target_passed_moving_whose_stop_leaves_the_position_limits_is_refused():
    gen = bounded_generator([-1.0] * 3, [1.0] * 3)
    # Passing a = 0.99 at 0.8 rad/s, its stop (a: v 1, a 3, j 20) ends beyond 1.
    with pytest.raises(InfeasibleError, match=re.escape(
            "target.velocities of joint 'a' leave no room to stop after the target within "
            'its position limits: the motion reaches 1.')) as caught:
        gen.retarget([0.99, 0.0, 0.0], velocities=[0.8, 0.0, 0.0])
    assert 'beyond its position limit 1' in str(caught.value)
    assert not gen.working  # nothing was loaded: the stream holds
    assert_allclose(run(gen, 3)[-1].positions, 0.0)
    # Passed slowly enough, the stop ends within the limit: taken.
    motion = gen.retarget([0.9, 0.0, 0.0], velocities=[0.3, 0.0, 0.0])
    setpoints = run(gen, int(motion.duration / PERIOD) + 5)
    assert max(s.positions[0] for s in setpoints) <= 1.0
    assert not setpoints[-1].working


def test_a_target_overshot_from_a_fast_motion_beyond_the_limit_is_refused_and_the_motion_goes_on():
    gen = bounded_generator([-2.0] * 3, [2.0] * 3)
    motion = gen.retarget([1.9, 0.0, 0.0])
    before = run(gen, 1)
    while before[-1].positions[0] < 0.8:
        before.append(gen.step())
    assert before[-1].velocities[0] == pytest.approx(VMAX[0])
    # The upper bound of a lowered to 1 (the motion being played keeps its plan): from 0.8
    # at 1 rad/s any way back to 0.5 overshoots past 1. Refused, naming the positions.
    gen.set_limits(Limits.create(NAMES, max_velocity=VMAX, max_acceleration=AMAX,
                                 max_jerk=JMAX, min_position=[-2.0] * 3,
                                 max_position=[1.0, 2.0, 2.0]))
    with pytest.raises(InfeasibleError, match=re.escape(
            "target.positions of joint 'a' cannot be reached within its position limits "
            'from the motion in progress: the motion reaches 1.')):
        gen.retarget([0.5, 0.0, 0.0])
    # The motion in progress goes on as planned.
    after = run(gen, int((motion.end_time - gen.time) / PERIOD) + 5)
    assert_continuous(before + after)
    assert_allclose(after[-1].positions, [1.9, 0.0, 0.0], atol=1e-8)


def test_a_joint_starting_beyond_its_position_limit_may_be_brought_back():
    gen = bounded_generator([-1.0] * 3, [1.0] * 3, start=(1.2, 0.0, 0.0))
    motion = gen.retarget([0.5, 0.0, 0.0])
    setpoints = run(gen, int(motion.duration / PERIOD) + 5)
    assert max(s.positions[0] for s in setpoints) <= 1.2 + 1e-12
    assert_allclose(setpoints[-1].positions, [0.5, 0.0, 0.0], atol=1e-8)


def test_the_retarget_excursion_check_agrees_with_the_exact_position_check():
    """Refused exactly when the converted motion leaves the bounds (random moving states)."""
    rng = np.random.default_rng(7)
    lower, upper = np.array([-1.0, -0.8, -1.2]), np.array([1.0, 0.9, 0.7])
    position_limits = Limits(min_position=lower, max_position=upper)
    refused = taken = 0
    for _ in range(150):
        gen = bounded_generator(lower, upper)
        gen.retarget(rng.uniform(lower, upper) * 0.9)
        run(gen, int(rng.integers(1, 300)))
        target = rng.uniform(lower, upper)
        velocities = rng.uniform(-0.5, 0.5, 3) * VMAX
        free = generator()  # the same motion without position limits, for the exact check
        free.state, free.time = gen.state, gen.time
        motion = free.retarget(target, velocities=velocities)
        expected = position_violation(motion.trajectory, position_limits)
        try:
            gen.retarget(target, velocities=velocities)
        except InfeasibleError as error:
            refused += 1
            assert expected is not None, str(error)
        else:
            taken += 1
            assert expected is None, expected
    assert refused > 20 and taken > 20


def test_motion_to_is_the_motion_retarget_plays_and_plays_nothing():
    gen = generator()
    gen.retarget([0.5, -0.5, 0.5])
    run(gen, 120)
    state = gen.state.copy()
    later = gen.state_at(gen.time + 0.1)
    ahead = gen.motion_to(state, [0.1, 0.2, 0.3], velocities=[0.2, 0.0, -0.1])
    after = gen.state_at(gen.time + 0.1)  # the motion in progress plays on, unchanged
    assert_allclose(after.positions, later.positions, atol=0.0)
    assert_allclose(after.velocities, later.velocities, atol=0.0)
    played = gen.retarget([0.1, 0.2, 0.3], velocities=[0.2, 0.0, -0.1])
    assert ahead.duration == played.duration
    times = np.linspace(0.0, ahead.duration, 9)
    assert_allclose(ahead.trajectory(times), played.trajectory(times + played.start_time),
                    atol=1e-12)
    with pytest.raises(InvalidInputError, match='state must be a State, got list'):
        gen.motion_to([0.0, 0.0, 0.0], [0.1, 0.2, 0.3])


def test_a_refused_retarget_changes_nothing_the_stop_after_it_included():
    """
    Check that a retarget refused for the position limits leaves the generator as it was.

    Limits lowered just after the start (jerk 40 to 4, a position bound at 0.3): the motion
    planned at jerk 40 brakes at that jerk once it needs to. A retarget refused for the bound
    must not forget it: the stop after it is the stop without it, setpoint for setpoint.
    """
    def lowered():
        gen = generator()
        gen.retarget([1.5, 0.0, 0.0])
        run(gen, 2)  # barely started: nothing to brake under the lower jerk yet
        gen.set_limits(Limits.create(NAMES, max_velocity=VMAX, max_acceleration=AMAX,
                                     max_jerk=JMAX / 10, min_position=[-2.0] * 3,
                                     max_position=[0.3, 2.0, 2.0]))
        return gen

    plain, refused = lowered(), lowered()
    with pytest.raises(InfeasibleError, match='beyond its position limit 0.3'):
        refused.retarget([0.25, 0.0, 0.0], velocities=[0.9, 0.0, 0.0])
    # The motion planned at jerk 40 plays on into its full acceleration, then stops.
    for gen in (plain, refused):
        run(gen, 60)
        gen.stop()
    expected, got = run(plain, 600), run(refused, 600)
    assert_allclose([s.positions for s in got], [s.positions for s in expected], atol=0.0)
    assert_allclose([s.velocities for s in got], [s.velocities for s in expected], atol=0.0)
    assert max(abs(s.velocities[0]) for s in got) <= VMAX[0] * (1 + 1e-9)
