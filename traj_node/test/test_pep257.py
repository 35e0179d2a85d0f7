"""
Lint: ament_pep257 over the package, as ``colcon test`` runs it for an ament_python package.

ament_pep257 is pydocstyle with ROS 2's choice of checks: among them a one-line summary
ending in a period, on the line after the opening quotes of a multi-line docstring, then a
blank line, and the imperative mood for functions. Running ``ament_pep257`` by hand in
``traj_node/`` reports exactly what this test does.
"""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.linter
@pytest.mark.pep257
def test_ament_pep257_reports_nothing(monkeypatch, capsys):
    """Check that ament_pep257 finds nothing in the package, its tests and benchmarks."""
    main = pytest.importorskip('ament_pep257.main', reason='ament_pep257 is not installed')
    monkeypatch.chdir(ROOT)
    rc = main.main(argv=['.'])
    printed = capsys.readouterr()
    findings = [line for line in (printed.out + printed.err).splitlines()
                if not line.startswith('checking ')]
    assert rc == 0, 'ament_pep257 findings:\n' + '\n'.join(findings)
