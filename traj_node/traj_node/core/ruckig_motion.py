"""
A ruckig trajectory played as ruckig computed it, converted to a core Trajectory on demand.

The online generator plans with ruckig at every retarget and stop, and what it streams is
ruckig's motion: each setpoint is ruckig's own ``Trajectory.at_time`` (one call into its C++
core, a few microseconds). Converting every plan into a core
:class:`~.trajectory.Trajectory` (reading every joint's phases through the binding, the union
of their switch times, each joint's cubic re-expanded on every piece:
:func:`~.ruckig_convert.to_trajectory`) costs several times ruckig's calculation, and a servo
client replaces the plan long before it is played out. A :class:`RuckigMotion` owns the ruckig
output it was calculated into and converts it, exactly, only when its :attr:`trajectory` is
asked for (publishing, limit checks); the tests pin the stream to that conversion.
"""

import math

import numpy as np

from .ruckig_convert import to_trajectory, ZERO_MOTION_DURATION_S
from .trajectory import Trajectory


def motion_end(duration, start_time):
    """
    Return the local end (s) of a motion of ruckig duration ``duration``.

    The local end (s) of a motion of ruckig duration ``duration`` starting at
    ``start_time``: as :func:`~.ruckig_convert.to_trajectory` ends it (at least 1e-9 s, and
    two ulps of the absolute clock).
    """
    end = max(duration, ZERO_MOTION_DURATION_S)
    return max(end, 2 * math.ulp(abs(start_time) + end))


class RuckigMotion:
    """
    One single-section ruckig trajectory from ``start_time`` (generator clock).

    It is optionally followed by a ``tail`` motion starting at its end (a jerk-limited stop
    after a target reached moving).

    :param ruckig_trajectory: the ``ruckig.Trajectory`` it was calculated into; the motion
        keeps it (it must not be reused for another calculation).
    :param joint_names: the n joints, in column order.
    :param method: the method name of the converted Trajectory.
    :param start_time: where the motion's local time 0 lies, s.
    """

    def __init__(self, ruckig_trajectory, joint_names, *, method='ruckig', start_time=0.0):
        self.ruckig_trajectory = ruckig_trajectory
        self.ruckig_duration = float(ruckig_trajectory.duration)
        self.joint_names = joint_names
        self.method = method
        self.start_time = float(start_time)
        self.own_end_time = self.start_time + motion_end(self.ruckig_duration, self.start_time)
        self.end_time = self.own_end_time
        self.tail = None
        self._trajectory = None

    @property
    def duration(self):
        return self.end_time - self.start_time

    def then(self, tail):
        """Follow this motion with ``tail`` (a RuckigMotion starting at :attr:`end_time`)."""
        if self.tail is not None:
            self.tail.then(tail)
        else:
            self.tail = tail
        self.end_time = tail.end_time
        self._trajectory = None
        return self

    @property
    def trajectory(self):
        """Return the exact core Trajectory of the motion (tail included), converted once."""
        if self._trajectory is None:
            own = to_trajectory(self.ruckig_trajectory, self.joint_names, method=self.method,
                                start_time=self.start_time)
            if self.tail is not None:
                own = Trajectory.concatenate([own, self.tail.trajectory], method=self.method)
            self._trajectory = own
        return self._trajectory

    def sample(self, time):
        """
        Return ``(3, n)``: positions, velocities and accelerations at generator time ``time``.

        The time is clamped to the motion; the values are as ruckig evaluates them.
        """
        if self.tail is not None and time >= self.own_end_time:
            return self.tail.sample(time)
        local = min(time, self.own_end_time) - self.start_time
        return np.array(self.ruckig_trajectory.at_time(local)[:3])

    def at_time(self, time):
        """
        Return ``(p, v, a, None)``, (n,) each, at generator time ``time``.

        The time is clamped to the motion; this is the form of :meth:`Trajectory.at_time`
        without the jerk.
        """
        p, v, a = self.sample(time)
        return p, v, a, None
