"""
The node's reliability targets under load.

Tested on the quick versions of four scenarios of ``bench/bench_reliability.py`` (the bench
prints the same figures for every scenario).

Each scenario runs once per module, through the bench's own functions: the ``traj_node``
console script in its own process (6 joints, 500 Hz, v 2, a 5, j 50), a recorder process
recording every setpoint and status, and this process as the driver. Scenarios:

- storm: valid untimed goals (uniform +-2 rad, seeded) at 100 goals/s for 5 s;
- big plan: an untimed 300-point goal sent while a long motion runs (window: until its
  verdict; the bench's default is 1000 points, whose plan takes tens of seconds on a loaded
  2-core machine, with the same verdict);
- absurd joint_states: one joint at 1e300 / 1e9 while goals come (no simulated robot);
- fuzz: 300 seeded goals, mostly malformed, at 100 goals/s.
- the node's process with the shipped Fast DDS profile (no shared memory) beside peers that
  keep the default transports: it maps no shared-memory port and still runs a goal.

Targets asserted (each test proves its number): no position step above v_max dt and no
velocity step above a_max dt between consecutive setpoints, dt their header.stamp difference
(each setpoint is the motion sampled at its own stamp); every goal one first and one final
status; absurd joint_states never in the stream; malformed goals refused with a reason and the
node still up. The timing targets (published rate >= 99 %, no gap above 5 periods, and so no
step above one nominal period's worth) depend on the machine's load: the bench measures and
prints them, and they are not asserted here.
"""

import math
import os
from pathlib import Path
import sys

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'bench'))
import bench_reliability as rel  # noqa: E402, I100

pytestmark = pytest.mark.reliability


@pytest.fixture(scope='module')
def workdir(tmp_path_factory):
    if rel.console_script() is None:
        pytest.skip('the traj_node console script is not installed')
    return tmp_path_factory.mktemp('reliability')


@pytest.fixture(scope='module')
def storm(workdir):
    return rel.run_storm(workdir, rate=100.0, duration=5.0, seed=2)


@pytest.fixture(scope='module')
def big_plan(workdir):
    return rel.run_big_plan(workdir, cartesian=False, points=300, seed=3)


@pytest.fixture(scope='module')
def absurd(workdir):
    return rel.run_joint_states_fault(workdir, 'absurd', duration=3.0)


@pytest.fixture(scope='module')
def fuzz(workdir):
    return rel.run_fuzz(workdir, goals=300, rate=100.0, seed=1)


def assert_no_steps_per_stamp(result):
    """
    Assert no position step above v_max dt and no velocity step above a_max dt.

    dt is the header.stamp difference of the two setpoints: the stream is a consistent sampling
    of a motion within the limits, whatever periods it skipped.
    """
    stream = result.stream
    assert stream['setpoints'] > 100, stream
    bound = 1 + rel.STEP_TOLERANCE
    assert stream['pos_step_stamp'] <= bound and stream['vel_step_stamp'] <= bound, (
        f"{result.name}: position step {stream['pos_step_stamp']:.4g} x v_max dt, velocity "
        f"step {stream['vel_step_stamp']:.4g} x a_max dt")


def assert_one_first_one_final(result):
    goals = result.goals
    assert goals['sent'] > 0
    assert (goals['seen'], goals['one_first'], goals['one_final']) == (goals['sent'],) * 3, (
        f"{result.name}: {goals['sent']} goals sent, {goals['seen']} ids seen, "
        f"{goals['one_first']} with one first status, {goals['one_final']} with one final; "
        f"off the rule: {goals['problems'][:5]}")


# -- storm -------------------------------------------------------------------------------------
def test_storm_stream_has_no_step_above_the_limits_per_stamp(storm):
    assert_no_steps_per_stamp(storm)


def test_storm_every_goal_has_one_first_and_one_final_status(storm):
    assert_one_first_one_final(storm)


# -- a 1000-point goal planned while moving ----------------------------------------------------
def test_big_plan_stream_has_no_step_above_the_limits_per_stamp(big_plan):
    assert_no_steps_per_stamp(big_plan)


def test_big_plan_goal_has_one_first_and_one_final_status(big_plan):
    assert big_plan.extra['moving_at_send']
    assert_one_first_one_final(big_plan)


# -- absurd joint_states -----------------------------------------------------------------------
def test_absurd_joint_states_never_reach_the_stream(absurd):
    stream = absurd.stream
    assert stream['setpoints'] > 100 and absurd.goals['sent'] > 0
    assert math.isfinite(stream['max_abs_position']) and stream['nonfinite'] == 0, stream
    assert stream['max_abs_position'] < rel.ABSURD_BOUND, (
        f"max |position| in the stream {stream['max_abs_position']:.3g} with absurd "
        'joint_states (1e300, 1e9)')


def test_absurd_joint_states_every_goal_has_one_first_and_one_final_status(absurd):
    assert_one_first_one_final(absurd)


# -- fuzz --------------------------------------------------------------------------------------
def test_fuzz_stream_has_no_step_above_the_limits_per_stamp(fuzz):
    assert_no_steps_per_stamp(fuzz)


def test_fuzz_every_goal_has_one_first_and_one_final_status(fuzz):
    assert_one_first_one_final(fuzz)


# Kinds whose defect the message conversion finds (before a goal can be superseded): each
# such goal is rejected, whatever came after it. The others (unknown joints, stamps, limits,
# a start point at time_from_start 0 away from the commanded state) are checked against the
# node's joints, limits and state when planned, and may be superseded first.
REJECTED_AT_INTAKE = {
    'nan_position', 'inf_position', 'nan_velocity', 'inf_acceleration', 'short_positions',
    'long_positions', 'short_velocities', 'duplicate_joint', 'empty_names', 'empty_points',
    'empty_positions', 'non_increasing_times', 'negative_time',
    'nanosec_overflow', 'stamp_nanosec_overflow', 'too_many_points',
}
VALID = {'valid_untimed', 'valid_subset', 'many_points_valid'}


def test_fuzz_malformed_goals_rejected_with_a_reason_and_the_node_still_up(fuzz):
    """Every goal whose message is malformed is rejected, with a reason; no valid goal is."""
    first = {}
    for status in fuzz.harness.statuses():
        first.setdefault(status['id'], status)
    kind_of = fuzz.extra['kind_of']
    malformed = {g: k for g, k in kind_of.items() if k in REJECTED_AT_INTAKE}
    assert len(malformed) > 0.6 * len(kind_of), fuzz.extra['kinds']
    wrong = [(g, k, first.get(g)) for g, k in malformed.items()
             if first.get(g, {}).get('state') != 'rejected' or not first[g]['reason']]
    assert wrong == [], wrong[:5]
    refused_valid = [(g, k, first.get(g)) for g, k in kind_of.items()
                     if k in VALID and first.get(g, {}).get('state') == 'rejected']
    assert refused_valid == [], refused_valid[:5]
    assert fuzz.extra['all_taken']
    assert fuzz.extra['node_alive']
    assert 'Traceback' not in fuzz.harness.node_log.read_text(errors='replace')


# -- the node without shared memory ------------------------------------------------------------
UDP_PROFILE = Path(__file__).resolve().parent.parent / 'config' / 'fastdds_udp_localhost.xml'
TARGET_ATOL = 1e-6  # rad: ruckig ends within 1e-8 of its target


def shared_memory_ports(pid):
    """Return the Fast DDS shared-memory ports process ``pid`` has mapped (/proc maps)."""
    maps = Path(f'/proc/{pid}/maps').read_text()
    return sorted({line.split()[-1] for line in maps.splitlines()
                   if '/dev/shm/fastrtps_port' in line})


def run_goal_and_ports(workdir):
    """
    Run a goal through a fresh node.

    Returns its shared-memory ports, the goal's final status, and whether the recorder saw the
    stream reach the target.
    """
    with rel.Harness(workdir) as h:
        ports = shared_memory_ports(h.node.pid)
        target = np.array([0.3, -0.2, 0.1, 0.0, 0.2, -0.1])
        goal_id = h.max_goal_id() + 1
        h.driver.publish_goal(rel.joint_goal(h.joints, [target]))
        final = h.wait_status(goal_id, rel.FINAL_STATES)

        def arrived():
            last = h.last_setpoint()
            return last is not None and max(abs(last['position'] - target)) < TARGET_ATOL

        return ports, final, rel.wait_for(arrived, 10.0)


def test_the_shipped_udp_profile_takes_the_node_off_shared_memory_and_it_still_serves_peers(
        workdir, monkeypatch):
    """
    The node's process with the shipped profile maps no shared-memory port, yet streams.

    Its peers (recorder, simulated robot, driver) keep Fast DDS's default transports under the
    LOCALHOST discovery range and reach it over loopback UDP: a goal runs to its end, and the
    recorder sees the setpoints arrive at the target. The same harness without the profile maps
    ports, so the probe sees them when they are there.
    """
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        pytest.skip('a Fast DDS profile: the RMW in use is not rmw_fastrtps_cpp')
    ports, final, arrived = run_goal_and_ports(workdir)
    assert ports, 'the default node maps shared-memory ports'
    assert final is not None and final['state'] == 'succeeded', final
    assert arrived
    monkeypatch.setattr(rel, 'NODE_ENV', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                                          'FASTRTPS_DEFAULT_PROFILES_FILE': str(UDP_PROFILE)})
    ports, final, arrived = run_goal_and_ports(workdir)
    assert ports == []
    assert final is not None and final['state'] == 'succeeded', final
    assert arrived
