"""
Generated tables of the documentation: the node's parameters and the planning methods.

``python -m traj_node.tools.doc_tables`` rewrites, between their marker comments, the
parameter table of docs/node.md (from the parameter schema,
:data:`traj_node.ros.schema.SCHEMA`) and the method table of docs/methods.md (from the method
registry, :mod:`traj_node.core.methods`); ``--check`` only reports (exit status 1) a table
that differs from its declarations. The markers are ``<!-- BEGIN GENERATED: NAME -->`` and
``<!-- END GENERATED: NAME -->``; the prose around them is left as it is.
"""

import argparse
from pathlib import Path
import sys

from ..core import InvalidInputError, methods

# The docs folder of a source checkout: traj_node/traj_node/tools -> the repository root.
DOCS = Path(__file__).resolve().parents[3] / 'docs'
BEGIN = '<!-- BEGIN GENERATED: {} -->'
END = '<!-- END GENERATED: {} -->'


def _cell(text):
    return str(text).replace('|', '\\|').replace('\n', ' ')


def _markdown(header, rows):
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(_cell(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines)


def _yes(flag):
    return 'yes' if flag else 'no'


def method_table():
    """Return the package's methods: a table of summaries and capabilities, then their options."""
    rows, details = [], []
    for method in methods().values():
        if not method.module.startswith('traj_node.'):
            continue  # registered from outside the package (a plugin, a test)
        c = method.capabilities
        declared = method.options.declared()
        rows.append([f'`{method.name}`', method.summary, _yes(c.needs_times),
                     _yes(c.accepts_vias), _yes(c.given_via_velocities), c.continuity,
                     _yes(c.honours_jerk), _yes(c.moving_start), _yes(c.needs_scene),
                     ', '.join(f'`{info.name}`' for info in declared) or 'none'])
        if declared:
            details.append(f'\n`{method.name}` options:\n')
            for info in declared:
                default = '' if info.default is None else f'; default `{info.default}`'
                details.append(f'- `{info.name}` ({info.accepts}{default}): {info.description}')
    table = _markdown(['method', 'what', 'needs times', 'vias', 'given via velocities',
                       'continuity', 'honours jerk', 'moving start', 'needs scene', 'options'],
                      rows)
    return table + '\n' + '\n'.join(details)


def parameter_table():
    """Return the markdown table of the node's parameters, from their one declaration."""
    from ..ros.schema import NO_DEFAULT, SCHEMA

    rows = []
    for spec in SCHEMA:
        shown = 'none' if spec.default is NO_DEFAULT else (
            f'`{spec.default!r}`' if isinstance(spec.default, str) else f'`{spec.default}`')
        rows.append([f'`{spec.name}`', spec.kind.label, shown,
                     '' if spec.bounds is None else str(spec.bounds), _yes(spec.read_only),
                     spec.description])
    return _markdown(['parameter', 'type', 'default', 'range', 'read-only', 'description'],
                     rows)


TABLES = {'node.md': ('parameters', parameter_table), 'methods.md': ('methods', method_table)}


def replace_table(text, name, table, where='document'):
    """``text`` with the lines between the markers of ``name`` replaced by ``table``."""
    begin, end = BEGIN.format(name), END.format(name)
    start, stop = text.find(begin), text.find(end)
    if start < 0 or stop < start:
        raise InvalidInputError(f"{where} has no '{begin}' ... '{end}' markers")
    return text[:start] + begin + '\n' + table + '\n' + text[stop:]


def generated(docs=DOCS):
    """``{path: (current text, generated text)}`` of every generated document."""
    result = {}
    for file_name, (name, make) in TABLES.items():
        path = Path(docs) / file_name
        text = path.read_text(encoding='utf-8')
        result[path] = (text, replace_table(text, name, make(), where=str(path)))
    return result


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m traj_node.tools.doc_tables',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--docs', default=str(DOCS), help=f'docs folder (default {DOCS})')
    parser.add_argument('--check', action='store_true',
                        help='write nothing; exit 1 when a table is out of date')
    args = parser.parse_args(argv)
    stale = []
    for path, (text, new) in generated(args.docs).items():
        if text != new:
            stale.append(path)
            if not args.check:
                path.write_text(new, encoding='utf-8')
    for path in stale:
        print(f"{path}: {'out of date' if args.check else 'rewritten'}")
    return 1 if args.check and stale else 0


if __name__ == '__main__':
    sys.exit(main())
