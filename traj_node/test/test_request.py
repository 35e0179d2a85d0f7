"""
core/request.py: typed, named errors; ruckig's duration limit.

Typed, named errors for partial timing, lone floors, huge magnitudes and too many waypoints;
ruckig's duration limit named by ruckig_convert.
"""

import re
import warnings

import numpy as np
import pytest
from traj_node.core.errors import InfeasibleError, InvalidInputError, LimitViolationError
from traj_node.core.planner import plan
from traj_node.core.request import (
    Limits,
    MAX_GOAL_POINTS,
    MAX_MAGNITUDE,
    MAX_WAYPOINTS,
    PlanRequest,
)
from traj_node.core.ruckig_convert import RUCKIG_MAX_DURATION_S


def one_joint(waypoints, method='cubic', limits=None):
    return {'method': method, 'joint_names': ['a'], 'waypoints': waypoints,
            'limits': limits or {'max_velocity': 1, 'max_acceleration': 1}}


def test_a_time_on_the_first_waypoint_only_names_the_missing_time():
    with pytest.raises(InvalidInputError, match=r'^waypoints\[1\].time is missing: give a time '
                                                'for every waypoint or for none$'):
        PlanRequest.from_dict(one_joint([{'positions': [0], 'time': 1.0}, {'positions': [1]}]))
    with pytest.raises(InvalidInputError, match=r'^waypoints\[2\].time is missing'):
        PlanRequest.from_dict(one_joint([{'positions': [0], 'time': 1.0},
                                         {'positions': [1], 'time': 2.0}, {'positions': [2]}]))
    # Leaving out only the first time is allowed: it defaults to 0.
    request = PlanRequest.from_dict(one_joint([{'positions': [0]},
                                               {'positions': [1], 'time': 2.0}]))
    assert request.times.tolist() == [0.0, 2.0]


@pytest.mark.parametrize('low, high', [('min_velocity', 'max_velocity'),
                                       ('min_acceleration', 'max_acceleration')])
def test_a_floor_without_its_ceiling_is_rejected(low, high):
    with pytest.raises(InvalidInputError, match=f'^{low} is given without {high}: give {high}'):
        Limits.create(['a'], **{low: -1.0})
    with pytest.raises(InvalidInputError, match=f'{low} is given without {high}'):
        plan(one_joint([{'positions': [0], 'time': 0}, {'positions': [-1], 'time': 0.1}],
                       limits={low: -1.0}))
    limits = Limits.create(['a'], **{low: -1.0, high: 2.0})
    assert getattr(limits, low).tolist() == [-1.0]


@pytest.mark.parametrize('field, value', [('positions', 1e200), ('velocities', -1e12),
                                          ('accelerations', 1e12)])
def test_huge_waypoint_values_are_rejected_naming_field_joint_and_bound(field, value):
    goal = {'positions': [1.0], field: [value]}
    message = f"waypoints[1].{field} of joint 'a' is {value:.6g}: |value| must be <= 1e+09"
    with pytest.raises(InvalidInputError, match=f'^{re.escape(message)}$'):
        PlanRequest.from_dict(one_joint([{'positions': [0]}, goal]))


@pytest.mark.parametrize('method', ['cubic', 'lspb', 'topp', 'ruckig'])
def test_huge_magnitudes_give_the_typed_error_for_every_method(method):
    # Before the bound: lspb OverflowError, topp scipy ValueError, misleading breaks message.
    limits = {'max_velocity': 1, 'max_acceleration': 1, 'max_jerk': 1}
    with pytest.raises(InvalidInputError, match=r"waypoints\[1\].positions of joint 'a' is "
                                                '1e\\+200'):
        plan(one_joint([{'positions': [0]}, {'positions': [1e200]}], method, limits))
    with pytest.raises(InvalidInputError, match=r'^waypoints\[1\].time is 1e\+12: \|time\| '
                                                r'must be <= 1e\+09 s$'):
        plan(one_joint([{'positions': [0], 'time': 0}, {'positions': [1], 'time': 1e12}],
                       method, limits))


def test_the_bound_itself_is_accepted():
    request = PlanRequest.from_dict(one_joint([{'positions': [-MAX_MAGNITUDE], 'time': 0},
                                               {'positions': [MAX_MAGNITUDE], 'time': 1e9}]))
    assert request.positions.tolist() == [[-1e9], [1e9]]


def test_a_goal_of_max_goal_points_plus_its_start_fits_one_more_is_rejected():
    assert (MAX_GOAL_POINTS, MAX_WAYPOINTS) == (10_000, 10_001)
    start = [{'positions': [0.0]}]
    goal = [{'positions': [0.001 * k]} for k in range(1, MAX_GOAL_POINTS + 1)]
    request = PlanRequest.create('cubic', ['a'], start + goal)
    assert len(request.waypoints) == 10_001
    assert request.positions[-1].tolist() == [10.0]
    message = 'waypoints has 10002 points: at most 10001 (a start state and 10000 goal points)'
    with pytest.raises(InvalidInputError, match=f'^{re.escape(message)}$'):
        PlanRequest.create('cubic', ['a'], start + goal + [{'positions': [0.0]}])


THREE = {'method': 'ruckig', 'joint_names': ['a', 'b', 'c'],
         'limits': {'max_velocity': [1.0, 1.0, 1.5], 'max_acceleration': [4.0, 4.0, 6.0],
                    'max_jerk': [40.0, 40.0, 60.0]}}


@pytest.mark.parametrize('target, via, message', [
    # 9000 at 1 rad/s plus the ramps (v/a + a/j = 0.25 + 0.1 s) is 9000.35 s.
    ([9000.0, 1.0, 0.0], False,
     'ruckig found no trajectory: it returned result code -101 (duration limit): the motion '
     "would last 9000.35 s, more than the 7600 s ruckig plans; joint 'a' alone needs "
     '9000.35 s to move from 0 to 9000 at its velocity limit 1'),
    ([0.0, 0.0, -12000.0], False,
     'ruckig found no trajectory: it returned result code -101 (duration limit): the motion '
     "would last 8000.35 s, more than the 7600 s ruckig plans; joint 'c' alone needs "
     '8000.35 s to move from 0 to -12000 at its velocity limit 1.5'),
    ([9000.0, 1.0, 0.0], True,
     'ruckig found no trajectory on segment 1 (waypoints[1] to waypoints[2]): it returned '
     'result code -101 (duration limit): the motion would last 8999.35 s, more than the '
     "7600 s ruckig plans; joint 'a' alone needs 8999.35 s to move from 1 to 9000 at its "
     'velocity limit 1'),
])
def test_a_motion_beyond_ruckigs_duration_limit_names_the_joint_and_the_limit(
        target, via, message):
    assert RUCKIG_MAX_DURATION_S == 7600.0
    waypoints = [{'positions': [0.0, 0.0, 0.0]}, {'positions': target}]
    if via:
        waypoints.insert(1, {'positions': [1.0, 0.0, 0.0]})
    with pytest.raises(InfeasibleError, match=f'^{re.escape(message)}$'):
        plan(dict(THREE, waypoints=waypoints))


def test_ruckigs_duration_limit_is_the_boundary_and_a_long_minimum_duration_is_named():
    # 7599.6 + 0.35 s is just within the limit and planned; 7599.7 + 0.35 s is not.
    within = plan(dict(THREE, waypoints=[{'positions': [0.0, 0.0, 0.0]},
                                         {'positions': [7599.6, 0.0, 0.0]}]))
    assert within.duration == pytest.approx(7599.95, abs=1e-6)
    with pytest.raises(InfeasibleError, match=r'would last 7600.05 s, more than the 7600 s'):
        plan(dict(THREE, waypoints=[{'positions': [0.0, 0.0, 0.0]},
                                    {'positions': [7599.7, 0.0, 0.0]}]))
    message = ('ruckig found no trajectory: it returned result code -101 (duration limit): '
               'the motion would last 8000 s, more than the 7600 s ruckig plans (its minimum '
               'duration is 8000 s)')
    with pytest.raises(InfeasibleError, match=f'^{re.escape(message)}$'):
        plan(dict(THREE, waypoints=[{'positions': [0.0, 0.0, 0.0]},
                                    {'positions': [1.0, 1.0, 0.0], 'time': 8000.0}]))


BEYOND_FLOAT = 10 ** 400   # an integer YAML or JSON reads, beyond the float range


@pytest.mark.parametrize('where, message', [
    (lambda r: r['waypoints'][1].update(positions=[BEYOND_FLOAT]), 'waypoints[1].positions'),
    (lambda r: r['waypoints'][1].update(time=BEYOND_FLOAT), 'waypoints[1].time'),
    (lambda r: r['limits'].update(max_velocity=BEYOND_FLOAT), 'max_velocity'),
    (lambda r: r['limits'].update(min_position=-BEYOND_FLOAT), 'min_position'),
])
def test_an_integer_beyond_the_float_range_is_named(where, message):
    request = one_joint([{'positions': [0], 'time': 0}, {'positions': [1], 'time': 1}])
    where(request)
    with pytest.raises(InvalidInputError, match=f'^{re.escape(message)} has a number beyond '
                                                r'the float range \(\|value\| about 1.8e308'):
        plan(request)


def test_an_option_beyond_the_float_range_is_out_of_its_range():
    request = one_joint([{'positions': [0]}, {'positions': [1]}], 'ruckig',
                        {'max_velocity': 1, 'max_acceleration': 1, 'max_jerk': 1})
    request['options'] = {'minimum_duration': BEYOND_FLOAT}
    with pytest.raises(InvalidInputError, match=r'^options\.minimum_duration is 1000.*: must be '
                                                'a finite number'):
        plan(request)


@pytest.mark.parametrize('request_', [None, [], 'cubic', 5])
def test_a_request_that_is_not_one_is_named(request_):
    with pytest.raises(InvalidInputError, match='^request must be a PlanRequest or a mapping, '
                                                f'got {type(request_).__name__}$'):
        plan(request_)


@pytest.mark.parametrize('method, limits, duration', [
    ('cubic', {'max_velocity': 1e-300, 'max_acceleration': 1.0}, r'1e\+300'),
    ('quintic', {'max_velocity': 1.0, 'max_acceleration': 1.0, 'max_jerk': 1e-300}, None),
    ('topp', {'max_velocity': 1.0, 'max_acceleration': 1e-300}, None),
])
def test_limits_far_too_small_for_the_motion_are_infeasible_not_a_nan_plan(
        method, limits, duration):
    waypoints = [{'positions': [0.0]}, {'positions': [0.2]}, {'positions': [1.0]}]
    if method == 'quintic':
        waypoints = waypoints[::2]
    with pytest.raises(InfeasibleError, match=(
            f"^method '{method}' planned a motion of {duration or '.*'} s: more than 1e\\+09 "
            r's \(a limit far too small for the motion, or waypoint times too far apart\?\)$')):
        plan(one_joint(waypoints, method, limits))


def test_an_overflow_inside_a_method_is_infeasible_naming_it():
    with pytest.raises(InfeasibleError, match=r"^method 'lspb' failed in its arithmetic "
                                              r'\(OverflowError: .*\): a value or limit of the '
                                              'request is too extreme'):
        plan(one_joint([{'positions': [0.0]}, {'positions': [1.0]}], 'lspb',
                       {'max_velocity': 1e-300, 'max_acceleration': 1.0}))


LIMITS_VAJ = {'max_velocity': 2.0, 'max_acceleration': 5.0, 'max_jerk': 50.0}


def timed(method, positions, times, limits=None):
    return one_joint([{'positions': [p], 'time': t} for p, t in zip(positions, times)],
                     method, limits)


@pytest.mark.parametrize('request_, message', [
    # Waypoint times 1e-100 s apart: powers of the durations underflow, their inverses overflow.
    (timed('poly434', [0, 0.4, 0.7, 1], [0, 1e-100, 2e-100, 3e-100]),
     r"^method 'poly434' failed in its linear algebra \(Singular matrix\): waypoint times or "
     r'values too extreme for double precision \(times far too close together\?\)$'),
    (timed('poly353', [0, 0.4, 0.7, 1], [0, 1e-100, 2e-100, 3e-100]),
     r"^method 'poly353' failed in its linear algebra"),
    (timed('quintic', [0, 1], [0, 1e-100]),
     r"^method 'quintic' failed in its arithmetic \(FloatingPointError: overflow encountered "
     r'in power\): a value or limit of the request is too extreme for double precision$'),
    (timed('cubic', [0, 1], [0, 1e-150]), r"^method 'cubic' failed in its arithmetic"),
    (timed('polynomial', [0, 1], [0, 1e-100]), r"^method 'polynomial' failed in its arithmetic"),
    (timed('bangbang', [0, 1], [0, 1e-200]), r"^method 'bangbang' failed in its arithmetic"),
    (timed('lspb', [0, 1], [0, 1e-200], LIMITS_VAJ), r"^method 'lspb' failed in its arithmetic"),
    # Limits far beyond any motion: their squares overflow.
    (one_joint([{'positions': [0]}, {'positions': [1]}], 'quintic',
               dict.fromkeys(LIMITS_VAJ, 1e300)), r"^method 'quintic' failed in its arithmetic"),
    (one_joint([{'positions': [0]}, {'positions': [1]}], 'lspb',
               dict(LIMITS_VAJ, max_velocity=1e300)), r"^method 'lspb' failed in its arithmetic"),
    (one_joint([{'positions': [p]} for p in (0, 0.4, 0.7, 1)], 'ruckig',
               dict.fromkeys(LIMITS_VAJ, 1e300)), r"^method 'ruckig' failed in its arithmetic"),
    (one_joint([{'positions': [0]}, {'positions': [1]}], 'topp',
               dict(LIMITS_VAJ, max_velocity=1e-300)), r"^method 'topp' failed in its arithmetic"),
])
def test_arithmetic_beyond_double_precision_is_infeasible_naming_the_method_without_warnings(
        request_, message):
    with warnings.catch_warnings():
        warnings.simplefilter('error')   # a RuntimeWarning on the way fails the test
        with pytest.raises(InfeasibleError, match=message):
            plan(request_)


@pytest.mark.parametrize('method, positions, limits', [
    ('lspb', [0, 1], dict(LIMITS_VAJ, max_velocity=1e-300)),
    ('cubic', [0, 1], dict(LIMITS_VAJ, max_velocity=1e-300)),
    ('poly434', [0, 0.4, 0.7, 1], dict(LIMITS_VAJ, max_acceleration=1e-300)),
    ('lspb_via', [0, 0.4, 0.7, 1], dict(LIMITS_VAJ, max_velocity=1e-300)),
])
def test_a_stretch_beyond_the_longest_motion_is_infeasible_with_the_scale_it_needs(
        method, positions, limits):
    request_ = timed(method, positions, np.arange(len(positions), dtype=float), limits)
    with pytest.raises(LimitViolationError):
        plan(request_)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        with pytest.raises(InfeasibleError, match=(
                r'^stretch: meeting the limits needs every waypoint time scaled by \S+, a '
                r'motion of \S+ s: more than 1e\+09 s \(a limit far too small for the '
                r'motion\?\) \(stretch: still infeasible with every waypoint time scaled by '
                r'\S+; scales from 1 to \S+ tried: scanned up to \S+, then doubling from '
                r'\S+\)$')) as raised:
            plan(request_, stretch=True)
    found = re.findall(r'by (\S+), a motion of (\S+) s', str(raised.value))
    scale, duration = (float(x) for x in found[0])
    assert scale > 1e9 and duration == pytest.approx(scale * (len(positions) - 1), rel=1e-2)


@pytest.mark.parametrize('method, options, message', [
    ('cubic', {'via_velocity': np.array(['a', 'b'])},
     r"^options\.via_velocity is array\(\['a', 'b'\], dtype='<U1'\): must be one of "),
    ('ruckig', {'synchronization': ['time']}, r"^options\.synchronization is \['time'\]: must "
                                              'be one of '),
    ('ruckig', {'control_period': '0.002'},
     r"^options\.control_period is '0\.002': must be a number"),
])
def test_option_values_of_the_wrong_type_are_named(method, options, message):
    request_ = one_joint([{'positions': [0]}, {'positions': [1]}], method, LIMITS_VAJ)
    request_['options'] = options
    with pytest.raises(InvalidInputError, match=message):
        plan(request_)


def test_a_stretch_with_a_waypoint_beyond_its_position_bounds_is_refused_at_once():
    waypoints = [{'positions': [0.0], 'time': 0.0}, {'positions': [0.5], 'time': 0.1},
                 {'positions': [1.0], 'time': 0.3}]
    limits = {'max_velocity': 2.0, 'max_acceleration': 4.0, 'max_position': 0.9}
    with pytest.raises(InvalidInputError, match=re.escape(
            "waypoints[2] position of joint 'a' is 1: beyond its position limits [-inf, 0.9]")):
        plan(one_joint(waypoints, 'lspb_via', limits), stretch=True)
    limits['max_position'] = 1.0
    stretched = plan(one_joint(waypoints, 'lspb_via', limits), stretch=True)
    assert stretched.duration > 0.3


def test_a_stretch_does_not_judge_a_via_that_a_blend_passes_inside_the_bounds():
    # lspb_via cuts the corner at a via: the plan peaks at 0.928 below the bound of 0.95 while
    # the via itself, at 1.0, lies beyond it. With or without stretch the plan is the same.
    waypoints = [{'positions': [0.0], 'time': 0.0}, {'positions': [1.0], 'time': 2.0},
                 {'positions': [0.0], 'time': 4.0}]
    limits = {'max_velocity': 2.0, 'max_acceleration': 2.0, 'max_position': 0.95}
    plain = plan(one_joint(waypoints, 'lspb_via', limits))
    stretched = plan(one_joint(waypoints, 'lspb_via', limits), stretch=True)
    assert stretched.duration == plain.duration == 4.0
    highs = plain.sample(np.linspace(0.0, 4.0, 4001)).positions.max()
    assert 0.9 < highs < 0.95


@pytest.mark.parametrize('change, message', [
    (lambda r: r['waypoints'][1].update(positions=[None]),
     r'^waypoints\[1\].positions must be numbers, got \[None\]$'),
    (lambda r: r['limits'].update(max_velocity=[None, 1]),
     r'^max_velocity must be numbers, got \[None, 1\]$'),
    (lambda r: r['waypoints'][1].update(positions=['1']),
     r"^waypoints\[1\].positions must be numbers, got \['1'\]$"),
    (lambda r: r['limits'].update(max_position=['1']),
     r"^max_position must be numbers, got \['1'\]$"),
    (lambda r: r['waypoints'][1].update(time='2'),
     r"^waypoints\[1\].time must be numbers, got '2'$"),
    (lambda r: r['limits'].update(max_velocity=True), '^max_velocity must be numbers, got True$'),
    # Booleans among numbers: numpy would make them numbers (the plain path must not).
    (lambda r: r['waypoints'][1].update(positions=[True]),
     r'^waypoints\[1\].positions must be numbers, got \[True\]$'),
    (lambda r: r['waypoints'][0].update(positions=[False]),
     r'^waypoints\[0\].positions must be numbers, got \[False\]$'),
    (lambda r: r['waypoints'][1].update(time=True),
     r'^waypoints\[1\].time must be numbers, got True$'),
    (lambda r: [w.update(velocities=[v]) for w, v in zip(r['waypoints'], (0.0, False))],
     r'^waypoints\[1\].velocities must be numbers, got \[False\]$'),
    (lambda r: r['limits'].update(max_velocity=None, max_acceleration=[[1.0]]),
     r"^max_acceleration has shape \(1, 1\): expected 1 \(one per joint of \['a'\]\)$"),
    (lambda r: r.update(options='abc'), "^options must be a mapping, got 'abc'$"),
])
def test_strings_booleans_and_shapes_are_not_taken_for_numbers(change, message):
    request = one_joint([{'positions': [0], 'time': 0}, {'positions': [1], 'time': 1}])
    change(request)
    with pytest.raises(InvalidInputError, match=message):
        PlanRequest.create(request['method'], request['joint_names'], request['waypoints'],
                           request['limits'], request.get('options'))


def test_a_boolean_beside_numbers_is_refused_on_every_path():
    for waypoints, message in (
            ([{'positions': [0.0, True]}, {'positions': [1.0, 2.0]}],
             r'^waypoints\[0\].positions must be numbers, got \[0.0, True\]$'),
            ([{'positions': [0.0, 1.0], 'time': 0}, {'positions': [1.0, np.True_], 'time': 2}],
             r'^waypoints\[1\].positions must be numbers, got \[1.0, np.True_\]$'),
            ([{'positions': [0.0, 0.0], 'time': 0}, {'positions': [True, True], 'time': True}],
             r'^waypoints\[1\].time must be numbers, got True$')):
        with pytest.raises(InvalidInputError, match=message):
            plan({'method': 'cubic', 'joint_names': ['a', 'b'], 'waypoints': waypoints})
    # Arrays of booleans in the waypoints too.
    with pytest.raises(InvalidInputError, match=r'^waypoints\[1\].positions must be numbers'):
        PlanRequest.create('cubic', ['a', 'b'], [{'positions': np.zeros(2)},
                                                 {'positions': np.ones(2, dtype=bool)}])


@pytest.mark.parametrize('names, message', [
    (5, '^joint_names must be a list of names, got 5$'),
    ('ab', "^joint_names must be a list of names, got 'ab'$"),
    (['a', 'a'], "^joint_names names joint 'a' twice: names must be unique$"),
])
def test_limits_check_their_joint_names(names, message):
    with pytest.raises(InvalidInputError, match=message):
        Limits.create(names, max_velocity=1.0)


@pytest.mark.parametrize('scaling', ['x', None, [0.5], True, 1.5])
def test_limits_check_their_scalings(scaling):
    with pytest.raises(InvalidInputError, match=r'^velocity_scaling is .*: must be a number in '
                                                r'\(0, 1\]$'):
        Limits.create(['a'], max_velocity=1.0, scaling_velocity=scaling)


@pytest.mark.parametrize('request_, message', [
    (one_joint([{'positions': [0]}, {'positions': [1]}], 'cubic',
               {'max_velocity': float('nan'), 'max_acceleration': 1}),
     'max_velocity is nan: must be finite (no NaN or inf)'),
    (one_joint([{'positions': [0], 'velocities': [1.0]}, {'positions': [1]}], 'topp'),
     "waypoints[0].velocities is [1.0]: method 'topp' plans rest to rest along the path and "
     'does not take waypoint velocities/accelerations'),
])
def test_messages_print_a_scalar_field_and_its_values_plainly(request_, message):
    with pytest.raises(InvalidInputError) as raised:
        plan(request_)
    assert str(raised.value) == message
