"""
Recording files: YAML for small recordings, CSV for long ones (same fields, same checks).

Both hold one :class:`~traj_node.core.recording.Recording` (its mapping form). YAML::

    format: traj_node/joint_recording
    version: 1
    joint_names: [j1, j2]
    units: {time: s, position: rad, velocity: rad/s}
    source_topic: /joint_states
    start_stamp: {sec: 1700000000, nanosec: 5000000}   # stamp of t = 0
    gap_threshold: 0.05                                # s; longer pauses are gaps
    counts: {received: 812, kept: 800, duplicate: 5, out_of_order: 2, missing_joint: 3,
             non_finite: 2, malformed: 0, non_finite_velocity: 0}
    gaps: [{after_sample: 399, from: 1.995, to: 2.3}]  # informative (recomputed on load)
    limits: {max_velocity: [..], max_acceleration: [..], max_jerk: [..]}  # optional
    replay: {tolerance: 0.001, speed: 1.0}             # optional
    samples:
      t: [0.0, 0.005, ...]                             # s from start_stamp
      positions: [[0.1, 0.2], ...]                     # one row per sample
      velocities: [[0.0, 0.0], ...]                    # optional

CSV: the same header fields as ``# key: value`` comment lines (YAML values), then a header
row ``t,<joint>_pos...[,<joint>_vel...]`` and one row per sample. Which one a file is comes
from its suffix on writing (``.csv`` or YAML) and from its content on reading. A joint name
with a comma or a line break cannot be a CSV column name: such a recording is refused as CSV
(YAML holds any name).

Numbers are written with Python's shortest round-trip repr, so a file reads back exactly. The
header is built from the recording's fields and the samples are written from its arrays, row by
row. YAML (and the CSV header) is read as the request files are (a number with an exponent, such
as ``1e-3``, is a number; a string that would read as one is quoted when written), with libyaml's
C parser when PyYAML has it.
"""

import csv
import io
import os

import numpy as np

from ..core import InvalidInputError, Recording, RECORDING_FORMAT

CSV_SUFFIXES = ('.csv',)
_MARKERS = (f'format: {RECORDING_FORMAT}', f'# format: {RECORDING_FORMAT}')


def _read_text(path, what='recording file'):
    try:
        with open(path, encoding='utf-8') as stream:
            return stream.read()
    except FileNotFoundError:
        raise InvalidInputError(f"{what} '{path}' does not exist") from None
    except (OSError, UnicodeDecodeError) as error:
        reason = getattr(error, 'strerror', None) or error
        raise InvalidInputError(f"{what} '{path}' cannot be read: {reason}") from None


def is_recording_file(path):
    """
    Return whether ``path`` holds a recording.

    A recording has a top-level ``format: traj_node/joint_recording`` line (YAML or CSV header).
    False for anything unreadable (its own reader then reports).
    """
    try:
        with open(path, encoding='utf-8') as stream:
            head = stream.read(8192)
    except (OSError, UnicodeDecodeError):
        return False
    return any(line.strip() in _MARKERS for line in head.splitlines()
               if not line.startswith((' ', '\t')))


def is_csv_path(path):
    """Return whether a recording saved to ``path`` is written as CSV (its suffix)."""
    return str(path).lower().endswith(CSV_SUFFIXES)


def csv_name_problem(joint_names):
    """Return why ``joint_names`` cannot be CSV column names (a comma, a line break), or None."""
    for name in joint_names:
        if any(mark in name for mark in (',', '\n', '\r')):
            return (f'joint name {name!r} has a comma or a line break: it cannot be a CSV '
                    'column name')
    return None


def yaml_path(path):
    """Return ``path`` with a ``.yaml`` suffix in place of its own (``motion.csv``: ``.yaml``)."""
    return os.path.splitext(str(path))[0] + '.yaml'


def save_recording(recording, path):
    """
    Write ``recording`` to ``path``: CSV for a ``.csv`` suffix, else YAML. Returns path.

    The text goes to a partial file next to the target, renamed into place once written: an
    interrupted or failed save never leaves half a file (a failed one removes its partial
    file and raises the OSError).
    """
    text = recording_csv(recording) if is_csv_path(path) else recording_yaml(recording)
    directory = os.path.dirname(os.path.abspath(str(path)))
    partial = os.path.join(directory, f'.{os.path.basename(str(path))}.partial')
    try:
        with open(partial, 'w', encoding='utf-8') as stream:
            stream.write(text)
        os.replace(partial, path)
    except OSError:
        try:
            os.remove(partial)
        except OSError:
            pass
        raise
    return path


def free_path(path):
    """
    Return ``path`` if no file is there, else the first free ``<stem>-2<suffix>``, ``-3`` ...

    So that a recording is never written over an earlier one.
    """
    path = str(path)
    if not os.path.lexists(path):
        return path
    stem, suffix = os.path.splitext(path)
    number = 2
    while os.path.lexists(f'{stem}-{number}{suffix}'):
        number += 1
    return f'{stem}-{number}{suffix}'


def _flow(value):
    """
    One-line YAML of ``value`` (a scalar dumped alone would get a document end marker).

    Strings that the reader's loader takes for numbers (``1e3``) are quoted.
    """
    import yaml

    from .cli import yaml_dumper

    text = yaml.dump([value], Dumper=yaml_dumper(), default_flow_style=True,
                     sort_keys=False, width=1 << 30).strip()
    return text[1:-1]


def _yaml_data(text):
    """
    Parse YAML ``text`` as the request files are read (``1e-3`` is a number).

    With libyaml's C parser when PyYAML has it: a long recording is mostly sample rows.
    """
    import yaml

    from .cli import yaml_loader

    return yaml.load(text, Loader=yaml_loader(fast=True))


def _row(values):
    return '[' + ', '.join(repr(float(x)) for x in values) + ']'


def recording_yaml(recording):
    """YAML text of a recording: header fields in block style, one flow row per sample."""
    lines = ['# Continuous joint recording (traj-teach record --continuous).',
             '# Replay: traj-teach play FILE; offline: traj-plan plan FILE --plot OUT.png']
    for key, value in recording.header_dict().items():
        lines.append(f'{key}: {_flow(value)}')
    lines.append('samples:')
    lines.append(f'  t: {_row(recording.times)}')
    for name, array in (('positions', recording.positions),
                        ('velocities', recording.velocities)):
        if array is None:
            continue
        lines.append(f'  {name}:')
        lines += [f'    - {_row(row)}' for row in array]
    return '\n'.join(lines) + '\n'


def recording_csv(recording):
    """CSV text of a recording: ``# key: value`` header lines, a column row, the samples."""
    names = recording.joint_names
    problem = csv_name_problem(names)
    if problem:
        raise InvalidInputError(f'{problem} (save the recording as YAML)')
    lines = [f'# {key}: {_flow(value)}' for key, value in recording.header_dict().items()]
    columns = ['t'] + [f'{j}_pos' for j in names]
    if recording.velocities is not None:
        columns += [f'{j}_vel' for j in names]
    lines.append(','.join(columns))
    blocks = [recording.times[:, None], recording.positions]
    if recording.velocities is not None:
        blocks.append(recording.velocities)
    for row in np.hstack(blocks):
        lines.append(','.join(repr(float(x)) for x in row))
    return '\n'.join(lines) + '\n'


def load_recording(path):
    """
    Load the validated :class:`Recording` of a YAML or CSV recording file.

    Raises
    ------
    InvalidInputError
        Missing or unreadable file, bad YAML/CSV, or any field the recording check refuses
        (non-finite values by sample and joint, one sample, columns naming unknown joints...).

    """
    text = _read_text(path)
    source = f"recording file '{path}'"
    first = next((line for line in text.splitlines() if line.strip()), '')
    if first.startswith('#') and f'# format: {RECORDING_FORMAT}' in text.splitlines():
        return Recording.from_dict(_parse_csv(text, source), source=source)
    import yaml

    try:
        data = _yaml_data(text)
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark else ''
        raise InvalidInputError(f'{source} is not valid YAML{where}') from None
    return Recording.from_dict(data, source=source)


def _parse_csv(text, source):
    import yaml

    header, rows, columns = [], [], None
    lines = text.splitlines()
    tail = text.rsplit('\n', 1)[-1]
    if tail.strip() and not tail.startswith('#'):
        # Every line the writer writes ends with a line break: a last line without one is
        # the end of a file cut short, possibly in the middle of a number.
        raise InvalidInputError(
            f'{source}: the last line (line {len(lines)}) has no line break at its end: the '
            'file was cut short (an interrupted copy or save)')
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        if line.startswith('#'):
            if columns is None:
                header.append(line[1:].strip())
            continue
        if columns is None:
            columns = [c.strip() for c in line.split(',')]
            continue
        rows.append(_number_row(line.split(','), columns, number, source))
    try:
        data = _yaml_data('\n'.join(header)) or {}
    except yaml.YAMLError:
        raise InvalidInputError(f"{source}: the '# key: value' header is not valid YAML") \
            from None
    if not isinstance(data, dict):
        raise InvalidInputError(f"{source}: the '# key: value' header must be a mapping")
    if columns is None:
        raise InvalidInputError(f'{source} has no column row (t,<joint>_pos,...)')
    names = data.get('joint_names')
    if not isinstance(names, list):
        raise InvalidInputError(f"{source}: '# joint_names: [...]' is missing from the header")
    table = np.array(rows, dtype=float).reshape(-1, len(columns))
    if columns[0] != 't':
        raise InvalidInputError(f"{source}: the first column is '{columns[0]}': must be 't'")
    positions = {}
    velocities = {}
    for k, column in enumerate(columns[1:], start=1):
        joint, _, kind = column.rpartition('_')
        target = {'pos': positions, 'vel': velocities}.get(kind)
        if target is None or not joint:
            raise InvalidInputError(
                f"{source}: column '{column}' is not t, <joint>_pos or <joint>_vel")
        if joint not in names:
            raise InvalidInputError(
                f"{source}: column '{column}' names joint '{joint}', which is not in "
                f'joint_names {names}')
        target[joint] = table[:, k]
    missing = [j for j in names if j not in positions]
    if missing:
        raise InvalidInputError(f"{source}: column '{missing[0]}_pos' is missing")
    samples = {'t': table[:, 0], 'positions': np.stack([positions[j] for j in names], axis=1)}
    if velocities:
        absent = [j for j in names if j not in velocities]
        if absent:
            raise InvalidInputError(
                f"{source}: column '{absent[0]}_vel' is missing (velocities are given for some "
                'joints: give them for all or none)')
        samples['velocities'] = np.stack([velocities[j] for j in names], axis=1)
    data['samples'] = samples
    return data


def _number_row(cells, columns, number, source):
    """Return a CSV line's ``cells`` as floats, one per column, or name what is wrong."""
    if len(cells) != len(columns):
        raise InvalidInputError(
            f'{source} line {number} has {len(cells)} values: expected {len(columns)} '
            f"({', '.join(columns)})")
    try:
        return [float(cell) for cell in cells]
    except ValueError:
        bad = next(cell for cell in cells if not _is_number(cell))
        raise InvalidInputError(
            f'{source} line {number}: {bad.strip()!r} is not a number') from None


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def load_motion(path):
    """
    Load a motion file: a recording, or the JSON/CSV output of ``traj-plan``.

    Returns ``(joint_names, t (T,), positions (T, n), velocities (T, n) or None, gap_threshold
    or None)``. Of ``traj-plan`` output, t and the ``<joint>_pos`` and ``<joint>_vel`` columns
    are read.
    """
    if is_recording_file(path):
        recording = load_recording(path)
        return (recording.joint_names, recording.times, recording.positions,
                recording.velocities, recording.gap_threshold)
    text = _read_text(path, 'motion file')
    source = f"motion file '{path}'"
    if text.lstrip().startswith('{'):
        import json

        try:
            data = json.loads(text)
            velocities = data.get('velocities')
            names, t, positions = (data['joint_names'], np.asarray(data['t'], dtype=float),
                                   np.asarray(data['positions'], dtype=float))
            velocities = None if velocities is None else np.asarray(velocities, dtype=float)
        except (ValueError, KeyError, TypeError, AttributeError) as error:
            raise InvalidInputError(
                f'{source} is not traj-plan JSON output (t, joint_names, positions): '
                f'{error}') from None
        return _motion_arrays(names, t, positions, velocities, source)
    return _motion_csv(text, source)


def _motion_arrays(names, t, positions, velocities, source):
    """Return the motion of ``traj-plan`` JSON output, its shapes checked field by field."""
    from ..core import joint_names_list

    names = joint_names_list(names, f'{source}: joint_names')
    if t.ndim != 1 or len(t) < 2:
        raise InvalidInputError(
            f'{source}: t has shape {t.shape}: a motion needs a list of at least 2 times')
    for field, array in (('positions', positions), ('velocities', velocities)):
        if array is not None and array.shape != (len(t), len(names)):
            raise InvalidInputError(
                f'{source}: {field} has shape {array.shape}: expected ({len(t)}, {len(names)}), '
                f'one row per time and one column per joint of {names}')
    return names, t, positions, velocities, None


def _motion_csv(text, source):
    """Return the motion of a ``traj-plan`` CSV table (csv quoting; names kept as written)."""
    rows = [(number, row) for number, row in enumerate(csv.reader(io.StringIO(text)), start=1)
            if row and any(cell.strip() for cell in row)]
    not_motion = (f'{source} is neither a recording nor traj-plan output (JSON, or CSV with t '
                  'and <joint>_pos columns)')
    if not rows:
        raise InvalidInputError(f'{source} is empty: {not_motion}')
    columns = rows[0][1]
    if 't' not in columns:
        raise InvalidInputError(not_motion)
    names = [c[:-4] for c in columns if c.endswith('_pos') and len(c) > 4]
    if not names:
        raise InvalidInputError(f'{source} has no <joint>_pos column')
    values = [_number_row(row, columns, number, source) for number, row in rows[1:]]
    if len(values) < 2:
        raise InvalidInputError(
            f'{source} has {len(values)} sample row{"s" if len(values) != 1 else ""}: a motion '
            'needs at least 2')
    table = np.array(values, dtype=float)
    column = {name: k for k, name in enumerate(columns)}
    positions = table[:, [column[f'{j}_pos'] for j in names]]
    velocities = (table[:, [column[f'{j}_vel'] for j in names]]
                  if all(f'{j}_vel' in column for j in names) else None)
    return names, table[:, column['t']], positions, velocities, None


# -- traj-plan plan RECORDING ------------------------------------------------------------------
def run_recording_plan(args, stdout):
    """
    Run ``traj-plan plan RECORDING``: plan the offline replay (no approach).

    The replay is sampled and written like any plan. Limits come from the file's ``limits``;
    ``replay.speed`` and ``replay.tolerance`` from its ``replay`` block. The options that do
    not apply to a recording are refused (InvalidInputError naming them): ``--stretch`` (a
    replay is always slowed where the limits need it) and ``--plot-scene``/``--plot-cspace`` (a
    recording has no robot and scene).
    """
    from .cli import sample_times, write_plan_outputs
    from .output import trajectory_result
    from ..core import plan_replay

    refused = [(flag, reason) for flag, given, reason in (
        ('--stretch', getattr(args, 'stretch', False),
         'a replay is always slowed where the limits need it (replay.speed sets its pace)'),
        ('--plot-scene', getattr(args, 'plot_scene', None), 'a recording has no robot and scene'),
        ('--plot-cspace', getattr(args, 'plot_cspace', None),
         'a recording has no robot and scene'),
    ) if given]
    if refused:
        flag, reason = refused[0]
        raise InvalidInputError(
            f"{flag} does not apply to the recording '{args.request}': {reason}")
    recording = load_recording(args.request)
    if not recording.limits:
        raise InvalidInputError(
            f"recording file '{args.request}' has no limits: an offline replay needs "
            'limits: {max_velocity, max_acceleration, max_jerk} (per joint) in the file')
    replay = plan_replay(recording, recording.limits, speed=recording.replay.get('speed', 1.0))
    trajectory = replay.trajectory
    result = trajectory_result(trajectory, sample_times(trajectory, args.times, args.dt))
    write_plan_outputs(args, trajectory, result, replay.limits, 'replay', stdout)
    return 0


__all__ = ['csv_name_problem', 'free_path', 'is_csv_path', 'is_recording_file', 'load_motion',
           'load_recording', 'recording_csv', 'recording_yaml', 'run_recording_plan',
           'save_recording', 'yaml_path']
