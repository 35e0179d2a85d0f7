"""
traj_node: waypoint goals to smooth, limit-respecting robot trajectories.

Layers: :mod:`traj_node.core` (pure planner, numpy/ruckig/toppra, never rclpy),
:mod:`traj_node.cartesian` (poses, paths, kinematics; pure), :mod:`traj_node.ros`
(node and message conversions), :mod:`traj_node.tools` (CLI, plots, teach-and-playback).
"""

__version__ = '0.1.0'
