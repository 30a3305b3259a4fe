"""
Regions of interest and binning: the pixel mapping, the renderer's window, the loop through one.

The mapping is checked against CameraInfo's definition (REP 104) by hand-worked pixels; the
windowed renderer against the full-frame render of the same scene; the loop through a
central window against the full-frame loop on the same path.
"""

import math

import numpy as np
import pytest
from risley_core.control import paper_dynamic_path, TargetPath, TrackerSettings
from risley_core.imaging import MarkerDetector, Renderer, RenderSettings, SensorWindow
from risley_core.optics import locate_batch
from risley_core.simulation import LoopSettings, simulate

SENSOR = (1360, 1024)


def test_pixel_centres_map_as_camera_info_defines_them():
    window = SensorWindow.from_roi((100, 40, 64, 32), (2, 4), SENSOR)
    assert window.image_size == (32, 8)
    # Image pixel (0, 0) is the mean of sensor pixels 100..101 x 40..43: centre (100.5, 41.5).
    assert window.to_sensor(0, 0) == (100.5, 41.5)
    assert window.to_sensor(31, 7) == (100 + 62 + 0.5, 40 + 28 + 1.5)
    assert window.to_image(*window.to_sensor(3.25, 6.5)) == pytest.approx((3.25, 6.5))
    assert window.bounds == (100.5, 41.5, 162.5, 69.5)
    # CameraInfo's defaults: roi all zeros and binning 0 are the whole sensor.
    assert SensorWindow.from_roi((0, 0, 0, 0), (0, 0), SENSOR).is_full(SENSOR)
    assert SensorWindow.from_roi((8, 0, 0, 0), (1, 1), SENSOR).width == SENSOR[0] - 8


@pytest.mark.parametrize(
    'roi, binning, words',
    [
        ((1300, 0, 100, 10), (1, 1), 'does not fit'),
        ((0, 0, 99, 10), (2, 1), 'width 99 is not a multiple of the binning 2'),
        ((3, 0, 100, 12), (1, 4), None),
    ],
)
def test_a_window_off_the_sensor_or_the_binning_is_named(roi, binning, words):
    problem = SensorWindow.from_roi(roi, binning, SENSOR).problem(SENSOR)
    assert problem == words if words is None else words in problem


def _scene(system, u=700.0, v=500.0):
    th1, th2 = math.radians(30.0), math.radians(100.0)
    hit = locate_batch(system, np.array([u]), np.array([v]), th1, th2).target_point[0]
    return th1, th2, hit[:2]


@pytest.mark.parametrize('binning', [(1, 1), (2, 2), (4, 4)])
def test_a_windowed_render_is_the_full_one_cut_and_binned(system, binning):
    th1, th2, marker = _scene(system)
    settings = RenderSettings(noise_sigma=0.0)
    full = Renderer(system, settings).render(th1, th2, marker).astype(float)
    window = SensorWindow(520, 384, 320, 256, *binning)
    image = Renderer(system, settings, window).render(th1, th2, marker).astype(float)
    bx, by = binning
    w, h = window.image_size
    assert image.shape == (h, w)
    cut = full[384:640, 520:840].reshape(h, by, w, bx).mean(axis=(1, 3))
    # The background is interpolated from a coarse trace on the window's own grid, the
    # marker traced exactly: the same scene to a few grey levels, the marker's centre to
    # a hundredth of a pixel.
    assert np.abs(image - cut).mean() < 1.0
    detector = MarkerDetector()
    a = detector.detect(full.astype(np.uint8))
    b = detector.detect(image.astype(np.uint8))
    assert window.to_sensor(b.u, b.v) == pytest.approx((a.u, a.v), abs=0.1 * max(binning))
    assert (a.u, a.v) == pytest.approx((700.0, 500.0), abs=0.1)


def test_the_loop_through_a_central_window_tracks_as_the_full_frame(system, solver):
    path = TargetPath(
        'waypoints', paper_dynamic_path(), speed=0.05, acceleration=0.5, loop=False
    )
    x, y, _ = path.at(0.0)
    start = solver.solve((x, y, system.target_plane_z))
    settings = LoopSettings(
        duration=path.duration, start_angles=(start.theta1, start.theta2), detection_noise=0.2
    )
    rmse = {}
    for name, window in (
        ('full', None),
        ('roi', SensorWindow(520, 384, 320, 256)),
        ('binned', SensorWindow(360, 256, 640, 512, 2, 2)),
    ):
        records = simulate(
            system, system, path, settings, TrackerSettings(),
            renderer=Renderer(system, window=window),
        )
        errors = np.array([r.error_px for r in records if r.stamp > 1.0])
        assert np.isfinite(errors).all() and len(errors) > 200
        rmse[name] = float(np.sqrt(np.mean(errors**2)))
    # Measured: full 0.99, ROI 0.99, binned 0.98 px (the detection noise dominates).
    assert rmse['roi'] == pytest.approx(rmse['full'], rel=0.10), rmse
    assert rmse['binned'] == pytest.approx(rmse['full'], rel=0.10), rmse
