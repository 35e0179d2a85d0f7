"""
Run every ``bench/bench_*.py`` in its own subprocess and report which passed.

Usage: ``python bench/run_all.py [--quick] [--only NAME,...] [--timeout S]`` (``./dev bench``
calls it). ``--quick`` is passed on to the scripts whose argparse accepts it (their source
declares a ``--quick`` option); the others run as they are. Each script's output is printed
under a header; the exit status is 1 if any script failed or timed out.
"""

import argparse
import pathlib
import re
import subprocess
import sys
import time

BENCH_DIR = pathlib.Path(__file__).resolve().parent
QUICK_OPTION = re.compile(r"""add_argument\(\s*["']--quick["']""")


def scripts(only=None):
    """
    Return the bench_*.py scripts in name order.

    ``only``: a set of names, with or without .py.
    """
    found = sorted(BENCH_DIR.glob('bench_*.py'))
    if only:
        found = [p for p in found if p.stem in only or p.name in only]
    return found


def accepts_quick(path):
    """Return whether the script's argparse declares --quick (read from its source, not run)."""
    return bool(QUICK_OPTION.search(path.read_text(encoding='utf-8')))


def run(path, quick, timeout_s):
    """Run one script, streaming its output; returns (status text, seconds)."""
    command = [sys.executable, str(path)] + (['--quick'] if quick and accepts_quick(path) else [])
    print(f"\n{'=' * 78}\n== {path.name}  ({' '.join(command[1:])})\n{'=' * 78}", flush=True)
    start = time.monotonic()
    try:
        code = subprocess.run(command, cwd=BENCH_DIR.parent, timeout=timeout_s).returncode
        status = 'ok' if code == 0 else f'FAILED (exit {code})'
    except subprocess.TimeoutExpired:
        status = f'FAILED (timeout after {timeout_s:g} s)'
    return status, time.monotonic() - start


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='pass --quick where accepted')
    parser.add_argument('--only', help='comma-separated script names (e.g. bench_planners)')
    parser.add_argument('--timeout', type=float, default=900.0, help='per script, s')
    args = parser.parse_args(argv)
    only = set(args.only.split(',')) if args.only else None
    found = scripts(only)
    if not found:
        print(f'run_all: no bench_*.py scripts in {BENCH_DIR}'
              + (f' matching {args.only}' if only else ''), file=sys.stderr)
        return 1
    results = [(path.name, *run(path, args.quick, args.timeout)) for path in found]
    print(f"\n{'=' * 78}\n== summary")
    for name, status, seconds in results:
        print(f'{name:<28} {status:<32} {seconds:7.1f} s')
    return 0 if all(status == 'ok' for _, status, _ in results) else 1


if __name__ == '__main__':
    sys.exit(main())
