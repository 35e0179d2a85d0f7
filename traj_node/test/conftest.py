"""
Shared test helpers of the node, Cartesian and collision tests.

An rclpy Context per node test, spin-until-condition waits, the URDF kinematic-chain
fixtures of the Cartesian tests and the collision models and scenes of the collision tests.

A random ROS_DOMAIN_ID per test run (set before any rclpy init) and localhost-only
discovery keep parallel runs from talking to each other.
"""

import contextlib
import os
import random
import sys
import threading
import time
import uuid

import pytest

os.environ.setdefault('ROS_DOMAIN_ID', str(random.Random().randint(1, 100)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# The venv is the ROS prefix here (rclpy from PyPI wheels); on a real install it is already set.
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)

# The URDFs shipped with the package (share/traj_node/urdf), written for this project.
FIXTURES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'urdf')

JOINTS = ['j1', 'j2', 'j3']
LIMITS = {'max_velocity': [1.0, 1.0, 1.5], 'max_acceleration': [4.0, 4.0, 6.0],
          'max_jerk': [40.0, 40.0, 60.0]}

# The collision models of the URDFs and their example scenes (collision tests).
EXAMPLES = os.path.join(os.path.dirname(FIXTURES), 'examples')
URDF_2R = os.path.join(FIXTURES, 'planar_2r_collision.urdf')
URDF_6 = os.path.join(FIXTURES, 'arm6_collision.urdf')
SCENE_2R = os.path.join(EXAMPLES, 'scene_planar_2r.yaml')
SCENE_6 = os.path.join(EXAMPLES, 'scene_arm6_table.yaml')
JOINTS_2R = ['alpha', 'beta']
ARM6_JOINTS = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
               'wrist_2_joint', 'wrist_3_joint']
LIMITS_2R = {'max_velocity': 2.0, 'max_acceleration': 4.0, 'max_jerk': 20.0}


# Test modules that start no node (in process or as a console script) and bound no wall-clock
# time: `./dev test` runs them on two pytest-xdist workers, then everything else serially (the
# node tests wait on real-time motion, and a neighbour on a 2-core machine would slow them).
PARALLEL_MODULES = {
    'test_bench_host_pauses', 'test_bench_memory', 'test_cartesian', 'test_cartesian_cli',
    'test_cli', 'test_collision', 'test_collision_cli', 'test_collision_free', 'test_composite',
    'test_conversions', 'test_doc_tables', 'test_fast_paths', 'test_flake8', 'test_goal_endings',
    'test_goal_state',
    'test_jerk_profile', 'test_kinematics', 'test_layers',
    'test_limits', 'test_lspb', 'test_package', 'test_paths', 'test_pep257', 'test_poses',
    'test_recording', 'test_request', 'test_robot_model', 'test_speed_profile', 'test_splines',
    'test_ruckig_fast_check', 'test_state',
    'test_tolerances',
    'test_topp', 'test_trajectory',
}


def pytest_collection_modifyitems(items):
    for item in items:
        if item.module.__name__ in PARALLEL_MODULES:
            item.add_marker(pytest.mark.parallel)


class RosHarness:
    """One test's rclpy world: context, executor, a node under test and a client node."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.namespace = '/t' + uuid.uuid4().hex[:10]
        self.nodes = []
        self.client = rclpy.create_node('test_client', context=self.context,
                                        namespace=self.namespace)
        self.add(self.client)

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def start_node(self, overrides=None, **parameters):
        """Start a TrajNode in this harness's namespace, with recorders for its outputs."""
        from rclpy.parameter import Parameter
        from traj_node.ros.node import TrajNode

        values = {'joint_names': JOINTS, 'initial_positions': [0.0, 0.0, 0.0],
                  'control_rate': 200.0, **LIMITS}
        values.update(parameters)
        node = TrajNode(context=self.context, namespace=self.namespace, parameter_overrides=[
            Parameter(name, value=value) for name, value in values.items() if value is not None])
        self.node = self.add(node)
        self.record(node.writer.message_type,
                    wait_setpoints=values['initial_positions'] is not None)
        return node

    def record(self, setpoint_type, wait_setpoints=True, wait_goals=True):
        from diagnostic_msgs.msg import DiagnosticStatus
        from traj_node.ros.conversions import status_values
        from trajectory_msgs.msg import JointTrajectory

        self.setpoints, self.arrivals, self.statuses, self.trajectories = [], [], [], []

        def on_setpoint(msg):
            self.setpoints.append(msg)
            self.arrivals.append(time.monotonic())

        self.client.create_subscription(setpoint_type, 'traj_node/setpoint', on_setpoint, 1000)
        self.client.create_subscription(
            DiagnosticStatus, 'traj_node/status',
            lambda msg: self.statuses.append(status_values(msg)), 1000)
        self.client.create_subscription(JointTrajectory, 'traj_node/joint_trajectory',
                                        self.trajectories.append, 10)
        self.goal_pub = self.client.create_publisher(JointTrajectory, 'traj_node/joint_goal', 10)
        self.spin_until(lambda: (self.goal_pub.get_subscription_count() > 0 or not wait_goals)
                        and (self.setpoints or not wait_setpoints), what='node discovery')

    def spin_until(self, condition, timeout=5.0, what='condition'):
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def states(self, goal_id):
        return [s['state'] for s in self.statuses if s['goal_id'] == goal_id]

    def wait_state(self, goal_id, state, timeout=5.0):
        self.spin_until(lambda: state in self.states(goal_id), timeout,
                        what=f'goal {goal_id} {state} (got {self.statuses})')
        # Statuses and setpoints travel on different topics: let the setpoints catch up.
        self.spin_for(0.05)
        return next(s for s in self.statuses if s['goal_id'] == goal_id and s['state'] == state)

    def last_positions(self):
        msg = self.setpoints[-1]
        if hasattr(msg, 'position'):
            return list(msg.position)
        return list(msg.points[0].positions) if hasattr(msg, 'points') else list(msg.data)

    def wait_final(self, expected, atol=None, timeout=3.0):
        """
        Spin until the latest setpoint is at ``expected`` (drains any backlog).

        ``atol`` defaults to ruckig's final-position precision (the node's default method
        ends within it of its target, exactly only for most problems).
        """
        import numpy as np
        from traj_node.core.ruckig_convert import RUCKIG_POSITION_PRECISION

        if atol is None:
            atol = RUCKIG_POSITION_PRECISION

        self.spin_until(lambda: self.setpoints and np.allclose(
            self.last_positions(), expected, atol=atol, rtol=0), timeout,
            what=f'the stream to reach {expected} (at {self.setpoints and self.last_positions()})')

    def send(self, msg):
        """Publish a goal; returns the status message count before it (to find its status)."""
        before = len(self.statuses)
        self.goal_pub.publish(msg)
        return before

    def next_status(self, before, timeout=5.0):
        """
        Return the verdict on the goal sent when ``before`` statuses had come.

        The verdict is accepted or rejected; other goals' events (executing, preempted, ...)
        are skipped.
        """
        def verdicts():
            return [s for s in self.statuses[before:] if s['state'] in ('accepted', 'rejected')]

        self.spin_until(verdicts, timeout, what="a goal's verdict")
        return verdicts()[0]

    def call(self, service_type, name, request, timeout=5.0):
        client = self.client.create_client(service_type, name)
        self.spin_until(client.service_is_ready, timeout, what=f'service {name}')
        future = client.call_async(request)
        self.spin_until(future.done, timeout, what=f'{name} response')
        return future.result()

    def set_parameters(self, node_name='traj_node', timeout=5.0, **values):
        """
        Set parameters through the node's ``~/set_parameters`` service, as ``ros2 param set``.

        Returns the SetParametersResult of each, in the order given. A name with dots is
        passed with ``__`` for each dot (``joint_limits__j1__max_velocity``).
        """
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request(parameters=[
            Parameter(name.replace('__', '.'), value=value).to_parameter_msg()
            for name, value in values.items()])
        return self.call(SetParameters, f'{node_name}/set_parameters', request,
                         timeout=timeout).results

    def close(self):
        for node in self.nodes:
            node.destroy_node()
        self.executor.shutdown()
        self.rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros():
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()


def send_msg_examples(ros, files, timeout=20.0):
    """
    Send ``files`` of msg_examples/ as traj-send does, one after the other.

    Each is an action goal or a service request, sent from a thread while this thread spins the
    node under test. Return ``{file: what send_goal / call_service returned}``.
    """
    from pathlib import Path

    from traj_node.ros.send import call_service, fill_message, interface_from_yaml, send_goal
    import yaml

    folder = Path(__file__).resolve().parents[1] / 'msg_examples'
    outcome = {}

    def run(name, function, message, interface, suffix):
        outcome[name] = function(message, interface, f'{ros.namespace}/traj_node/{suffix}',
                                 context=ros.context, timeout=5.0)

    for file in files:
        data = yaml.safe_load((folder / file).read_text())
        kind, interface, suffix = interface_from_yaml(data)
        message = fill_message(interface.Goal() if kind == 'action' else interface.Request(),
                               data)
        function = send_goal if kind == 'action' else call_service
        thread = threading.Thread(target=run, args=(file, function, message, interface,
                                                    suffix))
        thread.start()
        ros.spin_until(lambda: not thread.is_alive(), timeout=timeout,
                       what=f'traj-send {file}')
    return outcome


@contextlib.contextmanager
def spun_in_thread(node, context, join_timeout, shutdown_timeout=None):
    """
    Spin ``node`` on :func:`make_executor` in a background thread for the block.

    The node leaves the executor it was on (the harness's: the test clients stay there, spun by
    the test thread). After the block the thread ends (joined for ``join_timeout`` s), then
    the executor shuts down (``shutdown_timeout``), as main() does.
    """
    from traj_node.ros.node import make_executor

    executor = make_executor(context=context)
    executor.add_node(node)
    done = threading.Event()

    def spin():
        while not done.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield executor
    finally:
        done.set()
        thread.join(join_timeout)
        executor.shutdown(timeout_sec=shutdown_timeout)


def cancel_right_after_acceptance(ros, harness, goal):
    """
    Send action ``goal``, cancel it as soon as it is accepted, and wait for its result.

    ``harness`` has ``send(goal) -> handle`` and ``result(handle)``. Returns ``(goals
    canceling in the cancel response, status, error_code, error_string)``.
    """
    handle = harness.send(goal)
    assert handle.accepted
    cancel = handle.cancel_goal_async()
    ros.spin_until(cancel.done, what='the cancel response')
    done = harness.result(handle)
    return (len(cancel.result().goals_canceling), done.status, done.result.error_code,
            done.result.error_string)


def publish_reading(ros, driver, names, positions, until=None, what=None):
    """
    Publish a JointState of ``positions`` on ``driver`` until the node under test measures them.

    In the node's joint order, when ``names`` are its joints in order. ``until`` (a callable)
    must hold too, and ``what`` names the wait; the reading is published all along, so it
    stays fresh.
    """
    import numpy as np
    from sensor_msgs.msg import JointState

    reading = JointState(name=list(names), position=[float(p) for p in positions])
    ros.spin_until(lambda: (driver.publish(reading), np.array_equal(
        ros.node.runner.measured_positions, positions) and (until is None or until()))[1],
        what=what or f'the reading {list(positions)}')


def joint_goal(names, points, times=None, velocities=None, stamp=None):
    """Build a JointTrajectory from plain lists; ``times`` in seconds (None: all zero)."""
    from traj_node.ros.conversions import seconds_to_duration, seconds_to_time
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(names))
    for k, positions in enumerate(points):
        point = JointTrajectoryPoint(positions=[float(p) for p in positions])
        if times is not None:
            point.time_from_start = seconds_to_duration(times[k])
        if velocities is not None:
            point.velocities = [float(v) for v in velocities[k]]
        msg.points.append(point)
    if stamp is not None:
        msg.header.stamp = seconds_to_time(stamp)
    return msg


# -- kinematic chains of the URDF fixtures (Cartesian tests) -----------------------------------
@pytest.fixture(scope='module')
def arm6():
    """6-DoF arm from the published UR5e DH numbers."""
    from traj_node.cartesian.chain import KinematicChain

    return KinematicChain.from_urdf(os.path.join(FIXTURES, 'arm6.urdf'), 'base_link', 'tool0')


@pytest.fixture(scope='module')
def planar():
    """Niku's planar 2R arm."""
    from traj_node.cartesian.chain import KinematicChain

    return KinematicChain.from_urdf(os.path.join(FIXTURES, 'planar_2r.urdf'), 'base_link', 'tool')


@pytest.fixture(scope='module')
def rrp():
    """Mittal's RRP arm (Example 7.6)."""
    from traj_node.cartesian.chain import KinematicChain

    return KinematicChain.from_urdf(os.path.join(FIXTURES, 'rrp_mittal.urdf'), 'base_link', 'hand')


# -- collision models of the URDF fixtures (collision tests; they need fcl) --------------------
@pytest.fixture(scope='module')
def robot2():
    """Return the planar 2R arm's collision geometry."""
    from traj_node.collision import RobotGeometry

    return RobotGeometry.from_urdf(URDF_2R, 'base_link', JOINTS_2R)


@pytest.fixture(scope='module')
def scene2(robot2):
    """Return the 2R arm's example scene (a block in its workspace)."""
    from traj_node.collision import load_scene

    return load_scene(SCENE_2R, robot2)


@pytest.fixture(scope='module')
def robot6():
    """Return the 6-DoF arm's collision geometry."""
    from traj_node.collision import RobotGeometry

    return RobotGeometry.from_urdf(URDF_6, 'base_link', ARM6_JOINTS)


@pytest.fixture(scope='module')
def scene6(robot6):
    """Return the 6-DoF arm's example scene (a table with a box on it)."""
    from traj_node.collision import load_scene

    return load_scene(SCENE_6, robot6)
