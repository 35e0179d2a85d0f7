"""
``traj_node_lifecycle``: the node as a ROS 2 managed (lifecycle) node.

The same node as :class:`~.node.TrajNode`, driven by the lifecycle_msgs services
(``~/change_state``, ``~/get_state``, ...), as a launch file's LifecycleNode or nav2's
lifecycle manager drive it:

- **unconfigured**: the parameters that may change at run time (limits, scalings, methods,
  ...) may be set freely; they are checked on configure, which uses their values then. The
  read-only ones (``joint_names``, ``control_rate``, ``robot_description``, ``setpoint_type``
  and the others :data:`.schema.SCHEMA` marks read-only) are refused by rclpy in every state,
  this one too: they change only by restarting the node (one rule for every state; and
  ``joint_names`` decides which ``joint_limits.*`` parameters are declared).
  The ``robot_description`` topic is already listened to, so a latched description is there
  when configure comes;
- **configure** reads the robot and the limits (parameters, ``joint_limits``, the URDF of the
  topic or the parameter) and creates the runner, its workers and the endpoints. Bad
  parameters fail the transition, with the reason in the log, and the node stays
  unconfigured;
- **activate** starts the setpoint stream; goals are taken only while active (others are
  rejected with the reason);
- **deactivate** stops jerk-limited and ends every goal (``stopped``: the running, paused and
  scheduled ones, and those being planned), as a joint_trajectory_controller does on
  deactivate; the stop is streamed until the robot is at rest, then the stream ends;
- **cleanup** and **shutdown** release everything configure created (threads, worker
  processes, publishers, subscriptions, services, timers).

Run: ``traj_node_lifecycle --ros-args --params-file ...`` (``ros2 run traj_node
traj_node_lifecycle`` on a real install), or ``traj_node --ros-args -p lifecycle:=true``.
"""

import sys
import time

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNodeMixin, TransitionCallbackReturn
from rclpy.node import Node
from std_msgs.msg import String

from . import node as node_module
from . import parameters, qos
from .action_goals import NOT_ACTIVE
from ..core import InvalidInputError

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class LifecycleTrajNode(LifecycleNodeMixin, node_module.TrajNode):
    """See the module docstring; ``**kwargs`` go to :class:`rclpy.node.Node`."""

    def __init__(self, node_name='traj_node', **kwargs):
        Node.__init__(self, node_name, **kwargs)
        parameters.declare(self)
        LifecycleNodeMixin.__init__(self, callback_group=ReentrantCallbackGroup())
        self.configured = False
        self.streaming_expected = False
        self._latched = None  # the latest robot_description received before configure
        self._description_sub = self.create_subscription(
            String, 'robot_description', self._on_latched_description,
            qos.fresh(qos.ROBOT_DESCRIPTION_QOS))
        self._own_entities = self._entities()
        self._own_parameters = set(self._parameters)

    def _on_latched_description(self, msg):
        self._latched = msg.data

    def _entities(self):
        return {kind: list(getattr(self, kind)) for kind in (
            'publishers', 'subscriptions', 'services', 'clients', 'timers')}

    # -- transitions ------------------------------------------------------------------------
    def on_configure(self, state):
        try:
            current = self._latched
            self._build(current)
        except (InvalidInputError, ParameterException) as error:
            self.get_logger().error(f'configure failed: {error}')
            self._release()
            return FAILURE
        except Exception as error:  # a bug: say it, stay unconfigured, keep the node up
            self.get_logger().error(f'configure failed: {type(error).__name__}: {error}')
            self._release()
            return FAILURE
        self.runner.refuse_goals(NOT_ACTIVE)  # until activated
        self.configured = True
        hook = getattr(self, 'on_configured', None)
        if hook is not None:  # main()'s simulated robot, when `simulate` asks for one
            hook()
        return SUCCESS

    def on_activate(self, state):
        self.servo.clear()  # a target is taken only once it arrives while active
        self._start_streaming()
        self.streaming_expected = True
        self.runner.refuse_goals(None)
        return super().on_activate(state)

    def on_deactivate(self, state):
        self._deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        self._release()
        return SUCCESS

    def on_shutdown(self, state):
        if self.streaming_expected:
            self._deactivate()
        self._release()
        return SUCCESS

    def _deactivate(self):
        """
        Refuse goals, stop jerk-limited, stream until at rest, then end the stream.

        The jerk-limited stop ends every goal.
        """
        self.streaming_expected = False
        # Before the stop: a goal a callback let through a moment ago is refused when it
        # reaches the runner, not planned after the stop.
        self.runner.refuse_goals(NOT_ACTIVE)
        self.servo.clear()  # servo targets too: refused from now on, a waiting one dropped
        self.runner.stop()
        deadline = time.monotonic() + node_module.SHUTDOWN_BRAKE_S
        while self.runner.moving and self.streamer.running and time.monotonic() < deadline:
            time.sleep(self.config.period_s)
        if self.runner.moving:
            self.get_logger().warning(
                f'deactivate: still moving after {node_module.SHUTDOWN_BRAKE_S:g} s of braking')
        self.streamer.stop()

    def _release(self):
        """Undo :meth:`_build` (whatever part of it ran)."""
        # The action servers and a service.
        for server in ('follow_trajectory', 'cartesian_action', 'plan_service'):
            if getattr(self, server, None) is not None:
                getattr(self, server).destroy()
                setattr(self, server, None)
        if hasattr(self, '_intake_thread'):
            self._stop_intake()
            del self._intake_thread
        if hasattr(self, 'streamer'):
            self.streamer.stop()
            del self.streamer
        if hasattr(self, 'runner'):
            self.runner.close()
            del self.runner
        if hasattr(self, '_status_thread'):
            self._outbox.put(None)
            self._status_thread.join(1.0)
            del self._status_thread
        if hasattr(self, '_message_worker'):
            self._message_worker.close()
            del self._message_worker
        if hasattr(self, '_parameters_callback'):
            self.remove_on_set_parameters_callback(self._parameters_callback)
            del self._parameters_callback
        if hasattr(self, '_parameters_stored'):
            self.remove_post_set_parameters_callback(self._parameters_stored)
            del self._parameters_stored
        # Values set from now on are stored without a callback: the next configure reads the
        # parameters as they are then.
        parameters.forget_accepted(self)
        for kind, entities in self._entities().items():
            destroy = getattr(self, 'destroy_' + kind[:-1])
            for entity in entities:
                if entity not in self._own_entities[kind]:
                    destroy(entity)
        # Parameters declared on configure (e.g. the action server's constraints.*) are
        # declared again on the next; rclpy's read-only QoS ones stay (it reuses them).
        for name in set(self._parameters) - self._own_parameters:
            if not self.describe_parameter(name).read_only:
                self.undeclare_parameter(name)
        self.configured = False

    # -- goals are taken only while active --------------------------------------------------
    # The runner refuses the topic goals (refuse_goals, set from configure until activate and
    # again on deactivate); the action servers refuse theirs in their goal callbacks while
    # streaming_expected is False, with the same reason.
    def _on_pause(self, request, response):
        if not request.data and not self.streaming_expected:
            response.success = False
            response.message = 'the node is not active: nothing resumes before activate'
            return response
        return super()._on_pause(request, response)

    def destroy_node(self):
        if self.streaming_expected:
            self._deactivate()
        self._release()
        return Node.destroy_node(self)


def main(args=None):
    """Console script ``traj_node_lifecycle`` (signals end it as they end ``traj_node``)."""
    return node_module.main(args, node_class=LifecycleTrajNode)


if __name__ == '__main__':
    sys.exit(main())
