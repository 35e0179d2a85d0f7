r"""
The bridge to the ruckig library: checked inputs, translated errors, exact conversion.

Three jobs, shared by the offline method (:mod:`ruckig_method`), the offline via-point chain
(:mod:`ruckig_via`) and the online generator (:mod:`online`):

1. :func:`check_limits_for_ruckig` / :func:`check_target` validate limits and target states
   *before* ruckig sees them (NaN/inf, lengths, non-positive limits, target velocity or
   acceleration outside its limit), each message naming the joint, the value and the rule.
2. :func:`calculate` runs ``Ruckig.calculate`` and turns a ``RuckigError`` or a negative
   ``Result`` into :class:`InvalidInputError` / :class:`InfeasibleError`, with ruckig's
   "DoF k" replaced by the joint name.
3. :func:`to_trajectory` converts ruckig's trajectory into a core :class:`Trajectory`
   *exactly*. Ruckig's jerk is piecewise constant per DoF: an optional two-phase brake
   pre-profile (when the start state is outside the limits) followed by seven phases of
   durations ``profile.t`` with jerks ``profile.j`` and phase start states ``profile.p``,
   ``profile.v``, ``profile.a`` (Berscheid & Kröger, *Jerk-limited real-time trajectory
   generation with arbitrary target states*, RSS 2021, §III). On a phase starting at
   :math:`t_i` with state :math:`(p_i, v_i, a_i)` and jerk :math:`j_i`:

   .. math:: q(t) = p_i + v_i \tau + \tfrac{1}{2} a_i \tau^2 + \tfrac{1}{6} j_i \tau^3,
             \quad \tau = t - t_i

   The breaks of the core trajectory are the union of every DoF's switch times; on each
   piece every DoF's cubic is re-expanded about the piece start. After a DoF's own profile
   ends (``synchronization: none``) ruckig keeps its final acceleration with zero jerk,
   and so does the tail piece here. The converted trajectory carries ``limits_hold_from``:
   per joint, the absolute time at which *its own* brake ends (its start time when it needs
   none); :mod:`limits` checks each joint from there on, since its brake starts outside
   the limits, while the joints that start within theirs stay checked during it.
"""

import functools
from itertools import accumulate
import math
import re
import struct

import numpy as np

from .errors import InfeasibleError, InvalidInputError
from .limits import PhaseScreen, record_within_limits
from .trajectory import Trajectory
from .validation import joint_vector

# Switch times closer than this (s) are merged: a zero-width piece carries no motion. Two
# switches that are one absolute time once the start time is added (after hours of generator
# clock one ulp is ~4e-12 s) are merged too: the breaks must stay strictly increasing.
MERGE_TOLERANCE_S = 1e-12
# A zero-duration motion (already at the target) still needs one piece to be a Trajectory.
ZERO_MOTION_DURATION_S = 1e-9

# Ruckig reaches a target position to within this (rad or m), not exactly: it accepts a
# profile whose final position is that close. Over 30 000 random 3-DoF problems from moving
# states the worst final error was 9.9e-9, and 0.3 % were beyond 1e-9. A ruckig plan, and the
# stream that plays it, end where ruckig ends.
RUCKIG_POSITION_PRECISION = 1e-8

SYNCHRONIZATIONS = ('time', 'phase', 'none')
# Ruckig refuses a motion that would last longer than this (s) with result code -101
# (ErrorTrajectoryDuration), which its Python binding does not name; only a single DoF
# without a minimum duration or discrete durations escapes the check. No position bound can
# rule it out (1e4 rad at 1 rad/s already takes 1e4 s): a motion lasts at least
# |distance| / max_velocity, so the limit depends on the limits in use. The error names the
# duration ruckig computed and the joint that needs the longest.
RUCKIG_MAX_DURATION_S = 7.6e3
DURATION_LIMIT_CODE = -101


def _ruckig():
    import ruckig  # local: keep `import traj_node.core` light

    return ruckig


# -- validation before ruckig -------------------------------------------------------------
def check_limits_for_ruckig(limits, joint_names):
    """
    ``(vmax, vmin, amax, amin, jmax)`` as (n,) float arrays, checked for ruckig.

    Needs max_velocity, max_acceleration and max_jerk; min_velocity/min_acceleration default to
    the negated maxima. Every maximum must be finite and > 0, every minimum finite and < 0
    (already so for limits from :meth:`Limits.create` for these joints: not checked again).
    """
    if not hasattr(limits, 'checked_for_joints'):
        raise InvalidInputError(
            f'limits must be a Limits (Limits.create(joint_names, ...)), got '
            f'{type(limits).__name__}')
    if (limits.max_velocity is not None and limits.max_acceleration is not None
            and limits.max_jerk is not None and limits.checked_for_joints(len(joint_names))):
        return (limits.max_velocity, limits.lower_velocity(), limits.max_acceleration,
                limits.lower_acceleration(), limits.max_jerk)
    values = {}
    for name in ('max_velocity', 'max_acceleration', 'max_jerk'):
        value = getattr(limits, name)
        if value is None:
            raise InvalidInputError(f'limits.{name} is missing: ruckig needs it for every joint')
        array = joint_vector(value, f'limits.{name}', joint_names)
        bad = array <= 0
        if bad.any():
            j = int(np.argmax(bad))
            raise InvalidInputError(
                f"limits.{name} of joint '{joint_names[j]}' is {array[j]}: must be > 0"
            )
        values[name] = array
    for name, default in (('min_velocity', 'max_velocity'),
                          ('min_acceleration', 'max_acceleration')):
        value = getattr(limits, name)
        if value is None:
            values[name] = -values[default]
            continue
        array = joint_vector(value, f'limits.{name}', joint_names)
        bad = array >= 0
        if bad.any():
            j = int(np.argmax(bad))
            raise InvalidInputError(
                f"limits.{name} of joint '{joint_names[j]}' is {array[j]}: must be < 0"
            )
        values[name] = array
    return (values['max_velocity'], values['min_velocity'], values['max_acceleration'],
            values['min_acceleration'], values['max_jerk'])


def _check_within(values, lower, upper, field, joint_names):
    # Relative slack: a state planned exactly at a limit must not be rejected by rounding.
    slack = 1e-9 * np.maximum(1.0, np.abs(upper))
    if ((values <= upper + slack) & (values >= lower - slack)).all():
        return  # the usual case, in three array operations; else find the joint to name
    for j in range(len(joint_names)):
        if values[j] > upper[j] + slack[j] or values[j] < lower[j] - slack[j]:
            raise InvalidInputError(
                f"{field} of joint '{joint_names[j]}' is {values[j]:.9g}: must be within "
                f'[{lower[j]:.9g}, {upper[j]:.9g}] (its velocity/acceleration limits)'
            )


def check_target(positions, velocities, accelerations, bounds, joint_names, field='target',
                 *, departure=False, checked=False):
    """
    Return the target state as three (n,) arrays, checked finite and within the limits.

    ``bounds`` is the tuple from :func:`check_limits_for_ruckig`. Velocities/accelerations
    default to zero. A target that no jerk-limited motion can arrive in within the velocity
    limits is rejected as well: ramping the acceleration from 0 to a at :math:`j_{max}`
    changes the velocity by :math:`a|a| / (2 j_{max})`, so the velocity just before,
    :math:`v - a|a| / (2 j_{max})`, must be within the limits. With ``departure`` (a via
    state the motion also leaves) the velocity after ramping a back to 0,
    :math:`v + a|a| / (2 j_{max})`, must be too.
    """
    vmax, vmin, amax, amin, jmax = bounds
    p, v, a = check_state(positions, velocities, accelerations, joint_names, field,
                          checked=checked)
    if velocities is None and accelerations is None:
        return p, v, a  # at rest: within any limits (minima < 0 < maxima)
    _check_within(v, vmin, vmax, f'{field}.velocities', joint_names)
    _check_within(a, amin, amax, f'{field}.accelerations', joint_names)
    # Arriving with acceleration a at velocity v means the velocity was v - a|a|/(2 jmax)
    # just before (jerk-limited ramp of a): that velocity must be within the limits too.
    before = v - a * np.abs(a) / (2 * jmax)
    _check_within(before, vmin, vmax,
                  f'{field} velocity before the acceleration ramp (v - a|a|/(2 max_jerk))',
                  joint_names)
    if departure:
        after = v + a * np.abs(a) / (2 * jmax)
        _check_within(after, vmin, vmax,
                      f'{field} velocity after the departing acceleration ramp '
                      '(v + a|a|/(2 max_jerk))', joint_names)
    return p, v, a


def check_state(positions, velocities, accelerations, joint_names, field='start', *,
                checked=False):
    """
    Return a current state as three finite (n,) arrays (any values: ruckig brakes if needed).

    ``checked``: the arrays come from a validated request (finite, one per joint), so only
    the missing ones are filled in.
    """
    n = len(joint_names)
    if checked:
        return (positions, np.zeros(n) if velocities is None else velocities,
                np.zeros(n) if accelerations is None else accelerations)
    p = joint_vector(positions, f'{field}.positions', joint_names)
    v = np.zeros(n) if velocities is None else joint_vector(
        velocities, f'{field}.velocities', joint_names)
    a = np.zeros(n) if accelerations is None else joint_vector(
        accelerations, f'{field}.accelerations', joint_names)
    return p, v, a


_SYNCHRONIZATION_TABLE = {}


def synchronization_enum(name):
    """Return ruckig's Synchronization for the option value ``time`` | ``phase`` | ``none``."""
    table = _SYNCHRONIZATION_TABLE
    if not table:
        ruckig = _ruckig()
        table.update({'time': ruckig.Synchronization.Time,
                      'phase': ruckig.Synchronization.Phase,
                      'none': ruckig.Synchronization.No})
    if name not in table:
        raise InvalidInputError(
            f"options.synchronization is {name!r}: must be one of {', '.join(SYNCHRONIZATIONS)}"
        )
    return table[name]


# -- ruckig calls ---------------------------------------------------------------------------
_UNKNOWN_RESULT = re.compile(r'(-?\d+) is not a valid Result')


def unknown_result_code(error):
    """
    Return the integer code when ``error`` is the binding's "-101 is not a valid Result.".

    Returns None for any other error. Ruckig's C++ core returns codes (e.g. -101) that the
    Python enum lacks; converting them raises ValueError inside ``calculate``.
    """
    match = _UNKNOWN_RESULT.search(str(error))
    return None if match is None else int(match.group(1))


def _floats(values):
    """``values`` (an array or a sequence) as a list of Python floats."""
    return values.tolist() if isinstance(values, np.ndarray) else list(values)


class RuckigProblem:
    """
    A reusable ruckig calculator and input for ``n`` DoFs with fixed limits.

    Re-using the objects keeps a calculation at ruckig's own cost (tens of µs), which the
    via-point optimiser relies on. ``control_period_s`` rounds durations up to a multiple
    of it (ruckig's ``DurationDiscretization.Discrete``).
    """

    def __init__(self, joint_names, bounds, *, synchronization='time', minimum_duration=None,
                 control_period_s=None, velocity_interface=False):
        ruckig = _ruckig()
        self.joint_names = list(joint_names)
        n = len(self.joint_names)
        self.ruckig = ruckig
        self.calculator = (ruckig.Ruckig(n) if control_period_s is None
                           else ruckig.Ruckig(n, float(control_period_s)))
        self.input = ruckig.InputParameter(n)
        self.output = ruckig.Trajectory(n)
        vmax, vmin, amax, amin, jmax = bounds
        self.bounds = bounds
        self.input.max_velocity = vmax.tolist()
        self.input.min_velocity = vmin.tolist()
        self.input.max_acceleration = amax.tolist()
        self.input.min_acceleration = amin.tolist()
        self.input.max_jerk = jmax.tolist()
        self.input.synchronization = synchronization_enum(synchronization)
        if control_period_s is not None:
            self.input.duration_discretization = ruckig.DurationDiscretization.Discrete
        if minimum_duration is not None:
            self.input.minimum_duration = float(minimum_duration)
        self.velocity_interface = bool(velocity_interface)
        if velocity_interface:
            self.input.control_interface = ruckig.ControlInterface.Velocity
        self._screen = None
        self._succeeded = (ruckig.Result.Working, ruckig.Result.Finished)

    def screen(self):
        """
        Return the :class:`~traj_node.core.limits.PhaseScreen` of this problem's limits.

        Made on first use and kept with the problem, whose limits are fixed (a problem is
        reused only for the same limit values).
        """
        if self._screen is None:
            self._screen = PhaseScreen(self.bounds, PROFILE_PHASES)
        return self._screen

    def calculate(self, start, target, *, minimum_duration=None, where='', output=None):
        """
        Calculate ruckig's trajectory from ``start`` to ``target``.

        Ruckig's trajectory from ``start`` to ``target`` ((p, v, a) tuples of sequences),
        in ``output`` (a ``ruckig.Trajectory`` the caller keeps) or else in this problem's own
        output object, which the next calculation overwrites.

        Raises InvalidInputError (ruckig rejected the input) or InfeasibleError (no
        trajectory found), naming the joint when ruckig names a DoF.
        """
        inp = self.input
        # Lists of Python floats (tolist for arrays: the binding converts those fastest).
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            _floats(start[0]), _floats(start[1]), _floats(start[2]))
        inp.target_position, inp.target_velocity, inp.target_acceleration = (
            _floats(target[0]), _floats(target[1]), _floats(target[2]))
        if minimum_duration is not None:
            inp.minimum_duration = float(minimum_duration)
        if output is None:
            output = self.output
        try:
            result = self.calculator.calculate(inp, output)
        except self.ruckig.RuckigError as error:
            text = self._named(error)
            if text.startswith('error in step'):
                # A failed profile calculation (step 1: per-DoF times, step 2: synchronised
                # profiles), not a malformed input: typically magnitudes far apart.
                raise InfeasibleError(f'ruckig found no trajectory{where}: '
                                      f'{self._step_failure(start, target, text)}') from None
            raise InvalidInputError(f'ruckig rejected the input{where}: {text}') from None
        except ValueError as error:
            code = unknown_result_code(error)
            if code is None:
                raise
            if code == DURATION_LIMIT_CODE:
                raise InfeasibleError(
                    f'ruckig found no trajectory{where}: it returned result code {code} '
                    f'(duration limit): {self._too_long(start, target, output)}'
                ) from None
            raise InfeasibleError(
                f'ruckig found no trajectory{where}: it returned result code {code}, which '
                'its Python binding does not name (a calculation error)'
            ) from None
        if result not in self._succeeded:
            raise InfeasibleError(
                f'ruckig found no trajectory{where}: {result.name} ({int(result.value)})')
        return output

    def _too_long(self, start, target, output):
        """
        Explain why the motion from ``start`` to ``target`` exceeds ruckig's duration limit.

        The explanation gives the duration ruckig computed before refusing it, and the joint
        that needs the longest.
        """
        duration = float(output.duration)
        needs = list(output.independent_min_durations)
        j = int(np.argmax(needs))
        text = (f'the motion would last {duration:.6g} s, more than the '
                f'{RUCKIG_MAX_DURATION_S:g} s ruckig plans')
        if needs[j] > RUCKIG_MAX_DURATION_S:
            vmax, vmin = self.bounds[0][j], self.bounds[1][j]
            p0, p1 = float(start[0][j]), float(target[0][j])
            velocity = vmax if p1 >= p0 else -vmin
            return (f"{text}; joint '{self.joint_names[j]}' alone needs {needs[j]:.6g} s to "
                    f'move from {p0:.6g} to {p1:.6g} at its velocity limit {velocity:.6g}')
        minimum = self.input.minimum_duration
        if minimum is not None and minimum > RUCKIG_MAX_DURATION_S:
            return f'{text} (its minimum duration is {minimum:.6g} s)'
        return (f'{text} (every joint alone needs at most {needs[j]:.6g} s: synchronising '
                'the joints or rounding to the control period lengthens it)')

    def _step_failure(self, start, target, text):
        """
        Explain a failed profile calculation, with ruckig's own ``text`` after it.

        A joint whose distance, travelled from rest to rest, would outlast
        :data:`RUCKIG_MAX_DURATION_S` under its limits (at least ``max(d / v, 2 sqrt(d / a),
        (32 d / j)^(1/3))`` for a distance d) has a limit far too small for it, and the
        explanation names it (not for a velocity-interface problem, which has no distance).
        Otherwise the magnitudes are far apart the other way (every limit of a joint above
        1e17 for a 1 m motion fails, one alone does not).
        """
        if self.velocity_interface:
            return text
        distance = np.abs(np.asarray(target[0], float) - np.asarray(start[0], float))
        vmax, vmin, amax, amin, jmax = (np.asarray(bound, float) for bound in self.bounds)
        velocity = np.where(np.asarray(target[0]) >= np.asarray(start[0]), vmax, -vmin)
        acceleration = np.minimum(amax, -amin)
        with np.errstate(divide='ignore', over='ignore', invalid='ignore'):
            needs = np.maximum.reduce([distance / velocity,
                                       2 * np.sqrt(distance / acceleration),
                                       np.cbrt(32 * distance / jmax)])
        j = int(np.argmax(needs))
        if needs[j] > RUCKIG_MAX_DURATION_S:
            return (f"joint '{self.joint_names[j]}' moves {distance[j]:.6g} under max_velocity "
                    f'{velocity[j]:.6g}, max_acceleration {acceleration[j]:.6g} and max_jerk '
                    f'{jmax[j]:.6g}, which takes at least {needs[j]:.6g} s from rest to rest: '
                    f'more than the {RUCKIG_MAX_DURATION_S:g} s ruckig plans (a limit far too '
                    f'small for the motion?); ruckig: {text}')
        return (f'its profile calculation failed on magnitudes far apart (limits far too large '
                f'for the motion, or too small; give realistic limits); ruckig: {text}')

    def _named(self, error):
        text = ' '.join(str(error).replace('[ruckig]', '').split())
        return re.sub(r'(?i)\bdof:? (\d+)',
                      lambda m: f"joint '{self.joint_names[int(m.group(1))]}'", text)


# -- conversion ---------------------------------------------------------------------------
# Per DoF, the phases in order: the seven profile phases and the tail; when some DoF brakes
# first, every DoF's two brake phases before them.
PROFILE_PHASES = 8
PHASES = 10
# The rows of the phase table, per DoF and phase: its start time, its start position,
# velocity and acceleration, its jerk (the five read from ruckig); the further velocity the
# phase reaches, for the limit screen (:func:`_screen_rows`); and the factors of the
# re-expansion: half the acceleration, half the jerk, a sixth of the jerk.
TABLE_ROWS = 9
_NO_BRAKE = ([-np.inf, -np.inf], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
# Array constants: an operation with a 0-d array costs less than one with a Python float.
_TOLERANCE, _HALF, _SIX = np.array(MERGE_TOLERANCE_S), np.array(0.5), np.array(6.0)
_ZERO = np.array(0.0)


@functools.lru_cache(maxsize=64)
def _packer(count):
    """Return the Struct packing ``count`` doubles in native order (a float64 array's)."""
    return struct.Struct(f'{count}d')


def _phase_table(dof_profiles):
    """
    Every DoF's constant-jerk phases side by side: ``(table, brakes)``.

    ``table`` is (TABLE_ROWS, n, P): per DoF and phase its local start time, start position,
    velocity, acceleration and jerk, then the rows derived from them (see
    :data:`TABLE_ROWS`; the screen's row is left 0). The phases are the seven profile
    phases and the tail (constant final acceleration, zero jerk, what ruckig's at_time does
    after a DoF's own profile ends), P = PROFILE_PHASES; when some DoF starts with a brake
    pre-profile, every DoF's two brake phases come first, P = PHASES
    (:func:`_braking_phase_table`). ``brakes`` is None when no DoF brakes, else the (n,)
    brake durations (>= 0). Phase starts are nondecreasing along each row and every row
    starts at 0 (or at -inf: a brake phase of a DoF without brake); a phase of zero
    duration starts where the next one does (so it is never the last phase started by a
    time).
    """
    # Five flat lists of floats, DoF after DoF, packed into the table at the end: converting
    # the floats one at a time (np.array, np.fromiter) costs twice as much.
    starts, p, v, a, j = [], [], [], [], []
    for profile in dof_profiles:
        if profile.brake.duration > 0:
            return _braking_phase_table(dof_profiles)
        # Each attribute access of the binding copies a list: read every one once. The
        # phase durations after a 0: their running sums below are the phase starts.
        starts.append(0.0)
        starts += profile.t
        p += profile.p
        v += profile.v
        a += profile.a
        j += profile.j
        j.append(0.0)
    n = len(dof_profiles)
    table = np.zeros((TABLE_ROWS, n, PROFILE_PHASES))
    _packer(5 * n * PROFILE_PHASES).pack_into(table, 0, *starts, *p, *v, *a, *j)
    # The profile phases one after the other: sequential sums (an accumulation adds in
    # order, as a running clock does), seven starts after the first, the last the tail's.
    np.add.accumulate(table[0], axis=1, out=table[0])
    _derive_rows(table)
    return table, None


def _derive_rows(table):
    """Fill in the re-expansion's rows of a phase table from its acceleration and jerk."""
    np.multiply(table[3:5], _HALF, out=table[6:8])
    np.divide(table[4], _SIX, out=table[8])


def _braking_phase_table(dof_profiles):
    """:func:`_phase_table` when some DoF brakes first: ten phases per DoF."""
    flat, brakes = [], []
    for profile in dof_profiles:
        brake = profile.brake
        brake_duration = brake.duration
        if brake_duration > 0:
            brake_t = brake.t
            # The brake phases from 0, one after the other; the profile after the brake
            # (its duration as ruckig reports it).
            brake_rows = ([0.0, brake_t[0]], brake.p[:2], brake.v[:2], brake.a[:2],
                          brake.j[:2])
            clock = brake_duration
        else:
            brake_rows, clock = _NO_BRAKE, 0.0
            brake_duration = 0.0
        brakes.append(brake_duration)
        # The profile phases one after the other from the brake's end: sequential sums, as
        # a running clock adds them (seven starts, then the tail's).
        flat += brake_rows[0]
        flat += accumulate(profile.t, initial=clock)
        flat += brake_rows[1]
        flat += profile.p
        flat += brake_rows[2]
        flat += profile.v
        flat += brake_rows[3]
        flat += profile.a
        flat += brake_rows[4]
        flat += profile.j
        flat.append(0.0)
    n = len(brakes)
    table = np.zeros((TABLE_ROWS, n, PHASES))
    table[:5] = np.array(flat).reshape(n, 5, PHASES).transpose(1, 0, 2)
    _derive_rows(table)
    return table, np.array(brakes)


def _dof_phases(profile):
    """
    (start times (m,), p, v, a, j (m,) each) of one DoF's constant-jerk phases + tail.

    The phases of positive duration only, one DoF at a time: the plain form of
    :func:`_phase_table`, kept as the reference the vectorised conversion is tested against.
    """
    brake = profile.brake
    brake_t, brake_duration = brake.t, brake.duration
    durations, jerks = profile.t, profile.j
    p_all, v_all, a_all = profile.p, profile.v, profile.a
    starts, p, v, a, j = [], [], [], [], []
    if brake_duration > 0:
        brake_p, brake_v, brake_a, brake_j = brake.p, brake.v, brake.a, brake.j
        clock = 0.0
        for k in range(2):
            if brake_t[k] > 0:
                starts.append(clock)
                p.append(brake_p[k]), v.append(brake_v[k]), a.append(brake_a[k])
                j.append(brake_j[k])
                clock += brake_t[k]
    clock = brake_duration if brake_duration > 0 else 0.0
    for k in range(7):
        if durations[k] > 0:
            starts.append(clock)
            p.append(p_all[k]), v.append(v_all[k]), a.append(a_all[k]), j.append(jerks[k])
        clock += durations[k]
    starts.append(clock)
    p.append(p_all[7]), v.append(v_all[7]), a.append(a_all[7]), j.append(0.0)
    return (np.array(starts), np.array(p), np.array(v), np.array(a), np.array(j))


def _distinct_switches(switches, start_time):
    """
    Return ``(breaks, phase_times)`` of the distinct ``switches``.

    ``(breaks, phase_times)``: the sorted ``switches`` (local, from 0; repeats allowed)
    without near-coincident ones (apart by more than MERGE_TOLERANCE_S, and distinct once
    ``start_time`` is added), and per piece the time whose phase it follows.

    Of switches that coincide the earliest stays the break and the latest phase runs on (the
    earlier ones lasted no longer than the gap): a piece follows the phase of the latest
    switch merged into it, extended back to its break.
    """
    return _merged_switches(np.concatenate(([-np.inf], switches, [np.inf])), start_time)[:2]


def _merged_switches(padded, start_time):
    """
    Compute :func:`_distinct_switches` of ``padded[1:-1]``, and the spread of its runs.

    ``padded`` is the sorted switches between -inf and inf: with these two the tests
    below mark the first and the last switch of every run at once. Returns ``(breaks,
    phase_times, spread)``: ``spread`` (s) is the largest distance of a piece's phase time
    from its break, how far back a piece follows its phase before the phase starts.
    """
    # Vectorised: a switch starts a new piece when it is apart from the previous one. That
    # is the sequential rule below whenever every run of merged switches lies within the
    # tolerance of its first switch (runs of near-coincident ends, the usual case): checked
    # on the last switch of each run, the farthest from its first.
    apart = padded[1:] - padded[:-1] > _TOLERANCE
    switches = padded[1:-1]
    if not start_time:
        # From 0, switches apart by more than the tolerance are distinct on the clock too.
        breaks, phase_times = switches[apart[:-1]], switches[apart[1:]]
        spread = float((phase_times - breaks).max())
        if spread <= MERGE_TOLERANCE_S:
            return breaks, phase_times, spread
        return _with_spread(_distinct_switches_sequential(switches, start_time))
    shifted = padded + start_time
    apart &= shifted[1:] > shifted[:-1]
    breaks, phase_times = switches[apart[:-1]], switches[apart[1:]]
    gaps = phase_times - breaks
    within = gaps <= MERGE_TOLERANCE_S
    within |= phase_times + start_time <= breaks + start_time
    if within.all():
        return breaks, phase_times, float(gaps.max())
    return _with_spread(_distinct_switches_sequential(switches, start_time))


def _with_spread(merged):
    """
    Return ``(breaks, phase_times, spread)`` of the sequential merge's ``(breaks, phase_times)``.

    There a run is measured from its first switch, so the next break may come within the
    tolerance of the run's last switch, and the phase lookup (phases starting up to the
    tolerance after a piece's phase time) may then give the piece before it the phase of that
    next break: the piece runs up to twice the tolerance before its phase, whatever the width
    of its own run. The spread counts that.
    """
    breaks, phase_times = merged
    return breaks, phase_times, max(float((phase_times - breaks).max()),
                                    2 * MERGE_TOLERANCE_S)


def _distinct_switches_sequential(switches, start_time):
    """
    Compute :func:`_distinct_switches` one switch at a time.

    This is the rule itself, and also the reference the vectorised form is tested against.
    """
    breaks, phase_times = [float(switches[0])], [float(switches[0])]
    for switch in switches[1:]:
        last = breaks[-1]
        if switch - last > MERGE_TOLERANCE_S and (switch + start_time) > (last + start_time):
            breaks.append(float(switch))
            phase_times.append(float(switch))
        else:
            phase_times[-1] = float(switch)
    return np.array(breaks), np.array(phase_times)


def to_trajectory(ruckig_trajectory, joint_names, *, method='ruckig', start_time=0.0,
                  limits=None, screen=None):
    """
    Return the exact core :class:`Trajectory` of a single-section ruckig trajectory.

    The result is cubic, its duration is ruckig's (or 1e-9 s when ruckig's is zero) and its
    samples equal ``ruckig_trajectory.at_time`` to rounding. Its ``limits_hold_from`` is, per
    joint, ``start_time`` plus that joint's brake pre-profile duration (0 when its start is
    within its limits), at most the duration.

    With ``limits`` (a :class:`~traj_node.core.request.Limits` with velocity, acceleration
    and jerk limits) and no joint braking, the plan's phases are screened against them
    (:class:`~traj_node.core.limits.PhaseScreen`); a plan the screen passes is recorded as
    within them, and :func:`~traj_node.core.limits.check_limits` does not check its
    velocity, acceleration and jerk again. ``screen``: the PhaseScreen of these limits,
    when the caller keeps one (:meth:`RuckigProblem.screen`).
    """
    table, brakes, duration = phases_of(ruckig_trajectory)
    if limits is not None and screen is None and brakes is None:
        screen = _screen_of(limits)
    return trajectory_from_phases(table, brakes, duration, joint_names, method=method,
                                  start_time=start_time, limits=limits, screen=screen)


def _screen_of(limits):
    """Return the PhaseScreen of ``limits``, or None when one of the three is missing."""
    if limits.max_velocity is None or limits.max_acceleration is None or (
            limits.max_jerk is None):
        return None
    return PhaseScreen((limits.max_velocity, limits.lower_velocity(), limits.max_acceleration,
                        limits.lower_acceleration(), limits.max_jerk), PROFILE_PHASES)


def phases_of(ruckig_trajectory):
    """
    Return ``(table, brakes, duration)`` of a single-section ruckig trajectory.

    Its phase table and the per-joint brake durations (None when no joint brakes), as
    :func:`_phase_table` gives them, and ruckig's duration (s). Read at once: a reused ruckig
    output object is overwritten by the next calculation.
    """
    profiles = ruckig_trajectory.profiles
    if len(profiles) != 1:
        raise InvalidInputError(
            f'ruckig trajectory has {len(profiles)} sections: only single-section '
            'trajectories are converted (intermediate positions are never used)'
        )
    table, brakes = _phase_table(profiles[0])
    return table, brakes, float(ruckig_trajectory.duration)


def _phase_widths(t0, end):
    """
    Return ``(h, real)`` (n, P): each phase's duration (0 if it does not last), and if it does.

    Not a phase of zero width, nor a brake phase of a DoF that does not brake (it starts at
    -inf: a width of NaN, or of inf for the second).
    """
    with np.errstate(invalid='ignore'):
        h = np.empty_like(t0)
        np.subtract(t0[:, 1:], t0[:, :-1], out=h[:, :-1])
        np.subtract(end, t0[:, -1], out=h[:, -1])
    real = (h > 0.0) & np.isfinite(t0)
    return np.where(real, h, 0.0), real


def position_range(table, end):
    """
    Return ``(lows, highs)`` (n,): :func:`position_extrema` without the times, in fewer steps.

    The phase starts that last, the profile's start, the tail's start and end bound the
    positions unless a phase turns (see :func:`position_extrema`); only the phases that turn
    are solved. For the position-limit check of every retarget (its times are asked for
    only when a bound is crossed).
    """
    t0, p, v, a, j = table[:5]
    h, real = _phase_widths(t0, end)
    tail = h[:, -1]
    final = p[:, -1] + tail * (v[:, -1] + tail * (0.5 * a[:, -1]))
    edges = np.stack((p[:, -PROFILE_PHASES], p[:, -1], final), axis=1)
    lows = np.minimum(np.where(real, p, np.inf).min(axis=1), edges.min(axis=1))
    highs = np.maximum(np.where(real, p, -np.inf).max(axis=1), edges.max(axis=1))
    turning = _turning(p, v, a, j, h, real)
    if turning is not None:
        for d, k in zip(*np.nonzero(turning)):
            for value, _ in _turns(*(float(x[d, k]) for x in (p, v, a, j, h))):
                lows[d] = min(lows[d], value)
                highs[d] = max(highs[d], value)
    return lows, highs


def _turning(p, v, a, j, h, real):
    """
    Return (n, P) bool of the phases whose velocity may vanish inside them, or None if none.

    Its velocity changes sign between the start (its sign just after the start: that of v,
    else of a, else of j) and the end, or the acceleration changes sign and the velocity at
    that vertex, ``v - a^2 / (2 j)``, has the other sign.
    """
    v_end = j * (0.5 * h)
    v_end += a
    v_end *= h
    v_end += v
    direction = np.where(v != 0.0, v, np.where(a != 0.0, a, j))
    turning = direction * v_end < 0.0
    across = a * (a + h * j) < 0.0
    across &= real
    if across.any():
        with np.errstate(invalid='ignore', divide='ignore'):
            vertex = v - a * a / (2.0 * j)
        turning |= across & (direction * vertex < 0.0)
    turning &= real
    return turning if turning.any() else None


def _turns(p, v, a, j, h):
    """Yield ``(position, tau)`` where the velocity of one phase vanishes inside it."""
    if j:
        # Roots of (j/2) tau^2 + a tau + v: q = -(a + sign(a) sqrt(a^2 - 2 j v)) / 2,
        # the roots 2 q / j and v / q (no cancellation between a and the root).
        q = -0.5 * (a + math.copysign(math.sqrt(max(a * a - 2.0 * j * v, 0.0)), a))
        roots = (2.0 * q / j, v / q) if q else (0.0,)
    else:
        roots = (-v / a,)
    for tau in roots:
        if 0.0 < tau < h:
            yield p + tau * (v + tau * (0.5 * a + tau * (j / 6.0))), tau


def position_extrema(table, end):
    r"""
    Return each DoF's exact position extrema over a phase table: ``(lows, highs, t_low, t_high)``.

    ``table`` and the local ``end`` (s) as :func:`phases_of` gives them; each result is (n,),
    the times local. Only phases of positive duration count, each on its own cubic (a phase
    of zero duration may carry no state: ruckig leaves a brake's unused second phase unset).
    The position is monotonic on a phase whose velocity keeps its sign, so its extrema are
    at the phase's ends. Inside a phase the velocity :math:`v + a\tau + j\tau^2/2` can
    vanish only where it changes sign between the start (its sign just after the start: that
    of v, else of a, else of j) and the end, or where the acceleration changes sign and the
    velocity at that vertex, :math:`v - a^2 / (2 j)`, has the other sign: only those phases
    are solved, root by root (the numerically stable quadratic formula). Ruckig's own
    ``position_extrema`` is not used: its community edition misses an extremum inside a
    constant-acceleration phase (a joint that turns back there).
    """
    t0, p, v, a, j = table[:5]
    n, count = t0.shape
    h, real = _phase_widths(t0, end)
    # Each phase's end state on its own cubic.
    half_a, sixth_j = 0.5 * a, j / 6.0
    p_end = p + h * (v + h * (half_a + h * sixth_j))  # (a phase that does not last: its start)
    turning = _turning(p, v, a, j, h, real)
    # The candidates: the start and end of every phase that lasts, and the profile's start
    # (after any brake; a DoF whose phases all last 0 is there throughout).
    rows = np.arange(n)
    clock = np.where(real, t0, 0.0)
    starts, ends = np.where(real, p, np.nan), np.where(real, p_end, np.nan)
    values = np.concatenate((starts, ends, p[:, -PROFILE_PHASES, None]), axis=1)
    times = np.concatenate((clock, clock + h, np.where(
        np.isfinite(t0[:, -PROFILE_PHASES, None]), t0[:, -PROFILE_PHASES, None], 0.0)),
        axis=1)
    lowest, highest = np.nanargmin(values, axis=1), np.nanargmax(values, axis=1)
    lows, highs = values[rows, lowest], values[rows, highest]
    low_times, high_times = times[rows, lowest], times[rows, highest]
    if turning is not None:
        for d, k in zip(*np.nonzero(turning)):
            for value, tau in _turns(*(float(x[d, k]) for x in (p, v, a, j, h))):
                if value < lows[d]:
                    lows[d], low_times[d] = value, t0[d, k] + tau
                if value > highs[d]:
                    highs[d], high_times[d] = value, t0[d, k] + tau
    return lows, highs, low_times, high_times


@functools.lru_cache(maxsize=512)
def _piece_queries(n, pieces):
    """
    Return the row offsets and search keys of the phase lookup for ``n`` DoFs and ``pieces``.

    ``(offsets (n, 1), queries (pieces, n))``: DoF d's ranks are offset by d (pieces + 1);
    piece k of DoF d is looked up as d (pieces + 1) + k. Read-only (shared).
    """
    offsets = np.arange(0, n * (pieces + 1), pieces + 1)
    queries = np.arange(pieces)[:, None] + offsets
    offsets = offsets[:, None]
    offsets.flags.writeable = queries.flags.writeable = False
    return offsets, queries


# How far (s) beyond the phases they follow the pieces of a converted plan run, besides the
# spread of its merged switches: four ulps of its clock (the rounding of a piece's local
# start, of its width, on the absolute clock too, and of the running sums of the phase
# durations against ruckig's own integration).
CLOCK_ULPS = 4


@functools.lru_cache(maxsize=64)
def _zero_holds(n):
    """Return (n,) read-only zeros: the hold times of a plan from 0 without brakes (shared)."""
    holds = np.zeros(n)
    holds.flags.writeable = False
    return holds


def trajectory_from_phases(table, brakes, duration, joint_names, *, method='ruckig',
                           start_time=0.0, limits=None, screen=None):
    """
    Compute :func:`to_trajectory` from what :func:`phases_of` read.

    ``screen`` is the :class:`~traj_node.core.limits.PhaseScreen` of ``limits`` (None: no
    screen).
    """
    n, count = table.shape[1:]
    size = n * count
    end = max(duration, ZERO_MOTION_DURATION_S)
    # The end must stay a time of its own on the absolute clock (after ~194 days of generator
    # clock 1e-9 s is below half an ulp).
    end = max(end, 2 * math.ulp(abs(start_time) + end))
    # The switches: every phase start in [0, end) and the end, sorted (every row has a start
    # at 0, a missing brake starts at -inf, a zero-duration phase where the next one does),
    # between -inf and inf for the merge; built in one buffer.
    padded = np.empty(size + 3)
    padded[0] = -np.inf
    starts = padded[1:size + 1]
    starts[:] = table[0].reshape(size)
    starts.sort()
    last = int(starts.searchsorted(end)) + 1   # in padded: the first start >= end
    padded[last] = end
    padded[last + 1] = np.inf
    first = 0 if brakes is None else int(starts.searchsorted(0.0))  # after the -inf starts
    # 0 and end are always distinct (end >= 1e-9 and two ulps of the clock): >= 2 breaks.
    # The breaks are strictly increasing on the absolute clock too (the merge keeps them so,
    # and the end is not before the first switch of its run).
    breaks, phase_times, spread = _merged_switches(padded[first:last + 2], start_time)
    breaks[-1] = end  # (a new array)
    pieces = len(breaks) - 1
    # The phase that each piece follows, per DoF: the last phase starting at or before its
    # phase time (with the merge tolerance, so a merged switch counts as passed). A phase
    # is passed from the piece of index `rank` on (the count of thresholds below its start;
    # nondecreasing along each row), so the phases piece k passed are those of rank <= k,
    # a prefix of the row. One search over the rows laid end to end, DoF d's ranks offset
    # by d (pieces + 1), counts them: the count less one (the first key, 0, is always
    # counted) is the flat index of that phase in the (n * P) table.
    offsets, queries = _piece_queries(n, pieces)
    keys = (phase_times[:-1] + _TOLERANCE).searchsorted(table[0])
    keys += offsets
    index = keys.reshape(size)[1:].searchsorted(queries, 'right')     # (pieces, n)
    # The phase's cubic re-expanded about the piece start, tau after the phase start:
    # q = p + v tau + a tau^2 / 2 + j tau^3 / 6 and its derivatives there (Horner's rule,
    # with the table's halves and sixth), each power's (pieces, n) coefficients contiguous,
    # then laid out (pieces, n, 4). One buffer holds the phase rows of every piece (taken
    # into it: C-contiguous rows, unlike fancy indexing's result) and, after them, the
    # coefficients of powers 2, 1, 0: with the sixth of the jerk (power 3) before them, the
    # four are equally spaced rows, read backwards.
    buffer = np.empty((TABLE_ROWS + 3, pieces, n))
    table.reshape(TABLE_ROWS, size).take(index, axis=1, out=buffer[:TABLE_ROWS], mode='wrap')
    t0, p0, v0, a0 = buffer[0], buffer[1], buffer[2], buffer[3]
    half_a, half_j = buffer[6], buffer[7]
    sixth_j = buffer[TABLE_ROWS - 1]
    tau = breaks[:-1, None] - t0
    term = sixth_j * tau
    term += half_a
    term *= tau
    term += v0
    term *= tau
    np.add(p0, term, out=buffer[TABLE_ROWS + 2])
    term = half_j * tau
    np.add(half_a, term, out=buffer[TABLE_ROWS])
    term += a0
    term *= tau
    np.add(v0, term, out=buffer[TABLE_ROWS + 1])
    coefficients = buffer[TABLE_ROWS + 2:TABLE_ROWS - 2:-1].transpose(1, 2, 0).copy()
    # Every joint's limits apply from the start (none brakes): a plan whose phases pass the
    # screen has no violation, and check_limits need not screen it again. Its pieces run at
    # most the spread of the merged switches and the clock's rounding beyond their phases
    # (a clock too far along for the screen's extensions is left to the exact check). Its
    # coefficients are then finite too: the values of its pieces and their terms are bounded
    # by moderate limits over a clock of a few hours at most.
    within = None
    if screen is not None and brakes is None and limits is not None:
        extension = spread + CLOCK_ULPS * math.ulp(abs(start_time) + end)
        allowed = screen.allowance(extension)
        if allowed is not None:
            within = screen.passes(_screen_rows(table, end, allowed - extension), allowed)
    absolute = breaks + start_time if start_time else breaks
    if brakes is None:
        hold_from = _zero_holds(n) if start_time == 0 else np.full(n, start_time + 0.0)
    else:
        hold_from = start_time + np.minimum(brakes, end)
    waypoint_times = np.array((0.0 + start_time, end + start_time))
    if within and screen.moderate:
        trajectory = Trajectory._of_parts(absolute, coefficients, joint_names, method,
                                          waypoint_times, hold_from)
    else:
        trajectory = Trajectory._from_checked(
            absolute, coefficients, joint_names, method=method, waypoint_times=waypoint_times,
            limits_hold_from=hold_from)
    if within:
        record_within_limits(trajectory, limits)
    return trajectory


def _screen_rows(table, end, tail_allowance):
    """
    Return the (4, n, P) rows of the limit screen of a phase table without brakes.

    Per DoF and phase the velocity, acceleration and jerk (the table's rows) and the further
    velocity the phase reaches, computed into the table's screen row: where the
    acceleration changes sign inside the phase (a change that needs a jerk, the divisor)
    the velocity there, :math:`v - a^2 / (2 j)`, else the start velocity (a vertex at an
    end is the neighbouring phase's start); for the tail, the velocity at ``end`` (the
    tail keeps its acceleration). The velocity and acceleration at a phase's end are the
    next phase's start (ruckig integrates them so), the tail's start the final state. A
    tail starting less than ``tail_allowance`` (s) before the end (the joints ending
    together) reaches no further than its start velocity and the screen's extension.
    """
    n, count = table.shape[1:]
    size = n * count
    # On the rows laid end to end (contiguous: a strided view costs twice as much): each
    # phase with the next, the tail with the next DoF's first phase (masked out: the tail's
    # further velocity is its start velocity, 0 for the last DoF, or its end velocity below).
    v, a, jerk, half_a = (table[row].reshape(size) for row in (2, 3, 4, 6))
    further = table[5]
    vertex = further.reshape(size)[:-1]
    inside = a[:-1] * a[1:] < _ZERO
    inside &= _phase_pairs(n, count)
    further.fill(0.0)
    np.divide(a[:-1] * half_a[:-1], jerk[:-1], out=vertex, where=inside)
    np.subtract(v[:-1], vertex, out=vertex)
    tail_starts = table[0, :, -1]
    if tail_starts.min() < end - tail_allowance:
        tail = further[:, -1]
        np.subtract(end, tail_starts, out=tail)
        tail *= table[3, :, -1]
        tail += table[2, :, -1]
    return table[2:6]


@functools.lru_cache(maxsize=64)
def _phase_pairs(n, count):
    """(n count - 1,) bool, read-only: which neighbours on the flat rows are one DoF's."""
    pairs = np.ones(n * count - 1, dtype=bool)
    pairs[count - 1::count] = False
    pairs.flags.writeable = False
    return pairs
