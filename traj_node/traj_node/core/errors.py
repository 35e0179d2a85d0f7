"""
The one small exception hierarchy of the planner core.

Every message names the field (or joint, waypoint, sample), the offending value and the rule,
in the manner of ruckig: "max_velocity of joint 'j2' is -1.0: must be > 0".
All derive from :class:`TrajectoryError`, itself a :class:`ValueError`, so callers that only
know Python's built-ins still catch them.
"""


class TrajectoryError(ValueError):
    """
    Base class of every error the planner raises on purpose.

    Errors pickle with their attributes (a plan in a worker process raises them in the node's
    process): an exception pickles only its ``args``, and the subclasses' keyword-only
    attributes would otherwise be lost, or make the copy fail to build.
    """

    def __reduce__(self):
        return _rebuild, (type(self), self.args, self.__dict__)


def _rebuild(cls, args, attributes):
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(attributes)
    return error


class InvalidInputError(TrajectoryError):
    """The request is malformed: NaN/inf, wrong lengths, unknown names, bad times, bad options."""


class InfeasibleError(TrajectoryError):
    """The request is well formed but no trajectory of the asked kind satisfies it."""


class LimitViolationError(InfeasibleError):
    """
    A trajectory exceeds a velocity, acceleration or jerk limit.

    Attributes name the first violation found: ``quantity`` ("position" | "velocity" |
    "acceleration" | "jerk"), ``joint`` (name), ``time`` (s), ``value`` and ``limit``.
    """

    def __init__(self, message, *, quantity, joint, time, value, limit):
        super().__init__(message)
        self.quantity = quantity
        self.joint = joint
        self.time = time
        self.value = value
        self.limit = limit


class KinematicsError(TrajectoryError):
    """
    Inverse kinematics failed: unreachable pose, singularity or branch flip.

    ``sample`` is the index of the path sample (or None), ``pose`` the pose asked for and
    ``kind`` which failure it is: "unreachable", "singular" or "branch_flip".
    """

    KINDS = ('unreachable', 'singular', 'branch_flip')

    def __init__(self, message, *, sample=None, pose=None, kind='unreachable'):
        super().__init__(message)
        if kind not in self.KINDS:
            raise ValueError(f"kind is {kind!r}: must be one of {', '.join(self.KINDS)}")
        self.sample = sample
        self.pose = pose
        self.kind = kind


class CollisionError(InfeasibleError):
    """
    A configuration or motion collides, or no collision-free path was found.

    ``time`` (s, or None for a configuration that is not on a trajectory), ``link`` (the
    robot link, or None when no path was found), ``obstacle`` (the obstacle's name, or None)
    and ``other_link`` (the second link of a self-collision, or None) name the first contact.
    """

    def __init__(self, message, *, time=None, link=None, obstacle=None, other_link=None):
        super().__init__(message)
        self.time = time
        self.link = link
        self.obstacle = obstacle
        self.other_link = other_link
