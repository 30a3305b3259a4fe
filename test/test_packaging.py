"""Every package.xml declares what its package's code imports (a Jazzy user builds alone)."""

import ast
import sys
import xml.etree.ElementTree as ET

from conftest import ROOT
import pytest

# Python module -> the package.xml key (rosdep key or workspace package) that provides it.
KEYS = {
    'numpy': 'python3-numpy',
    'cv2': 'python3-opencv',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'serial': 'python3-serial',
}
ROS = {
    'rclpy', 'sensor_msgs', 'std_msgs', 'geometry_msgs', 'diagnostic_msgs', 'rosgraph_msgs',
    'lifecycle_msgs', 'builtin_interfaces', 'rcl_interfaces', 'ament_index_python', 'launch',
    'launch_ros', 'risley_msgs', 'risley_core', 'risley_ros', 'risley_tools',
}
# No rosdep key: pip only; the package.xml says so in a comment naming them.
PIP_ONLY = {'rosbags', 'clarabel'}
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
