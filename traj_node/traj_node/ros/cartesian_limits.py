"""
Cartesian limits under the names of MoveIt's Pilz planner, mapped onto the node's own.

==================================  ===============================  =========
Pilz (``cartesian_limits.*``)       the node's name (an alias)       default
==================================  ===============================  =========
``max_trans_vel``                   ``max_linear_velocity``          0.25 m/s
``max_trans_acc``                   ``max_linear_acceleration``      1.0 m/s²
``max_trans_dec`` (< 0, as Pilz)    (none)                           (none)
``max_rot_vel``                     ``max_angular_velocity``         1.0 rad/s
(none)                              ``max_angular_acceleration``     4.0 rad/s²
(none)                              ``max_linear_jerk``              (none)
(none)                              ``max_angular_jerk``             (none)
==================================  ===============================  =========

A limit set under both names must have the same value under both. The Cartesian time laws are
symmetric (they accelerate and brake alike), so with ``max_trans_dec`` the linear acceleration
limit is the smaller of ``max_trans_acc`` and ``|max_trans_dec|``. Every limit (and
``|max_trans_dec|``) must lie in :data:`LIMIT_RANGE`, the range a Cartesian plan takes: a
value outside it is refused when the parameter is set, not when a goal is planned (a goal's
velocity or acceleration scaling below 1 can still take a limit near the range's low end
below it, and that goal is refused by the plan, naming the scaled limit). Pure Python.
"""

import math

from ..core import InvalidInputError

PILZ_PREFIX = 'cartesian_limits.'
# Pilz name -> the node's name
PILZ_NAMES = {
    'cartesian_limits.max_trans_vel': 'max_linear_velocity',
    'cartesian_limits.max_trans_acc': 'max_linear_acceleration',
    'cartesian_limits.max_rot_vel': 'max_angular_velocity',
}
DECELERATION = 'cartesian_limits.max_trans_dec'
DEFAULTS = {
    'max_linear_velocity': 0.25,
    'max_linear_acceleration': 1.0,
    'max_angular_velocity': 1.0,
    'max_angular_acceleration': 4.0,
}
# Limits that have no default: a jerk limit applies only when it is set.
OPTIONAL = ('max_linear_jerk', 'max_angular_jerk')
# The range of every limit: the one the Cartesian planner takes
# (traj_node.cartesian.goal.CARTESIAN_LIMIT_RANGE; beyond it the time laws' durations and
# rates leave double precision).
LIMIT_RANGE = (1e-9, 1e9)


def _number(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidInputError(f'{name} is {value!r}: must be a number')
    return float(value)


def _limit(value, name):
    """Return ``value`` (a float) checked > 0 and within :data:`LIMIT_RANGE`."""
    if not (math.isfinite(value) and value > 0):
        raise InvalidInputError(f'{name} is {value:g}: must be > 0')
    low, high = LIMIT_RANGE
    if not low <= value <= high:
        raise InvalidInputError(f'{name} is {value:g}: must be in [{low:g}, {high:g}] (a '
                                'Cartesian plan refuses others)')
    return float(value)


def resolve(params):
    """
    Resolve the Cartesian limits in ``params`` by the table of the module docstring.

    Returns ``{max_linear_velocity, max_linear_acceleration, max_angular_velocity,
    max_angular_acceleration}`` (floats), with ``max_linear_jerk`` and ``max_angular_jerk``
    where they are set, from ``params`` (``{name: value}``, None = not set);
    InvalidInputError naming the parameter.
    """
    limits = {}
    for ours, default in DEFAULTS.items():
        pilz = next((p for p, o in PILZ_NAMES.items() if o == ours), None)
        mine = params.get(ours)
        theirs = params.get(pilz) if pilz else None
        mine = None if mine is None else _number(mine, ours)
        theirs = None if theirs is None else _number(theirs, pilz)
        if mine is not None and theirs is not None and float(mine) != float(theirs):
            raise InvalidInputError(
                f'{pilz} = {float(theirs):g} and its alias {ours} = {float(mine):g} differ: '
                'set one of them (or both to the same value)')
        value = theirs if theirs is not None else mine
        limits[ours] = _limit(float(default if value is None else value),
                              pilz if theirs is not None else ours)
    deceleration = params.get(DECELERATION)
    if deceleration is not None:
        deceleration = _number(deceleration, DECELERATION)
        if not (math.isfinite(deceleration) and deceleration < 0):
            raise InvalidInputError(
                f'{DECELERATION} is {deceleration:g}: must be < 0 (a deceleration, as in '
                "Pilz's cartesian_limits.yaml)")
        low, high = LIMIT_RANGE
        if not low <= -deceleration <= high:
            raise InvalidInputError(
                f'{DECELERATION} is {deceleration:g}: must be in [{-high:g}, {-low:g}] (a '
                'Cartesian plan refuses others)')
        limits['max_linear_acceleration'] = min(limits['max_linear_acceleration'],
                                                -deceleration)
    for name in OPTIONAL:
        value = params.get(name)
        if value is not None:
            limits[name] = _limit(_number(value, name), name)
    return limits
