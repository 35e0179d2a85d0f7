r"""
Continuous trajectory recording: sampled joint states, checked, and cleaned into a spline.

Some motions are too intricate for lines or polynomials through a few poses. The operator
moves the robot (brakes released, or a model of it) while its joint values are sampled
continuously in time; the robot later plays the sampled motion back (Niku ch. 7,
"Continuous Trajectory Recording").

Three pieces live here, all pure (numpy, scipy; no rclpy, no files):

- :class:`RecordingBuffer` takes joint-state messages one by one as they arrive. It maps
  their joint names onto the recording's joint order, keeps every accepted message with its
  stamp and refuses (and counts) the rest: a message missing a joint, one with a non-finite
  position, a duplicate stamp, a stamp older than the last kept one. Non-finite velocities
  (ros2_control's joint_state_broadcaster sends NaN for a joint without a velocity
  interface) do not refuse a message: it is kept with its positions only (and counted).
- :class:`Recording` is the validated result: times (N,), positions (N, n), optional
  velocities (N, n), with the gaps longer than ``gap_threshold`` marked. Unless given, the
  threshold follows the sample rate: :func:`default_gap_threshold`. Its mapping form
  (:meth:`Recording.to_dict`, :meth:`Recording.from_dict`) is what the YAML and CSV files of
  :mod:`traj_node.tools.recording_files` hold.
- :func:`clean_recording` fits each gap-free section with a smoothing spline, so that sensor
  noise and quantisation do not become jerk, within a tolerance of every sample.

The smoothing spline. Each section (samples :math:`(t_i, y_i)`, one joint at a time) is a
quintic B-spline :math:`s(t) = \sum_k c_k B_k(t)` on uniform knots of spacing :math:`h`,
fitted by penalised least squares with a penalty on the third differences of the
coefficients, which for uniform knots is proportional to the integral of the squared jerk
(a P-spline):

.. math:: \min_c \; \sum_i (y_i - s(t_i))^2 + \lambda \, \|\Delta^3 c\|^2

- Knot reduction: :math:`h` is the coarsest of the dyadic spacings :math:`T / m`,
  :math:`m = m_0 2^\ell`, for which the unpenalised fit already stays within the
  tolerance. Coarse knots keep the spline from following the noise.
- At both ends of a section the jerk and its derivative (snap) are held at zero, the
  natural end conditions of a jerk-penalised smoothing spline, as heavily weighted penalty
  terms: near an end few samples hold the fit, and the noise there would become jerk.
- :math:`\lambda` minimises the generalised cross-validation score
  :math:`N\,\mathrm{RSS}(\lambda) / (N - \mathrm{tr}\,H(\lambda))^2`, the standard choice
  when the noise level is unknown. If that spline leaves the tolerance at some sample,
  :math:`\lambda` is lowered (bisection in :math:`\log \lambda`) until every sample is within
  it: the unpenalised fit at that spacing is, so the bound always holds.
- The joints' spacings are nested (each a power-of-two refinement of :math:`T / m_0`), so
  the finest one is the common break grid of the section's :class:`Trajectory`.
"""

from array import array
from dataclasses import dataclass, field
import math

import numpy as np

from .errors import InfeasibleError, InvalidInputError
from .trajectory import Trajectory
from .validation import joint_names_list

RECORDING_FORMAT = 'traj_node/joint_recording'
RECORDING_VERSION = 1
# The default gap threshold is the larger of this (s) and GAP_SPACING_FACTOR median sample
# spacings (default_gap_threshold): at 200 Hz a pause of 0.05 s is a gap, at 10 Hz one of 0.4 s.
DEFAULT_GAP_THRESHOLD_S = 0.05
GAP_SPACING_FACTOR = 4.0
DEFAULT_TOLERANCE = 1e-3          # rad (or m): the cleaned motion's bound on the deviation
SPLINE_DEGREE = 5                 # quintic: jerk continuous, limits checked exactly
MIN_SECTION_SAMPLES = SPLINE_DEGREE + 1
# ``non_finite`` counts messages refused for a non-finite position; ``non_finite_velocity``
# the messages kept without their non-finite velocities (files without it read it as 0).
COUNT_KEYS = ('received', 'kept', 'duplicate', 'out_of_order', 'missing_joint', 'non_finite',
              'malformed', 'non_finite_velocity')
# Units a recording may be in: its values are used as they are (rad or m, per s).
POSITION_UNITS = {'rad': 'rad/s', 'm': 'm/s'}
# The coarsest knot spacing tried: one interval per this many seconds of a section.
COARSEST_SPACING_S = 1.0
# The finest: two samples per knot interval (finer would leave intervals without data).
FINEST_SAMPLES_PER_INTERVAL = 2
# GCV eigen-decompositions beyond this many basis functions are done on windows of it.
GCV_WINDOW_BASIS = 400
# Weight of the end conditions (jerk and snap zero at the section ends) against the mean
# diagonal of the jerk penalty.
END_CONDITION_WEIGHT = 1000.0


# -- the recording -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Gap:
    """
    A pause in the samples longer than the recording's ``gap_threshold``.

    ``after`` is the index of the last sample before the gap; ``start``/``end`` the times (s)
    of the samples on either side.
    """

    after: int
    start: float
    end: float

    @property
    def duration(self):
        return self.end - self.start


def default_gap_threshold(times):
    """
    Return the gap threshold (s) of a recording whose threshold is not given.

    The larger of :data:`DEFAULT_GAP_THRESHOLD_S` and :data:`GAP_SPACING_FACTOR` times the
    median spacing of ``times``: a pause is a gap when it lasts several sample periods, so
    the stamp jitter of a 20 Hz stream or the 0.1 s period of a 10 Hz one
    (joint_state_publisher's default rate) is not taken for pauses.
    """
    t = np.asarray(times, dtype=float)
    if len(t) < 2:
        return DEFAULT_GAP_THRESHOLD_S
    return max(DEFAULT_GAP_THRESHOLD_S, GAP_SPACING_FACTOR * float(np.median(np.diff(t))))


@dataclass(frozen=True)
class Recording:
    """
    A validated continuous recording; build it with :meth:`create` or :meth:`from_dict`.

    Attributes
    ----------
    joint_names : list of str
        The n recorded joints, in column order.
    times : ndarray, shape (N,)
        Sample times, s, strictly increasing, relative to ``start_stamp_ns`` (N >= 2).
    positions : ndarray, shape (N, n)
        Joint positions, in ``units["position"]``.
    velocities : ndarray, shape (N, n), or None
        Measured velocities when every kept message had them.
    start_stamp_ns : int
        Absolute stamp of ``times == 0`` (ns, the clock of the message stamps; 0 if unknown).
    source_topic : str
        The joint-state topic sampled ('' if unknown).
    units : dict
        ``{"time": "s", "position": "rad", "velocity": "rad/s"}`` by default; the position
        unit is rad or m, the velocity unit rad/s or m/s.
    gap_threshold : float
        Pauses longer than this (s) between two samples are gaps (:attr:`gaps`): the
        threshold given, else :func:`default_gap_threshold` of the times.
    counts : dict
        What the recorder received, kept and refused (keys of :data:`COUNT_KEYS`).
    limits : dict or None
        Optional per-joint limits (``max_velocity`` ...) for an offline replay.
    replay : dict
        Optional replay settings for an offline replay (``tolerance``, ``speed``).

    """

    joint_names: list
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray = None
    start_stamp_ns: int = 0
    source_topic: str = ''
    units: dict = field(default_factory=lambda: dict(DEFAULT_UNITS))
    gap_threshold: float = DEFAULT_GAP_THRESHOLD_S
    counts: dict = field(default_factory=dict)
    limits: dict = None
    replay: dict = field(default_factory=dict)

    @classmethod
    def create(cls, joint_names, times, positions, velocities=None, *, start_stamp_ns=0,
               source_topic='', units=None, gap_threshold=None,
               counts=None, limits=None, replay=None, field_prefix='samples'):
        """
        Return a checked recording.

        Parameters
        ----------
        joint_names : sequence of str, length n
            The n recorded joints, in column order.
        times : array_like, shape (N,)
            Strictly increasing sample times, s.
        positions : array_like, shape (N, n)
            Joint positions, in ``units["position"]``.
        velocities : array_like, shape (N, n), optional
            Measured velocities.
        start_stamp_ns : int
            Absolute stamp of ``times == 0`` (ns, the clock of the message stamps; 0 if unknown).
        source_topic : str
            The joint-state topic sampled ('' if unknown).
        units : dict, optional
            Unit fields that replace the defaults ``{"time": "s", "position": "rad",
            "velocity": "rad/s"}``: time s, position rad or m, velocity rad/s or m/s (the
            position's per second; a position in m without a velocity unit gets m/s).
        gap_threshold : float, optional
            Pauses longer than this (s) between two samples are gaps (:attr:`gaps`). None:
            :func:`default_gap_threshold` of ``times``.
        counts : dict, optional
            What the recorder received, kept and refused (keys of :data:`COUNT_KEYS`).
        limits : dict, optional
            Per-joint limits (``max_velocity`` ...) for an offline replay.
        replay : dict, optional
            Replay settings for an offline replay (``tolerance``, ``speed``).
        field_prefix : str
            How errors name the sample arrays (``samples.positions[3]`` ...).

        Raises
        ------
        InvalidInputError
            Fewer than 2 samples, wrong shapes, a non-finite value (naming the sample, its
            time and the joint), times not strictly increasing, a bad threshold or unit.

        """
        names = joint_names_list(joint_names)
        t = _array(times, f'{field_prefix}.t', ndim=1)
        if len(t) < 2:
            raise InvalidInputError(
                f"the recording has {len(t)} sample{'s' if len(t) != 1 else ''}: a replay needs "
                'at least 2 (a motion over time)')
        _finite_samples(t[:, None], f'{field_prefix}.t', ['t'], t, is_time=True)
        steps = np.diff(t)
        if (steps <= 0).any():
            k = int(np.argmax(steps <= 0)) + 1
            raise InvalidInputError(
                f'{field_prefix}.t[{k}] = {t[k]:.9g} s is not after {field_prefix}.t[{k - 1}] = '
                f'{t[k - 1]:.9g} s: sample times must be strictly increasing')
        p = _sample_matrix(positions, f'{field_prefix}.positions', names, t)
        v = None if velocities is None else _sample_matrix(
            velocities, f'{field_prefix}.velocities', names, t)
        threshold = (default_gap_threshold(t) if gap_threshold is None
                     else _positive(gap_threshold, 'gap_threshold'))
        merged_units = _units(units)
        return cls(names, t, p, v, int(start_stamp_ns), str(source_topic or ''), merged_units,
                   threshold, _counts(counts, len(t)), _limits(limits, names),
                   _replay_settings(replay))

    @staticmethod
    def checked_limits(limits, joint_names):
        """
        Return the limits a recording of ``joint_names`` stores, checked; None for none.

        ``limits`` maps ``max_velocity`` ... to one value per joint (or one for all); the
        result has a list of n floats per field. Lets a recorder check its limits before it
        records.

        Raises
        ------
        InvalidInputError
            An unknown field, a value that is not > 0, or a list of the wrong length.

        """
        return _limits(limits, joint_names_list(joint_names))

    # -- views -------------------------------------------------------------------------------
    @property
    def n_samples(self):
        return len(self.times)

    @property
    def duration(self):
        return float(self.times[-1] - self.times[0])

    @property
    def gaps(self):
        """
        Return the pauses longer than ``gap_threshold``.

        They are :class:`Gap` records, in time order.
        """
        steps = np.diff(self.times)
        return [Gap(int(k), float(self.times[k]), float(self.times[k + 1]))
                for k in np.flatnonzero(steps > self.gap_threshold)]

    def sections(self):
        """``[(first, stop)]``: the sample index ranges between gaps (``stop`` exclusive)."""
        cuts = [gap.after + 1 for gap in self.gaps]
        bounds = [0] + cuts + [self.n_samples]
        return list(zip(bounds[:-1], bounds[1:]))

    def select(self, joint_names, field='joint_names'):
        """
        Return the recording's columns reordered to ``joint_names`` (a subset, any order).

        Raises
        ------
        InvalidInputError
            A name that the recording does not have.

        """
        names = joint_names_list(joint_names, field)
        missing = [name for name in names if name not in self.joint_names]
        if missing:
            raise InvalidInputError(
                f"{field} names joint '{missing[0]}', which the recording does not have "
                f'(recorded: {self.joint_names})')
        index = [self.joint_names.index(name) for name in names]
        return Recording(names, self.times, self.positions[:, index],
                         None if self.velocities is None else self.velocities[:, index],
                         self.start_stamp_ns, self.source_topic, self.units,
                         self.gap_threshold, self.counts,
                         None if self.limits is None else {
                             key: [value[i] for i in index] for key, value in self.limits.items()},
                         self.replay)

    # -- mapping form ------------------------------------------------------------------------
    def to_dict(self):
        """
        Return the mapping form of the recording.

        It is what the recording files hold (see :mod:`traj_node.tools.recording_files`).
        """
        data = self.header_dict()
        samples = {'t': [float(x) for x in self.times],
                   'positions': [[float(x) for x in row] for row in self.positions]}
        if self.velocities is not None:
            samples['velocities'] = [[float(x) for x in row] for row in self.velocities]
        data['samples'] = samples
        return data

    def header_dict(self):
        """
        Return the mapping form without its ``samples``: every other field, in file order.

        The files write the samples themselves, row by row; this leaves them as arrays.
        """
        data = {
            'format': RECORDING_FORMAT,
            'version': RECORDING_VERSION,
            'joint_names': list(self.joint_names),
            'units': dict(self.units),
            'source_topic': self.source_topic,
            'start_stamp': {'sec': self.start_stamp_ns // 1_000_000_000,
                            'nanosec': self.start_stamp_ns % 1_000_000_000},
            'gap_threshold': self.gap_threshold,
            # A count that files before it did not have is written only when it is not 0.
            'counts': {key: value for key, value in self.counts.items()
                       if value or key != 'non_finite_velocity'},
            'gaps': [{'after_sample': g.after, 'from': g.start, 'to': g.end}
                     for g in self.gaps],
        }
        if self.limits:
            data['limits'] = {key: list(value) for key, value in self.limits.items()}
        if self.replay:
            data['replay'] = dict(self.replay)
        return data

    @classmethod
    def from_dict(cls, data, *, source='recording'):
        """
        Return a checked recording from its mapping form; ``source`` names it in errors.

        Raises
        ------
        InvalidInputError
            Not a recording mapping, a wrong ``format``/``version``, unknown keys, a
            ``start_stamp`` that is not whole ``sec`` and ``nanosec``, a ``counts.kept`` other
            than the number of samples (a file cut short), or any problem :meth:`create`
            reports.

        """
        if not isinstance(data, dict):
            raise InvalidInputError(f'{source} must be a mapping, got {type(data).__name__}')
        if data.get('format') != RECORDING_FORMAT:
            raise InvalidInputError(
                f"{source}: format is {data.get('format')!r}: must be '{RECORDING_FORMAT}'")
        if data.get('version') != RECORDING_VERSION:
            raise InvalidInputError(
                f"{source}: version is {data.get('version')!r}: this reader knows version "
                f'{RECORDING_VERSION}')
        unknown = sorted(set(data) - set(MAPPING_KEYS))
        if unknown:
            raise InvalidInputError(
                f"{source}: '{unknown[0]}' is not a recording field (known: "
                f"{', '.join(MAPPING_KEYS)})")
        for key in ('joint_names', 'samples'):
            if key not in data:
                raise InvalidInputError(f"{source}: '{key}' is missing")
        samples = data['samples']
        if not isinstance(samples, dict):
            raise InvalidInputError(f'{source}: samples must be a mapping of t, positions '
                                    '(and velocities)')
        extra = sorted(set(samples) - {'t', 'positions', 'velocities'})
        if extra:
            raise InvalidInputError(
                f'{source}: samples.{extra[0]} is not a sample field (t, positions, velocities)')
        for key in ('t', 'positions'):
            if key not in samples:
                raise InvalidInputError(f'{source}: samples.{key} is missing')
        start_ns = _start_stamp_ns(data.get('start_stamp'), source)
        recording = cls.create(
            data['joint_names'], samples['t'], samples['positions'], samples.get('velocities'),
            start_stamp_ns=start_ns, source_topic=data.get('source_topic', ''),
            units=data.get('units'), gap_threshold=data.get('gap_threshold'),
            counts=data.get('counts'), limits=data.get('limits'), replay=data.get('replay'))
        # The recorder writes the number of samples it kept: a file that holds another number
        # was cut short (an interrupted copy) or edited, and its samples are not the recording.
        kept = recording.counts['kept']
        if kept != recording.n_samples:
            raise InvalidInputError(
                f'{source}: counts.kept is {kept} but the file holds {recording.n_samples} '
                'samples: it was cut short or edited (a file with other samples needs its '
                'counts.kept to match them)')
        return recording


def _start_stamp_ns(stamp, source):
    """
    Return the ns of a file's ``start_stamp``, ``{sec: int, nanosec: int}`` (0 when absent).

    Both fields are integers (a float would be truncated to another stamp), ``nanosec`` in
    [0, 999999999] as in builtin_interfaces/Time.
    """
    if stamp is None:
        return 0
    if not isinstance(stamp, dict) or sorted(stamp) != ['nanosec', 'sec']:
        raise InvalidInputError(
            f'{source}: start_stamp is {_short(stamp)}: must be {{sec: int, nanosec: int}}')
    for key in ('sec', 'nanosec'):
        value = stamp[key]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise InvalidInputError(
                f'{source}: start_stamp.{key} is {value!r}: must be an integer')
    if not 0 <= stamp['nanosec'] < 1_000_000_000:
        raise InvalidInputError(
            f"{source}: start_stamp.nanosec is {stamp['nanosec']}: must be in [0, 999999999]")
    return int(stamp['sec']) * 1_000_000_000 + int(stamp['nanosec'])


DEFAULT_UNITS = {'time': 's', 'position': 'rad', 'velocity': 'rad/s'}
MAPPING_KEYS = ('format', 'version', 'joint_names', 'units', 'source_topic', 'start_stamp',
                'gap_threshold', 'counts', 'gaps', 'limits', 'replay', 'samples')
LIMIT_KEYS = ('max_velocity', 'max_acceleration', 'max_jerk', 'min_velocity',
              'min_acceleration')
REPLAY_KEYS = ('tolerance', 'speed')


def _units(units):
    """
    Return the checked unit fields of a recording (the defaults where not given).

    The values are used as they are, so only the units they are in are accepted: time s,
    position rad or m, velocity the position's per second.
    """
    if units is not None and not isinstance(units, dict):
        raise InvalidInputError(
            f'units is {_short(units)}: must be a mapping of time, position, velocity')
    given = dict(units or {})
    for key, value in given.items():
        if key not in DEFAULT_UNITS:
            raise InvalidInputError(
                f"units.{key} is not a unit field (known: {', '.join(DEFAULT_UNITS)})")
        if not isinstance(value, str) or not value:
            raise InvalidInputError(f'units.{key} is {value!r}: must be a non-empty string')
    merged = dict(DEFAULT_UNITS)
    merged.update(given)
    if merged['time'] != 's':
        raise InvalidInputError(
            f"units.time is '{merged['time']}': recordings are stamped in s")
    position = merged['position']
    if position not in POSITION_UNITS:
        raise InvalidInputError(
            f"units.position is '{position}': must be rad or m (the values are used as they "
            'are: convert them)')
    if 'velocity' not in given:
        merged['velocity'] = POSITION_UNITS[position]
    if merged['velocity'] != POSITION_UNITS[position]:
        raise InvalidInputError(
            f"units.velocity is '{merged['velocity']}': must be {POSITION_UNITS[position]} "
            f'(positions in {position})')
    return merged


def _array(value, name, ndim):
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} must be numbers, got {_short(value)}') from None
    if array.ndim != ndim:
        raise InvalidInputError(f'{name} must have {ndim} dimension(s), got shape {array.shape}')
    return array


def _short(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


def _sample_matrix(value, name, names, times):
    """(N, n) finite samples; a bad value is named by sample index, time and joint."""
    array = _array(value, name, ndim=2)
    if array.shape != (len(times), len(names)):
        raise InvalidInputError(
            f'{name} has shape {array.shape}: expected ({len(times)}, {len(names)}), one row per '
            f'sample and one column per joint of {names}')
    _finite_samples(array, name, names, times)
    return array


def _finite_samples(array, name, names, times, is_time=False):
    bad = ~np.isfinite(array)
    if not bad.any():
        return
    k, j = (int(i) for i in np.argwhere(bad)[0])
    if is_time:
        raise InvalidInputError(f'{name}[{k}] is {array[k, 0]}: sample times must be finite')
    raise InvalidInputError(
        f"{name}[{k}] (sample {k}, t = {times[k]:.6g} s), joint '{names[j]}', is "
        f'{array[k, j]}: recorded values must be finite (no NaN or inf)')


def _positive(value, name):
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} is {value!r}: must be a number > 0') from None
    if not (math.isfinite(number) and number > 0):
        raise InvalidInputError(f'{name} is {value!r}: must be a finite number > 0')
    return number


def _counts(counts, kept):
    result = dict.fromkeys(COUNT_KEYS, 0)
    result['received'] = result['kept'] = kept
    if counts is not None and not isinstance(counts, dict):
        raise InvalidInputError(
            f"counts is {_short(counts)}: must be a mapping of {', '.join(COUNT_KEYS)} "
            '(integers >= 0)')
    for key, value in (counts or {}).items():
        if key not in COUNT_KEYS:
            raise InvalidInputError(
                f"counts.{key} is not a count (known: {', '.join(COUNT_KEYS)})")
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise InvalidInputError(f'counts.{key} is {value!r}: must be an integer >= 0')
        result[key] = int(value)
    return result


def _check_section(section, name, keys, noun):
    """Raise InvalidInputError unless ``section`` is a mapping of ``keys`` (each a ``noun``)."""
    if not isinstance(section, dict):
        raise InvalidInputError(f"{name} must be a mapping of {', '.join(keys)}")
    unknown = sorted(set(section) - set(keys))
    if unknown:
        raise InvalidInputError(
            f"{name}.{unknown[0]} is not a {noun} (known: {', '.join(keys)})")


def _limits(limits, names):
    """``{field: [n floats]}`` of a limits mapping (scalars broadcast), validated; or None."""
    if not limits:
        return None
    _check_section(limits, 'limits', LIMIT_KEYS, 'limit')
    from .request import Limits

    checked = Limits.create(names, **{key: value for key, value in limits.items()
                                      if value is not None})
    return {key: [float(x) for x in getattr(checked, key)] for key in LIMIT_KEYS
            if getattr(checked, key) is not None}


def _replay_settings(replay):
    if not replay:
        return {}
    _check_section(replay, 'replay', REPLAY_KEYS, 'replay setting')
    result = {}
    if 'tolerance' in replay:
        result['tolerance'] = _positive(replay['tolerance'], 'replay.tolerance')
    if 'speed' in replay:
        result['speed'] = check_speed(replay['speed'], 'replay.speed')
    return result


SPEED_RANGE = (0.1, 2.0)


def check_speed(value, name='speed'):
    """Return the speed override as a float in [0.1, 2.0]; InvalidInputError naming ``name``."""
    try:
        speed = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} is {value!r}: must be a number in [0.1, 2]') from None
    low, high = SPEED_RANGE
    if not (math.isfinite(speed) and low <= speed <= high):
        raise InvalidInputError(
            f'{name} is {value!r}: must be in [{low:g}, {high:g}] (1 = as recorded)')
    return speed


# -- recording from a stream of messages -------------------------------------------------------
class RecordingBuffer:
    """
    Collects joint-state messages into a :class:`Recording`.

    Parameters
    ----------
    joint_names : sequence of str, optional
        The recording's joint order. None: the names of the first accepted message.
    gap_threshold : float, optional
        Pauses longer than this (s) are marked as gaps. None: the recording's
        :func:`default_gap_threshold`, from its sample spacing.
    source_topic, units
        Stored with the recording.

    Notes
    -----
    :meth:`add` never raises on a bad message: a recording must survive whatever arrives. It
    returns what it did, counts it (``counts``) and keeps the first message of each kind of
    refusal in ``problems`` so the operator learns what went wrong once, not per message.

    """

    def __init__(self, joint_names=None, *, gap_threshold=None, source_topic='', units=None):
        self.joint_names = None if joint_names is None else joint_names_list(joint_names)
        self.gap_threshold = (None if gap_threshold is None
                              else _positive(gap_threshold, 'gap_threshold'))
        self.source_topic = source_topic
        self.units = _units(units)
        self.counts = dict.fromkeys(COUNT_KEYS, 0)
        self.problems = {}
        # Kept samples packed row after row (8 bytes a value: a long recording at 1 kHz must
        # not cost a Python object per value); velocities until a sample comes without them.
        self._stamps = array('q')
        self._positions = array('d')
        self._velocities = array('d')
        self._index = None
        self._names_seen = None

    def __len__(self):
        return len(self._stamps)

    @property
    def duration_ns(self):
        """Stamp of the last kept sample minus the first (ns); 0 before two samples."""
        return self._stamps[-1] - self._stamps[0] if self._stamps else 0

    def add(self, stamp_ns, names, positions, velocities=None):
        """
        Offer one joint-state message.

        Parameters
        ----------
        stamp_ns : int
            The message stamp, ns.
        names : sequence of str
            The message's joint names (any order; joints not recorded are ignored).
        positions : sequence of float
            One per name.
        velocities : sequence of float, optional
            One per name, or empty/None. A non-finite one (NaN for a joint without a
            velocity interface) drops the message's velocities: it is kept with its positions
            only, counted as ``non_finite_velocity``, and the recording has no velocities.

        Returns
        -------
        str
            ``"kept"``, or the count key of the refusal (``"duplicate"``, ``"out_of_order"``,
            ``"missing_joint"``, ``"non_finite"`` (a position), ``"malformed"``).

        """
        self.counts['received'] += 1
        names = list(names)
        positions = list(positions)
        velocities = list(velocities) if velocities is not None else []
        if len(positions) != len(names) or (velocities and len(velocities) != len(names)):
            return self._refuse(
                'malformed', f'message with {len(names)} names, {len(positions)} positions and '
                f'{len(velocities)} velocities: each field needs one value per name')
        if self.joint_names is None:
            try:
                self.joint_names = joint_names_list(names, 'message name')
            except InvalidInputError as error:
                return self._refuse('malformed', str(error))
        index = self._column_index(names)
        if isinstance(index, str):
            return self._refuse('missing_joint', index)
        p = np.array([positions[i] for i in index], dtype=float)
        v = np.array([velocities[i] for i in index], dtype=float) if velocities else None
        if not np.isfinite(p).all():
            j = int(np.argmax(~np.isfinite(p)))
            return self._refuse(
                'non_finite', f"position of joint '{self.joint_names[j]}' is {p[j]} at stamp "
                f'{stamp_ns / 1e9:.9f} s: must be finite')
        stamp = int(stamp_ns)
        if self._stamps:
            last = self._stamps[-1]
            if stamp == last:
                return self._refuse('duplicate', f'stamp {stamp / 1e9:.9f} s came twice')
            if stamp < last:
                return self._refuse(
                    'out_of_order', f'stamp {stamp / 1e9:.9f} s is '
                    f'{(last - stamp) / 1e9:.6g} s before the last kept one '
                    f'({last / 1e9:.9f} s): the clock went back (a simulation reset?); '
                    'messages are refused until their stamps pass that one')
        if v is not None and not np.isfinite(v).all():
            j = int(np.argmax(~np.isfinite(v)))
            self._note('non_finite_velocity', f"velocity of joint '{self.joint_names[j]}' is "
                       f'{v[j]} at stamp {stamp_ns / 1e9:.9f} s: such messages are kept with '
                       'their positions only, and the recording has no velocities')
            v = None
        self._stamps.append(stamp)
        self._positions.frombytes(p.tobytes())
        if self._velocities is not None:
            if v is None:
                self._velocities = None   # the recording has no velocities
            else:
                self._velocities.frombytes(v.tobytes())
        self.counts['kept'] += 1
        return 'kept'

    def _column_index(self, names):
        """Column of each recorded joint in the message, or the missing-joint reason."""
        if self._names_seen == names:
            return self._index
        missing = [j for j in self.joint_names if j not in names]
        if missing:
            return (f"message without joint '{missing[0]}' (it names {names}): every recorded "
                    f'joint of {self.joint_names} is needed')
        self._names_seen, self._index = names, [names.index(j) for j in self.joint_names]
        return self._index

    def _refuse(self, kind, reason):
        self._note(kind, reason)
        return kind

    def _note(self, kind, reason):
        self.counts[kind] += 1
        self.problems.setdefault(kind, reason)

    def summary(self):
        """One line: samples kept, each refusal count with its first reason."""
        parts = [f"{self.counts['kept']} of {self.counts['received']} messages kept"]
        for kind in COUNT_KEYS[2:]:
            if self.counts[kind]:
                what = ('kept without their non-finite velocities'
                        if kind == 'non_finite_velocity' else kind.replace('_', ' '))
                parts.append(f'{self.counts[kind]} {what} (first: {self.problems[kind]})')
        return '; '.join(parts)

    def recording(self, *, limits=None, replay=None):
        """
        Return the :class:`Recording` of the messages kept so far (the buffer keeps them).

        Raises
        ------
        InvalidInputError
            Fewer than 2 samples kept.

        """
        if self.joint_names is None or len(self._stamps) < 2:
            raise InvalidInputError(
                f'the recording has {len(self._stamps)} sample'
                f"{'s' if len(self._stamps) != 1 else ''}: a replay needs at least 2 "
                f'({self.summary()})')
        n = len(self.joint_names)
        stamps = np.frombuffer(self._stamps, dtype=np.int64).copy()
        start = int(stamps[0])
        positions = np.frombuffer(self._positions, dtype=float).reshape(-1, n).copy()
        velocities = (None if self._velocities is None
                      else np.frombuffer(self._velocities, dtype=float).reshape(-1, n).copy())
        return Recording.create(
            self.joint_names, (stamps - start) * 1e-9, positions, velocities,
            start_stamp_ns=start, source_topic=self.source_topic, units=self.units,
            gap_threshold=self.gap_threshold, counts=self.counts, limits=limits, replay=replay)


# -- cleaning: the smoothing spline ------------------------------------------------------------
@dataclass(frozen=True)
class CleanSection:
    """
    One gap-free section of a cleaned recording.

    ``trajectory`` is on the recording's clock (s); ``first``/``stop`` the sample range;
    ``spacing`` (n,) the knot spacing chosen per joint (s) and ``smoothing`` (n,) the
    penalty weights.
    """

    trajectory: Trajectory
    first: int
    stop: int
    spacing: np.ndarray
    smoothing: np.ndarray


@dataclass(frozen=True)
class CleanedRecording:
    """
    The cleaned recording: one spline :class:`CleanSection` per gap-free section.

    Attributes
    ----------
    recording : Recording
    sections : tuple of CleanSection
    tolerance : float
        The bound on the deviation from every fitted sample.
    deviation : ndarray, shape (n,)
        The achieved maximum |spline - sample| per joint over the fitted samples.
    worst : tuple (int, int)
        ``(sample, joint)`` indices where the largest deviation occurs.
    skipped : tuple of (int, int)
        Sample ranges of sections too short to fit (fewer than MIN_SECTION_SAMPLES samples):
        :func:`~traj_node.core.replay.plan_replay` refuses a recording with any, since the
        replay would leave their samples out.

    """

    recording: Recording
    sections: tuple
    tolerance: float
    deviation: np.ndarray
    worst: tuple
    skipped: tuple = ()

    @property
    def max_deviation(self):
        return float(self.deviation.max())

    @property
    def knots(self):
        """Break points kept over all sections (against ``recording.n_samples`` samples)."""
        return int(sum(len(s.trajectory.breaks) for s in self.sections))

    @property
    def joint_names(self):
        return self.recording.joint_names

    def summary(self):
        """One line for the operator: deviation, knots against samples, sections, gaps."""
        names = self.recording.joint_names
        sample, joint = self.worst
        text = (f'cleaned to a quintic spline: max deviation {self.max_deviation:.3g} '
                f"{self.recording.units['position']} (tolerance {self.tolerance:.3g}; joint "
                f"'{names[joint]}' at sample {sample}), {self.knots} knots for "
                f'{self.recording.n_samples} samples, {len(self.sections)} section'
                f"{'s' if len(self.sections) != 1 else ''}")
        if self.skipped:
            text += f', {sum(b - a for a, b in self.skipped)} samples in too-short sections'
        return text


def clean_recording(recording, tolerance=DEFAULT_TOLERANCE):
    """
    Fit every gap-free section of ``recording`` with a smoothing spline (module docstring).

    Parameters
    ----------
    recording : Recording
        The recording to clean.
    tolerance : float
        Bound on |spline(t_i) - q_i| at every fitted sample, per joint (position unit).

    Returns
    -------
    CleanedRecording

    Raises
    ------
    InvalidInputError
        A bad tolerance, or no section with at least MIN_SECTION_SAMPLES samples.
    InfeasibleError
        The noise exceeds the tolerance: even knots every two samples leave a sample
        further than ``tolerance`` (the message names joint, sample and distance).

    """
    tolerance = _positive(tolerance, 'tolerance')
    sections, skipped = [], []
    deviation = np.zeros(len(recording.joint_names))
    worst = (0, 0)
    for first, stop in recording.sections():
        if stop - first < MIN_SECTION_SAMPLES:
            skipped.append((first, stop))
            continue
        section = _fit_section(recording, first, stop, tolerance)
        residual = np.abs(section.trajectory(recording.times[first:stop])
                          - recording.positions[first:stop])
        section_max = residual.max(axis=0)
        if section_max.max() > deviation.max():
            k, j = np.unravel_index(int(np.argmax(residual)), residual.shape)
            worst = (first + int(k), int(j))
        deviation = np.maximum(deviation, section_max)
        sections.append(section)
    if not sections:
        raise InvalidInputError(
            f'no section of the recording has {MIN_SECTION_SAMPLES} samples between gaps '
            f'longer than gap_threshold = {recording.gap_threshold:g} s (sections: '
            f'{[b - a for a, b in recording.sections()]} samples): nothing to fit')
    return CleanedRecording(recording, tuple(sections), tolerance, deviation, worst,
                            tuple(skipped))


def _fit_section(recording, first, stop, tolerance):
    t = recording.times[first:stop]
    y = recording.positions[first:stop]
    t0, span = float(t[0]), float(t[-1] - t[0])
    local = t - t0
    # The finest spacing keeps about two samples per knot interval (median sample period).
    finest = FINEST_SAMPLES_PER_INTERVAL * float(np.median(np.diff(t)))
    base = max(1, int(math.ceil(span / COARSEST_SPACING_S)))
    levels = []
    m = base
    while True:
        levels.append(m)
        if span / m <= finest or m >= len(t) - SPLINE_DEGREE:
            break
        m *= 2
    n = y.shape[1]
    chosen = [None] * n
    for m in levels:
        pending = [j for j in range(n) if chosen[j] is None]
        if not pending:
            break
        system = _PSpline(local, m)
        fits = system.solve(y[:, pending], np.full(len(pending), system.ridge))
        deviations = np.abs(system.values(fits) - y[:, pending]).max(axis=0)
        for column, j in enumerate(pending):
            if deviations[column] <= tolerance or m == levels[-1]:
                chosen[j] = (m, deviations[column])
    coefficients_by_joint, spacing, smoothing = [], np.zeros(n), np.zeros(n)
    finest_m = max(m for m, _ in chosen)
    grid = np.linspace(0.0, span, finest_m + 1)
    for j in range(n):
        m, lsq_deviation = chosen[j]
        if lsq_deviation > tolerance:
            residual = np.abs(_PSpline(local, m).fit(y[:, j], 0.0)[1] - y[:, j])
            k = int(np.argmax(residual))
            raise InfeasibleError(
                f"joint '{recording.joint_names[j]}': even with knots every {span / m:.3g} s "
                f'(two samples) the spline stays {residual[k]:.3g} from sample {first + k} '
                f'(t = {t[k]:.6g} s): the noise exceeds tolerance = {tolerance:g}; raise the '
                'tolerance')
        system = _PSpline(local, m)
        lam = system.smoothing_within(y[:, j], tolerance)
        coefficients, _ = system.fit(y[:, j], lam)
        coefficients_by_joint.append(_local_coefficients(system.knots, coefficients, grid))
        spacing[j], smoothing[j] = span / m, lam
    # (K, n, 6): the joints side by side on the common (finest) grid.
    coefficients = np.stack(coefficients_by_joint, axis=1)
    trajectory = Trajectory(grid + t0, coefficients, recording.joint_names, method='recording')
    return CleanSection(trajectory, first, stop, spacing, smoothing)


def _local_coefficients(knots, coefficients, grid):
    """
    (K, 6) ascending local coefficients of the B-spline on each [grid_k, grid_k+1].

    The grid refines the spline's own knots (nested dyadic spacings), so each interval lies
    in one polynomial piece: its Taylor coefficients at the interval start,
    :math:`c_i = s^{(i)}(g_k) / i!`, are that piece exactly.
    """
    from scipy.interpolate import BSpline

    spline = BSpline(knots, coefficients, SPLINE_DEGREE)
    starts = grid[:-1]
    columns = [spline(starts, nu=i) / math.factorial(i) for i in range(SPLINE_DEGREE + 1)]
    return np.stack(columns, axis=1)


class _PSpline:
    r"""
    Penalised quintic B-spline least squares on ``m`` uniform intervals over the samples.

    ``solve`` works on the banded normal equations
    :math:`(A^T A + \lambda P) c = A^T y`: :math:`P` is :math:`D_3^T D_3` scaled to the trace
    of :math:`A^T A` (which makes :math:`\lambda` dimensionless), plus the end conditions.
    """

    def __init__(self, local_times, m, end_conditions=True):
        from scipy.interpolate import BSpline
        from scipy.sparse import diags_array

        k = SPLINE_DEGREE
        span = float(local_times[-1])
        inner = np.linspace(0.0, span, m + 1)
        self.knots = np.concatenate([np.zeros(k), inner, np.full(k, span)])
        self.design = BSpline.design_matrix(local_times, self.knots, k).tocsc()
        size = self.design.shape[1]
        self.gram = (self.design.T @ self.design).toarray()
        if size > 3:
            difference = diags_array([np.full(size - 3, c) for c in (-1.0, 3.0, -3.0, 1.0)],
                                     offsets=[0, 1, 2, 3], shape=(size - 3, size))
            penalty = (difference.T @ difference).toarray()
        else:
            penalty = np.eye(size)
        # Scaled to the data's weight, so that lambda means the same on any section or window.
        penalty = penalty * (np.trace(self.gram) / np.trace(penalty))
        if end_conditions:
            # The natural end conditions of a jerk-penalised smoothing spline: jerk and snap
            # vanish at the section's ends. Near an end few samples hold the fit, and without
            # them the noise there becomes jerk. Each is a heavily weighted penalty row (it
            # stays within the band: only the first or last k + 1 functions act at an end).
            mean = np.trace(penalty) / size
            ends = BSpline(self.knots, np.eye(size), k)
            for x in (0.0, span):
                for order in (3, 4):
                    row = ends(x, nu=order)
                    penalty = penalty + (END_CONDITION_WEIGHT * mean / (row @ row)) \
                        * np.outer(row, row)
        self.penalty = penalty
        # A touch of penalty keeps knot intervals without samples determined.
        self.ridge = 1e-9
        self.size = size
        self.times = local_times

    def _banded(self, lam):
        width = SPLINE_DEGREE
        matrix = self.gram + lam * self.penalty
        band = np.zeros((width + 1, self.size))
        for d in range(width + 1):
            band[width - d, d:] = np.diagonal(matrix, d)
        return band

    def solve(self, y, lams):
        """(size, J) coefficients for the (N, J) samples, one weight per column."""
        from scipy.linalg import solveh_banded

        rhs = self.design.T @ y
        return np.stack([solveh_banded(self._banded(max(lam, self.ridge)), rhs[:, c])
                         for c, lam in enumerate(lams)], axis=1)

    def values(self, coefficients):
        return self.design @ coefficients

    def fit(self, y, lam):
        """(coefficients (size,), fitted values (N,)) of one joint at weight ``lam``."""
        coefficients = self.solve(y[:, None], [lam])[:, 0]
        return coefficients, self.design @ coefficients

    def smoothing_within(self, y, tolerance):
        """Return the GCV weight, lowered until every sample is within ``tolerance``."""
        lam = self._gcv_weight(y)

        def deviation(weight):
            return float(np.abs(self.fit(y, weight)[1] - y).max())

        if deviation(lam) <= tolerance:
            return lam
        low, high = self.ridge, lam      # within at low (the unpenalised fit), not at high
        while high / low > 1.2:
            middle = math.sqrt(low * high)
            if deviation(middle) <= tolerance:
                low = middle
            else:
                high = middle
        return low

    def _gcv_weight(self, y):
        r"""
        Argmin over log(lambda) of :math:`N\,RSS / (N - tr H)^2`.

        With the generalised eigen-decomposition :math:`P V = (A^T A) V S`,
        :math:`V^T A^T A V = I`, every weight costs O(N): the coefficients are
        :math:`V (I + \lambda S)^{-1} V^T A^T y` and :math:`\mathrm{tr}\,H = \sum_i
        1 / (1 + \lambda s_i)`. Long sections are scored on windows of about
        GCV_WINDOW_BASIS basis functions and the windows' weights combined (geometric median).
        """
        if self.size <= 2 * GCV_WINDOW_BASIS:
            return _gcv_on(self, y)
        times = self.design.shape[0]
        parts = int(math.ceil(self.size / GCV_WINDOW_BASIS))
        edges = np.linspace(0, times, parts + 1).astype(int)
        weights = []
        local = self.times
        for a, b in zip(edges[:-1], edges[1:]):
            if b - a < 4 * MIN_SECTION_SAMPLES:
                continue
            window_t = local[a:b] - local[a]
            m = max(1, int(round((self.size - SPLINE_DEGREE) * (b - a) / times)))
            # A window's own ends are not the section's: no end conditions there.
            weights.append(_gcv_on(_PSpline(window_t, m, end_conditions=False), y[a:b]))
        return float(np.exp(np.median(np.log(weights)))) if weights else self.ridge


def _gcv_on(system, y):
    from scipy.linalg import eigh

    size = system.size
    scale = np.trace(system.gram) / size
    gram = system.gram + 1e-10 * scale * np.eye(size)
    eigenvalues, vectors = eigh(system.penalty, gram)
    eigenvalues = np.maximum(eigenvalues, 0.0)
    projected = vectors.T @ (system.design.T @ y)
    count = len(y)

    def score(log_lam):
        shrink = 1.0 / (1.0 + 10.0 ** log_lam * eigenvalues)
        fitted = system.design @ (vectors @ (shrink * projected))
        rss = float(np.sum((fitted - y) ** 2))
        trace = float(shrink.sum())
        return count * rss / max(count - trace, 1.0) ** 2

    grid = np.arange(-9.0, 9.01, 0.25)
    scores = [score(g) for g in grid]
    best = int(np.argmin(scores))
    # Golden-section refinement inside the bracketing grid cells.
    low, high = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    ratio = (math.sqrt(5) - 1) / 2
    a, b = high - ratio * (high - low), low + ratio * (high - low)
    fa, fb = score(a), score(b)
    for _ in range(30):
        if fa < fb:
            high, b, fb = b, a, fa
            a = high - ratio * (high - low)
            fa = score(a)
        else:
            low, a, fa = a, b, fb
            b = low + ratio * (high - low)
            fb = score(b)
    return float(10.0 ** (0.5 * (low + high)))
