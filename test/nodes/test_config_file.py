"""
config/risley.yaml and config/sim.yaml against the parameters the nodes declare.

One section per node (`/**/tracker`, ...), with what several nodes share under `/**/*`
(every node): each key is one the nodes it reaches declare, with an allowed value that is
the nodes' default (so the files document what runs); the simulated bench's own keys are in
config/sim.yaml alone; and the files reach each node as rcl gives them, overlays and `-p`
included (checked against rclpy).
"""

import pytest
from risley_camera_node.camera_node import CAMERA_SPECS
from risley_core.config import (
    every_node,
    GEOMETRY_SPECS,
    load_parameters,
    load_rcl_yaml,
    node_matches,
)
from risley_motor_node.parameters import SPECS as MOTOR_SPECS
from risley_sim_node.controller_standin import SPECS as STANDIN_SPECS
from risley_sim_node.parameters import SPECS as SIM_SPECS
from risley_tracker_node.parameters import SPECS as TRACKER_SPECS
from suite import CONFIG, ROOT, SIM_CONFIG

FILES = [str(SIM_CONFIG), str(CONFIG)]  # as the sim graphs load them
# Each node by its name: the specs it declares.
NODES = {
    'sim': {s.name: s for s in (*GEOMETRY_SPECS, *SIM_SPECS)},
    'tracker': {s.name: s for s in (*GEOMETRY_SPECS, *TRACKER_SPECS)},
    'motor': {s.name: s for s in MOTOR_SPECS},
    'camera': {s.name: s for s in (*GEOMETRY_SPECS, *CAMERA_SPECS)},
}
ROS2_CONTROL_CONFIG = CONFIG.parent / 'ros2_control.yaml'  # the sim-ros2-control graph's
SHARED_KEYS = ('motor.max_velocity_deg', 'motor.max_acceleration_deg', 'motor.command_timeout')


def sections(path):
    """Return {section: {dotted name: value}} of a parameter file, as written."""
    def flat(tree, prefix=''):
        out = {}
        for key, value in tree.items():
            out.update(flat(value, f'{prefix}{key}.') if isinstance(value, dict)
                       else {f'{prefix}{key}': value})
        return out

    return {name: flat(body['ros__parameters'])
            for name, body in load_rcl_yaml(path.read_text()).items()}


def test_the_ros2_control_file_holds_the_standins_and_the_trackers_keys_and_they_agree():
    """Its two sections: the stand-in's controller and the tracker's output, the same kind."""
    specs = {
        'prism_controller': {s.name: s for s in STANDIN_SPECS},
        'tracker': {s.name: s for s in TRACKER_SPECS},
    }
    got = {}
    for section, values in sections(ROS2_CONTROL_CONFIG).items():
        reached = [n for n in specs if node_matches(section, f'/{n}')]
        assert len(reached) == 1 and not every_node(section), section
        for key, value in values.items():
            got[key] = specs[reached[0]][key].check(value)
    assert got['controller.type'] == got['tracker.command_output'] == 'joint_trajectory'


def test_every_key_of_a_section_is_declared_by_the_nodes_it_reaches_and_allowed():
    """A node's section holds its own keys; the every-node section only keys nodes share."""
    for path in (CONFIG, SIM_CONFIG):
        for section, values in sections(path).items():
            reached = [n for n in NODES if node_matches(section, f'/{n}')]
            assert reached, f'{path.name}: section {section} reaches no node'
            for key, value in values.items():
                declaring = [n for n in reached if key in NODES[n]]
                if every_node(section):
                    assert len(declaring) >= 2, f'{path.name} {section}: {key} is not shared'
                else:
                    assert declaring == reached, f'{path.name} {section}: {key} undeclared'
                for node in declaring:
                    NODES[node][key].check(value)


def test_the_bench_file_holds_no_key_of_the_sim_alone():
    """config/risley.yaml is the hardware's; what only the sim declares is in config/sim.yaml."""
    others = {k for n, specs in NODES.items() if n != 'sim' for k in specs}
    sim_only = set(NODES['sim']) - others
    bench = {k for values in sections(CONFIG).values() for k in values}
    assert not bench & sim_only, sorted(bench & sim_only)
    assert list(sections(SIM_CONFIG)) == ['/**/sim']
    assert set(sections(SIM_CONFIG)['/**/sim']) <= sim_only
    assert {'target.mode', 'errors.focal_length', 'sim.camera_rate'} <= set(
        sections(SIM_CONFIG)['/**/sim'])


@pytest.mark.parametrize('namespace', ['', '/bench2'])
def test_each_node_gets_its_own_keys_and_the_shared_ones_only(namespace):
    """From both files a node gets keys it declares, and the geometry and stage limits."""
    shared = set(load_parameters(FILES))  # the every-node sections, as the risley command reads
    assert 'prism.wedge_angle_deg' in shared and 'tracker.mode' not in shared
    assert 'sim.camera_rate' not in shared and 'camera.source' not in shared
    for node, specs in NODES.items():
        got = load_parameters(FILES, f'{namespace}/{node}')
        assert set(got) - set(specs) <= shared, (node, sorted(set(got) - set(specs) - shared))
        assert {k for k in got if k in specs} - shared, node  # and keys of its own
    assert 'serial.port' not in load_parameters(FILES, 'tracker')
    assert 'tracker.mode' not in load_parameters(FILES, 'sim')
    assert 'errors.focal_length' not in load_parameters(FILES, 'tracker')


def test_file_values_are_the_node_defaults():
    for node, specs in NODES.items():
        for key, value in load_parameters(FILES, node).items():
            if key not in specs:
                continue
            default = specs[key].default
            assert (
                value == pytest.approx(default)
                if isinstance(default, (int, float, list)) and not isinstance(default, bool)
                else value == default
            ), (node, key)


def test_shared_keys_mean_the_same_in_every_node():
    for key in SHARED_KEYS:
        found = [specs for specs in NODES.values() if key in specs]
        defaults = {specs[key].default for specs in found}
        assert len(found) >= 2 and len(defaults) == 1, key


def test_every_node_means_what_node_matches_reads():
    """every_node(pattern): the pattern reaches any name in any namespace."""
    probes = ['/a', '/tracker', '/a/b', '/bench2/x/sim']
    for pattern in ('/**', '/**/*', '**', '/*/**', '/**/**', '/*', '/**/tracker', '/*/*',
                    '/**/*/*', 'sim', '/bench2/*'):
        assert every_node(pattern) == all(node_matches(pattern, p) for p in probes), pattern


def test_parameter_files_are_typed_as_rcl_types_them(tmp_path):
    """
    Check that parameter files are typed as rcl types them.

    The `risley` command reads a parameter file as the nodes get it (rcl's typing, not PyYAML's
    YAML 1.1): 1e-9 is a double, y a boolean, 0x10 an integer, quoted text a string, and a
    malformed date no error.
    """
    from risley_core.config import rcl_scalar

    assert rcl_scalar('1e-9') == 1e-9 and rcl_scalar('y') is True and rcl_scalar('0x10') == 16
    assert rcl_scalar('2024-13-01') == '2024-13-01' and rcl_scalar('1e999') == '1e999'
    assert rcl_scalar('010') == 8 and rcl_scalar('-.inf') == float('-inf')
    f = tmp_path / 'p.yaml'
    f.write_text(
        '/**:\n  ros__parameters:\n    solver:\n      tolerance: 1e-9\n'
        '    a: "1e-9"\n    b: [1, 2.5e3]\n    c: off\n'
    )
    params = load_parameters(f)
    assert params['solver.tolerance'] == 1e-9 and params['a'] == '1e-9'
    assert params['b'] == [1, 2500.0] and params['c'] is False


def test_the_default_config_is_found_one_way(tmp_path, monkeypatch):
    """
    Check the order in which the default config is looked for.

    Source tree ($RISLEY_ROOT, then the working directory), then the copy risley_bringup installs
    under an $AMENT_PREFIX_PATH prefix.
    """
    from risley_core.config import default_config_path

    installed = tmp_path / 'prefix' / 'share' / 'risley_bringup' / 'config' / 'risley.yaml'
    installed.parent.mkdir(parents=True)
    installed.write_text('/**:\n  ros__parameters: {}\n')
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    monkeypatch.delenv('RISLEY_ROOT', raising=False)
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{tmp_path / "nothing"}:{tmp_path / "prefix"}')
    assert default_config_path() == installed
    monkeypatch.setenv('RISLEY_ROOT', str(ROOT))
    assert default_config_path() == ROOT / 'config' / 'risley.yaml'


@pytest.mark.graph  # rclpy reads the file
def test_section_matching_is_that_of_rcl(tmp_path):
    """node_matches (load_parameters, the start-up checks) against rcl reading the same file."""
    rclpy = pytest.importorskip('rclpy')
    patterns = ['/**', '/**/*', '/**/tracker', 'tracker', '/tracker', '/*/tracker', '/bench2/*',
                '/bench2/**']
    doc = '\n'.join(
        f"'{pattern}':\n  ros__parameters:\n    p{i}: {i}" for i, pattern in enumerate(patterns)
    )
    path = tmp_path / 'sections.yaml'
    path.write_text(doc + '\n')
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(path)])
    try:
        for namespace, name in (('/', 'tracker'), ('/bench2', 'tracker'), ('/a/b', 'tracker'),
                                ('/bench2', 'sim'), ('/', 'trackers')):
            node = rclpy.create_node(name, namespace=namespace, context=context,
                                     automatically_declare_parameters_from_overrides=True)
            fqn = node.get_fully_qualified_name()
            for i, pattern in enumerate(patterns):
                assert node.has_parameter(f'p{i}') == node_matches(pattern, fqn), (pattern, fqn)
            node.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.graph  # rclpy reads the files
def test_files_merge_as_rcl_merges_them(tmp_path):
    """
    load_parameters of several files gives a node what rcl gives it from the same files.

    A section is merged across files by its name, and the node's sections apply in the order
    each first appeared: a later file's `/**` does not override an earlier `/**/sim`.
    """
    rclpy = pytest.importorskip('rclpy')
    texts = {
        'sim_x1': '/**/sim:\n  ros__parameters:\n    x: 1\n',
        'all_x2': '/**:\n  ros__parameters:\n    x: 2\n',
        'sim_then_all': '/**/sim:\n  ros__parameters:\n    x: 3\n/**:\n  ros__parameters:\n'
                        '    x: 4\n    y: 4\n',
        'all_x5_y5': '/**:\n  ros__parameters:\n    x: 5\n    y: 5\n',
        'exact_x6': '/bench2/sim:\n  ros__parameters:\n    x: 6\n',
    }
    for name, text in texts.items():
        (tmp_path / f'{name}.yaml').write_text(text)
    orders = [['sim_x1', 'all_x2'], ['all_x2', 'sim_x1'], ['sim_then_all'],
              ['all_x5_y5', 'sim_x1', 'all_x2'], ['sim_x1', 'all_x5_y5'],
              ['exact_x6', 'all_x5_y5', 'sim_x1'], ['all_x5_y5', 'sim_then_all', 'exact_x6']]
    seen = set()
    for order in orders:
        files = [str(tmp_path / f'{name}.yaml') for name in order]
        context = rclpy.Context()
        rclpy.init(context=context,
                   args=['--ros-args', *(a for f in files for a in ('--params-file', f))])
        try:
            for namespace in ('/', '/bench2'):
                node = rclpy.create_node('sim', namespace=namespace, context=context,
                                         automatically_declare_parameters_from_overrides=True)
                rcl = {p: node.get_parameter(p).value for p in ('x', 'y') if node.has_parameter(p)}
                ours = load_parameters(files, node.get_fully_qualified_name())
                assert ours == rcl, (order, namespace)
                seen.add(rcl['x'])
                node.destroy_node()
        finally:
            context.try_shutdown()
    assert len(seen) >= 4  # the orders do give different answers


@pytest.mark.graph  # rclpy reads the files
@pytest.mark.parametrize('namespace', ['/', '/bench2'])
def test_the_files_an_overlay_and_p_reach_each_node_as_rcl_gives_them(tmp_path, namespace):
    """
    What rclpy gives each node from the shipped files is what load_parameters says.

    With a later file's `/**` (as `risley experiment` writes its runs), a tracker section (as
    `risley calibrate` writes it) and `-p`: each takes effect over the files' sections.
    """
    rclpy = pytest.importorskip('rclpy')
    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text('/**:\n  ros__parameters:\n    sim:\n      seed: 5\n'
                       '    tracker:\n      mode: one_shot\n')
    calibrated = tmp_path / 'calibrated.yaml'
    calibrated.write_text('/**/tracker:\n  ros__parameters:\n    prism:\n'
                          '      wedge_angle_deg: 10.1\n')
    files = [*FILES, str(overlay), str(calibrated)]
    given = {'tracker.debug_image': True, 'camera.rate': 10.0}
    args = ['--ros-args', *(a for f in files for a in ('--params-file', f)),
            *(a for k, v in given.items() for a in ('-p', f'{k}:={str(v).lower()}'))]
    context = rclpy.Context()
    rclpy.init(context=context, args=args)
    got = {}
    try:
        for name in NODES:
            node = rclpy.create_node(name, namespace=namespace, context=context,
                                     automatically_declare_parameters_from_overrides=True)
            rcl = {p: node.get_parameter(p).value for p in node._parameters
                   if p not in ('use_sim_time', 'start_type_description_service')}
            rcl = {k: list(v) if type(v).__name__ in ('array', 'ndarray') else v
                   for k, v in rcl.items()}
            fqn = node.get_fully_qualified_name()
            assert rcl == {**load_parameters(files, fqn), **given}, fqn
            got[name] = rcl
            node.destroy_node()
    finally:
        context.try_shutdown()
    assert got['sim']['sim.seed'] == 5 and got['tracker']['tracker.mode'] == 'one_shot'
    assert got['tracker']['tracker.debug_image'] is True and got['camera']['camera.rate'] == 10.0
    assert got['tracker']['prism.wedge_angle_deg'] == 10.1
    assert got['sim']['prism.wedge_angle_deg'] == 10.0  # the simulated bench keeps its own
    assert 'sim.seed' not in load_parameters(FILES, 'tracker')
