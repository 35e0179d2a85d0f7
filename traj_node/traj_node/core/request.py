"""
What a caller asks the planner for: waypoints, limits, method options.

Plain objects with fields grouped by meaning (in the manner of ruckig's InputParameter), all
validated on construction so a method never sees NaN, wrong lengths or unsorted times.
:meth:`PlanRequest.from_dict` reads the request schema (the CLI's YAML/JSON, see docs/core.md).
"""

from collections.abc import Mapping
from dataclasses import dataclass, field
import math

import numpy as np

from .errors import InvalidInputError
from .state import State
from .validation import (
    finite_array,
    float_array,
    increasing_times,
    joint_names_list,
    joint_vector,
    positive_joint_vector,
)

# Largest number of points in one goal (the node's max_goal_points tops out here). A request
# carries the start state as its first waypoint ahead of the goal's points, so the bound on
# waypoints is one more: a goal of MAX_GOAL_POINTS points plus its start fits.
MAX_GOAL_POINTS = 10_000
MAX_WAYPOINTS = MAX_GOAL_POINTS + 1
# Largest |value| accepted for waypoint positions, velocities, accelerations and times: far
# beyond any robot, small enough that squares and cubes in the planners stay finite and
# well above rounding (1e9 s is ~32 years; 1e9 rad or m is meaningless as a joint value).
MAX_MAGNITUDE = 1e9


@dataclass(frozen=True)
class Limits:
    """
    Per-joint limits, each (n,) or None when that quantity is unlimited.

    ``min_velocity``/``min_acceleration`` (negative, for asymmetric limits) default to the
    negated maxima. ``min_position``/``max_position`` bound the joint positions (±inf where a
    joint is unbounded on that side); :func:`traj_node.core.check_limits` checks a trajectory
    against every quantity, :meth:`check_positions` a set of joint positions.
    """

    max_velocity: np.ndarray = None
    max_acceleration: np.ndarray = None
    max_jerk: np.ndarray = None
    min_velocity: np.ndarray = None
    min_acceleration: np.ndarray = None
    min_position: np.ndarray = None
    max_position: np.ndarray = None

    @classmethod
    def create(cls, joint_names, *, max_velocity=None, max_acceleration=None, max_jerk=None,
               min_velocity=None, min_acceleration=None, min_position=None, max_position=None,
               scaling_velocity=1.0, scaling_acceleration=1.0):
        """Return validated limits; scalars are broadcast to every joint; scalings in (0, 1]."""
        names = joint_names_list(joint_names)

        def positive(value, name, scale=1.0):
            if value is None:
                return None
            return positive_joint_vector(value, name, names) * scale

        def negative(value, name, scale=1.0):
            if value is None:
                return None
            array = joint_vector(value, name, names)
            if (array >= 0).any():
                j = int(np.argmax(array >= 0))
                raise InvalidInputError(
                    f"{name} of joint '{names[j]}' is {array[j]}: must be < 0"
                )
            return array * scale

        # A floor without its ceiling would be ignored by every check (they test the max).
        for low, high, low_name, high_name in (
                (min_velocity, max_velocity, 'min_velocity', 'max_velocity'),
                (min_acceleration, max_acceleration, 'min_acceleration', 'max_acceleration')):
            if low is not None and high is None:
                raise InvalidInputError(
                    f'{low_name} is given without {high_name}: give {high_name} too '
                    f'({low_name} only sets an asymmetric floor)'
                )
        for value, label in ((scaling_velocity, 'velocity_scaling'),
                             (scaling_acceleration, 'acceleration_scaling')):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not (
                    np.isfinite(value) and 0 < value <= 1):
                raise InvalidInputError(f'{label} is {value!r}: must be a number in (0, 1]')
        lower, upper = _position_bounds(min_position, max_position, names)
        limits = cls(
            max_velocity=positive(max_velocity, 'max_velocity', scaling_velocity),
            max_acceleration=positive(max_acceleration, 'max_acceleration', scaling_acceleration),
            max_jerk=positive(max_jerk, 'max_jerk', scaling_acceleration),
            min_velocity=negative(min_velocity, 'min_velocity', scaling_velocity),
            min_acceleration=negative(min_acceleration, 'min_acceleration', scaling_acceleration),
            min_position=lower,
            max_position=upper,
        )
        # Checked here for these joints: the planners need not check the arrays again, and
        # what the checks derive from them once (:meth:`derived`) stays true: the arrays are
        # the Limits' own and read-only.
        for value in limits.__dict__.values():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
        object.__setattr__(limits, 'checked_for', len(names))
        return limits

    def derived(self):
        """
        Return this object's cache of values derived from its fields: a dict, made on first use.

        For checks that prepare their bounds once per Limits (the fields of a frozen Limits
        never change). Not pickled: a copy rebuilds what it needs.
        """
        found = self.__dict__.get('_derived')
        if found is None:
            found = {}
            object.__setattr__(self, '_derived', found)
        return found

    def __getstate__(self):
        """Return the state to pickle: the fields and the check mark, not the derived values."""
        state = self.__dict__.copy()
        state.pop('_derived', None)
        return state

    def checked_for_joints(self, count):
        """
        Return whether :meth:`create` checked these limits for ``count`` joints.

        Checked means finite (n,) arrays, maxima > 0, minima < 0; False for a Limits built
        field by field.
        """
        return self.__dict__.get('checked_for') == count

    @property
    def has_positions(self):
        """Whether some joint has a finite position bound."""
        return self.min_position is not None and bool(
            np.isfinite(self.min_position).any() or np.isfinite(self.max_position).any())

    def positions_only(self):
        """
        Return these limits' position bounds alone.

        What a motion already timed is checked against after it was changed, e.g. by an
        appended stop.
        """
        return Limits(min_position=self.min_position, max_position=self.max_position)

    def subset(self, columns):
        """Return the limits of the joints at ``columns`` (indices), every quantity."""
        return Limits(*(None if getattr(self, name) is None else getattr(self, name)[columns]
                        for name in LIMIT_FIELDS))

    def check_positions(self, positions, field, joint_names):
        """
        Raise InvalidInputError when a row of ``positions`` lies beyond the position bounds.

        ``positions`` is (n,) or (N, n); a row fails when it lies beyond the bounds by more
        than :data:`POSITION_TOLERANCE`. The error names the point, the joint, the value and
        the bounds.
        """
        if not self.has_positions:
            return
        rows = np.atleast_2d(positions)
        lower, upper = self.min_position, self.max_position
        outside = (rows < lower - POSITION_TOLERANCE) | (rows > upper + POSITION_TOLERANCE)
        if outside.any():
            k, j = (int(i) for i in np.argwhere(outside)[0])
            where = f'{field}[{k}]' if np.ndim(positions) == 2 else field
            raise InvalidInputError(
                f"{where} position of joint '{joint_names[j]}' is {rows[k, j]:.6g}: beyond "
                f'its position limits [{lower[j]:.6g}, {upper[j]:.6g}]')

    def require(self, *quantities, method=''):
        """Raise InvalidInputError unless every named limit ('max_velocity', ...) is set."""
        for name in quantities:
            if getattr(self, name) is None:
                prefix = f"method '{method}' " if method else ''
                raise InvalidInputError(f'limits.{name} is missing: {prefix}needs it')

    def lower_velocity(self):
        """Return the velocity floor (negative), or None."""
        if self.min_velocity is not None:
            return self.min_velocity
        return None if self.max_velocity is None else -self.max_velocity

    def lower_acceleration(self):
        """Return the acceleration floor (negative), or None."""
        if self.min_acceleration is not None:
            return self.min_acceleration
        return None if self.max_acceleration is None else -self.max_acceleration


# Shared by every request without limits (a frozen Limits of Nones cannot change).
NO_LIMITS = Limits()
LIMIT_FIELDS = ('max_velocity', 'max_acceleration', 'max_jerk', 'min_velocity',
                'min_acceleration', 'min_position', 'max_position')
# A position this far (rad or m) beyond a bound is still within it: rounding of a plan that
# ends exactly at a bound.
POSITION_TOLERANCE = 1e-9


def _position_bounds(min_position, max_position, names):
    """
    Return the checked position bounds ``(lower (n,), upper (n,))``.

    ``(lower (n,), upper (n,))`` (±inf where not given), or (None, None) for neither;
    InvalidInputError for NaN, a wrong length, or lower > upper.
    """
    if min_position is None and max_position is None:
        return None, None
    n = len(names)
    bounds = []
    for value, name, default in ((min_position, 'min_position', -np.inf),
                                 (max_position, 'max_position', np.inf)):
        if value is None:
            bounds.append(np.full(n, default))
            continue
        array = float_array(value, name)  # (±inf allowed: no bound on that side)
        if array.ndim == 0:
            array = np.full(n, float(array))
        if array.shape != (n,):
            raise InvalidInputError(f'{name} has {array.size} values: expected {n} (one per '
                                    f'joint of {names})')
        if np.isnan(array).any():
            j = int(np.argmax(np.isnan(array)))
            raise InvalidInputError(f"{name} of joint '{names[j]}' is NaN: must be a number "
                                    '(inf for no bound)')
        bounds.append(np.array(array, dtype=float))  # the Limits' own (made read-only)
    lower, upper = bounds
    if (lower > upper).any():
        j = int(np.argmax(lower > upper))
        raise InvalidInputError(f"min_position of joint '{names[j]}' is {lower[j]:.6g}: above "
                                f'its max_position {upper[j]:.6g}')
    return lower, upper


@dataclass(frozen=True, eq=False)
class Waypoint(State):
    """
    One waypoint: a :class:`State` (n,) whose velocities and accelerations may be None.

    None leaves them to the planner; ``time`` (s) is None for a request the planner times.
    """

    velocities: np.ndarray = None
    accelerations: np.ndarray = None
    time: float = None


@dataclass(frozen=True)
class PlanRequest:
    """
    A planning request. The first waypoint is the start state.

    ``options`` holds the method-specific settings (``via_velocity``, ``acceleration``, ...),
    read and checked by the method's options dataclass (:mod:`traj_node.core.methods`).
    """

    method: str
    joint_names: list
    waypoints: tuple
    limits: Limits = field(default_factory=Limits)
    options: dict = field(default_factory=dict)

    # -- convenient views ------------------------------------------------------------------
    @property
    def n_joints(self):
        return len(self.joint_names)

    @property
    def positions(self):
        """Return the (N, n) waypoint positions, a new array each time."""
        stacked = self.__dict__.get('_stacked_positions')
        if stacked is not None:
            return stacked.copy()  # the waypoints' positions are rows of it
        return np.array([w.positions for w in self.waypoints])

    @property
    def times(self):
        """(N,) waypoint times, or None when the request leaves timing to the planner."""
        if self.waypoints[0].time is None and all(w.time is None for w in self.waypoints):
            return None
        return np.array([w.time for w in self.waypoints])

    def velocities(self, default=0.0):
        """(N, n) waypoint velocities, ``default`` where a waypoint gives none (NaN allowed)."""
        return np.array([
            np.full(self.n_joints, default) if w.velocities is None else w.velocities
            for w in self.waypoints
        ])

    def accelerations(self, default=0.0):
        """(N, n) waypoint accelerations, ``default`` where a waypoint gives none."""
        return np.array([
            np.full(self.n_joints, default) if w.accelerations is None else w.accelerations
            for w in self.waypoints
        ])

    def require_waypoints(self, minimum, maximum=None):
        """Raise InvalidInputError unless minimum <= len(waypoints) <= maximum."""
        count = len(self.waypoints)
        if count < minimum or (maximum is not None and count > maximum):
            want = f'exactly {minimum}' if maximum == minimum else (
                f'at least {minimum}' if maximum is None else f'{minimum} to {maximum}')
            raise InvalidInputError(
                f"waypoints has {count} point(s): method '{self.method}' needs {want}"
            )

    def require_times(self):
        """Return the (N,) times; InvalidInputError when the request has none."""
        times = self.times
        if times is None:
            raise InvalidInputError(
                f"waypoints[*].time is missing: method '{self.method}' needs waypoint times"
            )
        return times

    # -- construction ----------------------------------------------------------------------
    @classmethod
    def create(cls, method, joint_names, waypoints, limits=None, options=None):
        """
        Return a validated request.

        ``waypoints``: Waypoint objects, other States (untimed: e.g. a generator's setpoint
        as the start) or dicts with ``positions`` and optional ``velocities``,
        ``accelerations``, ``time``. ``limits``: a Limits or a dict of
        Limits.create keywords.
        """
        if not isinstance(method, str) or not method:
            raise InvalidInputError(f'method must be a non-empty string, got {method!r}')
        names = joint_names_list(joint_names)
        n = len(names)
        if isinstance(waypoints, (str, bytes)) or not hasattr(waypoints, '__len__'):
            raise InvalidInputError(f'waypoints must be a list, got {type(waypoints).__name__}')
        if len(waypoints) == 0:
            raise InvalidInputError('waypoints is empty: at least a start and a goal are needed')
        if len(waypoints) > MAX_WAYPOINTS:
            raise InvalidInputError(
                f'waypoints has {len(waypoints)} points: at most {MAX_WAYPOINTS} (a start '
                f'state and {MAX_GOAL_POINTS} goal points)'
            )
        checked = _plain_waypoints(waypoints, n)
        plain = checked is not None
        if not plain:
            checked = _checked_waypoints(waypoints, names)
        request = cls._finish(method, names, checked, limits, options, times_checked=plain)
        stacked = checked[0].positions.base if plain else None
        if stacked is not None and stacked.shape == (len(checked), n):
            # The plain path's waypoint positions are the rows of one (N, n) array.
            object.__setattr__(request, '_stacked_positions', stacked)
        return request

    @classmethod
    def _finish(cls, method, names, checked, limits, options, *, times_checked=False):
        """
        Build the request from checked waypoints: timing rules, limits and options.

        ``times_checked``: every waypoint or none has a time, increasing (the plain path).
        """
        if not times_checked:  # (the plain path has every time or none, increasing)
            timed = [w.time is not None for w in checked]
            # All or none; only the first may be left out (it then defaults to 0).
            if any(timed) and not all(timed[1:]):
                k = timed.index(False, 1)
                raise InvalidInputError(
                    f'waypoints[{k}].time is missing: give a time for every waypoint or for '
                    'none'
                )
            if all(timed[1:]) and len(checked) > 1 and checked[0].time is None:
                first = checked[0]
                checked[0] = Waypoint(first.positions, first.velocities, first.accelerations,
                                      0.0)
            if len(checked) > 1 and checked[0].time is not None:
                increasing_times([w.time for w in checked], 'waypoints[*].time')
        if limits is None:
            limits = NO_LIMITS
        elif isinstance(limits, dict):
            known = set(LIMIT_FIELDS)
            unknown = sorted(set(limits) - known)
            if unknown:
                raise InvalidInputError(
                    f"limits.{unknown[0]} is not a limit (known: {', '.join(sorted(known))})"
                )
            limits = Limits.create(names, **limits)
        elif not isinstance(limits, Limits):
            raise InvalidInputError(f'limits must be a mapping, got {limits!r}')
        if options is not None and not isinstance(options, Mapping):
            raise InvalidInputError(f'options must be a mapping, got {options!r}')
        options = dict(options or {})
        request = cls(method, names, tuple(checked), limits, options)
        # Every waypoint array is a finite (n,) float array: planners need not check again.
        object.__setattr__(request, '_waypoints_checked', True)
        return request

    @property
    def waypoints_checked(self):
        """
        Return whether :meth:`create` checked the waypoints.

        Checked means finite (n,) arrays, times in order; False for a request built field by
        field.
        """
        return self.__dict__.get('_waypoints_checked', False)

    @classmethod
    def from_dict(cls, data):
        """Build a request from its mapping (parsed YAML or JSON)."""
        if not isinstance(data, dict):
            raise InvalidInputError(f'request must be a mapping, got {type(data).__name__}')
        known = {'method', 'joint_names', 'waypoints', 'limits', 'options'}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidInputError(
                f"{unknown[0]} is not a request field (known: {', '.join(sorted(known))})"
            )
        for key in ('method', 'joint_names', 'waypoints'):
            if key not in data:
                raise InvalidInputError(f'{key} is missing from the request')
        options = data.get('options') or {}
        if not isinstance(options, dict):
            raise InvalidInputError(f'options must be a mapping, got {options!r}')
        return cls.create(data['method'], data['joint_names'], data['waypoints'],
                          data.get('limits'), options)


_WAYPOINT_FIELDS = frozenset(('positions', 'velocities', 'accelerations', 'time'))


def _plain_waypoints(waypoints, n):
    """
    Return the Waypoints of a well-formed list in a few array operations, or None.

    Well-formed: every waypoint a dict of known fields with ``positions``; ``velocities``,
    ``accelerations`` and ``time`` each given by every waypoint or by none; each field
    stacking to (N, n) (times to (N,), strictly increasing) of finite values within
    MAX_MAGNITUDE. Anything else returns None and :func:`_checked_waypoints` checks field
    by field, naming the culprit: this path accepts only what that one accepts, with the
    same values. A boolean anywhere is not a number (numpy would make one of it among
    numbers): it leaves this path too, for the checks to refuse it.
    """
    count = len(waypoints)
    given = set()
    for w in waypoints:
        if type(w) is not dict:
            return None
        given.update(w)
    if not given <= _WAYPOINT_FIELDS or 'positions' not in given:
        return None
    columns = {}
    if 'time' in given and count <= 64:
        # Plain Python numbers (most requests): checked in one loop, without an array.
        times, previous = [], -math.inf
        for w in waypoints:
            x = w.get('time')
            if type(x) is not float and type(x) is not int:
                break
            if type(x) is int and abs(x) > MAX_MAGNITUDE:
                return None  # (an int too large for a float, too): the checks say which
            x = float(x)
            if not (previous < x and -MAX_MAGNITUDE <= x <= MAX_MAGNITUDE):
                return None  # out of order, out of range or NaN: the checks say which
            times.append(x)
            previous = x
        else:
            columns['time'] = times
    try:
        for key in given:
            if key in columns:
                continue
            rows = [w.get(key) for w in waypoints]
            if _holds_bool(rows, key == 'time'):
                return None  # the checks refuse it, naming the waypoint and the field
            array = np.asarray(rows)
            if array.dtype.kind not in 'fiu':
                return None  # strings, booleans, None among them: the checks say which
            array = array.astype(float, copy=False)
            # One test for NaN, inf and magnitude: a NaN maximum compares false.
            if array.shape != ((count,) if key == 'time' else (count, n)) or not (
                    np.abs(array).max() <= MAX_MAGNITUDE):
                return None
            columns[key] = array
    except (TypeError, ValueError, OverflowError):  # ragged, None, not numbers, huge ints
        return None
    positions = columns['positions']
    velocities = columns.get('velocities')
    accelerations = columns.get('accelerations')
    times = columns.get('time')
    if isinstance(times, np.ndarray):
        if count > 1 and not (times[1:] > times[:-1]).all():
            return None
        times = times.tolist()
    return [_waypoint(positions[i], None if velocities is None else velocities[i],
                      None if accelerations is None else accelerations[i],
                      None if times is None else times[i]) for i in range(count)]


_BOOLS = frozenset((bool, np.bool_))


def _holds_bool(rows, scalars):
    """
    Return whether ``rows`` (one field of every waypoint) hold a boolean.

    ``scalars``: each row is one value (``time``), else a vector. Raises TypeError for a
    row that is neither a vector nor an array (the caller leaves the plain path then).
    """
    if scalars:
        return not _BOOLS.isdisjoint(map(type, rows))
    for row in rows:
        if type(row) is np.ndarray:
            if row.dtype.kind == 'b':
                return True
        elif not _BOOLS.isdisjoint(map(type, row)):
            return True
    return False


def _waypoint(positions, velocities, accelerations, time):
    """
    Build ``Waypoint(positions, velocities, accelerations, time)`` of checked fields.

    It is built without the frozen dataclass's per-field setattr calls (the same object).
    """
    waypoint = object.__new__(Waypoint)
    waypoint.__dict__.update(positions=positions, velocities=velocities,
                             accelerations=accelerations, time=time)
    return waypoint


def _checked_waypoints(waypoints, names):
    """Return the Waypoints, each field checked in turn (errors name waypoint, field, joint)."""
    n = len(names)
    checked = []
    for i, w in enumerate(waypoints):
        if isinstance(w, State):  # a Waypoint, or any state (a setpoint): untimed
            w = {'positions': w.positions, 'velocities': w.velocities,
                 'accelerations': w.accelerations,
                 'time': w.time if isinstance(w, Waypoint) else None}
        if not isinstance(w, dict):
            raise InvalidInputError(f'waypoints[{i}] must be a mapping, got {w!r}')
        unknown = sorted(set(w) - {'positions', 'velocities', 'accelerations', 'time'})
        if unknown:
            raise InvalidInputError(
                f'waypoints[{i}].{unknown[0]} is not a waypoint field '
                '(known: positions, velocities, accelerations, time)'
            )
        if w.get('positions') is None:
            raise InvalidInputError(f'waypoints[{i}].positions is missing')

        def vector(key):
            value = w.get(key)
            if value is None:
                return None
            if isinstance(value, (list, tuple)) and not _BOOLS.isdisjoint(map(type, value)):
                # numpy makes a boolean among numbers a number: refused as one alone is
                raise InvalidInputError(f'waypoints[{i}].{key} must be numbers, got {value!r}')
            array = finite_array(value, f'waypoints[{i}].{key}', ndim=1)
            if array.shape != (n,):
                raise InvalidInputError(
                    f'waypoints[{i}].{key} has {array.size} values: expected {n} '
                    f'(one per joint of {names})'
                )
            too_large = np.abs(array) > MAX_MAGNITUDE
            if too_large.any():
                j = int(np.argmax(too_large))
                raise InvalidInputError(
                    f"waypoints[{i}].{key} of joint '{names[j]}' is {array[j]:.6g}: "
                    f'|value| must be <= {MAX_MAGNITUDE:.0e}'
                )
            return array

        time = w.get('time')
        if time is not None:
            time = float(finite_array(time, f'waypoints[{i}].time', ndim=0))
            if abs(time) > MAX_MAGNITUDE:
                raise InvalidInputError(
                    f'waypoints[{i}].time is {time:.6g}: |time| must be <= '
                    f'{MAX_MAGNITUDE:.0e} s'
                )
        checked.append(Waypoint(vector('positions'), vector('velocities'),
                                vector('accelerations'), time))
    return checked
