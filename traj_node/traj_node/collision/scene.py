r"""
The collision scene: the robot's geometry, the obstacles around it and the check settings.

A configuration :math:`q` is **in collision** when a padded robot link touches an obstacle
or another padded link it may collide with. With padding :math:`p` and fcl's distance
:math:`d \ge 0` between two shapes (0 when they overlap: no depth is measured), the
**clearance** of a pair is

.. math:: c = d - p \;\text{(link, obstacle)}, \qquad c = d - 2p \;\text{(link, link)},

i.e. the distance between the padded shapes (each robot shape grown by :math:`p` in every
direction), and :math:`q` collides when some pair has :math:`c \le 0`. The clearance of a
configuration is the smallest over its pairs.

Pairs never checked: two links with no planned joint between them (their relative pose is
fixed), a link and the nearest link above it that has geometry (adjacent links touch at their
joint), and the pairs in ``disable_collisions`` (the SRDF's idea): two links, or a link and
an obstacle.

The checks themselves (a numpy broad phase over covering spheres, then python-fcl's exact
distances where it cannot decide) are in :mod:`.engine`.

Scene YAML (:func:`load_scene`; every key optional)::

    frame: base_link            # obstacles are in the robot's base_link (checked when given)
    padding: 0.01               # m, grows every robot collision shape (default 0)
    resolution: 0.005           # m, largest move of any robot point between two checks
                                # (1e-4 to 0.1)
    disable_collisions:         # pairs never checked: two links, or a link and an obstacle
      - [link1, link3]
      - [base_link, table]
    obstacles:
      - name: table             # unique; errors and markers name obstacles by it
        type: box               # box | sphere | cylinder | mesh
        size: [1.0, 1.0, 0.05]  # box edges (x, y, z), m
        position: [0.5, 0.0, -0.025]
        orientation: [0, 0, 0, 1]   # quaternion (x, y, z, w); or rpy: [roll, pitch, yaw]
      - {name: ball, type: sphere, radius: 0.1, position: [0.4, 0.3, 0.2]}
      - {name: post, type: cylinder, radius: 0.05, length: 0.6, position: [0.3, -0.3, 0.3]}
      - {name: part, type: mesh, file: part.stl, scale: [0.001, 0.001, 0.001]}

Shapes are centred on their pose (a cylinder's axis is its z); a mesh file is relative to
the scene file and needs ``trimesh``. Sizes, the padding and every coordinate of a position
or a mesh vertex are at most :data:`~.geometry.MAX_EXTENT` (1e6 m) in magnitude.

A :class:`Scene` is immutable and pickles as plain data (no fcl objects), so it crosses into
the node's planning worker; its fcl objects are built on first use and kept per process,
keyed by the scene's content (:attr:`Scene.key`).
"""

from collections import OrderedDict
from dataclasses import dataclass
import hashlib
import math
import os
import threading

import numpy as np

from . import geometry
from ..core import finite_array, InvalidInputError

DEFAULT_RESOLUTION = 0.005
# The finest resolution a scene takes, m: a C-space segment of a metre is then checked in
# 1e4 steps (a resolution of 1e-9 m made one segment check take hours).
MIN_RESOLUTION = 1e-4
# The coarsest, m: between two checks 0.1 m of any robot point's travel goes unseen already
# (a resolution of 5, meant as 5 mm, let a trajectory through an obstacle pass in 10 checks).
MAX_RESOLUTION = 0.1
# The most obstacles a scene holds (scene file and markers together): the broad phase
# compares every robot element with every obstacle, so its cost grows with their number.
MAX_OBSTACLES = 1000
# A scene source ending so is a file name (else YAML text, unless such a file exists).
SCENE_SUFFIXES = ('.yaml', '.yml', '.json')
SCENE_KEYS = ('frame', 'padding', 'resolution', 'disable_collisions', 'obstacles')
OBSTACLE_FIELDS = {
    'box': ('size',), 'sphere': ('radius',), 'cylinder': ('radius', 'length'),
    'mesh': ('file', 'scale'),
}
POSE_FIELDS = ('position', 'orientation', 'rpy')
# Engines (fcl objects) kept per process: a node's scene changes rarely, but each change
# makes a new one.
ENGINE_CACHE_SIZE = 4


@dataclass(frozen=True)
class Contact:
    r"""
    The pair of a collision or of the smallest clearance.

    ``link`` is a robot link; ``obstacle`` the obstacle's name, or None for a self-collision
    with ``other_link``; ``clearance`` (m) the pair's clearance (:math:`\le 0`: touching).
    """

    link: str
    obstacle: str = None
    other_link: str = None
    clearance: float = 0.0

    def describe(self):
        """``link 'a' collides with obstacle 'b'`` (or ``with link 'c'``)."""
        other = (f"obstacle '{self.obstacle}'" if self.obstacle is not None
                 else f"link '{self.other_link}'")
        return f"link '{self.link}' collides with {other}"

    def nearest(self):
        """``link 'a' and obstacle 'b'`` (or ``link 'c'``), for clearance reports."""
        other = (f"obstacle '{self.obstacle}'" if self.obstacle is not None
                 else f"link '{self.other_link}'")
        return f"link '{self.link}' and {other}"


class Obstacle:
    """A named shape at ``pose`` (4, 4) in the robot's base_link."""

    __slots__ = ('name', 'shape', 'pose')

    def __init__(self, name, shape, pose=None):
        if not isinstance(name, str) or not name:
            raise InvalidInputError(f'obstacle name must be a non-empty string, got {name!r}')
        self.name = name
        self.shape = shape
        self.pose = np.eye(4) if pose is None else np.asarray(pose, dtype=float)
        if self.pose.shape != (4, 4) or not np.isfinite(self.pose).all():
            raise InvalidInputError(f"obstacle '{name}' has a pose that is not a finite (4, 4)")
        geometry.within_extent(self.pose[:3, 3], f"obstacle '{name}' position")

    def __getstate__(self):
        return self.name, self.shape, self.pose

    def __setstate__(self, state):
        self.name, self.shape, self.pose = state

    def __repr__(self):
        return f'Obstacle({self.name!r}, {self.shape!r}, at {self.pose[:3, 3].tolist()})'

    @classmethod
    def from_dict(cls, data, field='obstacles[0]', directory=None):
        """Build an obstacle from its scene-YAML mapping (see the module docstring)."""
        if not isinstance(data, dict):
            raise InvalidInputError(f'{field} must be a mapping, got {data!r}')
        name = data.get('name')
        if not isinstance(name, str) or not name:
            raise InvalidInputError(f'{field}.name is {name!r}: must be a non-empty string')
        kind = data.get('type')
        if not isinstance(kind, str) or kind not in OBSTACLE_FIELDS:
            raise InvalidInputError(
                f"{field}.type is {kind!r} (obstacle '{name}'): must be one of "
                f"{', '.join(OBSTACLE_FIELDS)}")
        known = ('name', 'type') + OBSTACLE_FIELDS[kind] + POSE_FIELDS
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise InvalidInputError(
                f'{field}.{unknown[0]} is not a field of a {kind} obstacle '
                f"(known: {', '.join(known)})")
        for key in OBSTACLE_FIELDS[kind]:
            if key != 'scale' and data.get(key) is None:
                raise InvalidInputError(f"{field}.{key} is missing (obstacle '{name}', {kind})")
        if kind == 'box':
            shape = geometry.box(data['size'], f'{field}.size')
        elif kind == 'sphere':
            shape = geometry.sphere(data['radius'], f'{field}.radius')
        elif kind == 'cylinder':
            shape = geometry.cylinder(data['radius'], data['length'], field)
        else:
            path = str(data['file'])
            if not os.path.isabs(path):
                path = os.path.join(directory or os.getcwd(), path)
            shape = geometry.mesh_from_file(path, data.get('scale', 1.0), f'{field}.file',
                                            f'{field}.scale')
        return cls(name, shape, pose_from_dict(data, field))

    def to_dict(self):
        """Return the scene-YAML mapping of a primitive obstacle (position + quaternion)."""
        from ..cartesian.poses import quaternion

        data = {'name': self.name, 'type': self.shape.kind}
        if self.shape.kind == 'box':
            data['size'] = list(self.shape.dimensions)
        elif self.shape.kind == 'sphere':
            data['radius'] = self.shape.dimensions[0]
        elif self.shape.kind == 'cylinder':
            data['radius'], data['length'] = self.shape.dimensions
        else:
            data['file'] = self.shape.source
        data['position'] = self.pose[:3, 3].tolist()
        data['orientation'] = quaternion(self.pose[:3, :3]).tolist()
        return data


def pose_from_dict(data, field):
    """(4, 4) from ``position`` (default 0) and ``orientation`` (x, y, z, w) or ``rpy``."""
    from ..cartesian.poses import rotation_matrix, unit_quaternion

    T = np.eye(4)
    if data.get('position') is not None:
        T[:3, 3] = geometry.within_extent(
            finite_array(data['position'], f'{field}.position', shape=(3,)),
            f'{field}.position')
    if data.get('orientation') is not None and data.get('rpy') is not None:
        raise InvalidInputError(f'{field} gives orientation and rpy: give one of them')
    if data.get('orientation') is not None:
        T[:3, :3] = rotation_matrix(unit_quaternion(data['orientation'],
                                                    f'{field}.orientation'))
    elif data.get('rpy') is not None:
        from ..cartesian.poses import origin_transform

        rpy = finite_array(data['rpy'], f'{field}.rpy', shape=(3,))
        T[:3, :3] = origin_transform([0.0, 0.0, 0.0], rpy)[:3, :3]
    return T


def _non_negative(value, field, upper):
    # YAML's true / false are no lengths (float() would take them as 1 and 0), nor text.
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise InvalidInputError(f'{field} is {value!r}: must be a number (m)')
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{field} is {value!r}: must be a number (m)') from None
    if not math.isfinite(number) or number < 0:
        raise InvalidInputError(f'{field} is {value!r}: must be a finite number >= 0 (m)')
    if number > upper:
        raise InvalidInputError(f'{field} is {number:g}: must be at most {upper:g} m')
    return number


def disabled_pair(pair, robot, field):
    """
    Return the frozenset of a ``disable_collisions`` entry; raise InvalidInputError if bad.

    An entry is a list (or tuple) of two names, at least one of them a link of ``robot``
    (the other a link or an obstacle). ``field`` names the entry in the message.
    """
    rule = 'must be a pair of names [a, b]: two links, or a link and an obstacle'
    # A bare name, a number, null or a mapping is no pair (list() of a mapping would take
    # its keys, of a string its letters).
    if not isinstance(pair, (list, tuple)):
        raise InvalidInputError(f'{field} is {pair!r}: {rule}')
    names = list(pair)
    if len(names) != 2 or not all(isinstance(n, str) for n in names):
        raise InvalidInputError(f'{field} is {pair!r}: {rule}')
    if not any(robot.has_link(n) for n in names):
        raise InvalidInputError(
            f'{field} is {names}: at least one must be a robot link '
            f"(links: {', '.join(robot.link_names)})")
    return frozenset(names)


class Scene:
    """
    The robot's geometry, the obstacles and the check settings (immutable).

    :param robot: a :class:`~traj_node.collision.robot.RobotGeometry`.
    :param obstacles: :class:`Obstacle` s with unique names, at most :data:`MAX_OBSTACLES`.
    :param padding: m >= 0 grown onto every robot shape, at most
        :data:`~.geometry.MAX_EXTENT`.
    :param resolution: m from :data:`MIN_RESOLUTION` to :data:`MAX_RESOLUTION`, the largest
        move of any robot point between two checks of a trajectory or a C-space segment.
    :param disable_collisions: pairs ``(a, b)`` never checked: two link names, or a link
        and an obstacle name (the obstacle need not exist yet: markers may add it later).
    """

    def __init__(self, robot, obstacles=(), *, padding=0.0, resolution=DEFAULT_RESOLUTION,
                 disable_collisions=()):
        self.robot = robot
        self.padding = _non_negative(padding, 'padding', geometry.MAX_EXTENT)
        self.resolution = _non_negative(resolution, 'resolution', math.inf)
        if self.resolution < MIN_RESOLUTION:
            raise InvalidInputError(f'resolution is {self.resolution:g}: must be at least '
                                    f'{MIN_RESOLUTION:g} m')
        if self.resolution > MAX_RESOLUTION:
            raise InvalidInputError(
                f'resolution is {self.resolution:g}: must be at most {MAX_RESOLUTION:g} m '
                '(the largest move of any robot point between two checks, in metres: 5 mm '
                'is 0.005)')
        obstacles = list(obstacles)
        if len(obstacles) > MAX_OBSTACLES:
            raise InvalidInputError(
                f'the scene has {len(obstacles)} obstacles: at most {MAX_OBSTACLES} '
                '(every check compares each robot shape with each obstacle)')
        by_name = OrderedDict()
        for obstacle in obstacles:
            if obstacle.name in by_name:
                raise InvalidInputError(
                    f"obstacle '{obstacle.name}' is given twice: names must be unique")
            if robot.has_link(obstacle.name):
                raise InvalidInputError(
                    f"obstacle '{obstacle.name}' has the name of a robot link: names must "
                    'differ so that errors say which one collides')
            by_name[obstacle.name] = obstacle
        self._obstacles = by_name
        self.disable_collisions = frozenset(
            disabled_pair(pair, robot, f'disable_collisions[{k}]')
            for k, pair in enumerate(disable_collisions))
        self._key = None

    # -- plain data ------------------------------------------------------------------------
    def __getstate__(self):
        return {'robot': self.robot, 'obstacles': tuple(self._obstacles.values()),
                'padding': self.padding, 'resolution': self.resolution,
                'disable_collisions': tuple(tuple(sorted(p)) for p in self.disable_collisions)}

    def __setstate__(self, state):
        state = dict(state)
        self.__init__(state.pop('robot'), state.pop('obstacles'), **state)

    def __repr__(self):
        return (f'Scene({len(self.robot.elements)} robot shapes, obstacles '
                f'{list(self._obstacles)}, padding {self.padding:g} m)')

    @property
    def obstacles(self):
        """Return the obstacles, in the order they were given (a tuple)."""
        return tuple(self._obstacles.values())

    @property
    def obstacle_names(self):
        return list(self._obstacles)

    def obstacle(self, name):
        return self._obstacles[name]

    @property
    def key(self):
        """
        Bytes identifying the scene's content: equal keys check alike.

        The robot's position limits are part of it: the sweep bound of a prismatic joint (the
        engine's lever arms) depends on its travel.
        """
        if self._key is None:
            h = hashlib.sha1()
            robot = self.robot
            for value in (robot.origins, robot.axes, robot.joint_columns, robot.parents,
                          robot.position_limits):
                h.update(np.ascontiguousarray(value).tobytes())
            h.update(repr((robot.link_names, robot.joint_types, robot.joint_names)).encode())
            for element in robot.elements:
                h.update(element.link.encode() + element.shape.digest + element.origin.tobytes())
            for obstacle in self._obstacles.values():
                h.update(obstacle.name.encode() + obstacle.shape.digest + obstacle.pose.tobytes())
            h.update(repr((self.padding, self.resolution,
                           sorted(sorted(p) for p in self.disable_collisions))).encode())
            self._key = h.digest()
        return self._key

    # -- changes (new scenes) --------------------------------------------------------------
    def _replace(self, obstacles):
        return Scene(self.robot, obstacles, padding=self.padding, resolution=self.resolution,
                     disable_collisions=tuple(tuple(p) for p in self.disable_collisions))

    def with_obstacles(self, obstacles):
        """
        Return a scene with ``obstacles`` added.

        One with the name of an existing one replaces it.
        """
        merged = OrderedDict(self._obstacles)
        for obstacle in obstacles:
            merged[obstacle.name] = obstacle
        return self._replace(merged.values())

    def with_obstacle_set(self, obstacles):
        """Return a scene of the same robot and settings with exactly ``obstacles``."""
        return self._replace(obstacles)

    def without_obstacles(self, names):
        """Return a scene without the obstacles named (unknown names are ignored)."""
        drop = set(names)
        return self._replace([o for o in self._obstacles.values() if o.name not in drop])

    # -- queries ---------------------------------------------------------------------------
    @property
    def engine(self):
        return _engine(self)

    def robot_positions(self, q, joint_names=None, field='positions'):
        """
        Return the (T, n) configurations in the robot's joint order from ``q`` (T, m).

        The columns of ``q`` are over ``joint_names`` (default: the robot's own order); every
        robot joint must be there.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if joint_names is None or list(joint_names) == self.robot.joint_names:
            if q.shape[1] != self.robot.n_joints:
                raise InvalidInputError(
                    f'{field} has {q.shape[1]} columns: expected {self.robot.n_joints} '
                    f'(joints {self.robot.joint_names})')
            return q
        return q[:, self.robot_columns(
            joint_names, f'among the {field} joints {list(joint_names)}')]

    def robot_columns(self, joint_names, where):
        """
        Return the index in ``joint_names`` of each robot joint, in the robot's joint order.

        A robot joint missing from ``joint_names`` raises InvalidInputError "joint '<name>' of
        the collision model is not <where>".
        """
        index = {name: j for j, name in enumerate(joint_names)}
        missing = [name for name in self.robot.joint_names if name not in index]
        if missing:
            raise InvalidInputError(
                f"joint '{missing[0]}' of the collision model is not {where}")
        return [index[name] for name in self.robot.joint_names]

    def contact(self, q):
        """Return the first :class:`Contact` of configuration ``q`` (n,), or None if it is free."""
        hit = self.engine.first_collision(np.atleast_2d(q))
        return None if hit is None else hit[1]

    def in_collision(self, q):
        """
        Return a (T,) bool, True where a configuration of ``q`` (T, n) collides.

        Every pair is checked with fcl where the broad phase cannot decide.
        """
        return self.engine.collision_mask(np.atleast_2d(q))

    def clearance(self, q):
        """
        Return the clearance, in m, of configuration ``q`` (n,) and its :class:`Contact` pair.

        ``(inf, None)`` when no pair is checked.
        """
        values, contacts = self.engine.clearances(np.atleast_2d(q))
        return float(values[0]), contacts[0]


def load_scene(source, robot, *, directory=None):
    """
    Load a :class:`Scene` from a scene YAML file path, YAML text, or a parsed mapping.

    The path is an existing file, or a name ending in .yaml, .yml or .json.

    ``robot`` is a :class:`~traj_node.collision.robot.RobotGeometry`. Mesh files are relative
    to the scene file (``directory`` for a mapping). InvalidInputError names the field.
    """
    if isinstance(source, Scene):
        return source
    data = source
    if isinstance(source, (str, os.PathLike)):
        import yaml

        text = str(source)
        if os.path.isfile(text) or text.lower().endswith(SCENE_SUFFIXES):
            if not os.path.isfile(text):
                raise InvalidInputError(f"scene file '{text}' does not exist")
            directory = os.path.dirname(os.path.abspath(text))  # meshes: beside the file
            try:
                with open(text, encoding='utf-8') as stream:
                    data = yaml.safe_load(stream)
            except (OSError, UnicodeDecodeError) as error:
                raise InvalidInputError(f"scene file '{text}' cannot be read: {error}") from None
            except yaml.YAMLError as error:
                raise InvalidInputError(
                    f"scene file '{text}' is not valid YAML: {error}") from None
        else:
            try:
                data = yaml.safe_load(text)
            except yaml.YAMLError as error:
                raise InvalidInputError(f'scene is not valid YAML: {error}') from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise InvalidInputError(f'scene must be a mapping, got {type(data).__name__}')
    unknown = sorted(set(data) - set(SCENE_KEYS))
    if unknown:
        raise InvalidInputError(
            f"scene.{unknown[0]} is not a scene field (known: {', '.join(SCENE_KEYS)})")
    frame = data.get('frame')
    if frame is not None and frame != robot.base_link:
        raise InvalidInputError(
            f"scene.frame is '{frame}': obstacles must be given in the robot's base_link "
            f"'{robot.base_link}'")
    obstacles = data.get('obstacles') or []
    if not isinstance(obstacles, list):
        raise InvalidInputError(f'scene.obstacles must be a list, got {obstacles!r}')
    if len(obstacles) > MAX_OBSTACLES:
        raise InvalidInputError(
            f'scene.obstacles has {len(obstacles)} entries: at most {MAX_OBSTACLES} (every '
            'check compares each robot shape with each obstacle)')
    disabled = data.get('disable_collisions') or []
    if not isinstance(disabled, list):
        raise InvalidInputError(f'scene.disable_collisions must be a list, got {disabled!r}')
    for k, pair in enumerate(disabled):
        disabled_pair(pair, robot, f'scene.disable_collisions[{k}]')
    return Scene(
        robot, [Obstacle.from_dict(o, f'scene.obstacles[{k}]', directory)
                for k, o in enumerate(obstacles)],
        padding=data.get('padding', 0.0) if data.get('padding') is not None else 0.0,
        resolution=(data.get('resolution') if data.get('resolution') is not None
                    else DEFAULT_RESOLUTION),
        disable_collisions=disabled)


# -- the engine: fcl objects and pair tables, one per scene content and process ------------
_engines = OrderedDict()
# Threads of one process share the cache (an engine serves several threads: see .engine).
_engines_lock = threading.Lock()


def _engine(scene):
    from .engine import Engine

    key = scene.key
    with _engines_lock:
        engine = _engines.get(key)
        if engine is not None:
            _engines.move_to_end(key)
            return engine
    engine = Engine(scene)  # outside the lock: a mesh scene takes a while to build
    with _engines_lock:
        engine = _engines.setdefault(key, engine)
        _engines.move_to_end(key)
        while len(_engines) > ENGINE_CACHE_SIZE:
            _engines.popitem(last=False)
    return engine
