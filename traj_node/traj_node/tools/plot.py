"""
A PNG of a trajectory: position, velocity, acceleration and jerk against time.

Four stacked axes sharing the time axis, one line per joint (legend with the joint names), the
limits drawn as dashed horizontal lines in the joint's colour (``+max`` and the lower bound,
``-max`` unless ``min_*`` is given), and the waypoint times as dotted vertical lines.

matplotlib is imported inside :func:`plot_trajectory` only (with the Agg backend), so importing
this module, the CLI or the core never loads it.
"""

import os

import numpy as np

from ..core import InvalidInputError

PLOT_SAMPLES = 2000
_ROWS = (
    ('positions', 'position', None, None),
    ('velocities', 'velocity', 'max_velocity', 'min_velocity'),
    ('accelerations', 'acceleration', 'max_acceleration', 'min_acceleration'),
    ('jerks', 'jerk', 'max_jerk', None),
)


def _curves(source):
    """
    ``(t (T,), {quantity: (T, n)}, joint_names, waypoint_times or None, method)``.

    ``source`` is a Trajectory (sampled densely, breaks included so jumps in acceleration
    and jerk are drawn where they happen) or a result mapping (the fields of
    :func:`traj_node.tools.output.trajectory_result`, plus an optional ``waypoint_times``).
    """
    if hasattr(source, 'sample'):
        t = np.union1d(np.linspace(source.start_time, source.end_time, PLOT_SAMPLES + 1),
                       source.breaks)
        sample = source.sample(t)
        curves = {name: getattr(sample, name) for name, *_ in _ROWS}
        return t, curves, source.joint_names, source.waypoint_times, source.method
    t = np.asarray(source['t'], dtype=float)
    names = list(source['joint_names'])
    curves = {name: np.asarray(source[name], dtype=float).reshape(len(t), len(names))
              for name, *_ in _ROWS}
    return t, curves, names, source.get('waypoint_times'), source.get('method', '')


def _limit(limits, name, n):
    """Return the (n,) limit ``name`` from a Limits object or a mapping, or None."""
    if limits is None or name is None:
        return None
    value = limits.get(name) if isinstance(limits, dict) else getattr(limits, name, None)
    return None if value is None else np.broadcast_to(np.asarray(value, dtype=float), (n,))


def check_plot_path(path, option='--plot', folder=True):
    """
    Raise InvalidInputError naming ``option`` when no figure can be written to ``path``.

    The reasons: matplotlib is missing, the name's format (its suffix) is not one matplotlib
    writes (the message lists those it does; no suffix means PNG), or the folder does not
    exist (checked only with ``folder``: a caller that makes the folder checks the rest
    first). Checked before anything is planned or drawn, so a bad name costs nothing and
    leaves no other output half written.
    """
    try:
        import matplotlib

        matplotlib.use('Agg')
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError as error:
        raise InvalidInputError(f'{option} needs matplotlib: {error}') from None
    suffix = os.path.splitext(os.path.basename(str(path)))[1][1:]
    formats = FigureCanvasBase.get_supported_filetypes()
    if suffix and suffix.lower() not in formats:
        raise InvalidInputError(
            f"{option} '{path}' cannot be written: format '{suffix}' is not supported "
            f"(supported: {', '.join(sorted(formats))})")
    directory = os.path.dirname(os.path.abspath(str(path)))
    if folder and not os.path.isdir(directory):
        raise InvalidInputError(
            f"{option} '{path}' cannot be written: directory '{directory}' does not exist")


def save_figure(figure, path, option='--plot', **kwargs):
    """
    ``figure.savefig(path)``, its failures an InvalidInputError naming ``option``.

    The caller has checked ``path`` with :func:`check_plot_path` before drawing.
    """
    try:
        figure.savefig(path, **kwargs)
    except OSError as error:
        raise InvalidInputError(
            f"{option} '{path}' cannot be written: {error.strerror or error}") from None


def plot_trajectory(source, path, limits=None, title=None, option='--plot'):
    """
    Write a PNG of ``source`` to ``path``.

    :param source: a :class:`~traj_node.core.Trajectory` or a result mapping with ``t``,
        ``joint_names``, ``positions``, ``velocities``, ``accelerations``, ``jerks`` (each (T, n))
        and optionally ``waypoint_times``.
    :param limits: a :class:`~traj_node.core.Limits` or a mapping of ``max_velocity``,
        ``max_acceleration``, ``max_jerk``, ``min_velocity``, ``min_acceleration`` (per joint
        or scalar); missing ones are not drawn.
    :param title: figure title (default: the method, joint count and duration).
    :param option: the command-line option named when ``path`` cannot be written.
    :returns: ``path``.
    :raises InvalidInputError: ``path`` cannot be written (:func:`check_plot_path`).
    """
    check_plot_path(path, option)
    import matplotlib

    matplotlib.use('Agg')  # files only; never open a window (headless CI, the node's host)
    import matplotlib.pyplot as plt

    t, curves, names, waypoint_times, method = _curves(source)
    n = len(names)
    colours = [plt.get_cmap('tab10')(j % 10) for j in range(n)]
    figure, axes = plt.subplots(4, 1, sharex=True, figsize=(9, 10), constrained_layout=True)
    for axis, (quantity, label, upper_name, lower_name) in zip(axes, _ROWS):
        upper = _limit(limits, upper_name, n)
        lower = _limit(limits, lower_name, n)
        if lower is None and upper is not None:
            lower = -upper
        for j, name in enumerate(names):
            axis.plot(t, curves[quantity][:, j], color=colours[j], linewidth=1.5, label=name)
            for bound in (upper, lower):
                if bound is not None:
                    axis.axhline(bound[j], color=colours[j], linestyle='--', linewidth=1,
                                 alpha=0.7)
        if waypoint_times is not None:
            for time in waypoint_times:
                axis.axvline(time, color='0.5', linestyle=':', linewidth=1)
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
    # Outside the axes, so the legend never hides a curve, and level with the axes, so it never
    # hides the title either.
    figure.legend(*axes[0].get_legend_handles_labels(), loc='outside right center',
                  fontsize='small')
    axes[-1].set_xlabel('time (s)')
    if title is None:
        duration = float(t[-1] - t[0]) if len(t) else 0.0
        title = f"{method or 'trajectory'}: {n} joint(s), {duration:.4g} s"
    figure.suptitle(title + '   (dashed: limits, dotted: waypoints)', fontsize='medium')
    try:
        save_figure(figure, path, option, dpi=100)
    finally:
        plt.close(figure)
    return path
