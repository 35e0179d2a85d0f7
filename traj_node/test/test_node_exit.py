"""
The ``traj_node`` console script ends cleanly on SIGINT and SIGTERM.

Run as a subprocess: with and without the simulated robot (without it no timer wakes the
executor's wait, so the signal must be seen by the spin's own poll), and with SIGINT ignored
at start (a background job of a shell script), where Python installs no handler of its own.
Each run must exit with status 0 well before the deadline, with no traceback and none of
rclpy's "never retrieved" / "never awaited" messages.
"""

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
import uuid

import pytest

# Safety nets only: a broken exit fails the test instead of hanging the run.
START_TIMEOUT_S = 60.0
EXIT_TIMEOUT_S = 10.0
# The node polls for a signal every 0.1 s; an exit waits for no more than a short plan.
PROMPT_EXIT_S = 3.0


def console_script():
    beside = Path(sys.executable).parent / 'traj_node'
    return str(beside) if beside.is_file() else shutil.which('traj_node')


def start(simulate, ignore_sigint=False):
    script = console_script()
    if script is None:
        pytest.skip('the traj_node console script is not installed')
    namespace = '/exit_' + uuid.uuid4().hex[:8]
    command = [script, '--ros-args', '-r', f'__ns:={namespace}',
               '-p', f"simulate:={'true' if simulate else 'false'}",
               '-p', 'joint_names:=[a, b]', '-p', 'initial_positions:=[0.0, 0.0]',
               '-p', 'max_velocity:=[1.0]', '-p', 'max_acceleration:=[2.0]',
               '-p', 'max_jerk:=[10.0]']

    def ignore():
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ), preexec_fn=ignore if ignore_sigint else None)


def wait_streaming(process):
    lines = []
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            break
        lines.append(line)
        if 'streaming 2 joints' in line:
            return lines
    raise AssertionError('the node never said it streams:\n' + ''.join(lines))


@pytest.mark.parametrize('signum, simulate, ignore_sigint', [
    ('SIGINT', True, False),
    ('SIGTERM', True, False),
    ('SIGINT', False, False),      # nothing but the spin's own poll wakes the main thread
    ('SIGTERM', False, False),
    ('SIGINT', False, True),       # started with SIGINT ignored
])
def test_traj_node_exits_promptly_and_cleanly_on_a_signal(signum, simulate, ignore_sigint):
    process = start(simulate, ignore_sigint)
    try:
        lines = wait_streaming(process)
        time.sleep(0.3)  # let the simulated robot's timer run: the state the signal must meet
        sent = time.monotonic()
        process.send_signal(getattr(signal, signum))
        rest, _ = process.communicate(timeout=EXIT_TIMEOUT_S)
        took = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    output = ''.join(lines) + rest
    assert process.returncode == 0, output
    assert took < PROMPT_EXIT_S, f'exit took {took:.2f} s\n{output}'
    for trouble in ('Traceback', 'never retrieved', 'never awaited'):
        assert trouble not in output, output
