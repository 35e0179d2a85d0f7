"""
Shared by the node benchmarks (bench_servo.py, bench_stream.py); not a script.

The node under test spins in the benchmark's process; its client runs in a spawned process
(:class:`ChildProcess`), on an executor of its own (:func:`client_spinner`), and hands one
result back through a queue.
"""

import multiprocessing
import time


def client_spinner(node, poll_s):
    """
    Return ``spin_until(condition, timeout)`` for the client ``node`` of a child process.

    ``spin_until`` spins a SingleThreadedExecutor of ``node`` (every ``poll_s`` s at the most)
    until ``condition()`` holds or ``timeout`` s have passed.
    """
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin_until(condition, timeout):
        deadline = time.monotonic() + timeout
        while not condition() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=poll_s)

    return spin_until


def wait_for_node(spin_until, publisher, setpoints):
    """Spin until the node subscribes to ``publisher`` and sent over 10 ``setpoints``; settle."""
    spin_until(lambda: publisher.get_subscription_count() > 0 and len(setpoints) > 10, 10)
    spin_until(lambda: False, 0.3)  # settle


class ChildProcess:
    """``target(*args, queue)`` in a spawned process, which puts its one result on ``queue``."""

    def __init__(self, target, args, name):
        spawn = multiprocessing.get_context('spawn')
        self.name = name
        self.queue = spawn.Queue()
        self.process = spawn.Process(target=target, args=(*args, self.queue))
        self.process.start()

    def result(self):
        """
        Return the result once it has come, None before.

        Raise RuntimeError when the process died without one.
        """
        try:
            return self.queue.get_nowait()
        except Exception:
            if not self.process.is_alive() and self.queue.empty():
                raise RuntimeError(f'{self.name} process died')
        return None

    def join(self, timeout):
        self.process.join(timeout)
