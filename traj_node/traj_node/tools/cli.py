"""
``traj-plan``: plan a trajectory offline from a request file and print its samples.

Usage (the request schema: docs/core.md, "Offline planning")::

    traj-plan plan REQUEST.yaml [--times T1,T2,...| --dt DT] [--format json|csv]
                                [--plot OUT.png] [--stretch]
                                [--plot-scene OUT.png] [--plot-cspace OUT.png]
    traj-plan cartesian REQUEST.yaml [same flags, without the two collision plots]

A ``plan`` request with ``robot`` and ``scene`` fields is checked against the obstacles, and
its output adds ``min_clearance`` (see :mod:`traj_node.tools.collision_cli`).

``plan`` reads a joint-space request (JSON for a ``.json`` file, else YAML, where numbers with
an exponent such as ``1e-05`` are numbers too: see :func:`load_request_file`), plans it with
:func:`traj_node.core.plan` and writes the samples to stdout.
Sample times: ``--times`` (absolute, s, comma separated) or every ``--dt`` seconds from the start
to the end (the end always included). Without either, ``dt`` is :data:`DEFAULT_DT` = 0.01 s, made
coarser for long plans so that at most :data:`MAX_DEFAULT_SAMPLES` + 1 samples are written
(``dt = max(0.01, duration / 10000)``). ``--stretch`` slows a timed plan down uniformly to meet
the limits instead of failing. ``--plot`` also writes a PNG (see :mod:`traj_node.tools.plot`).

Exit status: 0 on success; 2 for a bad request or command line (missing file, invalid YAML,
not a mapping, any :class:`TrajectoryError`, bad ``--times``/``--dt``), with ONE line on stderr
``traj-plan: error: <message>`` naming the field and the rule; 1 (with a traceback) only for a
bug.

``cartesian`` is handed to ``traj_node.tools.cartesian_cli.run(args)`` (imported on use), which
writes its own output and returns the exit status; it raises TrajectoryError for bad requests.

Reusable pieces (for the Cartesian subcommand and scripts):

- ``load_request_file(path) -> dict``: the parsed request mapping; InvalidInputError if missing,
  unreadable, invalid YAML/JSON or not a mapping.
- ``sample_times(trajectory, times, dt) -> np.ndarray``: (T,) sample times: ``times`` when given,
  else every ``dt`` (default as above) from start to end.
- ``trajectory_result(trajectory, t) -> dict``: the output's JSON fields (from
  :mod:`traj_node.tools.output`).
- ``write_result(result, fmt, stream)``: ``fmt`` 'json' or 'csv' (column order in
  :mod:`traj_node.tools.output`).
- ``write_plot(source, path, limits=None, title=None)``: :func:`plot_trajectory`, with a
  failure to write turned into InvalidInputError naming ``--plot``.
"""

import argparse
import importlib
import json
import math
import os
import re
import sys
import textwrap

import numpy as np

from .output import FORMATS, trajectory_result, write_result
from ..core import InvalidInputError, methods, TrajectoryError

PROG = 'traj-plan'
DEFAULT_DT = 0.01
MAX_DEFAULT_SAMPLES = 10_000

__all__ = ['main', 'build_parser', 'load_request_file', 'sample_times', 'trajectory_result',
           'write_result', 'write_plot', 'write_plan_outputs', 'run_plan', 'DEFAULT_DT',
           'MAX_DEFAULT_SAMPLES']


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are the one-line ``traj-plan: error: ...``."""

    def error(self, message):
        self.exit(2, f'{PROG}: error: {_one_line(message)}\n')


def _one_line(message):
    return ' '.join(str(message).split())


# -- command-line values ---------------------------------------------------------------------
def _times_argument(text):
    """``"1,2.5,4"`` -> [1.0, 2.5, 4.0]; every entry a finite number."""
    values = []
    for i, item in enumerate(text.split(',')):
        try:
            value = float(item)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f'entry {i} is {item.strip()!r}: must be a number (e.g. --times 0,0.5,1)'
            ) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f'entry {i} is {item.strip()}: must be finite')
        values.append(value)
    return values


def _dt_argument(text):
    """Parse a finite sample period > 0 (s)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'got {text!r}: must be a number > 0 (s)') from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'got {text}: must be a finite number > 0 (s)')
    return value


def capability_text(capabilities):
    """One line of a method's :class:`~traj_node.core.Capabilities`."""
    return ', '.join([
        'needs times' if capabilities.needs_times else 'times optional',
        'vias' if capabilities.accepts_vias else 'two waypoints',
        *(['given via velocities'] if capabilities.given_via_velocities else []),
        capabilities.continuity,
        *(['jerk-limited'] if capabilities.honours_jerk else []),
        'moving start' if capabilities.moving_start else 'starts at rest',
    ])


def methods_epilog():
    """Return the registered methods, as ``--help`` lists them: summary, capabilities, options."""
    lines = ["methods (the request's method; each declares its options and capabilities):"]
    for method in methods().values():
        lines.append(f'  {method.name}: {method.summary}')
        lines.append(f'      [{capability_text(method.capabilities)}]')
        declared = method.options.declared()
        if declared:
            lines.append(textwrap.fill(
                'options: ' + ', '.join(f'{info.name} ({info.accepts})' for info in declared),
                width=88, initial_indent='      ', subsequent_indent='        '))
    return '\n'.join(lines)


def build_parser():
    """Build the ``traj-plan`` argument parser (subcommands ``plan`` and ``cartesian``)."""
    epilog = methods_epilog()
    parser = _Parser(prog=PROG, description='Plan a trajectory offline and print its samples.',
                     epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest='command', metavar='{plan,cartesian,plot}')
    commands.required = True
    for name, help_text in (
        ('plan', f"joint-space request (methods: {', '.join(methods())})"),
        ('cartesian', 'Cartesian request (line/circle segments, IK through a URDF chain)'),
    ):
        sub = commands.add_parser(name, help=help_text, description=help_text,
                                  epilog=epilog if name == 'plan' else None,
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
        sub.add_argument('request', metavar='REQUEST.yaml', help='request file (YAML or JSON)')
        when = sub.add_mutually_exclusive_group()
        when.add_argument('--times', type=_times_argument, metavar='T1,T2,...',
                          help='sample at these absolute times (s); a list starting with a '
                               'negative time is written --times=-1,0,1')
        when.add_argument('--dt', type=_dt_argument, metavar='DT',
                          help=f'sample every DT s from start to end (default {DEFAULT_DT}, '
                               f'coarser for long plans: at most {MAX_DEFAULT_SAMPLES} steps)')
        sub.add_argument('--format', choices=FORMATS, default='json',
                         help='output format on stdout (default json)')
        sub.add_argument('--plot', metavar='OUT.png',
                         help='also write a PNG of position/velocity/acceleration/jerk')
        sub.add_argument('--stretch', action='store_true',
                         help='slow a timed plan down to meet the limits instead of failing')
        if name == 'plan':  # requests with robot and scene (traj_node.tools.collision_cli)
            sub.add_argument('--plot-scene', metavar='OUT.png',
                             help='also write a top view of the robot among the obstacles')
            sub.add_argument('--plot-cspace', metavar='OUT.png',
                             help='also write the C-space (two joints): obstacles shaded, '
                                  'the path over them')
    # A rosbag2 recording of the node (traj-record, traj_node.tools.record), plotted.
    plot = commands.add_parser('plot', help="plot a traj-record bag's setpoints (or last plan)",
                               description="plot a traj-record bag's setpoint stream or its "
                               'last plan')
    plot.add_argument('bag', metavar='BAG', help='rosbag2 directory written by traj-record')
    plot.add_argument('--out', metavar='OUT.png', default=None,
                      help='the PNG to write (default BAG.png beside the bag)')
    plot.add_argument('--source', choices=('setpoints', 'plan'), default='setpoints')
    return parser


# -- reusable steps --------------------------------------------------------------------------
# A number with an exponent (1e-05, 1e3, 1.5e3, as JSON writers write them): YAML 1.1's float
# pattern wants a dot and a signed exponent, so yaml.safe_load reads these as strings.
_EXPONENT_FLOAT = re.compile(r'^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$')
_LOADER = {}
_DUMPER = []


def _with_exponent_floats(cls):
    """Register the exponent float pattern on ``cls`` (a loader or dumper class); return it."""
    cls.add_implicit_resolver('tag:yaml.org,2002:float', _EXPONENT_FLOAT, list('-+0123456789'))
    return cls


def yaml_loader(fast=False):
    """
    Return a yaml.SafeLoader reading numbers with an exponent (YAML 1.2, JSON) as floats.

    ``fast``: built on libyaml's CSafeLoader when PyYAML has it, for large files (recordings):
    the same values, scanned and parsed in C; else on the pure-Python SafeLoader. The default
    stays pure Python, whose error messages the request errors quote.
    """
    import yaml

    base = yaml.SafeLoader
    if fast and getattr(yaml, '__with_libyaml__', False):
        base = yaml.CSafeLoader
    if base not in _LOADER:
        class RequestLoader(base):
            pass

        _LOADER[base] = _with_exponent_floats(RequestLoader)
    return _LOADER[base]


def yaml_dumper():
    """
    Return a yaml.SafeDumper that quotes strings :func:`yaml_loader` would read as numbers.

    A joint named ``1e3`` is written ``'1e3'``, so that it reads back as that name.
    """
    import yaml

    if not _DUMPER:
        class RequestDumper(yaml.SafeDumper):
            pass

        _DUMPER.append(_with_exponent_floats(RequestDumper))
    return _DUMPER[0]


def yaml_error_text(error):
    """
    Return where and why PyYAML failed, on one line, to follow a file's name.

    ``' at line L, column C: problem'`` from the error's ``problem_mark`` (1-based here) and
    ``problem``; ``': error'`` for an error without them.
    """
    mark = getattr(error, 'problem_mark', None)
    where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
    return f"{where}: {_one_line(getattr(error, 'problem', None) or error)}"


def load_request_file(path):
    """
    Load the request mapping from the YAML or JSON file ``path``.

    A ``.json`` file is read with :func:`json.loads`; anything else as YAML (which reads JSON
    too), numbers with an exponent such as ``1e-05`` or ``1e3`` being floats.

    :raises InvalidInputError: the file is missing or unreadable, is not valid YAML/JSON, or
        does not hold a mapping.
    """
    import yaml  # only the CLI reads files; the core takes mappings

    try:
        with open(path, encoding='utf-8') as stream:
            text = stream.read()
    except FileNotFoundError:
        raise InvalidInputError(f"request file '{path}' does not exist") from None
    except (OSError, UnicodeDecodeError) as error:
        reason = getattr(error, 'strerror', None) or error
        raise InvalidInputError(f"request file '{path}' cannot be read: {reason}") from None
    if str(path).lower().endswith('.json'):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise InvalidInputError(
                f"request file '{path}' is not valid JSON at line {error.lineno}, column "
                f'{error.colno}: {error.msg}'
            ) from None
    else:
        try:
            data = yaml.load(text, Loader=yaml_loader())
        except yaml.YAMLError as error:
            raise InvalidInputError(
                f"request file '{path}' is not valid YAML/JSON{yaml_error_text(error)}"
            ) from None
    if not isinstance(data, dict):
        kind = 'empty' if data is None else f'a {type(data).__name__}'
        raise InvalidInputError(
            f"request file '{path}' must hold a mapping (method, joint_names, waypoints, ...), "
            f'got {kind}'
        )
    return data


def sample_times(trajectory, times=None, dt=None):
    """
    (T,) sample times: ``times`` as given, else every ``dt`` s from start to end.

    With neither, ``dt = max(DEFAULT_DT, duration / MAX_DEFAULT_SAMPLES)``. The end time is
    always the last sample of a uniform grid.
    """
    if times is not None:
        try:
            t = np.asarray(times, dtype=float)
        except (TypeError, ValueError):
            t = np.array([np.nan])
        if t.ndim != 1 or t.size == 0 or not np.isfinite(t).all():
            raise InvalidInputError(
                f'times is {times!r}: must be a non-empty list of finite numbers'
            )
        return t
    if dt is None:
        dt = max(DEFAULT_DT, trajectory.duration / MAX_DEFAULT_SAMPLES)
    return trajectory.sample_uniform(dt).t


def write_plot(source, path, limits=None, title=None):
    """
    Write the PNG of ``source`` (trajectory or result mapping) to ``path``.

    :raises InvalidInputError: matplotlib is missing or ``path`` cannot be written (an
        unsupported format, a missing folder, no permission).
    """
    from .plot import plot_trajectory

    plot_trajectory(source, path, limits=limits, title=title, option='--plot')


def check_plot_options(args):
    """
    Check every figure ``args`` asks for can be written, before any work is done.

    ``--plot``, ``--plot-scene``, ``--plot-cspace`` and ``plot``'s ``--out`` (default
    BAG.png); InvalidInputError (see :func:`traj_node.tools.plot.check_plot_path`) names the
    first that cannot.
    """
    options = [('--plot', getattr(args, 'plot', None)),
               ('--plot-scene', getattr(args, 'plot_scene', None)),
               ('--plot-cspace', getattr(args, 'plot_cspace', None))]
    if args.command == 'plot':
        options = [('--out', plot_bag_out(args))]
    wanted = [(option, path) for option, path in options if path]
    if wanted:
        from .plot import check_plot_path

        for option, path in wanted:
            check_plot_path(path, option)


def plot_bag_out(args):
    """Return the PNG ``traj-plan plot BAG`` writes: ``--out``, else BAG.png beside the bag."""
    return args.out or str(args.bag).rstrip('/') + '.png'


def write_plan_outputs(args, trajectory, result, limits, label, stdout):
    """
    Write the ``--plot`` PNG of ``trajectory`` where asked, then ``result`` to ``stdout``.

    The plot shows ``limits`` and is titled ``<label>: <request file name>, <duration> s``;
    ``result`` is written in ``args.format``.
    """
    if args.plot:
        write_plot(trajectory, args.plot, limits=limits,
                   title=f'{label}: {os.path.basename(args.request)}, '
                         f'{trajectory.duration:.4g} s')
    write_result(result, args.format, stdout)


def run_plan(args, stdout=None):
    """Run the ``plan`` subcommand: load, plan, sample, write. Returns the exit status."""
    from ..core import plan, PlanRequest

    stdout = sys.stdout if stdout is None else stdout
    from .recording_files import is_recording_file, run_recording_plan

    if is_recording_file(args.request):   # a continuous recording: plan its replay
        return run_recording_plan(args, stdout)
    data = load_request_file(args.request)
    collision = None
    if isinstance(data, dict) and ('scene' in data or 'robot' in data):
        from . import collision_cli  # obstacles: every plan is checked against them

        collision = collision_cli.prepare(data, args.request)
    request = PlanRequest.from_dict(data)
    trajectory = plan(request, stretch=args.stretch)
    result = trajectory_result(trajectory, sample_times(trajectory, args.times, args.dt))
    if collision is not None:
        collision.check(trajectory, result)
    if getattr(args, 'plot_scene', None) or getattr(args, 'plot_cspace', None):
        from .collision_cli import write_plots

        write_plots(collision, trajectory, args.plot_scene, args.plot_cspace)
    write_plan_outputs(args, trajectory, result, request.limits, request.method, stdout)
    return 0


def run_cartesian(args):
    """Run the ``cartesian`` subcommand, delegated to ``traj_node.tools.cartesian_cli.run``."""
    # import_module (not `from . import`) so the lookup goes through sys.modules, where a test
    # or a plugin may have put the implementation.
    try:
        cartesian_cli = importlib.import_module(f'{__package__}.cartesian_cli')
    except ModuleNotFoundError as error:
        if error.name != f'{__package__}.cartesian_cli':
            raise
        raise InvalidInputError(
            'cartesian planning is not available in this installation '
            f'({__package__}.cartesian_cli is missing)'
        ) from None
    return cartesian_cli.run(args)


def main(argv=None):
    """Console-script entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        check_plot_options(args)
        if args.command == 'cartesian':
            return run_cartesian(args)
        if args.command == 'plot':
            from .record import plot_bag

            print(plot_bag(args.bag, plot_bag_out(args), args.source))
            return 0
        return run_plan(args)
    except TrajectoryError as error:
        print(f'{PROG}: error: {_one_line(error)}', file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `traj-plan ... | head`: the reader left. Point stdout at devnull so the interpreter's
        # final flush does not raise again (the recipe of the Python signal docs).
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == '__main__':
    sys.exit(main())
