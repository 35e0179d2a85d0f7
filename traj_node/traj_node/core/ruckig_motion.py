"""A ruckig trajectory played straight from its per-joint constant-jerk phases.

The online generator plans with ruckig at every retarget and stop, and what it streams is
ruckig's motion, not a core :class:`~.trajectory.Trajectory`: converting every plan into one
(the union of every joint's switch times, each joint's cubic re-expanded on every piece,
:func:`~.ruckig_convert.to_trajectory`) costs several times ruckig's own calculation, and a
servo client replaces the plan long before most of its pieces are played. A
:class:`RuckigMotion` keeps the phase table (:func:`~.ruckig_convert.phases_of`) and builds
only the piece being played, when the stream enters it; the exact Trajectory is converted
from the same table on first use of :attr:`RuckigMotion.trajectory` (publishing, limit checks).

A piece starts at the latest phase start :math:`s` of any joint not after the time asked; on
it joint ``j`` follows the phase it is in (start :math:`t_j`, state :math:`p, v, a`, jerk
:math:`j`), re-expanded about :math:`s` with :math:`d = s - t_j`:

.. math:: q(s + \\tau) = q_s + v_s \\tau + \\tfrac12 a_s \\tau^2 + \\tfrac16 j \\tau^3, \\quad
          a_s = a + j d, \\quad v_s = v + a d + \\tfrac12 j d^2, \\quad
          q_s = p + v d + \\tfrac12 a d^2 + \\tfrac16 j d^3

so a piece is the ``(4, 3n)`` matrix :math:`M` with
:math:`[q, \\dot q, \\ddot q](s + \\tau) = [1, \\tau, \\tau^2, \\tau^3] M`, the form the
generator's step multiplies. These are the coefficients the conversion computes for the same
piece (to rounding).
"""

import math

import numpy as np

from .ruckig_convert import (
    MERGE_TOLERANCE_S,
    ZERO_MOTION_DURATION_S,
    phases_of,
    trajectory_from_phases,
)
from .trajectory import Trajectory


# The piece matrix from [q_s, v_s, a_s, j, 0]: row r (the power tau^r) of the position,
# velocity and acceleration columns takes entries r, r + 1, r + 2, each divided by r!.
_ROWS = np.minimum(np.arange(4)[:, None] + np.arange(3)[None, :], 4)
_FACTORIALS = np.array([1.0, 1.0, 0.5, 1 / 6])[:, None, None]


def motion_end(duration, start_time):
    """The local end (s) of a motion of ruckig duration ``duration`` starting at
    ``start_time``: as :func:`~.ruckig_convert.to_trajectory` ends it (at least 1e-9 s, and
    two ulps of the absolute clock)."""
    end = max(duration, ZERO_MOTION_DURATION_S)
    return max(end, 2 * math.ulp(abs(start_time) + end))


class RuckigMotion:
    """One single-section ruckig trajectory from ``start_time`` (generator clock), read at
    once (the ruckig output object may be reused), optionally followed by a ``tail`` motion
    starting at its end (a jerk-limited stop after a target reached moving).

    :param ruckig_trajectory: ``ruckig.Trajectory`` just calculated.
    :param joint_names: the n joints, in column order.
    :param method: the method name of the converted Trajectory.
    :param start_time: where the motion's local time 0 lies, s.
    """

    def __init__(self, ruckig_trajectory, joint_names, *, method="ruckig", start_time=0.0):
        self.table, self.brakes, self.ruckig_duration = phases_of(ruckig_trajectory)
        self.joint_names = joint_names
        self.method = method
        self.start_time = float(start_time)
        self.own_end_time = self.start_time + motion_end(self.ruckig_duration, self.start_time)
        self.tail = None
        n = self.table.shape[1]
        self._joints = np.arange(n)
        # Per joint and phase, the start of the phase after it (inf after the tail).
        self._next_starts = np.concatenate([self.table[0, :, 1:], np.full((n, 1), np.inf)],
                                           axis=1)
        self._zeros = np.zeros(n)
        self._trajectory = None

    @property
    def end_time(self):
        return self.own_end_time if self.tail is None else self.tail.end_time

    @property
    def duration(self):
        return self.end_time - self.start_time

    def then(self, tail):
        """Follow this motion with ``tail`` (a RuckigMotion starting at :attr:`end_time`)."""
        if self.tail is not None:
            self.tail.then(tail)
        else:
            self.tail = tail
            self._trajectory = None
        return self

    @property
    def trajectory(self):
        """The exact core Trajectory of the motion (tail included), converted once."""
        if self._trajectory is None:
            own = trajectory_from_phases(self.table, self.brakes, self.ruckig_duration,
                                         self.joint_names, method=self.method,
                                         start_time=self.start_time)
            if self.tail is not None:
                own = Trajectory.concatenate([own, self.tail.trajectory], method=self.method)
            self._trajectory = own
        return self._trajectory

    def segment(self, time):
        """``(start, end, M)`` of the piece played at generator time ``time`` (clamped to the
        motion): its start and end (absolute s; ``end`` is inf for the last piece) and its
        ``(4, 3n)`` matrix (module docstring)."""
        if self.tail is not None and time >= self.own_end_time:
            return self.tail.segment(time)
        last = time >= self.own_end_time
        tau = min(time, self.own_end_time) - self.start_time
        table = self.table
        # The phase each joint is in: the last one started by tau (with the conversion's merge
        # tolerance, so a switch within it counts as passed); its starts are nondecreasing.
        k = (table[0] <= tau + MERGE_TOLERANCE_S).sum(axis=1) - 1
        t0, p, v, a, j = table[:, self._joints, k]
        start = t0.max()
        d = start - t0
        jd = j * d
        # [q_s, v_s, a_s, j, 0]; row r of the piece's matrix holds entries r .. r + 2 of it,
        # divided by r!.
        state = np.array([p + d * (v + d * (0.5 * a + jd * (1 / 6))), v + d * (a + 0.5 * jd),
                          a + jd, j, self._zeros])
        matrix = (state[_ROWS] * _FACTORIALS).reshape(4, -1)
        if last:
            end = math.inf
        else:
            end = self.start_time + float(self._next_starts[self._joints, k].min())
        return self.start_time + float(start), end, matrix

    def at_time(self, time):
        """``(p, v, a, j)`` (n,) each at generator time ``time`` (clamped to the motion)."""
        start, _, matrix = self.segment(time)
        tau = min(time, self.end_time) - start
        p, v, a = (np.array([1.0, tau, tau * tau, tau * tau * tau]) @ matrix).reshape(3, -1)
        n = len(p)
        return p, v, a, matrix[1, 2 * n:].copy()
