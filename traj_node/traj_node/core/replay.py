r"""
Replay of a cleaned recording: approach, the recording's own timing, slowed where needed.

The replay is a chain of parts (each a core :class:`Trajectory`, joined by
:meth:`Trajectory.concatenate`):

1. **approach** (when a start state is given): the jerk-limited, time-optimal ruckig motion
   from the robot's current state to the first cleaned state (position, velocity and
   acceleration), through :func:`traj_node.core.plan` with method ``ruckig``;
2. **sections**: every gap-free section of :func:`~traj_node.core.recording.clean_recording`
   played with the recording's timing, time-warped where the limits need it;
3. **bridges** over the gaps: ruckig from the end state of one section to the start state of
   the next, lasting at least the recorded gap;
4. **stop**: a jerk-limited stop when the last state still moves.

A section too short to fit (fewer than
:data:`~traj_node.core.recording.MIN_SECTION_SAMPLES` samples between two gaps) would not be
played at all: a bridge does not pass through its samples. :func:`plan_replay` refuses such a
recording, naming the samples, rather than leave them out; a larger ``gap_threshold`` joins
them to a neighbouring section.

The time warp. A section :math:`q(u)` (recording time :math:`u`) is replayed as
:math:`r(\tau) = q(u(\tau))` with :math:`d\tau / du = \lambda(u) \ge 1 / \kappa`
(:math:`\kappa` the speed override, 1 by default, so never faster than recorded unless
asked). By the chain rule, with :math:`\dot u = 1 / \lambda`,

.. math:: \dot r = \frac{q'}{\lambda}, \qquad
          \ddot r = \frac{q''}{\lambda^2} - \frac{q' \lambda'}{\lambda^3}, \qquad
          \dddot r = \frac{q'''}{\lambda^3}
                      - 3 \frac{q'' \lambda'}{\lambda^4}
                      + q' \Big( \frac{3 \lambda'^2}{\lambda^5}
                                  - \frac{\lambda''}{\lambda^4} \Big).

Where :math:`\lambda` is constant this is a uniform time scale: velocity divided by
:math:`\lambda`, acceleration by :math:`\lambda^2`, jerk by :math:`\lambda^3`. So the local
need is

.. math:: \lambda_{need}(u) = \max_j \max\Big( \frac{|q_j'|}{v_j},
          \sqrt{\frac{|q_j''|}{a_j}}, \sqrt[3]{\frac{|q_j'''|}{j_j}} \Big)

(signed limits where asymmetric). :math:`\lambda` is a staircase over cells of width
:math:`W`, each cell at the largest need within it and a quarter cell either side, joined by
quintic smoothsteps :math:`S(x) = 10x^3 - 15x^4 + 6x^5` (so :math:`\lambda` is C2 and the
warp adds bounded jerk) over half a cell around each cell boundary, where the value stays
between the two levels, each at least the need there. The warped section is the quintic
Hermite interpolant of the exact states :math:`(r, \dot r, \ddot r)` at the section's breaks
and at nodes through the transitions (exact where :math:`\lambda` is flat); its shape error
is measured and bounded. The exact limit check then raises the level of any cell that still
breaks a limit, and a final uniform factor covers what remains. Several cell widths and the
uniform scale (one cell) are tried; the shortest replay wins, so the warp is never slower than
the uniform time scale.
"""

from dataclasses import dataclass, field, replace

import numpy as np

from .errors import InfeasibleError, InvalidInputError
from .limits import check_limits, ORDER, required_time_scale, violations
from .recording import check_speed, clean_recording, CleanedRecording, Recording
from .request import Limits
from .trajectory import Trajectory

# The warp keeps this relative headroom on the need, so that the rounding of the Hermite
# nodes and the level between sample points rarely need a second pass.
NEED_MARGIN = 0.01
# Cell widths tried (s of recording time), besides the uniform scale.
WARP_WINDOWS_S = (0.25, 0.5, 1.0, 2.0)
# Sampling of the need between breaks.
NEED_POINTS_PER_INTERVAL = 16
# Hermite nodes through each smoothstep transition (doubled until the shape error is small).
TRANSITION_NODES = 8
# The warped shape may differ from q(u(tau)) by at most this (position unit).
MAX_WARP_SHAPE_ERROR = 1e-7
MAX_LEVEL_PASSES = 8
# Break times closer than this are merged when a replay becomes a goal's points (ruckig keeps
# a motion's end two ulps apart, and such a piece would only carry rounding).
MIN_GOAL_STEP_S = 1e-6


def replay_limits(limits, joint_names):
    """
    Return a :class:`Limits` with velocity, acceleration and jerk limits for ``joint_names``.

    Parameters
    ----------
    limits : Limits or mapping
        A mapping holds per-joint lists (or scalars) of ``max_velocity``, ``max_acceleration``
        and ``max_jerk`` (``min_*`` optional).
    joint_names : sequence of str
        The joints the limits are for, in column order: every limit has one value per joint.

    Raises
    ------
    InvalidInputError
        A missing limit (the replay is jerk-limited) or a bad value.

    """
    if limits is None:
        raise InvalidInputError(
            'limits are missing: a replay needs max_velocity, max_acceleration and max_jerk '
            'per joint')
    if not isinstance(limits, Limits):
        if not isinstance(limits, dict):
            raise InvalidInputError(f'limits must be a Limits or a mapping, got {limits!r}')
        limits = Limits.create(joint_names, **limits)
    for name in ('max_velocity', 'max_acceleration', 'max_jerk'):
        value = getattr(limits, name)
        if value is None:
            raise InvalidInputError(
                f'limits.{name} is missing: a replay is velocity, acceleration and jerk '
                'limited')
        if len(value) != len(joint_names):
            raise InvalidInputError(
                f'limits.{name} has {len(value)} values: expected {len(joint_names)} (one per '
                f'joint of {list(joint_names)})')
    return limits


def _bounds(limits):
    """(upper (3, n), lower (3, n)) positive bounds of velocity, acceleration, jerk."""
    upper = np.array([limits.max_velocity, limits.max_acceleration, limits.max_jerk])
    lower = np.array([
        limits.max_velocity if limits.min_velocity is None else -limits.min_velocity,
        limits.max_acceleration if limits.min_acceleration is None else -limits.min_acceleration,
        limits.max_jerk])
    return upper, lower


def _need(trajectory, times, limits):
    """(T,) the uniform time scale each time needs (module docstring, lambda_need)."""
    sample = trajectory.sample(times)
    upper, lower = _bounds(limits)
    need = np.zeros(len(times))
    for row, values in enumerate((sample.velocities, sample.accelerations, sample.jerks)):
        bound = np.where(values >= 0, upper[row], lower[row])
        ratio = (np.abs(values) / bound).max(axis=1)
        need = np.maximum(need, ratio ** (1.0 / (row + 1)))
    return need


def _arrival_scale(velocities, accelerations, limits):
    """
    Return the least uniform scale s >= 1 at which the state can be arrived in.

    The least uniform scale s >= 1 at which the state (v / s, a / s^2) can be *arrived in*
    by a jerk-limited motion: ruckig's target rule, v - a|a| / (2 j) within the velocity
    limits (see :func:`traj_node.core.ruckig_convert.check_target`).
    """
    upper, lower = _bounds(limits)

    def fits(s):
        v, a = velocities / s, accelerations / s ** 2
        before = v - a * np.abs(a) / (2 * limits.max_jerk)
        return bool(((v <= upper[0]) & (-v <= lower[0]) & (a <= upper[1]) & (-a <= lower[1])
                     & (before <= upper[0]) & (-before <= lower[0])).all())

    if fits(1.0):
        return 1.0
    low, high = 1.0, 2.0
    while not fits(high):
        low, high = high, 2 * high
        if high > 1e6:
            raise InfeasibleError("no time scale brings the section's start state within the "
                                  'velocity limits')
    while high - low > 1e-9 * high:
        middle = 0.5 * (low + high)
        if fits(middle):
            high = middle
        else:
            low = middle
    return high


# -- the warp profile lambda(u) ------------------------------------------------------------
def _smoothstep(x):
    return x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)


def _smoothstep_slope(x):
    return 30.0 * x * x * (1.0 - x) ** 2


def _smoothstep_integral(x):
    return x ** 4 * (2.5 - 3.0 * x + x * x)


class _Profile:
    """
    lambda(u): flat levels per cell, quintic smoothsteps across the cell boundaries.

    ``pieces`` are (start, end, low, high): flat when low == high at that level, else a
    smoothstep from low to high over [start, end].
    """

    def __init__(self, start, end, levels):
        self.start, self.end = float(start), float(end)
        self.levels = np.asarray(levels, dtype=float)
        cells = len(self.levels)
        self.cell_edges = np.linspace(self.start, self.end, cells + 1)
        self.half_zone = 0.25 * (self.end - self.start) / cells
        z = self.half_zone
        starts, ends, lows, highs = [], [], [], []
        edge = self.start
        for i in range(cells):
            flat_end = self.cell_edges[i + 1] - z if i < cells - 1 else self.end
            starts.append(edge), ends.append(flat_end)
            lows.append(self.levels[i]), highs.append(self.levels[i])
            if i < cells - 1:
                starts.append(flat_end), ends.append(flat_end + 2 * z)
                lows.append(self.levels[i]), highs.append(self.levels[i + 1])
                edge = flat_end + 2 * z
        self.starts, self.ends = np.array(starts), np.array(ends)
        self.lows, self.highs = np.array(lows), np.array(highs)
        widths = self.ends - self.starts
        full = widths * (self.lows + 0.5 * (self.highs - self.lows))
        self.cumulative = np.concatenate([[0.0], np.cumsum(full)])

    @property
    def uniform(self):
        return bool(np.all(self.levels == self.levels[0]))

    def transitions(self):
        """(start, end) of the pieces where lambda changes."""
        moving = self.lows != self.highs
        return list(zip(self.starts[moving], self.ends[moving]))

    def _locate(self, u):
        u = np.clip(np.asarray(u, dtype=float), self.start, self.end)
        piece = np.clip(np.searchsorted(self.starts, u, side='right') - 1, 0,
                        len(self.starts) - 1)
        width = self.ends[piece] - self.starts[piece]
        x = np.clip((u - self.starts[piece]) / width, 0.0, 1.0)
        return u, piece, width, x

    def evaluate(self, u):
        """(lambda, lambda', integral of lambda from the start) at ``u`` (any shape)."""
        u, piece, width, x = self._locate(u)
        low, delta = self.lows[piece], self.highs[piece] - self.lows[piece]
        value = low + delta * _smoothstep(x)
        slope = delta * _smoothstep_slope(x) / width
        integral = self.cumulative[piece] + width * (low * x + delta * _smoothstep_integral(x))
        return value, slope, integral

    def cells_at(self, u):
        """Return the indices of the cells whose level acts at recording time ``u``."""
        z = self.half_zone
        edges = self.cell_edges
        return [i for i in range(len(self.levels))
                if edges[i] - z - 1e-12 <= u <= edges[i + 1] + z + 1e-12]


def _levels(start, end, cells, grid, need):
    """Per cell, the largest need within it and a quarter cell either side."""
    edges = np.linspace(start, end, cells + 1)
    z = 0.25 * (end - start) / cells
    levels = np.empty(cells)
    for i in range(cells):
        inside = (grid >= edges[i] - z) & (grid <= edges[i + 1] + z)
        levels[i] = need[inside].max() if inside.any() else need.max()
    return levels


@dataclass(frozen=True)
class _Warped:
    trajectory: Trajectory        # starts at replay time 0
    nodes_recording: np.ndarray   # (M,) recording times u of the Hermite nodes
    nodes_replay: np.ndarray      # (M,) replay times (from 0)
    profile: _Profile
    shape_error: float


def _warp(section, profile):
    r"""Return the warped section :math:`r(\tau) = q(u(\tau))` for ``profile``, from tau = 0."""
    q = section
    if profile.uniform:
        level = float(profile.levels[0])
        moved = q.shifted(-q.start_time)
        trajectory = moved if level == 1.0 else moved.time_scaled(level)
        nodes = q.breaks.copy()
        return _Warped(trajectory, nodes, (nodes - q.start_time) * level, profile, 0.0)
    subdivisions = TRANSITION_NODES
    for _ in range(4):
        extra = [np.linspace(a, b, subdivisions + 1) for a, b in profile.transitions()]
        nodes = np.unique(np.concatenate([q.breaks, profile.starts, [profile.end]] + extra))
        # Nodes a hair apart would make a degenerate Hermite piece.
        keep = np.concatenate([[True], np.diff(nodes) > 1e-9 * max(1.0, abs(profile.end))])
        nodes = nodes[keep]
        nodes[-1] = profile.end
        lam, slope, tau = profile.evaluate(nodes)
        sample = q.sample(nodes)
        velocities = sample.velocities / lam[:, None]
        accelerations = (sample.accelerations / lam[:, None] ** 2
                         - sample.velocities * (slope / lam ** 3)[:, None])
        trajectory = Trajectory.from_hermite(tau, sample.positions, velocities, accelerations,
                                             joint_names=q.joint_names, method='replay')
        # Shape error at the midpoints of the nodes (where a Hermite piece is least exact).
        middle = 0.5 * (nodes[:-1] + nodes[1:])
        _, _, tau_middle = profile.evaluate(middle)
        error = float(np.abs(trajectory(tau_middle) - q(middle)).max())
        if error <= MAX_WARP_SHAPE_ERROR:
            break
        subdivisions *= 2
    return _Warped(trajectory, nodes, tau, profile, error)


@dataclass(frozen=True)
class SectionTiming:
    """
    How one section is replayed.

    Attributes
    ----------
    recording_times, replay_times : ndarray, shape (M,)
        Matching nodes: recording time u and replay time (absolute, s) of the same state.
    recorded_duration, replay_duration : float
    uniform_duration : float
        The duration the uniform time scale alone would need.
    cells : int
        Cells of the warp (1: uniform scale).
    slowest, fastest : float
        Largest and smallest d tau / d u (1 = as recorded).
    shape_error : float
        Largest measured |r(tau(u)) - q(u)| of the warped Hermite (position unit).

    """

    recording_times: np.ndarray
    replay_times: np.ndarray
    recorded_duration: float
    replay_duration: float
    uniform_duration: float
    cells: int
    slowest: float
    fastest: float
    shape_error: float
    profile: _Profile = field(default=None, repr=False)
    factor: float = 1.0
    offset: float = 0.0

    def recording_time(self, times):
        r"""
        Return the recording times played at replay times ``times`` in this section.

        (T,) the recording time u played at replay times (T,) in this section: the exact
        inverse of :math:`\tau(u) = \mathrm{offset} + f \int \lambda\,du` (bisection).
        """
        target = (np.asarray(times, dtype=float) - self.offset) / self.factor
        low = np.full(target.shape, self.profile.start)
        high = np.full(target.shape, self.profile.end)
        for _ in range(60):
            middle = 0.5 * (low + high)
            below = self.profile.evaluate(middle)[2] < target
            low = np.where(below, middle, low)
            high = np.where(below, high, middle)
        return 0.5 * (low + high)


def _finished(section, profile, limits, arrival):
    """
    Return the warped section meeting the limits, and its uniform factor.

    Levels are raised where the warped section breaks a limit, then a uniform factor covers
    any remainder. Returns (warped, factor).
    """
    levels = profile.levels.copy()
    if arrival:
        # The section's start is a ruckig target: it must be arrivable (flat first cell).
        p, v, a, _ = section.at_time(section.start_time)
        levels[0] *= _arrival_scale(v / levels[0], a / levels[0] ** 2, limits)
    for _ in range(MAX_LEVEL_PASSES):
        profile = _Profile(profile.start, profile.end, levels)
        warped = _warp(section, profile)
        found = violations(warped.trajectory, limits)
        if not found:
            return warped, 1.0
        if profile.uniform:
            break
        for ratio, extremum, _ in found:
            u = float(np.interp(extremum.time, warped.nodes_replay, warped.nodes_recording))
            factor = ratio ** (1.0 / ORDER[extremum.quantity]) * (1 + NEED_MARGIN)
            for cell in profile.cells_at(u):
                levels[cell] *= factor
    factor = required_time_scale(warped.trajectory, limits) * (1 + 1e-9)
    return warped, factor


def _replay_section(section, limits, speed, arrival, windows=WARP_WINDOWS_S):
    """(trajectory from 0, SectionTiming without absolute offset) of one cleaned section."""
    start, end = section.start_time, section.end_time
    span = end - start
    per_interval = np.linspace(0.0, 1.0, NEED_POINTS_PER_INTERVAL + 1)[:-1]
    grid = np.concatenate([(section.breaks[:-1, None] + np.diff(section.breaks)[:, None]
                            * per_interval[None, :]).ravel(), [end]])
    need = np.maximum(_need(section, grid, limits) * (1 + NEED_MARGIN), 1.0 / speed)
    cell_counts = sorted({1} | {max(1, int(round(span / w))) for w in windows})
    best = None
    uniform_duration = None
    for cells in cell_counts:
        profile = _Profile(start, end, _levels(start, end, cells, grid, need))
        warped, factor = _finished(section, profile, limits, arrival)
        duration = warped.trajectory.duration * factor
        if cells == 1:
            uniform_duration = duration
        if best is None or duration < best[2] * (1 - 1e-9):
            best = (warped, factor, duration)
    warped, factor, duration = best
    trajectory = warped.trajectory if factor <= 1.0 else warped.trajectory.time_scaled(factor)
    replay_times = warped.nodes_replay * max(factor, 1.0)
    steps = np.diff(replay_times) / np.diff(warped.nodes_recording)
    timing = SectionTiming(
        recording_times=warped.nodes_recording, replay_times=replay_times,
        recorded_duration=span, replay_duration=trajectory.duration,
        uniform_duration=uniform_duration, cells=len(warped.profile.levels),
        slowest=float(steps.max()), fastest=float(steps.min()),
        shape_error=warped.shape_error, profile=warped.profile, factor=max(factor, 1.0))
    return trajectory, timing


# -- the whole replay ------------------------------------------------------------------------
@dataclass(frozen=True)
class ReplayPart:
    """
    One part of a replay, on the replay clock.

    ``kind`` approach | section | bridge | stop, on the replay clock [start, end] (s); sections
    and bridges also name the recording times they cover.
    """

    kind: str
    start: float
    end: float
    recording_start: float = None
    recording_end: float = None


@dataclass(frozen=True)
class Replay:
    """
    A planned replay (module docstring).

    Attributes
    ----------
    trajectory : Trajectory
        The whole replay from time 0, within the limits (checked exactly).
    parts : tuple of ReplayPart
    sections : tuple of SectionTiming
        With absolute replay times.
    cleaned : CleanedRecording
    speed : float
    limits : Limits

    """

    trajectory: Trajectory
    parts: tuple
    sections: tuple
    cleaned: CleanedRecording
    speed: float
    limits: Limits

    @property
    def approach_duration(self):
        return sum(p.end - p.start for p in self.parts if p.kind == 'approach')

    @property
    def recorded_duration(self):
        """Return the recording time from the first to the last cleaned state."""
        sections = [p for p in self.parts if p.kind == 'section']
        return sections[-1].recording_end - sections[0].recording_start

    @property
    def played_duration(self):
        """Replay time from the first to the last cleaned state (approach and stop aside)."""
        sections = [p for p in self.parts if p.kind == 'section']
        return sections[-1].end - sections[0].start

    def recording_time(self, times):
        """
        (T,) the recording time each replay time plays (NaN in the approach and stop).

        Exact in the sections (the inverse of the warp), linear over the bridges.
        """
        times = np.atleast_1d(np.asarray(times, dtype=float))
        result = np.full(times.shape, np.nan)
        section_index = 0
        for part in self.parts:
            inside = (times >= part.start) & (times <= part.end)
            if part.kind == 'section':
                timing = self.sections[section_index]
                section_index += 1
                result[inside] = timing.recording_time(times[inside])
            elif part.kind == 'bridge':
                share = (times[inside] - part.start) / max(part.end - part.start, 1e-300)
                covered = part.recording_end - part.recording_start
                result[inside] = part.recording_start + share * covered
        return result

    def summary(self):
        """Return a few lines for the operator."""
        lines = [self.cleaned.summary()]
        slowest = max(s.slowest for s in self.sections)
        uniform = sum(s.uniform_duration for s in self.sections)
        played = sum(s.replay_duration for s in self.sections)
        lines.append(
            f'replay {self.trajectory.duration:.4g} s: approach {self.approach_duration:.4g} s, '
            f'recording {self.recorded_duration:.4g} s played in {self.played_duration:.4g} s '
            f'(speed {self.speed:g}; slowed at most {slowest:.3g}x; the uniform time scale '
            f'would play the sections in {uniform:.4g} s, the warp in {played:.4g} s)')
        return '\n'.join(lines)


def _ruckig(start, target, joint_names, limits, minimum_duration=None, what='motion'):
    """Plan the ruckig motion from one (p, v, a) state to another, through :func:`plan`."""
    from .planner import plan

    def state(values):
        p, v, a = values
        return {'positions': [float(x) for x in p], 'velocities': [float(x) for x in v],
                'accelerations': [float(x) for x in a]}

    request = {'method': 'ruckig', 'joint_names': list(joint_names),
               'waypoints': [state(start), state(target)],
               'limits': {name: [float(x) for x in getattr(limits, name)]
                          for name in ('max_velocity', 'max_acceleration', 'max_jerk',
                                       'min_velocity', 'min_acceleration')
                          if getattr(limits, name) is not None}}
    if minimum_duration:
        request['options'] = {'minimum_duration': float(minimum_duration)}
    try:
        return plan(request)
    except InvalidInputError as error:
        raise type(error)(f'{what}: {error}') from None


def plan_replay(source, limits, *, start=None, speed=1.0, tolerance=None, joint_names=None):
    """
    Plan the replay of a recording (module docstring).

    Parameters
    ----------
    source : CleanedRecording or Recording
        A Recording is cleaned first with ``tolerance`` (default: its ``replay.tolerance``,
        else :data:`~traj_node.core.recording.DEFAULT_TOLERANCE`).
    limits : Limits or mapping
        Per-joint ``max_velocity``, ``max_acceleration`` and ``max_jerk``, in the order of
        ``joint_names``.
    start : tuple of array_like, optional
        ``(positions, velocities, accelerations)`` (each (n,); velocities and accelerations
        may be None for rest): the robot's current state, from which a jerk-limited approach
        reaches the first cleaned state. None: the replay starts at the first cleaned state.
    speed : float
        0.1 to 2.0; 1 plays as recorded at most, 2 up to twice as fast where the limits allow.
    tolerance : float, optional
        The tolerance a Recording ``source`` is cleaned with (see ``source``); unused for a
        CleanedRecording.
    joint_names : sequence of str, optional
        The robot's joints the replay is for: every recorded joint must be among them
        (otherwise the recording's own).

    Returns
    -------
    Replay

    Raises
    ------
    InvalidInputError
        A recorded joint unknown to ``joint_names``, missing or bad limits, a bad start state
        or speed; a section too short to fit (its samples would be left out of the replay:
        the message names them and the gap_threshold that would join them).

    """
    if isinstance(source, Recording):
        if tolerance is None:
            tolerance = source.replay.get('tolerance')
        source = clean_recording(source, **({} if tolerance is None else
                                            {'tolerance': tolerance}))
    if not isinstance(source, CleanedRecording):
        raise InvalidInputError(
            f'source must be a Recording or CleanedRecording, got {type(source).__name__}')
    if source.skipped:
        raise InvalidInputError(_skipped_reason(source))
    names = source.joint_names
    if joint_names is not None:
        known = list(joint_names)
        unknown = [name for name in names if name not in known]
        if unknown:
            raise InvalidInputError(
                f"recording joint '{unknown[0]}' is unknown: the robot's joints are {known}")
    speed = check_speed(speed)
    limits = replay_limits(limits, names)
    parts, timings, pieces = [], [], []
    clock = 0.0
    previous_state = None
    if start is not None:
        n = len(names)
        positions, velocities, accelerations = (tuple(start) + (None, None))[:3]
        previous_state = tuple(
            np.zeros(n) if value is None else _state_vector(value, f'start.{field}', names)
            for value, field in ((positions, 'positions'), (velocities, 'velocities'),
                                 (accelerations, 'accelerations')))
        if positions is None:
            raise InvalidInputError("start.positions is missing: give the robot's positions")
    sections = source.sections
    for index, section in enumerate(sections):
        arrival = previous_state is not None
        trajectory, timing = _replay_section(section.trajectory, limits, speed, arrival)
        target = tuple(trajectory.at_time(trajectory.start_time)[:3])
        if previous_state is not None:
            if index == 0:
                kind, what, minimum = 'approach', 'approach to the first recorded state', None
            else:
                gap_start = sections[index - 1].trajectory.end_time
                gap_end = section.trajectory.start_time
                kind, minimum = 'bridge', (gap_end - gap_start) / speed
                what = f'bridge over the gap {gap_start:.6g}-{gap_end:.6g} s'
            if kind == 'bridge' or _moves(previous_state, target):
                link = _ruckig(previous_state, target, names, limits, minimum, what)
                pieces.append(link.shifted(clock - link.start_time))
                recording_span = ((None, None) if kind == 'approach'
                                  else (sections[index - 1].trajectory.end_time,
                                        section.trajectory.start_time))
                parts.append(ReplayPart(kind, clock, clock + link.duration, *recording_span))
                clock += link.duration
        pieces.append(trajectory.shifted(clock - trajectory.start_time))
        parts.append(ReplayPart('section', clock, clock + trajectory.duration,
                                section.trajectory.start_time, section.trajectory.end_time))
        timings.append(replace(timing, replay_times=timing.replay_times + clock,
                               offset=clock))
        clock += trajectory.duration
        previous_state = tuple(trajectory.at_time(trajectory.end_time)[:3])
    whole = Trajectory.concatenate(pieces, method='replay')
    from .online import OnlineGenerator

    ended = OnlineGenerator(names, limits, 1e-3, whole(whole.start_time)).ending_at_rest(whole)
    if ended.duration > whole.duration:
        parts.append(ReplayPart('stop', whole.end_time, ended.end_time))
    check_limits(ended, limits)
    return Replay(ended, tuple(parts), tuple(timings), source, speed, limits)


def _skipped_reason(cleaned):
    """
    Return why a recording with a too-short section is not replayed.

    Names its samples, their times, the pauses around them and a gap_threshold that joins
    them to a neighbouring section.
    """
    from .recording import MIN_SECTION_SAMPLES

    recording = cleaned.recording
    times = recording.times
    first, stop = cleaned.skipped[0]
    pauses = []
    if first > 0:
        pauses.append(float(times[first] - times[first - 1]))
    if stop < recording.n_samples:
        pauses.append(float(times[stop] - times[stop - 1]))
    count = stop - first
    others = len(cleaned.skipped) - 1
    around = ' and '.join(f'{p:.6g} s' for p in pauses)
    return (f'samples {first} to {stop - 1} (t = {times[first]:.6g} to {times[stop - 1]:.6g} s, '
            f"{count} sample{'s' if count != 1 else ''}) lie between pauses longer than "
            f'gap_threshold = {recording.gap_threshold:g} s ({around}): fewer than '
            f'{MIN_SECTION_SAMPLES} samples cannot be fitted, and the replay would leave them '
            'out'
            + (f' (and {others} more such section{"s" if others != 1 else ""})' if others else '')
            + f'; raise the gap_threshold above {min(pauses):.6g} s (--gap-threshold when '
            "recording, or the file's gap_threshold field) to join them to a neighbouring "
            'section')


def _state_vector(value, field, names):
    from .validation import joint_vector

    return joint_vector(value, field, names)


def _moves(state, target):
    """Whether going from ``state`` to ``target`` (p, v, a) takes any motion."""
    return any(np.abs(np.asarray(a) - np.asarray(b)).max() > 1e-12
               for a, b in zip(state, target))


def goal_points(trajectory, min_step=MIN_GOAL_STEP_S):
    """
    Return a replay as the points of a timed goal that a quintic planner reproduces.

    The points are the trajectory's breaks after its start (its states at those times), so a
    quintic Hermite through each pair of points, matching position, velocity and acceleration,
    is the piece between them (pieces have degree <= 5). Times are snapped to whole
    nanoseconds *before* the states are taken, so a receiver that rounds them to a
    builtin_interfaces Duration gets the very times the states belong to. Breaks closer than
    ``min_step`` are merged.

    Returns
    -------
    times : ndarray, shape (M,)
        Seconds from the trajectory's start, > 0, strictly increasing.
    positions, velocities, accelerations : ndarray, shape (M, n)

    """
    relative = trajectory.breaks[1:] - trajectory.start_time
    snapped = np.round(relative * 1e9) / 1e9
    keep, last = [], 0.0
    for k, t in enumerate(snapped):
        if t - last >= min_step:
            keep.append(k)
            last = t
    if not keep:
        keep = [len(snapped) - 1]
    elif keep[-1] != len(snapped) - 1:
        keep[-1] = len(snapped) - 1   # the end replaces the kept point just before it
    times = snapped[keep]
    sample = trajectory.sample(trajectory.start_time + times)
    return times, sample.positions, sample.velocities, sample.accelerations


def quintic_through_points(start, times, positions, velocities, accelerations, joint_names):
    """
    Return the plan a node's quintic ``timed_method`` makes of :func:`goal_points`.

    The plan starts from the start state ``start`` = (p, v, a) (each (n,)): quintic segments
    matching position, velocity and acceleration at every point. Lets a sender check, before
    sending, what will be played.
    """
    from .planner import plan

    p0, v0, a0 = (np.asarray(x, dtype=float) for x in start)
    waypoints = [{'positions': p0, 'velocities': v0, 'accelerations': a0, 'time': 0.0}]
    waypoints += [{'positions': positions[k], 'velocities': velocities[k],
                   'accelerations': accelerations[k], 'time': float(times[k])}
                  for k in range(len(times))]
    return plan({'method': 'quintic', 'joint_names': list(joint_names), 'waypoints': waypoints,
                 'options': {'via_velocity': 'given'}})


__all__ = ['Replay', 'ReplayPart', 'SectionTiming', 'goal_points', 'plan_replay',
           'quintic_through_points', 'replay_limits']
