"""
Method ``collision_free``: around the scene's obstacles in C-space, then timed.

The implementation lives in :mod:`traj_node.collision.method` (OMPL, the collision engine).
"""

from dataclasses import dataclass

from . import Capabilities, register_method
from .options import Boolean, Choice, Integer, MethodOptions, Number, option, Passed


@dataclass(frozen=True)
class CollisionFreeOptions(MethodOptions):
    robot: object = option(None, Passed('{urdf: path or XML, base_link: name}'),
                           "the robot's collision geometry (not needed with a Scene)")
    scene: object = option(None, Passed('scene mapping, YAML file or YAML text'),
                           'the obstacles (required)')
    time_budget: float = option(2.0, Number(0.0, strict=True, maximum=3600.0),
                                'RRT-Connect time per waypoint pair, s')
    seed: int = option(0, Integer(0, 2 ** 30), 'same seed, same path')
    timing: str = option(None, Choice('ruckig', 'topp'),
                         'the time law of the path (default ruckig with limits.max_jerk, '
                         'else topp)')
    planning_margin: float = option(None, Number(0.0),
                                    'clearance kept beyond the padding, m (default twice the '
                                    "scene's resolution)")
    simplify: bool = option(True, Boolean(), 'shorten the RRT-Connect path')
    position_limits: object = option(None, Passed('(n, 2) bounds'),
                                     "joint bounds of the C-space (default the URDF's)")
    planner_range: float = option(None, Number(1e-3),
                                  "RRT-Connect's longest edge, rad or m (default OMPL's)")


@register_method(
    'collision_free', implementation='traj_node.collision.method',
    summary='around the obstacles of options.scene (OMPL), then timed by '
    'ruckig or topp', options=CollisionFreeOptions,
    capabilities=Capabilities(needs_times=False, accepts_vias=True, given_via_velocities=False,
                              continuity='C1', honours_jerk=True, moving_start=False,
                              needs_scene=True))
def plan(request):
    from ...collision.method import plan_collision_free

    return plan_collision_free(request)
