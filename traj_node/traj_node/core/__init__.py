"""The planner core: pure numpy/ruckig/toppra, never rclpy or ROS messages."""

from .errors import (
    CollisionError,
    InfeasibleError,
    InvalidInputError,
    KinematicsError,
    LimitViolationError,
    TrajectoryError,
)
from .limits import check_limits, stretch_to_limits
from .planner import METHODS, plan
from .request import Limits, PlanRequest, Waypoint
from .trajectory import Sample, Trajectory

__all__ = [
    "CollisionError", "InfeasibleError", "InvalidInputError", "KinematicsError",
    "LimitViolationError",
    "TrajectoryError", "check_limits", "stretch_to_limits", "METHODS", "plan", "Limits",
    "PlanRequest", "Waypoint", "Sample", "Trajectory",
]
