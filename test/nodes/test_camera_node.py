"""
The camera node: image folders and video files in, Image + CameraInfo out; clean errors.

In-process tests follow rclpy's own (a fresh Context, a SingleThreadedExecutor on it,
spin with a deadline, tear down executor, nodes, context).  Start-up errors and the
installed executable are checked in subprocesses with a timeout.
"""

import os
import signal
import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from risley_camera_node.camera_node import CameraNode  # noqa: E402
from risley_camera_node.sources import (  # noqa: E402
    convert,
    FolderSource,
    open_source,
    SourceError,
    VideoSource,
)
from risley_core.config import load_parameters, ParameterError  # noqa: E402
from risley_ros.images import image_to_numpy  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from suite import CONFIG, ROOT  # noqa: E402

pytestmark = pytest.mark.graph

EXECUTABLE = ROOT / 'install' / 'risley_camera_node' / 'lib' / 'risley_camera_node' / 'camera_node'
W, H = 64, 48
RATE = 40.0


def _gray_frames(n):
    """Distinct 48 x 64 mono8 frames: a gradient plus a frame-dependent offset."""
    base = np.arange(H)[:, None] * 3 + np.arange(W)[None, :]
    return [((base + 37 * i) % 256).astype(np.uint8) for i in range(n)]


def _write_folder(folder, frames, stem='frame'):
    folder.mkdir(exist_ok=True)
    for i, frame in enumerate(frames):
        assert cv2.imwrite(str(folder / f'{stem}{i}.png'), frame)
    return folder


def _match(array, frames):
    hits = [
        i
        for i, frame in enumerate(frames)
        if frame.shape == array.shape and np.array_equal(frame, array)
    ]
    assert len(hits) == 1, 'received frame is none (or several) of the frames written'
    return hits[0]


def _stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# --- sources, without ROS ----------------------------------------------------------
def test_folder_source_reads_in_natural_order_and_ends_without_loop(tmp_path):
    frames = _gray_frames(12)
    _write_folder(tmp_path, frames)
    (tmp_path / 'notes.txt').write_text('not an image')
    source = FolderSource(tmp_path, 'mono8', loop=False)
    assert [p.name for p in source.files][:3] == ['frame0.png', 'frame1.png', 'frame2.png']
    assert source.files[-1].name == 'frame11.png'  # natural order: 11 after 2
    stamps = iter(range(100))
    read = [source.read(lambda: next(stamps)) for _ in range(12)]
    assert source.read(lambda: 0) is None
    for (image, stamp), frame, k in zip(read, frames, range(12), strict=True):
        assert stamp == k
        assert image.dtype == np.uint8 and np.array_equal(image, frame)


def test_folder_source_loops_when_asked(tmp_path):
    frames = _gray_frames(3)
    source = FolderSource(_write_folder(tmp_path, frames), 'mono8', loop=True)
    seen = [_match(source.read(lambda: 0)[0], frames) for _ in range(7)]
    assert seen == [0, 1, 2, 0, 1, 2, 0]


def test_convert_between_gray_and_bgr():
    gray = _gray_frames(1)[0]
    bgr = convert(gray, 'bgr8')
    assert bgr.shape == (H, W, 3) and all(np.array_equal(bgr[:, :, c], gray) for c in range(3))
    assert np.array_equal(convert(bgr, 'mono8'), gray)
    assert np.array_equal(convert((gray.astype(np.uint16) << 8) | 0xFF, 'mono8'), gray)


@pytest.mark.parametrize(
    'spec, words',
    [
        ('/no/such/place', ['/no/such/place', 'not found']),
        ('/dev/video97', ['/dev/video97', 'does not exist']),
        ('97', ['/dev/video97', 'does not exist']),
    ],
)
def test_missing_source_is_a_clear_error(spec, words):
    with pytest.raises(SourceError) as info:
        open_source(spec)
    assert all(word in str(info.value) for word in words)


def test_empty_folder_and_non_video_file_are_errors(tmp_path):
    with pytest.raises(SourceError, match='holds no images'):
        open_source(str(tmp_path))
    junk = tmp_path / 'junk.avi'
    junk.write_bytes(b'this is not a video' * 10)
    with pytest.raises(SourceError, match='junk.avi'):
        open_source(str(junk))


class FakeCapture:
    """
    Stands in for cv2.VideoCapture on a V4L2 device.

    BGR frames at 100 Hz; the first instance stops delivering after `fail_after` frames (an
    unplugged camera).
    """

    instances = []
    fail_after = None

    def __init__(self, device, api=None):
        self.device, self.api, self.props, self.calls = device, api, {}, []
        self.opened, self.count = True, 0
        self.first = not FakeCapture.instances
        FakeCapture.instances.append(self)

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return self.opened

    def set(self, prop, value):  # noqa: A003 - OpenCV's name
        self.props[prop] = value
        return True

    def grab(self):
        self.calls.append('grab')
        time.sleep(0.01)
        if self.first and self.fail_after is not None and self.count >= self.fail_after:
            return False
        self.count += 1
        return self.opened

    def retrieve(self):
        self.calls.append('retrieve')
        return True, np.full((H, W, 3), self.count % 256, np.uint8)

    def release(self):
        self.opened = False


@pytest.fixture
def fake_device(monkeypatch):
    from risley_camera_node import sources

    FakeCapture.instances, FakeCapture.fail_after = [], None
    monkeypatch.setattr(sources.cv2, 'VideoCapture', FakeCapture)
    monkeypatch.setattr(sources.os.path, 'exists', lambda path: path == '/dev/video5')
    return FakeCapture


def test_device_source_stamps_between_grab_and_decode(fake_device):
    source = open_source('5', 'mono8', size=(W, H))
    cap = fake_device.instances[0]
    assert (cap.device, cap.api) == (5, cv2.CAP_V4L2) and source.live
    assert cap.props[cv2.CAP_PROP_FRAME_WIDTH] == W and cap.props[cv2.CAP_PROP_FRAME_HEIGHT] == H
    assert cap.props[cv2.CAP_PROP_BUFFERSIZE] == 1
    image, stamp = source.read(lambda: cap.calls.append('stamp') or 't')
    assert cap.calls == ['grab', 'stamp', 'retrieve'] and stamp == 't'
    assert image.shape == (H, W) and image.dtype == np.uint8 and (image == 1).all()
    source.close()
    assert not cap.opened


def test_device_that_stops_delivering_raises_and_reopens(fake_device):
    fake_device.fail_after = 1
    source = open_source('5')
    source.read(lambda: 0)
    with pytest.raises(SourceError, match='/dev/video5 delivered no frame'):
        source.read(lambda: 0)
    source.reopen()
    assert len(fake_device.instances) == 2 and not fake_device.instances[0].opened
    assert source.read(lambda: 0) is not None


# --- the node, in process ----------------------------------------------------------
@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(CONFIG)])
    yield ctx
    rclpy.try_shutdown(context=ctx)


class Listener:
    """Collects images and camera_info on a node of `context`."""

    def __init__(self, context):
        self.node = rclpy.create_node('camera_test_listener', context=context)
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.images, self.infos = [], []
        self.node.create_subscription(Image, '/camera/image_raw', self.images.append, qos)
        self.node.create_subscription(CameraInfo, '/camera/camera_info', self.infos.append, qos)


def _spin_until(executor, predicate, timeout):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


def _run_camera(context, overrides, count, timeout=10.0):
    """
    Start a CameraNode with `overrides` and collect `count` images.

    Return (images, infos, node).
    """
    listener = Listener(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener.node)
    camera = CameraNode(
        context=context,
        parameter_overrides=[
            Parameter('camera.width', value=W),
            Parameter('camera.height', value=H),
            Parameter('camera.principal_point', value=[31.5, 23.5]),
            Parameter('camera.rate', value=RATE),
            *[Parameter(k, value=v) for k, v in overrides.items()],
        ],
    )
    executor.add_node(camera)
    try:
        ok = _spin_until(
            executor,
            lambda: len(listener.images) >= count and len(listener.infos) >= count,
            timeout,
        )
        assert ok, (
            f'received {len(listener.images)} images, '
            f'{len(listener.infos)} camera_info in {timeout} s'
        )
        return list(listener.images), list(listener.infos), camera
    finally:
        executor.shutdown()
        camera.destroy_node()
        listener.node.destroy_node()


def test_folder_images_are_published_in_order_with_increasing_stamps(context, tmp_path):
    frames = _gray_frames(4)
    folder = _write_folder(tmp_path / 'frames', frames)
    images, infos, camera = _run_camera(
        context,
        {'camera.source': str(folder), 'camera.loop': True, 'camera.frame_id': 'cam_test'},
        count=10,
    )
    indices = [_match(image_to_numpy(msg), frames) for msg in images]
    assert all((b - a) % 4 == 1 for a, b in zip(indices, indices[1:])), (
        indices
    )  # no gap, no repeat
    for msg in images:
        assert (msg.encoding, msg.width, msg.height, msg.step) == ('mono8', W, H, W)
        assert msg.header.frame_id == 'cam_test'
    stamps = [_stamp_ns(m.header.stamp) for m in images]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    mean_period = (stamps[-1] - stamps[0]) / (len(stamps) - 1) * 1e-9
    assert 0.8 / RATE < mean_period < 4.0 / RATE, (
        mean_period
    )  # paced at camera.rate (loaded CI: slower)
    now = camera.get_clock().now().nanoseconds
    assert 0 < now - stamps[-1] < 5e9  # capture time on the node clock, not a file time
    # camera_info carries the image stamps and the pinhole of the configuration
    assert {_stamp_ns(i.header.stamp) for i in infos} & set(stamps)
    geometry = load_parameters(CONFIG)
    fx = geometry['camera.focal_length'] / geometry['camera.pixel_size']
    info = infos[-1]
    assert fx == pytest.approx(2480.62, abs=0.01)
    assert list(info.k) == pytest.approx([fx, 0, 31.5, 0, fx, 23.5, 0, 0, 1], rel=1e-12)
    assert list(info.p) == pytest.approx([fx, 0, 31.5, 0, 0, fx, 23.5, 0, 0, 0, 1, 0], rel=1e-12)
    assert (info.width, info.height, info.distortion_model) == (W, H, 'plumb_bob')
    assert list(info.d) == [0.0] * 5 and list(info.r) == [1, 0, 0, 0, 1, 0, 0, 0, 1]
    assert info.header.frame_id == 'cam_test'


def test_integer_rate_is_accepted(context, tmp_path):
    frames = _gray_frames(2)
    images, _, camera = _run_camera(
        context,
        {
            'camera.source': str(_write_folder(tmp_path, frames)),
            'camera.loop': True,
            'camera.rate': 50,
        },
        count=2,
    )
    assert camera.get_parameter('camera.rate').value == 50


def test_bgr8_from_colour_images(context, tmp_path):
    rng = np.random.default_rng(3)
    frames = [rng.integers(0, 256, (H, W, 3), dtype=np.uint8) for _ in range(3)]
    folder = _write_folder(tmp_path / 'colour', frames)
    images, _, _ = _run_camera(
        context,
        {'camera.source': str(folder), 'camera.loop': True, 'camera.encoding': 'bgr8'},
        count=4,
    )
    for msg in images:
        assert (msg.encoding, msg.step) == ('bgr8', 3 * W)
        _match(image_to_numpy(msg), frames)


def test_video_file_frames(context, tmp_path):
    rng = np.random.default_rng(4)
    frames = [rng.integers(0, 256, (H, W), dtype=np.uint8) for _ in range(5)]
    path = tmp_path / 'clip.avi'
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'FFV1'), 10, (W, H))  # lossless
    assert writer.isOpened()
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()
    assert isinstance(open_source(str(path)), VideoSource)
    images, _, _ = _run_camera(context, {'camera.source': str(path), 'camera.loop': True}, count=8)
    indices = [_match(image_to_numpy(msg), frames) for msg in images]
    assert all((b - a) % 5 == 1 for a, b in zip(indices, indices[1:])), indices


def test_node_reopens_a_device_that_stopped_delivering(context, fake_device, monkeypatch):
    from risley_camera_node import camera_node

    monkeypatch.setattr(camera_node, 'RECONNECT_PERIOD', 0.05)
    fake_device.fail_after = 5
    images, _, _ = _run_camera(context, {'camera.source': '5'}, count=15)
    first, *reopened = fake_device.instances
    assert reopened and not first.opened  # released, then opened again
    # The first capture gave 5 frames, so at least 10 of the 15 came from a reopened one.
    assert sum(cap.count for cap in reopened) >= len(images) - first.count >= 10


# --- the installed executable ------------------------------------------------------
def _start(*ros_args):
    return subprocess.Popen(
        [str(EXECUTABLE), '--ros-args', '--params-file', str(CONFIG), *ros_args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=os.environ.copy(),
    )


def _finish(proc, timeout=15.0):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f'camera_node did not exit within {timeout} s:\n{err}')
    return proc.returncode, out + err


@pytest.mark.parametrize(
    'source, named',
    [
        ('/no/such/folder', '/no/such/folder'),
        ('/dev/video97', '/dev/video97'),
        ('97', '/dev/video97'),
    ],
)  # parsed as an integer by ROS
def test_missing_source_exits_2_naming_it(source, named):
    code, text = _finish(_start('-p', f'camera.source:={source}'))
    assert code == 2, text
    assert named in text and 'camera.source' in text
    assert len(text.strip().splitlines()) == 1 and 'Traceback' not in text


def test_empty_folder_exits_2(tmp_path):
    code, text = _finish(_start('-p', f'camera.source:={tmp_path}'))
    assert code == 2 and 'holds no images' in text and str(tmp_path) in text, text


def test_bad_rate_exits_at_start_naming_parameter_and_range(tmp_path):
    _write_folder(tmp_path, _gray_frames(1))
    code, text = _finish(_start('-p', f'camera.source:={tmp_path}', '-p', 'camera.rate:=-1.0'))
    assert code == 2, text
    assert 'camera.rate' in text and '[0.01, 1000] Hz' in text and 'Traceback' not in text


def test_executable_publishes_warns_on_size_mismatch_and_stops_on_sigint(tmp_path):
    frames = _gray_frames(3)
    _write_folder(tmp_path, frames)
    ctx = Context()
    rclpy.init(context=ctx)
    listener = Listener(ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(listener.node)
    proc = _start(
        '-p', f'camera.source:={tmp_path}', '-p', 'camera.loop:=true', '-p', 'camera.rate:=30.0'
    )
    try:
        ok = _spin_until(executor, lambda: len(listener.images) >= 5, 20.0)
        assert ok, f'no images from the executable: {proc.poll()}'
        for msg in listener.images:
            _match(image_to_numpy(msg), frames)
        info = listener.infos[-1]
        assert (info.width, info.height) == (1360, 1024)  # the configuration, not the frames
        proc.send_signal(signal.SIGINT)
        code, text = _finish(proc)
        assert code == 0, text
        assert 'frame size 64x48' in text and '1360x1024' in text
        assert text.count('frame size 64x48') == 1  # warned once
        assert 'Traceback' not in text
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.shutdown()
        listener.node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_no_capture_thread_outlives_the_node(context, tmp_path):
    _write_folder(tmp_path, _gray_frames(2))
    before = {t.name for t in threading.enumerate()}
    camera = CameraNode(
        context=context, parameter_overrides=[Parameter('camera.source', value=str(tmp_path))]
    )
    assert any(t.name == 'camera_capture' for t in threading.enumerate())
    camera.destroy_node()
    alive = [
        t for t in threading.enumerate() if t.name == 'camera_capture' and t.name not in before
    ]
    assert not alive


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-q']))


def test_stamp_offset_moves_the_stamp_from_the_grab_to_the_exposure(context, tmp_path):
    frames = _gray_frames(2)
    folder = _write_folder(tmp_path / 'frames', frames)
    images, infos, camera = _run_camera(
        context,
        {'camera.source': str(folder), 'camera.loop': True, 'camera.stamp_offset': -0.75},
        count=3,
    )
    now = camera.get_clock().now().nanoseconds
    stamps = [_stamp_ns(m.header.stamp) for m in images]
    # Grabbed a moment ago (<= 1 s at 30 Hz under load), stamped 0.75 s before the grab.
    assert all(0.75e9 <= now - s < 5.75e9 for s in stamps), [now - s for s in stamps]
    assert {_stamp_ns(i.header.stamp) for i in infos} & set(stamps)


def test_roi_and_binning_are_cut_from_folder_frames_and_named_in_camera_info(context, tmp_path):
    frames = _gray_frames(3)
    folder = _write_folder(tmp_path / 'frames', frames)
    roi, binning = [8, 6, 32, 24], [2, 3]
    images, infos, _ = _run_camera(
        context,
        {'camera.source': str(folder), 'camera.loop': True, 'camera.roi': roi,
         'camera.binning': binning},
        count=4,
    )
    # Each image: the frame's window, each pixel the mean of its 2 x 3 block (rounded).
    x, y, w, h = roi
    expected = [
        np.round(f[y: y + h, x: x + w].reshape(h // 3, 3, w // 2, 2).mean(axis=(1, 3))).astype(
            np.uint8) for f in frames
    ]
    for msg in images:
        assert (msg.width, msg.height) == (16, 8)
        _match(image_to_numpy(msg), expected)
    info = infos[-1]
    assert (info.width, info.height) == (W, H)
    assert (info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height) == tuple(roi)
    assert (info.binning_x, info.binning_y) == (2, 3)


def _looping_folder_camera(context, folder):
    """Return (listener, executor, camera node) of a W x H folder looped at RATE, spun together."""
    listener = Listener(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener.node)
    camera = CameraNode(context=context, parameter_overrides=[
        Parameter('camera.width', value=W), Parameter('camera.height', value=H),
        Parameter('camera.principal_point', value=[31.5, 23.5]),
        Parameter('camera.rate', value=RATE), Parameter('camera.source', value=str(folder)),
        Parameter('camera.loop', value=True),
    ])
    executor.add_node(camera)
    return listener, executor, camera


def test_a_roi_set_while_running_is_cut_from_the_next_frames_and_a_bad_one_refused(
    context, tmp_path
):
    """ros2 param set /camera camera.roi ... (as the tracker's acquisition policy does)."""
    frames = _gray_frames(3)
    folder = _write_folder(tmp_path / 'frames', frames)
    listener, executor, camera = _looping_folder_camera(context, folder)
    try:
        assert _spin_until(executor, lambda: len(listener.images) >= 2, 10.0)
        assert (listener.images[-1].width, listener.images[-1].height) == (W, H)
        # does not fit: refused, naming the parameter; nothing changes
        bad = camera.set_parameters([Parameter('camera.roi', value=[40, 0, 32, 24])])[0]
        assert not bad.successful and 'camera.roi' in bad.reason and 'does not fit' in bad.reason
        roi = [8, 6, 32, 24]
        assert camera.set_parameters([Parameter('camera.roi', value=roi)])[0].successful
        count = len(listener.images)
        assert _spin_until(executor, lambda: any(
            m.width == 32 for m in listener.images[count:]), 10.0)
        x, y, w, h = roi
        later = [m for m in listener.images[count:] if m.width == 32]
        for msg in later:
            _match(image_to_numpy(msg), [f[y: y + h, x: x + w] for f in frames])
        # from the first windowed frame on, every frame is the window, its info says so
        first = listener.images.index(later[0])
        assert all(m.width == 32 for m in listener.images[first:])
        stamp = _stamp_ns(later[0].header.stamp)
        assert _spin_until(executor, lambda: any(
            _stamp_ns(i.header.stamp) == stamp for i in listener.infos), 5.0)
        info = next(i for i in listener.infos if _stamp_ns(i.header.stamp) == stamp)
        assert (info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height) == (
            8, 6, 32, 24)
        # and back to the whole sensor
        assert camera.set_parameters([Parameter('camera.roi', value=[0, 0, 0, 0])])[0].successful
        count = len(listener.images)
        assert _spin_until(executor, lambda: any(
            m.width == W for m in listener.images[count:]), 10.0)
    finally:
        executor.shutdown()
        camera.destroy_node()
        listener.node.destroy_node()


def test_a_camera_gone_during_a_roi_switch_is_reopened_and_streams_on(context, tmp_path):
    """
    A camera gone while its region is switched is reopened as one lost mid-stream.

    (A GenICam device unplugged then cannot be opened with the old region either.)  Frames
    go on, the switch is counted as not applied, the capture thread lives.
    """
    frames = _gray_frames(3)
    folder = _write_folder(tmp_path / 'frames', frames)
    listener, executor, camera = _looping_folder_camera(context, folder)
    source = camera._source
    reopened = []

    def gone(window):
        raise SourceError(f'{source.description}: device gone')

    source.sets_window = True  # as a GenICam source: the device itself takes the window
    source.set_window = gone
    source.reopen = lambda: reopened.append(time.monotonic())
    try:
        assert _spin_until(executor, lambda: len(listener.images) >= 2, 10.0)
        assert camera.set_parameters([Parameter('camera.roi', value=[8, 6, 32, 24])])[0].successful
        assert _spin_until(executor, lambda: reopened, 10.0), 'never reopened'
        count = len(listener.images)
        assert _spin_until(executor, lambda: len(listener.images) >= count + 3, 10.0)
        assert all((m.width, m.height) == (W, H) for m in listener.images[count:])
        assert camera._rejected.counts.get('rejected_window') == 1, camera._rejected.counts
        assert camera._thread.is_alive()
    finally:
        executor.shutdown()
        camera.destroy_node()
        listener.node.destroy_node()


@pytest.mark.parametrize(
    'roi, binning, words',
    [([0, 0, 65, 0], [1, 1], ['camera.roi', 'does not fit']),
     ([1, 0, 32, 24], [2, 1], ['camera.roi', 'x offset 1', 'multiple of the binning 2'])],
)
def test_a_window_that_does_not_fit_stops_the_node_naming_it(context, tmp_path, roi, binning,
                                                             words):
    folder = _write_folder(tmp_path / 'frames', _gray_frames(1))
    with pytest.raises(ParameterError) as info:
        CameraNode(context=context, parameter_overrides=[
            Parameter('camera.width', value=W), Parameter('camera.height', value=H),
            Parameter('camera.principal_point', value=[31.5, 23.5]),
            Parameter('camera.source', value=str(folder)), Parameter('camera.roi', value=roi),
            Parameter('camera.binning', value=binning)])
    assert all(word in str(info.value) for word in words), str(info.value)
