"""
Rigs for the live-parameter effect tests (test_live_parameters.py), in process.

`TrackerRig`: two tracker nodes fed the same frames and joint states in lockstep on
simulated time (use_sim_time, /clock from the probe), so that they do exactly the same
until a parameter is set on one of them (`live`); the other (`control`) shows what the
old value does with the same inputs.  What each publishes (prisms/command,
tracker/observation, tracker/debug_image, /diagnostics) is collected by the probe.

`SimRig`: the sim node with a small, coarse camera (the real camera's field of view at a
tenth of its pixels) and a static marker in view, no sensor noise, so that its frames are
the same frame after frame until a parameter changes them; the marker's centroid is
measured here (`centroid`), not by the product's detector.

Test code only.
"""

from dataclasses import dataclass
import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
import numpy as np
from rclpy.parameter import Parameter
from risley_msgs.msg import PrismCommand, TrackerObservation
from risley_ros.images import numpy_to_image
from risley_ros.topics import joint_state, to_stamp
from risley_tracker_node.tracker_node import TrackerNode
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState

# The tracker's camera: test_parameter_faults.SMALL_CAMERA (64 x 48 px of 6.45 um).
TW, TH = 64, 48
TRACKER_CAMERA = {
    'camera.width': TW,
    'camera.height': TH,
    'camera.principal_point': [(TW - 1) / 2, (TH - 1) / 2],
}
FRAME = 1.0 / 30.0  # [s] between exposures
DELAY = 0.01  # [s] from a frame's exposure to its processing (the node's clock then)
START = 100.0  # [s] simulated time of the first frame
ANGLES = (0.3, 1.2)  # [rad] encoder readings of the fixed stage (the target is reachable)
BACKGROUND = 40  # [DN]
LEVEL = 200  # [DN] the marker: contrast 160, radius 4 px (area 45 px, fill ratio 0.92)
RADIUS = 4.0  # [px]


@dataclass(frozen=True)
class Marker:
    """A disc in a synthetic frame: centre [px], radius [px], level [DN]."""

    u: float
    v: float
    radius: float = RADIUS
    level: int = LEVEL


@dataclass(frozen=True)
class Step:
    """One frame of a scenario: the markers in it and the stages' reported velocities."""

    markers: tuple = ()
    velocity: tuple = (0.0, 0.0)  # [rad/s] in the joint states


@dataclass
class Record:
    """What one node made of one frame: the times, its observation and command (or None)."""

    t: float  # exposure stamp [s]
    now: float  # the node's clock when it processed the frame [s]
    obs: TrackerObservation
    command: PrismCommand | None
    angles: tuple  # the encoder readings it was given [rad]


_GRIDS: dict = {}


def disc_frame(markers, width=TW, height=TH, background=BACKGROUND) -> np.ndarray:
    """Return a mono8 frame with `markers` (discs), anti-aliased by 4 x 4 supersampling."""
    s = 4
    if (width, height) not in _GRIDS:
        ys, xs = np.mgrid[0:height * s, 0:width * s]
        _GRIDS[width, height] = ((xs + 0.5) / s - 0.5, (ys + 0.5) / s - 0.5)
    u, v = _GRIDS[width, height]
    image = np.full(u.shape, float(background))
    for m in markers:
        image[(u - m.u) ** 2 + (v - m.v) ** 2 <= m.radius ** 2] = m.level
    return np.round(image.reshape(height, s, width, s).mean(axis=(1, 3))).astype(np.uint8)


def stamp_of(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def seconds_of(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def same_message(a, b) -> bool:
    """Tell whether two messages are equal, NaN equal to NaN (rosidl's == says NaN != NaN)."""
    if a is None or b is None:
        return a is b
    for name in a.get_fields_and_field_types():
        x, y = getattr(a, name), getattr(b, name)
        if hasattr(x, 'get_fields_and_field_types'):
            if not same_message(x, y):
                return False
        elif isinstance(x, float):
            if not (x == y or (math.isnan(x) and math.isnan(y))):
                return False
        elif x != y:
            return False
    return True


def same_record(a: Record, b: Record) -> bool:
    obs_a, obs_b = TrackerObservation(), TrackerObservation()
    for target, source in ((obs_a, a.obs), (obs_b, b.obs)):
        for name in source.get_fields_and_field_types():
            setattr(target, name, getattr(source, name))
        target.latency = 0.0  # the one figure of wall time in it
    return same_message(obs_a, obs_b) and same_message(a.command, b.command)


class TrackerRig:
    """
    The tracker nodes `live` and `control` in lockstep; see the module docstring.

    `stage`: 'fixed' reports `ANGLES` throughout; 'follow' an ideal stage, at the node's
    last command (as received on its prisms/command) by the next frame.
    """

    NAMES = ('live', 'control')

    def __init__(self, graph, overrides: dict, stage: str = 'fixed'):
        self.graph, self.stage = graph, stage
        params = {**TRACKER_CAMERA, 'use_sim_time': True, **overrides}
        self.nodes, self.commands, self.observations, self.images = {}, {}, {}, {}
        for name in self.NAMES:
            node = TrackerNode(
                context=graph.context,
                namespace=f'/{name}',
                cli_args=['--ros-args', '-r', f'__node:=tracker_{name}'],
                parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
                start_parameter_services=False,
            )
            graph.nodes.append(node)
            graph.executor.add_node(node)
            self.nodes[name] = node
            self.commands[name] = graph.collect(PrismCommand, f'/{name}/prisms/command')
            self.observations[name] = graph.collect(
                TrackerObservation, f'/{name}/tracker/observation'
            )
            self.images[name] = graph.collect(Image, f'/{name}/tracker/debug_image', depth=50)
        self.diagnostics = graph.collect(DiagnosticArray, '/diagnostics')
        self.clock = graph.probe.create_publisher(Clock, '/clock', 10)
        self.records = {name: [] for name in self.NAMES}
        self.t = START - FRAME
        assert graph.spin_until(self._matched, 10.0), 'the probe did not match the trackers'

    def _matched(self) -> bool:
        return self.clock.get_subscription_count() >= len(self.NAMES) and all(
            n.pub_command.get_subscription_count()
            and n.pub_obs.get_subscription_count()
            and (n.debug_image.pub is None or n.debug_image.pub.get_subscription_count())
            for n in self.nodes.values()
        )

    @property
    def live(self):
        return self.nodes['live']

    @property
    def control(self):
        return self.nodes['control']

    def debug_image_matched(self, name: str = 'live') -> bool:
        """Wait until the node's debug image publisher (made when enabled) meets the probe."""
        pub = self.nodes[name].debug_image.pub
        assert pub is not None, f'{name}: no debug image publisher (tracker.debug_image off)'
        return self.graph.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)

    def _set_clock(self, t: float) -> None:
        ns = round(t * 1e9)
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(ns, 10**9)
        self.clock.publish(msg)
        assert self.graph.spin_until(
            lambda: all(n.get_clock().now().nanoseconds == ns for n in self.nodes.values()), 5.0
        ), f'the trackers did not take /clock = {t}'

    def _angles(self, name: str) -> tuple:
        if self.stage == 'follow' and self.commands[name]:
            last = self.commands[name][-1][1]
            return (last.prism1_angle, last.prism2_angle)
        return ANGLES

    def run(self, steps, pace: float = 0.0) -> dict:
        """Feed `steps`, a frame each, to both nodes; return the records of each, per step."""
        made = {name: [] for name in self.NAMES}
        for step in steps:
            self.t += FRAME
            t, now = self.t, self.t + DELAY
            self._set_clock(now)
            image = numpy_to_image(disc_frame(step.markers), 'mono8', to_stamp(t), 'camera')
            for name, node in self.nodes.items():
                angles = self._angles(name)
                for at in (t, now):  # the stage stands or has arrived: the same angles
                    node.on_joints(joint_state(to_stamp(at), angles, step.velocity))
                made[name].append(self._process(name, node, image, t, now, angles))
            if pace:
                self.graph.spin_for(pace)
        for name in self.NAMES:
            self.records[name] += made[name]
        return made

    def _process(self, name, node, image, t, now, angles) -> Record:
        done = node.frames + node.skipped
        obs, commands = self.observations[name], self.commands[name]
        seen_obs, seen_commands = len(obs), len(commands)
        node.on_image(image)  # the subscription's callback; the worker processes it
        assert self.graph.spin_until(lambda: node.frames + node.skipped > done, 5.0)
        assert node.frames > done - node.skipped, node.rejected.last
        # Every processed frame sends a command once there was one (the last one again).
        wanted = seen_commands + (node.tracker.state.last_command is not None)
        assert self.graph.spin_until(
            lambda: len(obs) > seen_obs and len(commands) >= wanted, 5.0
        ), f'{name}: no observation or command for the frame at {t}'
        command = commands[-1][1] if len(commands) > seen_commands else None
        return Record(t, now, obs[-1][1], command, angles)

    def statuses(self, name: str, since: float = 0.0):
        """Return the node's statuses on /diagnostics published at or after `since` (its clock)."""
        wanted = f'tracker_{name}'
        return [
            s for _, array in self.diagnostics if stamp_of(array) >= since
            for s in array.status if s.name == wanted
        ]


# -- the sim --------------------------------------------------------------------------------
# The real camera's field of view (+-15.3 x +-11.7 deg) with a tenth of its pixels, a marker
# of some 9 px; 100 frames a second; no sensor noise: the same frame while nothing changes.
SW, SH = 136, 102
SIM_CAMERA = {
    'camera.width': SW,
    'camera.height': SH,
    'camera.pixel_size': 6.45e-5,
    'camera.principal_point': [(SW - 1) / 2, (SH - 1) / 2],
}
SIM_ANGLES_DEG = (40.0, 100.0)  # the stages at start (off zero: a once-per-turn error shows)
MARKER_PIXEL = (SW / 2 + 30.0, SH / 2 + 15.0)  # [px] where the nominal camera sees the target


def sim_system():
    """Return the nominal system of the sim's camera (its geometry, checked by the specs)."""
    from risley_core.config import check_all, GEOMETRY_SPECS, system_from_parameters

    return system_from_parameters(check_all(GEOMETRY_SPECS, SIM_CAMERA))


def marker_point(pixel=MARKER_PIXEL):
    """(x, y) [m] on the plane that the nominal camera sees at `pixel` at the start."""
    from risley_core.optics import locate

    a1, a2 = (math.radians(a) for a in SIM_ANGLES_DEG)
    p = locate(sim_system(), pixel, a1, a2).target_point
    return float(p[0]), float(p[1])


def sim_base() -> dict:
    x, y = marker_point()
    return {
        **SIM_CAMERA,
        'sim.camera_rate': 100.0,
        'sim.noise_sigma': 0.0,
        'marker.diameter': 0.04,
        'motor.initial_angles_deg': list(SIM_ANGLES_DEG),
        'target.mode': 'static',
        'target.waypoints': [x, y],
    }


class SimRig:
    """
    The sim node and what it publishes (frames, /sim/target, joint states, true prism angles).

    `hold(angles)` commands the stages there (encoder angles), re-sent every 30 ms with fresh
    stamps as the tracker does.
    """

    def __init__(self, graph, overrides: dict):
        from risley_sim_node.sim_node import SimNode

        self.graph = graph
        self.sim = graph.add(SimNode, **{**sim_base(), **overrides})
        self.frames = graph.collect(Image, '/camera/image_raw')
        self.targets = graph.collect(PointStamped, '/sim/target')
        self.joints = graph.collect(JointState, '/prisms/joint_states', depth=1000)
        self.prisms = graph.collect(JointState, '/sim/prism_angles')
        self.commands = graph.probe.create_publisher(PrismCommand, '/prisms/command', 10)
        self.held = None
        graph.probe.create_timer(0.03, self._resend)

    def now(self) -> float:
        return self.sim.get_clock().now().nanoseconds * 1e-9

    def command(self, angles, stamp: float | None = None) -> None:
        msg = PrismCommand()
        msg.header.stamp = to_stamp(self.now() if stamp is None else stamp)
        msg.prism1_angle, msg.prism2_angle = (float(a) for a in angles)
        self.commands.publish(msg)

    def hold(self, angles) -> None:
        self.held = tuple(angles)
        self.command(self.held)

    def _resend(self) -> None:
        if self.held is not None:
            self.command(self.held)

    def wait(self, topic: list, n: int, after: float = -math.inf, timeout: float = 10.0):
        """Return the first `n` messages of `topic` stamped after `after` (waits for them)."""
        def fresh():
            return [m for _, m in topic if stamp_of(m) > after]

        assert self.graph.spin_until(lambda: len(fresh()) >= n, timeout), (
            f'{len(fresh())} of {n} messages in {timeout} s'
        )
        return fresh()[:n]


def centroid(frame: np.ndarray, threshold: float = 130.0):
    """
    Return (u, v) [px], the intensity-weighted mean of the pixels above `threshold`.

    Weighted by the intensity above it, so edge pixels count by how much of the marker they
    hold (the background is 35 +- 20 DN, the marker 230 DN); None if no pixel is above.
    """
    weight = np.clip(frame.astype(np.float64) - threshold, 0.0, None)
    total = weight.sum()
    if total <= 0.0:
        return None
    rows, cols = np.indices(frame.shape)
    return float((weight * cols).sum() / total), float((weight * rows).sum() / total)
