"""
``/diagnostics``: the node's health as diagnostic_msgs/DiagnosticArray, once a second.

Three statuses, named like diagnostic_updater's tasks (``<node>: <task>``), with the node's
fully qualified name as ``hardware_id``:

- ``setpoint stream``: the rate of setpoints published over the last second against
  ``control_rate``, the overruns (deadlines skipped) in it and in all, the worst lateness in
  it and in all, and the time since the last setpoint (since the stream started while none
  was published yet). ERROR when the stream stalls (no setpoint for ``diagnostics.stall_time``
  s, or the streaming thread ended); WARN when the rate falls below
  ``diagnostics.min_rate_fraction`` of ``control_rate``, when a deadline was skipped, or when
  the worst lateness passes ``diagnostics.max_lateness_periods`` control periods.
- ``goals``: the active goal, the plans finished in the last second with their last, mean and
  largest planning time. WARN when a plan took longer than ``diagnostics.max_planning_time`` s.
- ``joint_states``: the age of the last plausible reading and why readings are refused, if
  they are. WARN when none came yet, when the last is older than
  ``diagnostics.max_joint_states_age`` s, or when readings are refused.

The rate and the time since the last setpoint are measured on the clock the stream follows
(the streamer's ``clock_s()``): the monotonic clock, or with ``use_sim_time`` simulated time
(:mod:`.sim_time`), so a stream at ``control_rate`` of a simulation slower or faster than real
time is at its rate, and a paused simulation is no stall. Only the setpoints published count
(a tick with nothing to publish is no setpoint). The rate window starts again with each new
streamer (a lifecycle node's activate), and the rate is judged over at least
:data:`MIN_RATE_PERIODS` control periods: a shorter window (just after the stream started, or
while a simulation stands still) goes on into the next report.

The report runs on a steady-clock timer, so it goes on whatever ``/clock`` does.
:func:`evaluate` is the pure part (no rclpy): the levels from one window's figures.
"""

from dataclasses import dataclass
import time

OK, WARN, ERROR = b'\x00', b'\x01', b'\x02'
PERIOD_S = 1.0
TOPIC = '/diagnostics'
# The fewest control periods a rate is judged over: the report sees the setpoints at either
# end of its window whole or not at all, and one missed at each end of 40 periods is the 5 %
# below the rate that diagnostics.min_rate_fraction (0.95) allows.
MIN_RATE_PERIODS = 40
# The publisher's default QoS is reliable, volatile, keep last QUEUE_DEPTH, as
# diagnostic_updater's; qos_overrides may change it.
QUEUE_DEPTH = 10


@dataclass(frozen=True)
class Thresholds:
    """When the statuses turn WARN or ERROR (parameters ``diagnostics.*``)."""

    min_rate_fraction: float = 0.95
    max_lateness_periods: float = 0.5
    stall_time: float = 0.25
    max_planning_time: float = 0.5
    max_joint_states_age: float = 0.5


@dataclass(frozen=True)
class Window:
    """One report's figures (times in s)."""

    control_rate: float
    seconds: float              # length of the rate window, on the stream's clock
    ticks: int                  # setpoints published in it
    overruns: int               # deadlines skipped in it
    total_overruns: int
    lateness: float             # worst lateness in it
    total_lateness: float
    since_last_tick: float      # since the last setpoint (or the start); None: no stream
    running: bool               # the streaming thread is alive
    streaming: bool = True      # the stream is meant to run (False: a deactivated node)
    active_goal: str = None
    plan_times: tuple = ()      # planning times finished in the window
    joint_states_age: float = None   # None: no plausible reading yet
    joint_states_problem: str = None


def _ms(seconds):
    return f'{1e3 * seconds:.3f}'


def rate_measurable(seconds, control_rate):
    """Return whether a window of ``seconds`` is long enough to judge the rate on."""
    return seconds * control_rate >= MIN_RATE_PERIODS - 1e-9


def evaluate(window, limits=Thresholds()):
    """``[(task, level, message, [(key, value), ...]), ...]`` for the three tasks."""
    period = 1.0 / window.control_rate
    rate = (window.ticks / window.seconds
            if rate_measurable(window.seconds, window.control_rate) else None)
    since = window.since_last_tick
    values = [('target rate (Hz)', f'{window.control_rate:g}'),
              ('achieved rate (Hz)', '-' if rate is None else f'{rate:.1f}'),
              ('overruns (last window)', str(window.overruns)),
              ('overruns (total)', str(window.total_overruns)),
              ('worst lateness (last window, ms)', _ms(window.lateness)),
              ('worst lateness (total, ms)', _ms(window.total_lateness)),
              ('time since last setpoint (s)', 'never' if since is None else f'{since:.3f}')]
    if not window.streaming:
        stream = (OK, 'inactive: not streaming')
    elif not window.running:
        stream = (ERROR, 'stream stalled: the streaming thread has ended')
    elif since is None or since > limits.stall_time:
        stream = (ERROR, 'stream stalled: no setpoint for '
                  + ('the whole window' if since is None else f'{since:.3f} s')
                  + f' (more than {limits.stall_time:g} s)')
    elif rate is not None and rate < limits.min_rate_fraction * window.control_rate:
        stream = (WARN, f'rate {rate:.1f} Hz below {limits.min_rate_fraction:g} x '
                  f'{window.control_rate:g} Hz')
    elif window.overruns > 0:
        stream = (WARN, f'{window.overruns} deadlines skipped in the last window')
    elif window.lateness > limits.max_lateness_periods * period:
        stream = (WARN, f'a setpoint {_ms(window.lateness)} ms late (more than '
                  f'{limits.max_lateness_periods:g} periods)')
    elif rate is None:
        stream = (OK, f'streaming (no rate yet: under {MIN_RATE_PERIODS} periods in the window)')
    else:
        stream = (OK, f'streaming at {rate:.1f} Hz')
    reports = [('setpoint stream', *stream, values)]

    plans = window.plan_times
    values = [('active goal', window.active_goal or 'none'),
              ('plans (last window)', str(len(plans))),
              ('last planning time (ms)', _ms(plans[-1]) if plans else '-'),
              ('mean planning time (ms)', _ms(sum(plans) / len(plans)) if plans else '-'),
              ('max planning time (ms)', _ms(max(plans)) if plans else '-')]
    if plans and max(plans) > limits.max_planning_time:
        goals = (WARN, f'a plan took {_ms(max(plans))} ms (more than '
                 f'{limits.max_planning_time:g} s)')
    else:
        goals = (OK, f'goal {window.active_goal} active' if window.active_goal else 'idle')
    reports.append(('goals', *goals, values))

    age = window.joint_states_age
    values = [('age (s)', 'none received' if age is None else f'{age:.3f}'),
              ('refused because', window.joint_states_problem or '-')]
    if window.joint_states_problem:
        measured = (WARN, 'readings refused: ' + window.joint_states_problem)
    elif age is None:
        measured = (WARN, 'no joint_states received')
    elif age > limits.max_joint_states_age:
        measured = (WARN, f'the last reading is {age:.3f} s old (more than '
                    f'{limits.max_joint_states_age:g} s)')
    else:
        measured = (OK, 'fresh')
    reports.append(('joint_states', *measured, values))
    return reports


class Diagnostics:
    """
    Publishes :func:`evaluate` of ``node``'s streamer and runner on :data:`TOPIC`.

    It publishes every :data:`PERIOD_S` (steady clock). ``thresholds()`` returns the current
    :class:`Thresholds`; ``streaming()`` whether the stream is meant to run. The publisher
    takes the node's ``qos_overrides`` (``qos_overrides./diagnostics.publisher.*``), as the
    node's other endpoints do (:mod:`.qos`).
    """

    def __init__(self, node, thresholds, streaming=lambda: True, callback_group=None):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import QoSProfile

        from .qos import overrides

        self.node = node
        self.thresholds = thresholds
        self.streaming = streaming
        self.publisher = node.create_publisher(DiagnosticArray, TOPIC,
                                               QoSProfile(depth=QUEUE_DEPTH),
                                               qos_overriding_options=overrides())
        # (when, the streamer then, its overruns): the overruns of the report's window
        self._last = (time.monotonic(), None, 0)
        # (the streamer, its clock_s() and its setpoints at the start of the rate window)
        self._rate_window = (None, 0.0, 0)
        self.timer = node.create_timer(PERIOD_S, self.publish, callback_group=callback_group,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _stream_figures(self, streamer):
        """Return (seconds, setpoints, overruns, since the last setpoint) of this window."""
        clock = streamer.clock_s()
        setpoints, overruns, last = streamer.setpoints, streamer.overruns, streamer.setpoint_s
        started = clock if streamer.start_s is None else streamer.start_s  # None: starting
        previous, start, before = self._rate_window
        if previous is not streamer:  # a new stream: its window starts with it
            start, before = started, 0
        seconds = clock - start
        if rate_measurable(seconds, self.node.config.control_rate):
            self._rate_window = (streamer, clock, setpoints)
        else:  # too short to judge a rate on: the window goes on into the next report
            self._rate_window = (streamer, start, before)
        since = max(0.0, clock - (started if last is None else last))
        return seconds, setpoints - before, overruns, since

    def window(self):
        """Return this window's :class:`Window` (and start the next one)."""
        node, now = self.node, time.monotonic()
        streamer, runner = getattr(node, 'streamer', None), node.runner
        when, previous, overruns = self._last
        if previous is not streamer:
            overruns = 0
        if streamer is None:
            seconds, ticks, total_overruns, since = 0.0, 0, 0, None
            lateness, total_lateness, running = 0.0, 0.0, False
        else:
            seconds, ticks, total_overruns, since = self._stream_figures(streamer)
            lateness, total_lateness = streamer.take_window_lateness(), streamer.max_lateness_s
            running = streamer.running
        self._last = (now, streamer, total_overruns)
        active = runner.active
        measured_at = runner.measured_at
        return Window(
            control_rate=node.config.control_rate, seconds=seconds, ticks=ticks,
            overruns=total_overruns - overruns, total_overruns=total_overruns,
            lateness=lateness, total_lateness=total_lateness, since_last_tick=since,
            running=running, streaming=self.streaming(),
            active_goal=None if active is None else active.goal_id,
            plan_times=tuple(t for end, t in list(runner.plan_times) if end > when),
            joint_states_age=None if measured_at is None else runner.clock_s() - measured_at,
            joint_states_problem=runner.measurement_problem)

    def publish(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        try:
            window = self.window()
            msg = DiagnosticArray()
            msg.header.stamp = self.node.get_clock().now().to_msg()
            name, hardware = self.node.get_name(), self.node.get_fully_qualified_name()
            for task, level, message, values in evaluate(window, self.thresholds()):
                msg.status.append(DiagnosticStatus(
                    level=level, name=f'{name}: {task}', message=message,
                    hardware_id=hardware,
                    values=[KeyValue(key=key, value=value) for key, value in values]))
            self.publisher.publish(msg)
        except Exception as error:  # diagnostics never take the node down
            self.node.get_logger().error(f'diagnostics: {type(error).__name__}: {error}',
                                         throttle_duration_sec=10.0)

    def destroy(self):
        self.node.destroy_timer(self.timer)
        self.node.destroy_publisher(self.publisher)
