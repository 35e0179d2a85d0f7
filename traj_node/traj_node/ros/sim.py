r"""
A simulated robot that follows the streamed setpoints and publishes ``joint_states``.

It follows them with a first-order lag, so the node, the demo and the tests run with no
hardware.

Each joint tracks its setpoint :math:`r` as :math:`\tau \dot q = r - q`, integrated exactly
over one publish period :math:`\Delta t`:

.. math:: q_{k+1} = r + (q_k - r)\, e^{-\Delta t / \tau}

(``time_constant`` 0 tracks the setpoint exactly). Velocity is the finite difference. The
joints named in ``stuck_joints`` stay where they are (a seized joint), so that tolerance
checks are testable without hardware.

Run alone: ``traj_node sim --ros-args -p joint_names:="[j1, j2]"``; or in the node's process
with its ``simulate`` parameter.
"""

import math
import sys

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from .conversions import setpoint_from_msg, SETPOINT_MESSAGES


class SimulatedRobot(Node):
    """
    Subscribes ``setpoint_topic`` and publishes ``joint_states_topic`` at ``rate`` Hz.

    The setpoint message type is the one of ``setpoint_type``.
    """

    def __init__(self, node_name='traj_sim', **kwargs):
        super().__init__(node_name, **kwargs)
        declare = self.declare_parameter
        read_only = ParameterDescriptor(read_only=True)
        names = declare('joint_names', Parameter.Type.STRING_ARRAY, read_only)
        self.joint_names = list(names.value or [])
        if not self.joint_names:
            raise ValueError('traj_sim: joint_names is required')
        self.rate = declare('rate', 100.0, read_only).value
        self.time_constant = declare('time_constant', 0.02, ParameterDescriptor(
            description='First-order lag of the tracking, s (0 = exact).')).value
        stuck = [name.strip() for name in declare('stuck_joints', '', ParameterDescriptor(
            description='Joints that stay where they are whatever is commanded (names '
                        'separated by commas).')).value.split(',') if name.strip()]
        unknown = [name for name in stuck if name not in self.joint_names]
        if unknown:
            raise ValueError(f"traj_sim: stuck_joints names '{unknown[0]}': not in joint_names")
        self.stuck = np.array([name in stuck for name in self.joint_names])
        setpoint_type = declare('setpoint_type', 'joint_state', read_only).value
        topic = declare('setpoint_topic', 'traj_node/setpoint', read_only).value
        states_topic = declare('joint_states_topic', 'joint_states', read_only).value
        try:
            initial = declare('initial_positions', Parameter.Type.DOUBLE_ARRAY, read_only).value
        except Exception:
            initial = None
        n = len(self.joint_names)
        self.positions = np.array(initial if initial else np.zeros(n), dtype=float)
        if self.positions.shape != (n,):
            raise ValueError(f'traj_sim: initial_positions has {self.positions.size} values: '
                             f'expected {n}')
        self.velocities = np.zeros(n)
        self.target = self.positions.copy()
        self.create_subscription(SETPOINT_MESSAGES[setpoint_type], topic, self._on_setpoint, 10)
        self.publisher = self.create_publisher(JointState, states_topic, 10)
        self.create_timer(1.0 / self.rate, self._publish)

    @classmethod
    def for_node(cls, node):
        """
        Make a simulated robot for a :class:`~traj_node.ros.node.TrajNode`.

        It runs in the node's context and namespace, on its setpoint and joint_states topics.
        """
        config = node.config
        overrides = [
            Parameter('joint_names', value=list(config.joint_names)),
            Parameter('rate', value=float(min(config.control_rate, 200.0))),
            Parameter('setpoint_type', value=config.setpoint_type),
            Parameter('setpoint_topic', value=node.setpoint_pub.topic_name),
            Parameter('joint_states_topic', value=config.joint_states_topic),
            Parameter('time_constant', value=float(config.simulate_time_constant)),
        ]
        if config.simulate_stuck_joints:
            overrides.append(Parameter('stuck_joints',
                                       value=','.join(config.simulate_stuck_joints)))
        if config.initial_positions is not None:
            overrides.append(Parameter('initial_positions',
                                       value=[float(x) for x in config.initial_positions]))
        return cls(context=node.context, namespace=node.get_namespace(),
                   parameter_overrides=overrides)

    def _on_setpoint(self, msg):
        positions, _, _ = setpoint_from_msg(msg)
        if positions.shape == self.target.shape and np.isfinite(positions).all():
            self.target = np.where(self.stuck, self.positions, positions)

    def _publish(self):
        dt = 1.0 / self.rate
        decay = math.exp(-dt / self.time_constant) if self.time_constant > 0 else 0.0
        previous = self.positions
        self.positions = self.target + (previous - self.target) * decay
        self.velocities = (self.positions - previous) / dt
        msg = JointState(name=self.joint_names, position=self.positions.tolist(),
                         velocity=self.velocities.tolist())
        msg.header.stamp = self.get_clock().now().to_msg()
        self.publisher.publish(msg)


def main(args=None):
    """``traj_node sim``: the simulated robot alone."""
    rclpy.init(args=args)
    node = None
    try:
        node = SimulatedRobot()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as error:
        print(error, file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
