"""
Lint: ament_flake8 over the package, as ``colcon test`` runs it for an ament_python package.

ament_flake8 is flake8 with ROS 2's configuration (99 columns, single quotes, the google
import order, pep257 docstrings; its ``ament_flake8.ini``) and plugins (flake8-quotes,
flake8-import-order, flake8-docstrings, flake8-builtins, flake8-comprehensions). Running
``ament_flake8`` by hand in ``traj_node/`` reports exactly what this test does.
"""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_ament_flake8_reports_nothing(monkeypatch):
    """Check that ament_flake8 finds nothing in the package, its tests and benchmarks."""
    main = pytest.importorskip('ament_flake8.main', reason='ament_flake8 is not installed')
    monkeypatch.chdir(ROOT)
    rc, errors = main.main_with_errors(argv=[])
    assert rc == 0, f'{len(errors)} ament_flake8 finding(s):\n' + '\n'.join(errors)
