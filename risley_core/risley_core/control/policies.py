"""
The tracking law's policies, one per concern; `tracking.Tracker` runs them.

* `OneShotPolicy`: one adjustment per static target (the static experiment, Sec. 4.1).
* `ContinuousPolicy`: every frame, the target predicted for when the command takes effect
  (the dynamic experiment, Sec. 4.2).
* `RangingPolicy`: D2 from the baseline of the two solution sets (`control.ranging`),
  within either of the two.
* `LostPolicy`: no marker: hold, then search (`control.search`), then lost.

A policy decides where to point and says why in the observation; the tracker, its
context, turns a point on the plane into a command (`Tracker.aim`, `Tracker.switch`) and
keeps what they share: the target estimator, the last command, where the marker was last
seen, the D2 in use.  Each policy holds only its own state, so it can be driven and
checked alone (test_policies.py drives them with a recording context).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

from risley_core.control.search import FieldOfRegard, Search
from risley_core.control.status import TrackStatus

__all__ = ['OneShotPolicy', 'ContinuousPolicy', 'RangingPolicy', 'LostPolicy']


class OneShotPolicy:
    """
    One adjustment per new target, once the prisms stand still (see `tracking`).

    A target is new when, with the prisms at rest, its image moves more than
    `new_target_px` from where it rested after the last adjustment, or between two frames.
    """

    def __init__(self, tracker):
        self.t = tracker
        self.adjusted = False  # an adjustment for the current target was made
        self.waiting_since: float | None = None  # exposure stamp of the last command
        self.held_pixel: tuple[float, float] | None = None  # marker pixel after adjusting
        self.rest_pixel: tuple[float, float] | None = None  # last frame's, prisms at rest

    def _commanded(self, stamp: float) -> None:
        self.held_pixel, self.waiting_since = None, stamp

    def step(self, stamp, obs, current, omegas):
        """Return the command for a frame with the marker, or None (hold)."""
        cfg, ranging = self.t.settings, self.t.ranging
        moving = max(abs(omegas[0]), abs(omegas[1])) > cfg.settle_velocity
        pixel = (obs.u, obs.v)
        # The marker moved between two frames with the prisms at rest: a new target, also
        # while waiting for an adjustment to start or settle (it would otherwise be taken
        # for where the old one rests).
        jumped = (
            not moving
            and self.rest_pixel is not None
            and math.dist(pixel, self.rest_pixel) > cfg.new_target_px
        )
        self.rest_pixel = None if moving else pixel
        if self.waiting_since is not None and not jumped:
            # A command was sent: give the motors time to start, then wait for rest.
            if moving or stamp - self.waiting_since < cfg.settle_time:
                obs.status_text = 'adjusting'
                return None
            self.waiting_since = None
        if moving:
            obs.status_text = 'prisms moving'
            return None
        if self.adjusted and self.held_pixel is None and not jumped:
            self.held_pixel = pixel  # where the marker rests after the adjustment
        if (
            self.adjusted
            and not jumped
            and math.dist(pixel, self.held_pixel) <= cfg.new_target_px
        ):
            if ranging is not None:
                command = ranging.static_step(stamp, obs, current)
                if command is not None:
                    self._commanded(stamp)
                return command
            obs.status_text = 'holding after one adjustment'
            return None
        # First target, or the marker moved while the prisms stood still: a new target.
        if ranging is not None:
            ranging.new_target(obs)
        command = self.t.aim(self.t.effect_time, obs, current, obs.target_point[:2])
        self.adjusted = True
        self._commanded(stamp)
        obs.status_text = obs.status_text or 'one adjustment'
        return command

    def acquired(self, stamp, obs, current):
        """
        Return the command for a marker the search found: aim at it at once, maybe moving.

        The adjustment proper follows at rest, as for any new target: the angles of a moving
        stage are interpolated, and a real camera blurs.
        """
        command = self.t.aim(self.t.effect_time, obs, current, obs.target_point[:2])
        self.adjusted = False
        self._commanded(stamp)
        obs.status_text = 'found by the search; aiming at it'
        return command


class ContinuousPolicy:
    """
    Track every frame: the target predicted for when the command takes effect.

    The command points at the estimator's prediction for the tracker's `effect_time`, with
    the prism velocities that reach its prediction one frame later (the motors follow that
    line between commands, `motion.Reference`).  A frame processed more than
    `max_prediction` after its exposure sends none; `feed_forward` false: the located
    target, no velocity.
    """

    def __init__(self, tracker):
        self.t = tracker
        self.late_frames = 0  # frames older than max_prediction when processed

    def step(self, stamp, obs, current):
        """Return the command for a frame with the marker, or None (hold)."""
        t, cfg = self.t, self.t.settings
        if not cfg.feed_forward:
            return t.aim(stamp, obs, current, obs.target_point[:2])
        effect = t.effect_time
        if effect - stamp > cfg.max_prediction:
            # Processed too late to predict from: the last command's reference goes on.
            self.late_frames += 1
            obs.status_text = (
                f'frame processed {effect - stamp:.3f} s after its exposure, more than '
                f'tracker.max_prediction = {cfg.max_prediction:g} s: no new command'
            )
            return None
        horizon = t.state.frame_interval
        now, later = t.estimator.at(effect), t.estimator.at(effect + horizon)
        return t.aim(effect, obs, current, (now.x, now.y), (later.x, later.y), horizon)


@dataclass
class _RangingState:
    phase: str | None = None  # one_shot: None, "aimed", "switched" or "final"
    frames: int = 0  # at-rest frames at the present orientation
    switch_since: float | None = None  # continuous: stamp of the set switch
    switched: bool = False  # continuous: this static target had its switch
    # continuous: frames (u, v, theta1, theta2) at the other set, until they agree
    pending: list[tuple[float, float, float, float]] = field(default_factory=list)


class RangingPolicy:
    """
    Estimate D2 from the baseline of the two solution sets (see `tracking`).

    Parameters
    ----------
    tracker
        the context (`tracking.Tracker`).
    ranger : RangeAccumulator
        the running estimate.

    """

    def __init__(self, tracker, ranger):
        self.t = tracker
        self.ranger = ranger
        self.s = _RangingState()

    def wanted(self) -> bool:
        """Tell whether D2 is known worse than `ranging_goal` (then switch to range)."""
        return self.ranger.sigma > self.t.settings.ranging_goal * self.ranger.distance

    def new_target(self, obs) -> None:
        """One-shot: a new static target; its first frame, and D2 committed."""
        self.ranger.new_segment()
        self.ranger.add(obs.u, obs.v, obs.theta1, obs.theta2)
        self.s.phase, self.s.frames = 'aimed', 0
        self.t.relocate(obs)

    def static_step(self, stamp, obs, current):
        """
        One-shot, the target at rest after a command: observe, switch once, re-aim.

        Returns the command, or None (hold).
        """
        s, cfg, t = self.s, self.t.settings, self.t
        self.ranger.add(obs.u, obs.v, obs.theta1, obs.theta2)
        s.frames += 1
        obs.status_text = (
            f'ranging: D2 = {self.ranger.distance:.4f} +- {self.ranger.sigma:.4f} m; holding'
        )
        if s.phase is None or s.frames < cfg.ranging_frames:
            return None
        t.relocate(obs)
        if s.phase == 'aimed' and self.wanted():
            command = t.switch(obs, current)
            s.phase = 'switched'
        elif s.phase == 'switched':
            command = t.aim(t.effect_time, obs, current, obs.target_point[:2])  # the new D2
            obs.status_text = f'ranging: re-aimed at D2 = {self.ranger.distance:.4f} m'
            s.phase = 'final'
        else:
            s.phase = None
            return None
        s.frames = 0
        return command

    def continuous_step(self, stamp, obs, current, omegas):
        """
        Continuous: collect at-rest frames of a static target; switch once per target.

        Returns (True, command or None) while it holds the tracking (switching or
        observing from the other set), else (False, None).
        """
        s, cfg, t = self.s, self.t.settings, self.t
        at_rest = max(abs(omegas[0]), abs(omegas[1])) <= cfg.settle_velocity
        if s.switch_since is not None:
            if not at_rest or stamp - s.switch_since < cfg.settle_time:
                obs.status_text = 'ranging: switching to the other solution set'
                return True, None
            # Hold the other set for ranging_frames frames; they enter the estimate only
            # if the marker stayed on its pixel.  A target that started moving during
            # the switch would otherwise pass for parallax (at 5 m one such frame took
            # the estimate from 4.9 m to 3.1 m).
            frame = (obs.u, obs.v, obs.theta1, obs.theta2)
            tolerance = 4.0 * math.sqrt(2.0) * cfg.ranging_sigma_px
            if (
                s.pending
                and math.hypot(obs.u - s.pending[0][0], obs.v - s.pending[0][1]) > tolerance
            ):
                self.restart_segment()
                t.restart_motion(stamp, obs.target_point)
                return False, None
            s.pending.append(frame)
            if len(s.pending) < cfg.ranging_frames:
                obs.status_text = 'ranging: observing from the other solution set'
                return True, None
            for f in s.pending:
                self.ranger.add(*f)
            s.pending.clear()
            s.switch_since = None
            t.restart_motion(stamp, obs.target_point)  # the switch's points are no motion
            self._adopt_moved_estimate(obs)
            return False, None
        motion = t.estimator.at(stamp)
        static = math.hypot(motion.vx, motion.vy) <= cfg.ranging_static_rate * t.distance
        if not static:
            self.restart_segment()
            return False, None
        if not at_rest:
            return False, None
        self.ranger.add(obs.u, obs.v, obs.theta1, obs.theta2)
        s.frames += 1
        if s.frames == cfg.ranging_frames:
            if not s.switched and self.wanted():
                command = t.switch(obs, current)
                s.switched, s.switch_since, s.frames = True, stamp, 0
                return True, command
            self._adopt_moved_estimate(obs)
        return False, None

    def restart_segment(self) -> None:
        """
        Close the target's segment: it moves (or may have).

        Forget the switch made for it, with any frames not yet confirmed.
        """
        self.ranger.new_segment()
        self.s.pending.clear()
        self.s.switched, self.s.switch_since, self.s.frames = False, None, 0

    def target_unseen(self) -> None:
        """Forget the static target: out of view, it may move meanwhile."""
        self.restart_segment()
        self.s.phase = None

    def _adopt_moved_estimate(self, obs) -> None:
        """Use the estimate from now on once it has moved by more than its sigma."""
        if abs(self.ranger.distance - self.t.distance) > self.ranger.sigma:
            self.t.relocate(obs)


class LostPolicy:
    """
    No marker in view: hold where it was, then search the field of regard, then lost.

    Hold for `lost_hold_time`, search (`control.search.Search`) for `search_time`, then hold
    with status lost; a marker never seen is searched for until it is.
    """

    def __init__(self, tracker):
        self.t = tracker
        self.search_since: float | None = None  # exposure of the first frame searched
        self._search: Search | None = None
        self._field_of: tuple = ()  # what the search's field of regard was made for
        # Fields of regard by what they were made for: tracing one takes 0.1-0.3 s, which a
        # search made at the first loss spent before its first look (`prepare`).
        self._fields: dict[tuple, FieldOfRegard] = {}

    def found(self) -> bool:
        """Tell whether the marker, now in view, was being searched for (and stop)."""
        was, self.search_since = self.search_since is not None, None
        return was

    def step(self, stamp, obs, current, angles):
        """Return the command for a frame without the marker, or None (hold)."""
        t, cfg = self.t, self.t.settings
        st = t.state
        if t.ranging is not None:
            t.ranging.target_unseen()
        if st.last_seen is None or st.last_point is None:
            return self._look(stamp, obs, angles, None)  # never seen: search for ever
        since = stamp - st.last_seen
        if since <= cfg.lost_hold_time:
            # A marker missed for a frame or two (occlusion, a bad frame): hold there.
            obs.status, obs.status_text = (
                TrackStatus.LOST,
                f'marker not seen for {since:.2f} s; holding',
            )
            last = st.last_command
            if last is None or last.omega1 or last.omega2:
                return t.aim(t.effect_time, obs, current, st.last_point, keep_status=True)
            return None
        if since - cfg.lost_hold_time <= cfg.search_time:
            return self._look(stamp, obs, angles, since)
        obs.status = TrackStatus.LOST
        obs.status_text = f'marker lost for {since:.1f} s; search ended'
        return None

    def _look(self, stamp, obs, angles, since):
        search = self._policy()
        if self.search_since is None:
            self.search_since = stamp
            search.restart()
            self.t.estimator.reset()  # the motion when it is found again is unknown
        t1, t2 = search.step(angles, self.t.state.frame_interval)
        obs.status = TrackStatus.SEARCHING
        seen = 'no marker seen yet' if since is None else f'marker not seen for {since:.1f} s'
        obs.status_text = (
            f'{seen}; searching: look {search.looks_made}, {search.coverage:.0%} of the '
            'field of regard seen'
        )
        return self.t.command_angles(t1, t2, obs)

    def prepare(self, windows) -> None:
        """Make the fields of regard for the present plane and each of `windows` (bounds)."""
        for bounds in windows:
            self._field(self._key(bounds))

    def _key(self, bounds) -> tuple:
        t = self.t
        return (t.distance, t.settings.search_margin_px, t.solver,
                None if bounds is None else tuple(bounds))

    def _field(self, key: tuple) -> FieldOfRegard:
        field = self._fields.get(key)
        if field is None:
            distance, margin, solver, bounds = key
            field = FieldOfRegard(self.t.system, solver, distance, margin, bounds)
            if len(self._fields) >= 4:  # e.g. ranging's planes: keep the newest few
                self._fields.pop(next(iter(self._fields)))
            self._fields[key] = field
        return field

    def _policy(self) -> Search:
        """
        Return the search for the plane in use, with the present settings.

        Made when first needed (it traces looks), again for another plane, margin, solver or
        window of the sensor (`Tracker.window_bounds`);
        the stage limits and the dwell set while tracking (`Tracker.reconfigure`) act on the
        running search at once, the dwell from the present look (they were kept as first
        made: a search setting set after the first search did nothing).
        """
        t, cfg = self.t, self.t.settings
        field_of = self._key(t.window_bounds)
        if self._search is None or field_of != self._field_of:
            self._search = Search(
                self._field(field_of), cfg.max_velocity, cfg.max_acceleration,
                cfg.search_dwell_frames,
            )
            self._field_of = field_of
        search = self._search
        search.max_velocity, search.max_acceleration = cfg.max_velocity, cfg.max_acceleration
        search.dwell_frames = cfg.search_dwell_frames
        return search
