"""The tracker's debug image in process: off by default; on, bgr8 at most at its rate, drawn."""

import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from risley_core.config import ParameterError
from risley_core.imaging import COLOURS
from risley_msgs.msg import TrackerObservation
from risley_ros.images import image_to_numpy
from risley_sim_node.sim_node import SimNode
from risley_tracker_node.tracker_node import TrackerNode
from sensor_msgs.msg import Image
from suite import IN_ONE_PROCESS

pytestmark = pytest.mark.graph


def make(context, cls, **overrides):
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return cls(context=context, parameter_overrides=params)


def run_graph(context, solver, system, seconds, set_later=None, **tracker_params):
    """
    Run sim + tracker in process for `seconds` of observations; return what was seen.

    `set_later` (after [s], {name: value}): set on the running tracker then.
    """
    s = solver.solve((0.1, 0.03, system.target_plane_z))
    sim = make(context, SimNode, **{
        'target.mode': 'static',
        'target.waypoints': [0.11, 0.04],
        'motor.initial_angles_deg': [math.degrees(s.theta1), math.degrees(s.theta2)],
        **IN_ONE_PROCESS,
    })
    tracker = make(context, TrackerNode, **tracker_params)
    helper = rclpy.create_node('helper', context=context)
    images, observations = [], []
    helper.create_subscription(
        Image, '/tracker/debug_image', lambda m: images.append((time.monotonic(), m)),
        QoSProfile(depth=10))
    helper.create_subscription(TrackerObservation, '/tracker/observation', observations.append,
                               QoSProfile(depth=100))
    executor = SingleThreadedExecutor(context=context)
    for n in (sim, tracker, helper):
        executor.add_node(n)
    try:
        first = None
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
            if observations and first is None:
                first = time.monotonic()
            if first is not None and time.monotonic() - first > seconds:
                break
            if set_later and first is not None and time.monotonic() - first > set_later[0]:
                results = tracker.set_parameters(
                    [Parameter(k, value=v) for k, v in set_later[1].items()])
                assert all(r.successful for r in results), results
                images.append((time.monotonic(), 'set'))
                set_later = None
        assert first is not None, 'the tracker observed nothing'
        publishers = helper.get_publishers_info_by_topic('/tracker/debug_image')
        return images, observations, publishers, tracker.debug_image.published, tracker.frames
    finally:
        tracker.close()
        executor.shutdown()
        for n in (sim, tracker, helper):
            n.destroy_node()


def test_debug_image_is_off_by_default(context, solver, system):
    images, observations, publishers, published, frames = run_graph(context, solver, system, 1.5)
    assert frames >= 20 and len(observations) >= 20  # the tracker did run
    assert publishers == [] and images == [] and published == 0


def test_debug_image_on_is_bgr8_at_most_at_its_rate_with_the_marker_drawn(
        context, solver, system):
    rate, seconds = 4.0, 3.0
    images, observations, publishers, published, frames = run_graph(
        context, solver, system, seconds,
        **{'tracker.debug_image': True, 'tracker.debug_image_rate': rate})
    assert len(publishers) == 1
    # At 30 Hz of frames the tracker processed about 90; 4 Hz allows 13 in 3 s at most.
    assert frames >= 60, frames
    assert 6 <= len(images) <= rate * seconds + 1, (len(images), frames)
    gaps = np.diff([t for t, _ in images])
    assert np.median(gaps) >= 0.9 / rate, gaps  # spaced by the period, not bursts
    cam = system.camera
    by_stamp = {(o.header.stamp.sec, o.header.stamp.nanosec): o for o in observations}
    checked = 0
    for _, msg in images:
        assert msg.encoding == 'bgr8' and (msg.width, msg.height) == (cam.width, cam.height)
        obs = by_stamp.get((msg.header.stamp.sec, msg.header.stamp.nanosec))
        if obs is None or not obs.detected:
            continue
        bgr = image_to_numpy(msg)
        u, v = int(round(obs.u)), int(round(obs.v))
        # The marker's centroid is filled with the marker colour, the cross-hair's arms reach
        # 20 px either side of the principal point, and the marker colour is only near the
        # marker.
        assert np.any(np.all(bgr[v - 1:v + 2, u - 1:u + 2] == COLOURS['marker'], axis=2))
        cx, cy = (int(round(c)) for c in cam.principal_point)
        for du, dv in ((-18, 0), (18, 0), (0, -18), (0, 18)):
            near = bgr[cy + dv - 1:cy + dv + 2, cx + du - 1:cx + du + 2]
            assert np.any(np.all(near == COLOURS['centre'], axis=2)), (du, dv)
        rows, cols = np.nonzero(np.all(bgr == COLOURS['marker'], axis=2))
        assert np.max(np.hypot(cols - obs.u, rows - obs.v)) < 60.0
        checked += 1
    assert checked >= 3, f'only {checked} debug images matched a detection'
    assert published == len(images) or published == len(images) + 1  # one may be in flight


def test_a_debug_image_rate_out_of_range_stops_the_tracker(context):
    with pytest.raises(ParameterError, match=r'tracker.debug_image_rate.*\[0.1, 60\] Hz'):
        make(context, TrackerNode, **{'tracker.debug_image_rate': 100.0})


def test_debug_image_switched_on_while_running(context, solver, system):
    images, _, publishers, published, _ = run_graph(
        context, solver, system, 3.0,
        set_later=(1.0, {'tracker.debug_image': True, 'tracker.debug_image_rate': 4.0}))
    switched = [i for i, (_, m) in enumerate(images) if m == 'set']
    assert switched == [0], 'an image came before the debug image was switched on'
    assert len(publishers) == 1 and 3 <= len(images) - 1 <= 4.0 * 2.0 + 1, len(images)
    assert all(m.encoding == 'bgr8' for _, m in images[1:])
