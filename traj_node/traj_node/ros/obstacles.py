"""
The node's collision scene: loaded from ``scene_file``, changed at run time by markers.

**Parameters.** ``scene_file`` (read-only) names a scene YAML (schema in
:mod:`traj_node.collision.scene`); the robot's collision geometry comes from
``robot_description`` (URDF ``<collision>`` elements) below ``base_link``, for the node's
joints that are movable joints of the URDF (its other movable joints are held at 0). With a
scene, every plan (joint or Cartesian goal, stops appended included) is checked before it
is accepted: a colliding one is rejected naming the time, the link and the obstacle, and the
motion in progress goes on. ``avoid_collisions`` (bool) plans untimed joint goals around the
obstacles (method ``collision_free`` from the state the goal starts at rest in); timed goals
keep their timing and are only checked.

**Topic ``~/obstacles``** (visualization_msgs/MarkerArray), in ``base_link`` (or an empty
``frame_id``). Each marker is an obstacle named ``<ns>/<id>`` (``<id>`` alone for an empty
``ns``):

- ``ADD`` (= MODIFY) a ``CUBE`` (size = scale), ``SPHERE`` (radius = half the largest
  scale) or ``CYLINDER`` (radius = half the larger of scale x, y; length = scale z, along
  the marker's z) at the marker's pose; the same name again replaces it;
- ``DELETE`` removes the obstacle of that ``ns`` and ``id``;
- ``DELETEALL`` removes every obstacle in ``ns``, or, with an empty ``ns``, every obstacle
  (those of the scene file too).

Other marker types, frames, non-positive scales, scales above 1e6 m, coordinates beyond
±1e6 m (:data:`~traj_node.collision.geometry.MAX_EXTENT`) and an ADD that would make more
than :data:`~traj_node.collision.scene.MAX_OBSTACLES` obstacles are refused, marker by marker,
with a reason naming the marker (the others of the array apply); so is a marker that fails in
any other way. The orientation is normalised (an all-zero one is the identity, as RViz takes
it; any finite magnitude is taken). The lifetime is ignored: an obstacle stays until it is
deleted. A change applies to the goals planned after it; one array is one change (one new
scene, however many markers it holds).

The obstacles outlive a new ``robot_description``: the scene is rebuilt on the new URDF's
collision geometry with the obstacles the markers left, so the checks use the new robot.
"""

from collections import OrderedDict
from dataclasses import replace
from functools import partial
import os

import numpy as np

from ..core import InvalidInputError

# visualization_msgs/Marker constants (the message is imported by the node only).
ADD, DELETE, DELETEALL = 0, 2, 3
CUBE, SPHERE, CYLINDER = 1, 2, 3
SHAPE_NAMES = {CUBE: 'CUBE', SPHERE: 'SPHERE', CYLINDER: 'CYLINDER'}

_scenes = {}


def load_node_scene(robot_description, base_link, joint_names, scene_file):
    """
    Return the :class:`~traj_node.collision.scene.Scene` of the node's parameters.

    It is cached per model, joints and file modification time; None without ``scene_file``.
    """
    if not scene_file:
        return None
    if not robot_description or not base_link:
        raise InvalidInputError(
            'scene_file is set without robot_description and base_link: the collision '
            "checks need the robot's URDF <collision> geometry")
    from ..collision import load_scene, RobotGeometry
    from ..cartesian.robot_model import RobotModel

    if not os.path.isfile(scene_file):
        raise InvalidInputError(f"scene_file '{scene_file}' does not exist")
    key = (hash(robot_description), base_link, tuple(joint_names), scene_file,
           os.path.getmtime(scene_file))
    scene = _scenes.get(key)
    if scene is None:
        model = RobotModel.from_urdf(robot_description, 'robot_description')
        movable = set(model.movable_joint_names)
        planned = [name for name in joint_names if name in movable]
        geometry = RobotGeometry.from_urdf(model, base_link, planned)
        scene = load_scene(scene_file, geometry)
        _scenes.clear()
        _scenes[key] = scene
    return scene


def marker_name(ns, marker_id):
    return f'{ns}/{marker_id}' if ns else str(marker_id)


def _marker_obstacle(marker, base_link):
    """Return the Obstacle of an ADD marker; raise InvalidInputError with the reason."""
    from ..cartesian.poses import rotation_matrix
    from ..collision import geometry, Obstacle

    name = marker_name(marker.ns, marker.id)
    frame = marker.header.frame_id
    if frame not in ('', base_link):
        raise InvalidInputError(
            f"marker '{name}' is in frame '{frame}': obstacles must be in '{base_link}'")
    if marker.type not in SHAPE_NAMES:
        raise InvalidInputError(
            f"marker '{name}' has type {marker.type}: only CUBE (1), SPHERE (2) and "
            'CYLINDER (3) are obstacles')
    scale = np.array([marker.scale.x, marker.scale.y, marker.scale.z], dtype=float)
    if not (np.isfinite(scale).all() and (scale > 0).all()):
        raise InvalidInputError(
            f"marker '{name}' has scale {scale.tolist()}: every component must be > 0")
    if (scale > geometry.MAX_EXTENT).any():
        raise InvalidInputError(
            f"marker '{name}' has scale {scale.tolist()}: every component must be at most "
            f'{geometry.MAX_EXTENT:g} m')
    if marker.type == CUBE:
        shape = geometry.box(scale)
    elif marker.type == SPHERE:
        shape = geometry.sphere(0.5 * scale.max())
    else:
        shape = geometry.cylinder(0.5 * max(scale[0], scale[1]), scale[2])
    p, o = marker.pose.position, marker.pose.orientation
    pose = np.eye(4)
    pose[:3, 3] = [p.x, p.y, p.z]
    quaternion = np.array([o.x, o.y, o.z, o.w], dtype=float)
    if not np.isfinite(np.concatenate([pose[:3, 3], quaternion])).all():
        raise InvalidInputError(f"marker '{name}' has a pose that is not finite")
    if not (np.abs(pose[:3, 3]) <= geometry.MAX_EXTENT).all():
        raise InvalidInputError(
            f"marker '{name}' has position {pose[:3, 3].tolist()}: every coordinate must be "
            f"within +-{geometry.MAX_EXTENT:g} m of '{base_link}'")
    # Divided by its largest |component| first: the norm of the raw quaternion overflows to
    # inf from components of ~1e154 (and a tiny one's underflows to 0).
    largest = np.abs(quaternion).max()
    # An all-zero orientation is the message default: the identity, as RViz takes it.
    if largest > 0:
        quaternion = quaternion / largest
        pose[:3, :3] = rotation_matrix(quaternion / np.linalg.norm(quaternion))
    return Obstacle(name, shape, pose)


def _apply_marker(obstacles, marker, robot, base_link):
    """Apply one marker to ``obstacles`` (name -> Obstacle); raise InvalidInputError if refused."""
    from ..collision.scene import MAX_OBSTACLES

    name = marker_name(marker.ns, marker.id)
    if marker.action == DELETEALL:
        prefix = f'{marker.ns}/' if marker.ns else ''
        for existing in [n for n in obstacles if n.startswith(prefix)]:
            del obstacles[existing]
    elif marker.action == DELETE:
        obstacles.pop(name, None)
    elif marker.action == ADD:
        if name not in obstacles and len(obstacles) >= MAX_OBSTACLES:
            raise InvalidInputError(
                f"marker '{name}' would be obstacle {len(obstacles) + 1}: the scene holds at "
                f'most {MAX_OBSTACLES} (delete some first)')
        if robot.has_link(name):
            raise InvalidInputError(
                f"marker '{name}' has the name of a robot link: names must differ so that "
                'errors say which one collides')
        obstacles[name] = _marker_obstacle(marker, base_link)  # an existing name keeps its place
    else:
        raise InvalidInputError(f"marker '{name}' has action {marker.action}: only ADD (0), "
                                'DELETE (2) and DELETEALL (3)')


def apply_markers(scene, markers, base_link):
    """
    Apply ``markers`` (in order) to ``scene``.

    Returns ``(new scene, refusals)``: ``scene`` changed by ``markers``, and one reason per
    refused marker, naming it; the others apply. The new scene is built once, whatever the
    number of markers (``scene`` itself when none changed anything).
    """
    obstacles = OrderedDict((o.name, o) for o in scene.obstacles)
    before = list(obstacles.items())
    refusals = []
    for marker in markers:
        try:
            _apply_marker(obstacles, marker, scene.robot, base_link)
        except InvalidInputError as error:
            refusals.append(str(error))
        except Exception as error:  # whatever one marker holds, it alone is refused
            name = marker_name(getattr(marker, 'ns', ''), getattr(marker, 'id', '?'))
            refusals.append(f"marker '{name}' cannot be applied: "
                            f'{type(error).__name__}: {error}')
    after = list(obstacles.items())
    if len(after) == len(before) and all(
            a[0] == b[0] and a[1] is b[1] for a, b in zip(after, before)):
        return scene, refusals
    return scene.with_obstacle_set(obstacles.values()), refusals


class ObstacleTopic:
    """
    The ``~/obstacles`` topic on ``node`` (a TrajNode), which keeps the current scene.

    It hands every change to the node as ``apply(change)``: ``change(current config)``
    returns the new config, or None when the markers changed nothing. The node evaluates it
    under the lock it takes for every configuration change, so that a marker array and a
    parameter or robot_description change that arrive together never undo each other.

    :meth:`configured` puts the current obstacles into a configuration rebuilt from the
    parameters (the scene file is read-only; only the markers change the obstacles), on
    that configuration's robot geometry (a new robot_description brings new geometry).
    """

    def __init__(self, node, apply):
        self.node = node
        self.apply = apply
        self.scene = node.config.scene
        self.refusals = []
        self.subscription = None
        if self.scene is None:
            return
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
        from rclpy.qos import QoSProfile
        from visualization_msgs.msg import MarkerArray

        from . import qos

        # One array at a time, in order: each change builds on the scene the last one left.
        # Reliable, keep last 100, volatile; qos_overrides apply as on every endpoint.
        self.subscription = node.create_subscription(
            MarkerArray, '~/obstacles', self._on_markers, QoSProfile(depth=100),
            callback_group=MutuallyExclusiveCallbackGroup(),
            qos_overriding_options=qos.overrides())

    def configured(self, config):
        """
        Return ``config`` with the current obstacles on ``config.scene``'s robot.

        ``config.scene`` is the scene file on the robot of ``config.robot_description``; its
        robot and settings stay, its obstacles become the current ones (the markers' edits
        included). The result becomes the current scene. Call it under the node's lock.
        """
        if self.scene is None or config.scene is None or config.scene is self.scene:
            return config
        scene = config.scene.with_obstacle_set(self.scene.obstacles)
        if scene.key == self.scene.key:
            scene = self.scene  # the same content: keep the scene (and its engine) in use
        self.scene = scene
        return replace(config, scene=scene)

    def _on_markers(self, message):
        try:
            self._update(message)
        except Exception as error:  # the node stays up whatever a message holds
            self.node.get_logger().error(f'~/obstacles: {type(error).__name__}: {error}')

    def _update(self, message):
        self.apply(partial(self._with_markers, message.markers))

    def _with_markers(self, markers, config):
        """Return ``config`` with ``markers`` applied to the current scene (None: unchanged)."""
        scene, refusals = apply_markers(self.scene, markers, config.base_link)
        self.refusals.extend(refusals)
        for reason in refusals:
            self.node.get_logger().warning(f'~/obstacles: {reason}')
        if scene.key == self.scene.key:
            return None
        self.scene = scene
        self.node.get_logger().info(
            f"~/obstacles: scene now {', '.join(scene.obstacle_names) or 'empty'}")
        return replace(config, scene=scene)
