"""
The ``robot_description`` topic, beside the ``robot_description`` parameter.

The topic is std_msgs/String, transient_local, as ros2_control's controller manager
subscribes it.

A description that arrives replaces the parameter's (and any earlier one) **between goals**:
while a goal is being planned, is scheduled or moves the robot, it waits, and it is applied
as soon as the node is at rest with nothing queued. Applying it re-reads the joint limits
(position ranges and URDF velocities, under the precedence of :mod:`.joint_limits`), the
Cartesian chain and the collision geometry, exactly as the parameter would at start-up.

Each description gets statuses on ``~/status`` with goal_id ``robot_description``: ``deferred``
when it has to wait for the motion to end, then ``applied``, or ``refused`` with the reason
(e.g. a joint of ``joint_names`` missing from it), in which case the model in use stays.
"""

import threading

from std_msgs.msg import String

from . import parameters, qos
from .goal_state import GoalStatus, WARN
from ..core import InvalidInputError

STATUS_ID = 'robot_description'
# How often (s) a waiting description looks whether the node is at rest.
POLL_S = 0.05


class RobotDescriptionTopic:
    """
    Subscribes ``topic`` on ``node`` (a TrajNode) for new robot descriptions.

    ``apply(config)`` installs a new config; ``emit(status)`` publishes a :class:`GoalStatus`.
    """

    def __init__(self, node, apply, emit, topic='robot_description', callback_group=None,
                 initial=None):
        from rclpy.clock import Clock, ClockType

        self.node, self.apply, self.emit = node, apply, emit
        # the topic's description in use, or None (the parameter's)
        self.description = initial
        self._pending = None
        self._lock = threading.Lock()
        self.subscription = node.create_subscription(
            String, topic, self._on_description, qos.fresh(qos.ROBOT_DESCRIPTION_QOS),
            callback_group=callback_group, qos_overriding_options=qos.overrides())
        self.timer = node.create_timer(POLL_S, self._apply_pending,
                                       callback_group=callback_group,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def overrides(self):
        """Return the parameter values the topic replaces (for every later config)."""
        return {} if self.description is None else {'robot_description': self.description}

    def _on_description(self, msg):
        with self._lock:
            if msg.data == self.description:
                return  # the one in use (latched again for a new subscription)
            self._pending = msg.data
        if not self._apply_pending():
            self.emit(GoalStatus(STATUS_ID, 'deferred', reason='a goal is in progress: the '
                                 'description is applied when the robot is at rest'))

    def _apply_pending(self):
        """
        Apply the waiting description if the node is between goals.

        Returns True when nothing waits any more.
        """
        with self._lock:
            description = self._pending
            if description is None:
                return True
            if not self.node.runner.idle:
                return False
            self._pending = None
            params = parameters.values(self.node)
            params['robot_description'] = description
            try:
                config = parameters.make_config(params)
            except InvalidInputError as error:
                self.emit(GoalStatus(STATUS_ID, 'refused', WARN,
                                     reason=f'{error}; the model in use stays'))
                return True
            self.description = description
            self.apply(config)
        self.emit(GoalStatus(STATUS_ID, 'applied',
                             reason=f'{len(description)} characters: limits and chain re-read'))
        return True

    def destroy(self):
        self.node.destroy_timer(self.timer)
        self.node.destroy_subscription(self.subscription)
