"""Rendering (the simulator's camera), projection and marker detection."""

import math

import cv2
import numpy as np
import pytest
from risley_core.imaging import MarkerDetector, Renderer
from risley_core.optics import locate, project


@pytest.fixture(scope='module')
def renderer(system):
    return Renderer(system)


def test_project_inverts_locate(system):
    rng = np.random.default_rng(5)
    for _ in range(20):
        u, v = rng.uniform(0, 1359), rng.uniform(0, 1023)
        t1, t2 = rng.uniform(-4, 4, 2)
        point = locate(system, (u, v), t1, t2).target_point
        pu, pv = project(system, point, t1, t2)
        assert (pu, pv) == pytest.approx((u, v), abs=1e-5)


def test_project_of_a_point_outside_the_view_is_off_the_sensor(system):
    far = project(system, (3.0, 0.0, 1.067), 0.0, 0.0)
    # Either no pixel sees it or the pixel lies far outside the 1360 x 1024 sensor.
    assert far is None or not (0 <= far[0] < 1360 and 0 <= far[1] < 1024)


def test_rendered_marker_is_detected_where_it_projects(system, renderer):
    detector = MarkerDetector()
    rng = np.random.default_rng(11)
    errors = []
    for _ in range(15):
        t1, t2 = rng.uniform(-3, 3, 2)
        pixel = (rng.uniform(150, 1210), rng.uniform(150, 870))
        centre = locate(system, pixel, t1, t2).target_point
        frame = renderer.render(t1, t2, centre[:2])
        assert frame.shape == (1024, 1360) and frame.dtype == np.uint8
        found = detector.detect(frame)
        assert found is not None
        errors.append(math.hypot(found.u - pixel[0], found.v - pixel[1]))
    # Sub-pixel: the centroid of the imaged disc sits within 0.15 px of the image of
    # its centre (noise, pixelation and the perspective shift of a tilted view).
    assert max(errors) < 0.15


def test_background_interpolation_is_far_below_a_pixel(renderer):
    for angles in [(0.0, 0.0), (1.0, -2.0), (2.5, 2.5)]:
        assert renderer.interpolation_error(*angles) < 0.05


def test_no_marker_means_no_detection(renderer):
    assert MarkerDetector().detect(renderer.render(0.3, 0.2, None)) is None


def test_detector_rejects_blobs_that_are_not_the_marker():
    image = np.full((400, 400), 30, np.uint8)
    cv2.rectangle(image, (20, 200), (220, 210), 240, -1)  # a bright bar
    cv2.circle(image, (0, 50), 20, 240, -1)  # a disc cut by the border
    assert MarkerDetector().detect(image) is None
    cv2.circle(image, (300, 300), 15, 240, -1)
    cv2.circle(image, (100, 100), 15, 240, -1)
    found = MarkerDetector().detect(image, near=(290, 310))
    assert (found.u, found.v) == pytest.approx((300, 300), abs=0.05)
    found = MarkerDetector().detect(image, near=(90, 90))
    assert (found.u, found.v) == pytest.approx((100, 100), abs=0.05)


def test_marker_cut_by_the_search_window_is_found_in_the_whole_frame():
    image = np.full((600, 800), 30, np.uint8)
    cv2.circle(image, (400, 300), 25, 240, -1)
    detector = MarkerDetector()
    # Window centred 150 px away: the disc straddles the window's edge.
    for near in [(250, 300), (400, 150), (560, 450)]:
        found = detector.detect(image, near=near)
        assert (found.u, found.v) == pytest.approx((400, 300), abs=0.05)


def test_detector_needs_a_2d_image():
    with pytest.raises(ValueError, match='2-D'):
        MarkerDetector().detect(np.zeros((10, 10, 3), np.uint8))
