"""The core stays free of ROS; lint (ruff) and types (mypy) are part of the suite."""

import ast
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT

CORE = ROOT / "risley_core" / "risley_core"
FORBIDDEN = ("rclpy", "rosidl", "rosbag", "ament_index_python", "launch", "builtin_interfaces",
             "rcl_interfaces")


def imported_modules(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def test_risley_core_imports_no_ros_module():
    offenders = []
    for path in sorted(CORE.rglob("*.py")):
        for name in imported_modules(path):
            top = name.split(".")[0]
            if top in FORBIDDEN or top.endswith("_msgs") or top.endswith("_srvs"):
                offenders.append(f"{path.relative_to(ROOT)}: {name}")
    assert not offenders, "risley_core must stay ROS-free:\n" + "\n".join(offenders)


def test_the_scan_catches_a_ros_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import os\nfrom sensor_msgs.msg import Image\nimport rclpy.node\n")
    assert list(imported_modules(bad)) == ["os", "sensor_msgs.msg", "rclpy.node"]


def _tool(name):
    exe = shutil.which(name)
    if exe is None:
        pytest.fail(f"{name} is not installed; run scripts/setup.sh")
    return exe


def test_ruff():
    p = subprocess.run([_tool("ruff"), "check", "."], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


def test_mypy_on_risley_core():
    p = subprocess.run([sys.executable, "-m", "mypy", "risley_core/risley_core"], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
