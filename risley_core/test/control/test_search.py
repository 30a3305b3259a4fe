"""The search for a marker out of view, and the target estimators (no ROS)."""

import dataclasses
import math

import numpy as np
import pytest
from risley_core.apps.loop_study import jump_study
from risley_core.control import (
    FieldOfRegard,
    KalmanEstimator,
    LineFitEstimator,
    move_time,
    paper_dynamic_path,
    Search,
    TargetPath,
    TrackerSettings,
)
from risley_core.imaging import AcquisitionSettings
from risley_core.optics import Solver
from risley_core.simulation import LoopSettings, simulate

VMAX, AMAX = math.radians(150.0), math.radians(3000.0)


def test_move_time_is_time_optimal_and_takes_the_shorter_way():
    # 90 deg at 150 deg/s after 0.05 s of ramp each way: d / v + v / a.
    assert move_time((0.0, 0.0), (math.pi / 2, 0.0), VMAX, AMAX) == pytest.approx(
        math.pi / 2 / VMAX + VMAX / AMAX
    )
    # Too short to reach full speed: a triangle, 2 sqrt(d / a).
    assert move_time((0.0, 0.0), (0.0, 0.01), VMAX, AMAX) == pytest.approx(
        2.0 * math.sqrt(0.01 / AMAX)
    )
    # Only the angle modulo 2 pi matters: 350 deg is 10 deg the other way.
    assert move_time((0.0, 0.0), (math.radians(350.0), 0.0), VMAX, AMAX) == pytest.approx(
        move_time((0.0, 0.0), (math.radians(10.0), 0.0), VMAX, AMAX)
    )


def test_a_wide_camera_sees_the_whole_field_of_regard_from_one_look(system):
    """The paper's camera (+-11.7 x +-15.3 deg) against the pair's 10.5 deg deflection."""
    field = FieldOfRegard(system, Solver(system.prisms), system.target_distance)
    best = field.covers.mean(axis=1).max()
    assert best == 1.0
    # Near zero deflection (theta2 = theta1 + pi) nearly all of it is in view ...
    assert field.view(0.0, math.pi).mean() > 0.95
    # ... and at full deflection (prisms aligned) not the opposite rim.
    assert field.view(0.0, 0.0).mean() < 0.8
    # A sample the camera sees is imaged inside the margin: check a few by projection.
    from risley_core.optics import project

    seen = np.flatnonzero(field.view(0.4, 0.4 + 2.0))[::40]
    for i in seen:
        x, y = field.samples[i]
        u, v = project(system, (x, y, field.z), 0.4, 0.4 + 2.0)
        m = field.margin_px - 8.0  # the hull of a 17 x 13 grid cuts corners a little
        assert m <= u <= system.camera.width - 1 - m and m <= v <= system.camera.height - 1 - m


def test_a_narrow_camera_search_tiles_the_field_of_regard(system):
    """With a 50 mm lens (+-4 x +-5 deg) no look sees everything: the plan visits several."""
    camera = dataclasses.replace(system.camera, focal_length=0.05)
    narrow = dataclasses.replace(system, camera=camera)
    field = FieldOfRegard(narrow, Solver(narrow.prisms), narrow.target_distance)
    assert field.covers.mean(axis=1).max() < 0.5
    search = Search(field, VMAX, AMAX, dwell_frames=1)
    angles = (0.0, 0.0)
    looks = set()
    for _ in range(200):  # perfect stages: each look is reached at once
        goal = search.step((*angles, 0.0, 0.0))
        looks.add((round(goal[0], 6), round(goal[1], 6)))
        angles = goal
        if search.passes:
            break
    assert search.passes == 1, 'the whole field was seen'
    assert len(looks) >= 4
    assert field.covers.any(axis=0).all(), 'every sample lies in some look'


@pytest.mark.slow
@pytest.mark.parametrize('distance', [0.8, 2.0])
def test_one_shot_finds_targets_that_jumped_out_of_view_and_adjusts(system, distance):
    """
    Check that every static point is found and adjusted soon after its jump, in view or not.

    Distances not configured anywhere, points on near-opposite rims (`risley loop --jumps`);
    the bound is the stages' own time for the move (`move_time`, both solution sets) plus
    0.5 s for noticing, searching and settling.
    """
    rows = jump_study(system, distance, (VMAX, AMAX))
    for row in rows:
        assert row['settled_s'] <= row['fastest_move_s'] + 0.5, row
        assert row['final_px'] < 0.3, row
    assert sum(not r['in_view'] for r in rows) >= 3, 'jumps out of view were tried'


@pytest.mark.slow
def test_through_the_acquisition_policy_jumps_out_of_the_window_are_found_as_fast(system):
    """
    Check the window policy in the loop: each jump found and adjusted as soon after its move.

    Tracking through a 256 px window once held, the whole sensor again when the marker is
    lost (0.05 s of reconfiguration each way): every point settled within the stages' fastest
    move + 0.3 s (measured 0.13-0.23 s after it, the whole sensor throughout 0.07-0.27 s).
    """
    rows = jump_study(system, 0.8, (VMAX, AMAX), acquisition=AcquisitionSettings())
    for row in rows:
        assert row['settled_s'] <= row['fastest_move_s'] + 0.3, row
        assert row['final_px'] < 0.3, row
        # each point held through the window at last, after the whole sensor found it
        assert row['ends_windowed'] and 0 < row['windowed_frames'] < 54, row


def test_kalman_estimator_follows_constant_acceleration_and_restarts_on_a_jump():
    est = KalmanEstimator(measurement_sigma=1e-6)
    for k in range(30):
        t = k / 30.0
        assert est.update(t, 0.01 + 0.05 * t + 0.25 * t * t, -0.02) is False
    ahead = est.at(1.0 + 1 / 30.0)
    t = 1.0 + 1 / 30.0
    assert ahead.x == pytest.approx(0.01 + 0.05 * t + 0.25 * t * t, abs=2e-5)
    assert ahead.vx == pytest.approx(0.05 + 0.5 * t, abs=2e-3)
    assert ahead.ax == pytest.approx(0.5, abs=0.05)
    assert est.update(t, 0.2, 0.1) is True  # 18 cm off: a new motion
    assert est.at(t).x == pytest.approx(0.2) and est.at(t).vx == 0.0
    assert est.restarts == 1


def test_line_fit_estimator_is_the_old_constant_velocity_law():
    est = LineFitEstimator(window=0.2)
    for k in range(10):
        est.update(k / 30.0, 0.05 * k / 30.0, 0.0)
    assert est.at(0.5).vx == pytest.approx(0.05)
    assert est.at(0.5).x == pytest.approx(0.025)
    assert est.at(0.5).ax == 0.0


@pytest.mark.slow
def test_kalman_predicting_to_the_effect_time_tracks_closer_than_the_line_fit(system):
    """The choice of default, in the in-process loop at 200 mm/s on the experiment's path."""
    path = TargetPath('waypoints', paper_dynamic_path(), speed=0.2, loop=False, acceleration=0.5)
    x, y, _ = path.at(0.0)
    s = Solver(system.prisms).solve((x, y, system.target_plane_z))
    loop = LoopSettings(duration=path.duration, start_angles=(s.theta1, s.theta2),
                        detection_noise=0.1)
    errors = {}
    for estimator in ('kalman', 'line_fit'):
        records = simulate(system, system, path, loop, TrackerSettings(estimator=estimator))
        errors[estimator] = float(np.sqrt(np.nanmean([r.error_px**2 for r in records])))
    assert errors['kalman'] < 0.6 * errors['line_fit'], errors
    assert errors['kalman'] < 1.5, errors
