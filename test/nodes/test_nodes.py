"""In-process node tests: fresh Context per test, executor spun with a deadline."""

from contextlib import contextmanager
import math
import time

from builtin_interfaces.msg import Time
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from risley_core.config import ParameterError
from risley_msgs.msg import PrismCommand, TrackerObservation
from risley_ros.images import image_to_numpy, numpy_to_image
from risley_ros.topics import joint_state
from risley_sim_node.sim_node import SimNode
from risley_tracker_node.tracker_node import STAGES, TrackerNode
from sensor_msgs.msg import CameraInfo, Image, JointState
from suite import IN_ONE_PROCESS

pytestmark = pytest.mark.graph


def spin_until(executor, condition, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        if condition():
            return True
    return False


def make(context, cls, **overrides):
    """Make a node of `cls`; a sim renders in its stage timer unless told (IN_ONE_PROCESS)."""
    if cls is SimNode:
        overrides = {**IN_ONE_PROCESS, **overrides}
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return cls(context=context, parameter_overrides=params)


@contextmanager
def tracker_beside_a_helper(context, **overrides):
    """Yield a tracker node, a helper node and the executor spinning both; tear all down."""
    tracker = make(context, TrackerNode, **overrides)
    helper = rclpy.create_node('helper', context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (tracker, helper):
        executor.add_node(n)
    try:
        yield tracker, helper, executor
    finally:
        tracker.close()
        executor.shutdown()
        tracker.destroy_node()
        helper.destroy_node()


def stamp_at(t: float) -> Time:
    """Return the message stamp of time t [s]."""
    return Time(sec=int(t), nanosec=int((t - int(t)) * 1e9))


def test_tracker_skips_bad_images_and_rejects_nan_joint_states(context, system):
    tracker = make(context, TrackerNode)
    helper = rclpy.create_node('helper', context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (tracker, helper):
        executor.add_node(n)
    try:
        images = helper.create_publisher(Image, '/camera/image_raw', 2)
        joints = helper.create_publisher(JointState, '/prisms/joint_states', 10)
        spin_until(
            executor,
            lambda: min(images.get_subscription_count(), joints.get_subscription_count()) > 0,
        )
        now = tracker.get_clock().now()
        # NaN in a joint state: logged and skipped, never stored.
        joints.publish(joint_state(now.to_msg(), [math.nan, 0.0], [0.0, 0.0]))
        spin_until(executor, lambda: False, timeout=0.3)
        assert tracker.angles.at(now.nanoseconds * 1e-9) is None
        # Wrong size, then wrong encoding: each skipped with a warning.
        small = numpy_to_image(np.zeros((10, 10), np.uint8), 'mono8', now.to_msg())
        images.publish(small)
        assert spin_until(executor, lambda: tracker.skipped >= 1)
        odd = numpy_to_image(np.zeros((1024, 1360), np.uint8), 'mono8', now.to_msg())
        odd.encoding = '32FC1'  # a depth image, no intensity
        images.publish(odd)
        assert spin_until(executor, lambda: tracker.skipped >= 2)
        assert tracker.frames == 0
    finally:
        tracker.close()
        executor.shutdown()
        tracker.destroy_node()
        helper.destroy_node()


def test_a_windows_first_frame_waits_for_its_camera_info_published_just_after_it(
    context, system, monkeypatch
):
    """
    Take a new window's first frame with the window of its camera_info, which comes after it.

    Drivers publish the image, then its camera_info; with no camera_info at all the frame is
    skipped, naming the sizes.  (Taken on arrival, the first frame of each switch to the
    tracking window was skipped as "image of 256x256 px, but ... camera_info a window of
    1360x1024": one frame per switch.)
    """
    from risley_core.imaging import SensorWindow
    from risley_ros.topics import camera_info_from
    from risley_tracker_node import tracker_node

    monkeypatch.setattr(tracker_node, 'CAMERA_INFO_WAIT', 3.0)  # a busy machine's delivery
    policy = {'tracker.acquisition': 'roi', 'tracker.camera_node': 'no_such_camera',
              'tracker.roi_size': [256, 256]}
    with tracker_beside_a_helper(context, **policy) as (tracker, helper, executor):
        observations = []
        helper.create_subscription(TrackerObservation, '/tracker/observation',
                                   observations.append, 10)
        images = helper.create_publisher(Image, '/camera/image_raw', 2)
        infos = helper.create_publisher(CameraInfo, '/camera/camera_info', 2)
        joints = helper.create_publisher(JointState, '/prisms/joint_states', 10)
        assert spin_until(executor, lambda: min(
            images.get_subscription_count(), infos.get_subscription_count(),
            joints.get_subscription_count()) > 0)
        now = tracker.get_clock().now().nanoseconds * 1e-9
        for t in (now - 0.05, now + 0.05):
            joints.publish(joint_state(stamp_at(t), [0.3, 2.0], [0.0, 0.0]))
        window = tracker.camera_window.policy.roi  # the window the policy asks for
        assert window.image_size == (256, 256)
        frame = np.zeros((256, 256), np.uint8)
        frame[98:108, 58:68] = 255  # a marker centred at image (62.5, 102.5)
        stamp = stamp_at(now)
        arrived = tracker._last_frame_at
        images.publish(numpy_to_image(frame, 'mono8', stamp))
        # The image alone first: taken, the worker waits for its camera_info.
        assert spin_until(executor, lambda: tracker._last_frame_at != arrived, 2.0), (
            tracker.rejected.last)
        assert tracker.frames == 0 and tracker.skipped == 0
        info = camera_info_from(system.camera, 'camera', window)
        info.header.stamp = stamp
        infos.publish(info)
        assert spin_until(executor, lambda: observations, 5.0), tracker.rejected.last
        assert tracker.skipped == 0
        obs = observations[-1]
        u, v = window.to_sensor(62.5, 102.5)
        assert obs.detected and abs(obs.u - u) < 0.05 and abs(obs.v - v) < 0.05
        # A frame of no window the policy asks for is skipped at once, naming the sizes.
        later = Time(sec=stamp.sec, nanosec=stamp.nanosec + 1000)
        images.publish(numpy_to_image(np.zeros((192, 256), np.uint8), 'mono8', later))
        assert spin_until(executor, lambda: tracker.skipped == 1, 5.0)
        assert '256x192' in tracker.rejected.last['rejected_frame']
        # The policy's window size whose camera_info never comes: skipped after the wait.
        monkeypatch.setattr(tracker_node, 'CAMERA_INFO_WAIT', 0.05)
        latest = Time(sec=stamp.sec, nanosec=stamp.nanosec + 2000)
        odd = camera_info_from(system.camera, 'camera', SensorWindow(0, 0, 256, 192))
        odd.header.stamp = later
        infos.publish(odd)  # the newest window now 256 x 192: a 256 x 256 frame is none of it
        assert spin_until(executor, lambda: tracker._window.image_size == (256, 192), 5.0)
        images.publish(numpy_to_image(np.zeros((256, 256), np.uint8), 'mono8', latest))
        assert spin_until(executor, lambda: tracker.skipped == 2, 5.0)
        assert tracker.frames == 1


def test_a_search_that_cannot_be_traced_ahead_leaves_the_worker_tracking(context, monkeypatch):
    """A failure of the search's preparation (made in the worker) is logged, not fatal."""
    from risley_core.control import Tracker

    def fail(self, windows=(None,)):
        raise RuntimeError('no field of regard here')

    monkeypatch.setattr(Tracker, 'prepare_search', fail)
    with tracker_beside_a_helper(context) as (tracker, helper, executor):
        images = helper.create_publisher(Image, '/camera/image_raw', 2)
        joints = helper.create_publisher(JointState, '/prisms/joint_states', 10)
        assert spin_until(executor, lambda: min(
            images.get_subscription_count(), joints.get_subscription_count()) > 0)
        now = tracker.get_clock().now().nanoseconds * 1e-9
        for t in (now - 0.05, now + 0.05):
            joints.publish(joint_state(stamp_at(t), [0.3, 2.0], [0.0, 0.0]))
        images.publish(numpy_to_image(np.zeros((1024, 1360), np.uint8), 'mono8',
                                      stamp_at(now)))
        assert spin_until(executor, lambda: tracker.frames == 1, 5.0), tracker.rejected.last
        assert tracker._worker.is_alive() and tracker._prepared is tracker.tracker


def test_a_worker_behind_takes_the_newest_frame_and_drops_the_rest(context):
    """
    Process the newest frame only when frames come faster than the worker: none queued.

    The worker is held inside its first frame (the test takes the lock it needs for a frame's
    settings) while ten more frames arrive through DDS, one at a time; released, it answers
    the first and the last, and counts the nine between as dropped.  (A tracker that queued
    its frames answered all eleven; on this machine the tracker keeps up with a 200 Hz flood,
    so the load test's round trip cannot tell the two apart.)
    """
    with tracker_beside_a_helper(context) as (tracker, helper, executor):
        observations = []
        helper.create_subscription(TrackerObservation, '/tracker/observation',
                                   observations.append, 100)
        images = helper.create_publisher(Image, '/camera/image_raw', 2)
        joints = helper.create_publisher(JointState, '/prisms/joint_states', 10)
        assert spin_until(executor, lambda: min(
            images.get_subscription_count(), joints.get_subscription_count()) > 0)
        # The search is traced ahead under the same lock: let that finish first.
        assert spin_until(executor, lambda: tracker._prepared is tracker.tracker)
        now = tracker.get_clock().now().nanoseconds * 1e-9
        for t in (now - 0.05, now + 0.05):
            joints.publish(joint_state(stamp_at(t), [0.3, 2.0], [0.0, 0.0]))
        assert spin_until(executor, lambda: tracker.angles.at(now) is not None)
        frame = np.zeros((1024, 1360), np.uint8)
        stamps = [stamp_at(now - 0.02 + 0.001 * k) for k in range(11)]

        def deliver(stamp):
            arrived = tracker._last_frame_at
            images.publish(numpy_to_image(frame, 'mono8', stamp))
            assert spin_until(executor, lambda: tracker._last_frame_at != arrived), (
                tracker.rejected.last)

        with tracker._settings_lock:
            deliver(stamps[0])
            with tracker._wake:  # the worker took the first frame and waits for the lock
                assert tracker._wake.wait_for(lambda: tracker._frame is None, 5.0)
            for stamp in stamps[1:]:
                deliver(stamp)
        assert spin_until(executor, lambda: len(observations) >= 2, 5.0), tracker.rejected.last
        spin_until(executor, lambda: False, 0.5)  # a queued frame would be answered by now
        answered = [(o.header.stamp.sec, o.header.stamp.nanosec) for o in observations]
        assert answered == [(s.sec, s.nanosec) for s in (stamps[0], stamps[-1])]
        assert tracker.dropped == 9 and tracker.frames == 2


def test_tracker_counts_joint_states_out_of_order_and_holes(context):
    """Count, not silently ignore, joint states older than the newest and holes in the stream."""
    tracker = make(context, TrackerNode)
    helper = rclpy.create_node('helper', context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (tracker, helper):
        executor.add_node(n)
    try:
        joints = helper.create_publisher(JointState, '/prisms/joint_states', 10)
        spin_until(executor, lambda: joints.get_subscription_count() > 0)
        now = tracker.get_clock().now().nanoseconds * 1e-9

        def send(t):
            sec = int(t)
            stamp = Time(sec=sec, nanosec=int(round((t - sec) * 1e9)))
            joints.publish(joint_state(stamp, [0.1, 0.2], [0.0, 0.0]))
            spin_until(executor, lambda: False, timeout=0.05)

        for t in (now - 0.300, now - 0.295, now - 0.290):  # a steady stream
            send(t)
        send(now - 0.294)  # older than the newest: ignored, counted
        send(now - 0.100)  # 0.19 s after the newest: a hole, counted
        counts = tracker.rejected.counts
        assert counts.get('joint_states_out_of_order') == 1, counts
        assert counts.get('joint_state_gaps') == 1, counts
        assert tracker.angles.newest == pytest.approx(now - 0.100, abs=1e-6)
    finally:
        tracker.close()
        executor.shutdown()
        tracker.destroy_node()
        helper.destroy_node()


def test_sim_and_tracker_in_one_process_close_the_loop(context, system, solver):
    s = solver.solve((0.1, 0.03, system.target_plane_z))
    sim = make(
        context,
        SimNode,
        **{
            'target.mode': 'static',
            'target.waypoints': [0.11, 0.04],
            'motor.initial_angles_deg': [math.degrees(s.theta1), math.degrees(s.theta2)],
        },
    )
    tracker = make(context, TrackerNode, **{'tracker.mode': 'one_shot'})
    helper = rclpy.create_node('helper', context=context)
    seen = []
    helper.create_subscription(TrackerObservation, '/tracker/observation', seen.append, 10)
    executor = SingleThreadedExecutor(context=context)
    for n in (sim, tracker, helper):
        executor.add_node(n)
    try:
        assert spin_until(
            executor, lambda: any(o.status_text.startswith('holding') for o in seen), 15.0
        )
        held = [o for o in seen if o.status_text.startswith('holding')]
        assert held[-1].error < 0.5  # one adjustment, perfect model
        # Where the time went, stage by stage, on /diagnostics.
        times = {k: v for k, v in tracker.diag.values.items() if k.startswith('time_')}
        assert set(times) == {f'time_{s}_ms' for s in STAGES}, times
        for text in times.values():
            words = text.split()
            assert words[0::2] == ['mean', 'p95', 'max'], text
            mean, p95, largest = map(float, words[1::2])
            assert 0.0 <= mean <= largest and p95 <= largest, text
    finally:
        tracker.close()
        executor.shutdown()
        for n in (sim, tracker, helper):
            n.destroy_node()


def test_sim_rejects_a_nan_command(context):
    sim = make(context, SimNode)
    helper = rclpy.create_node('helper', context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (sim, helper):
        executor.add_node(n)
    try:
        pub = helper.create_publisher(PrismCommand, '/prisms/command', 1)
        spin_until(executor, lambda: pub.get_subscription_count() > 0)
        cmd = PrismCommand()
        cmd.prism1_angle = math.nan
        pub.publish(cmd)
        assert spin_until(executor, lambda: sim.rejected.counts.get('rejected_command') == 1)
        assert sim.commands.accepted == 0 and sim.commands.references(sim.now()) is None
        cmd.prism1_angle = 0.5  # unstamped: valid from its arrival
        pub.publish(cmd)
        assert spin_until(executor, lambda: sim.commands.accepted == 1)
        assert sim.commands.references(sim.now())[0].angle == pytest.approx(0.5)
        # A command whole turns away is the same pointing: unwrapped, as the motor node does.
        cmd.prism1_angle, cmd.prism2_angle = 0.5 + 4 * math.pi, math.pi - 2 * math.pi
        pub.publish(cmd)
        assert spin_until(executor, lambda: sim.commands.accepted == 2)
        refs = sim.commands.references(sim.now())
        start = [math.radians(a) for a in sim.p['motor.initial_angles_deg']]
        assert refs[0].angle == pytest.approx(0.5)
        assert abs(refs[1].angle - start[1]) <= math.pi + 1e-9
    finally:
        executor.shutdown()
        sim.destroy_node()
        helper.destroy_node()


def test_sim_stages_keep_their_rate_while_frames_cost_more_than_the_frame_period(context):
    """
    With sim.render_thread the stages and their joint states run beside the renderer.

    A 2720 x 2048 sensor (4 x the bench's) at 100 Hz costs more to render than a period on any
    machine: the slots lost are counted; a truth is published for each frame taken; the joint
    states keep about sim.motor_rate (200 /s; 194-197 /s here).  Behind the renderer, in one
    thread, they fell to 20 /s with 68 ms gaps.
    """
    sim = make(context, SimNode, **{
        'camera.width': 2720, 'camera.height': 2048, 'camera.principal_point': [1359.5, 1023.5],
        'sim.camera_rate': 100.0, 'target.mode': 'static', 'sim.render_thread': True,
    })
    helper = rclpy.create_node('helper', context=context)
    joints, truth = [], []
    helper.create_subscription(JointState, '/prisms/joint_states', joints.append, 400)
    helper.create_subscription(JointState, '/sim/prism_angles', truth.append, 100)
    executor = SingleThreadedExecutor(context=context)
    for n in (sim, helper):
        executor.add_node(n)
    try:
        assert spin_until(executor, lambda: sim.frames >= 2, 20.0), 'no frames'
        joints.clear()
        truth.clear()
        first = sim.frames
        start = time.monotonic()
        spin_until(executor, lambda: time.monotonic() - start > 3.0, 5.0)
        elapsed = time.monotonic() - start
        assert sim.frames_skipped > 0, 'the frames did not cost more than the period'
        rate = len(joints) / elapsed
        assert rate > 0.8 * sim.p['sim.motor_rate'], (f'{rate:.0f} /s', sim.diag.values)
        gaps = np.diff([j.header.stamp.sec + 1e-9 * j.header.stamp.nanosec for j in joints])
        # behind the renderer most gaps were a render long (25 ms); the odd one may still be
        assert np.percentile(gaps, 95) < 0.015, f'gaps p95 {np.percentile(gaps, 95) * 1e3:.0f} ms'
        # a truth for each frame taken (at either end, one may be out before its image)
        taken = sim.frames - first
        assert taken >= 10
        spin_until(executor, lambda: len(truth) >= taken, 1.0)
        assert abs(len(truth) - taken) <= 1, (len(truth), taken)
        assert int(sim.diag.values['frames_skipped']) <= sim.frames_skipped
    finally:
        executor.shutdown()
        sim.destroy_node()
        helper.destroy_node()


def test_the_acquisition_policy_tracks_through_a_window_and_reacquires_on_the_whole_sensor(
    context, solver, system
):
    """
    tracker.acquisition: roi in process: the sim's camera.roi set through its parameters.

    Held at the centre: the sim is asked for the central window and renders only it (after
    its reconfiguration time, no frames); the target jumps out of the window: back to the
    whole sensor, found, held, and the window again.
    """
    s = solver.solve((0.1, 0.03, system.target_plane_z))
    sim = make(context, SimNode, **{
        'target.mode': 'static', 'target.waypoints': [0.1, 0.03], 'sim.camera_rate': 60.0,
        'sim.roi_switch_time': 0.1,
        'motor.initial_angles_deg': [math.degrees(s.theta1), math.degrees(s.theta2)],
    })
    tracker = make(context, TrackerNode, **{
        'tracker.mode': 'continuous', 'tracker.acquisition': 'roi', 'tracker.camera_node': 'sim',
        'tracker.roi_size': [256, 192],
    })
    helper = rclpy.create_node('helper', context=context)
    infos = []
    helper.create_subscription(CameraInfo, '/camera/camera_info', infos.append, 100)
    executor = SingleThreadedExecutor(context=context)
    for n in (sim, tracker, helper):
        executor.add_node(n)
    roi = tracker.camera_window.policy.roi
    assert (roi.width, roi.height) == (256, 192)

    def showing(window):
        return bool(infos) and (infos[-1].roi.x_offset, infos[-1].roi.y_offset,
                                infos[-1].roi.width or 1360, infos[-1].roi.height or 1024) == (
            window.x, window.y, window.width, window.height)

    try:
        assert spin_until(executor, lambda: showing(roi), 15.0), sim.window
        assert sim.window == roi and sim.frames_reconfiguring >= 3  # 0.1 s at 60 Hz
        assert sim.renderer.render(0.0, 0.0, None).shape == (192, 256)
        frames = tracker.frames
        assert spin_until(executor, lambda: tracker.frames > frames + 30, 5.0)
        assert tracker.camera_window.values()['acquisition'] == 'roi'
        # the target jumps 60 mm: out of the window at once
        sim.set_parameters([Parameter('target.waypoints', value=[0.16, 0.03])])
        full = tracker.camera_window.policy.full
        assert spin_until(executor, lambda: showing(full), 5.0)
        assert spin_until(executor, lambda: showing(roi), 10.0), 'not held again'
        values = tracker.camera_window.values()
        assert values['window_switches'] == 3 and values['window_refusals'] == 0, values
    finally:
        tracker.close()
        executor.shutdown()
        for n in (sim, tracker, helper):
            n.destroy_node()


def test_bad_override_raises_parameter_error_naming_the_range(context):
    with pytest.raises(ParameterError, match=r'sim.motor_rate.*\[10, 5000\] Hz'):
        make(context, SimNode, **{'sim.motor_rate': 1.0})


def test_image_conversion_round_trip_honours_step():
    a = (np.arange(12 * 7 * 3) % 251).astype(np.uint8).reshape(7, 12, 3)
    msg = numpy_to_image(a, 'rgb8')
    assert np.array_equal(image_to_numpy(msg), a)
    padded = Image(height=7, width=12, encoding='rgb8', step=40)
    padded.data = np.pad(a.reshape(7, 36), ((0, 0), (0, 4))).tobytes()
    assert np.array_equal(image_to_numpy(padded), a)
    wide = numpy_to_image(np.arange(20, dtype=np.uint16).reshape(4, 5) * 1000, 'mono16')
    assert image_to_numpy(wide)[3, 4] == 19000
