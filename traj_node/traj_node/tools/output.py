"""
Trajectory samples as the ``traj-plan`` result: a JSON mapping or a CSV table.

The result mapping is::

    {"method": str, "joint_names": [n names], "duration": float (s),
     "t": [T times],
     "positions": [[q_j1, ..., q_jn] * T], "velocities": ..., "accelerations": ..., "jerks": ...}

one row per sample time, one column per joint. Callers may add keys (the Cartesian subcommand adds
``tip_positions`` (T, 3), ``tip_orientations`` (T, 4), ``max_position_deviation``, ...).

CSV layout: one row per sample, columns grouped by quantity, joints in ``joint_names`` order::

    t, <j1>_pos, ..., <jn>_pos, <j1>_vel, ..., <jn>_vel,
       <j1>_acc, ..., <jn>_acc, <j1>_jerk, ..., <jn>_jerk

followed by one column per component of every extra per-sample key, in the result's key order,
named ``<key>_<i>`` (e.g. ``tip_positions_0``). Scalar extras (``duration``, deviations) are JSON
only: a CSV row is a sample.
"""

import csv
import json

import numpy as np

from ..core import InvalidInputError

QUANTITIES = (('positions', 'pos'), ('velocities', 'vel'), ('accelerations', 'acc'),
              ('jerks', 'jerk'))
FORMATS = ('json', 'csv')
_BASE_KEYS = ('method', 'joint_names', 'duration', 't') + tuple(q for q, _ in QUANTITIES)


def trajectory_result(trajectory, t):
    """Return the result mapping of ``trajectory`` sampled at ``t`` ((T,) s), plain lists."""
    sample = trajectory.sample(t)
    result = {
        'method': trajectory.method,
        'joint_names': list(trajectory.joint_names),
        'duration': trajectory.duration,
        't': sample.t.tolist(),
    }
    for quantity, _ in QUANTITIES:
        result[quantity] = getattr(sample, quantity).tolist()
    return result


def csv_header(result):
    """Column names of the CSV table of ``result`` (see the module docstring for the order)."""
    names = result['joint_names']
    header = ['t'] + [f'{name}_{suffix}' for _, suffix in QUANTITIES for name in names]
    for key, columns in _extra_columns(result):
        header += [f'{key}_{i}' for i in range(columns.shape[1])]
    return header


def _extra_columns(result):
    """``(key, (T, m) array)`` for every extra per-sample key (a list of T rows or T values)."""
    count = len(result['t'])
    extras = []
    for key, value in result.items():
        if key in _BASE_KEYS or np.ndim(value) == 0 or len(value) != count:
            continue
        array = np.asarray(value, dtype=float)
        extras.append((key, array.reshape(count, -1)))
    return extras


def result_table(result):
    """(T, columns) float array matching :func:`csv_header`."""
    blocks = [np.asarray(result['t'], dtype=float)[:, None]]
    n = len(result['joint_names'])
    for quantity, _ in QUANTITIES:
        blocks.append(np.asarray(result[quantity], dtype=float).reshape(-1, n))
    blocks += [columns for _, columns in _extra_columns(result)]
    return np.hstack(blocks)


def write_result(result, fmt, stream):
    """
    Write ``result`` to the text ``stream`` as ``fmt`` ('json' or 'csv').

    Floats are written with full precision (``repr``), so the numbers read back are the
    planner's numbers exactly.
    """
    if fmt == 'json':
        json.dump(result, stream)
        stream.write('\n')
    elif fmt == 'csv':
        writer = csv.writer(stream, lineterminator='\n')
        writer.writerow(csv_header(result))
        writer.writerows(result_table(result).tolist())
    else:
        raise InvalidInputError(f"format '{fmt}' is unknown: must be one of {', '.join(FORMATS)}")
