"""
The robot of a URDF, parsed once: :class:`RobotModel`.

One model answers what the layers used to read from the URDF each on their own: the joints
with their types and limits (the node's limits), the kinematic chain between two links (the
Cartesian planner) and, through :meth:`traj_node.collision.RobotGeometry.from_urdf`, the
collision geometry. :meth:`RobotModel.from_urdf` keeps the last few models by their text, so
that the node's parameter checks, the planning worker and the CLI parse a description once
however often they ask for it.
"""

from collections import OrderedDict
import os
import threading

import numpy as np

from ..core import InvalidInputError

MOVABLE = ('revolute', 'continuous', 'prismatic')
CACHED_MODELS = 8

_models = OrderedDict()
_models_lock = threading.Lock()


def _parse(text, field):
    """Return the urdf_parser_py robot of URDF ``text``; ``field`` names it in errors."""
    from urdf_parser_py import xml_reflection
    from urdf_parser_py.urdf import URDF

    messages = []
    previous = xml_reflection.core.on_error
    # urdf_parser_py writes warnings for tags it does not know (gazebo, ros2_control)
    # straight to stderr; they are harmless here, so collect them instead.
    xml_reflection.core.on_error = messages.append
    try:
        robot = URDF.from_xml_string(text.encode('utf-8') if text.startswith('<?xml') else text)
    except Exception as error:  # the parser raises bare exceptions on malformed XML
        raise InvalidInputError(f'{field} cannot be parsed: {error}') from error
    finally:
        xml_reflection.core.on_error = previous
    return robot


def _text_and_directory(urdf, field):
    """
    Return ``(text, directory)`` of ``urdf`` (XML text or a file path).

    The directory, where the URDF's relative paths start, is the file's, or the working
    directory for XML text. InvalidInputError names ``field`` and the file when it is missing,
    unreadable or not UTF-8 text.
    """
    text, directory = str(urdf), os.getcwd()
    if not text.lstrip().startswith('<'):
        if not os.path.isfile(text):
            raise InvalidInputError(
                f"{field} is '{text}': neither URDF XML text nor an existing file")
        directory = os.path.dirname(os.path.abspath(text))
        path = text
        try:
            with open(path, encoding='utf-8') as stream:
                text = stream.read()
        except OSError as error:
            raise InvalidInputError(
                f"{field} is '{path}': the file cannot be read: {error.strerror or error}"
            ) from None
        except UnicodeDecodeError as error:
            raise InvalidInputError(
                f"{field} is '{path}': the file is not UTF-8 text (byte {error.start}: "
                f'{error.reason})') from None
    return text, directory


class RobotModel:
    """
    A URDF parsed once: its links, joints and joint limits, and its chains.

    ``urdf`` is the urdf_parser_py robot, ``directory`` where its relative mesh paths start,
    ``joints`` joint name -> urdf_parser_py joint (URDF order), ``links`` link name ->
    urdf_parser_py link.
    """

    def __init__(self, robot, directory):
        self.urdf = robot
        self.directory = directory
        self.joints = {joint.name: joint for joint in robot.joints}
        self.links = {link.name: link for link in robot.links}

    @classmethod
    def from_urdf(cls, urdf, field='robot.urdf'):
        """
        Return the model of ``urdf`` (XML text, a file path, or a RobotModel as it is).

        The last :data:`CACHED_MODELS` models are kept by their text and directory, so a
        description asked for again is not parsed again. Raises InvalidInputError naming
        ``field`` when the text is neither XML nor a file, or does not parse.
        """
        if isinstance(urdf, cls):
            return urdf
        key = _text_and_directory(urdf, field)
        with _models_lock:
            model = _models.get(key)
            if model is not None:
                _models.move_to_end(key)
                return model
        text, directory = key
        model = cls(_parse(text, field), directory)
        with _models_lock:
            _models[key] = model
            while len(_models) > CACHED_MODELS:
                _models.popitem(last=False)
        return model

    @property
    def name(self):
        """Return the robot's name in the URDF."""
        return self.urdf.name

    @property
    def movable_joint_names(self):
        """Return the revolute, continuous and prismatic joints, in URDF order."""
        return [name for name, joint in self.joints.items() if joint.type in MOVABLE]

    def joint_limits(self, joint_names, field='robot_description'):
        """
        Return the velocity and position limits of ``joint_names``.

        The ``<limit>`` element gives each joint's position range (``lower``/``upper``) and
        its velocity limit; acceleration and jerk are not part of URDF, so (as in MoveIt's
        ``joint_limits.yaml``) they come from elsewhere, and the node's parameters override
        what the URDF says.

        :returns: ``(max_velocity (n,), position_limits (n, 2))``; NaN velocity where the
            URDF gives none (or 0), ``(-inf, inf)`` for continuous joints or when no
            ``<limit>`` bounds the position.
        :raises InvalidInputError: when a joint is not in the URDF.
        """
        velocity = np.full(len(joint_names), np.nan)
        positions = np.tile([-np.inf, np.inf], (len(joint_names), 1))
        for j, name in enumerate(joint_names):
            if name not in self.joints:
                raise InvalidInputError(
                    f"joint_names[{j}] '{name}' is not a joint of {field} "
                    f"(known: {', '.join(sorted(self.joints))})"
                )
            joint = self.joints[name]
            limit = joint.limit
            if limit is None:
                continue
            if limit.velocity:
                velocity[j] = float(limit.velocity)
            if joint.type != 'continuous' and limit.lower is not None \
                    and limit.upper is not None and limit.lower < limit.upper:
                positions[j] = (float(limit.lower), float(limit.upper))
        return velocity, positions

    def chain(self, base_link, tip_link):
        """Return the :class:`~.chain.KinematicChain` from ``base_link`` to ``tip_link``."""
        from .chain import KinematicChain

        return KinematicChain.from_urdf(self, base_link, tip_link)
