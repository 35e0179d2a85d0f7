"""The generated tables of docs/node.md and docs/methods.md equal their declarations."""

import pytest
from traj_node.core import InvalidInputError, methods
from traj_node.tools import doc_tables


def test_the_committed_tables_are_the_generated_ones():
    for path, (text, new) in doc_tables.generated().items():
        assert text == new, (f'{path} is out of date: run python -m traj_node.tools.doc_tables')


def test_replace_table_changes_only_the_lines_between_the_markers():
    text = ('intro\n<!-- BEGIN GENERATED: x -->\nold\nrows\n<!-- END GENERATED: x -->\n'
            'outro\n')
    assert doc_tables.replace_table(text, 'x', '| a |') == (
        'intro\n<!-- BEGIN GENERATED: x -->\n| a |\n<!-- END GENERATED: x -->\noutro\n')
    with pytest.raises(InvalidInputError, match=r"node\.md has no '<!-- BEGIN GENERATED: y -->'"):
        doc_tables.replace_table(text, 'y', '| a |', where='node.md')


def test_the_method_table_has_one_row_per_package_method_with_its_declarations():
    import dwell_method  # noqa: F401  (a method registered from outside the package)

    lines = doc_tables.method_table().splitlines()
    rows = {line.split(' | ')[0][3:-1]: line for line in lines if line.startswith('| `')}
    package = {m.name for m in methods().values() if m.module.startswith('traj_node.')}
    assert set(rows) == package and 'dwell' not in rows
    assert rows['lspb'].endswith(
        '| no | no | no | C1 | no | no | no | `acceleration`, `velocity` |')
    assert rows['ruckig'].split(' | ')[2:9] == ['no', 'yes', 'yes', 'C2', 'yes', 'yes', 'no']
    assert rows['collision_free'].split(' | ')[8] == 'yes'  # needs a scene
    assert '- `via_time_budget` (number >= 0 (seconds); default `0.017`): ' in lines[
        lines.index('`ruckig` options:') + 6]


def test_the_parameter_table_has_one_row_per_declared_parameter():
    from traj_node.ros.parameters import PARAMETERS

    lines = doc_tables.parameter_table().splitlines()
    names = [line.split(' | ')[0][3:-1] for line in lines[2:]]
    assert names == list(PARAMETERS)
    assert lines[3] == ('| `control_rate` | double | `100.0` | [1, 5000] | yes | Setpoint '
                        'streaming rate, Hz. |')
