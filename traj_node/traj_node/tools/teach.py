r"""
Teach and playback: record joint poses by hand, play them back as a planned trajectory.

Niku §7 / Spong §5: many industrial robots work in *teach and playback* mode. The robot is
placed (jogged or moved by hand) through several poses along the desired path and the joint
angles are saved; in operation it moves through them as via points. Only joint angles are
recorded, so no inverse kinematics is needed.

:class:`TeachRecorder` is fed a stream of joint states (``add_state``) and stores a pose on
command (``record``) or, in ``auto`` mode, whenever the arm has been held still long enough at
a pose far enough from the last one. The taught poses become a ``traj-plan`` request (docs/core.md,
:meth:`TeachRecorder.to_request`, :meth:`TeachRecorder.save`) or a
``trajectory_msgs/JointTrajectory`` goal for the node (:func:`joint_trajectory_dict`), and
:func:`playback` plans a taught file offline through :func:`traj_node.core.plan`.

Pure Python (numpy, yaml): the ROS recorder and player are in :mod:`traj_node.ros.teach_node`.

Stillness (auto mode). With measured velocities the arm is still while
:math:`\max_j |\dot q_j| \le v_{still}`. Without them (or when any of a state's velocities is
not finite: ros2_control's joint_state_broadcaster sends NaN for a joint without a velocity
interface, and such a state counts as one without velocities) a still span is a run of states
that stays inside a band around the span's first state,

.. math:: \max_j |q_j(t) - q_j(t_0)| \le v_{still}\, T_{still},

i.e. the distance an arm creeping at just under :math:`v_{still}` covers in the dwell time
:math:`T_{still}` (a band, unlike a finite-difference velocity, does not amplify encoder
noise). Once a span has lasted :math:`T_{still}` its mean position (noise averaged out) is
stored, once per span, if it is at least ``min_separation`` (max over joints) away from the
last stored pose.
"""

from dataclasses import dataclass
import os

import numpy as np

from ..core import (
    finite_array,
    InvalidInputError,
    joint_names_list,
    joint_vector,
    Limits,
    PlanRequest,
)

DEFAULT_STILL_VELOCITY = 0.01   # per second, in the caller's position unit (rad/s by default)
DEFAULT_STILL_TIME_S = 0.5
DEFAULT_MIN_SEPARATION = 0.05   # max over joints, the caller's position unit
LIMIT_FIELDS = ('max_velocity', 'max_acceleration', 'max_jerk', 'min_velocity',
                'min_acceleration')


@dataclass(frozen=True)
class TaughtPose:
    """
    One stored pose: ``positions`` (n,) and the joint-state ``time`` (s) it was stored at.

    ``time`` is None when the pose was loaded from an untimed file.
    """

    positions: np.ndarray
    time: float = None


class _StillSpan:
    """A run of still states: start time, first positions, running sum for the mean."""

    def __init__(self, time, positions):
        self.start = time
        self.anchor = positions
        self.total = np.zeros_like(positions)
        self.count = 0
        self.handled = False   # a span stores at most one pose

    def add(self, positions):
        self.total += positions
        self.count += 1

    @property
    def mean(self):
        return self.total / self.count


def _setting(value, name, *, allow_zero=False):
    number = finite_array(value, name, ndim=0)
    if number < 0 or (number == 0 and not allow_zero):
        rule = '>= 0' if allow_zero else '> 0'
        raise InvalidInputError(f'{name} is {float(number)}: must be {rule}')
    return float(number)


class TeachRecorder:
    """
    Records taught joint poses from a joint-state stream.

    :param joint_names: the (n,) joints to record, in the order of the positions fed in.
    :param still_velocity: auto mode: the arm counts as still below this speed (per s).
    :param still_time_s: auto mode: how long it must stay still before the pose is stored.
    :param min_separation: a new pose must differ from the last stored one by at least this
        much on some joint (auto and manual), so that no zero-length segment is taught.
    :param auto: store poses automatically (see the module docstring); ``record`` works too.
    """

    def __init__(self, joint_names, *, still_velocity=DEFAULT_STILL_VELOCITY,
                 still_time_s=DEFAULT_STILL_TIME_S, min_separation=DEFAULT_MIN_SEPARATION,
                 auto=False):
        self.joint_names = joint_names_list(joint_names)
        self.still_velocity = _setting(still_velocity, 'still_velocity')
        self.still_time_s = _setting(still_time_s, 'still_time_s')
        self.min_separation = _setting(min_separation, 'min_separation', allow_zero=True)
        self.auto = bool(auto)
        self.poses = []
        # States whose velocities were dropped for a non-finite value, and the first reason.
        self.dropped_velocities = 0
        self.velocity_problem = None
        self._time = None
        self._positions = None
        self._span = None

    # -- the joint-state stream ------------------------------------------------------------
    def add_state(self, time, positions, velocities=None):
        """
        Feed one joint state (time in s, positions (n,), optional velocities (n,)).

        Velocities with a non-finite value are dropped (the state is used as one without
        velocities) and counted in ``dropped_velocities``, the first reason in
        ``velocity_problem``.

        :returns: the :class:`TaughtPose` stored by auto mode on this state, else None.
        :raises InvalidInputError: non-finite positions or time, wrongly sized values, time
            going backwards.
        """
        time = float(finite_array(time, 'time', ndim=0))
        if self._time is not None and time < self._time:
            raise InvalidInputError(
                f'time is {time:.9g} s, before the previous joint state at {self._time:.9g} s: '
                'joint states must come in time order')
        positions = self._vector(positions, 'positions')
        if velocities is not None:
            velocities = self._velocities(velocities, time)
        self._time, self._positions = time, positions

        span = self._span
        if velocities is not None:
            still = np.abs(velocities).max() <= self.still_velocity
            if not still:
                span = None
            elif span is None:
                span = _StillSpan(time, positions)
        else:
            band = self.still_velocity * self.still_time_s
            if span is None or np.abs(positions - span.anchor).max() > band:
                span = _StillSpan(time, positions)   # moving: a new span may start here
        self._span = span
        if span is None:
            return None
        span.add(positions)
        if not self.auto or span.handled or time - span.start < self.still_time_s:
            return None
        span.handled = True
        mean = span.mean
        if self._too_close(mean) is not None:
            return None
        return self._store(mean, time)

    def record(self):
        """
        Store the latest positions as a pose now (the operator's "record" command).

        :raises InvalidInputError: no joint state yet, or the pose is within
            ``min_separation`` of the last stored pose.
        """
        if self._positions is None:
            raise InvalidInputError(
                'no joint state received yet: cannot record a pose before the first state')
        distance = self._too_close(self._positions)
        if distance is not None:
            raise InvalidInputError(
                f'pose not recorded: it differs from pose {len(self.poses) - 1} by at most '
                f'{distance:.6g} on every joint, less than min_separation = '
                f'{self.min_separation:.6g} (move the arm further)')
        return self._store(self._positions.copy(), self._time)

    def remove_last(self):
        """Forget the last stored pose (operator's undo); returns it."""
        if not self.poses:
            raise InvalidInputError('no pose recorded yet: nothing to remove')
        return self.poses.pop()

    def _velocities(self, value, time):
        """Return the (n,) velocities, or None when one of them is not finite (counted)."""
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            array = None   # _vector names the problem
        if array is not None and array.shape == (len(self.joint_names),) \
                and not np.isfinite(array).all():
            j = int(np.argmax(~np.isfinite(array)))
            self.dropped_velocities += 1
            if self.velocity_problem is None:
                self.velocity_problem = (
                    f"velocity of joint '{self.joint_names[j]}' is {array[j]} at t = "
                    f'{time:.9g} s: such states are used without velocities (stillness from '
                    'the positions)')
            return None
        return self._vector(value, 'velocities')

    def _vector(self, value, field):
        array = finite_array(value, field, ndim=1)
        if array.shape != (len(self.joint_names),):
            raise InvalidInputError(
                f'{field} has {array.size} values: expected {len(self.joint_names)} '
                f'(one per joint of {self.joint_names})')
        return array

    def limits_mapping(self, limits):
        """
        Return ``limits`` as the request's ``{field: [per-joint floats]}``, checked.

        For these joints; {} for None. Lets a recorder check its limits before the poses are
        taught.

        :raises InvalidInputError: an unknown field, or a value list of the wrong length.
        """
        return _limits_mapping(limits, self.joint_names)

    def _too_close(self, positions):
        """
        Return the distance to the last pose if it is below min_separation, else None.

        The distance is the maximum over the joints.
        """
        if not self.poses:
            return None
        distance = float(np.abs(positions - self.poses[-1].positions).max())
        return distance if distance < self.min_separation else None

    def _store(self, positions, time):
        pose = TaughtPose(positions, time)
        self.poses.append(pose)
        return pose

    # -- views -----------------------------------------------------------------------------
    @property
    def positions(self):
        """(N, n) stored positions."""
        return np.array([p.positions for p in self.poses]).reshape(-1, len(self.joint_names))

    @property
    def times(self):
        """(N,) times at which the poses were stored, or None if any is unknown."""
        if any(p.time is None for p in self.poses):
            return None
        return np.array([p.time for p in self.poses])

    # -- outputs ---------------------------------------------------------------------------
    def to_request(self, method='cubic', *, via_velocity=None, limits=None, timed=False,
                   options=None):
        """
        Return the taught poses as a ``traj-plan`` request mapping, validated.

        Untimed by default: the planner times the segments from ``limits`` (cubic/quintic
        need ``max_velocity`` and ``max_acceleration`` for that). ``timed=True`` keeps the
        recorded times, shifted to start at 0 (the dwell at each pose is then part of the
        timing). ``via_velocity`` (cubic/quintic) goes into the options. ``limits``: a
        :class:`Limits` or a mapping of its fields.
        """
        if not self.poses:
            raise InvalidInputError('no pose recorded yet: the taught path is empty')
        waypoints = [{'positions': [float(x) for x in p.positions]} for p in self.poses]
        if timed:
            times = self.times
            if times is None:
                raise InvalidInputError(
                    'timed=True but the poses have no recorded times (loaded untimed)')
            for waypoint, t in zip(waypoints, times - times[0]):
                waypoint['time'] = float(t)
        request = {'method': method, 'joint_names': list(self.joint_names),
                   'waypoints': waypoints}
        limit_values = _limits_mapping(limits, self.joint_names)
        if limit_values:
            request['limits'] = limit_values
        options = dict(options or {})
        if via_velocity is not None:
            options['via_velocity'] = via_velocity
        if options:
            request['options'] = options
        PlanRequest.from_dict(request)  # fail now, naming the field, not at playback
        return request

    def save(self, path, method='cubic', **request_options):
        """Write :meth:`to_request` as YAML to ``path`` (a file ``traj-plan plan`` reads)."""
        import yaml

        request = self.to_request(method, **request_options)
        text = ('# Taught with traj-teach. Plan: traj-plan plan FILE; '
                'send to the node: traj-teach play FILE\n'
                + yaml.safe_dump(request, sort_keys=False, default_flow_style=None))
        with open(path, 'w', encoding='utf-8') as stream:
            stream.write(text)
        return path

    @classmethod
    def load(cls, path, **settings):
        """Return a recorder holding the poses of a request file (times kept when it has them)."""
        request = load_taught_request(path)
        recorder = cls(request.joint_names, **settings)
        times = request.times
        for k, waypoint in enumerate(request.waypoints):
            recorder.poses.append(TaughtPose(waypoint.positions.copy(),
                                             None if times is None else float(times[k])))
        return recorder

    def to_joint_trajectory_dict(self):
        """
        Return the taught poses as a JointTrajectory mapping.

        See :func:`joint_trajectory_dict`.
        """
        return joint_trajectory_dict(self.joint_names, self.positions)

    def to_joint_trajectory_yaml(self, topic='/traj_node/joint_goal'):
        """YAML of the JointTrajectory goal, for ``ros2 topic pub`` and msg_examples/."""
        return joint_trajectory_yaml(self.joint_names, self.positions, topic)


def _limits_mapping(limits, joint_names):
    """``{field: [per-joint floats]}`` of a Limits or a mapping (validated); {} for None."""
    if limits is None:
        return {}
    if isinstance(limits, Limits):
        values = {name: getattr(limits, name) for name in LIMIT_FIELDS}
    elif isinstance(limits, dict):
        unknown = sorted(set(limits) - set(LIMIT_FIELDS))
        if unknown:
            raise InvalidInputError(
                f"limits.{unknown[0]} is not a limit (known: {', '.join(LIMIT_FIELDS)})")
        values = {name: joint_vector(value, f'limits.{name}', joint_names)
                  for name, value in limits.items() if value is not None}
    else:
        raise InvalidInputError(f'limits must be a Limits or a mapping, got {limits!r}')
    return {name: [float(x) for x in value] for name, value in values.items()
            if value is not None}


def joint_trajectory_dict(joint_names, positions):
    """
    Return a trajectory_msgs/JointTrajectory as a mapping, every ``time_from_start`` zero.

    With every time zero the node times the goal from its limits, starting from its current
    state.

    ``positions`` (N, n). Fields as ``ros2 topic pub`` takes them:
    ``{joint_names: [...], points: [{positions: [...], time_from_start: {sec, nanosec}}]}``.
    """
    names = joint_names_list(joint_names)
    rows = finite_array(positions, 'positions', shape=(None, len(names)))
    if len(rows) == 0:
        raise InvalidInputError('positions is empty: a goal needs at least one point')
    return {'joint_names': names,
            'points': [{'positions': [float(x) for x in row],
                        'time_from_start': {'sec': 0, 'nanosec': 0}} for row in rows]}


def joint_trajectory_yaml(joint_names, positions, topic='/traj_node/joint_goal'):
    """
    Return the YAML text of :func:`joint_trajectory_dict` in the msg_examples/ layout.

    A comment header with the ``ros2 topic pub`` command, then one flow-style point per line.
    """
    import yaml

    def flow(value):
        return yaml.safe_dump(value, default_flow_style=True, sort_keys=False,
                              width=1 << 16).strip()

    goal = joint_trajectory_dict(joint_names, positions)
    lines = [f'# trajectory_msgs/JointTrajectory -> {topic}',
             f'# ros2 topic pub --once {topic} trajectory_msgs/msg/JointTrajectory '
             '"$(cat FILE.yaml)"',
             '# Taught with traj-teach. All time_from_start zero: the node times it from its '
             'limits.',
             f"joint_names: {flow(goal['joint_names'])}",
             'points:']
    lines += [f'  - {flow(point)}' for point in goal['points']]
    return '\n'.join(lines) + '\n'


def load_taught_request(path):
    """Load the validated :class:`PlanRequest` of a taught (or any ``traj-plan``) request file."""
    from .cli import load_request_file

    return PlanRequest.from_dict(load_request_file(path))


def playback(source, *, stretch=False):
    """
    Plan a taught path offline: ``source`` a file path, a request mapping or PlanRequest.

    :returns: the :class:`~traj_node.core.trajectory.Trajectory` through the taught poses.
    """
    from ..core import plan

    if isinstance(source, (str, os.PathLike)):
        source = load_taught_request(source)
    return plan(source, stretch=stretch)
