"""
Lint: plain flake8 (pycodestyle + pyflakes) at 99 columns over the package, tests and benches.

The configuration is setup.cfg's ``[flake8]`` section (max-line-length, exclude), so running
``flake8`` by hand from the repository root reports exactly what this test does.
"""

from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
TARGETS = ('traj_node', 'test', 'bench', 'setup.py')
FLAKE8_TIMEOUT_S = 120


# Not ament_flake8: its plugins (flake8-quotes, D213...) would flag all our quotes and docstrings.
@pytest.mark.linter
def test_flake8_reports_nothing():
    pytest.importorskip('flake8', reason='flake8 is not installed (pip install flake8)')
    done = subprocess.run(
        [sys.executable, '-m', 'flake8', '--config', str(ROOT / 'setup.cfg'), *TARGETS],
        cwd=ROOT, capture_output=True, text=True, timeout=FLAKE8_TIMEOUT_S)
    findings = done.stdout.strip().splitlines()
    # Exit status 1 with findings is the failure this test is for; anything else (a crash, a
    # bad option) has no findings to show, so say what flake8 printed on stderr.
    assert done.returncode in (0, 1), f'flake8 failed to run:\n{done.stderr}'
    assert not findings, f'{len(findings)} flake8 finding(s):\n' + '\n'.join(findings)
    assert done.returncode == 0, done.stderr
