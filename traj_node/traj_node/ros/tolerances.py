"""
Tolerances on the measured joint state, as a joint_trajectory_controller applies them.

Pure numpy: no rclpy.

A :class:`Tolerances` holds, per node joint, the path tolerance (checked while the goal is
played) and the goal tolerance (checked once the commanded motion has ended), each on position,
velocity and acceleration, and the goal time tolerance. A tolerance of 0 is not checked.

Defaults come from the node's ``constraints`` parameters (``constraints.<joint>.trajectory``,
``constraints.<joint>.goal``, ``constraints.stopped_velocity_tolerance``,
``constraints.goal_time``); a FollowJointTrajectory goal overrides them joint by joint:
a value > 0 replaces the default, 0 keeps it, -1 removes the check (for
``goal_time_tolerance``: no time limit); a value within the single-precision epsilon of -1
counts as -1, as in a joint_trajectory_controller.

``goal_time`` > 0: the goal must be within its goal tolerance by the end of the commanded
motion plus ``goal_time`` (else GOAL_TOLERANCE_VIOLATED); 0: it may take as long as it needs.
"""

from dataclasses import dataclass

import numpy as np

from ..core import InvalidInputError

QUANTITIES = ('position', 'velocity', 'acceleration')
# The default stopped velocity tolerance of a joint_trajectory_controller, rad/s or m/s.
DEFAULT_STOPPED_VELOCITY = 0.01
# The "erase" value of a goal's tolerance, and how close to it a value counts as it (the
# single-precision epsilon, as a joint_trajectory_controller compares it).
ERASE_VALUE = -1.0
ERASE_EPSILON = float(np.finfo(np.float32).eps)


def is_erase_value(value):
    """Return whether a goal's tolerance ``value`` is the erase value -1 (within ERASE_EPSILON)."""
    return abs(value - ERASE_VALUE) < ERASE_EPSILON


@dataclass(frozen=True)
class Tolerances:
    """
    Path and goal tolerances per node joint, and the goal time tolerance.

    ``path`` and ``goal`` (3, n): rows position, velocity, acceleration per node joint (0 = not
    checked); ``goal_time`` (s, 0 = no limit).
    """

    joint_names: tuple
    path: np.ndarray
    goal: np.ndarray
    goal_time: float = 0.0

    @classmethod
    def defaults(cls, joint_names, trajectory=None, goal=None,
                 stopped_velocity=DEFAULT_STOPPED_VELOCITY, goal_time=0.0):
        """
        Build the default tolerances from the ``constraints`` parameters.

        ``trajectory``/``goal`` (n,) position tolerances (None = none).
        """
        n = len(joint_names)
        path = np.zeros((3, n))
        final = np.zeros((3, n))
        if trajectory is not None:
            path[0] = trajectory
        if goal is not None:
            final[0] = goal
        final[1] = stopped_velocity
        return cls(tuple(joint_names), path, final, float(goal_time))

    @property
    def checked(self):
        """
        Return whether the tolerances ask for the measured state.

        True when a position tolerance asks for the measured state (a velocity tolerance
        alone, such as the stopped velocity, is checked when joint_states carry velocities,
        and otherwise not; acceleration tolerances are never checked: joint_states carry no
        accelerations).
        """
        return bool((self.path[0] > 0).any() or (self.goal[0] > 0).any())

    def with_goal(self, path_tolerance, goal_tolerance, goal_time_tolerance):
        """
        Return these defaults overridden by a goal's tolerances.

        The goal's ``path_tolerance`` and ``goal_tolerance`` (sequences of objects with ``name``,
        ``position``, ``velocity``, ``acceleration``, as control_msgs/JointTolerance) and
        ``goal_time_tolerance`` (s) override them. InvalidInputError names the field of an unknown
        joint or an illegal value.
        """
        path = _override(self.path, path_tolerance, 'path_tolerance', self.joint_names)
        goal = _override(self.goal, goal_tolerance, 'goal_tolerance', self.joint_names)
        goal_time = float(goal_time_tolerance)
        erased = is_erase_value(goal_time)
        if not np.isfinite(goal_time) or (goal_time < 0 and not erased):
            raise InvalidInputError(
                f'goal_time_tolerance is {goal_time:.9g} s: must be > 0 (a limit), 0 (the '
                'default) or -1 (no limit)')
        if erased:
            goal_time = 0.0  # erased: the goal may take as long as it needs
        elif goal_time == 0:
            goal_time = self.goal_time
        return Tolerances(self.joint_names, path, goal, goal_time)

    def path_violation(self, desired, actual):
        """
        Return why ``actual`` breaks the path tolerance around ``desired``, or None.

        ``desired`` and ``actual`` are each a ``(positions, velocities or None, accelerations or
        None)`` of (n,).
        """
        return _violation('path_tolerance', self.path, desired, actual, self.joint_names)

    def goal_violation(self, desired, actual):
        """Why ``actual`` is not (yet) within the goal tolerance of ``desired``, or None."""
        return _violation('goal_tolerance', self.goal, desired, actual, self.joint_names)


def _override(defaults, tolerances, field, joint_names):
    values = defaults.copy()
    index = {name: j for j, name in enumerate(joint_names)}
    for k, tolerance in enumerate(tolerances):
        if tolerance.name not in index:
            raise InvalidInputError(
                f"{field}[{k}].name '{tolerance.name}' is not a joint of this node (known: "
                f"{', '.join(joint_names)})")
        j = index[tolerance.name]
        for row, quantity in enumerate(QUANTITIES):
            value = float(getattr(tolerance, quantity))
            erased = is_erase_value(value)
            if not np.isfinite(value) or (value < 0 and not erased):
                raise InvalidInputError(
                    f'{field}[{k}].{quantity} is {value:.9g}: must be > 0 (a tolerance), 0 (the '
                    'default) or -1 (not checked)')
            if value > 0:
                values[row, j] = value
            elif erased:
                values[row, j] = 0.0
    return values


def _violation(field, tolerance, desired, actual, joint_names):
    for row, quantity in enumerate(QUANTITIES):
        want, have = desired[row], actual[row]
        if have is None or want is None or not (tolerance[row] > 0).any():
            continue
        error = np.abs(np.asarray(want, float) - np.asarray(have, float))
        over = (tolerance[row] > 0) & (error > tolerance[row])
        if over.any():
            j = int(np.argmax(np.where(over, error - tolerance[row], -np.inf)))
            return (f"{field}: joint '{joint_names[j]}' {quantity} error {error[j]:.6g} > "
                    f'{tolerance[row, j]:.6g} (desired {want[j]:.6g}, actual {have[j]:.6g})')
    return None
