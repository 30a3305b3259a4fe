"""
The ros2 launch files start the same nodes as `risley launch`.

The launch files are for a real Jazzy install; this machine uses `risley launch` instead (no
launch_ros on PyPI).
"""

import ast

from conftest import ROOT
import pytest
from risley_tools.launcher import GRAPHS

FILES = {
    'sim': 'sim.launch.py',
    'sim-motor': 'sim_motor.launch.py',
    'hardware': 'hardware.launch.py',
}


def launched_nodes(path):
    nodes = set()
    for call in ast.walk(ast.parse(path.read_text())):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', None) == 'Node':
            kw = {k.arg: k.value.value for k in call.keywords if isinstance(k.value, ast.Constant)}
            nodes.add((kw['package'], kw['executable']))
    return nodes


@pytest.mark.parametrize('graph', sorted(FILES))
def test_launch_file_matches_the_launcher_graph(graph):
    path = ROOT / 'risley_bringup' / 'launch' / FILES[graph]
    assert launched_nodes(path) == {(pkg, exe) for pkg, exe, _ in GRAPHS[graph]}
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' in path.read_text()
    assert "'FASTRTPS_DEFAULT_PROFILES_FILE'" in path.read_text()  # the transport profile
