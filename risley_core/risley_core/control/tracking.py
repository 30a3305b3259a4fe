"""
The tracking law: from a marker detection to a prism command (paper Fig. 8, 16).

Per frame: the marker's pixel and the prism angles at the frame's exposure time give
the target point on the plane at D2 (`trace.locate`), which feeds the target
estimator (`control.estimator`); the solver turns a target point into prism angles.
Commands are stamped with the time they take effect at the motors, the frame's
processing time plus `command_latency`.  Each concern is a policy of its own
(`control.policies`); `Tracker` runs them and is their context.  Two modes:

* ``one_shot`` (the static experiment, Sec. 4.1): once the prisms stand still, one
  adjustment per new target; a target counts as new when, with the prisms at rest,
  its image moves more than `new_target_px` from where it rested after the last
  adjustment.
* ``continuous`` (the dynamic experiment, Sec. 4.2): every frame, the command is the
  target as the estimator predicts it for when the command takes effect, with the
  prism velocities that reach its prediction one frame later (feed-forward); the
  motors follow that line between commands (`motion.Reference`).  A frame processed
  more than `max_prediction` after its exposure sends no new command.  Velocities
  beyond the motor limit are clipped and flagged.

Ranging (`ranging`, `risley_core.control.ranging`): D2 is estimated instead of trusted.
At-rest frames of a static target are rays (M4, A4) from different exit points when
the prisms stand at different orientations; the running estimate (a Gaussian prior at
the configured D2 with a standard deviation of D2 itself, then the triangulation of
every static target on the one plane) replaces D2 in `locate` and the solver.  To
create the baseline, once per static target while sigma(D2) / D2 > `ranging_goal`,
the tracker moves the prisms to the other solution set of the same pointing, observes
again and re-aims with the new estimate (one_shot: up to three commands for that
target instead of one; later targets on the plane need no switch).

No marker: hold where it was for `lost_hold_time`, then search the field of regard
(`control.search`: looks planned from the camera's footprint and the stage limits)
for `search_time`, then hold with status ``lost``; a marker never seen is searched
for until it is.  Found by the search in one_shot mode, the prisms aim at it at once
and make the one adjustment at rest.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math
from typing import Any

from risley_core.control.estimator import ESTIMATORS, make_estimator
from risley_core.control.motion import MAX_EXTRAPOLATION
from risley_core.control.policies import (
    ContinuousPolicy,
    LostPolicy,
    OneShotPolicy,
    RangingPolicy,
)
from risley_core.control.ranging import RangeAccumulator
from risley_core.control.status import TrackStatus
from risley_core.optics.geometry import System
from risley_core.optics.reach import Reach
from risley_core.optics.solve import Solver
from risley_core.optics.trace import locate

__all__ = [
    'TrackerSettings',
    'settings_from_parameters',
    'Command',
    'Observation',
    'Tracker',
    'AngleHistory',
]


@dataclass(frozen=True)
class TrackerSettings:
    """
    The tracking law's settings; the tracker node fills most from its `tracker.*` parameters.

    Raises
    ------
    ValueError
        a mode other than "continuous" or "one_shot".

    """

    mode: str = 'continuous'  # or "one_shot"
    method: str = 'exact'  # inverse solver
    max_velocity: float = math.radians(150.0)  # [rad/s] motor limit
    estimator: str = 'kalman'  # target estimator, one of estimator.ESTIMATORS
    estimator_noise_px: float = 0.2  # kalman: noise of a located point, in image pixels [px]
    jerk_density: float = 2.0  # kalman: white-noise jerk [m^2/s^5]
    estimator_gate: float = 5.0  # kalman: innovation [sigma] that restarts the motion
    velocity_window: float = 0.2  # line_fit: [s] of observations for the velocity
    maneuver_threshold: float = 0.5e-3  # line_fit: [m] prediction miss that restarts it
    feed_forward: bool = True  # continuous: predict the target and send prism velocities
    command_latency: float = 0.005  # [s] from computing a command to its effect at the motors
    max_prediction: float = 0.25  # [s] a frame older than this when processed only holds
    new_target_px: float = 3.0  # one_shot: marker motion at rest that means a new target [px]
    settle_velocity: float = math.radians(0.5)  # one_shot: prisms at rest below [rad/s]
    settle_time: float = 0.2  # one_shot: wait at least this after a command [s]
    max_acceleration: float = math.radians(3000.0)  # [rad/s^2] motor limit (search moves)
    lost_hold_time: float = 0.1  # [s] holding where the marker was before searching
    search_time: float = 5.0  # [s] of searching, then hold with status lost
    search_dwell_frames: int = 2  # frames looked at rest at each look of the search
    search_margin_px: float = 48.0  # a marker this far inside the image border is found [px]
    ranging: bool = False  # estimate D2 from the prisms' baseline (see the module docstring)
    ranging_sigma_px: float = 0.1  # ranging: detection noise assumed [px]
    ranging_goal: float = 0.02  # ranging: switch solution sets while sigma(D2) / D2 exceeds this
    ranging_frames: int = 5  # ranging: at-rest frames observed per orientation
    ranging_static_rate: float = 2e-3  # ranging: a target slower than this [rad/s] is static

    def __post_init__(self) -> None:
        if self.mode not in ('continuous', 'one_shot'):
            raise ValueError(f"tracker mode {self.mode!r} must be 'continuous' or 'one_shot'")
        if self.estimator not in ESTIMATORS:
            raise ValueError(
                f"tracker estimator {self.estimator!r} must be one of {', '.join(ESTIMATORS)}"
            )


# The tracker node's parameters (its specs check them) -> the law's field, in SI units.
_PARAMETER_FIELDS = {
    'tracker.mode': ('mode', None),
    'tracker.method': ('method', None),
    'motor.max_velocity_deg': ('max_velocity', math.radians),
    'tracker.estimator': ('estimator', None),
    'tracker.estimator_noise_px': ('estimator_noise_px', None),
    'tracker.jerk_density': ('jerk_density', None),
    'tracker.estimator_gate': ('estimator_gate', None),
    'tracker.velocity_window': ('velocity_window', None),
    'tracker.maneuver_threshold': ('maneuver_threshold', None),
    'tracker.feed_forward': ('feed_forward', None),
    'tracker.command_latency': ('command_latency', None),
    'tracker.max_prediction': ('max_prediction', None),
    'tracker.new_target_px': ('new_target_px', None),
    'tracker.settle_velocity_deg': ('settle_velocity', math.radians),
    'tracker.settle_time': ('settle_time', None),
    'tracker.lost_hold_time': ('lost_hold_time', None),
    'tracker.search_time': ('search_time', None),
    'tracker.search_dwell_frames': ('search_dwell_frames', None),
    'tracker.search_margin_px': ('search_margin_px', None),
    'motor.max_acceleration_deg': ('max_acceleration', math.radians),
    'tracker.ranging': ('ranging', None),
}


def settings_from_parameters(p: dict) -> TrackerSettings:
    """
    Return the law's settings from tracker.* and motor.* parameter values.

    As the tracker node takes them (`p` holds all of its values there); a name missing from
    `p` (a parameter file that leaves it at the node's default) keeps the field's default.
    """
    values: dict[str, Any] = {
        field: (convert(p[key]) if convert else p[key])
        for key, (field, convert) in _PARAMETER_FIELDS.items()
        if key in p
    }
    return TrackerSettings(**values)


@dataclass
class Command:
    """
    A prism command, as in risley_msgs/PrismCommand.

    Setpoints theta1, theta2 [rad, continuous] and feed-forward omega1, omega2 [rad/s].
    """

    theta1: float
    theta2: float
    omega1: float
    omega2: float
    stamp: float  # time the setpoint is valid [s]


@dataclass
class Observation:
    """
    What the tracker made of one frame, as in risley_msgs/TrackerObservation.

    The detection and pixel error [px], the target point [m], the status, the prism angles at
    exposure and commanded [rad], the solver's iterations and residual [m].
    """

    stamp: float
    detected: bool
    u: float = math.nan
    v: float = math.nan
    error_u: float = math.nan
    error_v: float = math.nan
    error: float = math.nan
    target_point: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    status: TrackStatus = TrackStatus.OK
    status_text: str = ''
    theta1: float = math.nan
    theta2: float = math.nan
    command_theta1: float = math.nan
    command_theta2: float = math.nan
    iterations: int = 0
    residual: float = math.nan
    required_velocity: float = 0.0  # fastest stage speed the target asked for [rad/s]
    distance: float = math.nan  # D2 the target was located at [m]
    distance_estimate: float = math.nan  # ranging: the running estimate of D2 [m]
    distance_sigma: float = math.nan  # ranging: its standard deviation [m]

    @property
    def status_code(self) -> int:
        """Return the status as its code on the wire (`TrackStatus.code`)."""
        return self.status.code


class AngleHistory:
    """
    Prism angles over time, to read them at a frame's exposure time.

    Parameters
    ----------
    horizon : float
        how far back [s] samples are kept (at least).

    """

    def __init__(self, horizon: float = 2.0):
        self.horizon = horizon
        self._t: list[float] = []
        self._samples: list[tuple[float, float, float, float]] = []

    def add(
        self, t: float, theta1: float, theta2: float, omega1: float = 0.0, omega2: float = 0.0
    ) -> str:
        """
        Add the angles [rad] and velocities [rad/s] measured at time t [s].

        A sample not newer than the newest is ignored, unless it lies more than
        `horizon` before it (a restarted clock): then the history starts over.

        Returns
        -------
        str
            What became of the sample, for the caller to count: "added", "out_of_order"
            (ignored) or "restarted".

        """
        outcome = 'added'
        if self._t and t <= self._t[-1]:
            if t < self._t[-1] - self.horizon:
                self._t.clear()  # time jumped back (a restarted clock): start over
                self._samples.clear()
                outcome = 'restarted'
            else:
                return 'out_of_order'
        self._t.append(t)
        self._samples.append((theta1, theta2, omega1, omega2))
        cut = bisect.bisect_left(self._t, t - self.horizon)
        if cut > 64:
            del self._t[:cut], self._samples[:cut]
        return outcome

    def shift(self, d1: float, d2: float) -> None:
        """Add d1, d2 [rad] to every stored angle (the encoder offsets changed)."""
        self._samples = [(a + d1, b + d2, w1, w2) for a, b, w1, w2 in self._samples]

    @property
    def newest(self) -> float | None:
        """Time of the newest sample."""
        return self._t[-1] if self._t else None

    def at(self, t: float, max_extrapolation: float = 0.05):
        """
        Return (theta1, theta2, omega1, omega2) at time t.

        Linearly interpolated, or extrapolated along the velocity by at most
        `max_extrapolation` s; None if there is no sample close enough.
        """
        if not self._t:
            return None
        i = bisect.bisect_left(self._t, t)
        if i < len(self._t) and self._t[i] == t:
            return self._samples[i]
        if 0 < i < len(self._t):
            t0, t1 = self._t[i - 1], self._t[i]
            a, b = self._samples[i - 1], self._samples[i]
            w = (t - t0) / (t1 - t0)
            return tuple(p + w * (q - p) for p, q in zip(a, b))
        j = 0 if i == 0 else len(self._t) - 1
        dt = t - self._t[j]
        if abs(dt) > max_extrapolation:
            return None
        s = self._samples[j]
        return (s[0] + s[2] * dt, s[1] + s[3] * dt, s[2], s[3])


@dataclass
class _State:
    """What the policies share (each keeps its own state)."""

    last_seen: float | None = None  # exposure of the last frame with the marker [s]
    last_pixel: tuple[float, float] | None = None
    last_point: tuple[float, float] | None = None  # where the marker was last located [m]
    last_stamp: float | None = None  # exposure of the previous frame [s]
    frame_interval: float = 1.0 / 30.0  # between exposures, as measured [s]
    last_command: Command | None = None


class Tracker:
    """
    Turns observations into commands; holds no ROS state.

    Parameters
    ----------
    system : System
        the model the tracker believes (nominal or calibrated).
    solver : Solver | None
        the inverse solver; None: `Solver.for_system(system)` (its camera's boresight).
    settings : TrackerSettings | None
        the tracking law; None: `TrackerSettings()`.

    """

    def __init__(
        self, system: System, solver: Solver | None = None, settings: TrackerSettings | None = None
    ):
        self.system = system
        self.solver = solver or Solver.for_system(system)
        self.settings = settings or TrackerSettings()
        self.state = _State()
        cfg = self.settings
        self.distance = system.target_distance  # D2 in use [m]; ranging: the committed estimate
        # The sensor pixels the frames show (a region of interest), u0, v0, u1, v1; None: all.
        # The search plans its looks with this footprint.
        self.window_bounds: tuple[float, float, float, float] | None = None
        self.estimator = self._make_estimator()
        self.ranging = (
            RangingPolicy(
                self,
                RangeAccumulator(
                    system, system.target_distance, system.target_distance, cfg.ranging_sigma_px
                ),
            )
            if cfg.ranging
            else None
        )
        self.one_shot = OneShotPolicy(self)
        self.continuous = ContinuousPolicy(self)
        self.lost = LostPolicy(self)
        self._effect = 0.0

    def _make_estimator(self):
        cfg, cam = self.settings, self.system.camera
        pixel_on_plane = self.z * cam.pixel_size / cam.focal_length  # [m] near the axis
        return make_estimator(
            cfg.estimator,
            cfg.estimator_noise_px * pixel_on_plane,
            cfg.velocity_window,
            cfg.maneuver_threshold,
            cfg.jerk_density,
            cfg.estimator_gate,
        )

    def prepare_search(self, windows=(None,)) -> None:
        """
        Trace the search's fields of regard now rather than at the first loss.

        `windows`: the sensor bounds (u0, v0, u1, v1) the frames may show, None for the whole
        sensor.  For a live tracker: each takes 0.1-0.3 s of CPU, which the first search
        otherwise spends between losing the marker and its first look.
        """
        self.lost.prepare(windows)

    def reconfigure(self, settings: TrackerSettings) -> None:
        """
        Take new settings between two frames (a parameter set on the running tracker).

        Settings the policies read at each frame act from the next one.  A new estimator
        setting restarts the target estimate (from the next located point); a new mode starts
        its policy afresh, as for a new target.  Ranging cannot be switched on or off here.

        Raises
        ------
        ValueError
            `settings.ranging` differs from the present one.

        """
        old = self.settings
        if settings.ranging != old.ranging:
            raise ValueError('ranging cannot be switched on or off while tracking')
        self.settings = settings
        estimator_fields = (
            'estimator', 'estimator_noise_px', 'jerk_density', 'estimator_gate',
            'velocity_window', 'maneuver_threshold',
        )
        if any(getattr(old, f) != getattr(settings, f) for f in estimator_fields):
            self.estimator = self._make_estimator()
        if settings.mode != old.mode:
            late = self.continuous.late_frames
            self.one_shot = OneShotPolicy(self)
            self.continuous = ContinuousPolicy(self)
            self.continuous.late_frames = late

    @property
    def ranger(self):
        """Return the running D2 estimate (`RangeAccumulator`), None without ranging."""
        return None if self.ranging is None else self.ranging.ranger

    @property
    def late_frames(self) -> int:
        """Frames processed too late to predict from (`ContinuousPolicy`)."""
        return self.continuous.late_frames

    @property
    def z(self) -> float:
        """Z [m] of the target plane in use (the prism frame)."""
        return self.system.prisms.plane_separation + self.distance

    @property
    def predicted_pixel(self):
        """Where to look for the marker first."""
        return self.state.last_pixel

    @property
    def effect_time(self) -> float:
        """When the commands of the last `step` take effect [s]: its `now` + command_latency."""
        return self._effect

    def step(
        self, stamp: float, detection, angles, now: float | None = None
    ) -> tuple[Command | None, Observation]:
        """
        Process one frame.

        `detection` (u, v) or None, `angles` = (theta1, theta2, omega1, omega2) at the exposure
        time `stamp` [s].

        Parameters
        ----------
        stamp : float
            exposure time of the frame [s].
        detection
            the marker's pixel (u, v) [px], or None if not detected.
        angles
            prism angles [rad] (the encoder readings plus any calibrated offsets) and
            velocities [rad/s] at `stamp` (`AngleHistory.at`).
        now : float | None
            the time [s] of this call, on the clock of `stamp`; the command is for
            `now + command_latency`, when it takes effect.  None: `stamp`.

        Returns
        -------
        tuple[Command | None, Observation]
            (command, observation): the command to send, or None when the tracking law needs no new
            one (send `hold` then); the observation of the frame.

        """
        st = self.state
        if st.last_stamp is not None and 0.0 < stamp - st.last_stamp:
            # Smoothed, so that one dropped frame does not double the feed-forward horizon.
            interval = min(max(stamp - st.last_stamp, 0.005), 0.1)
            st.frame_interval += 0.2 * (interval - st.frame_interval)
        st.last_stamp = stamp
        self._effect = max(stamp, stamp if now is None else now) + self.settings.command_latency
        t1, t2, w1, w2 = angles
        obs = Observation(stamp=stamp, detected=detection is not None, theta1=t1, theta2=t2)
        current = (st.last_command.theta1, st.last_command.theta2) if st.last_command else (t1, t2)
        if detection is None:
            command = self.lost.step(stamp, obs, current, angles)
        else:
            command = self._seen(stamp, detection, obs, current, (w1, w2))
        obs.distance = self.distance
        if self.ranger is not None:
            obs.distance_estimate, obs.distance_sigma = self.ranger.distance, self.ranger.sigma
        return command, obs

    def _seen(self, stamp, detection, obs, current, omegas) -> Command | None:
        """Locate the marker, update the estimate, and let the mode's policy command."""
        st = self.state
        found_by_search = self.lost.found()
        cx, cy = self.system.camera.principal_point
        u, v = float(detection[0]), float(detection[1])
        obs.u, obs.v = u, v
        obs.error_u, obs.error_v = u - cx, v - cy
        obs.error = math.hypot(obs.error_u, obs.error_v)
        st.last_pixel = (u, v)
        st.last_seen = stamp
        self._locate(obs)
        self.estimator.update(stamp, obs.target_point[0], obs.target_point[1])
        if self.settings.mode == 'one_shot':
            if found_by_search:
                return self.one_shot.acquired(stamp, obs, current)
            return self.one_shot.step(stamp, obs, current, omegas)
        if self.ranging is not None:
            holding, command = self.ranging.continuous_step(stamp, obs, current, omegas)
            if holding:
                return command
        return self.continuous.step(stamp, obs, current)

    def _locate(self, obs) -> None:
        """Locate obs.target_point from its pixel and angles at the D2 in use."""
        p = locate(
            self.system, (obs.u, obs.v), obs.theta1, obs.theta2, distance=self.distance
        ).target_point
        obs.target_point = (float(p[0]), float(p[1]), float(p[2]))
        self.state.last_point = (obs.target_point[0], obs.target_point[1])

    # -- the context of the policies ---------------------------------------------------
    def aim(
        self, stamp, obs, current, point, ahead=None, horizon: float = 0.0, keep_status=False
    ) -> Command:
        """
        Command pointing at `point` (x, y) on the plane, to take effect at `stamp`.

        With `ahead`, the point `horizon` s later, the feed-forward velocities reach it.  The
        solver's status goes into `obs` unless `keep_status`.
        """
        cfg = self.settings
        x, y = point
        sol = self.solver.solve((x, y, self.z), current=current, method=cfg.method)
        w1 = w2 = 0.0
        if sol.status == Reach.OK and ahead is not None and horizon > 0.0:
            later = self.solver.solve(
                (ahead[0], ahead[1], self.z), current=(sol.theta1, sol.theta2),
                method=cfg.method,
            )
            if later.status == Reach.OK:
                w1 = (later.theta1 - sol.theta1) / horizon
                w2 = (later.theta2 - sol.theta2) / horizon
        fastest = max(abs(w1), abs(w2))
        if not keep_status:
            obs.status = TrackStatus(sol.status)
            obs.iterations, obs.residual = sol.iterations, sol.residual
            obs.required_velocity = fastest
        if fastest > cfg.max_velocity:
            scale = cfg.max_velocity / fastest
            w1, w2 = w1 * scale, w2 * scale
            obs.status_text = (
                f'target needs {math.degrees(fastest):.0f} deg/s, motors give '
                f'{math.degrees(cfg.max_velocity):.0f} deg/s (restricted region)'
            )
        if sol.status != Reach.OK and not keep_status:
            obs.status_text = (
                f'target unreachable ({sol.status}); pointing at the closest reachable point'
            )
        command = Command(sol.theta1, sol.theta2, w1, w2, stamp)  # stamp: when it takes effect
        obs.command_theta1, obs.command_theta2 = command.theta1, command.theta2
        self.state.last_command = command
        return command

    def switch(self, obs, current) -> Command:
        """Command the other solution set of the present pointing (the ranging baseline)."""
        sol = self.solver.solve(
            (obs.target_point[0], obs.target_point[1], self.z),
            current=current,
            method=self.settings.method,
        )
        obs.status_text = 'ranging: switching to the other solution set'
        return self.command_angles(sol.alternative[0], sol.alternative[1], obs)

    def command_angles(self, theta1: float, theta2: float, obs) -> Command:
        """Command the prisms to theta1, theta2 [rad] at rest, to take effect at `effect_time`."""
        command = Command(theta1, theta2, 0.0, 0.0, self._effect)
        obs.command_theta1, obs.command_theta2 = theta1, theta2
        self.state.last_command = command
        return command

    def relocate(self, obs) -> None:
        """
        Ranging: commit the newest distance estimate and locate obs.target_point with it.

        Points on the plane scale with D2, so the target's motion restarts from this one.
        """
        assert self.ranger is not None
        self.distance = self.ranger.distance
        self._locate(obs)
        self.restart_motion(obs.stamp, obs.target_point)

    def restart_motion(self, stamp: float, point) -> None:
        """Restart the target estimate from `point` located at `stamp`."""
        self.estimator.reset()
        self.estimator.update(stamp, point[0], point[1])

    def hold(self, stamp: float) -> Command | None:
        """
        Return the last command once more, stamped `stamp`, for a frame that needs no new one.

        `stamp` is when it takes effect (`effect_time`).

        The stages stop when commands stop coming (`motion.CommandInput`), so a command goes out
        with every frame.  It holds where the last one's reference ends.
        """
        last = self.state.last_command
        if last is None:
            return None
        dt = min(max(stamp - last.stamp, 0.0), MAX_EXTRAPOLATION)
        return Command(
            last.theta1 + last.omega1 * dt, last.theta2 + last.omega2 * dt, 0.0, 0.0, stamp
        )
