"""
The graph through the upstream ROS 2 tools: ros2 run, ros2 launch, ros2 topic/param/lifecycle.

They are not wheels; `scripts/test.sh` installs them from `../shared/ros2-tools` when that
is there (`install.sh`, into the venv, never into the project). Without `ros2` on PATH
these tests skip, saying so.
"""

import os
import re
import shutil
import signal
import subprocess
import time

import pytest
from suite import CONFIG, missing

pytestmark = pytest.mark.graph

HOW_TO_GET_THEM = (
    'after `. ./env.sh`, run `../shared/ros2-tools/install.sh` and '
    '`. "$VIRTUAL_ENV/opt/ros2-tools/setup.sh"` (scripts/test.sh does both when '
    '../shared/ros2-tools is there)'
)


@pytest.fixture(autouse=True)
def upstream_ros2_cli():
    """Skip without the upstream `ros2` command, saying how to get it; under CI=true fail."""
    if shutil.which('ros2') is None:
        missing('the upstream ros2 CLI', HOW_TO_GET_THEM)


# The graph as a fresh node discovers it: the ros2 daemon would remember nodes a test has
# just stopped (and outlive the tests).
NO_DAEMON = ('--no-daemon', '--spin-time', '2')


def ros2(*args, timeout=30.0):
    """Run `ros2 ARGS`; return the completed process (stdout and stderr as text)."""
    return subprocess.run(['ros2', *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(autouse=True, scope='module')
def no_daemon_left():
    yield
    ros2('daemon', 'stop')


class Started:
    """A `ros2 run` or `ros2 launch` in its own process group, stopped by SIGINT."""

    def __init__(self, *args):
        self.proc = subprocess.Popen(
            ['ros2', *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True,
        )

    def wait_for(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            assert self.proc.poll() is None, f'exited early: {self.output()}'
            if predicate():
                return
            time.sleep(0.5)
        raise AssertionError(f'{what} within {timeout:.0f} s')

    def interrupt(self, timeout: float = 15.0) -> int:
        """SIGINT as Ctrl-C sends it (to the group); return the exit status."""
        os.killpg(self.proc.pid, signal.SIGINT)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
            raise AssertionError(f'did not stop on SIGINT: {self.output()}') from None

    def output(self) -> str:
        if self.proc.poll() is None:
            return '(still running)'
        return self.proc.stdout.read()

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def until(query, predicate, timeout=10.0):
    """Repeat `query()` until `predicate(result)` (discovery takes a moment); return it."""
    deadline = time.monotonic() + timeout
    while True:
        result = query()
        if predicate(result) or time.monotonic() > deadline:
            return result
        time.sleep(0.5)


def nodes():
    return set(ros2('node', 'list', *NO_DAEMON).stdout.split())


def group_alive(pid: int) -> bool:
    try:
        os.killpg(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize(
    'package, executable, node',
    [
        ('risley_sim_node', 'sim_node', '/sim'),
        ('risley_tracker_node', 'tracker_node', '/tracker'),
        ('risley_camera_node', 'camera_node', '/camera'),
    ],
)
def test_ros2_run_starts_each_node_and_sigint_stops_it(package, executable, node, tmp_path):
    extra = []
    if executable == 'camera_node':
        # No camera here: an image folder, replayed.
        import cv2
        import numpy as np

        cv2.imwrite(str(tmp_path / 'frame.png'), np.full((1024, 1360), 40, np.uint8))
        extra = ['-p', f'camera.source:={tmp_path}', '-p', 'camera.loop:=true']
    run = Started('run', package, executable, '--ros-args', '--params-file', str(CONFIG),
                  *extra)
    try:
        run.wait_for(lambda: node in nodes(), 30.0, f'{node} in ros2 node list')
        assert run.interrupt() in (0, -signal.SIGINT, 130)
    finally:
        run.close()


def test_ros2_launch_sim_tracks_and_the_tools_see_it():
    launch = Started('launch', 'risley_bringup', 'sim.launch.py')
    try:
        launch.wait_for(lambda: {'/sim', '/tracker'} <= nodes(), 30.0, 'both nodes up')
        echo = ros2('topic', 'echo', '--once', '/tracker/observation',
                    'risley_msgs/msg/TrackerObservation', '--field', 'status_text', timeout=30.0)
        assert echo.returncode == 0 and echo.stdout.strip(), echo.stderr
        # Every topic of the graph, once (arrays left out: a frame is 1.4 MB of numbers).
        for topic, wanted in (('/camera/image_raw', 'encoding: mono8'),
                              ('/camera/camera_info', 'distortion_model: plumb_bob'),
                              ('/sim/target', 'frame_id: prism'),
                              ('/prisms/joint_states', 'position:'),
                              ('/prisms/command', 'prism1_velocity:'),
                              ('/diagnostics', 'DiagnosticStatus')):
            echo = ros2('topic', 'echo', '--once', '--no-arr', topic, timeout=30.0)
            got = echo.stdout + echo.stderr
            assert echo.returncode == 0 and wanted in echo.stdout, (topic, got)
        publishers = {'/camera/image_raw': 1, '/camera/camera_info': 1, '/sim/target': 1,
                      '/prisms/joint_states': 1, '/prisms/command': 1,
                      '/tracker/observation': 1, '/diagnostics': 2}  # sim and tracker
        for topic, count in publishers.items():
            info = until(lambda topic=topic: ros2('topic', 'info', topic, *NO_DAEMON),
                         lambda p: p.returncode == 0)
            assert f'Publisher count: {count}' in info.stdout, (topic, info.stdout)
        described = ros2('param', 'describe', '/tracker', 'tracker.mode', *NO_DAEMON)
        assert 'continuous' in described.stdout and 'one_shot' in described.stdout
        got = ros2('param', 'get', '/tracker', 'tracker.estimator', *NO_DAEMON)
        assert 'kalman' in got.stdout, got.stdout
        # Tuning a running graph: taken, or refused with the reason (every value of every
        # parameter: test_live_parameters.py, in process).
        for node, name, value, wanted in (
            ('/tracker', 'tracker.mode', 'one_shot', 'Set parameter successful'),
            ('/tracker', 'tracker.settle_time', '1', 'Set parameter successful'),
            ('/tracker', 'tracker.settle_time', 'abc',
             "parameter 'tracker.settle_time' = 'abc' is not allowed: must be a number in "
             '[0, 60] s'),
            ('/tracker', 'camera.width', '640', 'read-only'),
        ):
            done = ros2('param', 'set', node, name, value, *NO_DAEMON)
            assert wanted in done.stdout + done.stderr, (name, value, done.stdout, done.stderr)
        got = ros2('param', 'get', '/tracker', 'tracker.mode', *NO_DAEMON)
        assert 'one_shot' in got.stdout, got.stdout
        described = ros2('param', 'describe', '/tracker', 'camera.width', *NO_DAEMON)
        assert 'read-only while the node runs' in described.stdout, described.stdout
        code = launch.interrupt()
        assert code in (0, -signal.SIGINT, 130), launch.output()
        time.sleep(1.0)
        assert not group_alive(launch.proc.pid), 'a node outlived ros2 launch'
    finally:
        launch.close()


def test_ros2_lifecycle_drives_the_motor_node_of_the_sim_motor_launch():
    launch = Started('launch', 'risley_bringup', 'sim_motor.launch.py')
    try:
        launch.wait_for(lambda: '/motor' in nodes(), 40.0, '/motor up')
        state = ('lifecycle', 'get', '/motor', *NO_DAEMON)
        launch.wait_for(lambda: ros2(*state).stdout.startswith('active'), 30.0,
                        'the motor node active')
        down = ros2('lifecycle', 'set', '/motor', 'deactivate', *NO_DAEMON)
        assert down.returncode == 0, down.stdout + down.stderr
        state = until(lambda: ros2('lifecycle', 'get', '/motor', *NO_DAEMON),
                      lambda p: p.returncode == 0)
        assert state.stdout.startswith('inactive'), state.stdout + state.stderr
        up = ros2('lifecycle', 'set', '/motor', 'activate', *NO_DAEMON)
        assert up.returncode == 0, up.stdout + up.stderr
        state = until(lambda: ros2('lifecycle', 'get', '/motor', *NO_DAEMON),
                      lambda p: p.returncode == 0)
        assert state.stdout.startswith('active'), state.stdout + state.stderr
        assert launch.interrupt() in (0, -signal.SIGINT, 130), launch.output()
    finally:
        launch.close()


@pytest.mark.graph
def test_ros2_launch_ends_the_graph_when_a_node_it_needs_exits():
    """
    The hardware graph here: no camera, so the camera node exits; the launch ends, saying so.

    The camera node refuses its camera.source (no /dev/video0) with one [FATAL] line and
    code 2 (`node_main`); launch_graph.py's handler names it first and shuts the launch down,
    which stops the motor and tracker nodes with SIGINT (they exit cleanly, 0) and ends
    `ros2 launch` as a shutdown does (0).
    """
    launch = Started('launch', 'risley_bringup', 'hardware.launch.py')
    try:
        code = launch.proc.wait(60.0)
        out = launch.output()
        ended = re.findall(r'\]: (\w+)-\d+ exited \((-?\d+)\): ending the graph', out)
        assert ended and ended[0] == ('camera_node', '2'), out[-3000:]
        assert re.search(r"\[camera_node-\d+\] \[FATAL\] parameter 'camera.source'", out), out
        assert sorted(ended[1:]) == [('motor_node', '0'), ('tracker_node', '0')], ended
        assert code == 0, out[-2000:]
        time.sleep(1.0)
        assert not group_alive(launch.proc.pid), 'a node outlived the launch'
    finally:
        launch.close()


def test_ros2_launch_namespace_moves_nodes_and_topics():
    launch = Started('launch', 'risley_bringup', 'sim.launch.py', 'namespace:=/bench7')
    try:
        launch.wait_for(lambda: {'/bench7/sim', '/bench7/tracker'} <= nodes(), 30.0,
                        'both nodes in /bench7')
        echo = ros2('topic', 'echo', '--once', '/bench7/tracker/observation',
                    'risley_msgs/msg/TrackerObservation', '--field', 'detected', timeout=30.0)
        assert echo.returncode == 0, echo.stderr
        topics = ros2('topic', 'list', *NO_DAEMON).stdout.split()
        assert '/tracker/observation' not in topics, topics
        assert launch.interrupt() in (0, -signal.SIGINT, 130), launch.output()
    finally:
        launch.close()
