"""
``traj-plan plan`` with obstacles: the request fields ``robot`` and ``scene``.

A joint-space request may add::

    robot: {urdf: ../urdf/planar_2r_collision.urdf, base_link: base_link}  # path (relative
                                              # to the request file) or URDF XML text
    scene: scene_planar_2r.yaml               # a scene file (relative to the request file),
                                              # or the scene mapping inline (schema in
                                              # traj_node.collision.scene)

With a scene, every plan (whatever its method) is checked against it: a colliding plan is an
error naming the time, the link and the obstacle (exit status 2), and the output adds
``min_clearance`` (m, between the padded robot and the nearest obstacle or link),
``min_clearance_time`` (s), ``min_clearance_link`` and ``min_clearance_with`` (the obstacle or
the other link). Method ``collision_free`` gets the scene as its ``options.scene``.

``--plot-scene OUT.png`` draws the robot at a few instants over the obstacles (top view,
x-y); ``--plot-cspace OUT.png`` (two joints) shades the configurations in collision on a grid
and draws the planned path over them.
"""

import os

from ..core import InvalidInputError

FIELDS = ('robot', 'scene')


class CollisionSetup:
    """The scene of a ``plan`` request (built once; the planner and the check share it)."""

    def __init__(self, scene):
        self.scene = scene

    def check(self, trajectory, result):
        """Raise CollisionError if ``trajectory`` collides; add the clearance to ``result``."""
        from ..collision import check_collisions, min_clearance

        check_collisions(trajectory, self.scene)
        clearance = min_clearance(trajectory, self.scene)
        contact = clearance.contact
        result['min_clearance'] = clearance.value
        result['min_clearance_time'] = clearance.time
        result['min_clearance_link'] = None if contact is None else contact.link
        result['min_clearance_with'] = (None if contact is None else
                                        contact.obstacle or contact.other_link)
        return result


def _robot_geometry(robot, request_dir, joint_names):
    from ..collision.method import robot_from_options

    if not isinstance(robot, dict):
        raise InvalidInputError(f'robot must be a mapping {{urdf, base_link}}, got {robot!r}')
    robot = dict(robot)
    urdf = str(robot.get('urdf') or '')
    if urdf and not urdf.lstrip().startswith('<') and not os.path.isabs(urdf):
        robot['urdf'] = os.path.join(request_dir, urdf)
    return robot_from_options(robot, joint_names)


def prepare(data, request_path):
    """
    Take ``robot`` and ``scene`` out of the request mapping ``data`` (in place).

    Returns a :class:`CollisionSetup`, or None when the request has no scene. For method
    ``collision_free`` the scene goes into ``options.scene``.
    """
    if not any(key in data for key in FIELDS):
        return None
    robot, source = data.pop('robot', None), data.pop('scene', None)
    if source is None:
        raise InvalidInputError('robot is given without scene: give the obstacles too '
                                '(a scene file or mapping)')
    if robot is None:
        raise InvalidInputError("scene is given without robot: the checks need the robot's "
                                'URDF {urdf, base_link}')
    from ..collision import load_scene

    request_dir = os.path.dirname(os.path.abspath(request_path))
    geometry = _robot_geometry(robot, request_dir, data.get('joint_names') or [])
    if isinstance(source, str) and not os.path.isabs(source):
        beside = os.path.join(request_dir, source)  # a file name relative to the request
        if os.path.isfile(beside) or source.lower().endswith(('.yaml', '.yml', '.json')):
            source = beside
    scene = load_scene(source, geometry, directory=request_dir)
    if data.get('method') == 'collision_free':
        options = data.get('options') or {}
        if not isinstance(options, dict):
            raise InvalidInputError(f'options must be a mapping, got {options!r}')
        data['options'] = {**options, 'scene': scene}
    return CollisionSetup(scene)


def write_plots(setup, trajectory, scene_path=None, cspace_path=None, title=None):
    """
    Write the ``--plot-scene`` and ``--plot-cspace`` PNGs.

    A failure raises InvalidInputError naming the flag.
    """
    for flag, path in (('--plot-scene', scene_path), ('--plot-cspace', cspace_path)):
        if path is None:
            continue
        if setup is None:
            raise InvalidInputError(f'{flag} needs a scene: give the request robot and scene')
        from .plot import check_plot_path

        check_plot_path(path, flag)  # a format matplotlib writes, into an existing folder
        try:
            from . import collision_plot

            draw = (collision_plot.plot_scene if flag == '--plot-scene'
                    else collision_plot.plot_cspace)
            draw(trajectory, setup.scene, path, title=title)
        except ImportError as error:
            raise InvalidInputError(f'{flag} needs matplotlib: {error}') from None
        except OSError as error:
            raise InvalidInputError(
                f"{flag} '{path}' cannot be written: {error.strerror or error}") from None
