"""
Packaging: the core stays free of ROS, and colcon builds the package as ament_python.

The colcon test copies the repository into a temporary workspace's ``src`` as a user clones
it there. ``colcon list`` must find traj_node (ament_python) and traj_node_interfaces
(ament_cmake), and not the control_msgs stand-in, which a ROS install provides. It then builds
traj_node with the venv as the ROS prefix (``AMENT_PREFIX_PATH=sys.prefix``), so it proves what
a fresh ``colcon build`` produces: the console scripts under ``lib/traj_node`` (where
``ros2 run`` looks), the ament index marker and ``share/traj_node/package.xml``.
(traj_node_interfaces and the stand-in are built by ``./dev`` with the same colcon; the
action and service tests use that build.)
"""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
REPOSITORY = ROOT.parent
# What a clone holds besides the sources: the venv, git and build output stay out.
NOT_CLONED = ('.venv', '.git', 'build', 'install', 'log', '__pycache__', '*.pyc',
              '*.egg-info', '.pytest_cache')
BUILD_TIMEOUT_S = 240


def _run(command, cwd, env, timeout=BUILD_TIMEOUT_S):
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_core_never_imports_rclpy():
    core = sorted(p.stem for p in (ROOT / 'traj_node' / 'core').glob('*.py')
                  if p.stem != '__init__')
    cartesian = sorted(p.stem for p in (ROOT / 'traj_node' / 'cartesian').glob('*.py')
                       if p.stem != '__init__')
    modules = (['traj_node.core'] + [f'traj_node.core.{m}' for m in core]
               + [f'traj_node.cartesian.{m}' for m in cartesian]
               + ['traj_node.tools.cli', 'traj_node.tools.output', 'traj_node.tools.plot'])
    code = (
        'import importlib, sys\n'
        f'for name in {modules!r}:\n'
        '    importlib.import_module(name)\n'
        "ros = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'rosidl_runtime_py', 'trajectory_msgs', 'sensor_msgs', 'std_msgs'))\n"
        'print(ros)\n'
    )
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == '[]', f'ROS modules imported by the core: {done.stdout}'
    assert len(modules) >= 8  # the skeleton's own modules at least: the import list is real


@pytest.fixture(scope='module')
def colcon_workspace(tmp_path_factory):
    """``(workspace, env, list output)`` after ``colcon build`` of a copy of this package."""
    pytest.importorskip('colcon_core', reason='colcon is not installed in this environment')
    workspace = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(REPOSITORY, workspace / 'src' / 'traj_node_repo',
                    ignore=shutil.ignore_patterns(*NOT_CLONED))
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix, COLCON_HOME=str(workspace / '.colcon'))
    env.pop('COLCON_PREFIX_PATH', None)
    colcon = [str(Path(sys.executable).parent / 'colcon')]
    if not Path(colcon[0]).exists():
        colcon = [shutil.which('colcon') or pytest.skip('no colcon executable')]
    listed = _run(colcon + ['list', '--base-paths', 'src'], workspace, env)
    assert listed.returncode == 0, listed.stderr
    # traj_node alone: its run-time dependency traj_node_interfaces is built by ./dev (a
    # workspace build of it takes minutes); outside the crawled paths colcon does not ask for
    # it at build time.
    built = _run(colcon + ['build', '--base-paths', 'src/traj_node_repo/traj_node',
                           '--event-handlers', 'console_direct-'], workspace, env)
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    return workspace, env, listed.stdout


def test_colcon_finds_the_package_and_its_interfaces_but_not_the_stand_in(colcon_workspace):
    # catkin_pkg rejects a malformed package.xml (e.g. a bad maintainer e-mail) and colcon then
    # silently falls back to a plain python package: the type must be ros.ament_python.
    _, _, listed = colcon_workspace
    rows = sorted(tuple(line.split()) for line in listed.splitlines() if line.strip())
    assert rows == [
        ('traj_node', 'src/traj_node_repo/traj_node', '(ros.ament_python)'),
        ('traj_node_interfaces', 'src/traj_node_repo/traj_node_interfaces', '(ros.ament_cmake)'),
    ], listed
    # The stand-in is a well-formed package that colcon would build without its ignore marker.
    assert (REPOSITORY / 'standins' / 'COLCON_IGNORE').is_file()
    assert '<name>control_msgs</name>' in (
        REPOSITORY / 'standins' / 'control_msgs' / 'package.xml').read_text()


def test_colcon_install_tree(colcon_workspace):
    workspace, _, _ = colcon_workspace
    install = workspace / 'install' / 'traj_node'
    for relative in ('lib/traj_node/traj_node', 'lib/traj_node/traj-plan',
                     'share/ament_index/resource_index/packages/traj_node',
                     'share/traj_node/package.xml',
                     'share/traj_node/config/fastdds_udp_localhost.xml'):
        assert (install / relative).is_file(), relative
    for script in ('traj_node', 'traj-plan', 'sim', 'traj_node_lifecycle', 'traj-record'):
        path = install / 'lib' / 'traj_node' / script
        assert os.access(path, os.X_OK), f'{script} is not executable'
        first_line = path.read_text().splitlines()[0]
        assert first_line.startswith('#!') and 'python' in first_line, first_line
        assert f"'console_scripts', '{script}'" in path.read_text()
    assert '<build_type>ament_python</build_type>' in (
        install / 'share' / 'traj_node' / 'package.xml').read_text()


def _installed_site_packages(install):
    found = sorted((install / 'lib').glob('python3*/site-packages'))
    assert found, f"no site-packages under {install / 'lib'}"
    return found[0]


def test_installed_traj_plan_runs_from_the_install_tree(colcon_workspace):
    workspace, env, _ = colcon_workspace
    install = workspace / 'install' / 'traj_node'
    site = _installed_site_packages(install)
    # What `source install/setup.bash` does for Python: the install tree first on the path.
    env = dict(env, PYTHONPATH=os.pathsep.join(filter(None, [str(site),
                                                             env.get('PYTHONPATH')])))
    where = _run([sys.executable, '-c', 'import traj_node.tools.cli as m; print(m.__file__)'],
                 workspace, env, timeout=60)
    assert where.returncode == 0, where.stderr
    assert Path(where.stdout.strip()).resolve().is_relative_to(site.resolve()), where.stdout
    script = install / 'lib' / 'traj_node' / 'traj-plan'
    shown = _run([str(script), '--help'], workspace, env, timeout=60)
    assert shown.returncode == 0, shown.stderr
    assert 'usage: traj-plan' in shown.stdout and '{plan,cartesian,plot}' in shown.stdout
    example = ROOT / 'examples' / 'niku_cubic.yaml'
    planned = _run([str(script), 'plan', str(example), '--times', '1,2,3,4'], workspace, env,
                   timeout=60)
    assert planned.returncode == 0, planned.stderr
    positions = [row[0] for row in json.loads(planned.stdout)['positions']]
    assert positions == pytest.approx([34.68, 45.84, 59.16, 70.32], abs=1e-9)


def test_installed_cartesian_example_runs_from_the_share_directory(colcon_workspace):
    """
    Check that an installed example runs from the share directory.

    examples/ and the urdf/ they name are installed side by side: an installed example plans
    with the installed model, from any working directory.
    """
    workspace, env, _ = colcon_workspace
    install = workspace / 'install' / 'traj_node'
    share = install / 'share' / 'traj_node'
    site = _installed_site_packages(install)
    env = dict(env, PYTHONPATH=os.pathsep.join(filter(None, [str(site), env.get('PYTHONPATH')])))
    assert sorted(p.name for p in (share / 'urdf').glob('*.urdf')) == sorted(
        p.name for p in (ROOT / 'urdf').glob('*.urdf'))
    example = share / 'examples' / 'cartesian_line.yaml'
    planned = _run([str(install / 'lib' / 'traj_node' / 'traj-plan'), 'cartesian', str(example)],
                   workspace, env, timeout=120)
    assert planned.returncode == 0, planned.stderr
    assert json.loads(planned.stdout)['max_position_deviation'] < 1e-6


def test_installed_demo_finds_msg_examples_in_the_share_directory(colcon_workspace):
    workspace, env, _ = colcon_workspace
    install = workspace / 'install' / 'traj_node'
    site = _installed_site_packages(install)
    env = dict(env, PYTHONPATH=os.pathsep.join(filter(None, [str(site), env.get('PYTHONPATH')])),
               AMENT_PREFIX_PATH=os.pathsep.join(filter(None, [str(install),
                                                               env.get('AMENT_PREFIX_PATH')])))
    found = _run([sys.executable, '-c', 'from traj_node.tools.demo import EXAMPLES; '
                  'print(EXAMPLES)'], workspace, env, timeout=60)
    assert found.returncode == 0, found.stderr
    examples = Path(found.stdout.strip())
    assert examples.resolve() == (install / 'share' / 'traj_node' / 'msg_examples').resolve()
    assert (examples / 'joint_goal_multi.yaml').is_file()
