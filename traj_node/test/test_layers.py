"""
The layers import each other through their public names only.

The package has five layers: ``core`` (the planner), ``cartesian``, ``collision``, ``ros``
and ``tools``. Walking every module's imports (``ast``, without importing anything):

- outside ``core``, the core is imported as ``traj_node.core`` only (its ``__all__``), never
  from one of its modules;
- no module imports a private name (``_name``) from a module of another layer.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'traj_node'
LAYERS = ('core', 'cartesian', 'collision', 'ros', 'tools')


def _module_name(path, root=PACKAGE):
    parts = path.relative_to(root.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _imports(path, root):
    """``(line, module imported from, names)`` of every import in ``path``."""
    module = _module_name(path, root)
    package = module if path.name == '__init__.py' else module.rpartition('.')[0]
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                source = '.'.join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            yield node.lineno, source, [alias.name for alias in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, []


def _layer(module):
    parts = module.split('.')
    return parts[1] if len(parts) > 1 and parts[0] == 'traj_node' and parts[1] in LAYERS \
        else None


def cross_layer_violations(root=PACKAGE):
    found = []
    for path in sorted(root.rglob('*.py')):
        here = _layer(_module_name(path, root))
        for line, source, names in _imports(path, root):
            there = _layer(source or '')
            if there is None or there == here:
                continue
            where = f'{path.relative_to(root.parent)}:{line}'
            if there == 'core' and source != 'traj_node.core':
                found.append(f'{where}: imports {source} (use traj_node.core)')
            for name in names:
                if name.startswith('_'):
                    found.append(f'{where}: imports private {name} from {source}')
    return found


def test_no_layer_imports_the_core_or_another_layer_privately():
    assert cross_layer_violations() == []


def test_the_walk_finds_a_private_and_a_module_import(tmp_path):
    layer = tmp_path / 'traj_node' / 'ros'
    layer.mkdir(parents=True)
    (layer / 'bad.py').write_text('from ..core.limits import _bounds\n'
                                  'from ..cartesian.chain import _helper\n'
                                  'from ..core import plan\nfrom . import sibling\n')
    assert cross_layer_violations(tmp_path / 'traj_node') == [
        'traj_node/ros/bad.py:1: imports traj_node.core.limits (use traj_node.core)',
        'traj_node/ros/bad.py:1: imports private _bounds from traj_node.core.limits',
        'traj_node/ros/bad.py:2: imports private _helper from traj_node.cartesian.chain',
    ]


def test_the_core_declares_what_it_exports():
    import traj_node.core as core

    assert len(core.__all__) == len(set(core.__all__))
    for name in core.__all__:
        assert getattr(core, name) is not None, name
