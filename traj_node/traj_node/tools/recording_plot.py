"""
The recorded-against-replayed picture of ``traj-teach compare`` (matplotlib, Agg).

Rows, all against the *recording's* clock (each replay sample at the recording time it plays,
from :func:`traj_node.core.alignment.align`):

1. positions: the recorded samples (dots) and the replayed motion (lines), one colour per
   joint;
2. deviation of each replayed sample from the recorded path, with the tolerance dashed;
3. replay time against recording time: the slope is the slowdown (1 = as recorded);
4. optional: extra curves (e.g. the jerk of a naive interpolation against the replay's).

matplotlib is imported inside :func:`plot_comparison` only.
"""

import numpy as np


def plot_comparison(path, joint_names, recorded, replayed, alignment, *, tolerance=None,
                    title=None, extra=None, gap=None):
    """
    Write the comparison PNG to ``path`` and return ``path``.

    Parameters
    ----------
    path
        The PNG file written.
    joint_names : list of str, length n
        The joint of each position column, as named in the legend.
    recorded : tuple (t (N,), positions (N, n))
        The recorded samples, drawn as dots.
    replayed : tuple (t (M,), positions (M, n))
        The replayed motion, drawn as lines.
    alignment : traj_node.core.alignment.Alignment
        The recording time each replay sample plays at, and its deviation from the recorded
        path.
    tolerance : float, optional
        Drawn dashed on the deviation row.
    title : str, optional
        The figure's title; by default the maximum deviation.
    extra : tuple (label, {curve label: (t (T,), values (T,))}[, "log"]), optional
        A fourth row, e.g. jerks, on the recording's clock; "log" draws it on a log scale.
    gap : float, optional
        The recording's gap threshold (s): no line is drawn across a longer pause.

    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    rows = 4 if extra else 3
    figure, axes = plt.subplots(rows, 1, figsize=(9, 2.3 * rows + 1), sharex=True,
                                gridspec_kw={'height_ratios': [2.2] + [1] * (rows - 1)})
    recorded_t, recorded_q = recorded
    replay_t, replay_q = replayed
    index = alignment.replay_index
    u = alignment.recording_time
    # A break in the line where consecutive replay samples are not neighbours (a bridge).
    breaks = np.flatnonzero(np.diff(index) > 1) + 1
    colours = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for j, name in enumerate(joint_names):
        colour = colours[j % len(colours)]
        axes[0].plot(recorded_t, recorded_q[:, j], '.', color=colour, markersize=2.0,
                     alpha=0.5, label=f'{name} recorded')
        for part_u, part_q in zip(np.split(u, breaks), np.split(replay_q[index, j], breaks)):
            axes[0].plot(part_u, part_q, '-', color=colour, linewidth=1.0)
        axes[0].plot([], [], '-', color=colour, label=f'{name} replayed')
    axes[0].set_ylabel('position')
    axes[0].legend(loc='best', fontsize='small', ncol=min(len(joint_names), 3))
    axes[1].plot(u, alignment.deviation, '.', color='black', markersize=1.5)
    if tolerance is not None:
        axes[1].axhline(tolerance, color='tab:red', linestyle='--', linewidth=1,
                        label=f'tolerance {tolerance:g}')
        axes[1].legend(loc='upper right', fontsize='small')
    axes[1].set_ylabel('deviation')
    axes[2].plot(u, replay_t[index] - replay_t[index[0]], color='tab:green')
    axes[2].plot(u, u - u[0], '--', color='grey', linewidth=1, label='as recorded')
    axes[2].set_ylabel('replay time (s)')
    axes[2].legend(loc='upper left', fontsize='small')
    if extra:
        label, curves = extra[:2]
        for curve_label, (t, values) in curves.items():
            t, values = np.asarray(t, dtype=float), np.asarray(values, dtype=float)
            # No line across a gap of the recording.
            jumps = np.flatnonzero(np.diff(t) > gap) + 1 if gap else []
            axes[3].plot(np.insert(t, jumps, np.nan), np.insert(values, jumps, np.nan),
                         linewidth=1.0, label=curve_label)
        if extra[2:] == ('log',):
            axes[3].set_yscale('log')
        axes[3].set_ylabel(label)
        axes[3].legend(loc='center right', fontsize='small')
    axes[-1].set_xlabel('recording time (s)')
    figure.suptitle(title or f'recorded against replayed: max deviation '
                             f'{alignment.joint_deviation.max():.3g}')
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
