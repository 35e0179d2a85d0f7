"""
Joint limits from a URDF (``robot_description``), in the manner of MoveIt.

The URDF ``<limit>`` element gives each joint's position range (``lower``/``upper``) and its
velocity limit (``velocity``); acceleration and jerk are not part of URDF, so (as in MoveIt's
``joint_limits.yaml``) they come from parameters. Parameters override what the URDF says.
Pure Python (urdf_parser_py), no ROS imports.
"""

import contextlib
import io

import numpy as np

from ..core import InvalidInputError


def parse_urdf(xml):
    """Parse an XML string into a urdf_parser_py robot; InvalidInputError names the reason."""
    from urdf_parser_py.urdf import URDF  # lazily: only nodes given a robot_description need it

    # urdf_parser_py prints unknown-tag warnings to stderr; they are noise here.
    with contextlib.redirect_stderr(io.StringIO()):
        try:
            return URDF.from_xml_string(xml)
        except Exception as error:  # its parser raises a mix of builtin exceptions
            raise InvalidInputError(f'robot_description is not a valid URDF: {error}') from None


def joint_limits_from_urdf(xml, joint_names):
    """
    Velocity and position limits of ``joint_names`` from URDF text.

    :returns: ``(max_velocity (n,), position_limits (n, 2))``; NaN velocity where the URDF gives
        none (or 0), ``(-inf, inf)`` for continuous joints or when no ``<limit>`` is given.
    :raises InvalidInputError: when the XML does not parse or a joint is not in it.
    """
    robot = parse_urdf(xml)
    joints = {joint.name: joint for joint in robot.joints}
    velocity = np.full(len(joint_names), np.nan)
    positions = np.tile([-np.inf, np.inf], (len(joint_names), 1))
    for j, name in enumerate(joint_names):
        if name not in joints:
            raise InvalidInputError(
                f"joint_names[{j}] '{name}' is not a joint of robot_description "
                f"(known: {', '.join(sorted(joints))})"
            )
        joint, limit = joints[name], joints[name].limit
        if limit is None:
            continue
        if limit.velocity:
            velocity[j] = float(limit.velocity)
        if joint.type != 'continuous' and limit.lower is not None and limit.upper is not None \
                and limit.lower < limit.upper:
            positions[j] = (float(limit.lower), float(limit.upper))
    return velocity, positions
