"""
The launch files and `risley launch` start each graph as risley_bringup.graphs describes it.

A process is read as ROS reads its command line: the executable, the node's name and namespace,
the parameters it gets (its files merged as rcl merges them, `load_parameters`, then the `-p`
values), its remaps.  `risley launch`'s command lines come from risley_tools.launcher; the
launch files' from launch_ros itself, which builds each launch description as `ros2 launch` does
(the upstream ROS 2 tools: `. "$VIRTUAL_ENV/opt/ros2-tools/setup.sh"`; without them those tests
skip, and fail under CI=true).  Both are compared with what the description says.
"""

import ast
from dataclasses import replace
import importlib.util
import os
import re
import subprocess

import pytest
from risley_bringup.graphs import EMULATOR_DEVICE, GRAPHS, GraphSpec, NodeSpec, parameter_files
from risley_core.config import default_config_path, load_parameters, load_rcl_yaml
from risley_tools.launcher import emulator_command, executable, node_command
from suite import missing, ROOT

LAUNCH = ROOT / 'risley_bringup' / 'launch'
DEVICE = '<the emulator device>'  # each side's device path, written as one
LAUNCHED = sorted(g.name for g in GRAPHS.values() if g.launch_file)


def read_command(cmd, device=None):
    """
    Return what a ROS command line starts: {executable, name, namespace, parameters, remaps}.

    `parameters` are those the node gets: its --params-file files as rcl merges them, then
    the -p values; a value equal to `device` is written DEVICE.
    """
    name = namespace = None
    files, given, remaps = [], {}, []
    args = iter(cmd[cmd.index('--ros-args') + 1:])
    for flag in args:
        if flag == '--ros-args':
            continue
        value = next(args)
        if flag == '--params-file':
            files.append(value)
            continue
        key, _, text = value.partition(':=')
        if flag == '-p':
            given[key] = load_rcl_yaml(text)
        elif flag == '-r' and key == '__node':
            name = text
        elif flag == '-r' and key == '__ns':
            namespace = text
        elif flag == '-r':
            remaps.append((key, text))
        else:
            raise AssertionError(f'unexpected {flag} {value} in {cmd}')
    fqn = f'{(namespace or "").rstrip("/")}/{name}'
    parameters = {**load_parameters(files, fqn), **given}
    parameters = {k: DEVICE if device is not None and v == device else v
                  for k, v in parameters.items()}
    return {'executable': cmd[0], 'name': name, 'namespace': (namespace or '/').rstrip('/') or '/',
            'parameters': parameters, 'remaps': sorted(remaps)}


def described(graph: GraphSpec, given=None, namespace=''):
    """Return what the description says each process of `graph` is, in start order."""
    files = parameter_files(graph, default_config_path().parent, given)
    out = []
    for node in graph.nodes:
        fqn = f'{namespace.rstrip("/")}/{node.name}'
        overrides = {k: DEVICE if v is EMULATOR_DEVICE else v for k, v in node.overrides.items()}
        out.append({'executable': executable(node.package, node.executable), 'name': node.name,
                    'namespace': namespace or '/',
                    'parameters': {**load_parameters(files, fqn), **overrides},
                    'remaps': sorted(node.remaps)})
    return out


def launcher_processes(graph: GraphSpec, given=None, namespace=''):
    """Return (emulator command or None, the nodes' processes) as `risley launch` starts them."""
    files = parameter_files(graph, default_config_path().parent, given)
    emulator = emulator_command(graph, files, namespace) if graph.emulator else None
    nodes = [read_command(node_command(node, files, (), namespace or None, device='/dev/pts/x'),
                          device='/dev/pts/x')
             for node in graph.nodes]
    return emulator, nodes


def node_name(package, executable):
    """Return the name a node gives itself (`super().__init__('name', ...)` in its code)."""
    source = (ROOT / package / package / f'{executable}.py').read_text()
    return re.search(r"super\(\).__init__\('([a-z_]+)'", source).group(1)


def test_each_launch_file_is_its_graph_from_the_description():
    """Every launch file builds its graph's description and nothing else; each has one."""
    files = {g.launch_file: g.name for g in GRAPHS.values() if g.launch_file}
    assert sorted(p.name for p in LAUNCH.glob('*.launch.py')) == sorted(files)
    for file, graph in files.items():
        tree = ast.parse((LAUNCH / file).read_text())
        (function,) = [f for f in tree.body if isinstance(f, ast.FunctionDef)]
        assert function.name == 'generate_launch_description'
        assert ast.unparse(function.body[-1]) == f"return launch_description('{graph}')", file


def test_every_node_is_named_by_its_role_as_its_code_names_it():
    """The description's names are the nodes' own (`ros2 run` gives the same): one per role."""
    nodes = {(n.package, n.executable): n.name for g in GRAPHS.values() for n in g.nodes}
    assert sorted(nodes.values()) == ['camera', 'motor', 'prism_controller', 'sim', 'tracker']
    for (package, executable_name), name in nodes.items():
        assert node_name(package, executable_name) == name, (package, executable_name)


OVERLAY = '/**/sim:\n  ros__parameters:\n    sim:\n      seed: 7\n'


def bench_file(tmp_path):
    """Return a parameter file: config/risley.yaml with the sim's seed set to 7."""
    path = tmp_path / 'bench.yaml'
    path.write_text((ROOT / 'config' / 'risley.yaml').read_text() + OVERLAY)
    return str(path)


@pytest.mark.parametrize('graph', sorted(GRAPHS))
@pytest.mark.parametrize('namespace', ['', '/bench7'])
def test_risley_launch_starts_what_the_description_says(graph, namespace, tmp_path):
    """Executables, names, namespace, every parameter each node gets, remaps; the emulator."""
    given = {'params_file': [bench_file(tmp_path)]}
    spec = GRAPHS[graph]
    emulator, nodes = launcher_processes(spec, given, namespace)
    assert nodes == described(spec, given, namespace)
    if 'sim' in (n.name for n in spec.nodes):
        assert [n['parameters']['sim.seed'] for n in nodes if n['name'] == 'sim'] == [7]
    assert (emulator is None) == (spec.emulator is None)
    if emulator:
        assert emulator[0] == executable(spec.emulator.package, spec.emulator.executable)


def test_the_launcher_passes_overrides_and_remaps_it_is_given():
    """A node with a value, the emulator's device and a remap: each reaches the command line."""
    node = NodeSpec('risley_sim_node', 'sim_node', 'sim',
                    {'sim.seed': 3, 'sim.simulate_motors': False, 'serial.port': EMULATOR_DEVICE},
                    (('camera/image_raw', '/elsewhere'),))
    graph = GraphSpec('test', 'a test graph', (node,), GRAPHS['sim'].files)
    files = parameter_files(graph, default_config_path().parent)
    (process,) = described(graph)
    assert read_command(node_command(node, files, (), None, '/dev/pts/9'), '/dev/pts/9') == process
    assert process['parameters']['serial.port'] == DEVICE
    assert process['parameters']['sim.simulate_motors'] is False
    assert process['remaps'] == [('camera/image_raw', '/elsewhere')]
    # The check reads values: another value, name or remap is another process.
    for changed in (replace(node, overrides={**node.overrides, 'sim.seed': 4}),
                    replace(node, name='sim2'), replace(node, remaps=())):
        assert read_command(node_command(changed, files, (), None, '/dev/pts/9'),
                            '/dev/pts/9') != process


def test_risley_launch_loads_the_sim_file_first_and_refuses_one_its_graph_has_not(tmp_path):
    """The sim graphs: config/sim.yaml, then config/risley.yaml; the hardware has no sim file."""
    config = default_config_path().parent
    assert parameter_files(GRAPHS['sim'], config) == [str(config / 'sim.yaml'),
                                                      str(config / 'risley.yaml')]
    assert parameter_files(GRAPHS['hardware'], config) == [str(config / 'risley.yaml')]
    p = subprocess.run(['risley', 'launch', 'hardware', '--sim-params-file',
                        str(config / 'sim.yaml'), '--duration', '1'],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert 'the hardware graph takes no sim_params_file (--sim-params-file)' in p.stderr


# -- the launch files, built by launch_ros ------------------------------------------------


@pytest.fixture
def launch_ros():
    """Import launch and launch_ros, or skip saying how to get them (CI=true: fail)."""
    try:
        import launch  # noqa: F401
        import launch_ros  # noqa: F401
    except ImportError:
        missing('launch_ros (the upstream ROS 2 tools)',
                '`. "$VIRTUAL_ENV/opt/ros2-tools/setup.sh"` after `. ./env.sh`')


def launch_file_processes(path, arguments):
    """
    Return (emulator command or None, the nodes' processes) the launch file at `path` starts.

    Built as `ros2 launch` builds it with `arguments` (name: value): the description's
    entities visited in a launch context, each process's command line substituted, but
    not run.  The emulator's --link is its device.
    """
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, ExecuteProcess, TimerAction
    from launch.utilities import perform_substitutions
    from launch_ros.actions import Node

    spec = importlib.util.spec_from_file_location('launch_file', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    context = LaunchContext()
    context.launch_configurations.update(arguments)
    actions = []
    for entity in module.generate_launch_description().entities:
        if isinstance(entity, DeclareLaunchArgument):
            entity.visit(context)  # its default unless given
        elif type(entity).__name__ == 'OpaqueFunction':
            actions += entity.visit(context) or []
    processes = [a.actions[0] if isinstance(a, TimerAction) else a for a in actions]
    emulator = device = None
    nodes = []
    for process in processes:
        if isinstance(process, Node):
            process._perform_substitutions(context)  # as Node.execute does, before running
            name = process.node_name.rsplit('/', 1)[1]
            context.extend_locals({'ros_specific_arguments': {
                'name': f'__node:={name}', 'ns': f'__ns:={process.expanded_node_namespace}'}})
            cmd = [perform_substitutions(context, part) for part in process.cmd]
            nodes.append(read_command(cmd, device))
        elif isinstance(process, ExecuteProcess):
            emulator = [perform_substitutions(context, part) for part in process.cmd]
            device = emulator[emulator.index('--link') + 1]
    return emulator, nodes


@pytest.mark.parametrize('graph', LAUNCHED)
@pytest.mark.parametrize('namespace', ['', '/bench7'])
def test_the_launch_files_start_what_the_description_says(launch_ros, graph, namespace,
                                                          tmp_path):
    """As `risley launch` does: the same processes, parameters, emulator start; the clock."""
    bench = bench_file(tmp_path)
    given = {'params_file': [bench]}
    spec = GRAPHS[graph]
    emulator, nodes = launch_file_processes(
        LAUNCH / spec.launch_file, {'params_file': bench, 'namespace': namespace})
    for node in nodes:  # the launch argument use_sim_time, false by default
        assert node['parameters'].pop('use_sim_time') is False
    assert nodes == described(spec, given, namespace)
    launcher_emulator, launcher_nodes = launcher_processes(spec, given, namespace)
    assert nodes == launcher_nodes
    if spec.emulator is None:
        assert emulator is None
    else:
        link = emulator.index('--link')
        assert emulator[:link] + emulator[link + 2:] == launcher_emulator
        assert emulator[link + 1].startswith('/tmp/risley-motor-emulator-')


def test_a_launch_file_without_arguments_loads_the_graphs_own_files(launch_ros):
    """Default arguments: the graph's files of config/, no namespace, use_sim_time false."""
    spec = GRAPHS['sim']
    _, nodes = launch_file_processes(LAUNCH / spec.launch_file, {})
    for node in nodes:
        assert node['parameters'].pop('use_sim_time') is False
    assert nodes == described(spec)


def test_every_graph_keeps_the_users_discovery_range_and_uses_the_profile(launch_ros,
                                                                          monkeypatch):
    """The user's ROS_AUTOMATIC_DISCOVERY_RANGE and profile win; LOCALHOST and ours otherwise."""
    from launch import LaunchContext
    from launch.actions import SetEnvironmentVariable
    from launch.utilities import perform_substitutions

    spec = importlib.util.spec_from_file_location('launch_file', LAUNCH / 'sim.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    settings = [e for e in module.generate_launch_description().entities
                if isinstance(e, SetEnvironmentVariable)]

    def values():
        context = LaunchContext()
        return {perform_substitutions(context, e.name): perform_substitutions(context, e.value)
                for e in settings}

    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    chosen = values()
    assert chosen['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert chosen['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith(
        os.path.join('share', 'risley_bringup', 'config', 'fastdds.xml'))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/elsewhere.xml')
    assert values() == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                        'FASTRTPS_DEFAULT_PROFILES_FILE': '/elsewhere.xml'}
