"""
The public surface of risley_core: each sub-package re-exports its public names, flat.

Nodes, risley_ros, risley_tools, scripts and tests import a public name from the sub-package
(``from risley_core.optics import Solver``), not from the module that defines it; what they
import from a module is a kernel the package leaves out (`trace.trace_components`, ...).
"""

import ast
import importlib

import pytest
from suite import ROOT

PACKAGES = ('optics', 'imaging', 'control', 'hardware', 'config', 'simulation')
OUTSIDE = [
    path
    for path in sorted(ROOT.rglob('*.py'))
    if path.relative_to(ROOT).parts[0] not in ('install', 'build', 'log', '.venv', 'output')
    and not path.is_relative_to(ROOT / 'risley_core' / 'risley_core')
]


@pytest.mark.parametrize('package', PACKAGES)
def test_each_exported_name_exists_and_is_public(package):
    """Every name in a sub-package's __all__ exists there and is public."""
    module = importlib.import_module(f'risley_core.{package}')
    assert module.__all__, f'risley_core.{package} exports nothing'
    assert len(set(module.__all__)) == len(module.__all__), 'a name exported twice'
    missing = [name for name in module.__all__ if not hasattr(module, name)]
    assert not missing, f'risley_core.{package}.__all__ names what it lacks: {missing}'
    assert not [name for name in module.__all__ if name.startswith('_')]


def deep_imports_of_public_names(paths, root=ROOT):
    """Return "file:line name (risley_core.pkg.module)" for public names imported deep."""
    exported = {p: set(importlib.import_module(f'risley_core.{p}').__all__) for p in PACKAGES}
    found = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if not (isinstance(node, ast.ImportFrom) and node.module and node.level == 0):
                continue
            parts = node.module.split('.')
            if len(parts) == 3 and parts[0] == 'risley_core' and parts[1] in PACKAGES:
                found += [
                    f'{path.relative_to(root)}:{node.lineno} {alias.name} ({node.module})'
                    for alias in node.names
                    if alias.name in exported[parts[1]]
                ]
    return found


def test_code_outside_the_library_imports_public_names_from_the_sub_packages():
    """No node, tool, script or test imports a re-exported name from its defining module."""
    deep = deep_imports_of_public_names(OUTSIDE)
    assert not deep, 'import these from the sub-package instead:\n' + '\n'.join(deep)


def test_the_check_sees_a_deep_import(tmp_path):
    """The scan finds a public name imported from its module and passes a kernel's import."""
    probe = tmp_path / 'probe.py'
    probe.write_text(
        'from risley_core.optics.solve import Solver\n'
        'from risley_core.optics.trace import trace_components\n'
        'def f():\n'
        '    from risley_core.control.status import TrackStatus\n'
    )
    assert deep_imports_of_public_names([probe], tmp_path) == [
        'probe.py:1 Solver (risley_core.optics.solve)',
        'probe.py:4 TrackStatus (risley_core.control.status)',
    ]
