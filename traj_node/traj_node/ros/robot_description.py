"""
The ``robot_description`` topic, beside the ``robot_description`` parameter.

The topic is std_msgs/String, transient_local, as ros2_control's controller manager
subscribes it.

A description that arrives replaces the parameter's (and any earlier one) **between goals**:
while a goal is being planned, is scheduled or moves the robot, it waits, and it is applied
as soon as the node is at rest with nothing queued. Applying it re-reads the joint limits
(position ranges and URDF velocities, under the precedence of :mod:`.joint_limits`), the
Cartesian chain and the collision geometry, exactly as the parameter would at start-up; the
obstacles that ``~/obstacles`` markers left stay, now checked against the new geometry.

Each description gets statuses on ``~/status`` with goal_id ``robot_description``: ``deferred``
when it has to wait for the motion to end, then ``applied``, or ``refused`` with the reason
(e.g. a joint of ``joint_names`` missing from it, or a file that is not UTF-8 text), in which
case the model in use stays. An unexpected error in applying it refuses it the same way (its
reason says ``internal error``, and it is logged): no description ends the node.
"""

from functools import partial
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

    ``apply(change)`` installs a new config: ``change(current config)`` returns it, under the
    lock the node takes for every configuration change, so that the parameters are read, the
    config built and handed to the runner in one step that no parameter or marker change
    interleaves. ``emit(status)`` publishes a :class:`GoalStatus`.
    """

    def __init__(self, node, apply, emit, topic='robot_description', callback_group=None,
                 initial=None):
        from rclpy.clock import Clock, ClockType

        self.node, self.apply, self.emit = node, apply, emit
        # the topic's description in use, or None (the parameter's)
        self.description = initial
        self._pending = None  # (arrival number, description) waiting to be applied
        self._received = 0  # descriptions received so far
        self._applied = 0  # the arrival number of the description in use
        self._lock = threading.Lock()
        self.subscription = node.create_subscription(
            String, topic, self._on_description, qos.fresh(qos.ROBOT_DESCRIPTION_QOS),
            callback_group=callback_group, qos_overriding_options=qos.overrides())
        self.timer = node.create_timer(POLL_S, self._apply_pending,
                                       callback_group=callback_group,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def overrides(self):
        """Return the parameter values the topic replaces (for every later config)."""
        with self._lock:
            return {} if self.description is None else {'robot_description': self.description}

    def reconcile(self, config):
        """
        Apply the description in use again if ``config`` was built without it.

        ``config`` comes from a parameter change, built from :meth:`overrides` before the
        node's lock was taken: a description applied meanwhile is missing from it. It is
        then queued again, and applied (over the parameters as they are by then) as soon as
        the node is at rest. Called under the node's lock.
        """
        with self._lock:
            if (self.description is not None and config.robot_description != self.description
                    and self._pending is None):
                self._received += 1
                self._pending = (self._received, self.description)

    def _on_description(self, msg):
        with self._lock:
            if msg.data == self.description and self._pending is None:
                return  # the one in use (latched again for a new subscription)
            self._received += 1
            self._pending = (self._received, msg.data)
        if not self._apply_pending():
            self.emit(GoalStatus(STATUS_ID, 'deferred', reason='a goal is in progress: the '
                                 'description is applied when the robot is at rest'))

    def _apply_pending(self):
        """
        Apply the waiting description if the node is between goals.

        Returns True when nothing waits any more.
        """
        with self._lock:
            pending = self._pending
            if pending is None:
                return True
            if not self.node.runner.idle:
                return False
            self._pending = None
        applied = []
        try:
            self.apply(partial(self._configured, *pending, applied))
        except Exception as error:  # an input or a bug: refused, and the node stays up
            if not isinstance(error, InvalidInputError):
                error = f'internal error: {type(error).__name__}: {error}'
                self.node.get_logger().error(f'robot_description refused: {error}')
            self.emit(GoalStatus(STATUS_ID, 'refused', WARN,
                                 reason=f'{error}; the model in use stays'))
            return True
        if applied:
            self.emit(GoalStatus(STATUS_ID, 'applied', reason=f'{len(pending[1])} characters: '
                                 'limits, chain and collision geometry re-read'))
        return True

    def _configured(self, number, description, applied, current):
        """
        Return the config of ``description`` over the parameters as they are now.

        None when a description that arrived later is in use already. Raises
        InvalidInputError, changing nothing, for a description the node cannot use. Called
        under the node's lock.
        """
        with self._lock:
            if number < self._applied:
                return None
        params = parameters.values(self.node)
        params['robot_description'] = description
        config = parameters.make_config(params)
        obstacles = getattr(self.node, 'obstacles', None)
        if obstacles is not None:
            # The obstacles the markers left, on the new collision geometry (raises for an
            # obstacle named as a link of the new model).
            config = obstacles.configured(config)
        with self._lock:
            self.description = description
            self._applied = number
        applied.append(number)
        return config

    def destroy(self):
        self.node.destroy_timer(self.timer)
        self.node.destroy_subscription(self.subscription)
