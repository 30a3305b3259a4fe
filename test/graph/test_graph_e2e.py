"""
End to end: the node graph as separate processes over DDS on loopback.

The target moves at 50 mm/s along the paper's path; the tracking error is computed
from the truth the sim publishes (/sim/target) and the prism angles
(/prisms/joint_states), not from the tracker's own report.
"""

import math
import subprocess
import time

import numpy as np
import pytest
from risley_core.config import load_parameters
from risley_core.control import AngleHistory, paper_dynamic_path, TargetPath
from risley_core.optics import locate, project
from risley_core.studies.scoring import path_start_time
from risley_ros.topics import stamp_seconds
from risley_tools.experiment import Listener
from risley_tools.launcher import executable, Graph
from risley_tools.load import busy_processes
from suite import CONFIG, record_figure, SIM_CONFIG
import yaml

pytestmark = pytest.mark.graph


# The target starts moving this long after the sim (as in risley experiment): in 3 of 3
# failing runs the graph stalled for 0.34 s about 3.1 s after its start (DDS discovery's 3 s
# announcement period is the suspect); with 2 s that fell on the path.
START_DELAY = 4.0  # [s]


def dynamic_path(speed=0.05):
    """Return the paper's dynamic path once through, its corners braked at 0.5 m/s^2."""
    return TargetPath('waypoints', paper_dynamic_path(), speed=speed, acceleration=0.5, loop=False)


def cruising(path, t, settle=0.2, step=0.005):
    """Tell whether the target has moved at its cruise speed for the `settle` s before t."""
    if t < settle:
        return False
    for s in np.arange(t - settle, t + 1e-9, step):
        (x0, y0, _), (x1, y1, _) = path.at(s), path.at(s + step)
        if abs(math.hypot(x1 - x0, y1 - y0) / step - path.speed) > 0.01 * path.speed:
            return False
    return True


def overlay(tmp_path, system, solver, speed=0.05, extra=None, start_delay=START_DELAY):
    path = dynamic_path(speed)
    x, y, _ = path.at(0.0)
    start = solver.solve((x, y, system.target_plane_z))
    params = {
        'target': {
            'mode': 'waypoints',
            'waypoints': [c for p in paper_dynamic_path() for c in p],
            'speed': speed,
            'acceleration': 0.5,
            'loop': False,
        },
        'sim': {'start_delay': start_delay},
        'motor': {'initial_angles_deg': [math.degrees(start.theta1), math.degrees(start.theta2)]},
    }
    for key, value in (extra or {}).items():
        params.setdefault(key, {}).update(value)
    f = tmp_path / 'overlay.yaml'
    f.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
    return f, path


def truth_errors(listener, system, t_from, t_to):
    """Pixel distance of the true target's image from the image centre, per frame."""
    cx, cy = system.camera.principal_point
    history = AngleHistory(horizon=1e9)
    for ns, (a1, a2) in sorted(listener.joints.items()):
        history.add(ns * 1e-9, a1, a2)
    errors = []
    for ns, target in sorted(listener.targets.items()):
        t = ns * 1e-9
        angles = history.at(t, max_extrapolation=0.0)  # joint states bracket the frame
        if angles is None or not (t_from <= t <= t_to):
            continue
        pix = project(system, target, *angles[:2])
        errors.append(math.inf if pix is None else math.hypot(pix[0] - cx, pix[1] - cy))
    return np.array(errors)


def listen(graph, listener, span, slack):
    """
    Wait for the sim's first /sim/target, then until the truth covers `span` s after it.

    At most `span` + `slack` s of wall time; fail if a node dies.
    """

    def alive():
        assert not graph.failed(), (
            f'{graph.failed()[0].name} died: {"".join(graph.failed()[0].lines)}'
        )

    deadline = time.monotonic() + 30
    while listener.first_target_stamp is None and time.monotonic() < deadline:
        alive()
        time.sleep(0.05)
    assert listener.first_target_stamp is not None, 'no /sim/target within 30 s'
    end = listener.first_target_stamp + span
    deadline = time.monotonic() + span + slack
    while max(listener.targets) * 1e-9 < end and time.monotonic() < deadline:
        alive()
        time.sleep(0.1)


def run_graph(
    graph_name, tmp_path, system, solver, speed=0.05, extra=None, parameters=None, load=0,
    start_delay=START_DELAY,
):
    """Run a graph along the path with `load` busy processes beside it (ended with it)."""
    f, path = overlay(tmp_path, system, solver, speed, extra, start_delay)
    listener = Listener(None)
    with busy_processes(load):
        graph = Graph(
            graph_name,
            [str(CONFIG), str(f)],
            parameters=parameters,
            echo=False,
            log_dir=str(tmp_path / 'logs'),
        )
        try:
            listen(graph, listener, start_delay + path.duration, 18.0)
        finally:
            codes = graph.stop()
            listener.close()
    # The window is where the target really moved (the listener may have joined late).
    t0 = path_start_time(
        [(ns * 1e-9, x, y) for ns, (x, y, _) in sorted(listener.targets.items())], path
    )
    end = t0 + path.duration
    assert max(listener.targets) * 1e-9 >= end, 'the run ended before the path did'
    return listener, t0, end, codes


def test_sim_graph_tracks_a_target_at_50_mm_per_s(tmp_path, system, solver):
    listener, t0, end, codes = run_graph('sim', tmp_path, system, solver)
    errors = truth_errors(listener, system, t0, end)
    assert len(errors) > 0.7 * 30 * (end - t0), 'too few frames reached the tracker'
    rmse = float(np.sqrt(np.mean(errors**2)))
    record_figure('e2e_sim_50mm', rmse_px=rmse, frames=len(errors))
    # Idle 0.43 px here; with the feed-forward velocity halved 1.9 px: the bound tells a
    # broken loop from a busy machine. 1.05 px once in a fresh-clone CI run on a VM whose
    # graph stalls (docs/results.md, "Three runs of each case"): 1.5 keeps 0.4 px below the
    # broken loop's figure.
    assert rmse < 1.5, f'RMSE {rmse:.2f} px'
    assert np.percentile(errors, 50) < 1.0
    assert len(listener.observations) > 0 and all(
        o.status == 0 for o in listener.observations[-20:]
    )
    assert all(c in (0, -2, 130) for c in codes.values()), codes  # clean exits on SIGINT


def test_sim_graph_tracks_beside_a_busy_process(tmp_path, system, solver):
    """Check the graph beside one process keeping a core busy: every frame scored, and counted."""
    listener, t0, end, codes = run_graph('sim', tmp_path, system, solver, load=1)
    errors = truth_errors(listener, system, t0, end)
    produced = sum(t0 <= ns * 1e-9 <= end for ns in listener.targets)
    processed = sum(t0 <= stamp_seconds(o.header.stamp) <= end for o in listener.observations)
    rmse = float(np.sqrt(np.mean(errors**2)))
    record_figure('e2e_sim_50mm_load1', rmse_px=rmse, frames=len(errors), produced=produced,
                  processed=processed)
    assert processed >= 0.95 * produced, (processed, produced)
    assert rmse < 1.0, f'RMSE {rmse:.2f} px'  # the idle bound
    assert all(c in (0, -2, 130) for c in codes.values()), codes


def test_sim_graph_tracks_through_a_central_region_of_interest(tmp_path, system, solver):
    """
    The sim renders only a central 320 x 256 window (CameraInfo.roi), the tracker reads it.

    Scored from the truth in full-sensor pixels, beside a full-frame run on the same path.
    """
    rmse, counts = {}, {}
    for name, extra in (('full', None), ('roi', {'camera': {'roi': [520, 384, 320, 256]}})):
        (tmp_path / name).mkdir()
        listener, t0, end, codes = run_graph('sim', tmp_path / name, system, solver, extra=extra)
        errors = truth_errors(listener, system, t0, end)
        produced = sum(t0 <= ns * 1e-9 <= end for ns in listener.targets)
        processed = sum(t0 <= stamp_seconds(o.header.stamp) <= end for o in listener.observations)
        assert processed >= 0.95 * produced, (name, processed, produced)
        assert all(c in (0, -2, 130) for c in codes.values()), codes
        rmse[name] = float(np.sqrt(np.mean(errors**2)))
        counts[name] = processed
    record_figure('e2e_sim_50mm_roi', rmse_full_px=rmse['full'], rmse_roi_px=rmse['roi'],
                  processed_full=counts['full'], processed_roi=counts['roi'])
    # The idle bound of the full-frame run (0.43 px idle): a tracker that reads the window's
    # pixels as the sensor's is off by the window's offset, hundreds of pixels.
    assert rmse['roi'] < 1.0, rmse


def true_errors(listener, system, t_from, t_to):
    """Pixel distance of the true target's image from the centre, at the sim's true angles."""
    cx, cy = system.camera.principal_point
    errors = []
    for ns, target in sorted(listener.targets.items()):
        angles = listener.true_prisms.get(ns)
        if angles is None or not (t_from <= ns * 1e-9 <= t_to):
            continue
        pix = project(system, target, *angles)
        errors.append(math.inf if pix is None else math.hypot(pix[0] - cx, pix[1] - cy))
    return np.array(errors)


# Each output is run beside the tracker's own PrismCommand through the same stand-in, the
# baseline, just before it: this VM's speed moves every output's figure together (idle on
# 2026-12-21, docs/actuators/ros2_control.md: baseline 0.48-1.15 px, joint_trajectory +3 to
# +10 %, forward_velocity +4 %, forward_position with `position_lead` x 1.2-1.6; with both
# cores kept busy on 2026-12-22 all four 1.2-1.3 px; in a fresh-clone CI run joint_trajectory
# 1.76 and forward_position 1.94 beside a baseline that passed 1.5).  An output is held to a
# multiple of its baseline (below); forward_position without its lead scores x 9 (4.4 px), a
# tracker that takes the wrong joint for prism 1, or whose commands do not move the stages,
# loses the target (about 250 px).  Every run is also held to 3 px, under the 4.4 px of the
# unled position.
# The ratios over 12 pairs on 2026-12-22 (scripts/ros2_control_benchmark.py, 6 on main, 6 on
# the update-loop branch): forward_position 1.18-1.64, forward_velocity 0.88-1.47,
# joint_trajectory 0.75-1.17; in two fresh-clone CI runs beside baselines of 0.40-0.44 px
# (low: the ratio's tail) forward_position 1.71 and 1.62, forward_velocity 1.19 and 2.08,
# joint_trajectory 1.07 and 1.08.  Bounds 2.5 for the two without a velocity to a position
# loop, 2.0 for joint_trajectory; the unled position is x 9.
RATIO_BOUNDS = {'joint_trajectory': 2.0, 'forward_velocity': 2.5, 'forward_position': 2.5}
RMSE_BOUND = 3.0  # [px]


def position_lead(camera_rate: float) -> float:
    """
    Return `tracker.command_latency` for a position-only controller [s].

    As docs/actuators/ros2_control.md derives it: the transport (the default 5 ms), half the
    command period (a position held for one period is best the target's at its middle) and
    the stages' lag on a ramp without feed-forward, 1 / the position-loop gain (the stand-in's
    stages are `Axis`, gain 40 /s).
    """
    from risley_core.control import Axis, AxisLimits

    return 0.005 + 0.5 / camera_rate + 1.0 / Axis(AxisLimits(1.0, 1.0)).gain


def ros2_control_run(tmp_path, system, solver, output):
    """Run sim-ros2-control with the tracker's `output`; return its figures, checked for losses."""
    names = {'prisms': {'joint_names': ['risley_prism_1', 'risley_prism_2']}}
    tracker = {'command_output': output}
    if output == 'forward_position':
        camera_rate = load_parameters([SIM_CONFIG, CONFIG], 'sim')['sim.camera_rate']
        tracker['command_latency'] = position_lead(camera_rate)
    extra = {**names, 'controller': {'type': output}, 'tracker': tracker}
    (tmp_path / output).mkdir()
    listener, t0, end, codes = run_graph('sim-ros2-control', tmp_path / output, system, solver,
                                         extra=extra)
    errors = true_errors(listener, system, t0, end)
    produced = sum(t0 <= ns * 1e-9 <= end for ns in listener.targets)
    processed = sum(t0 <= stamp_seconds(o.header.stamp) <= end for o in listener.observations)
    assert len(errors) >= 0.95 * produced > 0, (output, len(errors), produced)
    assert processed >= 0.95 * produced, (output, processed, produced)
    assert all(c in (0, -2, 130) for c in codes.values()), (output, codes)
    finite = errors[np.isfinite(errors)]
    return {
        'rmse_px': float(np.sqrt(np.mean(errors**2))),
        'p95_px': float(np.percentile(finite, 95)) if len(finite) else math.inf,
        'max_px': float(errors.max()),
        'frames': len(errors),
        'produced': produced,
        'processed': processed,
    }


@pytest.mark.parametrize('output', list(RATIO_BOUNDS))
def test_ros2_control_outputs_drive_the_simulated_stages(tmp_path, system, solver, output):
    """
    The tracker's outputs through the controller stand-in, each beside its baseline.

    Scored from the truth; the baseline is the tracker's own PrismCommand through the same
    stand-in, run just before.

    The stand-in plays joint_trajectory_controller or forward_command_controller (for the
    baseline, prism_command, the motor node's receiver: the same path with the tracker's own
    output) and joint_state_broadcaster (/joint_states with a third joint, prism 2 before
    prism 1, the prisms renamed as a URDF would); the sim renders from those joint states.
    """
    baseline = ros2_control_run(tmp_path, system, solver, 'prism_command')
    run = ros2_control_run(tmp_path, system, solver, output)
    ratio = run['rmse_px'] / baseline['rmse_px']
    record_figure(f'e2e_ros2_control_{output}', **run, ratio_to_prism_command=ratio,
                  prism_command_rmse_px=baseline['rmse_px'])
    assert baseline['rmse_px'] < RMSE_BOUND, baseline
    assert run['rmse_px'] < RMSE_BOUND, run
    assert ratio < RATIO_BOUNDS[output], (ratio, run, baseline)


@pytest.mark.graph
def test_sim_graph_tracks_a_target_at_200_mm_per_s_on_the_sims_clock(tmp_path, system, solver):
    """
    Check the 200 mm/s row of docs/results.md (perfect model): the pointing RMSE from the truth.

    The 50 mm/s path four times as fast (3.8 s, 0.5 m/s^2 corners).  The graph runs on the
    sim's clock at half speed (sim.publish_clock, use_sim_time), so that a machine busy with
    other work decides the figure less: in real time, with other processes keeping the
    machine's 2 cores busy (load 5-6), three runs gave 1.39, 2.27 and 18.1 px with 10-25 % of
    the frames dropped.
    """
    listener, t0, end, codes = run_graph(
        'sim', tmp_path, system, solver, speed=0.2,
        extra={'sim': {'publish_clock': True, 'time_scale': 0.5}},
        parameters=['use_sim_time:=true'],
        start_delay=2.0,  # simulated: 4 s of wall time for DDS discovery, as START_DELAY
    )
    errors = truth_errors(listener, system, t0, end)
    assert len(errors) > 0.7 * 30 * (end - t0), 'too few frames reached the tracker'
    rmse = float(np.sqrt(np.mean(errors**2)))
    record_figure('e2e_sim_200mm_sim_time', rmse_px=rmse, frames=len(errors))
    # Measured over 29 runs so, under the same load: 25 within 0.79-1.01 px, one 1.44, three
    # 3.4-48 px (in the two recorded the tracker published nothing for 0.3-1 s simulated,
    # 0.6-2 s of wall time).  The idle real-time row of docs/results.md: 0.83-1.03.  Bound
    # 1.5 px, its target, 1.5x the worst of the 25; with the feed-forward halved 7.2 px.
    assert rmse < 1.5, f'RMSE {rmse:.2f} px'
    assert all(c in (0, -2, 130) for c in codes.values()), codes


def test_sim_motor_graph_tracks_through_the_serial_emulator(tmp_path, system, solver):
    """
    Check that the sim-motor graph tracks through the serial emulator.

    The same loop with the motors behind the serial protocol: emulator on a pty, motor node, sim
    rendering from the motor node's joint states, tracker.  The camera runs at 15 Hz: at 30 Hz
    the five processes (sim 62 %, tracker 48 %, motor node 44 %, emulator 22 %, this test's
    listener 35 % of a core) need more than a 2-core machine has, and the figure measured the
    machine (RMSE 1.5-10.9 px over 18 runs on one idle machine, 13-50 % of the frames lost).
    At 15 Hz every frame is scored.  The corners' transients (up to 17 px for 0.3 s, the
    estimator restarting at each) decide the RMSE; the straight runs tell a broken loop.
    """
    rate = 15.0  # [Hz]
    listener, t0, end, codes = run_graph(
        'sim-motor', tmp_path, system, solver, extra={'sim': {'camera_rate': rate}}
    )
    errors = truth_errors(listener, system, t0, end)
    produced = sum(t0 <= ns * 1e-9 <= end for ns in listener.targets)
    path = dynamic_path()
    steady = np.array([
        cruising(path, ns * 1e-9 - t0)
        for ns in sorted(listener.targets) if t0 <= ns * 1e-9 <= end
    ])
    assert len(errors) == produced and produced > 0.9 * rate * (end - t0), (len(errors), produced)
    rmse = float(np.sqrt(np.mean(errors**2)))
    steady_p95 = float(np.percentile(errors[steady], 95))
    median = float(np.percentile(errors, 50))
    record_figure('e2e_sim_motor_50mm_15hz', rmse_px=rmse, steady_p95_px=steady_p95,
                  median_px=median, frames=len(errors), produced=produced)
    # Measured over 6 runs (5 alone, 1 in the whole suite): RMSE 2.64-3.05 px, on the straight
    # runs p95 0.36-0.66 px; median 0.17-0.21 px (5 runs).  With the feed-forward velocity
    # halved: RMSE 3.36-3.74 (the corners hide it), straight runs p95 4.2-4.6, median 3.0-3.4.
    # Bounds: RMSE 1.5x, p95 2x the worst; median 3x (a third of the broken loop's).
    assert steady_p95 < 1.3, f'p95 on the straight runs {steady_p95:.2f} px'
    assert median < 0.6, f'median {median:.2f} px'
    assert rmse < 4.5, f'RMSE {rmse:.2f} px'
    log = (tmp_path / 'logs' / 'motor_node.log').read_text()
    assert 'Traceback' not in log


def test_launch_command_starts_and_stops_the_graph(tmp_path):
    p = subprocess.run(
        ['risley', 'launch', 'sim', '--params-file', str(CONFIG), '--duration', '4'],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    assert '[sim_node]' in p.stdout and '[tracker_node]' in p.stdout
    left = subprocess.run(
        ['pgrep', '-f', 'lib/risley_sim_node/sim_node'], capture_output=True, text=True
    )
    assert left.stdout.strip() == ''


def test_launch_rejects_unknown_graph_and_missing_file(tmp_path):
    p = subprocess.run(
        ['risley', 'launch', 'moon', '--params-file', str(CONFIG)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert p.returncode == 2 and 'invalid choice' in p.stderr
    p = subprocess.run(
        ['risley', 'launch', 'sim', '--params-file', str(tmp_path / 'none.yaml')],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert p.returncode == 2 and 'does not exist' in p.stderr


@pytest.mark.parametrize(
    'package, node, param, name',
    [
        ('risley_sim_node', 'sim_node', 'sim.camera_rate:=-5.0', 'sim.camera_rate'),
        ('risley_sim_node', 'sim_node', 'target.mode:=zigzag', 'target.mode'),
        ('risley_sim_node', 'sim_node', 'prism.refractive_index:=0.9', 'prism.refractive_index'),
        ('risley_tracker_node', 'tracker_node', 'tracker.mode:=bogus', 'tracker.mode'),
        ('risley_tracker_node', 'tracker_node', 'solver.tolerance:=0.5', 'solver.tolerance'),
    ],
)
def test_bad_parameter_stops_the_node_at_start_naming_it(package, node, param, name):
    p = subprocess.run(
        [executable(package, node), '--ros-args', '--params-file', str(CONFIG), '-p', param],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert p.returncode == 2, p.stdout + p.stderr
    text = p.stdout + p.stderr
    assert name in text and ('must be' in text or 'allowed' in text), text
    assert 'Traceback' not in text


def test_sim_time_graph_runs_on_the_sims_clock(tmp_path, system, solver):
    """
    Check that the graph with sim time runs on the sim's clock.

    With sim.publish_clock and use_sim_time every node stamps with /clock, which runs at
    sim.time_scale simulated seconds per wall second.  A scale below 1 is used here because a
    busy CI machine cannot promise one above.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from risley_msgs.msg import TrackerObservation
    from rosgraph_msgs.msg import Clock

    f, _ = overlay(
        tmp_path, system, solver, extra={'sim': {'publish_clock': True, 'time_scale': 0.5}}
    )
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('clock_probe', context=context)
    ticks, seen = [], []
    node.create_subscription(
        Clock,
        '/clock',
        lambda m: ticks.append((time.monotonic(), m.clock.sec + m.clock.nanosec * 1e-9)),
        10,
    )
    node.create_subscription(TrackerObservation, '/tracker/observation', seen.append, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    graph = Graph('sim', [str(CONFIG), str(f)], parameters=['use_sim_time:=true'], echo=False)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and len(seen) < 60:
            executor.spin_once(timeout_sec=0.05)
            assert not graph.failed(), ''.join(graph.failed()[0].lines)
    finally:
        graph.stop()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    assert len(seen) >= 60, f'{len(seen)} observations'
    (w0, s0), (w1, s1) = ticks[0], ticks[-1]
    assert 0.3 < (s1 - s0) / (w1 - w0) < 0.6  # half speed, not the wall clock
    # Observations carry simulated stamps (the sim's clock starts at 1 s).
    stamps = [o.header.stamp.sec + o.header.stamp.nanosec * 1e-9 for o in seen]
    assert max(stamps) <= s1 + 1e-6 and min(stamps) >= 1.0
    assert np.median([o.error for o in seen[-30:]]) < 1.0


def test_hardware_graph_runs_with_a_folder_camera_and_the_emulated_motors(tmp_path, system):
    """
    Check that the hardware graph runs with a folder camera and the emulated motors.

    The bench graph (camera + motor + tracker) with stand-ins for the hardware: an image folder
    of rendered frames as the camera and the pty emulator as the stages.
    """
    import cv2
    from risley_core.imaging import Renderer

    frames = tmp_path / 'frames'
    frames.mkdir()
    renderer = Renderer(system)
    target = locate(system, (800.0, 430.0), 0.0, 0.0).target_point[:2]  # in view at angles 0, 0
    for i in range(5):
        cv2.imwrite(str(frames / f'{i:03d}.png'), renderer.render(0.0, 0.0, target))
    link = str(tmp_path / 'motor')
    emulator = subprocess.Popen(
        [executable('risley_motor_node', 'motor_emulator'), '--link', link],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert emulator.stdout.readline().strip() == link
        listener = Listener(None)
        graph = Graph(
            'hardware',
            [str(CONFIG)],
            parameters=[
                f'camera.source:={frames}',
                'camera.loop:=true',
                'camera.rate:=10.0',
                f'serial.port:={link}',
            ],
            echo=False,
        )
        try:
            deadline = time.monotonic() + 25
            while time.monotonic() < deadline and (
                len(listener.observations) < 10 or len(listener.joints) < 50
            ):
                assert not graph.failed(), ''.join(graph.failed()[0].lines)
                time.sleep(0.1)
        finally:
            codes = graph.stop()
            listener.close()
    finally:
        emulator.send_signal(2)
        emulator.wait(10)
    obs = listener.observations
    assert len(obs) >= 10, f'{len(obs)} observations'
    # Frames show the marker off centre; the tracker sees it and commands the motors.
    assert all(o.detected for o in obs) and obs[0].error > 20, [
        (o.detected, o.status_text) for o in obs
    ]
    assert len(listener.joints) > 50  # the motor node published the emulator's encoders
    assert all(c in (0, -2, 130) for c in codes.values()), codes


def test_ranging_through_the_graph_finds_an_unknown_distance(tmp_path, system, solver):
    """
    Check that ranging through the graph finds an unknown distance.

    tracker.ranging with the target 1.5 m away while the YAML says 1 m: the estimate on
    /tracker/observation converges to the truth within its stated uncertainty and the one-shot
    adjustments end on the target.
    """
    true_d2 = 1.5
    points = [(0.06 * true_d2, 0.02 * true_d2), (-0.03 * true_d2, 0.07 * true_d2)]
    true_z = system.prisms.plane_separation + true_d2
    start = solver.solve((points[0][0], points[0][1], true_z))
    params = {
        'target': {
            'mode': 'static',
            'waypoints': [c for p in points for c in p],
            'dwell': 5.0,
            'loop': False,
        },
        'errors': {'target_distance': true_d2 - system.target_distance},
        'tracker': {'mode': 'one_shot', 'ranging': True},
        'sim': {'start_delay': 0.5},
        'motor': {'initial_angles_deg': [math.degrees(start.theta1), math.degrees(start.theta2)]},
    }
    f = tmp_path / 'ranging.yaml'
    f.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
    listener = Listener(None)
    graph = Graph('sim', [str(CONFIG), str(f)], echo=False, log_dir=str(tmp_path / 'logs'))
    try:
        listen(graph, listener, 0.5 + 2 * 5.0, 29.5)
    finally:
        graph.stop()
        listener.close()
    last = listener.observations[-1]
    assert last.detected
    # The distance in use is the estimate, close to the truth; the estimate's sigma is honest.
    assert abs(last.target_distance - true_d2) < 0.05, last.target_distance
    assert abs(last.target_distance_estimate - true_d2) < 4 * last.target_distance_sigma + 1e-3
    assert 0.0 < last.target_distance_sigma < 0.05
    # And the last adjustment put the marker on the image centre.
    assert last.error < 1.0, last.error
    # And from the truth: the true target's image at the last frame.
    truth = truth_errors(listener, system, -math.inf, math.inf)  # /sim/target holds the true z
    assert truth[-1] < 1.0, truth[-10:]
