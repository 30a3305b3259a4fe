"""
config/risley.yaml against the parameters the nodes declare.

Every key is one a node declares, with an allowed value, and its defaults are the nodes' defaults
(so the file documents what runs).
"""

from conftest import CONFIG, ROOT
import pytest
from risley_camera_node.camera_node import CAMERA_SPECS
from risley_core.config import GEOMETRY_SPECS, load_parameters
from risley_motor_node.motor_node import SPECS as MOTOR_SPECS
from risley_sim_node.sim_node import SPECS as SIM_SPECS
from risley_tracker_node.tracker_node import SPECS as TRACKER_SPECS

ALL = {
    s.name: s
    for specs in (GEOMETRY_SPECS, SIM_SPECS, TRACKER_SPECS, MOTOR_SPECS, CAMERA_SPECS)
    for s in specs
}
SHARED_KEYS = ('motor.max_velocity_deg', 'motor.max_acceleration_deg')


def test_every_key_of_the_file_is_declared_by_a_node_and_allowed():
    params = load_parameters(CONFIG)
    unknown = sorted(k for k in params if k not in ALL)
    assert not unknown, f'keys no node declares (typos?): {unknown}'
    for key, value in params.items():
        ALL[key].check(value)


def test_file_values_are_the_node_defaults():
    params = load_parameters(CONFIG)
    for key, value in params.items():
        default = ALL[key].default
        assert (
            value == pytest.approx(default)
            if isinstance(default, (int, float, list)) and not isinstance(default, bool)
            else value == default
        ), key


def test_shared_keys_mean_the_same_in_every_node():
    for key in SHARED_KEYS:
        found = [
            specs
            for specs in (SIM_SPECS, TRACKER_SPECS, MOTOR_SPECS)
            if any(s.name == key for s in specs)
        ]
        defaults = {next(s for s in specs if s.name == key).default for specs in found}
        assert len(found) >= 2 and len(defaults) == 1, key


def test_parameter_files_are_typed_as_rcl_types_them(tmp_path):
    """
    Check that parameter files are typed as rcl types them.

    The `risley` command reads a parameter file as the nodes get it (rcl's typing, not PyYAML's
    YAML 1.1): 1e-9 is a double, y a boolean, 0x10 an integer, quoted text a string, and a
    malformed date no error.
    """
    from risley_core.config import load_parameters, rcl_scalar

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
    from risley_core.config import node_matches

    rclpy = pytest.importorskip('rclpy')
    patterns = ['/**', '/**/tracker', 'tracker', '/tracker', '/*/tracker', '/bench2/*',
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
