"""
The planner core: pure numpy/ruckig/toppra, never rclpy or ROS messages.

This package is the one import path of the core's public API (``__all__``): the ROS node,
the Cartesian planner, the collision layer and the tools import from ``traj_node.core``
only, never from its modules. :class:`State` is the one joint-state type (positions,
velocities, accelerations) that setpoints, waypoints and samples extend.
:class:`OnlineGenerator` and its :class:`Setpoint` (ruckig) are loaded on first use, so that
importing the core does not import ruckig.
"""

from .alignment import align
from .errors import (
    CollisionError,
    InfeasibleError,
    InvalidInputError,
    KinematicsError,
    LimitViolationError,
    TrajectoryError,
)
from .limits import check_limits, extrema, required_time_scale, stretch_to_limits
from .methods import (
    Capabilities,
    get_method,
    Method,
    method_names,
    MethodOptions,
    methods,
    register_method,
)
from .methods.options import Boolean, Choice, Integer, Number, option, Passed, PerJoint, Rule
from .planner import plan
from .polynomials import PEAK_FACTORS
from .recording import (
    check_speed,
    DEFAULT_GAP_THRESHOLD_S,
    DEFAULT_TOLERANCE,
    Recording,
    RECORDING_FORMAT,
    RecordingBuffer,
)
from .replay import goal_points, plan_replay, quintic_through_points
from .request import (
    LIMIT_FIELDS,
    Limits,
    MAX_GOAL_POINTS,
    MAX_MAGNITUDE,
    PlanRequest,
    POSITION_TOLERANCE,
    Waypoint,
)
from .state import State
from .trajectory import Sample, Trajectory
from .validation import finite_array, joint_names_list, joint_vector

__all__ = [
    # errors
    'CollisionError', 'InfeasibleError', 'InvalidInputError', 'KinematicsError',
    'LimitViolationError', 'TrajectoryError',
    # requests, trajectories, planning
    'LIMIT_FIELDS', 'Limits', 'PlanRequest', 'Waypoint', 'MAX_GOAL_POINTS', 'MAX_MAGNITUDE',
    'POSITION_TOLERANCE', 'Sample',
    'Trajectory', 'plan', 'OnlineGenerator', 'Setpoint', 'State',
    # methods
    'Capabilities', 'Method', 'MethodOptions', 'get_method', 'method_names', 'methods',
    'register_method', 'option', 'Rule', 'Boolean', 'Choice', 'Integer', 'Number', 'Passed',
    'PerJoint', 'PEAK_FACTORS',
    # limits
    'check_limits', 'extrema', 'required_time_scale', 'stretch_to_limits',
    # recordings and replays
    'DEFAULT_GAP_THRESHOLD_S', 'DEFAULT_TOLERANCE', 'RECORDING_FORMAT', 'Recording',
    'RecordingBuffer', 'align', 'check_speed', 'goal_points', 'plan_replay',
    'quintic_through_points',
    # input checks shared with the other layers
    'finite_array', 'joint_names_list', 'joint_vector',
    # a target state against jerk-limited limits (what the online generator checks)
    'check_limits_for_ruckig', 'check_target',
]


_ONLINE = ('OnlineGenerator', 'Setpoint')
_RUCKIG_CHECKS = ('check_limits_for_ruckig', 'check_target')


def __getattr__(name):
    if name in _ONLINE:
        from . import online

        return getattr(online, name)
    if name in _RUCKIG_CHECKS:
        from . import ruckig_convert

        return getattr(ruckig_convert, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
