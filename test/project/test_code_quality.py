"""The core stays free of ROS; lint (ruff, ament_flake8, ament_pep257) and types (mypy)."""

import ast
import shutil
import subprocess
import sys

import pytest
from suite import ROOT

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
            if node.module == 'risley_core':  # `from risley_core import calibration`
                yield from (f'risley_core.{alias.name}' for alias in node.names)


def test_risley_core_and_its_tests_import_no_ros_module():
    """The core and its own tests (risley_core/test, run alone by colcon test) stay ROS-free."""
    offenders = []
    for path in sorted([*CORE.rglob('*.py'), *(ROOT / 'risley_core' / 'test').rglob('*.py')]):
        for name in imported_modules(path):
            top = name.split('.')[0]
            if top in FORBIDDEN or top.endswith('_msgs') or top.endswith('_srvs'):
                offenders.append(f'{path.relative_to(ROOT)}: {name}')
    assert not offenders, 'risley_core must stay ROS-free:\n' + '\n'.join(offenders)


def test_the_scan_catches_a_ros_import(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\nfrom sensor_msgs.msg import Image\nimport rclpy.node\n')
    assert list(imported_modules(bad)) == ['os', 'sensor_msgs.msg', 'rclpy.node']


def test_the_scan_sees_a_sub_package_imported_from_risley_core(tmp_path):
    """Check that `from risley_core import calibration` counts as importing the layer."""
    source = tmp_path / 'source.py'
    source.write_text('from risley_core import calibration as cal\n')
    assert 'risley_core.calibration' in list(imported_modules(source))


def _tool(name):
    exe = shutil.which(name)
    if exe is None:
        pytest.fail(f'{name} is not installed; run scripts/setup.sh')
    return exe


def test_ruff():
    p = subprocess.run([_tool('ruff'), 'check', '.'], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


# Every colcon package of Python code carries the lint tests `ros2 pkg create` sets up.
PYTHON_PACKAGES = sorted(
    p.parent.name for p in ROOT.glob('*/setup.py') if (p.parent / 'package.xml').exists()
)


def test_every_python_package_has_the_ament_lint_tests():
    """Check that each package's test folder holds test_flake8.py and test_pep257.py."""
    missing = [
        f'{package}/test/{name}'
        for package in PYTHON_PACKAGES
        if package != 'test'
        for name in ('test_flake8.py', 'test_pep257.py')
        if not (ROOT / package / 'test' / name).is_file()
    ]
    assert PYTHON_PACKAGES and not missing, missing


@pytest.mark.slow
# risley_core's are collected with the core's tests (pyproject.toml's testpaths).
@pytest.mark.parametrize(
    'package', [p for p in PYTHON_PACKAGES if p not in ('test', 'risley_core')]
)
def test_package_lint_tests_pass_as_colcon_test_runs_them(package):
    """Run the package's own tests the way `colcon test` does: pytest in its folder."""
    p = subprocess.run(
        [sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', 'test'],
        cwd=ROOT / package,
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-2000:]


@pytest.mark.slow
@pytest.mark.parametrize('linter', ['ament_flake8', 'ament_pep257'])
def test_the_test_suite_passes_the_ament_linters(linter):
    """Check this folder (the risley_tests package) with the ROS 2 linters too."""
    p = subprocess.run(
        [_tool(linter), str(ROOT / 'test')], cwd=ROOT, capture_output=True, text=True
    )
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-2000:]


@pytest.mark.slow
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
    'studies': {'optics', 'control', 'config', 'calibration', 'simulation'},
    'apps': {'optics', 'imaging', 'control', 'hardware', 'config', 'calibration', 'simulation',
             'studies'},
}


def core_imports():
    """
    Return {module: set of risley_core modules it imports}.

    Module names dotted below risley_core (e.g. "optics.trace"), imports inside functions
    included.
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
    Return the imports across layers that LAYERS does not allow, and the modules in no layer.

    "module imports dep" for every import across layers that LAYERS does not allow, and "module
    is in no layer" for modules outside the sub-packages.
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
    """Return a list of modules forming an import cycle, or []."""
    modules = set(graph) - {'__init__'}
    done: set[str] = set()

    def visit(m, path):
        for d in sorted(graph[m] & modules):
            if d in path:
                return path[path.index(d):] + [d]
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
    # The calibration is below the simulation; the studies that run the loop are above both.
    assert layer_violations({'calibration.fitting': {'simulation.loop'},
                             'studies.shares': {'simulation.loop', 'calibration'}}) == [
        'calibration.fitting imports simulation.loop',
    ]
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b'}, 'b': set()}) == []
