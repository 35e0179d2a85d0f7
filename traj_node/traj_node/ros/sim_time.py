"""
Streaming on simulated time (``use_sim_time:=true``): the stream ticks on ``/clock``.

:class:`ClockStreamer` has the interface of :class:`~.streamer.Streamer`, but its deadlines
are on the node's ROS clock (driven by ``/clock``), one every control period of that clock:

- each setpoint is stamped with its deadline in simulated time, on the period grid;
- when ``/clock`` advances by several periods at once (a coarse clock, or a simulation faster
  than real time), one tick covers them (``periods`` > 1), so the motion keeps simulated time
  without a burst of setpoints;
- a paused clock (no ``/clock``, or the same time again) pauses the stream: no deadline
  passes, nothing is published, the motion stands still in its own time;
- a jump backwards (a simulation reset) resets the grid at the new time: the next setpoint
  is one period after it, and the motion goes on from the commanded state, so position,
  velocity and acceleration stay continuous (the jump is counted in ``resets``).

Before the first ``/clock`` (ROS time 0) nothing is streamed. The thread polls the clock at a
fraction of the period of wall time.

The stream's own clock (:meth:`ClockStreamer.clock_s`, which :mod:`.diagnostics` measures the
stream on) is simulated time as the stream has lived it: it starts at 0 with the first
``/clock``, stands still while the clock does, and leaves out a jump backwards, so that it
never runs back and a rate or a time since the last setpoint measured on it is in seconds of
simulated time across a reset too.
"""

import math
import threading

# The thread looks at the clock this often (s of wall time), bounded below and above.
POLL_FRACTION = 0.25
MIN_POLL_S, MAX_POLL_S = 2e-4, 5e-3


class ClockStreamer:
    """
    Calls ``tick()`` once per ``period_s`` of ``clock`` (an rclpy Clock), in a thread.

    ``tick()`` returns whether it published a setpoint, as for :class:`~.streamer.Streamer`;
    ``setpoints`` counts those that did, ``ticks`` every tick. ``start_s`` (0) and
    ``setpoint_s`` (the last setpoint's deadline, None before the first) are on
    :meth:`clock_s`.
    """

    # The node stamps a setpoint with ``deadline`` itself (it is ROS time already).
    ros_time = True

    def __init__(self, period_s, tick, clock, *, on_error=None, name='traj_node_clock_streamer'):
        if not period_s > 0:
            raise ValueError(f'period_s is {period_s}: must be > 0')
        self.period_s = float(period_s)
        self.tick, self.clock, self.on_error = tick, clock, on_error
        self.scheduling, self.scheduling_error = 'simulated time', None
        self.ticks = self.setpoints = self.overruns = self.resets = 0
        self.max_lateness_s = self.window_max_lateness_s = 0.0
        self.deadline = None   # during a tick: its deadline, ROS time (s)
        self.periods = 1
        self.start_s = 0.0     # clock_s() starts at the first /clock
        self.setpoint_s = None
        # (clock_s(), ROS time) clock_s() counts on from: set at the first /clock and at each
        # jump backwards; None before the first /clock. One tuple, so that other threads
        # read both parts of the same one.
        self._origin = None
        self._clock_max = 0.0  # the largest clock_s() returned
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def stop(self, timeout=1.0):
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def running(self):
        return self._thread.is_alive()

    def take_window_lateness(self):
        worst, self.window_max_lateness_s = self.window_max_lateness_s, 0.0
        return worst

    def _now(self):
        return self.clock.now().nanoseconds * 1e-9

    def clock_s(self):
        """
        Return the simulated time the stream has lived through, s (see the module docstring).

        Read from the clock now, so it goes on while a tick is stuck; between a jump backwards
        and the thread noticing it (one poll), it stands at the most it has returned (it never
        runs back).
        """
        origin = self._origin
        if origin is None:
            return 0.0
        lived = origin[0] + max(0.0, self._now() - origin[1])
        if lived < self._clock_max:
            return self._clock_max  # the clock jumped back; the thread has not seen it yet
        self._clock_max = lived
        return lived

    def _run(self):
        period = self.period_s
        poll = min(MAX_POLL_S, max(MIN_POLL_S, POLL_FRACTION * period))
        grid = None  # the last deadline ticked (or the anchor after a reset), ROS time
        last = None  # the latest clock reading, ROS time
        while not self._stop.wait(poll):
            now = self._now()
            if now <= 0.0:
                continue  # no /clock yet
            if grid is None or now < grid - 1e-9:
                if grid is None:
                    self._origin = (0.0, now)
                else:
                    self.resets += 1
                    lived, anchor = self._origin
                    self._origin = (lived + max(0.0, last - anchor), now)
                grid = last = now  # the first time, or a jump backwards: a new grid from here
                continue
            last = now
            due = math.floor((now - grid) / period + 1e-9)
            if due < 1:
                continue
            grid += due * period
            self.deadline, self.periods = grid, due
            published = False
            try:
                published = self.tick()
            except Exception as error:  # keep streaming, as Streamer does
                if self.on_error is not None:
                    self.on_error(error)
            self.ticks += 1
            if published:
                lived, anchor = self._origin
                self.setpoint_s = lived + (grid - anchor)
                self.setpoints += 1


def make_streamer(node, period_s, tick, on_error, realtime_priority):
    """
    Make a streamer on the node's clock with ``use_sim_time``, else on the monotonic clock.

    A :class:`ClockStreamer` on the node's clock with ``use_sim_time``, else a
    :class:`~.streamer.Streamer` on the monotonic clock.
    """
    from .streamer import Streamer

    if node.get_parameter('use_sim_time').value:
        return ClockStreamer(period_s, tick, node.get_clock(), on_error=on_error)
    return Streamer(period_s, tick, on_error=on_error, realtime_priority=realtime_priority)
