"""
The node's QoS profiles, and the ``qos_overrides`` every endpoint accepts.

=========================  ==========================================  =====================
endpoint                   default                                     why
=========================  ==========================================  =====================
pub ``~/setpoint``         reliable, volatile, keep last 5             a controller wants the
                                                                       newest setpoint; a few
                                                                       cover a delivery
                                                                       hiccup, no backlog
pub ``~/joint_trajectory`` reliable, transient_local, keep last 1      a late subscriber gets
                                                                       the plan in force
pub ``~/status``           reliable, transient_local, keep last 1000   every change, in order,
                                                                       through a burst; a late
                                                                       transient_local
                                                                       subscriber gets the
                                                                       latest ones
sub ``~/joint_goal``,      reliable, volatile, keep last 1000          a burst of goals is
``~/cartesian_goal``                                                   queued, not dropped
sub ``joint_states``       best effort, volatile, keep last 10         takes reliable and
                                                                       best-effort drivers
                                                                       alike; only the newest
                                                                       reading counts
sub ``robot_description``  reliable, transient_local, keep last 1      as ros2_control's
                                                                       controller manager: the
                                                                       publisher's latched
                                                                       description arrives
pub ``/diagnostics``       reliable, volatile, keep last 10            as diagnostic_updater's
sub ``~/obstacles``        reliable, volatile, keep last 100           marker arrays in order,
                                                                       each on the last
=========================  ==========================================  =====================

Reliable publishers serve reliable and best-effort subscribers; transient_local ones serve
volatile subscribers too (e.g. a joint_trajectory_controller's). Each endpoint's history,
depth, reliability and durability can be overridden at start-up, as rclpy's
QoSOverridingOptions define: e.g.
``-p qos_overrides./traj_node/setpoint.publisher.depth:=1`` or, in a parameter file,
``qos_overrides: {/traj_node/setpoint: {publisher: {reliability: best_effort}}}``.
"""

import copy

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions, QoSPolicyKind

RELIABLE, BEST_EFFORT = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
TRANSIENT_LOCAL = DurabilityPolicy.TRANSIENT_LOCAL

SETPOINT_DEPTH = 5
SETPOINT_QOS = QoSProfile(depth=SETPOINT_DEPTH, reliability=RELIABLE)
PLAN_QOS = QoSProfile(depth=1, reliability=RELIABLE, durability=TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(depth=1000, reliability=RELIABLE, durability=TRANSIENT_LOCAL)
# Goals are kept until the intake takes them: a burst of 200 goals/s for 5 s fits.
GOAL_QUEUE_DEPTH = 1000
GOAL_QOS = QoSProfile(depth=GOAL_QUEUE_DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=RELIABLE)
JOINT_STATES_QOS = QoSProfile(depth=10, reliability=BEST_EFFORT)
ROBOT_DESCRIPTION_QOS = QoSProfile(depth=1, reliability=RELIABLE, durability=TRANSIENT_LOCAL)


def fresh(profile):
    """
    Return a copy of ``profile`` to create an endpoint with.

    rclpy applies the ``qos_overrides`` by setting them on the profile it is given, which on a
    shared default would carry one node's override to every endpoint created after it in the
    process.
    """
    return copy.copy(profile)


def overrides():
    """
    Return the QoSOverridingOptions every endpoint is created with.

    History, depth, reliability and durability are overridable.
    """
    return QoSOverridingOptions([QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH,
                                 QoSPolicyKind.RELIABILITY, QoSPolicyKind.DURABILITY])


def override_parameters(node):
    """
    Return the ``qos_overrides.*`` parameter overrides ``node`` was given.

    They are for an internal node of its own (e.g. the one taking joint_states), which takes
    them as well.
    """
    given = getattr(node, '_parameter_overrides', {}) or {}
    return [parameter for name, parameter in given.items() if name.startswith('qos_overrides.')]
