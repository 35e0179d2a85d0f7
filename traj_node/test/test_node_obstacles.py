"""
The node with a collision scene (launch-free, RosHarness).

Every goal's plan is checked in the planning worker, a colliding goal is rejected naming the
time, link and obstacle while the running motion goes on, ``~/obstacles`` markers change what
it accepts at run time, and ``avoid_collisions`` plans joint goals around the obstacles.

The planar 2R arm of urdf/planar_2r_collision.urdf and the block of
examples/scene_planar_2r.yaml.
"""

import os
import re

from conftest import joint_goal
import numpy as np
import pytest

pytest.importorskip('fcl')
pytest.importorskip('ompl')

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
URDF = os.path.join(ROOT, 'urdf', 'planar_2r_collision.urdf')
SCENE = os.path.join(ROOT, 'examples', 'scene_planar_2r.yaml')
JOINTS = ['alpha', 'beta']
START, ACROSS, FOLDED = [-1.2, 0.6], [1.2, -0.6], [-1.2, 2.0]
# Behind the block from every state of the motion START -> FOLDED (checked on 25 of its states
# and on its neighbours 0.2 rad around), so a goal there collides whenever it is planned; from
# mid-way through that motion the way to ACROSS passes the block.
BEHIND = [0.6, -0.6]


def collides(obstacle):
    return r"at t = \d+\.\d{3} s link 'link2' collides with obstacle '" + obstacle + "'"


def start_2r(ros, **parameters):
    with open(URDF, encoding='utf-8') as stream:
        urdf = stream.read()
    values = {'joint_names': JOINTS, 'initial_positions': START, 'robot_description': urdf,
              'base_link': 'base_link', 'scene_file': SCENE, 'max_velocity': [2.0, 2.0],
              'max_acceleration': [4.0, 4.0], 'max_jerk': [20.0, 20.0]}
    values.update(parameters)
    return ros.start_node(**values)


def markers(*entries):
    """Build a MarkerArray of ``(action, ns, id, type, position, scale)`` entries."""
    from visualization_msgs.msg import Marker, MarkerArray

    array = MarkerArray()
    for action, ns, marker_id, kind, position, scale in entries:
        marker = Marker(action=action, ns=ns, id=marker_id, type=kind)
        marker.header.frame_id = 'base_link'
        marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = position
        marker.scale.x, marker.scale.y, marker.scale.z = scale
        array.markers.append(marker)
    return array


def publish_markers(ros, node, array, expect):
    publisher = ros.client.create_publisher(type(array), 'traj_node/obstacles', 10)
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, what='~/obstacles')
    publisher.publish(array)
    ros.spin_until(lambda: node.obstacles.scene.obstacle_names == expect,
                   what=f'obstacles {expect} (have {node.obstacles.scene.obstacle_names})')
    ros.spin_until(lambda: node.config.scene.obstacle_names == expect, what='the config')


def verdict(ros, target):
    return ros.next_status(ros.send(joint_goal(JOINTS, [target])), timeout=15)


def test_markers_change_what_the_node_accepts(ros):
    from visualization_msgs.msg import Marker

    node = start_2r(ros)
    assert node.config.scene.obstacle_names == ['block']
    rejected = verdict(ros, ACROSS)
    assert rejected['state'] == 'rejected'
    assert re.search(collides('block'), rejected['reason']), rejected
    # DELETEALL with an empty ns clears every obstacle, the scene file's too
    publish_markers(ros, node, markers((Marker.DELETEALL, '', 0, 0, (0, 0, 0), (0, 0, 0))), [])
    accepted = verdict(ros, ACROSS)
    assert accepted['state'] == 'accepted', accepted
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=10)
    ros.wait_final(ACROSS)
    # a CUBE where the block was: the way back collides with it
    cube = (Marker.ADD, 'blocks', 1, Marker.CUBE, (0.75, 0.0, 0.0), (0.2, 0.2, 0.5))
    publish_markers(ros, node, markers(cube), ['blocks/1'])
    back = verdict(ros, START)
    assert back['state'] == 'rejected'
    assert re.search(collides('blocks/1'), back['reason']), back
    # replaced by a small SPHERE far away, then a CYLINDER; DELETE removes the sphere
    publish_markers(ros, node, markers(
        (Marker.ADD, 'blocks', 1, Marker.SPHERE, (-0.8, -0.8, 0.0), (0.1, 0.1, 0.1)),
        (Marker.ADD, 'posts', 7, Marker.CYLINDER, (-0.8, 0.8, 0.0), (0.1, 0.1, 0.4)),
        (Marker.ADD, 'bad', 1, Marker.ARROW, (0, 0, 0), (1, 1, 1))),
        ['blocks/1', 'posts/7'])
    assert node.obstacles.scene.obstacle('blocks/1').shape.kind == 'sphere'
    assert node.obstacles.scene.obstacle('posts/7').shape.dimensions == (0.05, 0.4)
    assert any("marker 'bad/1' has type 0" in r for r in node.obstacles.refusals)
    publish_markers(ros, node, markers((Marker.DELETE, 'blocks', 1, 0, (0, 0, 0), (0, 0, 0))),
                    ['posts/7'])
    # a parameter change keeps the obstacles the markers left
    from rclpy.parameter import Parameter

    assert node.set_parameters([Parameter('velocity_scaling', value=0.9)])[0].successful
    assert node.config.scene.obstacle_names == ['posts/7']
    home = verdict(ros, START)
    assert home['state'] == 'accepted', home
    ros.wait_state(home['goal_id'], 'succeeded', timeout=10)


def marker(ns, marker_id, position, quaternion=(0.0, 0.0, 0.0, 1.0), scale=(0.1, 0.1, 0.1),
           kind=1):
    """Return an ADD marker in base_link: a CUBE unless ``kind`` says otherwise."""
    from visualization_msgs.msg import Marker

    message = Marker(action=Marker.ADD, ns=ns, id=marker_id, type=kind)
    message.header.frame_id = 'base_link'
    message.pose.position.x, message.pose.position.y, message.pose.position.z = position
    orientation = message.pose.orientation
    orientation.x, orientation.y, orientation.z, orientation.w = quaternion
    message.scale.x, message.scale.y, message.scale.z = scale
    return message


def test_each_bad_marker_is_refused_by_name_and_the_others_of_its_array_apply(ros):
    """
    Refuse bad markers one by one: the rest of the array applies.

    A quaternion of components 1e160 (its plain norm overflows to inf) is the rotation it
    stands for; a marker beyond 1e6 m or larger than 1e6 m is refused by name.
    """
    from visualization_msgs.msg import MarkerArray

    node = start_2r(ros)
    array = MarkerArray(markers=[
        marker('m', 1, (0.5, 0.0, 0.0)),
        marker('m', 2, (-0.5, 0.5, 0.0), (1e160, 0.0, 0.0, 1e160), (0.1, 0.2, 0.4)),
        marker('m', 3, (1e200, 0.0, 0.0)),
        marker('m', 4, (0.0, 0.5, 0.0), scale=(2e6, 0.1, 0.1)),
        marker('m', 5, (-0.5, -0.5, 0.0), (0.0, 0.0, 1e-200, 0.0)),
        marker('m', 6, (0.0, -0.5, 0.0))])
    publish_markers(ros, node, array, ['block', 'm/1', 'm/2', 'm/5', 'm/6'])
    scene = node.obstacles.scene
    # 90 degrees about x: y onto z
    np.testing.assert_allclose(scene.obstacle('m/2').pose[:3, :3],
                               [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    # 180 degrees about z
    np.testing.assert_allclose(scene.obstacle('m/5').pose[:3, :3], np.diag([-1.0, -1.0, 1.0]),
                               atol=1e-12)
    assert node.obstacles.refusals == [
        "marker 'm/3' has position [1e+200, 0.0, 0.0]: every coordinate must be within "
        "+-1e+06 m of 'base_link'",
        "marker 'm/4' has scale [2000000.0, 0.1, 0.1]: every component must be at most "
        '1e+06 m']


def test_a_marker_that_fails_in_any_other_way_is_refused_by_name_alone():
    """apply_markers: a marker whose fields break the conversion is one refusal."""
    from types import SimpleNamespace

    from traj_node.collision import load_scene, RobotGeometry
    from traj_node.ros.obstacles import apply_markers

    scene = load_scene(SCENE, RobotGeometry.from_urdf(URDF, 'base_link', JOINTS))
    broken = SimpleNamespace(ns='m', id=2, action=0, type=1,
                             header=marker('m', 2, (0, 0, 0)).header,
                             scale=SimpleNamespace(x='wide', y=0.1, z=0.1))
    changed, refusals = apply_markers(
        scene, [marker('m', 1, (0.5, 0, 0)), broken, marker('m', 3, (-0.5, 0, 0))], 'base_link')
    assert changed.obstacle_names == ['block', 'm/1', 'm/3']
    assert refusals == ["marker 'm/2' cannot be applied: ValueError: could not convert string "
                        "to float: 'wide'"]


def test_one_marker_array_builds_one_scene_and_the_obstacle_count_is_capped(monkeypatch):
    from traj_node.collision import load_scene, RobotGeometry, Scene
    from traj_node.ros.obstacles import apply_markers
    from visualization_msgs.msg import Marker

    scene = load_scene(SCENE, RobotGeometry.from_urdf(URDF, 'base_link', JOINTS))
    builds = []
    init = Scene.__init__

    def counted(self, *args, **kwargs):
        builds.append(1)
        init(self, *args, **kwargs)

    monkeypatch.setattr(Scene, '__init__', counted)
    array = [marker('m', i, (5.0 + 0.01 * i, 0.0, 0.0)) for i in range(1001)]
    delete = Marker(action=Marker.DELETE, ns='m', id=3)
    changed, refusals = apply_markers(scene, array + [delete, marker('m', 1001, (4, 0, 0))],
                                      'base_link')
    assert len(builds) == 1
    # the block and 999 markers make 1000; m/999 and m/1000 are refused, then DELETE m/3
    # frees a place for m/1001
    names = changed.obstacle_names
    assert len(names) == 1000 and names[:3] == ['block', 'm/0', 'm/1'] and names[-1] == 'm/1001'
    assert 'm/3' not in names and 'm/999' not in names
    assert refusals == [
        f"marker 'm/{i}' would be obstacle 1001: the scene holds at most 1000 (delete some "
        'first)' for i in (999, 1000)]
    # an array that changes nothing keeps the scene
    builds.clear()
    same, refusals = apply_markers(changed, [marker('m', 5000, (1e7, 0, 0))], 'base_link')
    assert same is changed and builds == [] and len(refusals) == 1


def test_a_colliding_goal_is_rejected_while_the_motion_goes_on(ros):
    start_2r(ros)
    running = verdict(ros, FOLDED)
    assert running['state'] == 'accepted', running
    ros.wait_state(running['goal_id'], 'executing')
    ros.spin_for(0.1)
    moving = ros.last_positions()
    refused = verdict(ros, BEHIND)
    assert refused['state'] == 'rejected'
    assert re.search(collides('block'), refused['reason']), refused
    ros.wait_state(running['goal_id'], 'succeeded', timeout=10)
    ros.wait_final(FOLDED)
    assert not np.allclose(moving, FOLDED)  # it was moving when the other goal came


def go_around_the_block(ros, node):
    """Send the goal across the block; it succeeds and every streamed setpoint is clear."""
    first = len(ros.setpoints)
    goal = verdict(ros, ACROSS)
    assert goal['state'] == 'accepted', goal
    ros.wait_state(goal['goal_id'], 'succeeded', timeout=15)
    ros.wait_final(ACROSS)
    positions = np.array([list(m.position) for m in ros.setpoints[first:]])
    scene = node.config.scene
    assert not scene.in_collision(positions[:, [0, 1]]).any()
    assert min(scene.clearance(q)[0] for q in positions[::5]) > 0


def test_avoid_collisions_plans_joint_goals_around_the_block(ros):
    from rclpy.parameter import Parameter

    node = start_2r(ros, avoid_collisions=True)
    go_around_the_block(ros, node)
    # switched off at run time: the straight way back is refused again
    assert node.set_parameters([Parameter('avoid_collisions', value=False)])[0].successful
    back = verdict(ros, START)
    assert back['state'] == 'rejected', back


def test_a_method_that_needs_a_scene_plans_around_the_block_without_avoid_collisions(ros):
    # method collision_free declares needs_scene: the node passes it the scene and plans
    # from rest, as avoid_collisions does for every method.
    node = start_2r(ros, method='collision_free')
    assert not node.config.avoid_collisions
    go_around_the_block(ros, node)


def test_scene_parameters_are_validated(ros):
    from rclpy.parameter import Parameter

    node = start_2r(ros, scene_file='')
    assert node.config.scene is None and node.obstacles.subscription is None
    result = node.set_parameters([Parameter('avoid_collisions', value=True)])[0]
    assert not result.successful
    assert 'avoid_collisions is true without scene_file' in result.reason
    assert 'read-only' in node.set_parameters(
        [Parameter('scene_file', value=SCENE)])[0].reason


def test_a_scene_needs_the_robot_model():
    from rclpy.parameter import Parameter
    from traj_node.core.errors import InvalidInputError
    from traj_node.ros.parameters import make_config, PARAMETERS

    values = {name: None if isinstance(default, Parameter.Type) else default
              for name, (default, *_rest) in PARAMETERS.items()}
    values.update(joint_names=JOINTS, max_velocity=[2.0], max_acceleration=[4.0],
                  max_jerk=[20.0], scene_file=SCENE)
    with pytest.raises(InvalidInputError, match='scene_file is set without robot_description'):
        make_config(values)


def test_a_node_whose_scene_file_has_a_bad_disable_collisions_entry_exits_2_naming_it(tmp_path):
    import subprocess
    import sys

    import yaml

    scene = tmp_path / 'scene.yaml'
    scene.write_text('disable_collisions:\n  - 5\nobstacles:\n  - {name: block, type: box, '
                     'size: [0.2, 0.2, 0.5], position: [0.75, 0.0, 0.0]}\n')
    with open(URDF, encoding='utf-8') as stream:
        urdf = stream.read()
    parameters = tmp_path / 'parameters.yaml'
    parameters.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'joint_names': JOINTS, 'initial_positions': START, 'robot_description': urdf,
        'base_link': 'base_link', 'scene_file': str(scene), 'max_velocity': [2.0, 2.0],
        'max_acceleration': [4.0, 4.0], 'max_jerk': [20.0, 20.0]}}}))
    done = subprocess.run([sys.executable, '-m', 'traj_node.ros.node', '--ros-args',
                           '--params-file', str(parameters)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert 'Traceback' not in done.stderr and done.stderr.strip().count('\n') == 0, done.stderr
    assert 'scene.disable_collisions[0] is 5: must be a pair of names [a, b]' in done.stderr


# A straight-down configuration, clear of the block; reached from START away from it.
DOWN = [-1.5708, 0.0]


def test_a_new_robot_description_is_checked_with_its_own_geometry_and_the_markers(ros):
    from std_msgs.msg import String
    from traj_node.ros import qos
    from visualization_msgs.msg import Marker

    node = start_2r(ros)
    # 0.17 m below the tip of the arm pointing down: clear of the URDF's 0.5 m link2.
    cube = (Marker.ADD, 'blocks', 1, Marker.CUBE, (0.0, -1.3, 0.0), (0.2, 0.2, 0.2))
    publish_markers(ros, node, markers(cube), ['block', 'blocks/1'])
    for target in (DOWN, START):
        goal = verdict(ros, target)
        assert goal['state'] == 'accepted', goal
        ros.wait_state(goal['goal_id'], 'succeeded', timeout=10)
    # The new model's link2 is a 1 m bar: pointing down, it reaches into the cube.
    with open(URDF, encoding='utf-8') as stream:
        urdf = stream.read()
    old = ('<link name="link2">\n    <collision><origin xyz="0.25 0 0" rpy="0 0 0"/><geometry>'
           '<box size="0.5 0.06 0.06"/>')
    assert old in urdf
    longer = urdf.replace(old, old.replace('0.25 0 0', '0.5 0 0').replace('0.5 0.06', '1.0 0.06'))
    publisher = ros.client.create_publisher(String, 'robot_description',
                                            qos.fresh(qos.ROBOT_DESCRIPTION_QOS))
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, what='robot_description')
    publisher.publish(String(data=longer))
    ros.spin_until(lambda: 'applied' in ros.states('robot_description'), timeout=10,
                   what='the description applied')
    scene = node.config.scene
    assert scene.obstacle_names == ['block', 'blocks/1']  # the scene file's and the marker's
    assert [e.shape.dimensions for e in scene.robot.elements if e.link == 'link2'] == [
        (1.0, 0.06, 0.06)]
    assert node.runner.config.scene is scene and node.obstacles.scene is scene
    rejected = verdict(ros, DOWN)
    assert rejected['state'] == 'rejected', rejected
    assert re.search(collides('blocks/1'), rejected['reason']), rejected
    # markers after the new model build on its geometry
    publish_markers(ros, node, markers((Marker.DELETE, 'blocks', 1, 0, (0, 0, 0), (0, 0, 0))),
                    ['block'])
    assert node.config.scene.robot is scene.robot
    free = verdict(ros, DOWN)
    assert free['state'] == 'accepted', free
    ros.wait_state(free['goal_id'], 'succeeded', timeout=10)


def test_markers_and_a_parameter_change_at_once_both_reach_the_runner(ros):
    """
    A marker array and a parameter change run together; the runner ends with both.

    The markers' change is held between installing its configuration and handing it to the
    runner until the parameter change (another thread) has finished, or for 1 s if that waits
    for the markers' change to end: applied in either order, each must build on the other.
    """
    import threading

    from rclpy.parameter import Parameter
    from visualization_msgs.msg import Marker, MarkerArray

    node = start_2r(ros)
    assert node.config.limits.max_velocity.tolist() == [2.0, 2.0]
    warm_up = node._warm_up
    markers_inside, parameters_done = threading.Event(), threading.Event()

    def held_warm_up():
        warm_up()
        if threading.current_thread().name != 'parameters' and not markers_inside.is_set():
            markers_inside.set()
            parameters_done.wait(1.0)

    node._warm_up = held_warm_up
    results = []

    def change_parameters():
        markers_inside.wait(10.0)
        results.extend(node.set_parameters([Parameter('velocity_scaling', value=0.5)]))
        parameters_done.set()

    thread = threading.Thread(target=change_parameters, name='parameters')
    thread.start()
    cube = (Marker.ADD, 'blocks', 1, Marker.CUBE, (-0.8, 0.0, 0.0), (0.2, 0.2, 0.2))
    publisher = ros.client.create_publisher(MarkerArray, 'traj_node/obstacles', 10)
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, what='~/obstacles')
    publisher.publish(markers(cube))
    ros.spin_until(parameters_done.is_set, timeout=10, what='the parameter change')
    thread.join()
    assert results[0].successful
    for config in (node.config, node.runner.config):
        assert config.scene.obstacle_names == ['block', 'blocks/1']
        assert config.limits.max_velocity.tolist() == [1.0, 1.0]  # 2 rad/s scaled by 0.5
    assert node.runner.config is node.config


def test_the_obstacles_subscription_takes_qos_overrides(ros):
    from rclpy.qos import ReliabilityPolicy

    name = f'{ros.namespace}/traj_node/obstacles'
    start_2r(ros, **{f'qos_overrides.{name}.subscription.reliability': 'best_effort'})
    get = ros.client.get_subscriptions_info_by_topic
    ros.spin_until(lambda: len(get(name)) == 1, what='the obstacles subscription')
    assert get(name)[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT


def test_a_cartesian_plan_through_the_block_is_refused_with_invalid_naming_the_obstacle(ros):
    """A refused plan, like every other refusal: INVALID (-1), not ABORTED (a stop's code)."""
    pytest.importorskip('traj_node_interfaces.srv')
    from traj_node_interfaces.action import ExecuteCartesian
    from traj_node_interfaces.msg import CartesianSegment
    from traj_node_interfaces.srv import PlanCartesian

    start_2r(ros, tip_link='tool', max_linear_velocity=0.5, max_linear_acceleration=2.0,
             scale_infeasible_timing=True)
    line = CartesianSegment(type=CartesianSegment.LIN)
    # From the tool at START (0.594, -0.748) to (0.8, 0.4): the line crosses y = 0 at
    # x = 0.728, inside the block.
    line.pose.position.x, line.pose.position.y = 0.8, 0.4
    response = ros.call(PlanCartesian, 'traj_node/plan_cartesian',
                        PlanCartesian.Request(segments=[line]), timeout=15)
    assert not response.success
    assert response.error_code == ExecuteCartesian.Result.INVALID == -1
    assert re.search(collides('block'), response.message), response.message


def test_a_servo_target_whose_motion_collides_is_refused_and_one_clear_of_the_block_taken(ros):
    """
    Check servo targets against the scene as goals are.

    The motion to ACROSS passes the block (the joint goal to it is rejected): as a servo
    target it is refused naming the link and obstacle, and the stream holds; a target clear
    of the block is taken and reached.
    """
    from trajectory_msgs.msg import JointTrajectory

    start_2r(ros)
    publisher = ros.client.create_publisher(JointTrajectory, 'traj_node/servo_goal', 10)
    ros.spin_until(lambda: publisher.get_subscription_count() > 0, what='the servo subscriber')
    publisher.publish(joint_goal(JOINTS, [ACROSS]))
    ros.spin_until(lambda: any(s['goal_id'] == 'servo' for s in ros.statuses),
                   what='the servo refusal')
    refused = next(s for s in ros.statuses if s['goal_id'] == 'servo')
    assert refused['state'] == 'refused'
    assert re.search(r'servo target refused: points\[0\]: the motion to the target collides '
                     + collides('block'), refused['reason']), refused['reason']
    ros.spin_for(0.2)
    assert np.abs(np.array(ros.setpoints[-1].position) - START).max() == 0.0
    publisher.publish(joint_goal(JOINTS, [FOLDED]))  # START -> FOLDED is clear of the block
    ros.wait_final(FOLDED, timeout=10)
    assert [s['state'] for s in ros.statuses if s['goal_id'] == 'servo'] == [
        'refused', 'servoing']
