"""
The node's configuration as plain data: :class:`NodeConfig`, every parameter value checked.

Kept apart from :mod:`.parameters` (which declares and reads the parameters through rclpy) so
that it imports no rclpy: a NodeConfig travels with every plan into the planning worker, and
unpickling it there must not load the ROS client library.
"""

import dataclasses
from dataclasses import dataclass

import numpy as np

from .diagnostics import Thresholds
from ..core import Limits


@dataclass(frozen=True)
class NodeConfig:
    """Every parameter value, checked; arrays as numpy (n,)."""

    joint_names: list
    control_rate: float
    method: str
    timed_method: str
    limits: Limits
    position_limits: np.ndarray  # (n, 2); +-inf where unlimited (also in limits)
    robot_description: str
    base_link: str
    tip_link: str
    setpoint_type: str
    joint_states_topic: str
    publish_trajectory: bool
    trajectory_period: float
    initial_positions: np.ndarray  # (n,) or None
    scale_infeasible_timing: bool
    simulate: bool
    max_goal_points: int
    max_resync_distance: float
    planning_process: bool
    realtime_priority: int
    cartesian_limits: dict
    blend_radius: float
    cartesian_time_law: str
    # The collision scene (traj_node.collision.Scene, plain data: it pickles into the
    # planning worker) or None; see traj_node.ros.obstacles.
    scene: object = None
    avoid_collisions: bool = False
    diagnostics: Thresholds = Thresholds()
    allow_partial_joints_goal: bool = False
    feedback_rate: float = 20.0
    header_age_tolerance: float = 0.5
    simulate_time_constant: float = 0.02
    simulate_stuck_joints: tuple = ()

    def __post_init__(self):
        # The position bounds are one fact: ``limits`` carries ``position_limits`` (so that
        # check_limits covers them), also in a copy made with dataclasses.replace.
        lower, upper = self.position_limits[:, 0], self.position_limits[:, 1]
        if self.limits.min_position is None or not (
                np.array_equal(self.limits.min_position, lower)
                and np.array_equal(self.limits.max_position, upper)):
            object.__setattr__(self, 'limits', dataclasses.replace(
                self.limits, min_position=lower.copy(), max_position=upper.copy()))

    @property
    def period_s(self):
        return 1.0 / self.control_rate
