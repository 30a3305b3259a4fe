"""Every package.xml declares what its package's code imports (a Jazzy user builds alone)."""

import ast
import sys
import xml.etree.ElementTree as ET

import pytest
from suite import ROOT

pytestmark = pytest.mark.graph

# Python module -> the package.xml key (rosdep key or workspace package) that provides it.
KEYS = {
    'numpy': 'python3-numpy',
    'cv2': 'python3-opencv',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'serial': 'python3-serial',
    'gi': 'python3-gi',
}
ROS = {
    'rclpy', 'sensor_msgs', 'std_msgs', 'geometry_msgs', 'diagnostic_msgs', 'rosgraph_msgs',
    'lifecycle_msgs', 'builtin_interfaces', 'rcl_interfaces', 'ament_index_python', 'launch',
    'launch_ros', 'trajectory_msgs',
    'risley_msgs', 'risley_core', 'risley_ros', 'risley_tools', 'risley_bringup',
}
# No rosdep key: pip only; the package.xml says so in a comment naming them.
PIP_ONLY = {'rosbags', 'clarabel', 'foxglove'}
PACKAGES = sorted(p.parent.name for p in ROOT.glob('risley_*/package.xml')
                  if (p.parent / 'setup.py').is_file())


def imported(package):
    """Return the top-level modules the package's own code imports (lazily too)."""
    modules = set()
    for path in (ROOT / package / package).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                modules |= {a.name.split('.')[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules.add(node.module.split('.')[0])
    return modules - set(sys.stdlib_module_names) - {package, '__future__'}


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_every_import(package):
    manifest = (ROOT / package / 'package.xml').read_text()
    root = ET.fromstring(manifest)
    declared = {e.text for tag in ('depend', 'exec_depend') for e in root.iter(tag)}
    needed, unknown, pip_only = set(), set(), set()
    for module in imported(package):
        if module in KEYS:
            needed.add(KEYS[module])
        elif module in ROS:
            needed.add(module)
        elif module in PIP_ONLY:
            pip_only.add(module)
        else:
            unknown.add(module)
    assert not unknown, f'{package} imports {sorted(unknown)}: map them in this test'
    assert needed <= declared, f'{package}/package.xml lacks {sorted(needed - declared)}'
    for module in pip_only:  # said where a Jazzy user looks
        assert f'pip install {module}' in manifest, f'{package}/package.xml: say pip {module}'


def test_the_tracker_builds_alone_from_a_clean_workspace_and_runs(tmp_path):
    """
    `colcon build --packages-up-to risley_tracker_node` builds what it declares, no more.

    Then the tracker node is imported from that install alone (this workspace's overlay
    off the paths): a dependency it imports but does not declare is not built, and fails.
    """
    import os
    import subprocess

    ours = (str(ROOT / 'install'), str(ROOT / 'build'))

    def clean(name):
        parts = os.environ.get(name, '').split(os.pathsep)
        return [p for p in parts if p and not p.startswith(ours)]

    env = dict(os.environ)
    for name in ('AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PYTHONPATH', 'COLCON_PREFIX_PATH'):
        env[name] = os.pathsep.join(clean(name))
    build = subprocess.run(
        ['colcon', '--log-base', str(tmp_path / 'log'), 'build', '--base-paths', str(ROOT),
         '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install'),
         '--packages-up-to', 'risley_tracker_node', '--event-handlers', 'console_cohesion-',
         '--cmake-args', '-DBUILD_TESTING=OFF'],
        env=env, capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    built = sorted(p.name for p in (tmp_path / 'install').iterdir() if p.is_dir())
    assert built == ['risley_core', 'risley_msgs', 'risley_ros', 'risley_tracker_node'], built
    installs = [str(tmp_path / 'install' / p) for p in built]
    sites = [str(s) for p in built
             for s in (tmp_path / 'install' / p).glob('lib/python*/site-packages')]
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([*installs, *clean('AMENT_PREFIX_PATH')])
    env['PYTHONPATH'] = os.pathsep.join([*sites, *clean('PYTHONPATH')])
    run = subprocess.run(
        [sys.executable, '-c', 'import risley_tracker_node.tracker_node as t; print(t.__file__)'],
        env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith(str(tmp_path)), run.stdout
