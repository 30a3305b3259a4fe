"""The tracking law closed around the simulated camera and motors (no ROS)."""

import math

import numpy as np
import pytest
from risley_core.control import (
    AngleHistory,
    Axis,
    AxisLimits,
    paper_dynamic_path,
    paper_static_points,
    Reference,
    TargetPath,
    Tracker,
    TrackerSettings,
    unwrap_near,
)
from risley_core.optics import Solver
from risley_core.simulation import LoopSettings, simulate


def start_at(system, path):
    x, y, _ = path.at(0.0)
    s = Solver(system.prisms).solve((x, y, system.target_plane_z))
    return (s.theta1, s.theta2)


def rmse(values):
    v = np.asarray(values, float)
    return float(np.sqrt(np.nanmean(v**2)))


@pytest.mark.slow
def test_dynamic_tracking_at_50_mm_per_s_perfect_model(system):
    path = TargetPath('waypoints', paper_dynamic_path(), speed=0.05, loop=False, acceleration=0.5)
    records = simulate(
        system,
        system,
        path,
        LoopSettings(duration=path.duration, motor_rate=1000, start_angles=start_at(system, path)),
        TrackerSettings(),
    )
    errors = [r.error_px for r in records]
    assert all(r.detected is not None for r in records)
    assert rmse(errors) < 1.5
    assert np.nanmedian(errors) < 0.3


@pytest.mark.slow
def test_static_one_shot_makes_one_adjustment_per_target(system):
    points = paper_static_points(4)
    path = TargetPath('static', points, dwell=1.5, loop=False)
    records = simulate(
        system,
        system,
        path,
        LoopSettings(
            duration=path.duration - 0.01, motor_rate=1000, start_angles=start_at(system, path)
        ),
        TrackerSettings(mode='one_shot'),
    )
    commands = [(r.stamp, path.at(r.stamp)[2]) for r in records if r.commanded]
    # One command per target point, and after it the target sits at the centre.
    assert sorted(i for _, i in commands) == [0, 1, 2, 3]
    for i in range(4):
        last = [r.error_px for r in records if path.at(r.stamp)[2] == i][-1]
        assert last < 0.5


def test_one_shot_notices_a_new_target_close_to_the_last(system):
    """A target moved by 4 mm (about 10 px) still gets its own adjustment."""
    path = TargetPath('static', ((0.10, 0.05), (0.104, 0.05)), dwell=1.5, loop=False)
    records = simulate(
        system,
        system,
        path,
        LoopSettings(
            duration=path.duration - 0.01, motor_rate=1000, start_angles=start_at(system, path)
        ),
        TrackerSettings(mode='one_shot'),
    )
    assert sorted({path.at(r.stamp)[2] for r in records if r.commanded}) == [0, 1]
    assert records[-1].error_px < 0.5


def test_tracker_holds_then_searches_then_reports_lost(system):
    tracker = Tracker(system, settings=TrackerSettings(lost_hold_time=0.5, search_time=1.0))
    cx, cy = system.camera.principal_point
    cmd, obs = tracker.step(0.0, (cx + 20, cy), (0.3, -0.4, 0.0, 0.0))
    assert cmd is not None and obs.status == 'ok'
    _, obs = tracker.step(0.3, None, (0.3, -0.4, 0.0, 0.0))
    assert obs.status == 'lost' and 'holding' in obs.status_text
    cmd, obs = tracker.step(1.0, None, (0.3, -0.4, 0.0, 0.0))
    assert obs.status == 'searching' and cmd is not None
    cmd, obs = tracker.step(2.0, None, (0.3, -0.4, 0.0, 0.0))
    assert obs.status == 'lost' and 'search ended' in obs.status_text and cmd is None


def test_unreachable_target_gets_closest_pointing_and_status(system):
    tracker = Tracker(system)
    solver = Solver(system.prisms)
    s = solver.solve((0.0, 0.0, system.target_plane_z))  # blind zone: closest pointing
    cx, cy = system.camera.principal_point
    # The marker seen at the image centre with the prisms at that pointing lies on the
    # blind-zone edge; one seen a little towards the axis is inside the blind zone.
    _, obs = tracker.step(0.0, (cx, cy), (s.theta1, s.theta2, 0.0, 0.0))
    assert obs.status in ('ok', 'blind_zone')
    inside = [obs]
    for du in (-40, 40):
        for dv in (-40, 40):
            inside.append(tracker.step(0.1, (cx + du, cy + dv), (s.theta1, s.theta2, 0.0, 0.0))[1])
    assert any(o.status == 'blind_zone' for o in inside)
    assert all(math.isfinite(o.command_theta1) for o in inside)


def test_angle_history_interpolates_and_refuses_to_guess_far(system):
    h = AngleHistory()
    h.add(0.0, 0.0, 1.0, 1.0, 0.0)
    h.add(0.01, 0.01, 1.0, 1.0, 0.0)
    assert h.at(0.005) == pytest.approx((0.005, 1.0, 1.0, 0.0))
    assert h.at(0.02) == pytest.approx((0.02, 1.0, 1.0, 0.0))  # 10 ms extrapolation
    assert h.at(0.5) is None and h.at(-0.5) is None


def test_axis_respects_limits_and_reaches_the_setpoint():
    limits = AxisLimits(math.radians(150), math.radians(3000))
    axis = Axis(limits)
    peak = 0.0
    for _ in range(3000):
        axis.step(0.001, 2.0)
        peak = max(peak, abs(axis.velocity))
    assert peak <= limits.max_velocity + 1e-12
    assert axis.position == pytest.approx(2.0, abs=1e-4)


def test_reference_extrapolates_then_holds():
    ref = Reference(1.0, 0.5, 10.0, max_extrapolation=0.2)
    assert ref.at(10.1) == pytest.approx((1.05, 0.5))
    assert ref.at(11.0) == pytest.approx((1.1, 0.0))
    # A command stamped for when it takes effect may arrive early: followed along its velocity.
    assert ref.at(9.9) == pytest.approx((0.95, 0.5))
    assert ref.at(9.0) == pytest.approx((0.9, 0.5))  # by max_extrapolation at most


def test_command_input_checks_clamps_and_times_out():
    from risley_core.control import CommandInput, CommandRejectedError

    ci = CommandInput(max_velocity=2.0, command_timeout=0.25)
    assert ci.references(10.0) is None  # no command yet: stop
    assert ci.accept((1.0, -1.0), (1e9, 0.5), 10.0, 10.01) is True  # clamped
    r1, r2 = ci.references(10.05)
    assert (r1.velocity, r2.velocity) == (2.0, 0.5) and ci.clamped == 1
    assert r1.at(11.0) == pytest.approx((1.0 + 2.0 * 0.1, 0.0))  # 0.1 s along it, then held
    assert ci.references(10.2) is not None
    assert ci.references(10.26) is None and ci.stale and ci.timeouts == 1
    assert ci.references(10.3) is None and ci.timeouts == 1  # counted once
    for angles, velocities, stamp, why in (
        ((math.nan, 0.0), (0.0, 0.0), 20.0, 'finite'),
        ((2e6, 0.0), (0.0, 0.0), 20.0, 'beyond'),
        ((0.0, 0.0), (0.0, 0.0), 20.5, 'future'),
        ((0.0, 0.0), (0.0, 0.0), 19.0, 'stale'),
    ):
        with pytest.raises(CommandRejectedError, match=why):
            ci.accept(angles, velocities, stamp, 20.0)
    assert ci.accepted == 1 and ci.unstamped == 0
    ci.accept(
        (7.0, -7.0), (0.0, 0.0), 0.0, 30.0, measured=(0.5, -0.5)
    )  # unstamped: now, and counted; unwrapped
    assert ci.unstamped == 1
    r1, r2 = ci.references(30.1)
    assert (r1.stamp, r1.angle, r2.angle) == pytest.approx(
        (30.0, 7.0 - 2 * math.pi, -7.0 + 2 * math.pi)
    )


def test_tracker_hold_repeats_the_last_command_at_rest(system):
    from risley_core.control import Command

    tracker = Tracker(system)
    assert tracker.hold(1.0) is None
    tracker.state.last_command = Command(0.3, -0.2, 1.0, -2.0, 5.0)
    held = tracker.hold(5.02)
    assert (held.theta1, held.theta2) == pytest.approx((0.32, -0.24))
    assert (held.omega1, held.omega2, held.stamp) == (0.0, 0.0, 5.02)
    assert tracker.hold(9.0).theta1 == pytest.approx(0.3 + 1.0 * 0.1)  # where the reference ends


def test_unwrap_never_turns_a_full_circle():
    assert unwrap_near(-math.pi + 0.01, math.pi - 0.01) == pytest.approx(math.pi + 0.01)
    assert unwrap_near(0.2 + 6 * math.pi, 0.1) == pytest.approx(0.2)
    assert unwrap_near(math.pi, 0.0) == pytest.approx(-math.pi)  # the tie, one way


def test_target_paths_are_continuous_and_documented_modes():
    path = TargetPath('waypoints', paper_dynamic_path(), speed=0.05, acceleration=0.5, loop=False)
    ts = np.linspace(0, path.duration, 4000)
    xy = np.array([path.at(t)[:2] for t in ts])
    step = np.hypot(*np.diff(xy, axis=0).T)
    assert step.max() <= 0.05 * (ts[1] - ts[0]) * 1.001  # never faster than `speed`
    assert path.at(0)[:2] == pytest.approx(paper_dynamic_path()[0])
    assert path.at(path.duration)[:2] == pytest.approx(paper_dynamic_path()[-1])
    circle = TargetPath('circle', center=(0.1, 0.0), radius=0.03, speed=0.05)
    assert math.dist(circle.at(1.234)[:2], (0.1, 0.0)) == pytest.approx(0.03)
    eight = TargetPath('figure_eight', center=(0.1, 0.0), radius=0.03, speed=0.05)
    assert eight.at(0.0)[:2] == pytest.approx((0.1, 0.0))
    with pytest.raises(ValueError, match='target.mode'):
        TargetPath('zigzag')


def test_path_start_is_found_from_late_samples():
    from risley_core.studies.scoring import path_start_time

    path = TargetPath('waypoints', paper_dynamic_path(), speed=0.05, acceleration=0.5, loop=False)
    start = 12.345
    # Samples at 30 Hz, the first 1.3 s after the path began (a late listener).
    samples = [(t, *path.at(t - start)[:2]) for t in np.arange(start + 1.3, start + 5.0, 1 / 30)]
    assert path_start_time(samples, path) == pytest.approx(start, abs=1e-6)
    static = TargetPath('static', ((0.1, 0.0), (0.0, 0.1), (0.05, 0.05)), dwell=1.5, loop=False)
    samples = [(t, *static.at(t - start)[:2]) for t in np.arange(start + 0.4, start + 4.0, 1 / 30)]
    assert path_start_time(samples, static) == pytest.approx(start, abs=1 / 30)
    with pytest.raises(ValueError, match='never moved'):
        path_start_time([(1.0, *path.at(0.0)[:2])], path)


def test_status_codes_are_those_of_the_observation_message():
    """
    Check that the status codes are those of the observation message.

    One enum of the statuses (risley_core.control.status.TrackStatus): the message's STATUS_*
    constants must be its members' names and codes, its values their names in lower case
    (the observation's text), and every solver status one of them.
    """
    import re

    from paper import ROOT
    from risley_core.control import TrackStatus
    from risley_core.optics import Reach

    text = (ROOT / 'risley_msgs' / 'msg' / 'TrackerObservation.msg').read_text()
    constants = {
        m.group(1): int(m.group(2))
        for m in re.finditer(r'^uint8 STATUS_([A-Z_]+) = (\d+)', text, re.M)
    }
    assert {s.name: s.code for s in TrackStatus} == constants
    assert [s.value for s in TrackStatus] == [s.name.lower() for s in TrackStatus]
    assert {TrackStatus(r).name for r in Reach} == {r.name for r in Reach}


def test_angle_history_says_what_became_of_each_sample():
    """Tell the caller whether a sample was added, ignored as out of order, or restarted."""
    h = AngleHistory(horizon=2.0)
    assert h.add(10.0, 0.0, 0.0) == 'added'
    assert h.add(10.01, 0.1, 0.0) == 'added'
    assert h.add(10.005, 0.2, 0.0) == 'out_of_order' and h.newest == 10.01
    assert h.add(5.0, 0.3, 0.0) == 'restarted' and h.newest == 5.0


def test_reconfigure_takes_new_settings_between_frames(system):
    from dataclasses import replace

    tracker = Tracker(system, settings=TrackerSettings())
    tracker.continuous.late_frames = 3
    kalman = tracker.estimator
    one_shot = tracker.one_shot
    # Settings read at each frame: the same estimator and policies go on.
    tracker.reconfigure(replace(tracker.settings, search_time=2.0))
    assert tracker.estimator is kalman and tracker.one_shot is one_shot
    assert tracker.settings.search_time == 2.0
    # A new estimator setting restarts the estimate; a new mode starts its policy afresh.
    tracker.reconfigure(replace(tracker.settings, jerk_density=5.0, mode='one_shot'))
    assert tracker.estimator is not kalman and tracker.one_shot is not one_shot
    assert tracker.late_frames == 3  # the count on /diagnostics goes on
    tracker.reconfigure(replace(tracker.settings, estimator='line_fit'))
    assert type(tracker.estimator).__name__ == 'LineFitEstimator'
    with pytest.raises(ValueError, match='ranging'):
        tracker.reconfigure(replace(tracker.settings, ranging=True))
    assert not tracker.settings.ranging


def test_angle_history_shifts_with_new_offsets():
    h = AngleHistory()
    h.add(0.0, 0.1, 0.2, 1.0, 2.0)
    h.add(0.01, 0.11, 0.22, 1.0, 2.0)
    h.shift(0.5, -0.5)
    assert h.at(0.005) == pytest.approx((0.605, -0.29, 1.0, 2.0))
