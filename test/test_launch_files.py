"""
The ros2 launch files start the same nodes as `risley launch`.

The launch files are for a real Jazzy install; this machine uses `risley launch` instead (no
launch_ros on PyPI).
"""

import ast
import re

from conftest import ROOT
import pytest
from risley_tools.launcher import GRAPHS

FILES = {
    'sim': 'sim.launch.py',
    'sim-motor': 'sim_motor.launch.py',
    'hardware': 'hardware.launch.py',
}


def launched_nodes(path):
    """
    Return {(package, executable): (node name, parameter keys set, remaps)} of a launch file.

    Its nodes are `risley_bringup.graph.node(package, executable, name[, overrides])` calls.
    """
    nodes = {}
    for call in ast.walk(ast.parse(path.read_text())):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', None) == 'node':
            package, executable, name = (ast.literal_eval(a) for a in call.args[:3])
            overrides = call.args[3] if len(call.args) > 3 else ast.Dict(keys=[], values=[])
            keys = {ast.literal_eval(k) for k in overrides.keys}  # values may be variables
            nodes[(package, executable)] = (name, keys, [])
    return nodes


def node_name(package, executable):
    """Return the name a node gives itself (`super().__init__('name', ...)` in its code)."""
    source = (ROOT / package / package / f'{executable}.py').read_text()
    return re.search(r"super\(\).__init__\('([a-z_]+)'", source).group(1)


def launcher_nodes(graph):
    """Return the same for `risley launch`: default names, -p keys, no remaps."""
    nodes = {}
    for package, executable, args in GRAPHS[graph]:
        keys = {a.split(':=')[0] for a, prev in zip(args, [None, *args]) if prev == '-p'}
        nodes[(package, executable)] = (node_name(package, executable), keys, [])
    return nodes


@pytest.mark.parametrize('graph', sorted(FILES))
def test_launch_file_matches_the_launcher_graph(graph):
    """The same nodes, under the same names, with the same parameters set and remaps."""
    path = ROOT / 'risley_bringup' / 'launch' / FILES[graph]
    assert launched_nodes(path) == launcher_nodes(graph)
    assert 'from risley_bringup.graph import description, node' in path.read_text()


def test_every_graph_keeps_the_users_discovery_range_and_uses_the_profile():
    text = (ROOT / 'risley_bringup' / 'risley_bringup' / 'graph.py').read_text()
    # The user's discovery range wins; loopback when none is set.
    assert "EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST')" \
        in text
    assert "'FASTRTPS_DEFAULT_PROFILES_FILE'" in text  # the transport profile
