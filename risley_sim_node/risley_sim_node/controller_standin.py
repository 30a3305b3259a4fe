"""
A stand-in for a ros2_control set-up: its controller's documented part, on simulated stages.

ros2_control is built for apt only, so the suite cannot run the real controller manager; this
node plays what a lab's set-up shows on the graph, as the controllers' documentation (Jazzy)
describes it, so that the tracker's ros2_control outputs are driven end to end:

* ``controller.type: joint_trajectory``: joint_trajectory_controller on
  ``~/joint_trajectory`` (trajectory_msgs/JointTrajectory).  A trajectory names every joint
  it controls (partial goals refused, `allow_partial_joints_goal` false), in any order;
  empty ones are discarded; one whose last point moves is refused
  (`allow_nonzero_velocity_at_trajectory_end` false); times from start must increase; a
  header stamp of 0 starts it on arrival, another at that time.  A new trajectory replaces
  the one running from the present desired state: cubic segments through the points'
  positions and velocities (positions alone: linear), the last point held when it ends.
* ``controller.type: forward_position`` / ``forward_velocity``: forward_command_controller on
  ``~/commands`` (std_msgs/Float64MultiArray, one value per joint, in `prisms.joint_names`
  order): the positions are held, or the velocities kept, until the next command; neither
  controller has a timeout.
* ``controller.type: prism_command``: no ros2_control controller but the motor node's part,
  risley_msgs/PrismCommand on ``prisms/command`` taken as the motor node and the sim take it
  (`risley_core.control.motion.CommandInput`, `motor.command_timeout`): the same stages and
  joint states behind the tracker's own output, to compare the outputs on.
* joint_state_broadcaster: ``/joint_states`` (sensor_msgs/JointState) at `controller.rate`,
  every joint of the "robot" (`controller.extra_joints` first, then the prisms, prism 2
  before prism 1: a subscriber must go by the names).

The stages behind the controller are the sim's (`risley_core.control.motion.Axis`: a servo
within `motor.max_velocity_deg` and `motor.max_acceleration_deg`), following the sampled
reference with its velocity as feed-forward.  A refused message is logged (rate-limited) and
counted on /diagnostics.  What this is not: the real controller's PID, its goal tolerances and
action interface, the controller manager's update loop; docs/actuators/ros2_control.md says
what was run here and what was not.
"""

from __future__ import annotations

import math
import threading

from rclpy.node import Node
from rclpy.qos import QoSProfile
from risley_core.config import (
    COMMAND_TIMEOUT_SPEC,
    JOINT_NAMES_SPEC,
    MAX_ACCELERATION_SPEC,
    MAX_VELOCITY_SPEC,
    ParamSpec,
)
from risley_core.control import advance, Axis, AxisLimits, CommandInput
from risley_msgs.msg import PrismCommand
from risley_ros import diagnostics
from risley_ros.params import declare
from risley_ros.topics import (
    clock_seconds,
    COMMAND_SUB_QOS,
    stamp_seconds,
    to_stamp,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

TYPES = ('joint_trajectory', 'forward_position', 'forward_velocity', 'prism_command')

SPECS = (
    ParamSpec(
        'controller.type',
        'joint_trajectory',
        'the controller played: joint_trajectory (joint_trajectory_controller on '
        '~/joint_trajectory) or forward_position / forward_velocity (forward_command_controller '
        "on ~/commands), or prism_command (the motor node's part, on prisms/command)",
        choices=TYPES,
    ),
    ParamSpec('controller.rate', 200.0, 'update and /joint_states rate', 'Hz', 1.0, 2000.0),
    ParamSpec(
        'controller.extra_joints',
        ['camera_mount'],
        "other joints of the robot on /joint_states (at rest), as a lab's set-up has them",
        fixed_length=False,
    ),
    JOINT_NAMES_SPEC,
    MAX_VELOCITY_SPEC,
    MAX_ACCELERATION_SPEC,
    COMMAND_TIMEOUT_SPEC,
    ParamSpec(
        'motor.initial_angles_deg', [0.0, 0.0], 'stage angles at start', 'deg', -1e6, 1e6
    ),
)


class _Segment:
    """A cubic (Hermite) piece from (t0, p0, v0) to (t1, p1, v1); positions alone: linear."""

    def __init__(self, t0, p0, v0, t1, p1, v1):
        self.t0, self.t1, self.p0, self.p1, self.v0, self.v1 = t0, t1, p0, p1, v0, v1

    def at(self, t: float) -> tuple[float, float]:
        h = self.t1 - self.t0
        s = min(max((t - self.t0) / h, 0.0), 1.0) if h > 0 else 1.0
        p0, p1, m0, m1 = self.p0, self.p1, self.v0 * h, self.v1 * h
        pos = (
            (2 * s**3 - 3 * s**2 + 1) * p0
            + (s**3 - 2 * s**2 + s) * m0
            + (-2 * s**3 + 3 * s**2) * p1
            + (s**3 - s**2) * m1
        )
        vel = (
            ((6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * m0
             + (-6 * s**2 + 6 * s) * p1 + (3 * s**2 - 2 * s) * m1) / h
            if h > 0 else 0.0
        )
        return pos, vel


class ControllerStandIn(Node):
    """See the module doc."""

    def __init__(self, **kwargs):
        super().__init__('prism_controller', **kwargs)
        p = self.p = declare(self, SPECS)
        self.joints = tuple(p['prisms.joint_names'])
        self.kind = p['controller.type']
        limits = AxisLimits(
            math.radians(p['motor.max_velocity_deg']),
            math.radians(p['motor.max_acceleration_deg']),
        )
        start = [math.radians(a) for a in p['motor.initial_angles_deg']]
        self.axes = [Axis(limits, a) for a in start]
        # The reference per joint: position and velocity at time t (the desired state).
        self._reference = [(a, 0.0) for a in start]
        self._segments: list[list[_Segment]] | None = None  # per joint, the running trajectory
        self._hold: list[float] | None = None  # forward_position: the positions held
        # forward_velocity: from (time, positions) on, the velocities kept
        self._spin: tuple[float, list[float], list[float]] | None = None
        self.commands = CommandInput(limits.max_velocity, p['motor.command_timeout'])
        self._lock = threading.Lock()
        self.accepted = 0
        self.diag = diagnostics.Diagnostics(self, hardware_id='ros2_control stand-in')
        self.rejected = diagnostics.Rejections(self)
        if self.kind == 'joint_trajectory':
            self.create_subscription(
                JointTrajectory, '~/joint_trajectory', self.on_trajectory, QoSProfile(depth=10)
            )
        elif self.kind == 'prism_command':
            self.create_subscription(
                PrismCommand, 'prisms/command', self.on_prism_command, COMMAND_SUB_QOS
            )
        else:
            self.create_subscription(
                Float64MultiArray, '~/commands', self.on_commands, QoSProfile(depth=10)
            )
        self.names = list(p['controller.extra_joints']) + [self.joints[1], self.joints[0]]
        self.pub = self.create_publisher(JointState, '/joint_states', QoSProfile(depth=100))
        self.dt = 1.0 / p['controller.rate']
        self._last = None
        self.create_timer(self.dt, self.tick)
        self.get_logger().info(
            f'standing in for ros2_control: {self.kind} on joints {list(self.joints)}'
        )

    def _now(self) -> float:
        return clock_seconds(self)

    # -- the controllers' inputs ------------------------------------------------------
    def on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            segments = self._segments_of(msg)
        except ValueError as exc:
            self.rejected('trajectory', str(exc))
            return
        if segments is None:
            return  # empty: discarded, as the controller does
        with self._lock:
            self._segments = segments
        self.accepted += 1

    def _segments_of(self, msg: JointTrajectory):
        names = list(msg.joint_names)
        if not msg.points:
            return None
        if len(set(names)) != len(names):
            raise ValueError(f'joint names repeat: {names}')
        missing = [j for j in self.joints if j not in names]
        if missing:
            raise ValueError(f'partial goal: no {missing} in {names} (allow_partial_joints_goal)')
        index = [names.index(j) for j in self.joints]
        now = self._now()
        start = stamp_seconds(msg.header.stamp)
        start = now if start == 0.0 else start
        times = []
        for point in msg.points:
            if len(point.positions) != len(names):
                raise ValueError(f'{len(point.positions)} positions for {len(names)} joints')
            if point.velocities and len(point.velocities) != len(names):
                raise ValueError(f'{len(point.velocities)} velocities for {len(names)} joints')
            times.append(start + point.time_from_start.sec + point.time_from_start.nanosec * 1e-9)
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError(f'times from start do not increase: {times}')
        last = msg.points[-1]
        if last.velocities and any(abs(last.velocities[i]) > 0.0 for i in index):
            raise ValueError(
                'the last point moves (velocities '
                f"{[last.velocities[i] for i in index]}): refused, as with Jazzy's default "
                'allow_nonzero_velocity_at_trajectory_end: false'
            )
        if times[-1] < now:
            raise ValueError(f'the trajectory ended {now - times[-1]:.3f} s ago')
        with self._lock:
            state = list(self._reference)
        segments = []
        for k, i in enumerate(index):
            t0, (p0, v0) = now, state[k]
            joint = []
            for point, t1 in zip(msg.points, times):
                p1 = point.positions[i]
                v1 = point.velocities[i] if point.velocities else None
                if v1 is None:  # positions alone: linear
                    v1 = (p1 - p0) / (t1 - t0) if t1 > t0 else 0.0
                    v0 = v1
                if t1 > t0:
                    joint.append(_Segment(t0, p0, v0, t1, p1, v1))
                t0, p0, v0 = t1, p1, v1
            joint.append(_Segment(t0, p0, 0.0, t0, p0, 0.0))  # then hold the last point
            segments.append(joint)
        return segments

    def on_commands(self, msg: Float64MultiArray) -> None:
        data = list(msg.data)
        if len(data) != 2 or not all(math.isfinite(v) for v in data):
            self.rejected('commands', f'{len(data)} values for 2 joints, or not finite: {data}')
            return
        now = self._now()
        with self._lock:
            if self.kind == 'forward_position':
                self._hold = data
            else:
                self._spin = (now, [p for p, _ in self._reference], data)
        self.accepted += 1

    def on_prism_command(self, msg: PrismCommand) -> None:
        try:
            with self._lock:
                self.commands.accept(
                    (msg.prism1_angle, msg.prism2_angle),
                    (msg.prism1_velocity, msg.prism2_velocity),
                    stamp_seconds(msg.header.stamp),
                    self._now(),
                    tuple(a.position for a in self.axes),
                )
        except ValueError as exc:
            self.rejected('command', str(exc))
            return
        self.accepted += 1

    # -- the update loop and joint_state_broadcaster ------------------------------------
    def _targets(self, t: float):
        """Return the reference (position, velocity) per joint at t; None: stop."""
        with self._lock:
            if self.kind == 'prism_command':
                refs = self.commands.references(t)
                return None if refs is None else [ref.at(t) for ref in refs]
            if self._segments is not None:
                out = []
                for joint in self._segments:
                    seg = next((s for s in joint if t <= s.t1), joint[-1])
                    out.append(seg.at(t))
            elif self._hold is not None:
                out = [(p, 0.0) for p in self._hold]
            elif self._spin is not None:
                t0, start, velocities = self._spin
                out = [(p + w * (t - t0), w) for p, w in zip(start, velocities)]
            else:
                out = list(self._reference)
            self._reference = out
            return out

    def tick(self) -> None:
        t = self._now()
        dt = self.dt if self._last is None else min(max(t - self._last, 0.0), 0.1)
        self._last = t
        # The servo integrated in 1 ms steps, as the sim and the emulator integrate theirs.
        advance(self.axes, t - dt, dt, 1e-3, self._targets)
        msg = JointState()
        msg.header.stamp = to_stamp(t)
        msg.name = self.names
        extra = len(self.names) - 2
        a1, a2 = self.axes
        msg.position = [0.0] * extra + [a2.position, a1.position]
        msg.velocity = [0.0] * extra + [a2.velocity, a1.velocity]
        self.pub.publish(msg)
        self.diag.set(
            diagnostics.OK, 'standing in', accepted=self.accepted, **self.rejected.as_values()
        )
