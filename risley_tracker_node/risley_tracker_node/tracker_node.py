"""
risley tracker node: marker detection, inverse trace, inverse solve, prism commands.

Per frame (paper Fig. 8): detect the marker (`risley_core.imaging.detect`), read the prism
angles at the frame's exposure time from /prisms/joint_states, locate the target on
the plane at D2 and solve for the prism angles (`risley_core.control.tracking`), publish
the command (prisms/command, or a ros2_control controller's topic: `command_outputs.py`) and
/tracker/observation.  Frames are processed by a worker thread
that always takes the newest frame: when processing cannot keep up, older frames are
dropped, never queued.  Every processed frame sends a command (the last one again
when the tracking law needs no new one), since the stages stop when commands stop
(motor.command_timeout): a tracker that dies or loses its inputs stops the prisms.
Topic names are node-relative (but /diagnostics): a namespace moves them.

Inputs are checked before use: a frame or joint state with a stamp that is no time
or lies in the future, joint states with missing or implausible values, frames of
the wrong size or encoding are skipped, counted on /diagnostics (`rejected_*`) and
logged rate-limited.  /diagnostics also says when the target outruns the prisms
(the feed-forward is clipped), when the error over the last 2 s exceeds
tracker.warn_error_px, and when frames or joint states stop coming.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
import math
import threading
import time

from rclpy.node import Node
from rclpy.qos import QoSProfile
from risley_core.control import (
    AngleHistory,
    settings_from_parameters,
    Tracker,
    TrackStatus,
)
from risley_core.imaging import MarkerDetector, SensorWindow
from risley_core.optics import Solver
from risley_msgs.msg import TrackerObservation
from risley_ros import diagnostics
from risley_ros.images import ImageError, to_gray
from risley_ros.node_main import run
from risley_ros.params import declare, declare_system, serve_changes
from risley_ros.topics import (
    camera_from_info,
    clock_seconds,
    fresh_stamp,
    JOINT_STATE_SUB_QOS,
    read_joint_state,
    stamp_nanoseconds,
    stamp_seconds,
    window_from_info,
)
from risley_tracker_node import acquisition, debug_image
from risley_tracker_node.command_outputs import CommandOutput
from risley_tracker_node.parameters import check_values, detector_settings, SPECS
from sensor_msgs.msg import CameraInfo, Image, JointState


def same_camera(a, b) -> bool:
    """Tell whether two cameras image alike to 1e-6 of f, 1e-3 px and 1e-9 of D."""
    return (
        abs(a.focal_length - b.focal_length) <= 1e-6 * b.focal_length
        and max(abs(p - q) for p, q in zip(a.principal_point, b.principal_point)) <= 1e-3
        and a.distortion_model == b.distortion_model
        and len(a.distortion) == len(b.distortion)
        and all(abs(p - q) <= 1e-9 for p, q in zip(a.distortion, b.distortion))
    )


class TrackerNode(Node):

    def __init__(self, **kwargs):
        super().__init__('tracker', **kwargs)
        self.system = declare_system(self)
        p = self.p = declare(self, SPECS)
        check_values(p)
        self.tracker = Tracker(self.system, self._solver(), settings_from_parameters(p))
        self.detector = MarkerDetector(detector_settings(p))
        self.offsets = tuple(math.radians(a) for a in p['motor.encoder_offset_deg'])
        self.max_velocity = math.radians(p['motor.max_velocity_deg'])
        self.warn_error_px = p['tracker.warn_error_px']
        # Held by the worker while it detects and steps a frame, and by a parameter change.
        self._settings_lock = threading.Lock()
        self.debug_image = debug_image.DebugImage(
            self, p['tracker.debug_image'], p['tracker.debug_image_rate'],
            self.system.camera.principal_point, p['detector.roi_half_size'])
        self.angles = AngleHistory()
        self._angles_lock = threading.Lock()
        self.joint_names = tuple(p['prisms.joint_names'])
        self.output = CommandOutput(
            self, p['tracker.command_output'], self.joint_names, p['tracker.trajectory_horizon'],
            p['tracker.velocity_gain'], self.max_velocity, self._encoder_angles_at,
        )
        self.pub_command = self.output.pub
        # Reliable, keep last 100 (3 s at 30 Hz): a recorder or scorer starved for a moment by a
        # busy CPU still gets every observation (with 10, under one busy process the bag lost
        # a quarter of them while the tracker processed every frame).
        self.pub_obs = self.create_publisher(
            TrackerObservation, 'tracker/observation', QoSProfile(depth=100)
        )
        # Reliable, keep-last 2: best-effort loses most 1.4 MB frames between processes
        # (fragmented samples); the worker still drops old frames rather than queueing.
        self.create_subscription(Image, 'camera/image_raw', self.on_image, QoSProfile(depth=2))
        # Both callbacks only store their message, so one executor thread serves them;
        # rclpy's MultiThreadedExecutor spun at more than a core here and starved the worker.
        self.create_subscription(
            JointState, 'prisms/joint_states', self.on_joints, JOINT_STATE_SUB_QOS
        )
        # The whole sensor to acquire, a central window to track (tracker.acquisition: roi).
        self.camera_window = acquisition.CameraWindow(
            self, p, self._sensor, self.system.camera.principal_point)
        self._camera_info = p['tracker.camera_info']
        # The window of the sensor each frame shows (camera_info's roi and binning), by the
        # stamp it shares with its frame, and the newest: a frame whose info has not come yet
        # is taken with the newest window of its size.
        self._windows: dict[int, SensorWindow] = {}
        self._window = SensorWindow.full(self._sensor)
        self._info_came = threading.Condition()  # a camera_info taken (`_window_of`)
        if self._camera_info != 'ignore':
            self.create_subscription(
                CameraInfo, 'camera/camera_info', self.on_camera_info, QoSProfile(depth=1)
            )
        self.diag = diagnostics.Diagnostics(self, hardware_id='risley tracker')
        self.rejected = diagnostics.Rejections(self)
        self.frames = self.dropped = 0
        # Where each frame's time goes: waiting for the worker, Image -> array, detection, the
        # joint-state lookup (it may wait for late ones), locate + solve, publishing.
        self.times = diagnostics.StageTimes(STAGES)
        self._recent: deque[tuple[float, float, float]] = (
            deque()
        )  # (stamp, error px, needed rad/s)
        self._last_frame_at = self._last_joints_at = self._last_processed_at = time.monotonic()
        self._skipped_seen = 0  # frames skipped before the last processed one
        self._frame = None
        self._prepared = None  # the tracker whose search is prepared (`_prepare_search`)
        self._wake = threading.Condition()
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._work, name='tracker_worker', daemon=True)
        self._worker.start()
        self.create_timer(1.0, self._watch_inputs)
        serve_changes(self, SPECS, p, self._apply, check_values)
        self.get_logger().info(
            f'tracking in {p["tracker.mode"]} mode with the {p["tracker.method"]} solver'
        )

    def _solver(self) -> Solver:
        return Solver.for_system(
            self.system,
            tolerance=self.p['solver.tolerance'],
            max_iterations=self.p['solver.max_iterations'],
        )

    def _apply(self, changes: dict) -> None:
        """Take parameter values set while running (`serve_changes`), between two frames."""
        p = self.p
        with self._settings_lock:
            self.tracker.reconfigure(settings_from_parameters(p))
            if any(name.startswith('solver.') for name in changes):
                self.tracker.solver = self._solver()
            self.detector.settings = detector_settings(p)
            self.debug_image.configure(
                p['tracker.debug_image'],
                p['tracker.debug_image_rate'],
                p['detector.roi_half_size'],
            )
            self.max_velocity = math.radians(p['motor.max_velocity_deg'])
            self.output.max_velocity = self.max_velocity
            self.warn_error_px = p['tracker.warn_error_px']
            offsets = tuple(math.radians(a) for a in p['motor.encoder_offset_deg'])
            with self._angles_lock:  # the history holds true angles: move it with the offsets
                self.angles.shift(offsets[0] - self.offsets[0], offsets[1] - self.offsets[1])
                self.offsets = offsets

    def _now(self) -> float:
        return clock_seconds(self)

    def _encoder_angles_at(self, t: float):
        """Return the encoder angles at t from the joint states (a little ahead: extrapolated)."""
        with self._angles_lock:
            angles = self.angles.at(t, max_extrapolation=0.2)
            offsets = self.offsets
        if angles is None:
            return None
        return angles[0] - offsets[0], angles[1] - offsets[1]

    @property
    def _sensor(self) -> tuple[int, int]:
        return (self.system.camera.width, self.system.camera.height)

    @property
    def skipped(self) -> int:
        """Return the number of frames skipped: rejected on arrival or by the worker."""
        return self.rejected.counts.get('rejected_frame', 0)

    # -- callbacks: never block ----------------------------------------------------
    def on_joints(self, msg: JointState) -> None:
        try:
            stamp = fresh_stamp(msg.header.stamp, self._now())
            t1, t2, w1, w2 = read_joint_state(msg, self.joint_names)
        except ValueError as exc:
            self.rejected('joint_state', str(exc))
            return
        self._last_joints_at = time.monotonic()
        with self._angles_lock:  # true angles: encoder + calibrated zero offset
            newest = self.angles.newest
            outcome = self.angles.add(stamp, t1 + self.offsets[0], t2 + self.offsets[1], w1, w2)
        # Counted on /diagnostics, so a bench whose joint states arrive out of order or with
        # holes is seen, not silently interpolated over.
        if outcome == 'out_of_order':
            self.rejected.note('joint_states_out_of_order',
                               f'joint state stamped {newest - stamp:.3f} s before the newest: '
                               'ignored')
        elif outcome == 'restarted':
            self.rejected.note('joint_states_restarted',
                               'joint state stamps jumped back: the angle history starts over')
        elif newest is not None and stamp - newest > JOINT_STATE_GAP:
            self.rejected.note('joint_state_gaps',
                               f'no joint state for {stamp - newest:.3f} s before this one')

    def on_camera_info(self, msg: CameraInfo) -> None:
        """Check the configured camera against camera/camera_info, or take it (see SPECS)."""
        current = self.system.camera
        try:
            camera = camera_from_info(msg, current)
        except ValueError as exc:
            self.rejected('camera_info', str(exc))
            return
        window = window_from_info(msg, self._sensor)
        problem = window.problem(self._sensor)
        if problem is not None:
            self.rejected('camera_info', f'camera_info roi and binning: {problem}')
            return
        with self._info_came:
            self._window = window
            self._windows[stamp_nanoseconds(msg.header.stamp)] = window
            while len(self._windows) > 64:
                del self._windows[next(iter(self._windows))]
            self._info_came.notify_all()
        if same_camera(camera, current):
            return
        what = (
            f'camera_info: f {camera.focal_length * 1e3:.4f} mm, principal point '
            f'({camera.principal_point[0]:.2f}, {camera.principal_point[1]:.2f}) px, '
            f'{camera.distortion_model} {list(camera.distortion)}; configured f '
            f'{current.focal_length * 1e3:.4f} mm, ({current.principal_point[0]:.2f}, '
            f'{current.principal_point[1]:.2f}) px, {current.distortion_model} '
            f'{list(current.distortion)}'
        )
        if self._camera_info == 'check':
            self.rejected.note('camera_info_differs', what + ' (tracker.camera_info: check)')
            return
        with self._settings_lock:  # between two frames: a new model, tracking starts over
            self.system = replace(self.system, camera=camera)
            self.tracker = Tracker(self.system, self._solver(), settings_from_parameters(self.p))
            self.debug_image.centre = camera.principal_point  # the error is drawn from it
        self.get_logger().info(f'the camera model now is that of {what}')

    def on_image(self, msg: Image) -> None:
        try:
            fresh_stamp(msg.header.stamp, self._now())
        except ValueError as exc:
            self.rejected('frame', str(exc))
            return
        window = self._windows.get(stamp_nanoseconds(msg.header.stamp), self._window)
        if (msg.width, msg.height) != window.image_size:
            full = SensorWindow.full(self._sensor)
            if (msg.width, msg.height) == full.image_size:
                window = full  # a full frame before (or without) its camera_info
            elif self._camera_info != 'ignore' and self.camera_window.expects(
                    msg.width, msg.height):
                # The first frame of the window the acquisition policy asked for: drivers
                # publish the image, then its camera_info, so the worker waits for that.
                window = None
            else:
                self._reject_size(msg, window)
                return
        self._last_frame_at = time.monotonic()
        with self._wake:
            if self._frame is not None:
                self.dropped += 1  # the worker is behind: the newest frame wins
            self._frame = (msg, self._last_frame_at, window)
            self._wake.notify()

    def _reject_size(self, msg: Image, window: SensorWindow) -> None:
        cam = self.system.camera
        self.rejected(
            'frame',
            f'image of {msg.width}x{msg.height} px, but camera.width/height say '
            f'{cam.width}x{cam.height} and camera_info a window of '
            f'{window.image_size[0]}x{window.image_size[1]}',
        )

    def _window_of(self, msg: Image) -> SensorWindow | None:
        """Return the window of a frame whose camera_info had not come, once it comes."""
        ns = stamp_nanoseconds(msg.header.stamp)
        deadline = time.monotonic() + CAMERA_INFO_WAIT
        with self._info_came:
            while ns not in self._windows and time.monotonic() < deadline:
                self._info_came.wait(deadline - time.monotonic())
            window = self._windows.get(ns, self._window)
        if (msg.width, msg.height) != window.image_size:
            self._reject_size(msg, window)
            return None
        return window

    def _watch_inputs(self) -> None:
        """Say on /diagnostics when an input stream has stopped, or every frame is skipped."""
        now = time.monotonic()
        stale = [
            f'no {name} for {now - since:.0f} s'
            for name, since in (
                ('frames on /camera/image_raw', self._last_frame_at),
                ('joint states on /prisms/joint_states', self._last_joints_at),
            )
            if now - since > 2.0
        ]
        skipped = self.skipped
        if now - self._last_processed_at > 2.0 and skipped > self._skipped_seen:
            last = self.rejected.last['rejected_frame']
            stale.append(
                f'no frame processed for {now - self._last_processed_at:.0f} s, '
                f'{skipped - self._skipped_seen} skipped; last: {last}'
            )
        if stale:
            self.diag.set(
                diagnostics.WARN,
                ' and '.join(stale) + ': not tracking, the stages stop (motor.command_timeout)',
                **self._counts(),
            )

    def _counts(self) -> dict:
        return dict(frames=self.frames, dropped=self.dropped,
                    frames_too_late=self.tracker.late_frames, **self.rejected.as_values(),
                    **self.camera_window.values(), **self.times.as_values())

    # -- the worker ------------------------------------------------------------------
    def _prepare_search(self) -> None:
        """Trace a new tracker's fields of regard before a frame needs them (not at a loss)."""
        tracker = self.tracker
        if tracker is self._prepared:
            return
        self._prepared = tracker  # once, whatever happens: a failure is retried at a loss
        windows = [None]
        if self.camera_window.enabled:
            windows.append(self.camera_window.policy.roi.bounds)
        try:
            with self._settings_lock:
                tracker.prepare_search(windows)
        except Exception as exc:  # noqa: BLE001 - the worker must live; the search says more
            self.get_logger().warning(
                f"could not trace the search's field of regard ahead: {type(exc).__name__}: "
                f'{exc}')

    def _work(self) -> None:
        while not self._stop.is_set():
            self._prepare_search()
            with self._wake:
                while self._frame is None and not self._stop.is_set():
                    self._wake.wait(0.2)
                frame, self._frame = self._frame, None
            if frame is not None:
                msg, arrived, window = frame
                self.times.add('wait', time.monotonic() - arrived)
                try:
                    if window is None:
                        window = self._window_of(msg)
                        if window is None:
                            continue
                    self.process(msg, window)
                except Exception as exc:  # noqa: BLE001 - one bad frame must not stop tracking
                    self.rejected('frame', f'processing failed: {type(exc).__name__}: {exc}')
                finally:
                    frame = msg = None  # not kept while the worker waits for the next

    def process(self, msg: Image, window: SensorWindow | None = None) -> None:
        """Track one frame, which shows `window` of the sensor (None: all of it)."""
        window = window or SensorWindow.full(self._sensor)
        full = window.is_full(self._sensor)
        clock = _StageClock(self.times)
        try:
            gray = to_gray(msg)
        except ImageError as exc:
            self.rejected('frame', str(exc))
            return
        clock.lap('to_array')
        stamp = stamp_seconds(msg.header.stamp)  # checked on arrival
        with self._settings_lock:  # one set of settings for the frame
            # The tracker works in sensor pixels, the detector in the frame's.
            self.tracker.window_bounds = None if full else window.bounds
            near = self.tracker.predicted_pixel
            near = None if near is None else window.to_image(*near)
            # Detection needs no angles: the joint states of the exposure (the next one at
            # most a joint-state period after it) come meanwhile instead of being waited for.
            found = self.detector.detect(gray, near=near)
            clock.lap('detect')
            angles, offsets = self._angles_at(stamp)
            clock.lap('joint_states')
            if angles is None:
                self.rejected(
                    'frame',
                    "no prism angles at the frame's exposure time (is /prisms/joint_states "
                    'published?)',
                )
                return
            pixel = None if found is None else window.to_sensor(found.u, found.v)
            command, obs = self.tracker.step(stamp, pixel, angles, now=self._now())
            if command is None:
                # Keeps the stages' command stream fresh.
                command = self.tracker.hold(self.tracker.effect_time)
        clock.lap('locate_solve')
        if command is not None:
            # Commands are in encoder angles, by the offsets the angles were read with.
            self.output.publish(
                (command.theta1 - offsets[0], command.theta2 - offsets[1]),
                (command.omega1, command.omega2),
                command.stamp,
                self._now(),
            )
        self.frames += 1
        self._last_processed_at, self._skipped_seen = time.monotonic(), self.skipped
        latency = self._now() - stamp
        self.pub_obs.publish(observation_message(obs, msg.header.stamp, latency))
        clock.lap('publish')
        self._report(obs, stamp, latency)
        self.debug_image.publish(gray, msg.header, found, near, obs, window)  # after the command
        self.camera_window.frame(stamp, window, pixel)

    def _report(self, obs, stamp: float, latency: float) -> None:
        """Report the last 2 s of frames on /diagnostics: OK only if the target is followed."""
        recent = self._recent
        recent.append((stamp, obs.error if obs.detected else math.inf, obs.required_velocity))
        while recent and (recent[0][0] < stamp - 2.0 or recent[0][0] > stamp):
            recent.popleft()
        p95 = diagnostics.percentile([e for _, e, _ in recent], 0.95)
        needed = max(w for _, _, w in recent)
        values = dict(
            self._counts(),
            latency_ms=f'{latency * 1e3:.1f}',
            error_px=f'{obs.error:.2f}',
            error_p95_px=f'{p95:.2f}',
            needed_velocity_deg=f'{math.degrees(needed):.0f}',
        )
        if obs.status != TrackStatus.OK:
            self.diag.set(diagnostics.WARN, obs.status_text or str(obs.status), **values)
        elif needed > self.max_velocity:
            self.diag.set(
                diagnostics.WARN,
                f'the target needs up to {math.degrees(needed):.0f} deg/s of the '
                f'prisms, motor.max_velocity_deg is {math.degrees(self.max_velocity):g}: it '
                'cannot be followed closely here',
                **values,
            )
        elif p95 > self.warn_error_px:
            self.diag.set(
                diagnostics.WARN,
                f'error p95 {p95:.1f} px over the last 2 s is above '
                f'tracker.warn_error_px = {self.warn_error_px:g}',
                **values,
            )
        else:
            self.diag.set(diagnostics.OK, obs.status_text or str(obs.status), **values)

    def _angles_at(self, stamp: float, wait: float = 0.05):
        """
        Return the prism angles at `stamp` and the encoder offsets they hold.

        Waits briefly for late joint states.

        A frame may arrive before the joint states of its exposure time, so wait for them
        briefly (50 ms: longer would stall the worker when joint states are missing), then
        extrapolate by two joint-state periods at most.  Angles extrapolated further are
        guesses (the stages accelerate at the corners of a path); a target located with them
        corrupts the velocity estimate, so such a frame is skipped.
        """
        deadline = time.monotonic() + wait
        while True:
            with self._angles_lock:
                angles, offsets = self.angles.at(stamp), self.offsets
                newest = self.angles.newest
            if angles is not None or (newest is not None and newest >= stamp):
                return angles, offsets
            if time.monotonic() > deadline:
                self.rejected.note('joint_states_late',
                                   f"no joint state at or after a frame's exposure within "
                                   f'{wait * 1e3:.0f} ms: extrapolated or skipped')
                with self._angles_lock:
                    return self.angles.at(stamp, max_extrapolation=0.01), self.offsets
            time.sleep(0.002)

    def close(self) -> None:
        self._stop.set()
        with self._wake:
            self._wake.notify()
        self._worker.join(timeout=2.0)


STAGES = ('wait', 'to_array', 'detect', 'joint_states', 'locate_solve', 'publish')
# A hole in the joint states longer than this is counted: a frame exposed in it waits for
# them (`_angles_at`), then extrapolates 0.01 s at most or is skipped.
JOINT_STATE_GAP = 0.05  # [s]
# [s] a window's first frame waits this long for its camera_info (published just after it).
CAMERA_INFO_WAIT = 0.02


class _StageClock:
    """Time the consecutive stages of one frame into a `StageTimes`."""

    def __init__(self, times):
        self._times = times
        self._last = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self._times.add(stage, now - self._last)
        self._last = now


def observation_message(obs, stamp, latency: float) -> TrackerObservation:
    msg = TrackerObservation()
    msg.header.stamp = stamp
    msg.header.frame_id = 'camera'
    msg.detected = obs.detected
    msg.u, msg.v = obs.u, obs.v
    msg.error_u, msg.error_v, msg.error = obs.error_u, obs.error_v, obs.error
    msg.target_point.x, msg.target_point.y, msg.target_point.z = obs.target_point
    msg.target_distance = float(obs.distance)
    msg.target_distance_estimate = float(obs.distance_estimate)
    msg.target_distance_sigma = float(obs.distance_sigma)
    msg.status = obs.status_code
    msg.status_text = obs.status_text or str(obs.status)
    msg.prism1_angle, msg.prism2_angle = obs.theta1, obs.theta2
    msg.command_prism1_angle, msg.command_prism2_angle = obs.command_theta1, obs.command_theta2
    msg.solver_iterations = int(obs.iterations)
    msg.solver_residual = float(obs.residual)
    msg.latency = float(latency)
    return msg


def main(args=None) -> int:
    return run(TrackerNode, args)


if __name__ == '__main__':
    import sys

    sys.exit(main())
