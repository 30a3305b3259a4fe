"""The tracking law's policies, each driven alone through a recording context (no loop)."""

from dataclasses import dataclass, field
import math

import pytest
from risley_core.control import (
    Command,
    ContinuousPolicy,
    LostPolicy,
    Observation,
    OneShotPolicy,
    TargetState,
    TrackerSettings,
    TrackStatus,
)
from risley_core.optics import Solver


@dataclass
class State:
    last_seen: float | None = None
    last_point: tuple | None = None
    last_command: Command | None = None
    frame_interval: float = 1.0 / 30.0


class LineEstimator:
    """A target at (0.1 + 0.05 t, 0.02) [m]."""

    def at(self, t):
        return TargetState(0.1 + 0.05 * t, 0.02, 0.05, 0.0)

    def reset(self):
        self.was_reset = True


@dataclass
class Context:
    """What a policy sees of the tracker; records every command it asks for."""

    settings: TrackerSettings
    system: object = None
    solver: object = None
    distance: float = 1.0
    effect_time: float = 0.0
    ranging: object = None
    window_bounds: object = None  # the whole sensor
    state: State = field(default_factory=State)
    estimator: LineEstimator = field(default_factory=LineEstimator)
    calls: list = field(default_factory=list)

    def aim(self, stamp, obs, current, point, ahead=None, horizon=0.0, keep_status=False):
        self.calls.append(('aim', stamp, tuple(point), ahead, horizon))
        self.state.last_command = Command(0.0, 0.0, 0.0, 0.0, stamp)
        return self.state.last_command

    def command_angles(self, theta1, theta2, obs):
        self.calls.append(('angles', theta1, theta2))
        self.state.last_command = Command(theta1, theta2, 0.0, 0.0, self.effect_time)
        return self.state.last_command


def frame(stamp, u=700.0, v=500.0, point=(0.1, 0.02, 1.067)):
    return Observation(stamp=stamp, detected=True, u=u, v=v, target_point=point)


AT_REST, MOVING = (0.0, 0.0), (0.5, 0.0)


def test_one_shot_adjusts_once_per_target_and_sees_a_jump_while_it_settles():
    ctx = Context(TrackerSettings(mode='one_shot'))
    policy = OneShotPolicy(ctx)
    assert policy.step(0.0, frame(0.0), None, AT_REST) is not None  # the first target
    obs = frame(0.1)
    assert policy.step(0.1, obs, None, AT_REST) is None and obs.status_text == 'adjusting'
    assert policy.step(0.2, frame(0.2, 680), None, MOVING) is None  # the adjustment runs
    for t in (0.3, 0.4, 0.5):  # at rest where it ended: holding
        obs = frame(t, 679.5, 511.5)
        assert policy.step(t, obs, None, AT_REST) is None
    assert obs.status_text == 'holding after one adjustment'
    assert len(ctx.calls) == 1
    # The marker moves by 10 px with the prisms at rest: a new target.
    assert policy.step(0.6, frame(0.6, 689.5, 511.5), None, AT_REST) is not None
    # It moves again 0.05 s later, within settle_time of that command: still seen.
    assert policy.step(0.65, frame(0.65, 720.0, 530.0), None, AT_REST) is not None
    assert len(ctx.calls) == 3


def test_one_shot_aims_at_once_at_a_marker_the_search_found_then_adjusts_at_rest():
    ctx = Context(TrackerSettings(mode='one_shot'))
    policy = OneShotPolicy(ctx)
    obs = frame(1.0, 1200.0, 300.0)
    assert policy.acquired(1.0, obs, None) is not None and 'search' in obs.status_text
    assert policy.step(1.1, frame(1.1, 900.0, 400.0), None, MOVING) is None
    assert policy.step(1.5, frame(1.5, 682.0, 510.0), None, AT_REST) is not None
    assert len(ctx.calls) == 2


def test_continuous_commands_the_prediction_for_when_it_takes_effect():
    ctx = Context(TrackerSettings(), effect_time=1.025)
    policy = ContinuousPolicy(ctx)
    policy.step(1.0, frame(1.0), None)
    (kind, stamp, point, ahead, horizon), = ctx.calls
    assert kind == 'aim' and stamp == 1.025 and horizon == pytest.approx(1 / 30)
    assert point == pytest.approx((0.1 + 0.05 * 1.025, 0.02))
    assert ahead == pytest.approx((0.1 + 0.05 * (1.025 + 1 / 30), 0.02))
    # A frame processed 0.3 s after its exposure: no command, counted.
    ctx.effect_time = 1.3
    obs = frame(1.0)
    assert policy.step(1.0, obs, None) is None and policy.late_frames == 1
    assert 'max_prediction' in obs.status_text
    # Without feed-forward: the located target, at the exposure, no velocity.
    ctx.settings = TrackerSettings(feed_forward=False)
    policy.step(2.0, frame(2.0, point=(0.12, 0.03, 1.067)), None)
    assert ctx.calls[-1] == ('aim', 2.0, (0.12, 0.03), None, 0.0)


def test_lost_holds_then_searches_the_field_of_regard_then_gives_up(system):
    settings = TrackerSettings(lost_hold_time=0.1, search_time=1.0)
    ctx = Context(settings, system=system, solver=Solver(system.prisms),
                  distance=system.target_distance, effect_time=0.0)
    ctx.state.last_seen, ctx.state.last_point = 0.0, (0.1, 0.02)
    ctx.state.last_command = Command(0.3, -0.4, 0.0, 0.0, 0.0)
    policy = LostPolicy(ctx)
    angles = (0.3, -0.4, 0.0, 0.0)
    obs = Observation(stamp=0.05, detected=False)
    assert policy.step(0.05, obs, None, angles) is None and obs.status is TrackStatus.LOST
    obs = Observation(stamp=0.2, detected=False)
    command = policy.step(0.2, obs, None, angles)
    assert obs.status is TrackStatus.SEARCHING and command is not None
    assert ctx.calls[-1][0] == 'angles' and ctx.estimator.was_reset
    assert 'field of regard' in obs.status_text
    obs = Observation(stamp=1.5, detected=False)
    assert policy.step(1.5, obs, None, angles) is None and 'search ended' in obs.status_text
    assert policy.found() is True and policy.found() is False


def test_a_marker_never_seen_is_searched_for_without_end(system):
    ctx = Context(TrackerSettings(search_time=0.5), system=system,
                  solver=Solver(system.prisms), distance=system.target_distance)
    policy = LostPolicy(ctx)
    for t in (0.0, 10.0, 100.0):
        obs = Observation(stamp=t, detected=False)
        assert policy.step(t, obs, None, (0.0, math.pi, 0.0, 0.0)) is not None
        assert obs.status is TrackStatus.SEARCHING and obs.status_text.startswith('no marker seen')


def test_search_settings_set_while_tracking_act_on_the_running_search(system):
    """
    Check that the dwell and stage limits set while tracking reach a search made before.

    A new margin makes a new field of regard.  (The search kept the settings it was first
    made with: `ros2 param set` of tracker.search_dwell_frames, search_margin_px or the stage
    limits did nothing once the tracker had searched.)
    """
    from dataclasses import replace

    ctx = Context(TrackerSettings(search_dwell_frames=2), system=system,
                  solver=Solver(system.prisms), distance=system.target_distance)
    policy = LostPolicy(ctx)
    angles = (0.0, math.pi, 0.0, 0.0)
    frames_per_look: dict[int, int] = {}
    for k in range(26):
        if k == 10:  # looking at look 5 (frames 8, 9)
            ctx.settings = replace(ctx.settings, search_dwell_frames=4, max_acceleration=1.0)
        obs = Observation(stamp=k / 30, detected=False)
        command = policy.step(obs.stamp, obs, None, angles)
        angles = (command.theta1, command.theta2, 0.0, 0.0)  # an ideal stage, there at once
        look = int(obs.status_text.split('look ')[1].split(',')[0])
        frames_per_look[look] = frames_per_look.get(look, 0) + 1
    # From the present look on (the last one cut by the end of the frames).
    assert frames_per_look == {1: 2, 2: 2, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 8: 4, 9: 2}
    assert policy._search.max_acceleration == 1.0
    field = policy._search.field
    ctx.settings = replace(ctx.settings, search_margin_px=10.0)
    policy.step(1.0, Observation(stamp=1.0, detected=False), None, angles)
    assert policy._search.field is not field and policy._search.field.margin_px == 10.0


def test_a_prepared_search_traces_no_field_of_regard_when_the_marker_is_lost(system, monkeypatch):
    """
    Check that `prepare` makes the fields of regard, for each window, before a loss needs them.

    Tracing one takes 0.1-0.3 s; made at the first loss (as before), it delayed the first look
    of the live tracker by that much (the first jump of `risley bench --graph --jumps`
    re-acquired 0.3 s later than the others).
    """
    from risley_core.control import policies

    made = []

    class Counted(policies.FieldOfRegard):

        def __init__(self, *args, **kwargs):
            made.append(args[-1] if len(args) > 4 else kwargs.get('bounds'))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(policies, 'FieldOfRegard', Counted)
    ctx = Context(TrackerSettings(lost_hold_time=0.0), system=system,
                  solver=Solver(system.prisms), distance=system.target_distance)
    policy = LostPolicy(ctx)
    roi = (552.0, 384.0, 807.0, 639.0)
    policy.prepare([None, roi])
    assert made == [None, roi]
    angles = (0.0, math.pi, 0.0, 0.0)
    for k, bounds in enumerate((None, roi, None, roi)):
        ctx.window_bounds = bounds
        obs = Observation(stamp=k / 30, detected=False)
        assert policy.step(obs.stamp, obs, None, angles) is not None
        assert obs.status is TrackStatus.SEARCHING
        cam = system.camera
        assert policy._search.field.bounds == (bounds or (0, 0, cam.width - 1, cam.height - 1))
    assert made == [None, roi]  # no field traced at the loss, none traced twice
    ctx.distance = 2.0 * system.target_distance  # another plane: a field of its own
    policy.step(1.0, Observation(stamp=1.0, detected=False), None, angles)
    assert len(made) == 3 and policy._search.field.distance == ctx.distance
