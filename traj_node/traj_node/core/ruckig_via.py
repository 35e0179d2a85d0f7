r"""
Via points for ``ruckig`` without the cloud: chained state-to-state segments, optimised vias.

Ruckig's own multi-waypoint mode (``intermediate_positions``) calls a remote server in the
community package; this module never sets it. Instead the path is planned offline as a chain
of state-to-state ruckig segments through the waypoints, each passed exactly, with a chosen
velocity :math:`v_{ij}` and acceleration :math:`a_{ij}` of every joint j at every via i so the
motion does not stop.

**Feasible via states.** A joint must both arrive in and leave a via state within its velocity
limit under jerk-limited acceleration ramps: :math:`v \mp a|a| / (2 j_{max})` within
:math:`[v_{min}, v_{max}]`, i.e. :math:`v_{min} + a^2/(2j) \le v \le v_{max} - a^2/(2j)`
(the rule :func:`ruckig_convert.check_target` enforces). The search works on scaled
coordinates :math:`(\sigma_v, \sigma_a) \in [-1, 1]^2` per joint and via that map into
that set, so every trial is feasible and ruckig keeps every segment within the limits:

.. math:: a = \sigma_a \, a_{eff}, \quad
          v = c + \sigma_v \, (h - a^2 / (2 j_{max})) \, m, \quad
          c = \tfrac{v_{max} + v_{min}}{2}, \; h = \tfrac{v_{max} - v_{min}}{2}

with :math:`a_{eff} = m \min(a_{max}, -a_{min}, \sqrt{2 j_{max} h})` and margin
:math:`m = 0.999`.

**Objective.** The total duration :math:`\sum_k T_k(s_k, s_{k+1})` is a sum of pairwise
terms: segment k depends only on the states at its two ends, so moving one coordinate of via
i changes only :math:`T_{i-1} + T_i` (two ruckig calls, ~8 µs each). Under time
synchronisation :math:`T_k` is set by the slowest joint, so a move of any other joint leaves
it unchanged; to get past such plateaus (and ties of two slowest joints) a move is accepted
lexicographically: it must not lengthen :math:`T_{i-1} + T_i`, and it must shorten it or
shorten the sum of the joints' independent minimum durations (ruckig's
``independent_min_durations``), which frees slack for later moves. The total therefore never
grows during the search.

**Bound.** Most trial moves are rejected. A segment lasts at least its slowest joint's own
minimum duration, and ruckig's first step is per joint, so one-DoF calculations of the moved
joint's new minimum durations on the two segments (far cheaper than two full calculations)
bound :math:`T_{i-1} + T_i` from below and give the new sum of independent durations
exactly; a move the bound shows to be rejected is rejected without the full calculations
(:meth:`ViaChain.cannot_shorten`), and the search takes the same steps as without it.

**Search.** Candidate guesses: rest at every via; Craig's
heuristic via velocities (*Introduction to Robotics*, §7.3: mean of the adjacent average
slopes, zero where the slope changes sign), on the stop timing and re-evaluated on its own
timing; a per-joint braking-distance guess :math:`v = \pm f \min(v_{lim}, \sqrt{a_{eff}
\min(|d_{in}|, |d_{out}|)})` where the joint keeps its direction (0 where it reverses); and
each of those with a turning acceleration :math:`0.7 \, a_{eff}` toward the next waypoint
for the joints that reverse at the via (a turn with v = 0, a != 0 is not a stop). The start
is the shortest whole candidate, then via by via the candidate state that shortens
:math:`T_{i-1} + T_i` most. Then a coordinate pattern search (each coordinate with its own
step, doubled on success, halved when neither direction helps) until every step is below
``MIN_STEP``, then a few restarts with one via re-drawn at random (seeded), each kept only if
shorter. Everything stops when the wall-clock budget (option ``via_time_budget``, default
:data:`DEFAULT_TIME_BUDGET_S`, counted from the call) is spent; the best states so far are
used, so any budget, even 0, gives a valid plan no longer than stopping at every via.

**Determinism.** Every step is deterministic (fixed candidate order, seeded restarts), so the
same request gives the same plan *for the same number of ruckig evaluations*. The budget is
wall-clock time, though: on a loaded machine the search may be cut off after fewer
evaluations, so the via states and the duration can differ slightly from run to run (always
valid and never longer than stopping at every via). For bit-identical results give a budget
long enough for the search to finish (it ends on its own once every step is below
``MIN_STEP`` and the restarts are done) or ``via_optimisation: false``.

Limits of the search: it is local. Where the best via state sits on the edge of a cliff of
the cost (one more bit of speed and the next segment must overshoot and come back) the axis
moves stall a little short of it (~0.1-0.5 % of the duration; more restarts or Powell's
method recover about 0.1 % on the benchmark suites, see ``bench/bench_via.py``).

The chained trajectory is verified exactly by :func:`traj_node.core.planner.plan`
(``check_limits``).
"""

import math
import time

import numpy as np

from .errors import InvalidInputError
from .methods.ruckig import DEFAULT_VIA_TIME_BUDGET_S, RuckigOptions
from .ruckig_convert import (
    check_state,
    check_target,
    RuckigProblem,
    to_trajectory,
    unknown_result_code,
)
from .trajectory import Trajectory

# Keep trial via states strictly inside the limits so rounding never pushes them out.
STATE_MARGIN = 0.999
# The default wall-clock budget (s) of the via search, counted from the call (the initial
# guesses, ~3 ms, included); the final conversion comes on top (~1.5 ms), so a 6-DoF
# 5-waypoint plan takes about 20 ms. On the benchmark's paths the search would end on its own
# after 30-70 ms; within this budget it reaches mean durations within 0.01 of those
# (bench/bench_via.py --budget prints both). Declared with the option (methods.ruckig).
DEFAULT_TIME_BUDGET_S = DEFAULT_VIA_TIME_BUDGET_S
INITIAL_STEP = 0.5
MIN_STEP = 1.0 / 256
# Factors f of the braking-distance guess.
BRAKING_FACTORS = (0.5, 0.8, 1.0)
# Turning guess: acceleration (share of a_eff) of a joint that reverses at a via.
TURNING_FACTOR = 0.7
# Craig's heuristic re-evaluated on its own timing this many times.
HEURISTIC_ITERATIONS = 2
# Restarts of the search from the best states with one via re-drawn (seeded: deterministic).
RESTARTS = 3
RESTART_SEED = 0
# First steps after a restart: the re-drawn via, its neighbours, the other vias.
RESTART_STEPS = (INITIAL_STEP, 1.0 / 16, 1.0 / 64)
# Reject moves by the one-joint bound (ViaChain.cannot_shorten); False: every trial move is
# calculated in full (the same search, slower: the tests compare the two).
PRUNE = True


def time_budget(request):
    """Return the checked ``via_time_budget`` option (s), or the default."""
    return RuckigOptions.parse(request).via_time_budget


class ViaChain:
    """
    The waypoint chain: fixed end states, free via states, fast segment durations.

    States are kept as Python lists (positions, velocities, accelerations per waypoint):
    ruckig's binding converts lists fastest, and the search changes one float at a time.
    """

    def __init__(self, request, bounds, settings):
        self.names = request.joint_names
        self.n = len(self.names)
        self.positions = request.positions
        count = len(request.waypoints)
        times = request.times
        self.minimum = ([0.0] * (count - 1) if times is None else np.diff(times).tolist())
        self.problem = RuckigProblem(self.names, bounds, **settings)
        first = request.waypoints[0]
        states = [check_state(first.positions, first.velocities, first.accelerations,
                              self.names, 'waypoints[0]')]
        self.free = []
        for i, w in enumerate(request.waypoints[1:], start=1):
            fixed = i == count - 1 or w.velocities is not None or w.accelerations is not None
            # A via is arrived in and left again: both acceleration ramps must fit.
            states.append(check_target(w.positions, w.velocities, w.accelerations, bounds,
                                       self.names, f'waypoints[{i}]',
                                       departure=i < count - 1))
            if not fixed:
                self.free.append(i)
        self.p = [s[0].tolist() for s in states]
        self.v = [np.asarray(s[1], float).tolist() for s in states]
        self.a = [np.asarray(s[2], float).tolist() for s in states]
        vmax, vmin, amax, amin, jmax = bounds
        self.centre = ((vmax + vmin) / 2).tolist()
        self.half = ((vmax - vmin) / 2).tolist()
        self.jmax = jmax.tolist()
        aeff = np.minimum(np.minimum(amax, -amin), np.sqrt(2 * jmax * (vmax - vmin) / 2))
        self.aeff = (aeff * STATE_MARGIN).tolist()
        # Scaled coordinates [sigma_v, sigma_a] per free via (lists of n).
        self.sv = {i: [0.0] * self.n for i in self.free}
        self.sa = {i: [0.0] * self.n for i in self.free}
        self.durations = [0.0] * (count - 1)
        self.independent = [0.0] * (count - 1)
        # Per segment, the joints' independent minimum durations: of the committed states
        # (each), of the latest calculation (latest).
        self.each = [None] * (count - 1)
        self.latest = [None] * (count - 1)
        self._probes = None

    # -- one segment ----------------------------------------------------------------------
    def segment(self, k):
        """
        (duration, sum of independent per-joint minimum durations) of segment k (s).

        A trial state ruckig cannot join counts as infinitely long (never accepted).
        """
        inp = self.problem.input
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            self.p[k], self.v[k], self.a[k])
        inp.target_position, inp.target_velocity, inp.target_acceleration = (
            self.p[k + 1], self.v[k + 1], self.a[k + 1])
        inp.minimum_duration = self.minimum[k]
        ruckig, out = self.problem.ruckig, self.problem.output
        try:
            result = self.problem.calculator.calculate(inp, out)
        except ruckig.RuckigError:
            return math.inf, math.inf
        except ValueError as error:  # a result code the binding does not name
            if unknown_result_code(error) is None:
                raise
            return math.inf, math.inf
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            return math.inf, math.inf
        each = self.latest[k] = out.independent_min_durations
        return out.duration, sum(each)

    def commit(self, k, duration, independent):
        """Keep segment k's latest calculation (its duration and independent durations)."""
        self.durations[k], self.independent[k] = duration, independent
        self.each[k] = self.latest[k] if math.isfinite(duration) else None

    def evaluate(self):
        """Recompute every segment; returns the total duration (s)."""
        for k in range(len(self.durations)):
            self.commit(k, *self.segment(k))
        return sum(self.durations)

    # -- a lower bound from one joint ---------------------------------------------------------
    def joint_minimum(self, k, j):
        """
        Joint j's own minimum duration on segment k (s) for the current states, or None.

        A one-DoF ruckig calculation, with fresh ruckig objects: the plain form of
        :meth:`via_minima` (which the search uses), kept as its reference in the tests.
        """
        ruckig = self.problem.ruckig
        vmax, vmin, amax, amin, jmax = self.problem.bounds
        inp = ruckig.InputParameter(1)
        inp.max_velocity, inp.min_velocity = [vmax[j]], [vmin[j]]
        inp.max_acceleration, inp.min_acceleration = [amax[j]], [amin[j]]
        inp.max_jerk = [jmax[j]]
        inp.current_position, inp.target_position = [self.p[k][j]], [self.p[k + 1][j]]
        inp.current_velocity, inp.current_acceleration = [self.v[k][j]], [self.a[k][j]]
        inp.target_velocity, inp.target_acceleration = [self.v[k + 1][j]], [self.a[k + 1][j]]
        out = ruckig.Trajectory(1)
        try:
            result = ruckig.Ruckig(1).calculate(inp, out)
        except (ruckig.RuckigError, ValueError):
            return None
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            return None
        return out.independent_min_durations[0]

    def via_minima(self, i, j):
        """
        Return joint j's own minimum durations ``[T_in, T_out]`` around via i.

        Joint j's own minimum durations ``[T_in, T_out]`` on the segments into and out
        of via i for the current states, or None when ruckig finds none.

        Both in one two-DoF ruckig calculation without synchronisation: ruckig's first step
        is per DoF, so each is the value the whole segment's calculation lists in
        ``independent_min_durations`` (a test pins that), at a fraction of its cost.
        """
        if self._probes is None:
            ruckig = self.problem.ruckig
            vmax, vmin, amax, amin, jmax = self.problem.bounds
            inputs = {}
            for via in self.free:
                for joint in range(self.n):
                    inp = ruckig.InputParameter(2)
                    inp.max_velocity = [vmax[joint]] * 2
                    inp.min_velocity = [vmin[joint]] * 2
                    inp.max_acceleration = [amax[joint]] * 2
                    inp.min_acceleration = [amin[joint]] * 2
                    inp.max_jerk = [jmax[joint]] * 2
                    inp.synchronization = ruckig.Synchronization.No
                    inp.current_position = [self.p[via - 1][joint], self.p[via][joint]]
                    inp.target_position = [self.p[via][joint], self.p[via + 1][joint]]
                    inputs[via, joint] = inp
            self._probes = (ruckig.Ruckig(2), ruckig.Trajectory(2), inputs,
                            (ruckig.Result.Working, ruckig.Result.Finished),
                            (ruckig.RuckigError, ValueError))
        calculator, out, inputs, passed, errors = self._probes
        inp = inputs[i, j]
        v, a = self.v, self.a
        inp.current_velocity = [v[i - 1][j], v[i][j]]
        inp.current_acceleration = [a[i - 1][j], a[i][j]]
        inp.target_velocity = [v[i][j], v[i + 1][j]]
        inp.target_acceleration = [a[i][j], a[i + 1][j]]
        try:
            if calculator.calculate(inp, out) not in passed:
                return None
        except errors:
            return None
        return out.independent_min_durations

    def cannot_shorten(self, i, j, before, slack):
        r"""
        Whether the current trial state of joint j at via i is certainly rejected.

        A segment lasts at least its slowest joint's own minimum duration (and its minimum
        duration), so with joint j's new minima on segments i - 1 and i (the other joints'
        are unchanged) the bound :math:`L` on :math:`T_{i-1} + T_i` and the new sum of the
        independent durations :math:`S` are known without the two full calculations. The
        move is rejected when :math:`L > ` ``before``, or :math:`L \ge` ``before`` and
        :math:`S \ge` ``slack``: exactly the moves the full calculations would reject.
        """
        each_in, each_out = self.each[i - 1], self.each[i]
        if each_in is None or each_out is None:
            return False
        minima = self.via_minima(i, j)
        if minima is None:
            return False
        # The committed lists with joint j's new values, summed in the same order as the
        # full calculations' lists would be (then restored).
        kept_in, kept_out = each_in[j], each_out[j]
        each_in[j], each_out[j] = minima
        low_in, low_out = max(each_in), max(each_out)
        independent = sum(each_in) + sum(each_out)
        each_in[j], each_out[j] = kept_in, kept_out
        minimum_in, minimum_out = self.minimum[i - 1], self.minimum[i]
        bound = ((low_in if low_in >= minimum_in else minimum_in)
                 + (low_out if low_out >= minimum_out else minimum_out))
        return bound > before or (bound >= before and independent >= slack)

    def total(self):
        return sum(self.durations)

    # -- via states ---------------------------------------------------------------------
    def apply(self, i, j):
        """Set joint j's via state at waypoint i from its scaled coordinates."""
        a = self.sa[i][j] * self.aeff[j]
        self.a[i][j] = a
        self.v[i][j] = self.centre[j] + self.sv[i][j] * (
            self.half[j] - a * a / (2 * self.jmax[j])) * STATE_MARGIN

    def set_via(self, i, velocities, accelerations):
        """Set free via i to the nearest feasible state of velocities/accelerations (n,)."""
        # Per joint in plain floats (n is small; array calls would cost more than the
        # arithmetic): the scaled coordinates clipped to [-1, 1].
        sv, sa = [], []
        for j in range(self.n):
            aeff = self.aeff[j]
            scaled_a = min(max(float(accelerations[j]) / aeff, -1.0), 1.0)
            a = scaled_a * aeff
            room = (self.half[j] - a * a / (2 * self.jmax[j])) * STATE_MARGIN
            sv.append(min(max((float(velocities[j]) - self.centre[j]) / max(room, 1e-300),
                              -1.0), 1.0))
            sa.append(scaled_a)
        self.sv[i], self.sa[i] = sv, sa
        for j in range(self.n):
            self.apply(i, j)

    def set_velocities(self, velocities, accelerations=None):
        """Set every free via to the given states ((N, n) arrays; accelerations default 0)."""
        for i in self.free:
            self.set_via(i, velocities[i],
                         np.zeros(self.n) if accelerations is None else accelerations[i])

    def stop_at_vias(self):
        """Every free via at rest, exactly (the always-feasible reference)."""
        for i in self.free:
            self.sv[i] = [(0.0 - c) / (h * STATE_MARGIN) for c, h in zip(self.centre, self.half)]
            self.sa[i] = [0.0] * self.n
            self.v[i] = [0.0] * self.n
            self.a[i] = [0.0] * self.n

    def snapshot(self):
        return ({i: list(s) for i, s in self.sv.items()}, {i: list(s) for i, s in self.sa.items()})

    def restore(self, snapshot):
        sv, sa = snapshot
        self.sv = {i: list(s) for i, s in sv.items()}
        self.sa = {i: list(s) for i, s in sa.items()}
        for i in self.free:
            for j in range(self.n):
                self.apply(i, j)

    # -- result -------------------------------------------------------------------------
    def trajectory(self, start_time):
        parts = []
        clock = start_time
        for k in range(len(self.durations)):
            where = f' on segment {k} (waypoints[{k}] to waypoints[{k + 1}])'
            result = self.problem.calculate((self.p[k], self.v[k], self.a[k]),
                                            (self.p[k + 1], self.v[k + 1], self.a[k + 1]),
                                            minimum_duration=self.minimum[k], where=where)
            part = to_trajectory(result, self.names, method='ruckig', start_time=clock)
            parts.append(part)
            clock = part.end_time
        # Only the first segment can start beyond the limits (every via state is inside);
        # concatenate keeps its limits_hold_from.
        return Trajectory.concatenate(parts, method='ruckig')


# -- initial guesses -------------------------------------------------------------------------
def craig_velocities(positions, durations):
    """Craig's heuristic via velocities (N, n) for segment durations (N-1,); ends at rest."""
    slopes = np.diff(positions, axis=0) / np.maximum(np.asarray(durations), 1e-9)[:, None]
    mean = (slopes[:-1] + slopes[1:]) / 2
    mean[np.sign(slopes[:-1]) != np.sign(slopes[1:])] = 0.0
    zeros = np.zeros((1, positions.shape[1]))
    return np.vstack([zeros, mean, zeros])


def braking_velocities(chain, factor):
    r"""Braking-distance guess (N, n): keep direction at :math:`f\sqrt{a_{eff} d}`, capped."""
    steps = np.diff(chain.positions, axis=0)
    inward, outward = steps[:-1], steps[1:]
    same = np.sign(inward) == np.sign(outward)
    reach = np.sqrt(np.array(chain.aeff) * np.minimum(np.abs(inward), np.abs(outward)))
    upward = np.minimum(reach, np.array(chain.centre) + np.array(chain.half))
    downward = np.minimum(reach, np.array(chain.half) - np.array(chain.centre))
    speed = np.where(inward > 0, upward, -downward) * factor
    zeros = np.zeros((1, chain.n))
    return np.vstack([zeros, np.where(same, speed, 0.0), zeros])


def turning_accelerations(chain, factor):
    """
    Return the turning guess (N, n) of the via accelerations.

    Where a joint reverses at a via it turns there with v = 0 and acceleration
    :math:`f a_{eff}` toward its next waypoint; elsewhere 0.
    """
    steps = np.diff(chain.positions, axis=0)
    turning = np.sign(steps[:-1]) * np.sign(steps[1:]) < 0
    toward = np.sign(steps[1:]) * np.array(chain.aeff) * factor
    zeros = np.zeros((1, chain.n))
    return np.vstack([zeros, np.where(turning, toward, 0.0), zeros])


def candidate_guesses(chain):
    """Candidate via states [(velocities (N, n), accelerations (N, n) or None), ...]."""
    chain.stop_at_vias()
    chain.evaluate()
    candidates = []
    durations = list(chain.durations)
    for _ in range(HEURISTIC_ITERATIONS):
        guess = craig_velocities(chain.positions, durations)
        candidates.append((guess, None))
        chain.set_velocities(guess)
        chain.evaluate()
        durations = list(chain.durations)
    candidates += [(braking_velocities(chain, f), None) for f in BRAKING_FACTORS]
    turning = turning_accelerations(chain, TURNING_FACTOR)
    candidates += [(velocities, turning) for velocities, _ in list(candidates)]
    return candidates


def best_initial_guess(chain):
    """
    Set the chain to a short combination of the candidate guesses; returns its total (s).

    First the shortest whole candidate (resting at every via is one), then, via by via, the
    candidate state that shortens :math:`T_{i-1} + T_i` most: never longer than stopping.
    """
    candidates = candidate_guesses(chain)
    chain.stop_at_vias()
    best_total = chain.evaluate()
    best = chain.snapshot()
    for velocities, accelerations in candidates:
        chain.set_velocities(velocities, accelerations)
        total = chain.evaluate()
        if total < best_total:
            best_total, best = total, chain.snapshot()
    chain.restore(best)
    chain.evaluate()
    zeros = np.zeros(chain.n)
    for i in chain.free:
        local_best = chain.durations[i - 1] + chain.durations[i]
        keep = (list(chain.sv[i]), list(chain.sa[i]))
        for velocities, accelerations in candidates:
            chain.set_via(i, velocities[i], zeros if accelerations is None else accelerations[i])
            t_in, s_in = chain.segment(i - 1)
            t_out, s_out = chain.segment(i)
            if t_in + t_out < local_best:
                local_best = t_in + t_out
                keep = (list(chain.sv[i]), list(chain.sa[i]))
        chain.sv[i], chain.sa[i] = keep
        for j in range(chain.n):
            chain.apply(i, j)
        chain.commit(i - 1, *chain.segment(i - 1))
        chain.commit(i, *chain.segment(i))
    return chain.total()


# -- search ------------------------------------------------------------------------------------
def pattern_search(chain, deadline, first_steps=None):
    r"""
    Coordinate pattern search on the scaled via states (in place); returns the total (s).

    Each coordinate (:math:`\sigma_v` or :math:`\sigma_a` of one joint at one via) has
    its own step: doubled (up to 1) when a move helps, halved when neither direction does.
    Never lengthens the chain: every accepted move keeps :math:`T_{i-1} + T_i` or shortens it.
    Stops when every step is below MIN_STEP or ``time.perf_counter()`` passes ``deadline``.
    ``first_steps`` maps a via to its coordinates' first step (default INITIAL_STEP).
    """
    first_steps = first_steps or {}
    coordinates = [(i, j, table) for i in chain.free for j in range(chain.n)
                   for table in (chain.sv, chain.sa)]
    steps = [first_steps.get(i, INITIAL_STEP) for i, _, _ in coordinates]
    directions = [1.0] * len(coordinates)
    clock = time.perf_counter
    active = True
    while active:
        active = False
        for c, (i, j, table) in enumerate(coordinates):
            if steps[c] < MIN_STEP:
                continue
            active = True
            if clock() > deadline:
                return chain.total()
            before = chain.durations[i - 1] + chain.durations[i]
            slack = chain.independent[i - 1] + chain.independent[i]
            start = table[i][j]
            accepted = False
            for sign in (directions[c], -directions[c]):
                trial = min(1.0, max(-1.0, start + sign * steps[c]))
                if trial == start:
                    continue
                table[i][j] = trial
                chain.apply(i, j)
                if PRUNE and chain.cannot_shorten(i, j, before, slack):
                    continue
                t_in, s_in = chain.segment(i - 1)
                t_out, s_out = chain.segment(i)
                after = t_in + t_out
                if after < before or (after <= before and s_in + s_out < slack):
                    chain.commit(i - 1, t_in, s_in)
                    chain.commit(i, t_out, s_out)
                    directions[c] = sign
                    steps[c] = min(2 * steps[c], 1.0)
                    accepted = True
                    break
            if not accepted:
                table[i][j] = start
                chain.apply(i, j)
                steps[c] /= 2
    return chain.total()


def restarted_search(chain, deadline, restarts=RESTARTS, seed=RESTART_SEED):
    """
    Run an iterated local search: re-draw one via (cycling), search again, keep the shorter.

    The local search stalls where a via is a turning point (every joint reverses: v = 0 is
    a basin) or where two joints tie; re-drawing that via's scaled state uniformly in
    :math:`[-1, 1]^{2n}` lets it find another basin. Returns the best total (s); the chain is
    left in the best states. Stops at ``deadline``.
    """
    best_total, best = chain.total(), chain.snapshot()
    rng = np.random.default_rng(seed)
    for attempt in range(restarts):
        if time.perf_counter() > deadline:
            break
        via = chain.free[attempt % len(chain.free)]
        chain.sv[via] = rng.uniform(-1.0, 1.0, chain.n).tolist()
        chain.sa[via] = rng.uniform(-1.0, 1.0, chain.n).tolist()
        for j in range(chain.n):
            chain.apply(via, j)
        chain.evaluate()
        first_steps = {i: RESTART_STEPS[min(abs(i - via), 2)] for i in chain.free}
        total = pattern_search(chain, deadline, first_steps)
        if total < best_total:
            best_total, best = total, chain.snapshot()
        else:
            chain.restore(best)
            chain.evaluate()
    return best_total


def plan_ruckig_via(request, bounds, settings, *, optimise=True):
    """Chained ruckig through all waypoints (see the module docstring)."""
    started = time.perf_counter()
    if settings['synchronization'] == 'none':
        raise InvalidInputError(
            "options.synchronization 'none' cannot pass via points: the joints would reach "
            'a via at different times (use time or phase)'
        )
    budget = time_budget(request)
    settings = {k: v for k, v in settings.items() if k != 'minimum_duration'}
    chain = ViaChain(request, bounds, settings)
    times = request.times
    start_time = 0.0 if times is None else float(times[0])
    if optimise and chain.free:
        best_initial_guess(chain)
        pattern_search(chain, started + budget)
        restarted_search(chain, started + budget)
    else:
        chain.stop_at_vias()
    # Every via state lies strictly inside the limits, where ruckig keeps every segment
    # within them; plan() verifies the chained result exactly (check_limits).
    return chain.trajectory(start_time)
