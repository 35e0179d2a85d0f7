r"""
The trajectory type every method returns: piecewise polynomials per joint.

A trajectory of ``n`` joints over ``K`` segments is the break times ``t_0 < t_1 < ... < t_K``
and one polynomial per segment and joint in the local time :math:`\tau = t - t_k`:

.. math:: q_j(t) = \sum_{i=0}^{d} c_{k,j,i} \, \tau^i, \quad t_k \le t \le t_{k+1}

``coefficients`` has shape ``(K, n, d + 1)``, ascending powers. Sampling is a pure function of
the times passed in (the caller owns the clock), vectorised over times and joints:

- before ``t_0`` it returns the start state (position, velocity, acceleration at ``t_0``),
- exactly on a break it returns the later segment's value (equal to the earlier one's at a
  continuous join),
- after ``t_K`` it returns the final state,
- outside ``[t_0, t_K]`` the jerk is zero.
"""

from bisect import bisect_right
import math

import numpy as np

from .errors import InvalidInputError
from .state import State
from .validation import finite_array, increasing_times, joint_names_list


class Sample(State):
    """
    The T states of a trajectory at the times ``t`` (T,): a :class:`State` of (T, n) arrays.

    ``jerks`` (T, n) is computed on first access when the sampler left it to a
    ``jerk_source`` (a callable returning the array): most callers never read it. The fields
    are read-only.
    """

    __slots__ = ('t', '_jerks', '_jerk_source')  # the State's fields are its own

    def __init__(self, t, positions, velocities, accelerations, jerks=None, *,
                 jerk_source=None):
        if jerks is None and jerk_source is None:
            raise TypeError('Sample needs jerks or a jerk_source')
        setter = object.__setattr__
        setter(self, 't', t)
        setter(self, 'positions', positions)
        setter(self, 'velocities', velocities)
        setter(self, 'accelerations', accelerations)
        setter(self, '_jerks', jerks)
        setter(self, '_jerk_source', jerk_source)

    @property
    def jerks(self):
        """Return the (T, n) jerks, computed once, on first access when deferred."""
        if self._jerks is None:
            object.__setattr__(self, '_jerks', self._jerk_source())
            object.__setattr__(self, '_jerk_source', None)
        return self._jerks

    def __setattr__(self, name, value):
        raise AttributeError(f'Sample is read-only: cannot set {name!r}')

    def __repr__(self):
        return (f'Sample(T={len(self.t)}, n_joints='
                f'{self.positions.shape[1] if self.positions.ndim == 2 else 0})')


def derivative_coefficients(coefficients, order=1):
    """Coefficients (ascending powers, last axis) of the ``order``-th derivative, same shape."""
    c = np.asarray(coefficients, dtype=float)
    degree = c.shape[-1] - 1
    for _ in range(order):
        powers = np.arange(1, degree + 1, dtype=float)
        c = np.concatenate([c[..., 1:] * powers, np.zeros(c.shape[:-1] + (1,))], axis=-1)
    return c


def polyval_ascending(coefficients, tau):
    """
    Evaluate ascending-power polynomials by Horner's rule.

    ``coefficients``: (T, n, d + 1); ``tau``: (T,) → (T, n).
    """
    result = coefficients[..., -1].copy()
    tau_column = tau[:, None]
    for i in range(coefficients.shape[-1] - 2, -1, -1):
        result *= tau_column
        result += coefficients[..., i]
    return result


def falling_factorials(degree, order):
    r"""
    (degree + 1 - order,) factors :math:`(i + r)! / i!` of the ``order``-th derivative.

    .. math:: \frac{d^r}{d\tau^r} \sum_i c_i \tau^i = \sum_i \frac{(i + r)!}{i!}
              c_{i + r} \tau^i
    """
    factors = np.ones(degree + 1 - order)
    for step in range(1, order + 1):
        factors *= np.arange(step, degree + 1 - order + step)
    return factors


_OPERATORS = {}


# Up to this many segments, a single instant builds (and caches) every segment's table.
SMALL_TABLE_SEGMENTS = 256
# The cached tables that depend on the coefficients alone (not on the breaks): a shifted copy
# of a trajectory keeps them.
_COEFFICIENT_TABLES = ('derivatives', 'pva', 'jerk', 'state')


def _derivative_operator(degree, orders):
    """
    Return the matrix taking ascending coefficients to :func:`derivative_table` rows.

    (d + 1, (d + 1) m) matrix taking ascending coefficients to :func:`derivative_table`
    rows: entry (i + r, i * m + s) is :math:`(i + r)! / i!` for order r = orders[s].
    """
    key = (degree, orders)
    found = _OPERATORS.get(key)
    if found is None:
        width, m = degree + 1, len(orders)
        found = np.zeros((width, width * m))
        for slot, order in enumerate(orders):
            if order > degree:
                continue  # that derivative is zero
            for i, factor in enumerate(falling_factorials(degree, order)):
                found[i + order, i * m + slot] = factor
        _OPERATORS[key] = found
    return found


def derivative_table(coefficients, orders):
    r"""
    Per segment, the matrix that maps local-time powers to the derivatives ``orders``.

    ``coefficients``: (K, n, d + 1) ascending; ``orders``: a tuple of derivative orders.
    Returns the C-contiguous (K, d + 1, m n) array ``M`` (m = len(orders)) with
    :math:`M_{k, i, s n + j}` the coefficient of :math:`\tau^i` in the ``orders[s]``-th
    derivative of joint j on segment k, so that the row of powers
    :math:`(1, \tau, \dots, \tau^d)` times :math:`M_k` is every joint's derivatives
    side by side: one matrix product per segment instead of a Horner loop per derivative.
    Each entry is one coefficient times its integer factor (the operator's other entries
    are zeros), so the table is exact to one rounding.
    """
    segments, n, width = coefficients.shape
    m = len(orders)
    operator = _derivative_operator(width - 1, orders)
    if segments <= 8:
        # Few segments: per segment the operator's transpose times the (d + 1, n)
        # coefficients gives the table's rows (i, s) directly, contiguous.
        table = np.matmul(operator.T, coefficients.transpose(0, 2, 1))
        return table.reshape(segments, width, m * n)
    rows = coefficients.reshape(segments * n, width) @ operator
    # rows[k n + j, i m + s] -> table[k, i, s n + j]
    table = rows.reshape(segments, n, width, m).transpose(0, 2, 3, 1)
    return np.ascontiguousarray(table).reshape(segments, width, m * n)


def power_rows(tau, degree):
    r"""(T, degree + 1) rows :math:`(1, \tau, \tau^2, \dots)` of the local times (T,)."""
    powers = np.empty((len(tau), degree + 1))
    powers[:, 0] = 1.0
    if degree >= 1:
        powers[:, 1] = tau
        for i in range(2, degree + 1):
            np.multiply(powers[:, i - 1], tau, out=powers[:, i])
    return powers


def power_columns(tau, degree, origin=0.0):
    """
    (degree + 1, T) powers of the local times ``tau - origin`` (T,), one row per power.

    The transposed layout of :func:`power_rows`: each power is one contiguous product.
    """
    powers = np.empty((degree + 1, len(tau)))
    powers[0] = 1.0
    if degree >= 1:
        local = np.subtract(tau, origin, out=powers[1])
        for i in range(2, degree + 1):
            np.multiply(powers[i - 1], local, out=powers[i])
    return powers


# Sorted times falling in at most this many segments: one matrix product per segment that
# holds samples. More (or unsorted times): the samples are grouped into padded blocks, one
# batched product over all of them (a Python loop costs ~1.5 µs per segment). Measured over
# 1000 times, the loop wins up to ~18 occupied segments for quintics, fewer than 28 for
# cubics, and beyond 21 for quadratics (whose products cost least).
LOOP_SEGMENTS = 16
LOOP_SEGMENTS_QUADRATIC = 24
# Pieces of degree <= 2 over more segments than this: each sample's coefficients are gathered
# (T, n, d + 1) and evaluated by Horner's rule, cheaper than a derivative-table product per
# segment or padded blocks (the table has 3n columns per power; the coefficients n), e.g. the
# union of per-joint blend breaks of lspb_via.
GATHER_SEGMENTS = 24


def _low_degree_pva(coefficients, segment, tau):
    """
    Return positions, velocities, accelerations (T, n) of pieces of degree <= 2.

    ``coefficients`` (K, n, d + 1) ascending, ``segment`` (T,) each sample's piece and
    ``tau`` (T,) its local time. Exactly the Horner evaluation of each derivative.
    """
    c = coefficients[segment]
    degree = c.shape[-1] - 1
    tau = tau[:, None]
    if degree == 0:
        zeros = np.zeros(c.shape[:2])
        return c[..., 0], zeros, zeros.copy()
    c1 = c[..., 1]
    if degree == 1:
        return c[..., 0] + tau * c1, c1, np.zeros(c.shape[:2])
    c2 = c[..., 2]
    return c[..., 0] + tau * (c1 + tau * c2), c1 + (2.0 * tau) * c2, 2.0 * c2


class _Layout:
    """
    Where the sample times fall, to evaluate any derivative table at them.

    Built once per :meth:`Trajectory.sample` call and kept for the deferred jerk. Three ways:
    one segment (a single product), sorted times in few segments (a product per occupied
    segment's slice: many short segments, such as a blend's, may hold none), both on the
    (d + 1, T) powers of :func:`power_columns` and giving the values
    transposed, (m n, T); or samples scattered into blocks of ``width`` rows per segment (a
    segment with more samples gets several blocks): the block powers (B, width, d + 1) times
    the blocks' tables (B, d + 1, m n) in one batched product, then each sample's row is
    gathered back. :meth:`evaluate` returns (T, m n) either way (a transposed view for the
    first two).
    """

    __slots__ = ('powers', 'bounds', 'flat', 'block_segment', 'width', 'segment', 'count')

    def __init__(self, breaks, inner, clamped, degree, is_sorted):
        self.bounds = self.flat = self.block_segment = self.segment = None
        segments = len(breaks) - 1
        count = self.count = len(clamped)
        if segments == 1:
            self.powers = power_columns(clamped, degree, breaks[0])
            return
        edges = np.empty(segments + 1, dtype=np.intp)  # segment k's samples: edges[k:k + 2]
        edges[0], edges[-1] = 0, count
        if is_sorted:
            # Sorted: where each break falls among the times (K - 1 searches, not T), then
            # the runs: the same segment index as searching each time among the breaks (a
            # time on a break starts the later segment's run).
            edges[1:-1] = np.searchsorted(clamped, inner, side='left')
            counts = edges[1:] - edges[:-1]
            segment = np.repeat(np.arange(segments), counts)
        else:
            segment = np.searchsorted(inner, clamped, side='right')
            counts = np.bincount(segment, minlength=segments)
            np.cumsum(counts[:-1], out=edges[1:-1])
        self.segment = segment
        tau = clamped - breaks[segment]
        if is_sorted:
            filled = np.flatnonzero(counts)
            if len(filled) <= (LOOP_SEGMENTS_QUADRATIC if degree <= 2 else LOOP_SEGMENTS):
                self.powers = power_columns(tau, degree)
                # (segment, first sample, past its last) per segment holding samples.
                self.bounds = list(zip(filled.tolist(), edges[filled].tolist(),
                                       edges[filled + 1].tolist()))
                return
        starts = edges[:-1]
        occupied = np.count_nonzero(counts)
        # Blocks as wide as the fullest segment unless that wastes more than ~3 rows per
        # sample; then the mean occupancy (skewed sampling: several blocks per segment).
        width = int(counts.max())
        if width * occupied > 3 * count + 64:
            width = max(1, -(-count // occupied))
        blocks = -(-counts // width)
        first_block = np.cumsum(blocks) - blocks
        if is_sorted:
            rank = np.arange(count)
        else:
            # A stable sort of small integers is a radix sort (several times faster).
            keys = segment.astype(np.int16) if segments < 32768 else segment
            order = np.argsort(keys, kind='stable')
            rank = np.empty(count, dtype=np.intp)
            rank[order] = np.arange(count)
        # Sample i is row (rank_i - starts[s]) of its segment s's run, i.e. flat row
        # first_block[s] * width + rank_i - starts[s] of the padded blocks.
        self.flat = rank + (first_block * width - starts)[segment]
        total = int(blocks.sum())
        padded = np.zeros(total * width)
        padded[self.flat] = tau
        self.powers = power_rows(padded, degree).reshape(total, width, degree + 1)
        self.width = width
        # Block b belongs to segment block_segment[b]; None: block k is segment k's only one.
        self.block_segment = (None if (blocks == 1).all()
                              else np.repeat(np.arange(segments), blocks))

    def constant(self, rows):
        """(T, m) values of a piecewise-constant quantity, ``rows`` (K, m) per segment."""
        if self.segment is None:
            return np.repeat(rows[:1], self.count, axis=0)
        return rows[self.segment]

    def evaluate(self, table):
        """(T, m n) values of the derivative table (K, d + 1, m n) at the sample times."""
        if self.flat is not None:
            blocks = table if self.block_segment is None else table[self.block_segment]
            values = np.matmul(self.powers, blocks)
            return np.take(values.reshape(-1, table.shape[-1]), self.flat, axis=0)
        if self.bounds is None:
            return (table[0].T @ self.powers).T
        values = np.empty((table.shape[-1], self.powers.shape[1]))
        powers = self.powers
        for k, low, high in self.bounds:
            np.matmul(table[k].T, powers[:, low:high], out=values[:, low:high])
        return values.T


def hold_times(value, joint_names, field='limits_hold_from'):
    """``value`` as a read-only (n,) array of finite times (a scalar is broadcast), or None."""
    if value is None:
        return None
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{field} must be a time or one time per joint (s), '
                                f'got {value!r}') from None
    if array.ndim == 0:
        array = np.full(len(joint_names), float(array))
    if array.shape != (len(joint_names),):
        raise InvalidInputError(
            f'{field} has shape {array.shape}: expected a scalar or ({len(joint_names)},), '
            f'one time per joint of {list(joint_names)}'
        )
    bad = ~np.isfinite(array)
    if bad.any():
        j = int(np.argmax(bad))
        raise InvalidInputError(
            f"{field} of joint '{joint_names[j]}' is {array[j]}: must be a finite time (s)"
        )
    array.flags.writeable = False  # a copy, read-only: set a new value to change it
    return array


class Trajectory:
    """
    Piecewise-polynomial joint trajectory (see the module docstring for the contract).

    :param breaks: (K + 1,) strictly increasing segment boundary times, s.
    :param coefficients: (K, n, d + 1) ascending-power coefficients in local time.
    :param joint_names: the ``n`` joint names, in column order.
    :param method: the planner method that made it (informative).
    :param waypoint_times: the times at which the waypoints are passed, when they differ from
        the breaks (e.g. ruckig adds breaks at every jerk switch); defaults to the breaks.
    :param limits_hold_from: per joint, the absolute time (s; a break) from which that joint's
        kinematic limits apply, when it starts beyond them (ruckig first brakes the joint back
        into its limits); (n,) or a scalar for every joint; None: every joint from the start.
        Stored as a read-only (n,) float array or None; carried through shifting, scaling and
        concatenation.
    """

    def __init__(self, breaks, coefficients, joint_names, *, method='', waypoint_times=None,
                 limits_hold_from=None):
        self.joint_names = joint_names_list(joint_names)
        self.breaks = increasing_times(breaks, 'breaks')
        coefficients = finite_array(coefficients, 'coefficients', ndim=3)
        if coefficients.shape[:2] != (len(self.breaks) - 1, len(self.joint_names)):
            raise InvalidInputError(
                f'coefficients must have shape ({len(self.breaks) - 1}, {len(self.joint_names)}, '
                f'degree + 1) for {len(self.breaks)} breaks and {len(self.joint_names)} joints, '
                f'got {coefficients.shape}'
            )
        self.coefficients = coefficients
        self.method = method
        self.waypoint_times = (
            self.breaks.copy() if waypoint_times is None else np.asarray(waypoint_times, float)
        )
        self.limits_hold_from = limits_hold_from
        self._cache = {}

    @classmethod
    def _from_checked(cls, breaks, coefficients, joint_names, *, method='',
                      waypoint_times=None, limits_hold_from=None):
        """
        Build a Trajectory of parts a planner built from an already validated request.

        ``breaks`` a finite float array and ``joint_names`` a checked list (both from the
        request): the name checks are skipped. The coefficients and the order of the breaks
        come from the planner's arithmetic (a stretched timing can merge two breaks), so
        they are still checked, in three array operations; on a failure the full
        constructor raises its usual error.
        """
        if not (coefficients.ndim == 3
                and coefficients.shape[:2] == (len(breaks) - 1, len(joint_names))
                and np.isfinite(coefficients).all() and (breaks[1:] > breaks[:-1]).all()):
            # The full checks, for their message (or scaled times that merged two breaks).
            return cls(breaks, coefficients, joint_names, method=method,
                       waypoint_times=waypoint_times, limits_hold_from=limits_hold_from)
        return cls._assembled(breaks, coefficients, joint_names, method, waypoint_times,
                              limits_hold_from)

    @classmethod
    def _assembled(cls, breaks, coefficients, joint_names, method, waypoint_times,
                   limits_hold_from):
        """
        Return a Trajectory of parts already checked, as they are (no copies, no cache).

        ``limits_hold_from`` may still be any form the constructor takes: a fresh finite
        (n,) float array is kept (made read-only), anything else goes through its check.
        """
        if limits_hold_from is not None and not (
                type(limits_hold_from) is np.ndarray and limits_hold_from.dtype == float
                and limits_hold_from.shape == (len(joint_names),)
                and np.isfinite(limits_hold_from).all()):
            # Not a planner's own fresh (n,) times (kept, read-only like any other): checked.
            limits_hold_from = hold_times(limits_hold_from, joint_names)
        return cls._of_parts(breaks, coefficients, joint_names, method,
                             breaks.copy() if waypoint_times is None else waypoint_times,
                             limits_hold_from)

    @classmethod
    def _of_parts(cls, breaks, coefficients, joint_names, method, waypoint_times,
                  limits_hold_from):
        """
        Return a Trajectory of parts whose validity their construction guarantees.

        For a converter that builds strictly increasing float ``breaks``, finite ``(K, n,
        d + 1)`` coefficients, the ``waypoint_times`` array and finite ``(n,)`` float
        ``limits_hold_from`` that nothing else changes (or None) from a checked request,
        and says so: nothing is checked or copied, the hold times are made read-only. (The
        ruckig method builds its plans so: :meth:`_assembled`'s check of the hold times
        alone would cost it microseconds a plan.)
        """
        self = cls.__new__(cls)
        self.joint_names = joint_names
        self.breaks = breaks
        self.coefficients = coefficients
        self.method = method
        self.waypoint_times = waypoint_times
        if limits_hold_from is not None:
            limits_hold_from.flags.writeable = False
        self._limits_hold_from = limits_hold_from
        self._cache = {}
        return self

    def __getstate__(self):
        """
        Return the state to pickle: without the cached derivative tables.

        The tables are derived data, rebuilt on first use. A checked and sampled plan carries
        several times its own size in them, which a plan handed from a worker process would
        otherwise copy and unpickle.
        """
        state = self.__dict__.copy()
        state['_cache'] = {}
        return state

    # -- cached derivative tables (built on first use) --------------------------------------
    @property
    def _derivatives(self):
        """Coefficients (K, n, d + 1) of the derivatives of order 0..3 (the limit checks)."""
        found = self._cache.get('derivatives')
        if found is None:
            c = self.coefficients
            found = self._cache['derivatives'] = [c] + [
                derivative_coefficients(c, order) for order in (1, 2, 3)]
        return found

    def _table(self, name):
        """
        Return the cached :func:`derivative_table` ``name``.

        ``name`` is "pva" (orders 0, 1, 2), "jerk" (3) or "state" (0 to 3, for :meth:`at_time`).
        """
        found = self._cache.get(name)
        if found is None:
            orders = {'pva': (0, 1, 2), 'jerk': (3,), 'state': (0, 1, 2, 3)}[name]
            found = self._cache[name] = derivative_table(self.coefficients, orders)
        return found

    def _state_table(self, segment):
        """
        Return the "state" table of one segment (d + 1, 4 n).

        It comes from the cached table of every segment when there are few, else is built
        for that segment alone, so that one instant of a long plan (a start or end check, a
        look-ahead) costs O(1), not O(K).
        """
        if 'state' in self._cache or len(self.breaks) <= SMALL_TABLE_SEGMENTS + 1:
            return self._table('state')[segment]
        return derivative_table(self.coefficients[segment:segment + 1], (0, 1, 2, 3))[0]

    def _inner_breaks(self):
        """Return the interior breaks (K - 1,), contiguous (the vectorised segment search)."""
        found = self._cache.get('inner')
        if found is None:
            found = self._cache['inner'] = np.ascontiguousarray(self.breaks[1:-1])
        return found

    def _break_list(self):
        """
        Return the breaks for the scalar segment search.

        A list of floats (cached) up to :data:`SMALL_TABLE_SEGMENTS` segments, where indexing
        a list is fastest; beyond, the array itself: the list of a long plan's breaks costs
        milliseconds to build (an instant of it is asked for under the lock the stream needs),
        a bisection of the array microseconds.
        """
        if len(self.breaks) > SMALL_TABLE_SEGMENTS + 1:
            return self.breaks
        found = self._cache.get('break_list')
        if found is None:
            found = self._cache['break_list'] = self.breaks.tolist()
        return found

    # -- where the limits apply -------------------------------------------------------------
    @property
    def limits_hold_from(self):
        """(n,) absolute times from which each joint's limits are checked, or None (all)."""
        return self._limits_hold_from

    @limits_hold_from.setter
    def limits_hold_from(self, value):
        self._limits_hold_from = hold_times(value, self.joint_names)
        cache = getattr(self, '_cache', None)
        if cache is not None:
            cache.pop('violations', None)  # the checked segments change

    # -- shape and timing ------------------------------------------------------------------
    @property
    def n_joints(self):
        return len(self.joint_names)

    @property
    def start_time(self):
        return float(self.breaks[0])

    @property
    def end_time(self):
        return float(self.breaks[-1])

    @property
    def duration(self):
        return float(self.breaks[-1] - self.breaks[0])

    @property
    def knot_times(self):
        """Return the segment boundaries (all breaks)."""
        return self.breaks.copy()

    @property
    def degree(self):
        return self.coefficients.shape[-1] - 1

    # -- sampling --------------------------------------------------------------------------
    def sample(self, times):
        """
        Positions, velocities, accelerations and jerks at ``times`` ((T,) or scalar).

        Returns a :class:`Sample` whose arrays are ``(T, n_joints)``; the jerks are computed
        when first read. Per segment k the samples' rows of local-time powers multiply the
        cached table of :func:`derivative_table` (one matrix product per segment for sorted
        times over few segments, one batched product otherwise); pieces of degree <= 2 over
        many segments gather each sample's coefficients instead (:func:`_low_degree_pva`).
        :func:`sample_reference` is the plain per-derivative Horner evaluation it equals to
        rounding.
        """
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if t.ndim != 1:
            raise InvalidInputError(f'times must be a scalar or 1-D, got shape {t.shape}')
        breaks = self.breaks
        n = len(self.joint_names)
        if len(t) == 0:
            empty = np.zeros((0, n))
            return Sample(t, empty, empty.copy(), empty.copy(), empty.copy())
        # The extremes tell both whether every time is finite (a NaN or inf makes one of
        # them non-finite) and whether any needs clamping.
        lowest, highest = float(t.min()), float(t.max())
        if lowest - lowest != 0.0 or highest - highest != 0.0:
            raise InvalidInputError('times must be finite (no NaN or inf)')
        break_list = self._break_list()
        start, end = break_list[0], break_list[-1]
        single = len(break_list) == 2
        # (np.minimum/np.maximum: the same as np.clip for finite times, without its wrapper.)
        clamped = (t if start <= lowest and highest <= end
                   else np.minimum(np.maximum(t, start), end))
        degree = self.coefficients.shape[-1] - 1
        if degree <= 2 and len(break_list) - 1 > GATHER_SEGMENTS:
            segment = np.searchsorted(self._inner_breaks(), clamped, side='right')
            positions, velocities, accelerations = _low_degree_pva(
                self.coefficients, segment, clamped - breaks[segment])
            return Sample(t, positions, velocities, accelerations,
                          jerk_source=lambda: np.zeros((len(t), n)))
        # Sorted times over several segments take the cheapest layout (one run per segment).
        is_sorted = single or len(t) < 2 or bool((t[1:] >= t[:-1]).all())
        layout = _Layout(breaks, None if single else self._inner_breaks(), clamped, degree,
                         is_sorted)
        values = layout.evaluate(self._table('pva'))

        def jerks():
            degree = self.coefficients.shape[-1] - 1
            if degree < 3:
                return np.zeros((len(t), n))
            table = self._table('jerk')
            # A cubic's jerk is constant per segment: a gather, not a product.
            jerk = layout.constant(table[:, 0]) if degree == 3 else layout.evaluate(table)
            # Outside [t_0, t_K] the state is held: zero jerk there.
            jerk[(t < start) | (t > end)] = 0.0
            return jerk

        return Sample(t, values[:, :n], values[:, n:2 * n], values[:, 2 * n:],
                      jerk_source=jerks)

    def at_time(self, t):
        """
        ``(position, velocity, acceleration, jerk)`` at scalar ``t``, each of shape (n,).

        The powers of the local time times the segment's cached table (positions,
        velocities, accelerations and jerks side by side): one small product.
        """
        t = float(t)
        if t - t != 0.0:  # NaN or inf
            raise InvalidInputError('times must be finite (no NaN or inf)')
        breaks = self._break_list()
        last = len(breaks) - 2
        outside = False
        if t <= breaks[0]:
            segment, tau, outside = 0, 0.0, t < breaks[0]
        elif t >= breaks[-1]:
            segment, tau, outside = last, breaks[-1] - breaks[last], t > breaks[-1]
        else:
            segment = bisect_right(breaks, t) - 1
            tau = t - breaks[segment]
        powers = [1.0]
        for _ in range(self.coefficients.shape[-1] - 1):
            powers.append(powers[-1] * tau)
        row = np.dot(powers, self._state_table(segment))
        n = len(self.joint_names)
        if outside:
            row[3 * n:] = 0.0
        return row[:n], row[n:2 * n], row[2 * n:3 * n], row[3 * n:]

    def __call__(self, times):
        """Positions only: (T, n) for an array, (n,) for a scalar."""
        positions = self.sample(times).positions
        return positions[0] if np.ndim(times) == 0 else positions

    def sample_uniform(self, dt):
        """Sample every ``dt`` seconds from start to end, the end time always included."""
        dt = float(dt)
        if not np.isfinite(dt) or dt <= 0:
            raise InvalidInputError(f'dt is {dt}: must be a finite number > 0')
        count = int(np.floor(self.duration / dt + 1e-9))
        if count > 10_000_000:
            raise InvalidInputError(
                f'dt = {dt} over {self.duration} s gives {count} samples: at most 10000000'
            )
        t = self.start_time + dt * np.arange(count + 1)
        if self.end_time - t[-1] > 1e-9 * max(1.0, self.duration):
            t = np.append(t, self.end_time)
        else:
            t[-1] = self.end_time
        return self.sample(t)

    # -- transformations -------------------------------------------------------------------
    def time_scaled(self, factor):
        """
        Return the same path slowed down by ``factor`` (> 0): ``q'(t0 + s) = q(t0 + s / factor)``.

        Velocities scale by 1/factor, accelerations by 1/factor², jerks by 1/factor³.
        """
        factor = float(factor)
        if not np.isfinite(factor) or factor <= 0:
            raise InvalidInputError(f'time scale factor is {factor}: must be a finite number > 0')
        powers = factor ** -np.arange(self.degree + 1, dtype=float)
        breaks = self.breaks[0] + (self.breaks - self.breaks[0]) * factor
        waypoint_times = self.breaks[0] + (self.waypoint_times - self.breaks[0]) * factor
        hold_from = (None if self.limits_hold_from is None
                     else self.breaks[0] + (self.limits_hold_from - self.breaks[0]) * factor)
        scaled = Trajectory(
            breaks, self.coefficients * powers, self.joint_names,
            method=self.method, waypoint_times=waypoint_times, limits_hold_from=hold_from,
        )
        # The critical points of the derivatives (kept by the limit check) scale with the
        # time: q' has them at factor times q's, in local time too.
        for key, (rows, taus) in self._critical_points():
            scaled._cache[key] = (rows, taus * factor)
        return scaled

    def _critical_points(self):
        """Return the cached ``(key, (rows, taus))`` of the limit check's critical points."""
        return [(key, value) for key, value in self._cache.items()
                if isinstance(key, tuple) and key[0] == 'critical']

    def shifted(self, offset):
        """
        Return the same trajectory starting ``offset`` seconds later.

        The coefficients, already checked, are shared with this trajectory (it never changes
        them), and so are the derivative tables cached from them: shifting costs the breaks
        alone. The node shifts every plan onto its clock under the lock the stream needs, and
        checking a long plan's coefficients again (tens of megabytes) took 10-20 ms there.
        """
        offset = float(offset)
        breaks = self.breaks + offset
        hold = None if self.limits_hold_from is None else self.limits_hold_from + offset
        if not (math.isfinite(breaks[0]) and math.isfinite(breaks[-1])
                and (breaks[1:] > breaks[:-1]).all()):
            # A non-finite offset, or one so large that rounding merges two breaks: the full
            # constructor says which.
            return Trajectory(breaks, self.coefficients, self.joint_names, method=self.method,
                              waypoint_times=self.waypoint_times + offset,
                              limits_hold_from=hold)
        shifted = Trajectory._assembled(breaks, self.coefficients, self.joint_names,
                                        self.method, self.waypoint_times + offset, hold)
        # The tables of the coefficients, and the critical points of the limit check (in
        # local time): all unchanged by a shift.
        shifted._cache = {key: self._cache[key] for key in _COEFFICIENT_TABLES
                          if key in self._cache}
        shifted._cache.update(self._critical_points())
        return shifted

    @staticmethod
    def concatenate(parts, *, method=None):
        """
        Join trajectories end to start (each part's start time must equal the previous end).

        Parts may have different degrees (lower ones are zero-padded) but the same joints.
        Only the first part may start beyond the limits: its ``limits_hold_from`` is kept.
        """
        parts = list(parts)
        if not parts:
            raise InvalidInputError('concatenate needs at least one trajectory')
        names = parts[0].joint_names
        degree = max(p.degree for p in parts)
        breaks = [parts[0].breaks]
        coefficients = []
        waypoints = [parts[0].waypoint_times]
        for k, part in enumerate(parts):
            if part.joint_names != names:
                raise InvalidInputError(
                    f'part {k} has joints {part.joint_names}, expected {names}'
                )
            if k > 0:
                gap = part.start_time - parts[k - 1].end_time
                if abs(gap) > 1e-9 * max(1.0, abs(part.start_time)):
                    raise InvalidInputError(
                        f'part {k} starts at {part.start_time} s, not where part {k - 1} ends '
                        f'({parts[k - 1].end_time} s)'
                    )
                breaks.append(part.breaks[1:] - gap)
                waypoints.append(part.waypoint_times[1:] - gap)
            pad = degree - part.degree
            coefficients.append(np.pad(part.coefficients, ((0, 0), (0, 0), (0, pad))))
        return Trajectory(
            np.concatenate(breaks), np.concatenate(coefficients), names,
            method=parts[0].method if method is None else method,
            waypoint_times=np.concatenate(waypoints),
            limits_hold_from=parts[0].limits_hold_from,
        )

    @classmethod
    def from_hermite(cls, times, positions, velocities, accelerations, jerks=None, *,
                     joint_names, method=''):
        """
        Piecewise cubic (or quintic with accelerations) through sampled states.

        With ``accelerations`` None: cubic Hermite segments matching position and velocity at
        both ends of each interval (C1). With accelerations: quintic segments matching position,
        velocity and acceleration at both ends (C2). Arrays are (N, n), ``times`` (N,).
        """
        from .polynomials import hermite_coefficients  # local: polynomials imports this module

        times = increasing_times(times, 'times')
        n = len(joint_names)
        p = finite_array(positions, 'positions', shape=(len(times), n))
        v = finite_array(velocities, 'velocities', shape=(len(times), n))
        a = None if accelerations is None else finite_array(
            accelerations, 'accelerations', shape=(len(times), n))
        h = np.diff(times)[:, None]
        if a is None:
            coefficients = hermite_coefficients(h, p[:-1], v[:-1], p[1:], v[1:])
        else:
            coefficients = hermite_coefficients(h, p[:-1], v[:-1], p[1:], v[1:], a[:-1], a[1:])
        return cls(times, coefficients, joint_names, method=method)

    def __repr__(self):
        return (
            f'Trajectory(method={self.method!r}, joints={self.joint_names}, '
            f'duration={self.duration:.6g} s, segments={len(self.breaks) - 1}, '
            f'degree={self.degree})'
        )


def sample_reference(trajectory, times):
    """
    Return the plain evaluation :meth:`Trajectory.sample` is checked against (tests only).

    Per derivative, the segment coefficients are gathered per sample time and evaluated by
    Horner's rule (:func:`polyval_ascending`): simple, and slower by the gathers of
    (T, n, d + 1) arrays. Same contract as :meth:`Trajectory.sample`, jerks computed at once.
    """
    t = np.atleast_1d(np.asarray(times, dtype=float))
    if t.ndim != 1:
        raise InvalidInputError(f'times must be a scalar or 1-D, got shape {t.shape}')
    if not np.isfinite(t).all():
        raise InvalidInputError('times must be finite (no NaN or inf)')
    breaks = trajectory.breaks
    clamped = np.clip(t, breaks[0], breaks[-1])
    segment = np.clip(np.searchsorted(breaks, clamped, side='right') - 1, 0, len(breaks) - 2)
    tau = clamped - breaks[segment]
    values = [polyval_ascending(c[segment], tau)
              for c in derivative_coefficients_all(trajectory.coefficients)]
    outside = (t < breaks[0]) | (t > breaks[-1])
    values[3][outside] = 0.0
    return Sample(t, *values)


def derivative_coefficients_all(coefficients):
    """Return the coefficients of orders 0..3 (see :func:`derivative_coefficients`)."""
    return [coefficients] + [derivative_coefficients(coefficients, order) for order in (1, 2, 3)]
