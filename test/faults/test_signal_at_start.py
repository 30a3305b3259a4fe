"""
A stop signal while a node is still starting ends it cleanly.

`ros2 launch` (and `risley launch`) stops every node with SIGINT when one exits; a node still
importing rclpy, numpy and OpenCV (about 0.8 s idle, seconds on a busy machine) used to die
of an uncaught KeyboardInterrupt (status -2, a traceback).  The executables enter through
`risley_ros.node_main.entry_point`, which sets the handlers first: status 0 from then on.
Before it, Python itself starts and the console script reads its entry point (about 0.15 s
idle, measured): a signal then is Python's default, the window no node code can close.
"""

import os
import signal
import subprocess
import time

import cv2
import numpy as np
import pytest
from suite import CONFIG, ROOT

pytestmark = pytest.mark.graph

NODES = ('camera', 'tracker', 'motor', 'sim')


def _executable(node: str) -> str:
    package = f'risley_{node}_node'
    return str(ROOT / 'install' / package / 'lib' / package / f'{node}_node')


def _start(node: str, folder) -> subprocess.Popen:
    """Start `node`'s executable with the configuration; the camera reads a frame in `folder`."""
    assert cv2.imwrite(str(folder / 'frame.png'), np.zeros((48, 64), np.uint8))
    # the camera from a folder: the configuration's /dev/video0 is not on a CI machine
    source = ['-p', f'camera.source:={folder}'] if node == 'camera' else []
    return subprocess.Popen(
        [_executable(node), '--ros-args', '--params-file', str(CONFIG), *source],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, 'PYTHONUNBUFFERED': '1'},
    )


@pytest.mark.parametrize('node', NODES)
@pytest.mark.parametrize('after', (0.4, 0.9, 1.6))
def test_sigint_while_starting_exits_0(node, after, tmp_path):
    # [s] after the start: while importing, while constructing, spinning (on this machine)
    proc = _start(node, tmp_path)
    try:
        time.sleep(after)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    code = proc.returncode
    assert code == 0, f'{node}_node, SIGINT {after} s after the start: status {code}\n{out}'
    assert 'Traceback' not in out, out


def _sigint_until_exit(proc) -> str:
    """SIGINT `proc` every 5 ms until it exits (20 s at most); return its output."""
    try:
        deadline = time.monotonic() + 20.0
        while proc.poll() is None and time.monotonic() < deadline:
            proc.send_signal(signal.SIGINT)
            time.sleep(0.005)
        out, _ = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return out


@pytest.mark.parametrize('node', NODES)
def test_sigint_twice_as_ctrl_c_under_launch_sends_it_exits_0(node, tmp_path):
    """
    Ctrl-C under `ros2 launch` reaches a node twice: from the terminal and from launch.

    The first stops the node; SIGINTs keep coming every 5 ms until it has exited, so that one
    falls while Python finalizes (which restores the default handler): still status 0.
    """
    proc = _start(node, tmp_path)
    time.sleep(3.0)  # running
    assert proc.poll() is None, proc.communicate()[0]
    out = _sigint_until_exit(proc)
    assert proc.returncode == 0, f'{node}_node: status {proc.returncode}\n{out}'
    assert 'Traceback' not in out, out


def test_the_motor_emulator_exits_0_on_sigint_twice_too(tmp_path):
    link = tmp_path / 'link'
    proc = subprocess.Popen(
        [str(ROOT / 'install' / 'risley_motor_node' / 'lib' / 'risley_motor_node'
             / 'motor_emulator'), '--link', str(link)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, 'PYTHONUNBUFFERED': '1'},
    )
    try:
        assert proc.stdout.readline().strip() == str(link)  # serving
    except AssertionError:
        proc.kill()
        proc.wait()
        raise
    out = _sigint_until_exit(proc)
    assert proc.returncode == 0, f'motor_emulator: status {proc.returncode}\n{out}'
    assert not link.exists()
