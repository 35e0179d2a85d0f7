"""
A method added in one file outside the package (``dwell_method.py``, beside this test).

It is found two ways, with no other file touched:

- by an entry point of the group ``traj_node.methods`` (a distribution's ``entry_points.txt``,
  as a plugin package's setup.py would declare it): ``traj-plan --help`` lists it with its
  summary, capabilities and options, and ``traj-plan plan`` plans it;
- by importing the module in the process (its ``register_method`` runs): the node accepts it
  as ``timed_method`` and streams a goal planned by it, in its planning worker.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

from conftest import joint_goal, JOINTS
import numpy as np
from numpy.testing import assert_allclose
import pytest
import yaml

TEST_DIR = Path(__file__).resolve().parent


def plugin_environment(tmp_path):
    """
    Return an environment with a distribution declaring ``dwell`` as an entry point.

    Its sys.path has the distribution (the module itself stays in the test folder).
    """
    info = tmp_path / 'traj_node_dwell-1.0.dist-info'
    info.mkdir()
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: traj-node-dwell\nVersion: 1.0\n')
    (info / 'entry_points.txt').write_text('[traj_node.methods]\ndwell = dwell_method\n')
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(tmp_path), str(TEST_DIR)] + ([env['PYTHONPATH']] if env.get('PYTHONPATH') else []))
    return env


def traj_plan(*argv, env):
    done = subprocess.run([sys.executable, '-m', 'traj_node.tools.cli', *map(str, argv)],
                          capture_output=True, text=True, timeout=120, env=env)
    return done.returncode, done.stdout, done.stderr


def test_an_entry_point_method_is_listed_by_traj_plan_help(tmp_path):
    env = plugin_environment(tmp_path)
    status, out, err = traj_plan('--help', env=env)
    assert status == 0, err
    lines = out.splitlines()
    k = lines.index('  dwell: rest at every waypoint, held there for options.dwell s')
    assert lines[k + 1] == '      [needs times, vias, C2, starts at rest]'
    assert lines[k + 2] == '      options: dwell (number >= 0 (seconds))'
    # Without the entry point the method is unknown: the listing comes from the registry.
    status, out, _ = traj_plan('--help', env=dict(os.environ))
    assert status == 0 and 'dwell' not in out


def test_an_entry_point_method_plans_through_traj_plan_with_its_options(tmp_path):
    env = plugin_environment(tmp_path)
    request = {'method': 'dwell', 'joint_names': ['a'], 'options': {'dwell': 0.5},
               'waypoints': [{'positions': [0.0], 'time': 0.0},
                             {'positions': [1.0], 'time': 1.0},
                             {'positions': [3.0], 'time': 2.0}]}
    path = tmp_path / 'request.yaml'
    path.write_text(yaml.safe_dump(request))
    status, out, err = traj_plan('plan', path, '--times', '0,0.5,1,1.25,1.5,2.5', env=env)
    assert status == 0, err
    result = json.loads(out)
    positions = np.array(result['positions'])[:, 0]
    # Quintic rest to rest 0 -> 1 over [0, 1] (half way at 0.5), held at 1 over [1, 1.5],
    # then 1 -> 3 over [1.5, 2.5].
    assert_allclose(positions, [0.0, 0.5, 1.0, 1.0, 1.0, 3.0], atol=1e-12)
    assert result['duration'] == pytest.approx(2.5)
    request['options'] = {'dwell': -1}
    path.write_text(yaml.safe_dump(request))
    status, out, err = traj_plan('plan', path, env=env)
    assert status == 2
    assert err.strip() == ('traj-plan: error: options.dwell is -1: must be a finite number of '
                           'seconds >= 0')


def test_the_node_accepts_an_imported_method_and_plans_it_in_its_worker(ros):
    import dwell_method  # noqa: F401  (registers "dwell")
    from rclpy.parameter import Parameter

    node = ros.start_node(planning_process=True)
    result = node.set_parameters([Parameter('timed_method', value='dwell')])[0]
    assert result.successful, result.reason
    assert node.config.timed_method == 'dwell'
    bad = node.set_parameters([Parameter('timed_method', value='dwel')])[0]
    assert not bad.successful and 'dwell' in bad.reason  # the known list names it
    goal = [[0.1, 0.0, 0.0], [0.2, 0.1, 0.0]]
    # The first plan may wait for the worker's fork server to import the core (seconds on a
    # loaded machine).
    verdict = ros.next_status(ros.send(joint_goal(JOINTS, goal, times=[1.0, 2.0])), timeout=30)
    assert verdict['state'] == 'accepted', verdict
    assert float(verdict['duration']) == pytest.approx(2.0, abs=1e-6)
    ros.wait_state(verdict['goal_id'], 'succeeded', timeout=5)
    ros.wait_final(goal[-1], atol=1e-9)
