"""
kill -9 of each node of a running graph.

The nodes run as separate processes over DDS, as `risley launch` starts them: the stages stop,
the other nodes live on and say what is missing.

Each case records its figures (suite.record_figure).
"""

import math
import os
import re
import signal
import threading
import time

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from motor_harness import start_emulator, stop
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from risley_core.config import write_parameters
from risley_core.imaging import Renderer
from risley_core.optics import System
from risley_tools.launcher import Graph
from sensor_msgs.msg import JointState
from suite import CONFIG, record_figure

pytestmark = pytest.mark.graph

VMAX = math.radians(150.0)  # config/risley.yaml
AMAX = math.radians(3000.0)
COMMAND_TIMEOUT = 0.25
WATCHDOG = 0.2


class Probe:
    """Joint states and diagnostics of the graph, collected on a thread."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '41')))
        self.node = rclpy.create_node('kill_probe', context=self.context)
        self.states: list = []
        self.diagnostics: list = []
        self.node.create_subscription(
            JointState,
            '/prisms/joint_states',
            lambda m: self.states.append((time.monotonic(), m)),
            500,
        )
        self.node.create_subscription(
            DiagnosticArray,
            '/diagnostics',
            lambda m: self.diagnostics.append((time.monotonic(), m)),
            100,
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def wait(self, condition, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return True
            time.sleep(0.01)
        return False

    def speed(self):
        return max(abs(v) for v in self.states[-1][1].velocity) if self.states else 0.0

    def fast_now(self, threshold, max_age=0.05):
        """Tell whether the newest joint state is at most `max_age` s old and above `threshold`."""
        if not self.states:
            return False
        stamp = self.states[-1][1].header.stamp
        age = time.time() - (stamp.sec + stamp.nanosec * 1e-9)  # wall clock = ROS time here
        return age <= max_age and self.speed() > threshold

    def status(self, name, level, since):
        return [
            s
            for t, a in list(self.diagnostics)
            if t > since
            for s in a.status
            if s.name == name and s.level == level
        ]

    def close(self):
        self._stop.set()
        self._thread.join(2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


_DOMAINS = iter(range(1, 100))


@pytest.fixture
def own_domain(monkeypatch):
    """
    Set ROS_DOMAIN_ID to a ROS domain of this test's own and return it.

    A node killed with -9 leaves its DDS participant (and shared-memory ports) behind until its
    lease ends, which the rest of the run must not meet.
    """
    base = int(os.environ['ROS_DOMAIN_ID'])
    domain = (base + 100 - next(_DOMAINS)) % 101  # another domain than the run's
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    return domain


@pytest.fixture
def probe(own_domain):
    p = Probe()
    yield p
    p.close()


def tracking(probe):
    """Tell whether the tracker reports processed frames."""
    return any(
        s.name == 'tracker' and any(kv.key == 'frames' and kv.value != '0' for kv in s.values)
        for _, a in list(probe.diagnostics)
        for s in a.status
    )


def child(graph, name):
    return next(c for c in graph.children if c.name == name)


def rest_after(probe, killed_at):
    """
    Return when the stages came to rest after `killed_at`, their travel and their speed.

    (time after `killed_at` [s, wall clock = ROS time] at which the stages came to rest for good,
    travel after it [rad], speed at it [rad/s]), from the joint states' own stamps: the probe may
    receive them late on a busy machine.
    """

    def stamp(m):
        return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9

    after = [m for _, m in list(probe.states) if stamp(m) >= killed_at]
    moving = [stamp(m) for m in after if max(abs(v) for v in m.velocity) > 1e-3]
    start = after[0].position
    travel = max(max(abs(m.position[i] - start[i]) for i in range(2)) for m in after)
    return (
        (moving[-1] - killed_at if moving else 0.0),
        travel,
        max(abs(v) for v in after[0].velocity),
    )


def jump_overlay(tmp_path, system: System, solver, extra=None):
    """
    Write the overlay for one_shot tracking of a target that jumps after 3 s; return its path.

    The adjustment turns a prism by 140 deg at full speed (the pair of points that needs the
    longest move).
    """
    a, b = (0.03, 0.0), (0.0, 0.15)
    s = solver.solve((a[0], a[1], system.target_plane_z))
    overlay = tmp_path / 'overlay.yaml'
    write_parameters(
        overlay,
        {
            'tracker.mode': 'one_shot',
            'target.mode': 'static',
            'target.waypoints': [*a, *b],
            'target.dwell': 3.0,
            'target.loop': False,
            'motor.initial_angles_deg': [math.degrees(s.theta1), math.degrees(s.theta2)],
            **(extra or {}),
        },
    )
    return overlay


def test_kill_tracker_mid_move_the_motor_node_stops_the_stages(tmp_path, probe, system, solver):
    overlay = jump_overlay(tmp_path, system, solver)
    with Graph(
        'sim-motor', [str(CONFIG), str(overlay)], echo=False, log_dir=str(tmp_path / 'logs')
    ) as graph:
        # Killed while the stages are fast now, not on a late-delivered state (busy machine).
        assert probe.wait(lambda: probe.fast_now(0.8 * VMAX), 30.0), 'the stages never moved fast'
        t_kill, killed_at = time.monotonic(), time.time()
        os.kill(child(graph, 'tracker_node').process.pid, signal.SIGKILL)
        assert probe.wait(lambda: time.monotonic() - t_kill > 2.0 and probe.speed() < 1e-3, 5.0)
        rest, travel, speed = rest_after(probe, killed_at)
        warned = probe.wait(
            lambda: any(
                'no fresh /prisms/command' in s.message
                for s in probe.status('motor', DiagnosticStatus.WARN, t_kill)
            ),
            3.0,
        )
        alive = [c.name for c in graph.children if c.process.poll() is None]
    record_figure(
        'kill_tracker_mid_move',
        speed_at_kill=speed,
        time_to_rest_s=rest,
        travel_after_kill_rad=travel,
        survivors=len(alive),
    )
    assert speed > 0.5 * VMAX  # it was killed mid-move
    # The last command came at most a frame (and its latency) before the kill; then the
    # command timeout, braking, and a joint-state period.
    assert rest < COMMAND_TIMEOUT + 0.1 + VMAX / AMAX + 0.1
    assert travel < VMAX * (COMMAND_TIMEOUT + 0.2)  # not the rest of the 140 deg move
    assert warned and set(alive) == {'motor_emulator', 'motor_node', 'sim_node'}


def emulator_time(line):
    return float(re.search(r'\[motor_emulator\] \[([0-9.]+)\]', line).group(1))


def test_kill_motor_node_mid_move_the_device_watchdog_stops_the_stages(
    tmp_path, probe, system, solver
):
    overlay = jump_overlay(tmp_path, system, solver)
    with Graph(
        'sim-motor', [str(CONFIG), str(overlay)], echo=False, log_dir=str(tmp_path / 'logs')
    ) as graph:
        # Killed while the stages are fast now, not on a late-delivered state (busy machine).
        assert probe.wait(lambda: probe.fast_now(0.8 * VMAX), 30.0), 'the stages never moved fast'
        t_kill = time.monotonic()
        os.kill(child(graph, 'motor_node').process.pid, signal.SIGKILL)
        emulator = child(graph, 'motor_emulator')

        def event(text):
            return next(
                (
                    emulator_time(line)
                    for line in list(emulator.lines)
                    if text in line and emulator_time(line) > t_kill
                ),
                None,
            )

        assert probe.wait(lambda: event('stages at rest'), 3.0), ''.join(emulator.lines[-5:])
        tripped, rest = event('watchdog tripped'), event('stages at rest')
        # The tracker notices the joint states are gone (after 2 s, checked every second).
        assert probe.wait(
            lambda: any(
                'no joint states' in s.message
                for s in probe.status('tracker', DiagnosticStatus.WARN, t_kill)
            ),
            5.0,
        )
        alive = [c.name for c in graph.children if c.process.poll() is None]
    record_figure(
        'kill_motor_node_mid_move',
        watchdog_trip_after_kill_s=tripped - t_kill,
        at_rest_after_kill_s=rest - t_kill,
        survivors=len(alive),
    )
    assert tripped - t_kill < WATCHDOG + 0.1 and rest - t_kill < WATCHDOG + VMAX / AMAX + 0.15
    assert set(alive) == {'motor_emulator', 'sim_node', 'tracker_node'}


def test_kill_sim_the_tracker_lives_and_says_so(tmp_path, probe):
    with Graph('sim', [str(CONFIG)], echo=False, log_dir=str(tmp_path / 'logs')) as graph:
        assert probe.wait(lambda: tracking(probe), 30.0), 'the tracker processed no frames'
        t_kill = time.monotonic()
        os.kill(child(graph, 'sim_node').process.pid, signal.SIGKILL)
        assert probe.wait(
            lambda: any(
                'no frames' in s.message
                for s in probe.status('tracker', DiagnosticStatus.WARN, t_kill)
            ),
            5.0,
        )
        said = (
            min(
                t
                for t, a in probe.diagnostics
                if t > t_kill
                for s in a.status
                if s.name == 'tracker' and 'no frames' in s.message
            )
            - t_kill
        )
        alive = [c.name for c in graph.children if c.process.poll() is None]
    record_figure('kill_sim', tracker_reports_no_frames_after_s=said, survivors=len(alive))
    assert alive == ['tracker_node']
    # Frames missing for 2 s, checked once a second (tracker_node._watch_inputs), published
    # with the next /diagnostics, once a second: 2-4 s.  Measured 3.00 s in four runs on a
    # loaded machine, 3.99 s in one.
    assert 2.0 <= said < 2.0 + 1.0 + 1.0 + 0.5, said


def test_kill_camera_in_the_hardware_graph_stops_the_stages(tmp_path, probe, system):
    frames = tmp_path / 'frames'
    frames.mkdir()
    renderer = Renderer(system)
    for i in range(3):  # a marker off centre: the tracker keeps commanding towards it
        cv2.imwrite(
            str(frames / f'{i:03d}.png'), renderer.render(0.3, 2.0, (0.05 + 0.002 * i, 0.04))
        )
    link = tmp_path / 'stage'
    emu, _ = start_emulator(link, tmp_path / 'emulator.log')
    overlay = tmp_path / 'overlay.yaml'
    write_parameters(
        overlay,
        {
            'camera.source': str(frames),
            'camera.loop': True,
            'camera.rate': 30.0,
            'serial.port': str(link),
        },
    )
    try:
        with Graph(
            'hardware', [str(CONFIG), str(overlay)], echo=False, log_dir=str(tmp_path / 'logs')
        ) as graph:
            assert probe.wait(lambda: probe.speed() > 0.1, 30.0), 'the stages never moved'
            t_kill, killed_at = time.monotonic(), time.time()
            os.kill(child(graph, 'camera_node').process.pid, signal.SIGKILL)
            assert probe.wait(
                lambda: time.monotonic() - t_kill > 1.5 and probe.speed() < 1e-3, 5.0
            )
            rest, travel, speed = rest_after(probe, killed_at)
            with open(tmp_path / 'joint_states_after_kill.txt', 'w') as f:  # for a failing run
                for t, m in list(probe.states):
                    stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 - killed_at
                    if stamp > -0.5:
                        f.write(
                            f'{stamp:.4f} {t - t_kill:.4f} {list(m.position)} {list(m.velocity)}\n'
                        )
            assert probe.wait(
                lambda: any(
                    'no frames' in s.message
                    for s in probe.status('tracker', DiagnosticStatus.WARN, t_kill)
                ),
                5.0,
            )
            alive = [c.name for c in graph.children if c.process.poll() is None]
    finally:
        stop(emu)
    record_figure(
        'kill_camera',
        speed_at_kill=speed,
        time_to_rest_s=rest,
        travel_after_kill_rad=travel,
        survivors=len(alive),
    )
    # Measured 0.45-0.52 s in four runs on a loaded machine; bound twice the slowest.  Once, in
    # an earlier full-suite run, 1.17 s, not explained (the joint states are dumped to
    # joint_states_after_kill.txt for such a run).  The exact bound of the command timeout is
    # asserted with the tracker killed, above.
    assert rest < 1.05, rest
    assert set(alive) == {'motor_node', 'tracker_node'}
