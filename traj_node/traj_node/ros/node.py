"""
The ROS 2 node ``traj_node``: waypoint goals in, a continuous setpoint stream out.

Thin glue: callbacks hand goals to the :class:`~.goal_runner.GoalRunner` (converted by
:mod:`.conversions`, planned through the core), and the node publishes what comes back.
The setpoint stream runs in its own thread (:mod:`.streamer`) on absolute deadlines; the
runner's lock is the only state shared with the executor threads.

Threads and who owns what:

- the **streaming thread** (:mod:`.streamer`) steps the runner once per control period and
  publishes the setpoint, stamped with the time it is for;
- the **planning thread** (:meth:`.GoalRunner.start`) takes goals from the runner's intake and
  plans them in a **worker process** (:mod:`.plan_executor`; ``planning_process``), so that no
  plan holds the interpreter lock the stream needs;
- the **status thread** publishes the statuses and plans the runner hands it, off the
  streaming path, in the order they happened;
- the **intake thread** spins an internal node (``<name>_intake``) with rclpy's
  EventsExecutor (C++ dispatch), one message at a time, in order: ``joint_states``,
  ``~/servo_goal``, and ``~/joint_goal`` and ``~/cartesian_goal``, which are taken as raw
  bytes and handed to the runner's intake (the planning thread converts them) in
  microseconds, so that a burst of goals is drained as fast as it arrives (subscriptions of
  depth :data:`GOAL_QUEUE_DEPTH`). At a driver's rate, or a burst's, these messages would
  otherwise keep the node's executor, and the interpreter lock, busy;
- the remaining callbacks, spun by a :class:`~rclpy.executors.MultiThreadedExecutor`
  (:func:`make_executor`), in the reentrant ``control`` group: ``~/stop`` and ``~/pause``
  only take the runner's lock for a moment, so they run at once whatever is being planned
  (a stop or pause cancels the plan in progress); resume plans in this group, serialised
  with the goals' plans by the runner; the actions, services and timers.

SIGINT and SIGTERM end :func:`main` cleanly: the callbacks still running on the executor's
threads finish before the nodes are destroyed (:class:`NodeExecutor`).

Run: ``traj_node --ros-args --params-file config/traj_node.yaml`` (``ros2 run traj_node
traj_node`` on a real install), or ``traj_node sim ...`` for the simulated robot alone.
"""

import functools
import io
import queue
import signal
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseArray
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from . import cartesian_action, parameters, qos
from .conversions import (
    joint_goal_from_bytes,
    poses_from_msg,
    prepare_serialization,
    seconds_to_time,
    serialized_plan,
    SetpointWriter,
    status_to_msg,
)
from .diagnostics import Diagnostics
from .goal_runner import ERROR, GoalRunner, GoalStatus, WARN
from .obstacles import ObstacleTopic
from .plan_executor import InlineExecutor, ProcessExecutor
from .plan_jobs import kinematic_chain, plan_cartesian_poses, warm_up
from .raw_publish import publish_serialized
from .robot_description import RobotDescriptionTopic
from .servo import SERVO_TOPIC, ServoInput
from .sim_time import make_streamer
from .streamer import bound_heap_growth, freeze_startup_objects
from ..core import get_method, InvalidInputError, TrajectoryError

# The endpoints' QoS (chosen and documented in .qos; each accepts qos_overrides).
STATUS_QOS, GOAL_QOS, GOAL_QUEUE_DEPTH = qos.STATUS_QOS, qos.GOAL_QOS, qos.GOAL_QUEUE_DEPTH
# One thread may plan a resume; the others stay free for stop / pause, the actions and the
# services (and an in-process simulated robot's short callbacks).
EXECUTOR_THREADS = 3
# A ROS clock that moves this far (s) from the monotonic clock has jumped (see TrajNode._tick).
CLOCK_JUMP_S = 0.05
# A ROS clock reading bracketed by monotonic readings closer than this (s) measures the offset.
CLOCK_SAMPLE_S = 0.001
# In the status thread's queue: the newest plan is waiting to be published.
PLAN_READY = 'plan'
# The id under which refused joint_states are reported on ~/status.
MEASUREMENT_STATUS_ID = 'joint_states'


class NodeExecutor(MultiThreadedExecutor):
    """
    A MultiThreadedExecutor whose :meth:`shutdown` waits for the callbacks still running.

    rclpy 7.1's ``Executor.shutdown`` skips its own wait (it sets ``_is_shutdown`` just before
    testing it) and destroys its guard condition under callbacks that still trigger it, and
    nodes destroyed right after it meet callbacks still publishing ("cannot use Destroyable
    because destruction was requested", "never retrieved"). Call it once spinning has ended.
    """

    def shutdown(self, timeout_sec=None):
        pool = getattr(self, '_executor', None)  # the thread pool running the callbacks
        if pool is not None:
            # Let the callbacks finish, the queued ones too (a handler dropped unstarted is a
            # coroutine never awaited: a RuntimeWarning at exit).
            pool.shutdown(wait=True)
        return super().shutdown(timeout_sec)


def make_executor(context=None):
    """Return the executor for a :class:`TrajNode` (and nodes sharing its process)."""
    return NodeExecutor(num_threads=EXECUTOR_THREADS, context=context)


def events_executor(context):
    """
    Return rclpy's EventsExecutor on ``context``, or a SingleThreadedExecutor.

    The SingleThreadedExecutor is returned where this rclpy has no EventsExecutor. rclpy's
    factory enables faulthandler on ``sys.stderr``, which fails where stderr is no file (a
    captured stream); the executor is then built as the factory builds it.
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    try:
        return EventsExecutor(context=context)
    except (io.UnsupportedOperation, ValueError):
        from rclpy.impl.implementation_singleton import rclpy_implementation

        executor = rclpy_implementation.EventsExecutor(context)
        context.on_shutdown(executor.wake)
        return executor


def _guarded(callback):
    """Never let an exception escape a callback: log it and reject the goal."""
    @functools.wraps(callback)
    def wrapper(self, *args):
        try:
            return callback(self, *args)
        except Exception as error:  # the node stays up whatever a message holds
            self.get_logger().error(f'{callback.__name__}: {type(error).__name__}: {error}')
            self.runner.reject(f'internal error: {type(error).__name__}: {error}')
    return wrapper


class TrajNode(Node):
    """
    The ROS 2 node ``traj_node``; see the module docstring.

    ``**kwargs`` go to :class:`rclpy.node.Node` (context, namespace, parameter_overrides,
    ...). Raises InvalidInputError for bad parameters.
    """

    def __init__(self, node_name='traj_node', **kwargs):
        super().__init__(node_name, **kwargs)
        parameters.declare(self)
        self._build()
        self._start_streaming()

    def _build(self, description=None):
        """
        Build the node from its parameters: the runner, its workers, endpoints and threads.

        Read the robot and the limits from the parameters (``description``: a
        robot_description received on the topic, over the parameter's), create the runner,
        its workers, the endpoints and the status, planning and measurement threads; no
        streaming yet (:meth:`_start_streaming`). Raises InvalidInputError for bad
        parameters. (The lifecycle node, :mod:`.lifecycle_node`, calls it on configure.)
        """
        given = {} if description is None else {'robot_description': description}
        self.config = parameters.make_config({**parameters.values(self), **given})
        self._parameters_callback = parameters.on_set_callback(
            self, self._apply_config, lambda: self._description_overrides())
        self.add_on_set_parameters_callback(self._parameters_callback)
        self._parameters_stored = parameters.on_stored_callback(self)
        self.add_post_set_parameters_callback(self._parameters_stored)
        self._outbox = queue.SimpleQueue()  # statuses and plans, for the status thread
        self._plan_lock = threading.Lock()
        self._latest_plan = None  # (trajectory, clock offset) waiting to be published
        # A stop interrupts the plan in the worker, which then plans the next goal; a worker
        # that has not answered within a control period is killed, and the spare takes over
        # at once. Every worker plans a small goal with this configuration first, so that
        # its first goal does not pay for building ruckig's problems (warm_up).
        executor = (ProcessExecutor(spare=True, warm_up=functools.partial(warm_up, self.config),
                                    cancel_grace_s=self.config.period_s).start()
                    if self.config.planning_process else InlineExecutor())
        # Plans become messages in a worker too: a long plan's JointTrajectory, built and
        # converted in this process, would hold the interpreter lock for tens of milliseconds.
        # The worker loads rclpy's serialization when it starts, not with the first plan.
        self._message_worker = (
            ProcessExecutor(warm_up=prepare_serialization).start()
            if self.config.planning_process else InlineExecutor())
        self.runner = GoalRunner(self.config, self._outbox.put,
                                 ros_now=lambda: self.get_clock().now().nanoseconds * 1e-9,
                                 executor=executor, on_measurement=self._on_measurement,
                                 on_plan=self._queue_plan)
        self._warm_up()
        # ~/obstacles (MarkerArray) changes the collision scene of the plans to come.
        self.obstacles = ObstacleTopic(self, self._apply_config)
        self.control_group = ReentrantCallbackGroup()
        # robot_description (topic): a new model, applied between goals.
        self.robot_description = RobotDescriptionTopic(
            self, self._apply_config, self._outbox.put, callback_group=self.control_group,
            initial=description)

        self.writer = SetpointWriter(self.config.setpoint_type, self.config.joint_names)
        overrides = qos.overrides()
        self.setpoint_pub = self.create_publisher(self.writer.message_type, '~/setpoint',
                                                  qos.fresh(qos.SETPOINT_QOS),
                                                  qos_overriding_options=overrides)
        self.trajectory_pub = self.create_publisher(JointTrajectory, '~/joint_trajectory',
                                                    qos.fresh(qos.PLAN_QOS),
                                                    qos_overriding_options=overrides)
        self.status_pub = self.create_publisher(DiagnosticStatus, '~/status',
                                                qos.fresh(STATUS_QOS),
                                                qos_overriding_options=overrides)
        # Goals, servo targets and joint_states come in on the intake node (_start_intake);
        # stop and pause (control_group) never wait for a plan.
        self.servo = ServoInput(self.runner)
        self._start_intake()
        self.create_service(Trigger, '~/stop', self._on_stop, callback_group=self.control_group)
        self.create_service(SetBool, '~/pause', self._on_pause,
                            callback_group=self.control_group)
        self.follow_trajectory = self._start_action_server()
        self.plan_service = self._start_plan_service()
        # ~/execute_cartesian and ~/plan_cartesian (needs the robot model parameters).
        self.cartesian_action = cartesian_action.start(self, self.control_group)

        self._stamp_offset = None  # ROS time - time.monotonic(), s (see _tick)
        self._status_thread = threading.Thread(target=self._publish_outbox, daemon=True,
                                               name='traj_node_status')
        self._status_thread.start()
        self.runner.start()
        # /diagnostics once a second (steady clock), in the group that never waits for a plan.
        self.diagnostics = Diagnostics(self, lambda: self.config.diagnostics,
                                       streaming=lambda: self.streaming_expected,
                                       callback_group=self.control_group)

    # The stream is meant to run (a lifecycle node's is not while inactive).
    streaming_expected = True

    def _start_streaming(self):
        # On /clock with use_sim_time (.sim_time), else on absolute monotonic deadlines.
        self.streamer = make_streamer(self, self.config.period_s, self._tick,
                                      self._on_tick_error, self.config.realtime_priority)
        if getattr(self.streamer, 'ros_time', False):
            # joint_states age in simulated time: a paused simulation ages none of them.
            self.runner.use_clock(self.streamer.clock_s)
        self.streamer.start()
        if self.streamer.scheduling_error:
            self.get_logger().warning(
                f'realtime_priority {self.config.realtime_priority} refused '
                f'({self.streamer.scheduling_error}): streaming with normal scheduling')
        self.get_logger().info(
            f'streaming {len(self.config.joint_names)} joints at {self.config.control_rate:g} Hz '
            f'as {self.config.setpoint_type} (scheduling: {self.streamer.scheduling}); '
            f'method {self.config.method}')

    def _start_action_server(self):
        """
        Start ``~/follow_joint_trajectory`` (:mod:`.follow_trajectory`).

        Returns its server, or None with a warning when control_msgs is not installed.
        """
        try:
            from control_msgs.action import FollowJointTrajectory
        except ImportError as error:
            self.get_logger().warning(f'~/follow_joint_trajectory unavailable: {error}')
            return None
        from .follow_trajectory import FollowTrajectoryServer

        return FollowTrajectoryServer(self, FollowJointTrajectory, self.control_group)

    def _start_plan_service(self):
        """
        Start ``~/plan`` (:mod:`.plan_service`).

        Returns its service, or None with a warning when traj_node_interfaces is not built.
        """
        try:
            from traj_node_interfaces.srv import PlanTrajectory
        except ImportError as error:
            self.get_logger().warning(f'~/plan unavailable: {error}')
            return None
        from .plan_service import PlanService

        return PlanService(self, PlanTrajectory, self.control_group)

    def _warm_up(self):
        """
        Import the configured methods now.

        A first import (scipy, ruckig, toppra) during a goal would hold the GIL, and so stall
        the stream, for tens of milliseconds.
        """
        for method in {self.config.method, self.config.timed_method}:
            try:
                get_method(method).load()
            except ImportError as error:  # a method module not installed: goals say so
                self.get_logger().warning(f"method '{method}' unavailable: {error}")
        try:
            from ..core import OnlineGenerator  # noqa: F401  (loads ruckig now)
        except ImportError as error:
            self.get_logger().error(f'online generator unavailable: {error}')
        if self.config.robot_description and self.config.base_link and self.config.tip_link:
            # The first Cartesian goal would otherwise import the Cartesian modules and parse
            # the URDF while streaming. A bad model is reported now and again with each goal.
            try:
                kinematic_chain(self.config)
                import traj_node.cartesian.goal  # noqa: F401
            except TrajectoryError as error:
                self.get_logger().error(f'cartesian goals unavailable: {error}')

    # -- parameters -------------------------------------------------------------------------
    def _description_overrides(self):
        topic = getattr(self, 'robot_description', None)  # None while __init__ declares
        return {} if topic is None else topic.overrides()

    def _apply_config(self, config):
        """
        Install a new configuration: ``config``, or what ``config(current config)`` returns.

        Parameter changes pass a config, ``~/obstacles`` and the robot_description topic a
        function (which returns None for no change). One lock covers reading the current
        configuration, building the new one and handing it to the runner, so that changes
        arriving together on the executor's threads apply one after the other, each on top
        of the last: none is lost, and the runner ends with the node's configuration.
        """
        # setdefault is atomic: the first change creates the one lock every later one takes.
        with self.__dict__.setdefault('_config_lock', threading.RLock()):
            topic = getattr(self, 'robot_description', None)
            if callable(config):
                config = config(self.config)
                if config is None:
                    return
            elif topic is not None:
                # built from the parameters before the lock: a description applied meanwhile
                # is queued again, to be applied over these parameters
                topic.reconcile(config)
            if hasattr(self, 'obstacles'):  # keep the obstacles the markers changed
                config = self.obstacles.configured(config)
            self.config = config
            self._warm_up()
            if isinstance(self.runner.executor, ProcessExecutor):
                # The workers forked from now on warm up with the new joints and limits.
                self.runner.executor.set_warm_up(functools.partial(warm_up, config))
                self.runner.executor.set_cancel_grace(config.period_s)
            self.runner.reconfigure(config)

    # -- streaming --------------------------------------------------------------------------
    def _tick(self):
        """Publish this tick's setpoint, if there is one; return whether there was."""
        # The setpoint is for this tick's deadline: stamped with the ROS time then, and the
        # motion sampled at it (the generator advances by the periods really elapsed). The
        # deadline maps to ROS time through an offset measured once, so that the stamps lie
        # on the period grid whenever the ticking thread is preempted; it is measured again
        # when the ROS clock jumps (a clock set, or simulated time).
        if getattr(self.streamer, 'ros_time', False):  # simulated time: deadlines are ROS time
            setpoint = self.runner.step(self.streamer.deadline, self.streamer.periods)
            if setpoint is not None:
                self.setpoint_pub.publish(self.writer.write(
                    setpoint, seconds_to_time(self.streamer.deadline)))
            return setpoint is not None
        before = time.monotonic()
        now = self.get_clock().now().nanoseconds * 1e-9
        after = time.monotonic()
        # A sample taken across a preemption is no measure of the offset: only a quick one is.
        if after - before < CLOCK_SAMPLE_S:
            offset = now - 0.5 * (before + after)
            if self._stamp_offset is None or abs(offset - self._stamp_offset) > CLOCK_JUMP_S:
                self._stamp_offset = offset
        elif self._stamp_offset is None:
            self._stamp_offset = now - after
        stamp = self.streamer.deadline + self._stamp_offset
        setpoint = self.runner.step(stamp, self.streamer.periods)
        if setpoint is not None:
            self.setpoint_pub.publish(self.writer.write(setpoint, seconds_to_time(stamp)))
        return setpoint is not None

    def _on_tick_error(self, error):
        self.get_logger().error(f'streaming: {type(error).__name__}: {error}',
                                throttle_duration_sec=1.0)

    def _publish_outbox(self):
        """Run the status thread: publish what the runner handed on, in order, until None."""
        while True:
            item = self._outbox.get()
            if item is None:
                return
            try:
                if isinstance(item, GoalStatus):
                    self._publish_status(item)
                else:
                    with self._plan_lock:
                        plan, self._latest_plan = self._latest_plan, None
                    if plan is not None:
                        self._publish_plan(*plan)
            except Exception as error:  # keep publishing the next ones
                self.get_logger().error(f'status: {type(error).__name__}: {error}',
                                        throttle_duration_sec=1.0)

    def _queue_plan(self, trajectory, clock_offset):
        """
        Hand the newest plan to the status thread.

        Plans are coalesced: one planned while an older one waits to be published replaces
        it (a controller needs the plan being played, not the ones a burst of goals
        replaced), so the queue never backs up.
        """
        if self.config.publish_trajectory:
            with self._plan_lock:
                waiting, self._latest_plan = self._latest_plan, (trajectory, clock_offset)
            if waiting is None:
                self._outbox.put(PLAN_READY)

    def _on_measurement(self, problem):
        """
        Report a change of the joint_states' plausibility.

        ``problem``: why joint_states are refused as a start state, or None when they are
        plausible again.
        """
        if problem is None:
            status = GoalStatus(MEASUREMENT_STATUS_ID, 'plausible',
                                reason='joint_states are used as the start state again')
        else:
            status = GoalStatus(MEASUREMENT_STATUS_ID, 'refused', WARN, reason=problem)
        self._outbox.put(status)

    def _publish_status(self, status):
        self.status_pub.publish(status_to_msg(status, hardware_id=self.get_fully_qualified_name()))
        duration = '' if status.duration is None else f' ({status.duration:.3f} s)'
        text = f'goal {status.goal_id} {status.message}{duration}'
        # ~/status is the record of every change. A log line costs ~0.3 ms (console and
        # rosout), too much for each of a burst's statuses: refusals are logged as warnings
        # (at most 10 a second), the rest at debug level. rclpy ties a severity to a call
        # site: one call per severity.
        if status.level == ERROR or status.state == 'refused':
            self.get_logger().warning(text, throttle_duration_sec=0.1)
        else:
            self.get_logger().debug(text)

    def _publish_plan(self, trajectory, offset):
        # Built in the message worker; published with the GIL released (tens of MB for a
        # long plan).
        publish_serialized(self.trajectory_pub, self._message_worker.run(
            serialized_plan, trajectory, self.config.trajectory_period,
            offset + trajectory.start_time, self.config.period_s))

    # -- goals ------------------------------------------------------------------------------
    @_guarded
    def _on_joint_goal(self, data):
        self.runner.enqueue_joint_goal(
            functools.partial(joint_goal_from_bytes, data, self.config.max_goal_points))

    @_guarded
    def _on_cartesian_goal(self, data):
        self.runner.enqueue_cartesian_goal(functools.partial(self._cartesian_poses, data),
                                           plan_cartesian_poses)

    def _cartesian_poses(self, data):
        """
        Return the poses of a serialized PoseArray, checked, with the robot model.

        This runs on the planning thread.
        """
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, PoseArray)
        config = self.config
        if not (config.robot_description and config.base_link and config.tip_link):
            raise InvalidInputError(
                'cartesian goals need the parameters robot_description, base_link and tip_link')
        if msg.header.frame_id != config.base_link:
            raise InvalidInputError(
                f"header.frame_id is '{msg.header.frame_id}': cartesian goals must be given in "
                f"base_link '{config.base_link}'")
        poses = poses_from_msg(msg)
        kinematic_chain(config)
        return poses

    def _start_intake(self):
        """
        Start the high-rate inputs on an internal node of their own (``<name>_intake``).

        They are spun in their own thread by rclpy's EventsExecutor (its dispatch is C++):
        ``joint_states`` (a driver publishes them at hundreds of Hz), ``~/joint_goal`` and
        ``~/cartesian_goal`` (bursts of goals, taken as raw bytes that the planning thread
        converts) and ``~/servo_goal`` (a target every tick). On the node's
        MultiThreadedExecutor each message costs milliseconds of Python dispatch, which
        competes with the streaming thread for the interpreter lock. Messages are handled one
        at a time, in order. The topics are this node's own names (resolved here, remappings
        applied), and the intake node takes this node's ``qos_overrides``.
        """
        self._intake = Node(f'{self.get_name()}_intake', context=self.context,
                            namespace=self.get_namespace(), start_parameter_services=False,
                            parameter_overrides=qos.override_parameters(self))
        overrides = qos.overrides()
        self._intake.create_subscription(
            JointState, self.resolve_topic_name(self.config.joint_states_topic),
            self._on_joint_states, qos.fresh(qos.JOINT_STATES_QOS),
            qos_overriding_options=overrides)
        self._intake.create_subscription(
            JointTrajectory, self.resolve_topic_name('~/joint_goal'), self._on_joint_goal,
            qos.fresh(GOAL_QOS), raw=True, qos_overriding_options=overrides)
        self._intake.create_subscription(
            PoseArray, self.resolve_topic_name('~/cartesian_goal'), self._on_cartesian_goal,
            qos.fresh(GOAL_QOS), raw=True, qos_overriding_options=overrides)
        self.servo.attach(self._intake, overrides, topic=self.resolve_topic_name(SERVO_TOPIC),
                          logger=self.get_logger())
        self._intake_executor = events_executor(self.context)
        self._intake_executor.add_node(self._intake)
        self._taking_in = threading.Event()
        self._taking_in.set()

        def spin():
            while self._taking_in.is_set():
                try:
                    self._intake_executor.spin_once(timeout_sec=SIGNAL_POLL_S)
                except Exception as error:  # shutting down (context gone), or a bug: say it
                    if self._taking_in.is_set() and self.context.ok():
                        self.get_logger().error(f'intake: {type(error).__name__}: '
                                                f'{error}', throttle_duration_sec=1.0)
                    else:
                        return

        self._intake_thread = threading.Thread(target=spin, daemon=True, name='traj_node_intake')
        self._intake_thread.start()

    def _stop_intake(self):
        self._taking_in.clear()
        self._intake_thread.join(2.0)
        self._intake_executor.shutdown(timeout_sec=1.0)
        self._intake.destroy_node()

    def _on_joint_states(self, msg):
        stamp = msg.header.stamp
        age = 0.0
        if stamp.sec or stamp.nanosec:  # a zero stamp says nothing of its age
            age = self.get_clock().now().nanoseconds * 1e-9 - (stamp.sec + stamp.nanosec * 1e-9)
        self.runner.update_measured(list(msg.name), list(msg.position), age,
                                    velocities=list(msg.velocity) or None)

    # -- services ---------------------------------------------------------------------------
    def _on_stop(self, request, response):
        try:
            self.servo.clear()
            response.success, response.message = self.runner.stop()
        except Exception as error:  # answer, log, and keep the node up (a bug, not an input)
            response.success, response.message = self._service_error('stop', error)
        return response

    def _on_pause(self, request, response):
        try:
            if request.data:
                self.servo.clear()
                response.success, response.message = self.runner.pause()
            else:
                response.success, response.message = self.runner.resume()
        except Exception as error:
            response.success, response.message = self._service_error(
                'pause' if request.data else 'resume', error)
        return response

    def _service_error(self, service, error):
        self.get_logger().error(f'{service}: {type(error).__name__}: {error}')
        return False, f'internal error: {type(error).__name__}: {error}'

    def destroy_node(self):
        if self.follow_trajectory is not None:
            self.follow_trajectory.destroy()
        if self.plan_service is not None:
            self.plan_service.destroy()
        if self.cartesian_action is not None:
            self.cartesian_action.destroy()
        self._stop_intake()
        self.streamer.stop()
        self.runner.close()
        self._outbox.put(None)
        self._status_thread.join(1.0)
        self._message_worker.close()
        return super().destroy_node()


# The main thread's spin wakes this often to see a signal (s): without a timer (no simulated
# robot) nothing else may wake rcl's wait.
SIGNAL_POLL_S = 0.1
# At shutdown the stream plays the stop for at most this long (s) before it ends.
SHUTDOWN_BRAKE_S = 3.0
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _brake_to_rest(node):
    """
    Brake the robot to rest at shutdown.

    Refuse new goals, cancel the ones being planned, and stream the jerk-limited stop until
    the robot is at rest (at most :data:`SHUTDOWN_BRAKE_S`), so the last setpoint sent is a
    standstill, not a cruise velocity.
    """
    try:
        node.runner.close()
        deadline = time.monotonic() + SHUTDOWN_BRAKE_S
        streamer = getattr(node, 'streamer', None)  # a lifecycle node streams when active
        while node.runner.moving and streamer is not None and streamer.running \
                and time.monotonic() < deadline:
            time.sleep(node.config.period_s)
        if node.runner.moving:
            node.get_logger().warning(
                f'shutdown: still moving after {SHUTDOWN_BRAKE_S:g} s of braking')
    except Exception as error:  # the cleanup after this must run whatever happens here
        node.get_logger().error(f'shutdown: {type(error).__name__}: {error}')


def _spin_until(executor, stop):
    """Spin ``executor`` until ``stop`` is set or the context ends."""
    try:
        while not stop.is_set() and executor.context.ok():
            executor.spin_once(timeout_sec=SIGNAL_POLL_S)
    except Exception:  # the context went down under it: shutting down
        pass


def _lifecycle_requested():
    """
    Return the ``lifecycle`` parameter as the command line and parameter files give it.

    It is read by rcl itself (node name and namespace remappings applied) on a short-lived
    node of the same name, before the real node, plain or managed, is created.
    """
    probe = rclpy.create_node('traj_node', start_parameter_services=False,
                              enable_rosout=False)
    try:
        value = probe.declare_parameter('lifecycle', False).value
    finally:
        probe.destroy_node()
    return bool(value)


def main(args=None, node_class=None):
    """
    Run the console script ``traj_node``; ``traj_node sim ...`` runs the simulated robot alone.

    ``node_class``: the node to run (default :class:`TrajNode`, or the lifecycle node with
    ``-p lifecycle:=true``; the lifecycle node's console script passes its own).

    SIGINT and SIGTERM (also when SIGINT was ignored at start, as for a background job) set a
    flag the main thread's spin sees within :data:`SIGNAL_POLL_S`. Then new goals are refused,
    goals being planned are cancelled, and the jerk-limited stop is streamed until the robot is
    at rest (:func:`_brake_to_rest`); the executor lets the callbacks still running on its other
    threads finish, and only then do the nodes and the context go. (rclpy's own handlers
    shut the context down at once, under callbacks still publishing on it.) Further signals
    during that shutdown are ignored.
    """
    argv = list(sys.argv if args is None else args)
    if len(argv) > 1 and argv[1] == 'sim':
        from .sim import main as sim_main

        return sim_main([argv[0]] + argv[2:])
    bound_heap_growth()  # before rclpy and the node start their threads
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop_requested = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop_requested.set())
                for signum in STOP_SIGNALS}
    nodes, executor = [], None
    sim_done, sim_thread, sim_executor = threading.Event(), None, None
    try:
        try:
            if node_class is None:
                node_class = TrajNode
                if _lifecycle_requested():
                    from .lifecycle_node import LifecycleTrajNode as node_class
            node = node_class()
        except (InvalidInputError, ParameterException) as error:
            # A bad parameter file or -p value: one line naming it, no traceback (rclpy says
            # e.g. "Trying to set parameter 'control_rate' to '500' of type 'INTEGER', ...").
            print(f'traj_node: {type(error).__name__}: {error}'.splitlines()[0], file=sys.stderr)
            return 2
        nodes.append(node)
        executor = make_executor()
        executor.add_node(node)

        def start_simulation():
            # The simulated robot of `simulate`, once the node has its configuration (at once,
            # or at a lifecycle node's configure): started once.
            nonlocal sim_thread, sim_executor
            if sim_thread is not None or getattr(node, 'config', None) is None \
                    or not node.config.simulate:
                return
            from .sim import SimulatedRobot

            sim = SimulatedRobot.for_node(node)
            nodes.append(sim)
            sim_executor = SingleThreadedExecutor()
            sim_executor.add_node(sim)
            # Its own thread: its timer and setpoint subscription run at hundreds of Hz.
            sim_thread = threading.Thread(target=_spin_until, args=(sim_executor, sim_done),
                                          daemon=True, name='traj_node_sim')
            sim_thread.start()

        start_simulation()
        node.on_configured = start_simulation  # a lifecycle node calls it after configure
        freeze_startup_objects()  # full collections then skip the startup heap
        while not stop_requested.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SIGNAL_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for signum in STOP_SIGNALS:
            signal.signal(signum, signal.SIG_IGN)  # a second Ctrl-C must not break the cleanup
        for node in nodes:
            if isinstance(node, TrajNode) and hasattr(node, 'runner'):
                _brake_to_rest(node)
        sim_done.set()  # the simulated robot followed the brake; now it stops
        if sim_thread is not None:
            sim_thread.join(1.0)
            sim_executor.shutdown(timeout_sec=1.0)
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        for signum, handler in previous.items():
            if handler is not None:  # None: not a Python handler, nothing to restore
                signal.signal(signum, handler)
    return 0


if __name__ == '__main__':
    sys.exit(main())
