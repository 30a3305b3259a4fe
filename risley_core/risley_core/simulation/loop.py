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
from risley_core.control.motion import Axis, AxisLimits, quantize, Reference
from risley_core.control.targets import TargetPath
from risley_core.control.tracking import Tracker, TrackerSettings
from risley_core.imaging.detect import MarkerDetector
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
        None: `Renderer(true)`.
    model_offsets
        the offsets [rad] the tracker applies.
    tracker : Tracker | None
        a tracker to run; None: a new one on `nominal`.

    Returns
    -------
    list[FrameRecord]
        One `FrameRecord` per camera frame.

    """
    limits = AxisLimits(settings.max_velocity, settings.max_acceleration)
    axes = [Axis(limits, a) for a in settings.start_angles]
    refs = [Reference(a, 0.0, 0.0) for a in settings.start_angles]
    renderer = renderer or Renderer(true)
    detector = MarkerDetector()
    tracker = tracker or Tracker(nominal, settings=tracker_settings)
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
        if t + 1e-12 >= next_frame:
            next_frame += frame_period
            tx, ty, _ = path.at(t)
            true_angles = (axes[0].position, axes[1].position)
            shift = tuple(rng.normal(0.0, settings.detection_noise, 2))
            image = renderer.render(*true_angles, (tx, ty), marker_shift_px=shift)
            found = detector.detect(image, near=tracker.predicted_pixel)
            # The tracker reads encoders: quantised, with the zero offsets it is not told of.
            enc = [
                quantize(a.position, settings.encoder_counts) - off + model
                for a, off, model in zip(axes, encoder_offsets, model_offsets)
            ]
            command, obs = tracker.step(
                t,
                None if found is None else (found.u, found.v),
                (enc[0], enc[1], axes[0].velocity, axes[1].velocity),
                now=t + settings.latency - settings.transport_latency,
            )
            if command is not None:
                pending.append((t + settings.latency, command))
            pix = project(true, (tx, ty, true.target_plane_z), *true_angles)
            err = math.nan if pix is None else math.hypot(pix[0] - cx, pix[1] - cy)
            records.append(
                FrameRecord(
                    t,
                    (tx, ty),
                    pix,
                    None if found is None else (found.u, found.v),
                    err,
                    obs.status,
                    command is not None,
                )
            )
        for axis, ref in zip(axes, refs):
            target, ff = ref.at(t)
            axis.step(dt, target, ff)
    return records
