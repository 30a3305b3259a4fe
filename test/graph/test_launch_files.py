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
import yaml

FILES = {
    'sim': 'sim.launch.py',
    'sim-motor': 'sim_motor.launch.py',
    'hardware': 'hardware.launch.py',
}


# A value that is no literal on either side: the pty of the graph's motor emulator (the
# launch file's `link`, passed to the emulator as --link; the launcher's `{port}`, the
# device the emulator printed).
EMULATOR_DEVICE = '<the emulator device>'


def _emulator_links(tree):
    """Return the names passed as `--link NAME` to an ExecuteProcess of the launch file."""
    names = set()
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', None) == 'ExecuteProcess':
            cmd = next((k.value for k in call.keywords if k.arg == 'cmd'), None)
            items = cmd.elts if isinstance(cmd, ast.List) else []
            for flag, value in zip(items, items[1:]):
                if (isinstance(flag, ast.Constant) and flag.value == '--link'
                        and isinstance(value, ast.Name)):
                    names.add(value.id)
    return names


def _value(node, links):
    """Return a literal's value, EMULATOR_DEVICE for the emulator's link, else the source."""
    try:
        return ast.literal_eval(node)
    except ValueError:
        if isinstance(node, ast.Name) and node.id in links:
            return EMULATOR_DEVICE
        return f'<{ast.unparse(node)}>'


def _parameters(mapping, links):
    return {ast.literal_eval(k): _value(v, links) for k, v in zip(mapping.keys, mapping.values)}


def _remappings(call):
    """Return the `remappings=[(from, to), ...]` of a call (literal), sorted."""
    value = next((k.value for k in call.keywords if k.arg == 'remappings'), None)
    return sorted(tuple(r) for r in ast.literal_eval(value)) if value is not None else []


def _node_call(tree):
    """Return the launch_ros `Node(...)` call of `risley_bringup.graph.node`."""
    (function,) = [f for f in tree.body if isinstance(f, ast.FunctionDef) and f.name == 'node']
    (call,) = [c for c in ast.walk(function)
               if isinstance(c, ast.Call) and getattr(c.func, 'id', None) == 'Node']
    return call


def launched_nodes(path):
    """
    Return {(package, executable): (node name, parameters set, remaps)} of a launch file.

    Its nodes are `risley_bringup.graph.node(package, executable, name[, overrides])` calls
    (their remaps: those `graph.node` gives every node) or launch_ros `Node(...)` calls.
    Parameters are the overrides beside the parameter file, by value.
    """
    tree = ast.parse(path.read_text())
    links = _emulator_links(tree)
    common = _remappings(_node_call(ast.parse((ROOT / 'risley_bringup' / 'risley_bringup'
                                               / 'graph.py').read_text())))
    nodes = {}
    for call in ast.walk(tree):
        kind = getattr(call.func, 'id', None) if isinstance(call, ast.Call) else None
        if kind == 'node':
            package, executable, name = (ast.literal_eval(a) for a in call.args[:3])
            overrides = call.args[3] if len(call.args) > 3 else next(
                (k.value for k in call.keywords if k.arg == 'overrides'), None)
            parameters = _parameters(overrides, links) if overrides is not None else {}
            nodes[(package, executable)] = (name, parameters, sorted(common + _remappings(call)))
        elif kind == 'Node':
            given = {k.arg: k.value for k in call.keywords}
            parameters = {}
            for item in getattr(given.get('parameters'), 'elts', []):
                if isinstance(item, ast.Dict):
                    parameters.update(_parameters(item, links))
            nodes[(ast.literal_eval(given['package']), ast.literal_eval(given['executable']))] = (
                ast.literal_eval(given['name']), parameters, _remappings(call))
    return nodes


def node_name(package, executable):
    """Return the name a node gives itself (`super().__init__('name', ...)` in its code)."""
    source = (ROOT / package / package / f'{executable}.py').read_text()
    return re.search(r"super\(\).__init__\('([a-z_]+)'", source).group(1)


def launcher_nodes(graph):
    """
    Return the same for `risley launch`: default names, -p values, -r remaps.

    A -p value is YAML, as ROS reads it; `{port}` is the emulator's device.
    """
    nodes = {}
    for package, executable, args in GRAPHS[graph]:
        parameters, remaps = {}, []
        for flag, arg in zip(args, args[1:]):
            key, _, value = arg.partition(':=')
            if flag == '-p':
                parameters[key] = (EMULATOR_DEVICE if value == '{port}'
                                   else yaml.safe_load(value))
            elif flag == '-r':
                remaps.append((key, value))
        nodes[(package, executable)] = (node_name(package, executable), parameters,
                                        sorted(remaps))
    return nodes


@pytest.mark.parametrize('graph', sorted(FILES))
def test_launch_file_matches_the_launcher_graph(graph):
    """The same nodes, under the same names, with the same parameter values and remaps."""
    path = ROOT / 'risley_bringup' / 'launch' / FILES[graph]
    assert launched_nodes(path) == launcher_nodes(graph)
    assert 'from risley_bringup.graph import description, node' in path.read_text()


def test_the_comparison_reads_values_and_remaps_of_both_sides(tmp_path):
    """A launch file that sets another value or a remap than the launcher differs."""
    path = ROOT / 'risley_bringup' / 'launch' / FILES['sim-motor']
    launched = launched_nodes(path)
    sim = launched[('risley_sim_node', 'sim_node')]
    assert sim[1] == {'sim.simulate_motors': False}  # a value, not a key
    motor = launched[('risley_motor_node', 'motor_node')]
    assert motor[1] == {'serial.port': EMULATOR_DEVICE}  # the pty the emulator makes
    changed = tmp_path / 'changed.launch.py'
    changed.write_text(path.read_text()
                       .replace("{'sim.simulate_motors': False}", "{'sim.simulate_motors': True}")
                       .replace("'--link', link", "'--link', '/tmp/other'"))
    other = launched_nodes(changed)
    assert other[('risley_sim_node', 'sim_node')][1] == {'sim.simulate_motors': True}
    assert other[('risley_motor_node', 'motor_node')][1] == {'serial.port': '<link>'}
    direct = tmp_path / 'direct.launch.py'
    direct.write_text("Node(package='risley_sim_node', executable='sim_node', name='sim', "
                      "parameters=[{'sim.rate': 30.0}], "
                      "remappings=[('camera/image_raw', '/other')])\n")
    assert launched_nodes(direct) == {('risley_sim_node', 'sim_node'): (
        'sim', {'sim.rate': 30.0}, [('camera/image_raw', '/other')])}


def test_every_graph_keeps_the_users_discovery_range_and_uses_the_profile():
    text = (ROOT / 'risley_bringup' / 'risley_bringup' / 'graph.py').read_text()
    # The user's discovery range wins; loopback when none is set.
    assert "EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST')" \
        in text
    assert "'FASTRTPS_DEFAULT_PROFILES_FILE'" in text  # the transport profile
