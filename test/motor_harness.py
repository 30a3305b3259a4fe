"""
The motor node in-process beside the pty device emulator.

Shared by the motor-node tests and the fault-injection suite (fixtures `emulator` and `harness`
in conftest).
"""

import math
import os
from pathlib import Path
import select
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from risley_motor_node.motor_node import MotorNode
from risley_msgs.msg import PrismCommand
from sensor_msgs.msg import JointState

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / 'install' / 'risley_motor_node' / 'lib' / 'risley_motor_node'
DOMAIN = int(os.environ.get('ROS_DOMAIN_ID', '41'))
VLIMIT_DEG = 100.0  # node limit, below the emulator's hardware limit of 400 deg/s
VLIMIT = math.radians(VLIMIT_DEG)


def ros_env():
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ.get(
        'ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'
    )
    env['ROS_DOMAIN_ID'] = str(DOMAIN)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def stop(proc, sig=signal.SIGTERM, timeout=10.0):
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode


class Harness:
    """The motor node and a probe node on one executor in a fresh context."""

    def __init__(self, port, **params):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        overrides = [Parameter('serial.port', value=port)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        try:
            self.node = MotorNode(context=self.context, parameter_overrides=overrides)
        except BaseException:
            rclpy.shutdown(context=self.context)
            raise
        self.probe = rclpy.create_node('motor_probe', context=self.context)
        self.states, self.diagnostics = [], []
        self.probe.create_subscription(
            JointState,
            '/prisms/joint_states',
            lambda m: self.states.append((time.monotonic(), m)),
            1000,
        )
        self.probe.create_subscription(
            DiagnosticArray,
            '/diagnostics',
            lambda m: self.diagnostics.append((time.monotonic(), m)),
            100,
        )
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE
        )
        self.commands = self.probe.create_publisher(PrismCommand, '/prisms/command', qos)
        # A resting command is re-sent at 30 Hz with fresh stamps, as the tracker does:
        # the node stops the stages when commands stop (motor.command_timeout).
        self.held = None
        self.probe.create_timer(1 / 30, self._resend)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
            if predicate():
                return True
        return False

    def spin_for(self, seconds):
        self.spin_until(lambda: False, seconds)

    def command(self, a1, a2, v1=0.0, v2=0.0, stamp=None, hold=True):
        """
        Publish a command.

        One without velocity or stamp is held (re-sent) until the next, unless hold is false.
        """
        msg = PrismCommand()
        msg.header.stamp = (stamp or self.node.get_clock().now()).to_msg()
        msg.prism1_angle, msg.prism2_angle = float(a1), float(a2)
        msg.prism1_velocity, msg.prism2_velocity = float(v1), float(v2)
        self.commands.publish(msg)
        self.held = msg if hold and stamp is None and v1 == v2 == 0.0 else None

    def _resend(self):
        if self.held is not None:
            self.held.header.stamp = self.node.get_clock().now().to_msg()
            self.commands.publish(self.held)

    def rejected(self, kind='command'):
        return self.node._rejected.counts.get(f'rejected_{kind}', 0)

    def last(self):
        return self.states[-1][1]

    def states_after(self, t):
        return [m for s, m in self.states if s > t]

    def statuses(self, level=None, since=0.0):
        out = []
        for t, array in self.diagnostics:
            for status in array.status:
                if (
                    t > since
                    and status.name == 'motor'
                    and (level is None or status.level == level)
                ):
                    out.append(status)
        return out

    def close(self):
        self.node.close()
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()
        rclpy.shutdown(context=self.context)


def start_emulator(path, log_path, *args, procs=None):
    """Start the emulator on symlink `path`; return (process, path) once it printed it."""
    log = open(log_path, 'w')
    proc = subprocess.Popen(
        [
            str(BIN / 'motor_emulator'),
            '--link',
            str(path),
            '--duration',
            '120',
            '--max-velocity-deg',
            '400',
            '--max-acceleration-deg',
            '20000',
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=log,
        text=True,
        env=ros_env(),
    )
    if procs is not None:
        procs.append((proc, log))
    ready, _, _ = select.select([proc.stdout], [], [], 20.0)
    assert ready, 'the emulator printed no device path within 20 s'
    line = proc.stdout.readline().strip()
    assert line == str(path) and os.path.islink(line)
    return proc, line
