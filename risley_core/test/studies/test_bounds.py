"""The lower bound on the pointing error that the stage limits allow (studies.bounds)."""

import math

import numpy as np
import pytest
from risley_core.control import paper_dynamic_path, TargetPath, TrackerSettings
from risley_core.optics import project, Solver
from risley_core.simulation import LoopSettings, simulate
from risley_core.studies.bounds import causal_corner_bound, pointing_lower_bound

VMAX, AMAX = math.radians(150.0), math.radians(3000.0)


def sampled(path, step=1e-3):
    times = np.arange(0.0, path.duration + 0.5, step)
    return times, np.array([path.at(t)[:2] for t in times])


def test_a_path_within_the_limits_costs_nothing(system):
    """Trapezoidal moves at 200 mm/s need 133 deg/s and finite acceleration: no error."""
    path = TargetPath('waypoints', paper_dynamic_path(), speed=0.2, loop=False, acceleration=0.5)
    times, points = sampled(path)
    bound = pointing_lower_bound(system, Solver(system.prisms), times, points, VMAX, AMAX)
    assert bound.rmse_px < 0.01
    assert path.corner_times() == ()


@pytest.mark.slow
def test_instant_corners_bound_is_feasible_and_its_error_is_the_true_one(system):
    path = TargetPath('waypoints', paper_dynamic_path(), speed=0.2, loop=False)
    times, points = sampled(path)
    solver = Solver(system.prisms)
    for bound in (
        pointing_lower_bound(system, solver, times, points, VMAX, AMAX),
        causal_corner_bound(system, solver, times, points, path.corner_times(), VMAX, AMAX),
    ):
        h = times[1] - times[0]
        velocity = np.diff(bound.angles, axis=0) / h
        acceleration = np.diff(bound.angles, 2, axis=0) / h**2
        assert np.abs(velocity).max() <= VMAX * (1 + 1e-5)
        assert np.abs(acceleration).max() <= AMAX * (1 + 1e-5)
        assert np.abs(velocity[0]).max() < 1e-6  # from rest
        # The linearised error against the exact projection, where it is large.
        cx, cy = system.camera.principal_point
        worst = np.argsort(bound.errors_px)[-20:]
        for k in worst:
            u, v = project(system, (*points[k], system.target_plane_z), *bound.angles[k])
            assert math.hypot(u - cx, v - cy) == pytest.approx(bound.errors_px[k], rel=0.05,
                                                               abs=0.05)
    assert bound.rmse_px > 1.0  # the causal one: corners cost pixels at 200 mm/s


@pytest.mark.slow
def test_no_foreknowledge_and_learning_late_cost_more_and_no_loop_beats_the_bounds(system):
    path = TargetPath('waypoints', paper_dynamic_path(), speed=0.2, loop=False)
    times, points = sampled(path)
    solver = Solver(system.prisms)
    ahead = pointing_lower_bound(system, solver, times, points, VMAX, AMAX).rmse_px
    late = [causal_corner_bound(system, solver, times, points, path.corner_times(), VMAX,
                                AMAX, delay=d).rmse_px for d in (0.0, 0.01, 0.02)]
    assert ahead <= late[0] * (1 + 1e-3) and late[0] < late[1] < late[2]
    x, y, _ = path.at(0.0)
    s = solver.solve((x, y, system.target_plane_z))
    records = simulate(system, system, path,
                       LoopSettings(duration=path.duration + 0.5,
                                    start_angles=(s.theta1, s.theta2)),
                       TrackerSettings())
    loop = math.sqrt(np.nanmean([r.error_px**2 for r in records]))
    assert loop > late[0] > ahead
