"""
The tracking law: from a marker detection to a prism command (paper Fig. 8, 16).

Per frame: the marker's pixel and the prism angles at the frame's exposure time give
the target point on the plane at D2 (`trace.locate`); the solver turns a target
point into prism angles.  Two modes:

* ``one_shot`` (the static experiment, Sec. 4.1): once the prisms stand still, one
  adjustment per new target; a target counts as new when, with the prisms at rest,
  its image moves more than `new_target_px` from where it rested after the last
  adjustment.
* ``continuous`` (the dynamic experiment, Sec. 4.2): every frame, the target's
  velocity on the plane is estimated from the last observations (least-squares line,
  constant velocity) and sent as feed-forward: the command is the solution for the
  target at the exposure time, stamped with that time, plus the prism velocities that
  keep up with the target.  Motors extrapolate the setpoint along the feed-forward
  (`motion.Reference`), which covers the loop latency.  Velocities beyond the motor
  limit are clipped and flagged.

Ranging (`ranging`, `risley_core.control.ranging`): D2 is estimated instead of trusted.
At-rest frames of a static target are rays (M4, A4) from different exit points when
the prisms stand at different orientations; the running estimate (a Gaussian prior at
the configured D2 with a standard deviation of D2 itself, then the triangulation of
every static target on the one plane) replaces D2 in `locate` and the solver.  To
create the baseline, once per static target while sigma(D2) / D2 > `ranging_goal`,
the tracker moves the prisms to the other solution set of the same pointing, observes
again and re-aims with the new estimate (one_shot: up to three commands for that
target instead of one; later targets on the plane need no switch).

Lost target: hold for `lost_hold_time`, then a widening spiral search on the plane
around the last position for `search_time`, then hold with status ``lost``.  A
marker never seen is looked for by a spiral sweep over the whole reachable annulus.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
import math

from risley_core.control.motion import MAX_EXTRAPOLATION
from risley_core.control.ranging import RangeAccumulator
from risley_core.optics.geometry import System
from risley_core.optics.solve import Solver, STATUS_BLIND_ZONE, STATUS_OK, STATUS_OUT_OF_RANGE
from risley_core.optics.trace import locate

__all__ = [
    'TrackerSettings',
    'Command',
    'Observation',
    'Tracker',
    'AngleHistory',
    'STATUS_CODES',
    'STATUS_LOST',
    'STATUS_SEARCHING',
]

# What an observation says about the target: the solver's reachability statuses and the
# tracker's own.  The one table of their codes on the wire; test_tracking.py checks it
# against the STATUS_* constants of risley_msgs/msg/TrackerObservation.msg.
STATUS_LOST = 'lost'  # no marker; holding or the search ended
STATUS_SEARCHING = 'searching'  # a search pattern runs
STATUS_CODES = {
    STATUS_OK: 0,
    STATUS_BLIND_ZONE: 1,
    STATUS_OUT_OF_RANGE: 2,
    STATUS_LOST: 3,
    STATUS_SEARCHING: 4,
}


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
    velocity_window: float = 0.2  # [s] of observations for the velocity estimate
    maneuver_threshold: float = 0.5e-3  # [m] prediction miss that restarts the estimate
    feed_forward: bool = True
    new_target_px: float = 3.0  # one_shot: marker motion at rest that means a new target [px]
    settle_velocity: float = math.radians(0.5)  # one_shot: prisms at rest below [rad/s]
    settle_time: float = 0.2  # one_shot: wait at least this after a command [s]
    lost_hold_time: float = 0.5  # [s]
    search_time: float = 5.0  # [s]
    search_radius_rate: float = 0.02  # [m/s] growth of the search spiral
    search_angular_rate: float = 2.0  # [rad/s] of the search spiral
    ranging: bool = False  # estimate D2 from the prisms' baseline (see the module docstring)
    ranging_sigma_px: float = 0.1  # ranging: detection noise assumed [px]
    ranging_goal: float = 0.02  # ranging: switch solution sets while sigma(D2) / D2 exceeds this
    ranging_frames: int = 5  # ranging: at-rest frames observed per orientation
    ranging_static_rate: float = 2e-3  # ranging: a target slower than this [rad/s] is static

    def __post_init__(self) -> None:
        if self.mode not in ('continuous', 'one_shot'):
            raise ValueError(f"tracker mode {self.mode!r} must be 'continuous' or 'one_shot'")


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
    status: str = STATUS_OK  # a key of STATUS_CODES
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
        """Return the status as its code on the wire (`STATUS_CODES`)."""
        return STATUS_CODES[self.status]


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
    history: list[tuple[float, float, float]] = field(default_factory=list)  # (t, x, y)
    last_seen: float | None = None
    last_pixel: tuple[float, float] | None = None
    last_command: Command | None = None
    adjusted: bool = False  # one_shot: an adjustment for the current target was made
    waiting_since: float | None = None  # one_shot: exposure stamp of the last command
    acquire_start: float | None = None  # when the sweep for a never-seen marker began
    held_pixel: tuple[float, float] | None = None  # one_shot: marker pixel after adjusting
    range_phase: str | None = None  # ranging: None, "aimed", "switched" or "final"
    range_frames: int = 0  # ranging: at-rest frames at the present orientation
    switch_since: float | None = None  # ranging (continuous): stamp of the set switch
    switched: bool = False  # ranging (continuous): this static target had its switch
    # ranging (continuous): frames (u, v, theta1, theta2) at the other set, until they agree
    pending: list[tuple[float, float, float, float]] = field(default_factory=list)


class Tracker:
    """
    Turns observations into commands; holds no ROS state.

    Parameters
    ----------
    system : System
        the model the tracker believes (nominal or calibrated).
    solver : Solver | None
        the inverse solver; None: `Solver(system.prisms)`.
    settings : TrackerSettings | None
        the tracking law; None: `TrackerSettings()`.

    """

    def __init__(
        self, system: System, solver: Solver | None = None, settings: TrackerSettings | None = None
    ):
        self.system = system
        self.solver = solver or Solver(system.prisms)
        self.settings = settings or TrackerSettings()
        self.state = _State()
        cfg = self.settings
        self.ranger = (
            RangeAccumulator(
                system, system.target_distance, system.target_distance, cfg.ranging_sigma_px
            )
            if cfg.ranging
            else None
        )

        self.distance = system.target_distance  # D2 in use [m]; ranging: the committed estimate

    def _commit(self) -> None:
        """
        Ranging: use the running estimate from now on.

        Points on the plane scale with D2, so the velocity history restarts.
        """
        assert self.ranger is not None
        self.distance = self.ranger.distance
        del self.state.history[:-1]

    @property
    def _z(self) -> float:
        return self.system.prisms.plane_separation + self.distance

    @property
    def predicted_pixel(self):
        """Where to look for the marker first."""
        return self.state.last_pixel

    def step(self, stamp: float, detection, angles) -> tuple[Command | None, Observation]:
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

        Returns
        -------
        tuple[Command | None, Observation]
            (command, observation): the command to send, or None when the tracking law needs no new
            one (send `hold` then); the observation of the frame.

        """
        command, obs = self._step(stamp, detection, angles)
        obs.distance = self.distance
        if self.ranger is not None:
            obs.distance_estimate, obs.distance_sigma = self.ranger.distance, self.ranger.sigma
        return command, obs

    def _step(self, stamp: float, detection, angles) -> tuple[Command | None, Observation]:
        st, cfg = self.state, self.settings
        t1, t2, w1, w2 = angles
        obs = Observation(stamp=stamp, detected=detection is not None, theta1=t1, theta2=t2)
        current = (st.last_command.theta1, st.last_command.theta2) if st.last_command else (t1, t2)
        if detection is None:
            return self._lost(stamp, obs, current)
        cx, cy = self.system.camera.principal_point
        u, v = float(detection[0]), float(detection[1])
        obs.u, obs.v = u, v
        obs.error_u, obs.error_v = u - cx, v - cy
        obs.error = math.hypot(obs.error_u, obs.error_v)
        st.last_pixel = (u, v)
        st.last_seen = stamp
        point = locate(self.system, (u, v), t1, t2, distance=self.distance).target_point
        obs.target_point = (float(point[0]), float(point[1]), float(point[2]))
        if len(st.history) >= 2:
            # A target that turns or starts misses the constant-velocity prediction:
            # keep only the newest point, so the estimate follows within two frames.
            vx, vy = self._velocity()
            t0, x0, y0 = st.history[-1]
            miss = math.hypot(x0 + vx * (stamp - t0) - point[0], y0 + vy * (stamp - t0) - point[1])
            if miss > cfg.maneuver_threshold:
                del st.history[:-1]
        st.history.append((stamp, obs.target_point[0], obs.target_point[1]))
        while st.history and st.history[0][0] < stamp - cfg.velocity_window:
            st.history.pop(0)
        if cfg.mode == 'one_shot':
            return self._one_shot(stamp, obs, current, (w1, w2))
        if self.ranger is not None and self._range_continuous(stamp, obs, current, (w1, w2)):
            return (None if st.switch_since != stamp else st.last_command), obs
        vx, vy = self._velocity() if cfg.feed_forward else (0.0, 0.0)
        return self._aim(stamp, obs, current, vx, vy), obs

    def _velocity(self) -> tuple[float, float]:
        h = self.state.history
        if len(h) < 2:
            return 0.0, 0.0
        t0 = h[-1][0]
        ts = [t - t0 for t, _, _ in h]
        mt = sum(ts) / len(ts)
        den = sum((t - mt) ** 2 for t in ts)
        if den <= 0.0:
            return 0.0, 0.0
        mx = sum(x for _, x, _ in h) / len(h)
        my = sum(y for _, _, y in h) / len(h)
        vx = sum((t - mt) * (x - mx) for t, (_, x, _) in zip(ts, h)) / den
        vy = sum((t - mt) * (y - my) for t, (_, _, y) in zip(ts, h)) / den
        return vx, vy

    def _aim(self, stamp, obs, current, vx, vy) -> Command:
        """Command pointing at obs.target_point moving at (vx, vy) on the plane."""
        cfg = self.settings
        x, y, z = obs.target_point
        sol = self.solver.solve((x, y, z), current=current, method=cfg.method)
        w1 = w2 = 0.0
        if sol.status == STATUS_OK and (vx or vy):
            dt = 0.01
            ahead = self.solver.solve(
                (x + vx * dt, y + vy * dt, z), current=(sol.theta1, sol.theta2), method=cfg.method
            )
            if ahead.status == STATUS_OK:
                w1, w2 = (ahead.theta1 - sol.theta1) / dt, (ahead.theta2 - sol.theta2) / dt
        obs.status, obs.iterations, obs.residual = sol.status, sol.iterations, sol.residual
        fastest = obs.required_velocity = max(abs(w1), abs(w2))
        if fastest > cfg.max_velocity:
            scale = cfg.max_velocity / fastest
            w1, w2 = w1 * scale, w2 * scale
            obs.status_text = (
                f'target needs {math.degrees(fastest):.0f} deg/s, motors give '
                f'{math.degrees(cfg.max_velocity):.0f} deg/s (restricted region)'
            )
        if sol.status != STATUS_OK:
            obs.status_text = (
                f'target unreachable ({sol.status}); pointing at the closest reachable point'
            )
        command = Command(sol.theta1, sol.theta2, w1, w2, stamp)
        obs.command_theta1, obs.command_theta2 = command.theta1, command.theta2
        self.state.last_command = command
        return command

    def hold(self, stamp: float) -> Command | None:
        """
        Return the last command once more, stamped `stamp`, for a frame that needs no new one.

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

    def _one_shot(self, stamp, obs, current, omegas):
        st, cfg = self.state, self.settings
        moving = max(abs(omegas[0]), abs(omegas[1])) > cfg.settle_velocity
        if st.waiting_since is not None:
            # A command was sent: give the motors time to start, then wait for rest.
            if moving or stamp - st.waiting_since < cfg.settle_time:
                obs.status_text = 'adjusting'
                return None, obs
            st.waiting_since = None
        if moving:
            obs.status_text = 'prisms moving'
            return None, obs
        pixel = (obs.u, obs.v)
        if st.adjusted and st.held_pixel is None:
            st.held_pixel = pixel  # where the marker rests after the adjustment
        if st.adjusted and math.dist(pixel, st.held_pixel) <= cfg.new_target_px:
            if self.ranger is not None:
                return self._range_static(stamp, obs, current), obs
            obs.status_text = 'holding after one adjustment'
            return None, obs
        # First target, or the marker moved while the prisms stood still: a new target.
        if self.ranger is not None:
            self.ranger.new_segment()
            self.ranger.add(obs.u, obs.v, obs.theta1, obs.theta2)
            st.range_phase, st.range_frames = 'aimed', 0
            self._relocate(obs)
        command = self._aim(stamp, obs, current, 0.0, 0.0)
        st.adjusted = True
        st.held_pixel = None
        st.waiting_since = stamp
        obs.status_text = obs.status_text or 'one adjustment'
        return command, obs

    def _relocate(self, obs) -> None:
        """Commit the newest distance estimate and locate obs.target_point with it."""
        self._commit()
        p = locate(
            self.system, (obs.u, obs.v), obs.theta1, obs.theta2, distance=self.distance
        ).target_point
        obs.target_point = (float(p[0]), float(p[1]), float(p[2]))

    def _ranging_wanted(self) -> bool:
        assert self.ranger is not None
        return self.ranger.sigma > self.settings.ranging_goal * self.ranger.distance

    def _switch(self, stamp, obs, current) -> Command:
        """Command the other solution set of the present pointing (the baseline)."""
        sol = self.solver.solve(
            (obs.target_point[0], obs.target_point[1], self._z),
            current=current,
            method=self.settings.method,
        )
        command = Command(sol.alternative[0], sol.alternative[1], 0.0, 0.0, stamp)
        obs.command_theta1, obs.command_theta2 = command.theta1, command.theta2
        obs.status_text = 'ranging: switching to the other solution set'
        self.state.last_command = command
        return command

    def _range_static(self, stamp, obs, current):
        """
        Range in one_shot mode, the target at rest after a command.

        Observe, switch the solution set once if the distance is not known well enough, re-aim.
        """
        st, cfg = self.state, self.settings
        assert self.ranger is not None
        self.ranger.add(obs.u, obs.v, obs.theta1, obs.theta2)
        st.range_frames += 1
        obs.status_text = (
            f'ranging: D2 = {self.ranger.distance:.4f} +- {self.ranger.sigma:.4f} m; holding'
        )
        if st.range_phase is None or st.range_frames < cfg.ranging_frames:
            return None
        self._relocate(obs)
        if st.range_phase == 'aimed' and self._ranging_wanted():
            command = self._switch(stamp, obs, current)
            st.range_phase = 'switched'
        elif st.range_phase == 'switched':
            command = self._aim(stamp, obs, current, 0.0, 0.0)  # with the new estimate
            obs.status_text = f'ranging: re-aimed at D2 = {self.ranger.distance:.4f} m'
            st.range_phase = 'final'
        else:
            st.range_phase = None
            return None
        st.range_frames, st.held_pixel, st.waiting_since = 0, None, stamp
        return command

    def _range_continuous(self, stamp, obs, current, omegas) -> bool:
        """
        Range in continuous mode: collect at-rest frames of a static target.

        Switch the solution set once per static target.  True: send no tracking command
        (switching; the switch command itself is st.last_command stamped `stamp`).
        """
        st, cfg = self.state, self.settings
        assert self.ranger is not None
        at_rest = max(abs(omegas[0]), abs(omegas[1])) <= cfg.settle_velocity
        if st.switch_since is not None:
            if not at_rest or stamp - st.switch_since < cfg.settle_time:
                obs.status_text = 'ranging: switching to the other solution set'
                return True
            # Hold the other set for ranging_frames frames; they enter the estimate only
            # if the marker stayed on its pixel.  A target that started moving during
            # the switch would otherwise pass for parallax (at 5 m one such frame took
            # the estimate from 4.9 m to 3.1 m).
            frame = (obs.u, obs.v, obs.theta1, obs.theta2)
            tolerance = 4.0 * math.sqrt(2.0) * cfg.ranging_sigma_px
            if (
                st.pending
                and math.hypot(obs.u - st.pending[0][0], obs.v - st.pending[0][1]) > tolerance
            ):
                self._restart_segment()
                del st.history[:-1]
                return False
            st.pending.append(frame)
            if len(st.pending) < cfg.ranging_frames:
                obs.status_text = 'ranging: observing from the other solution set'
                return True
            for f in st.pending:
                self.ranger.add(*f)
            st.pending.clear()
            st.switch_since = None
            del st.history[:-1]  # the points seen while switching are no velocity
            self._adopt_moved_estimate(stamp, obs)
            return False
        vx, vy = self._velocity()
        static = math.hypot(vx, vy) <= cfg.ranging_static_rate * self.distance
        if not static:
            self._restart_segment()
            return False
        if not at_rest:
            return False
        self.ranger.add(obs.u, obs.v, obs.theta1, obs.theta2)
        st.range_frames += 1
        if st.range_frames == cfg.ranging_frames:
            if not st.switched and self._ranging_wanted():
                self._switch(stamp, obs, current)
                st.switched, st.switch_since, st.range_frames = True, stamp, 0
                return True
            else:
                self._adopt_moved_estimate(stamp, obs)
        return False

    def _restart_segment(self) -> None:
        """
        Restart the ranging segment in continuous ranging: the target moves (or may have).

        Close its segment and forget the switch made for it, with any frames not yet confirmed.
        """
        assert self.ranger is not None
        st = self.state
        self.ranger.new_segment()
        st.pending.clear()
        st.switched, st.switch_since, st.range_frames = False, None, 0

    def _adopt_moved_estimate(self, stamp, obs) -> None:
        """
        Adopt the moved estimate in continuous ranging once it has moved by more than its sigma.

        Use it from now on (obs and the newest velocity sample are located anew).
        """
        assert self.ranger is not None
        if abs(self.ranger.distance - self.distance) > self.ranger.sigma:
            self._relocate(obs)
            self.state.history[-1] = (stamp, obs.target_point[0], obs.target_point[1])

    def _acquire(self, stamp, obs, current):
        """Never seen: sweep a spiral over the whole reachable annulus, repeatedly."""
        st, cfg = self.state, self.settings
        if st.acquire_start is None:
            st.acquire_start = stamp
        annulus = self.solver.annulus(self.distance)
        span = annulus.outer_radius - annulus.inner_radius
        tau = stamp - st.acquire_start
        r = annulus.inner_radius + (cfg.search_radius_rate * tau) % span
        a = cfg.search_angular_rate * tau
        sol = self.solver.solve(
            (r * math.cos(a), r * math.sin(a), self._z), current=current, method=cfg.method
        )
        obs.status = STATUS_SEARCHING
        obs.status_text = f'no marker seen yet; spiral sweep at {r * 1e3:.0f} mm'
        st.last_command = Command(sol.theta1, sol.theta2, 0.0, 0.0, stamp)
        obs.command_theta1, obs.command_theta2 = sol.theta1, sol.theta2
        return st.last_command, obs

    def _lost(self, stamp, obs, current):
        st, cfg = self.state, self.settings
        if st.last_seen is None or not st.history:
            return self._acquire(stamp, obs, current)
        if self.ranger is not None:
            self._restart_segment()  # unseen, the target may move
            st.range_phase = None
        since = stamp - st.last_seen
        _, x0, y0 = st.history[-1]
        if since <= cfg.lost_hold_time:
            obs.status, obs.status_text = (
                STATUS_LOST,
                f'marker not seen for {since:.2f} s; holding',
            )
            if st.last_command is None or st.last_command.omega1 or st.last_command.omega2:
                sol = self.solver.solve((x0, y0, self._z), current=current, method=cfg.method)
                st.last_command = Command(sol.theta1, sol.theta2, 0.0, 0.0, stamp)
                return st.last_command, obs
            return None, obs
        tau = since - cfg.lost_hold_time
        if tau <= cfg.search_time:
            r = cfg.search_radius_rate * tau
            a = cfg.search_angular_rate * tau
            sol = self.solver.solve(
                (x0 + r * math.cos(a), y0 + r * math.sin(a), self._z),
                current=current,
                method=cfg.method,
            )
            obs.status, obs.status_text = (
                STATUS_SEARCHING,
                f'spiral search, radius {r * 1e3:.0f} mm',
            )
            st.last_command = Command(sol.theta1, sol.theta2, 0.0, 0.0, stamp)
            obs.command_theta1, obs.command_theta2 = sol.theta1, sol.theta2
            return st.last_command, obs
        obs.status, obs.status_text = STATUS_LOST, f'marker lost for {since:.1f} s; search ended'
        return None, obs
