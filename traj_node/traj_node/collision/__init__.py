"""
Collision-free motion: scene, trajectory checks and C-space planning (pure: no rclpy).

The scene (robot geometry, obstacles), checks along trajectories, and C-space path planning
around obstacles:

- :mod:`.geometry`: boxes, spheres, cylinders, meshes (python-fcl shapes, bounding spheres);
- :mod:`.robot`: the robot's URDF ``<collision>`` elements placed by forward kinematics, and
  the sweep bound of its links;
- :mod:`.scene`: :class:`Scene` (robot, obstacles, padding, ignored pairs), its YAML schema and
  the broad/narrow phase;
- :mod:`.check`: :func:`check_collisions` and :func:`min_clearance` along a trajectory;
- :mod:`.cspace`: OMPL RRT-Connect in the joint space, with shortcutting;
- :mod:`.method`: the planner method ``collision_free``.
"""

from .check import check_collisions, find_collision, min_clearance
from .robot import RobotGeometry
from .scene import Contact, load_scene, Obstacle, Scene

__all__ = ['Contact', 'Obstacle', 'RobotGeometry', 'Scene', 'check_collisions',
           'find_collision', 'load_scene', 'min_clearance']
