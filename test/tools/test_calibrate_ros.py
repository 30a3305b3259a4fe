"""
`risley calibrate --sim` through ROS: the sim node alone, driven and observed over its topics.

test_calibration_pose.py runs the same command with `--inprocess` (no ROS).
"""

from dataclasses import replace
import math
import re
from types import SimpleNamespace

import numpy as np
import pytest
from risley_camera_node.camera_node import CAMERA_SPECS
from risley_core import calibration as cal
from risley_core.calibration.camera_file import (
    lens_calibration_of,
    load_camera_file,
    write_ros_camera_file,
)
from risley_core.config import GEOMETRY_SPECS, load_parameters, system_from_parameters
from risley_core.optics import perturbed_from_parameters
from risley_core.studies import BENCH_ERRORS, Drive, static_pointing_errors
from risley_tools.calibrate import DEFAULT_TARGETS
from risley_tracker_node.parameters import SPECS as TRACKER_SPECS
from suite import CONFIG

pytestmark = pytest.mark.graph


@pytest.mark.parametrize('verbose', [False, True])
def test_verbose_shows_the_sim_nodes_output(monkeypatch, tmp_path, verbose):
    """`--verbose` reaches the graph running the sim node as its echo (it was always off)."""
    from risley_core.apps.cli import main
    from risley_tools import calibrate, launcher

    given = []

    class Graph:  # the sim node has exited at once: observe_ros stops at the first target

        def __init__(self, graph, params_files, echo=True, log_dir=None):
            given.append((graph, echo))

        def failed(self):
            return ['sim_node']

        def stop(self):
            return {}

    class Driver:

        joints: list = []

        def close(self):
            pass

    monkeypatch.setattr(launcher, 'Graph', Graph)
    monkeypatch.setattr(calibrate, '_Driver', Driver)
    argv = ['calibrate', '--sim', '--orientations', '1', '--output',
            str(tmp_path / 'calibrated.yaml')] + (['--verbose'] if verbose else [])
    with pytest.raises(RuntimeError, match='the sim node exited'):
        main(argv)
    assert given == [('sim-alone', verbose)]


ROS_ORIENTATIONS = 4  # per solution set and target: 22 orientations, not the default 70
Z_BOUND = 4.0  # [SE]
POINTING_BOUND = 0.2  # [px]


def _header(path):
    """Return name -> (estimate, standard error), display units, from the file's comments."""
    rows = {}
    for line in path.read_text().splitlines():
        m = re.fullmatch(r'#\s+(\w+)\s+(\S+) \+- (\S+)(?: \S+)?', line.rstrip())
        if m:
            rows[m[1]] = (float(m[2]), float(m[3]))
    return rows


def _rms(errors):
    return float(np.sqrt(np.nanmean(np.square(errors))))


def test_calibrate_sim_through_ros_with_a_camera_file_finds_the_bench(tmp_path, system):
    """
    Run `risley calibrate --sim --errors bench --camera-file` through ROS; check what it writes.

    The camera file is what camera_calibration gives for the bench (docs/results.md, the bench
    rows; `scripts/sim_camera_file.py`): its true f and principal point, the lens
    residual unknown.  calibrate then simulates a bench with the file's intrinsics and every
    other error of BENCH_ERRORS, the lens residual on top of the file's lens.  The fit holds f,
    c and D at the file's and frees the pose; what it writes must be that, the pose and the
    encoder zeros of the bench within a few of its standard errors, in names and values the
    tracker takes, and a model the tracker points with.
    """
    from test_cli import risley

    bench = perturbed_from_parameters(system, BENCH_ERRORS).camera
    good = write_ros_camera_file(lens_calibration_of(bench, system.camera), tmp_path / 'ost.yaml')
    held = load_camera_file(good).camera(system.camera)
    errors = {k: v for k, v in BENCH_ERRORS.items()
              if k not in ('errors.focal_length', 'errors.principal_point')}
    true = perturbed_from_parameters(replace(system, camera=held), errors)
    true_offsets = [math.radians(a) for a in errors['errors.encoder_offset_deg']]
    truth = cal.parameter_vector(true, true_offsets)
    plan = cal.orientations(replace(system, camera=held), DEFAULT_TARGETS, ROS_ORIENTATIONS)
    out = tmp_path / 'run' / 'bench.yaml'
    p = risley('calibrate', '--sim', '--errors', 'bench', '--camera-file', str(good),
               '--orientations', str(ROS_ORIENTATIONS), '--output', str(out))
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    # Through the sim node, every planned orientation observed.
    assert f'plan: {len(plan)} orientations for 3 targets; errors injected: bench' in p.stdout
    for i in range(3):
        steps = sum(q.target == i for q in plan)
        assert re.search(rf'target {i} at .* mm: {steps}/{steps} observations', p.stdout), p.stdout
        log = (out.parent / f'sim_target{i}' / 'sim_node.log').read_text()
        assert 'simulating 1360x1024 px' in log, log
    assert out.read_text().startswith(f'# risley calibration: {len(plan)} observations')

    # Every name the file gives the tracker and the camera node is one they declare, allowed.
    tracker_specs = {s.name: s for s in (*GEOMETRY_SPECS, *TRACKER_SPECS)}
    camera_specs = {s.name: s for s in (*GEOMETRY_SPECS, *CAMERA_SPECS)}  # (declare_system)
    params = load_parameters(out, 'tracker')
    camera = load_parameters(out, 'camera')
    for given, specs in ((params, tracker_specs), (camera, camera_specs)):
        assert set(given) <= set(specs), sorted(set(given) - set(specs))
        for name, value in given.items():
            assert specs[name].check(value) == value, name
    assert camera == {k: v for k, v in params.items() if k.startswith('camera.')}

    # The intrinsics held: the camera file's, with no standard error; the sensor the config's.
    rows = _header(out)
    assert params['camera.focal_length'] == held.focal_length
    assert params['camera.principal_point'] == list(held.principal_point)
    assert params['camera.distortion_model'] == held.distortion_model == 'plumb_bob'
    assert params['camera.distortion'] == list(held.distortion)
    assert (params['camera.width'], params['camera.height'], params['camera.pixel_size']) == (
        system.camera.width, system.camera.height, system.camera.pixel_size)
    for name in cal.INTRINSICS:
        assert rows[name][1] == 0.0, rows[name]

    # Every fitted estimate within Z_BOUND of its standard errors of the bench's truth:
    # the camera's rotation (BENCH_ERRORS' tilt and roll, the nominal pose being zero) and the
    # encoder zeros above all.  The bench has what the model leaves out (the lens residual, the
    # encoders' once-per-turn error, the gears' play): over six runs |z| <= 2.9, over 150 fits
    # of synthesized observations through the drive trains <= 3.0.
    assert [math.degrees(r) for r in true.camera_pose.rotation] == pytest.approx(
        BENCH_ERRORS['errors.camera_rotation_deg'], abs=1e-12)
    fitted = [n for n in cal.PARAMETERS if n not in cal.INTRINSICS]
    assert set(rows) == set(cal.PARAMETERS)
    for j, name in enumerate(cal.PARAMETERS):
        if name in fitted:
            estimate, se = rows[name]
            want = truth[j] * cal.parameter(name).display[0]
            assert abs(estimate - want) < Z_BOUND * se, (name, estimate, se, want)
    rotation = [rows[f'pose_rotation_{a}'] for a in 'xyz']
    assert params['camera.pose_rotation_deg'] == pytest.approx([r[0] for r in rotation],
                                                               rel=1e-6)
    # ... and the standard errors are those of a pose the images resolve (0.014, 0.017, 0.0065
    # deg measured for the tilt of (0.1, -0.08) deg and the roll; 0.1 deg priors; without the
    # camera file the tilt is degenerate with c), the zeros to 0.007 deg.
    assert max(se for _, se in rotation[:2]) < 0.03 and rotation[2][1] < 0.015
    offsets = [rows['encoder_offset1'], rows['encoder_offset2']]
    assert params['motor.encoder_offset_deg'] == pytest.approx([o[0] for o in offsets], rel=1e-6)
    assert max(se for _, se in offsets) < 0.015

    # The tracker takes the file after config/risley.yaml and points with it: the static test
    # on the true bench (its drive trains included), one adjustment per point, no noise:
    # 0.08-0.11 px over six runs, against 0.66 px with the camera file alone.
    node = _tracker(out)
    assert node.system == system_from_parameters({**load_parameters(CONFIG), **params})
    assert node.offsets == tuple(math.radians(a) for a in params['motor.encoder_offset_deg'])
    after = _rms(static_pointing_errors(node.system, node.offsets, true, true_offsets,
                                        drive=Drive.of(errors)))
    before = _rms(static_pointing_errors(replace(system, camera=held), (0.0, 0.0), true,
                                         true_offsets, drive=Drive.of(errors)))
    assert after < POINTING_BOUND < before / 3, (after, before)


def _tracker(params_file):
    """Return the tracker node's model and offsets as it starts with config + `params_file`."""
    import rclpy
    from risley_tracker_node.tracker_node import TrackerNode

    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(CONFIG),
                                      '--params-file', str(params_file)])
    node = None
    try:
        node = TrackerNode(context=context, start_parameter_services=False)
        return SimpleNamespace(system=node.system, offsets=node.offsets)
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        context.try_shutdown()


def test_calibrate_sim_refuses_a_camera_file_of_another_size_before_the_graph(tmp_path, system):
    """Exit 2 naming the mismatch, nothing started: no overlay, no sim log, no output folder."""
    from test_cli import risley

    good = write_ros_camera_file(system.camera, tmp_path / 'ost.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text(good.read_text().replace('image_width: 1360', 'image_width: 640'))
    out = tmp_path / 'run' / 'bench.yaml'
    p = risley('calibrate', '--sim', '--errors', 'bench', '--camera-file', str(bad),
               '--output', str(out))
    assert p.returncode == 2 and 'does not match' in p.stderr, p.stdout + p.stderr
    assert str(bad) in p.stderr and 'Traceback' not in p.stderr
    assert not out.parent.exists() and 'plan:' not in p.stdout
