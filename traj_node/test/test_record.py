"""
traj-record: a goal recorded into a rosbag2 mcap bag and read back.

The setpoints, the plan and the statuses in the bag are the ones the node published, the
Trajectory read back passes through every recorded setpoint, and traj-plan plot draws it.
"""

from conftest import joint_goal, JOINTS
from numpy.testing import assert_allclose
import pytest
from traj_node.core.errors import InvalidInputError
from traj_node.tools import record


def stamp_of(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_a_recorded_goal_reads_back_sample_for_sample(ros, tmp_path):
    # A deep setpoint history, so that on a loaded machine no subscriber loses one.
    ros.start_node(setpoint_type='joint_trajectory', **{
        f'qos_overrides.{ros.namespace}/traj_node/setpoint.publisher.depth': 1000})
    bag = tmp_path / 'demo'
    recorder, writer = record.make_recorder(bag, ros.namespace + '/traj_node',
                                            context=ros.context)
    ros.add(recorder)
    ros.spin_until(lambda: writer.counts[ros.namespace + '/traj_node/setpoint'] > 5,
                   what="the recorder's first setpoints")
    start = len(ros.setpoints)
    accepted = ros.next_status(ros.send(joint_goal(JOINTS, [[0.6, -0.4, 0.8]])), timeout=15)
    assert accepted['state'] == 'accepted', accepted
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=6)
    ros.spin_for(0.3)
    writer.close()
    assert (bag / 'metadata.yaml').is_file() and list(bag.glob('*.mcap'))

    contents = record.read_bag(bag)
    names = record.topics(ros.namespace + '/traj_node')
    assert set(contents) == set(names.values())
    # Setpoints: every one the test received during the goal is in the bag, same values.
    recorded = {stamp_of(m): m.points[0] for _, m in contents[names['setpoints']]}
    first, last = min(recorded), max(recorded)
    seen = [m for m in ros.setpoints[start:] if first <= stamp_of(m) <= last]
    matched = [m for m in seen if stamp_of(m) in recorded]
    assert len(matched) == len(seen) > 100
    for msg in matched:
        point = recorded[stamp_of(msg)]
        assert_allclose(point.positions, msg.points[0].positions, rtol=0, atol=0)
        assert_allclose(point.velocities, msg.points[0].velocities, rtol=0, atol=0)
    # The Trajectory read back passes through every recorded setpoint (p, v, a).
    trajectory, t0 = record.setpoint_trajectory(bag)
    times, positions, velocities, accelerations, joint_names = record.setpoint_samples(
        contents)
    assert joint_names == JOINTS and t0 == times[0]
    sampled = trajectory.sample(times - t0)
    assert_allclose(sampled.positions, positions, atol=1e-9)
    assert_allclose(sampled.velocities, velocities, atol=1e-9)
    assert_allclose(positions[-1], [0.6, -0.4, 0.8], atol=1e-9)
    # The plan: the one the node published, exact through its knots.
    plan, plan_start = record.plan_trajectory(bag)
    published = ros.trajectories[-1]
    assert plan_start == stamp_of(published)
    assert_allclose(plan.duration, float(accepted['duration']), atol=1e-6)
    assert_allclose(plan.sample([plan.duration]).positions[0], [0.6, -0.4, 0.8], atol=1e-9)
    # The statuses, in order.
    states = [s['state'] for s in record.statuses(bag) if s['goal_id'] == accepted['goal_id']]
    assert states == ['accepted', 'executing', 'succeeded']


def test_traj_plan_plot_draws_a_bag(ros, tmp_path):
    from traj_node.tools.cli import main

    ros.start_node()  # joint_state setpoints: positions and velocities
    bag = tmp_path / 'stream'
    recorder, writer = record.make_recorder(bag, ros.namespace + '/traj_node',
                                            context=ros.context)
    ros.add(recorder)
    accepted = ros.next_status(ros.send(joint_goal(JOINTS, [[0.3, 0.2, -0.1]])), timeout=15)
    ros.wait_state(accepted['goal_id'], 'succeeded', timeout=6)
    writer.close()
    out = tmp_path / 'stream.png'
    assert main(['plot', str(bag), '--out', str(out)]) == 0
    assert out.stat().st_size > 10000
    assert main(['plot', str(bag), '--source', 'plan', '--out', str(tmp_path / 'p.png')]) == 0
    trajectory, _ = record.setpoint_trajectory(bag)
    assert_allclose(trajectory.sample([trajectory.duration]).positions[0], [0.3, 0.2, -0.1],
                    atol=1e-9)


def test_bad_bags_are_named(tmp_path):
    with pytest.raises(InvalidInputError, match="bag '.*nothing' does not exist"):
        record.read_bag(tmp_path / 'nothing')
    (tmp_path / 'junk').mkdir()
    with pytest.raises(InvalidInputError, match='cannot be read'):
        record.read_bag(tmp_path / 'junk')
    (tmp_path / 'exists').mkdir()
    with pytest.raises(InvalidInputError, match='exists: a bag is never written over'):
        record.BagWriter(tmp_path / 'exists')
