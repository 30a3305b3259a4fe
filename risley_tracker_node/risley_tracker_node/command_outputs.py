"""
Where the tracker's commands go: its own receiver, or a ros2_control controller.

`tracker.command_output` picks one (`OUTPUTS`); each publishes on a relative topic a remap
moves (`ros2 run ... --ros-args -r prism_controller/joint_trajectory:=/arm/joint_trajectory`):

* ``prism_command``: risley_msgs/PrismCommand on ``prisms/command``, for the motor node or the
  sim (angles and feed-forward velocities, stamped with the time they take effect);
* ``joint_trajectory``: trajectory_msgs/JointTrajectory on
  ``prism_controller/joint_trajectory`` for ros2_control's joint_trajectory_controller: the
  header stamped now; the command's straight line (its angles at its effect time, moving at
  its velocities: what the PrismCommand receiver follows) from `CATCH_UP` after now to
  `tracker.trajectory_horizon` h past the effect time, as two points, then one h later at
  rest (h ω / 2 further, a linear slow-down): Jazzy's controller refuses a last point that
  moves (allow_nonzero_velocity_at_trajectory_end is false by default), and interpolates
  from its present state to the first point, so the line starts soon, not at the effect
  time.  Each frame's trajectory replaces the last; when commands stop the stages coast
  for at most the horizon past the effect time and another to rest, and hold;
* ``forward_position``: std_msgs/Float64MultiArray on ``prism_controller/commands`` for a
  forward_command_controller on the position interface: the angles at the effect time (no
  velocity reaches the controller; it holds the last angles when commands stop);
* ``forward_velocity``: the same for the velocity interface: the feed-forward plus
  `tracker.velocity_gain` times the angle error at the effect time (the measured angles
  from the joint states, extrapolated), within `motor.max_velocity_deg`.  A
  forward_command_controller keeps the last velocity when commands stop: the stages spin on.

Joints are named `prisms.joint_names`; angles are encoder angles, as the joint states give
them (the calibrated offsets taken off).
"""

from __future__ import annotations

from collections.abc import Callable
import math

from builtin_interfaces.msg import Duration as DurationMsg
from risley_msgs.msg import PrismCommand
from risley_ros.topics import COMMAND_PUB_QOS, to_stamp
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

__all__ = ['OUTPUTS', 'TOPICS', 'CommandOutput', 'CATCH_UP']

# [s] after its stamp a joint trajectory is on the command's line: the controller blends from
# its present state to the first point over this long (a few of its update periods).
CATCH_UP = 0.005

OUTPUTS = ('prism_command', 'joint_trajectory', 'forward_position', 'forward_velocity')
TOPICS = {
    'prism_command': 'prisms/command',
    'joint_trajectory': 'prism_controller/joint_trajectory',
    'forward_position': 'prism_controller/commands',
    'forward_velocity': 'prism_controller/commands',
}
_TYPES = {
    'prism_command': PrismCommand,
    'joint_trajectory': JointTrajectory,
    'forward_position': Float64MultiArray,
    'forward_velocity': Float64MultiArray,
}


def _duration(seconds: float) -> DurationMsg:
    ns = max(0, int(round(seconds * 1e9)))
    return DurationMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class CommandOutput:
    """
    Publish commands in the form of `kind` (`OUTPUTS`).

    `measured(t)` returns the encoder angles (theta1, theta2) at time t [s] from the joint
    states, or None; only ``forward_velocity`` asks.
    """

    def __init__(
        self,
        node,
        kind: str,
        joint_names,
        horizon: float,
        velocity_gain: float,
        max_velocity: float,
        measured: Callable[[float], tuple[float, float] | None],
    ):
        if kind not in OUTPUTS:
            raise ValueError(f'unknown command output {kind!r} (one of {", ".join(OUTPUTS)})')
        self.kind = kind
        self.topic = TOPICS[kind]
        self.joint_names = list(joint_names)
        self.horizon = horizon
        self.velocity_gain = velocity_gain
        self.max_velocity = max_velocity
        self.measured = measured
        self.pub = node.create_publisher(_TYPES[kind], self.topic, COMMAND_PUB_QOS)

    def publish(self, angles, velocities, effect: float, now: float) -> None:
        """
        Send prisms to encoder `angles` [rad] moving at `velocities` [rad/s] at time `effect`.

        `now` [s] is the node's clock.
        """
        (a1, a2), (w1, w2) = angles, velocities
        if self.kind == 'prism_command':
            msg = PrismCommand()
            msg.header.stamp = to_stamp(effect)  # when it takes effect
            msg.header.frame_id = 'prism'
            msg.prism1_angle, msg.prism2_angle = a1, a2
            msg.prism1_velocity, msg.prism2_velocity = w1, w2
        elif self.kind == 'joint_trajectory':
            msg = JointTrajectory()
            msg.header.stamp = to_stamp(now)  # the trajectory starts now
            msg.joint_names = list(self.joint_names)
            lead = max(effect - now, CATCH_UP)
            h = self.horizon
            back = lead - CATCH_UP  # the line, CATCH_UP after now
            msg.points = [
                JointTrajectoryPoint(
                    positions=[a1 - w1 * back, a2 - w2 * back],
                    velocities=[w1, w2],
                    time_from_start=_duration(CATCH_UP),
                ),
                JointTrajectoryPoint(
                    positions=[a1 + w1 * h, a2 + w2 * h],
                    velocities=[w1, w2],
                    time_from_start=_duration(lead + h),
                ),
                JointTrajectoryPoint(
                    positions=[a1 + 1.5 * w1 * h, a2 + 1.5 * w2 * h],
                    velocities=[0.0, 0.0],
                    time_from_start=_duration(lead + 2.0 * h),
                ),
            ]
        else:
            if self.kind == 'forward_position':
                data = [a1, a2]
            else:
                data = list(self._velocities((a1, a2), (w1, w2), effect))
            msg = Float64MultiArray()
            msg.layout.dim = [MultiArrayDimension(label='joints', size=2, stride=2)]
            msg.data = [float(v) for v in data]
        self.pub.publish(msg)

    def _velocities(self, angles, velocities, effect: float):
        """Feed-forward plus the gain times the angle error at `effect`, within the limit."""
        measured = self.measured(effect)
        for i in range(2):
            w = velocities[i]
            if measured is not None:
                error = math.remainder(angles[i] - measured[i], math.tau)
                w += self.velocity_gain * error
            yield max(-self.max_velocity, min(self.max_velocity, w))
