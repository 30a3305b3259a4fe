"""The core stays free of ROS; lint (ruff) and types (mypy) are part of the suite."""

import ast
import shutil
import subprocess
import sys

from conftest import ROOT
import pytest

CORE = ROOT / 'risley_core' / 'risley_core'
FORBIDDEN = (
    'rclpy',
    'rosidl',
    'rosbag',
    'ament_index_python',
    'launch',
    'builtin_interfaces',
    'rcl_interfaces',
)


def imported_modules(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def test_risley_core_imports_no_ros_module():
    offenders = []
    for path in sorted(CORE.rglob('*.py')):
        for name in imported_modules(path):
            top = name.split('.')[0]
            if top in FORBIDDEN or top.endswith('_msgs') or top.endswith('_srvs'):
                offenders.append(f'{path.relative_to(ROOT)}: {name}')
    assert not offenders, 'risley_core must stay ROS-free:\n' + '\n'.join(offenders)


def test_the_scan_catches_a_ros_import(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\nfrom sensor_msgs.msg import Image\nimport rclpy.node\n')
    assert list(imported_modules(bad)) == ['os', 'sensor_msgs.msg', 'rclpy.node']


def _tool(name):
    exe = shutil.which(name)
    if exe is None:
        pytest.fail(f'{name} is not installed; run scripts/setup.sh')
    return exe


def test_ruff():
    p = subprocess.run([_tool('ruff'), 'check', '.'], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


def test_mypy_on_risley_core():
    p = subprocess.run(
        [sys.executable, '-m', 'mypy', 'risley_core/risley_core'],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stdout + p.stderr


# The layers of risley_core (see each sub-package's docstring): what each may import.
LAYERS = {
    'optics': set(),
    'imaging': {'optics'},
    'control': {'optics'},
    'hardware': {'control'},
    'config': {'optics'},
    'calibration': {'optics', 'imaging', 'control', 'config'},
    'simulation': {'optics', 'imaging', 'control'},
    'apps': {'optics', 'imaging', 'control', 'hardware', 'config', 'calibration', 'simulation'},
}


def core_imports():
    """
    {module: set of risley_core modules it imports}, module names dotted below risley_core (e.g.

    "optics.trace"), imports inside functions included.
    """
    graph = {}
    for path in sorted(CORE.rglob('*.py')):
        rel = path.relative_to(CORE).with_suffix('')
        name = '.'.join(rel.parts[:-1] if rel.name == '__init__' else rel.parts)
        deps = set()
        for dep in imported_modules(path):
            if dep.startswith('risley_core.'):
                deps.add(dep.removeprefix('risley_core.'))
        graph[name or '__init__'] = deps
    return graph


def test_core_has_only_absolute_imports():
    relative = []
    for path in sorted(CORE.rglob('*.py')):
        tree = ast.parse(path.read_text())
        relative += [
            f'{path.relative_to(ROOT)}:{n.lineno}'
            for n in ast.walk(tree)
            if isinstance(n, ast.ImportFrom) and n.level > 0
        ]
    assert not relative, 'use absolute imports (the layering test reads them):\n' + '\n'.join(
        relative
    )


def layer_violations(graph):
    """
    "module imports dep" for every import across layers that LAYERS does not allow,
    and "module is in no layer" for modules outside the sub-packages.
    """
    wrong = []
    for module, deps in graph.items():
        layer = module.split('.')[0]
        if layer not in LAYERS:
            if module != '__init__':
                wrong.append(f'{module} is in no layer')
            continue
        for dep in deps:
            target = dep.split('.')[0]
            if target != layer and target in LAYERS and target not in LAYERS[layer]:
                wrong.append(f'{module} imports {dep}')
    return wrong


def find_cycle(graph):
    """A list of modules forming an import cycle, or []."""
    modules = set(graph) - {'__init__'}
    done: set[str] = set()

    def visit(m, path):
        for d in sorted(graph[m] & modules):
            if d in path:
                return path[path.index(d) :] + [d]
            if d not in done:
                found = visit(d, path + [d])
                if found:
                    return found
        done.add(m)
        return []

    for m in sorted(modules):
        if m not in done:
            found = visit(m, [m])
            if found:
                return found
    return []


def test_core_layers_import_only_what_they_may():
    wrong = layer_violations(core_imports())
    assert not wrong, 'layering broken:\n' + '\n'.join(wrong)


def test_core_import_graph_has_no_cycle():
    cycle = find_cycle(core_imports())
    assert not cycle, 'import cycle: ' + ' -> '.join(cycle)


def test_the_checks_see_a_wrong_import_and_a_cycle():
    assert layer_violations({'optics.trace': {'control.motion'}, 'stray': set()}) == [
        'optics.trace imports control.motion',
        'stray is in no layer',
    ]
    assert layer_violations({'apps.cli': {'optics.trace'}, 'control.x': {'control.y'}}) == []
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b'}, 'b': set()}) == []
