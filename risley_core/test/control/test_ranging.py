"""Ranging: D2 triangulated from the exit-point baseline of two prism orientations."""

import math

import numpy as np
import pytest
from risley_core.apps.ranging_study import pair_for_target
from risley_core.control import (
    distance_jacobian,
    RangeAccumulator,
    RangingError,
    TargetPath,
    Tracker,
    TrackerSettings,
    triangulate,
)
from risley_core.optics import perturbed, project, Solver, System
from risley_core.simulation import LoopSettings, simulate


def observations(system, point, angle_sets):
    out = []
    for angles in angle_sets:
        pix = project(system, point, *angles)
        assert pix is not None
        out.append((pix[0], pix[1], *angles))
    return out


def both_sets(system, point):
    return pair_for_target(system, Solver(system.prisms), point)


def test_noiseless_observations_give_the_point_exactly(system):
    d1 = system.prisms.plane_separation
    point = np.array([0.11, -0.04, d1 + 1.3])
    a, b = both_sets(system, point)
    # Two solution sets, plus an orientation where the point is seen off centre.
    obs = observations(system, point, [a, b, (a[0] + 0.1, a[1] - 0.05)])
    for refine in (False, True):
        est = triangulate(system, obs, refine=refine)
        assert np.max(np.abs(est.point - point)) < 1e-9
        assert est.distance == pytest.approx(1.3, abs=1e-9)
    assert est.rms_reprojection < 1e-6
    assert 3e-3 < est.baseline < 12e-3  # a few mm: M4 moves by up to ~5.4 mm each way


def test_uncertainty_matches_finite_differences_and_monte_carlo(system):
    d1 = system.prisms.plane_separation
    point = np.array([0.09, 0.06, d1 + 1.0])
    obs = np.array(observations(system, point, both_sets(system, point)))
    sigma = 0.1
    est = triangulate(system, obs, sigma_px=sigma)
    # First order by brute force: central differences of the whole estimator (1e-3 px).
    fd = sigma * np.linalg.norm(distance_jacobian(system, obs, step=1e-3))
    assert fd == pytest.approx(est.sigma_distance, rel=1e-3)
    rng = np.random.default_rng(7)
    samples = []
    for _ in range(300):
        noisy = obs.copy()
        noisy[:, :2] += rng.normal(0.0, sigma, (len(obs), 2))
        samples.append(triangulate(system, noisy, sigma_px=sigma).distance)
    spread = float(np.std(samples, ddof=1))
    # 300 samples: the standard deviation itself is known to about 4 %.
    assert spread == pytest.approx(est.sigma_distance, rel=0.2)
    assert abs(np.mean(samples) - 1.0) < 4 * spread / math.sqrt(len(samples)) + 1e-3


def test_uncertainty_grows_as_distance_squared_over_baseline(system):
    d1 = system.prisms.plane_separation
    cx, cy = system.camera.principal_point
    ratios = []
    for d2 in (0.5, 1.0, 2.0, 5.0):
        r = d2 * math.tan(math.radians(8.0))  # same pointing direction at every distance
        point = (r * math.cos(0.6), r * math.sin(0.6), d1 + d2)
        a, b = both_sets(system, point)
        est = triangulate(System(system.prisms, system.camera, d2), [(cx, cy, *a), (cx, cy, *b)])
        ratios.append(est.sigma_distance * est.baseline / d2**2)
        assert est.sigma_distance > 0.0
    sigmas_scale = np.asarray(ratios)
    assert sigmas_scale.max() / sigmas_scale.min() < 1.3  # sigma ~ k D2^2 / baseline


def test_bad_input_is_a_clear_error(system):
    d1 = system.prisms.plane_separation
    point = (0.1, 0.05, d1 + 1.0)
    a, _ = both_sets(system, point)
    one = observations(system, point, [a])
    with pytest.raises(RangingError, match='at least two'):
        triangulate(system, one)
    with pytest.raises(RangingError, match='parallel'):
        triangulate(system, one + one)  # the same ray twice
    with pytest.raises(RangingError, match='finite'):
        triangulate(system, [(math.nan, 1.0, 0.0, 0.0), one[0]])


def test_accumulator_agrees_with_triangulation_and_pools_targets(system):
    d1 = system.prisms.plane_separation
    solver = Solver(system.prisms)
    acc = RangeAccumulator(system, prior_distance=1.0, prior_sigma=100.0, sigma_px=0.1)
    info = 0.0
    for xy in ((0.1, 0.05), (-0.08, 0.07)):
        point = (*xy, d1 + 2.5)
        obs = observations(system, point, pair_for_target(system, solver, point))
        for o in obs:
            acc.add(*o)
        info += triangulate(system, obs).sigma_distance ** -2
        acc.new_segment()
    assert acc.distance == pytest.approx(2.5, abs=1e-6)
    # Two targets on one plane: information adds up.
    assert acc.sigma == pytest.approx(info**-0.5, rel=0.02)


@pytest.mark.slow
@pytest.mark.parametrize('mode', ['one_shot', 'continuous'])
def test_tracker_in_ranging_mode_finds_the_true_distance(system, mode):
    """
    Check that the tracker in ranging mode finds the true distance.

    Configure D2 = 1 m, true 2 m: render + detect in the loop, the tracker switches solution sets
    once and converges to the true D2 within its stated uncertainty.
    """
    true = perturbed(system, target_distance=1.0)
    target = (0.2, 0.1)
    path = TargetPath('static', (target,), dwell=3.0, loop=False)
    s = Solver(true.prisms).solve((*target, true.target_plane_z))
    tracker = Tracker(system, settings=TrackerSettings(mode=mode, ranging=True))
    records = simulate(
        system,
        true,
        path,
        LoopSettings(duration=2.5, start_angles=(s.theta1, s.theta2)),
        tracker.settings,
        tracker=tracker,
    )
    est, sigma = tracker.ranger.distance, tracker.ranger.sigma
    assert abs(tracker.distance - est) < sigma  # the tracker uses the (committed) estimate
    assert sigma < 0.05  # from the prior's 1 m to centimetres
    # 3 sigma, plus the centroid bias of the detector (about 0.1 px, not random).
    assert abs(est - 2.0) < 3 * sigma + 0.01
    assert records[-1].error_px < 0.5
    # Without ranging the one-shot adjustment misses by many pixels at the wrong D2.
    if mode == 'one_shot':
        s2 = Solver(true.prisms).solve((0.15, -0.12, true.target_plane_z))
        wrong = simulate(
            system,
            true,
            TargetPath('static', ((0.15, -0.12), target), dwell=1.5, loop=False),
            LoopSettings(duration=2.99, start_angles=(s2.theta1, s2.theta2)),
            TrackerSettings(mode='one_shot'),
        )
        assert wrong[-1].error_px > 3.0


@pytest.mark.slow
def test_continuous_ranging_keeps_its_estimate_when_a_static_target_starts_moving(system):
    """
    At 5 m (configured 1 m) the target rests, then accelerates away.

    The frames from the other solution set are taken only if the marker stayed on its pixel, so a
    target that starts moving during a switch does not pass for parallax (it used to pull the
    estimate to 3.1 m).
    """
    from risley_core.apps.ranging_study import _HoldThenPath
    from risley_core.control import paper_dynamic_path

    true = perturbed(system, target_distance=4.0)
    points = tuple((5 * x, 5 * y) for x, y in paper_dynamic_path())
    path = _HoldThenPath(
        TargetPath('waypoints', points, speed=0.25, acceleration=2.5, loop=False), hold=3.0
    )
    x, y, _ = path.at(0.0)
    s = Solver(true.prisms).solve((x, y, true.target_plane_z))
    tracker = Tracker(system, settings=TrackerSettings(ranging=True))
    records = simulate(
        system,
        true,
        path,
        LoopSettings(duration=4.5, start_angles=(s.theta1, s.theta2)),
        tracker.settings,
        tracker=tracker,
    )
    est, sigma = tracker.ranger.distance, tracker.ranger.sigma
    assert sigma < 0.15
    assert abs(est - 5.0) < 3 * sigma + 0.05, (est, sigma)
    assert abs(tracker.distance - 5.0) < 0.2  # the estimate in use
    moving = [r.error_px for r in records if r.stamp > 3.5]
    assert np.sqrt(np.mean(np.square(moving))) < 2.0


def test_the_best_pair_search_says_none_for_a_point_no_orientation_images(system):
    from risley_core.apps.ranging_study import _best_pair_search

    # 37 deg off axis: beyond the pair's 10.5 deg plus the camera's half field (19 deg corner)
    far = (0.8, 0.0, system.target_plane_z)
    assert _best_pair_search(system, far, steps=12) is None
    near = (0.1, 0.05, system.target_plane_z)
    baseline, parallax, pair = _best_pair_search(system, near, steps=12)
    assert baseline > 0.0 and len(pair) == 2
