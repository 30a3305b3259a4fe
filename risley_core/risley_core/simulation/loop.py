"""
The tracking loop simulated in one process, without ROS.

Camera frames every 1/camera_rate s rendered by `render.Renderer` from the true
system, detection, `tracking.Tracker` with the nominal model, a fixed processing
latency, and `motion.Axis` motors following the streamed references.  The node graph
does the same across processes; this is the fast, deterministic form for tests and
for trying control settings.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from risley_core.control.drive import Backlash
from risley_core.control.motion import Axis, AxisLimits, quantize, Reference
from risley_core.control.targets import TargetPath
from risley_core.control.tracking import AngleHistory, Tracker, TrackerSettings
from risley_core.imaging.acquisition import AcquisitionPolicy, AcquisitionSettings
from risley_core.imaging.detect import MarkerDetector
from risley_core.imaging.exposure import exposure_window
from risley_core.imaging.render import Renderer
from risley_core.optics.geometry import System
from risley_core.optics.trace import project

__all__ = ['LoopSettings', 'FrameRecord', 'simulate']


@dataclass(frozen=True)
class LoopSettings:
    """Rates, latency and stage limits of the simulated loop."""

    camera_rate: float = 30.0  # [Hz]
    motor_rate: float = 1000.0  # [Hz] of the motor simulation
    latency: float = 0.02  # [s] exposure -> command at the motors
    transport_latency: float = 0.005  # [s] of `latency`: command computed -> at the motors
    detection_noise: float = 0.0  # [px] marker shift per frame and axis, as errors.detection_noise
    seed: int = 0  # of the detection noise
    max_velocity: float = math.radians(150.0)  # [rad/s]
    max_acceleration: float = math.radians(3000.0)  # [rad/s^2]
    encoder_counts: int = 2**16  # per turn
    duration: float = 10.0  # [s]
    start_angles: tuple[float, float] = (0.0, 0.0)
    # The stages' drive trains and the camera's exposure, as the sim node's errors.* and
    # sim.exposure_time / sim.stamp_at (`control.drive`, `imaging.exposure`); all off.
    encoder_periodic: tuple[float, float] = (0.0, 0.0)  # [rad] once-per-turn amplitude
    encoder_periodic_phase: tuple[float, float] = (0.0, 0.0)  # [rad]
    backlash: tuple[float, float] = (0.0, 0.0)  # [rad] gear play, motor to prism
    exposure_time: float = 0.0  # [s]
    stamp_at: str = 'middle'  # 'start', 'middle' or 'end' of the exposure


@dataclass
class FrameRecord:
    """
    One simulated frame.

    The true target [m], where it is imaged and was detected [px], the true pointing error
    [px], the tracker's status.
    """

    stamp: float
    target: tuple[float, float]
    true_pixel: tuple[float, float] | None  # where the true target is imaged
    detected: tuple[float, float] | None
    error_px: float  # true image point to image centre (nan if not imaged)
    status: str
    commanded: bool  # the tracker sent a command for this frame
    windowed: bool = False  # the frame shows a window of the sensor, not all of it


def simulate(
    nominal: System,
    true: System,
    path: TargetPath,
    settings: LoopSettings,
    tracker_settings: TrackerSettings,
    encoder_offsets=(0.0, 0.0),
    renderer: Renderer | None = None,
    model_offsets=(0.0, 0.0),
    tracker: Tracker | None = None,
    acquisition: AcquisitionSettings | None = None,
    switch_time: float = 0.05,
) -> list[FrameRecord]:
    """
    Run the loop for `settings.duration` s; one record per camera frame.

    `encoder_offsets` are the bench's (true angle = encoder + offset, unknown to the
    tracker); `model_offsets` those the tracker was told (a calibration's estimate),
    applied as the tracker node does: added to the encoder readings, subtracted from
    the commands, which are in encoder angles.

    Parameters
    ----------
    nominal : System
        the model the tracker uses.
    true : System
        the bench the frames are rendered from.
    path : TargetPath
        how the target moves.
    settings : LoopSettings
        rates, latency, stage limits, duration, starting angles.
    tracker_settings : TrackerSettings
        the tracking law (unused when `tracker` is given).
    encoder_offsets
        the bench's encoder zero offsets [rad].
    renderer : Renderer | None
        None: `Renderer(true)`.  One with a window (a region of interest, binning) renders
        only that; the detector works in its pixels, the tracker in the sensor's.
    model_offsets
        the offsets [rad] the tracker applies.
    tracker : Tracker | None
        a tracker to run; None: a new one on `nominal`.
    acquisition : AcquisitionSettings | None
        the tracker node's `tracker.acquisition: roi` policy on the camera: the window it asks
        for is rendered from `switch_time` s later (no frames in between, as the sim node's
        `sim.roi_switch_time`); None: the renderer's window throughout.
    switch_time : float
        the camera's reconfiguration time [s] for a new window.

    Returns
    -------
    list[FrameRecord]
        One `FrameRecord` per camera frame.

    """
    limits = AxisLimits(settings.max_velocity, settings.max_acceleration)
    axes = [Axis(limits, a) for a in settings.start_angles]  # the motors
    prisms = [Backlash(w, a) for w, a in zip(settings.backlash, settings.start_angles)]
    amplitude, phase = settings.encoder_periodic, settings.encoder_periodic_phase
    exposing = settings.exposure_time > 0.0
    motor_history, prism_history = AngleHistory(0.5), AngleHistory(0.5)
    motor_history.add(0.0, *settings.start_angles)  # at rest before: extrapolated back
    prism_history.add(0.0, *settings.start_angles)

    def periodic(i: int, motor: float) -> float:
        return amplitude[i] * math.sin(motor + phase[i])

    def reading(i: int, motor: float) -> float:
        # The tracker reads encoders: quantised, with the zero offsets it is not told of.
        value = quantize(motor + periodic(i, motor), settings.encoder_counts)
        return value - encoder_offsets[i] + model_offsets[i]
    refs = [Reference(a, 0.0, 0.0) for a in settings.start_angles]
    renderer = renderer or Renderer(true)
    window = renderer.window
    detector = MarkerDetector()
    tracker = tracker or Tracker(nominal, settings=tracker_settings)
    sensor = (true.camera.width, true.camera.height)
    if not window.is_full(sensor):
        tracker.window_bounds = window.bounds
    policy = None if acquisition is None else AcquisitionPolicy(
        acquisition, sensor, nominal.camera.principal_point)
    switch = None  # (window, when its first frame comes [s])
    cx, cy = true.camera.principal_point
    dt = 1.0 / settings.motor_rate
    frame_period = 1.0 / settings.camera_rate
    next_frame = 0.0
    rng = np.random.default_rng(settings.seed)
    pending: list = []
    records: list[FrameRecord] = []
    steps = int(round(settings.duration / dt))
    for k in range(steps + 1):
        t = k * dt
        while pending and pending[0][0] <= t:  # commands reaching the motors
            _, sent = pending.pop(0)
            # Encoder command -> true angle: minus the model's offset, plus the bench's.
            refs = [
                Reference(
                    sent.theta1 - model_offsets[0] + encoder_offsets[0], sent.omega1, sent.stamp
                ),
                Reference(
                    sent.theta2 - model_offsets[1] + encoder_offsets[1], sent.omega2, sent.stamp
                ),
            ]
        if switch is not None and t + 1e-12 >= next_frame and t + 1e-12 >= switch[1]:
            window, switch = switch[0], None  # the camera shows the new window from now
            renderer = Renderer(true, renderer.settings, window)
            tracker.window_bounds = None if window.is_full(sensor) else window.bounds
        if t + 1e-12 >= next_frame and switch is not None:
            next_frame += frame_period  # reconfiguring: no frame
        elif t + 1e-12 >= next_frame:
            next_frame += frame_period
            start, end, stamp = exposure_window(t, settings.exposure_time, settings.stamp_at)
            tx, ty, _ = path.at(stamp)
            shift = tuple(rng.normal(0.0, settings.detection_noise, 2))
            if exposing:

                def poses(tau):
                    a = prism_history.at(tau, max_extrapolation=1.0)
                    return a[0], a[1], path.at(tau)[:2]

                true_angles = poses(stamp)[:2]
                motors = motor_history.at(stamp, max_extrapolation=1.0)
                image = renderer.render_exposure(poses, start, end, marker_shift_px=shift)
            else:
                true_angles = (prisms[0].position, prisms[1].position)
                motors = (axes[0].position, axes[1].position, axes[0].velocity, axes[1].velocity)
                image = renderer.render(*true_angles, (tx, ty), marker_shift_px=shift)
            near = tracker.predicted_pixel
            found = detector.detect(image, near=None if near is None else window.to_image(*near))
            detected = None if found is None else window.to_sensor(found.u, found.v)
            command, obs = tracker.step(
                stamp,
                detected,
                (reading(0, motors[0]), reading(1, motors[1]), motors[2], motors[3]),
                now=t + settings.latency - settings.transport_latency,
            )
            if command is not None:
                pending.append((t + settings.latency, command))
            wanted = None if policy is None else policy.update(stamp, window, detected)
            if wanted is not None:
                switch = (wanted, t + settings.latency + switch_time)
            pix = project(true, (tx, ty, true.target_plane_z), *true_angles)
            err = math.nan if pix is None else math.hypot(pix[0] - cx, pix[1] - cy)
            records.append(
                FrameRecord(
                    stamp,
                    (tx, ty),
                    pix,
                    detected,
                    err,
                    obs.status,
                    command is not None,
                    not window.is_full(sensor),
                )
            )
        for i, (axis, ref) in enumerate(zip(axes, refs)):
            target, ff = ref.at(t)
            # The servo closes on the encoder: steering its reading to the command.
            axis.step(dt, target - periodic(i, axis.position), ff)
            prisms[i].update(axis.position)
        if exposing:
            motor_history.add(t + dt, axes[0].position, axes[1].position,
                              axes[0].velocity, axes[1].velocity)
            prism_history.add(t + dt, prisms[0].position, prisms[1].position,
                              axes[0].velocity, axes[1].velocity)
    return records
