"""The tracker and camera/camera_info: read as image_geometry reads it; checked, used or not."""

import math

import pytest
from rclpy.parameter import Parameter
from risley_core.config import load_parameters, system_from_parameters
from risley_ros.topics import camera_from_info, camera_info_from
from risley_tracker_node.tracker_node import TrackerNode
from suite import CONFIG

pytestmark = pytest.mark.graph


def tracker(context, mode):
    return TrackerNode(context=context, start_parameter_services=False,
                       parameter_overrides=[Parameter('tracker.camera_info', value=mode)])


def lens_info(camera, shift=(3.0, -2.0), d=(-0.1, 0.02, 1e-4, 0.0, 0.0)):
    info = camera_info_from(camera)
    info.k[2] += shift[0]
    info.k[5] += shift[1]
    info.d = list(d)
    return info


def test_camera_info_round_trips_through_the_camera_model(system):
    cam = system.camera
    assert camera_from_info(camera_info_from(cam), cam) == cam
    read = camera_from_info(lens_info(cam), cam)
    assert read.principal_point == pytest.approx((cam.principal_point[0] + 3.0,
                                                  cam.principal_point[1] - 2.0))
    assert read.distortion_model == 'plumb_bob' and read.distortion[0] == -0.1
    assert read.focal_length == pytest.approx(cam.focal_length, rel=1e-15)


@pytest.mark.parametrize('change, words', [
    (lambda i: setattr(i, 'width', 640), ['640x1024', 'camera.width/height']),
    (lambda i: i.k.__setitem__(4, i.k[0] * 1.01), ['square pixels']),
    (lambda i: i.k.__setitem__(0, math.nan), ['not a camera matrix']),
    (lambda i: setattr(i, 'distortion_model', 'equidistant'), ["'equidistant'", 'plumb_bob']),
    (lambda i: setattr(i, 'd', [0.1, 0.0]), ['2 coefficients']),
])
def test_a_camera_info_this_model_cannot_take_is_refused_saying_why(system, change, words):
    info = camera_info_from(system.camera)
    change(info)
    with pytest.raises(ValueError) as exc:
        camera_from_info(info, system.camera)
    assert all(w in str(exc.value) for w in words), str(exc.value)


def test_check_counts_a_differing_camera_info_and_keeps_the_model(context, system):
    node = tracker(context, 'check')
    try:
        before = node.system.camera
        node.on_camera_info(camera_info_from(before))  # the same: nothing said
        assert 'camera_info_differs' not in node.rejected.counts
        node.on_camera_info(lens_info(before))
        assert node.rejected.counts['camera_info_differs'] == 1
        assert node.system.camera == before
        bad = camera_info_from(before)
        bad.width = 10
        node.on_camera_info(bad)
        assert node.rejected.counts['rejected_camera_info'] == 1
    finally:
        node.close()
        node.destroy_node()


def test_use_takes_the_camera_info_and_rebuilds_the_model(context, system):
    node = tracker(context, 'use')
    try:
        old = node.tracker
        node.on_camera_info(lens_info(node.system.camera))
        cam = node.system.camera
        assert cam.distortion_model == 'plumb_bob' and cam.distortion[1] == 0.02
        assert cam.principal_point == pytest.approx((682.5, 509.5))
        assert node.tracker is not old and node.tracker.system.camera == cam
        assert node.debug_image.centre == cam.principal_point
        again = node.tracker
        node.on_camera_info(lens_info(system.camera))  # unchanged now: nothing rebuilt
        assert node.tracker is again
    finally:
        node.close()
        node.destroy_node()


# A plumb_bob and a rational_polynomial lens (k1, k2, p1, p2, k3[, k4, k5, k6]).
D = [-0.25, 0.1, 1e-3, -5e-4, 0.0]
RATIONAL = [-0.25, 0.1, 1e-3, -5e-4, 0.02, 0.05, -0.01, 0.003]


def test_camera_info_publishes_the_lens_model_and_its_d():
    params = load_parameters(CONFIG)
    info = camera_info_from(system_from_parameters(params).camera)
    assert info.distortion_model == 'plumb_bob' and list(info.d) == [0.0] * 5
    for model, d in (('plumb_bob', D), ('rational_polynomial', RATIONAL)):
        lens = {**params, 'camera.distortion_model': model, 'camera.distortion': d}
        info = camera_info_from(system_from_parameters(lens).camera)
        assert info.distortion_model == model and list(info.d) == d
