"""
risley sim node: the camera and the prism motors, simulated.

Renders the target plane through the prism pair at the current prism angles
(`risley_core.imaging.render`), moves the target (`risley_core.control.targets`), simulates both
rotation stages (`risley_core.control.motion`, the same law as the serial device) or leaves
them to the motor node, and can drive /clock so the graph runs on simulated time.

The simulated bench is the nominal geometry of the parameter file plus the errors
under `errors.*`, which the tracker is not told of.

Topics: /camera/image_raw, /camera/camera_info (out); /prisms/joint_states (out when
it simulates the motors, in otherwise); /prisms/command (in); /sim/target (out, the
true target in the prism frame); /clock (out with sim.publish_clock); /diagnostics.
The names are node-relative (but /clock and /diagnostics): as written without a namespace,
moved by one (`-r __ns:=/bench2`).
"""

from __future__ import annotations

from collections import deque
import math
import threading
import time

from geometry_msgs.msg import PointStamped
import numpy as np
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from risley_core.config import ParameterError
from risley_core.control import (
    advance,
    AngleHistory,
    Axis,
    AxisLimits,
    Backlash,
    backlash_from_parameters,
    CommandInput,
    Encoder,
    encoders_from_parameters,
)
from risley_core.imaging import (
    exposure_window,
    Renderer,
    RenderSettings,
    SensorWindow,
)
from risley_core.optics import perturbed_from_parameters
from risley_msgs.msg import PrismCommand
from risley_ros import diagnostics
from risley_ros.images import numpy_to_image
from risley_ros.node_main import run
from risley_ros.params import declare, declare_system, serve_changes
from risley_ros.topics import (
    camera_info_from,
    clock_seconds,
    COMMAND_SUB_QOS,
    fresh_stamp,
    joint_state,
    JOINT_STATE_PUB_QOS,
    JOINT_STATE_SUB_QOS,
    read_joint_state,
    stamp_seconds,
    to_stamp,
)
from risley_sim_node.parameters import SPECS, target_path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState

# With the motor node: exposures waiting at most; an older one is read out at once (in the
# stage timer) or not taken (the render thread behind).
MAX_EXPOSED = 3


class SimNode(Node):

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        self.nominal = nominal = declare_system(self)
        p = self.p = declare(self, SPECS)
        self.true = self._true_system(p)
        self.path = target_path(p)
        self.joint_names = tuple(p['prisms.joint_names'])
        self.window = self._window_of(p)
        self._window_change = None  # (window, when its frames start [s]) of a new camera.roi
        self.frames_reconfiguring = 0  # frames not taken while the camera switched its window
        # With the motor node a frame is rendered when its joint states have come (a camera
        # exposes at once; only the simulation needs the angles): the ticks they fell due at,
        # each rendered in turn (by the camera thread, or by the tick and on_joints).
        self._exposed: deque[float] = deque()
        self.frames_without_joint_states = 0
        # rendered with the angles extrapolated past the newest joint state (<= 0.01 s)
        self.frames_extrapolated = 0
        self.frames_before_joint_states = 0  # frames due before the motor node's first one
        self.renderer = self._renderer()
        self._rng = np.random.default_rng(p['sim.seed'] + 7)
        limits = self._limits()
        start = [math.radians(a) for a in p['motor.initial_angles_deg']]
        self.encoders = self._encoders(p)
        # The stages: motors the servo drives on its encoder, prisms behind the gears' play.
        self.axes = [Axis(limits, a) for a in start]
        self.prisms = [Backlash(w, a) for w, a in zip(self._backlash(p), start)]
        self.history = AngleHistory(horizon=0.5)  # the true prism angles, for the exposure
        self.play = AngleHistory()  # with the motor node: prism minus motor angle
        self.commands = CommandInput(limits.max_velocity, p['motor.command_timeout'])
        self._lock = threading.Lock()
        self.measured = AngleHistory()  # encoder angles from the motor node, when it drives them

        # Reliable, keep last 100 (3 s at 30 Hz), as the tracker's observations: the truth of a
        # frame is what it is scored by, and a recorder starved for a moment by a busy CPU lost
        # some with 10 (each message is small; the image keeps 2).
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_image = self.create_publisher(Image, 'camera/image_raw', QoSProfile(depth=2))
        self.pub_info = self.create_publisher(CameraInfo, 'camera/camera_info', reliable)
        self.pub_target = self.create_publisher(PointStamped, 'sim/target', reliable)
        # The true prism angles at each frame's stamp: with encoder errors or backlash the
        # joint states are not the truth, and the scoring must not take them for it.
        self.pub_prisms = self.create_publisher(JointState, 'sim/prism_angles', reliable)
        self.pub_clock = (
            self.create_publisher(Clock, '/clock', QoSProfile(depth=10))
            if p['sim.publish_clock']
            else None
        )
        if p['sim.simulate_motors']:
            self.pub_joints = self.create_publisher(
                JointState, 'prisms/joint_states', JOINT_STATE_PUB_QOS
            )
            self.create_subscription(
                PrismCommand, 'prisms/command', self.on_command, COMMAND_SUB_QOS
            )
        else:
            self.create_subscription(
                JointState, 'prisms/joint_states', self.on_joints, JOINT_STATE_SUB_QOS
            )
        self.diag = diagnostics.Diagnostics(self, hardware_id='risley simulator')
        self.rejected = diagnostics.Rejections(self)
        self.log = diagnostics.ThrottledLog(self.get_logger(), period=2.0)
        # What a calibrated camera would publish, with the window it renders.
        self.info = camera_info_from(nominal.camera, 'camera', self.window)
        self.dt = 1.0 / p['sim.motor_rate']
        self.frame_period = 1.0 / p['sim.camera_rate']
        self.sim_time = 1.0 if self.pub_clock else None  # simulated clock [s]
        self.t_prev = None
        self.t_start = None
        self.next_frame = None
        self.frames = 0
        # With sim.render_thread the frames are rendered beside the stages, in their own
        # thread (numpy and OpenCV release the GIL): the stages and their joint states keep
        # their rate whatever a frame costs.  Each frame is read out at a tick, at the stages'
        # state then; one due while the last is still rendering is taken at the newest tick
        # when that is done (as a camera exposes the next frame during the readout), the
        # camera-rate slots so lost counted.  On by default since the nodes spin in the
        # EventsExecutor: beside the SingleThreadedExecutor's Python wait loop the GIL's
        # hand-offs made each frame some 6 ms later at 30 Hz (docs/results.md).  On the sim's
        # own clock the clock waits for each frame (the tick renders it).
        self.frames_skipped = 0
        self._job = None  # (t, prism angles) of the tick whose frame the camera thread takes
        self._rendering = False
        self._waiting = None  # the newest tick a frame fell due at while one was rendering
        self._jobs = threading.Condition()
        self._joints_came = threading.Condition()  # the camera thread waits on it (motor node)
        self._stop = threading.Event()
        self._camera_thread = None
        if p['sim.render_thread'] and not self.pub_clock:
            self._camera_thread = threading.Thread(
                target=self._camera_loop, name='sim_camera', daemon=True
            )
            self._camera_thread.start()
        if self.pub_clock:
            # The sim is the clock: its own ticks run on the steady wall clock, even when
            # use_sim_time is set for every node of the graph.
            self.timer = self.create_timer(
                self.dt / p['sim.time_scale'],
                self.tick,
                clock=RosClock(clock_type=ClockType.STEADY_TIME),
            )
        else:
            self.timer = self.create_timer(self.dt, self.tick)
        serve_changes(self, SPECS, p, self._apply, self._check)
        self.get_logger().info(
            f'simulating {nominal.camera.width}x{nominal.camera.height} px '
            f'at {p["sim.camera_rate"]:g} Hz, '
            f'motors {"simulated" if p["sim.simulate_motors"] else "from the motor node"}, '
            f'target {p["target.mode"]}'
        )

    def _true_system(self, p: dict):
        try:
            return perturbed_from_parameters(self.nominal, p)
        except ValueError as exc:  # the errors make an impossible geometry
            raise ParameterError(f'errors.*: {exc}') from None

    def _window_of(self, p: dict) -> SensorWindow:
        sensor = (self.nominal.camera.width, self.nominal.camera.height)
        try:
            return SensorWindow.from_parameters(p['camera.roi'], p['camera.binning'], sensor)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None

    def _renderer(self, window: SensorWindow | None = None) -> Renderer:
        p = self.p
        return Renderer(
            self.true,
            RenderSettings(
                marker_diameter=p['marker.diameter'],
                noise_sigma=p['sim.noise_sigma'],
                seed=p['sim.seed'],
            ),
            self.window if window is None else window,
        )

    @staticmethod
    def _encoders(p: dict) -> list[Encoder]:
        return encoders_from_parameters(p, p['motor.encoder_counts'])

    @staticmethod
    def _backlash(p: dict) -> list[float]:
        return backlash_from_parameters(p)

    def _limits(self) -> AxisLimits:
        return AxisLimits(
            math.radians(self.p['motor.max_velocity_deg']),
            math.radians(self.p['motor.max_acceleration_deg']),
        )

    def _check(self, p: dict) -> None:
        """Refuse values that make no path or an impossible bench (ParameterError)."""
        target_path(p)
        self._true_system(p)
        self._window_of(p)
        period = 1.0 / p['sim.camera_rate']
        if p['sim.exposure_time'] > period:
            raise ParameterError(
                f"parameter 'sim.exposure_time' = {p['sim.exposure_time']!r} is not allowed: "
                f'must be <= the frame period 1 / sim.camera_rate = {period:g} s'
            )

    def _apply(self, changes: dict) -> None:
        """
        Take parameter values set while running (`serve_changes`).

        A new target path starts from its beginning now; new errors rebuild the simulated
        bench and its renderer (some 50 ms at 1360 x 1024: a frame may come late once).
        """
        p = self.p
        with self._lock:
            if any(name.startswith('target.') for name in changes):
                self.path = target_path(p)
                if self.t_start is not None:
                    self.t_start = self.now() - p['sim.start_delay']
            if 'camera.roi' in changes:
                # As a camera stops, takes the new window and starts again: no frames meanwhile.
                self._window_change = (self._window_of(p), self.now() + p['sim.roi_switch_time'])
            if any(name.startswith('errors.') or name == 'sim.noise_sigma' for name in changes):
                self.true = self._true_system(p)
                self.renderer = self._renderer()
                self.encoders = self._encoders(p)
                for prism, width in zip(self.prisms, self._backlash(p)):
                    prism.width = width  # the prism keeps its angle, inside the new play or not
            limits = self._limits()
            for axis in self.axes:
                axis.limits = limits
            self.commands.max_velocity = limits.max_velocity
            self.commands.command_timeout = p['motor.command_timeout']

    def now(self) -> float:
        if self.sim_time is not None:
            return self.sim_time
        return clock_seconds(self)

    def on_command(self, msg: PrismCommand) -> None:
        try:
            stamp = stamp_seconds(msg.header.stamp)
            with self._lock:
                # Commands are in encoder angles (the stages turn the true ones), unwrapped
                # against the readings as the motor node does: 2 pi k away is no full turn.
                readings = tuple(e.read(a.position) for e, a in zip(self.encoders, self.axes))
                clamped = self.commands.accept(
                    (msg.prism1_angle, msg.prism2_angle),
                    (msg.prism1_velocity, msg.prism2_velocity),
                    stamp,
                    self.now(),
                    readings,
                )
        except ValueError as exc:  # a malformed stamp, or motion.CommandRejectedError
            self.rejected('command', str(exc))
            return
        if stamp == 0.0:
            self.rejected.note(
                'unstamped_commands',
                '/prisms/command stamped 0 (never set): taken as stamped on arrival',
            )
        if clamped:
            self.rejected.note(
                'clamped_commands',
                f'feed-forward ({msg.prism1_velocity:g}, '
                f'{msg.prism2_velocity:g}) rad/s clamped to motor.max_velocity_deg',
            )

    def on_joints(self, msg: JointState) -> None:
        try:
            stamp = fresh_stamp(msg.header.stamp, self.now())
            angles = read_joint_state(msg, self.joint_names)[:2]
        except ValueError as exc:
            self.rejected('joint_state', str(exc))
            return
        with self._lock:
            if self.measured.add(stamp, *angles) != 'out_of_order':
                # The readings are the motors'; the prisms lag them by the gears' play.
                motors = [e.motor_angle(a) for e, a in zip(self.encoders, angles)]
                play = [b.update(m) - m for b, m in zip(self.prisms, motors)]
                self.play.add(stamp, *play)
        if self._camera_thread is not None:
            with self._joints_came:
                self._joints_came.notify()
        elif self._exposed:
            self._take_exposed(self.now())

    def _exposure_end(self, t: float) -> float:
        return t - self.p['sim.exposure_delay']

    def _joint_states_cover(self, end: float) -> bool:
        """Return True when the joint states reach `end`, or none came yet (no wait for them)."""
        with self._lock:
            newest = self.measured.newest
        return newest is None or newest >= end

    def _take_exposed(self, now: float) -> None:
        """
        Render the frames exposed at the ticks `_exposed`, in order, as joint states cover them.

        Or once one has waited sim.joint_state_wait (then extrapolated, or not rendered).
        """
        while self._exposed:
            t = self._exposed[0]
            if not (
                self._joint_states_cover(self._exposure_end(t))
                or now - t >= self.p['sim.joint_state_wait']
            ):
                return
            self._exposed.popleft()
            self._take_frame(t, None)

    def _servo_targets(self, t: float):
        """
        Return the motors' targets at t, or None: stop.

        The servo closes its loop on the encoder: the commanded reading, turned into the motor
        angle that reads it (`drive.Encoder.servo_target`).
        """
        refs = self.commands.references(t)
        if refs is None:  # no fresh command: decelerate to rest
            return None
        targets = []
        for ref, enc, axis in zip(refs, self.encoders, self.axes):
            angle, velocity = ref.at(t)
            targets.append((enc.servo_target(angle, axis.position), velocity))
        return targets

    def _move_prisms(self, t: float) -> None:
        """Move the prisms behind the motors (backlash) at the end of a servo substep."""
        p1, p2 = (b.update(a.position) for b, a in zip(self.prisms, self.axes))
        self.history.add(t, p1, p2, self.axes[0].velocity, self.axes[1].velocity)

    def _prism_angles_measured(self, t: float):
        """With the motor node: the true prism angles at t from its readings, or None."""
        measured = self.measured.at(t, max_extrapolation=0.01)
        if measured is None:
            return None
        play = self.play.at(t, max_extrapolation=0.01) or (0.0, 0.0)
        return [e.motor_angle(a) + d for e, a, d in zip(self.encoders, measured[:2], play[:2])]

    def tick(self) -> None:
        if self.sim_time is not None:
            self.sim_time += self.dt
            clock = Clock()
            clock.clock = to_stamp(self.sim_time)
            self.pub_clock.publish(clock)
        t = self.now()
        if self.t_prev is None:
            self.t_prev, self.t_start, self.next_frame = t, t, t
        dt, self.t_prev = t - self.t_prev, t
        with self._lock:
            if self.p['sim.simulate_motors'] and dt > 0.0:
                advance(self.axes, t - dt, dt, 1e-3, self._servo_targets, self._move_prisms)
            angles = [b.position for b in self.prisms]  # true prism angles
            velocities = [a.velocity for a in self.axes]
            enc = [e.read(a.position) for e, a in zip(self.encoders, self.axes)]
        if self.p['sim.simulate_motors']:
            self.pub_joints.publish(joint_state(to_stamp(t), enc, velocities, self.joint_names))
        if self._camera_thread is None:
            if self.p['sim.simulate_motors']:
                if self._frame_due(t):
                    self._take_frame(t, angles)
                return
            if self._frame_due(t):
                oldest = self._expose(t)
                if oldest is not None:  # waited while MAX_EXPOSED frames fell due: now
                    self._take_frame(oldest, None)
            self._take_exposed(t)
            return
        if not self.p['sim.simulate_motors']:
            if self._frame_due(t):  # each exposure waits its turn, and its joint states
                with self._jobs:
                    if self._expose(t) is not None:  # the camera thread is behind
                        self.frames_skipped += 1
                        self.log.warning(
                            'renderer_behind',
                            f'a frame of sim.camera_rate = {self.p["sim.camera_rate"]:g} Hz '
                            f'not taken: {MAX_EXPOSED} exposures waited for the renderer',
                        )
                    self._jobs.notify()
            return
        with self._jobs:  # the camera thread renders: a frame due meanwhile waits for it
            if t + 1e-9 < self.next_frame:
                return
            if self._job is None and not self._rendering:
                self._frame_due(t)
                self._job = (t, angles)
                self._jobs.notify()
            else:
                self._waiting = (t, angles)  # the newest tick a frame is due at

    def _expose(self, t: float) -> float | None:
        """Queue the exposure of the tick at t; return the oldest if more than MAX_EXPOSED wait."""
        self._exposed.append(t)
        return self._exposed.popleft() if len(self._exposed) > MAX_EXPOSED else None

    def _frame_due(self, t: float) -> bool:
        """Return True when a frame is due by the tick at t (the slots passed are counted)."""
        if t + 1e-9 < self.next_frame:
            return False
        late = math.ceil((t - self.next_frame) / self.frame_period)
        self.next_frame += self.frame_period * max(1, late)
        if late > 1:
            self.frames_skipped += late - 1
            self.log.warning(
                'frames_not_taken',
                f'{late - 1} frame(s) of sim.camera_rate = {self.p["sim.camera_rate"]:g} Hz not '
                f'taken: the last one was still rendering ({self.frames_skipped} in all)',
            )
        return True

    def _take_frame(self, t: float, angles) -> None:
        """Expose, render and publish the frame read out at the tick at t (prisms at `angles`)."""
        if self._window_change is not None and not self._switch_window(t):
            return
        end = t  # the exposure is over: the frame is read out now
        if not self.p['sim.simulate_motors']:
            # The angles the motor node's joint states report for the exposure: waited for
            # (`_take_exposed`, or here in the camera thread), else extrapolated 0.01 s at most.
            end = self._exposure_end(t)
            if self._camera_thread is not None:
                deadline = time.monotonic() + self.p['sim.joint_state_wait']
                with self._joints_came:
                    while not self._joint_states_cover(end) and not self._stop.is_set():
                        remaining = deadline - time.monotonic()
                        if remaining <= 0.0:
                            break
                        self._joints_came.wait(remaining)
            with self._lock:
                angles = self._prism_angles_measured(end)
                newest = self.measured.newest
                first = newest is None
            if angles is None and first:  # the motor node is not streaming yet: no fault
                self.frames_before_joint_states += 1
                self.log.info_once(
                    'before_joint_states',
                    'no joint states from the motor node yet: frames from its first one on',
                )
                return
            if angles is None:
                self.frames_without_joint_states += 1
                self.log.warning(
                    'without_joint_states',
                    f'no joint states from the motor node within 0.01 s of a frame '
                    f'({self.frames_without_joint_states} in all): frame not rendered',
                )
                return
            if newest < end:  # read out before a joint state covered its exposure
                self.frames_extrapolated += 1
        window = exposure_window(end, self.p['sim.exposure_time'], self.p['sim.stamp_at'])
        stamp = to_stamp(window[2])
        # The truth goes out with each frame, under the frame's stamp: the target then.
        x, y = self._target_at(window[2])
        point = PointStamped()
        point.header.stamp, point.header.frame_id = stamp, 'prism'
        point.point.x, point.point.y, point.point.z = x, y, self.true.target_plane_z
        self.pub_target.publish(point)
        truth = angles if window[0] == window[1] else self._pose(window[2], angles)[:2]
        self.pub_prisms.publish(joint_state(stamp, list(truth), [0.0, 0.0]))
        if window[0] == window[1]:  # instantaneous

            def draw(shift):
                return self.renderer.render(angles[0], angles[1], (x, y), marker_shift_px=shift)
        else:

            def draw(shift):
                return self.renderer.render_exposure(
                    lambda tau: self._pose(tau, angles), window[0], window[1], shift
                )
        self.render(stamp, draw)

    def _switch_window(self, t: float) -> bool:
        """Return True once a new camera.roi is in place (False: still switching; counted)."""
        with self._lock:
            window, ready_at = self._window_change
        if t < ready_at:
            self.frames_reconfiguring += 1
            return False
        renderer = self._renderer(window)  # beside the stages; a frame comes late once
        with self._lock:
            if self._window_change is not None and self._window_change[0] == window:
                self._window_change = None
            self.window, self.renderer = window, renderer
            self.info = camera_info_from(self.nominal.camera, 'camera', window)
        self.get_logger().info(f'camera.roi: now {window.x}, {window.y}, {window.width} x '
                               f'{window.height}')
        return True

    def _camera_loop(self) -> None:
        """Render the frames the ticks hand over, one at a time."""
        while not self._stop.is_set():
            with self._jobs:
                while self._job is None and not self._exposed and not self._stop.is_set():
                    self._jobs.wait(0.2)
                if self._exposed:  # with the motor node: in order
                    job = (self._exposed.popleft(), None)
                else:
                    job, self._job = self._job, None
                self._rendering = job is not None
            if job is None:
                continue
            try:
                self._take_frame(*job)
            except Exception as exc:  # noqa: BLE001 - one bad frame must not stop the camera
                self.log.error('frame_failed', f'frame failed: {type(exc).__name__}: {exc}')
            finally:
                with self._jobs:
                    self._rendering = False
                    if self._waiting is not None:  # due meanwhile: read out at its tick now
                        self._job, self._waiting = self._waiting, None
                        self._frame_due(self._job[0])

    def destroy_node(self) -> None:
        self._stop.set()
        with self._jobs:
            self._jobs.notify()
        with self._joints_came:
            self._joints_came.notify()
        if self._camera_thread is not None:
            self._camera_thread.join(timeout=5.0)
        super().destroy_node()

    def _target_at(self, t: float):
        x, y, _ = self.path.at(max(0.0, t - self.t_start - self.p['sim.start_delay']))
        return x, y

    def _pose(self, t: float, fallback):
        """Return (theta1, theta2, marker xy) at t within the exposure, for the renderer."""
        with self._lock:
            if self.p['sim.simulate_motors']:
                a = self.history.at(t, max_extrapolation=0.01)
            else:
                a = self._prism_angles_measured(t)
        a = fallback if a is None else a
        return a[0], a[1], self._target_at(t)

    def render(self, stamp, draw) -> None:
        """Publish the frame `draw(marker_shift_px)` renders, with its camera info."""
        start = time.perf_counter()
        noise = self.p['errors.detection_noise']
        shift = tuple(self._rng.normal(0.0, noise, 2)) if noise > 0 else (0.0, 0.0)
        frame = draw(shift)
        msg = numpy_to_image(frame, 'mono8', stamp, 'camera')
        self.info.header.stamp = stamp
        self.pub_image.publish(msg)
        self.pub_info.publish(self.info)
        self.frames += 1
        elapsed = time.perf_counter() - start
        values = dict(
            frames=self.frames,
            frames_skipped=self.frames_skipped,
            frames_reconfiguring=self.frames_reconfiguring,
            frames_without_joint_states=self.frames_without_joint_states,
            frames_extrapolated=self.frames_extrapolated,
            frames_before_joint_states=self.frames_before_joint_states,
            render_ms=f'{elapsed * 1e3:.1f}',
            commands=self.commands.accepted,
            command_timeouts=self.commands.timeouts,
            **self.rejected.as_values(),
        )
        if elapsed >= self.frame_period:
            self.diag.set(diagnostics.WARN, 'rendering slower than the camera rate', **values)
        elif self.commands.stale and self.commands.accepted:
            self.diag.set(diagnostics.WARN, 'no fresh /prisms/command: stages stopped', **values)
        else:
            self.diag.set(diagnostics.OK, 'rendering', **values)


def main(args=None) -> int:
    return run(SimNode, args)


if __name__ == '__main__':
    import sys

    sys.exit(main())
