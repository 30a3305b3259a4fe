"""
The camera node streaming from a GenICam camera: Aravis's simulated GigE Vision camera.

`arv-fake-gv-camera-0.8` (Debian's aravis-tools) serves a GigE Vision device on one
loopback address; the camera node talks to it over the real GVCP/GVSP protocol, as it would
to a camera on the bench.  What reached the device is read back by a second GVCP connection
(a monitor: GigE Vision lets any host read the registers of a camera another controls), not
from what the node says it did.  Each test has a fake camera of its own (the fake binds
to an interface's address, so 127.0.0.1, one at a time), told apart by its serial number,
killed after it.
"""

import gc
import itertools
import shutil
import signal
import statistics
import subprocess
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from risley_camera_node.camera_node import CameraNode  # noqa: E402
from risley_camera_node.genicam import load_aravis  # noqa: E402
from risley_camera_node.sources import SourceError  # noqa: E402
from risley_core.config import ParameterError  # noqa: E402
from risley_ros.images import image_to_numpy  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from suite import CONFIG, missing, record_figure, ROOT  # noqa: E402

pytestmark = pytest.mark.graph

EXECUTABLE = ROOT / 'install' / 'risley_camera_node' / 'lib' / 'risley_camera_node' / 'camera_node'
SENSOR = 2048  # the fake camera's sensor is 2048 x 2048
HOW = 'sudo bash scripts/aravis_tools.sh (Debian aravis-tools, gir1.2-aravis-0.8, PyGObject)'
_serials = itertools.count(1)


class FakeCamera:
    """One arv-fake-gv-camera-0.8 process on 127.0.0.1, with a serial number of its own."""

    address = '127.0.0.1'

    def __init__(self, executable, aravis, lost_per_thousand=0):
        self.executable, self.Aravis = executable, aravis
        self.serial = f'RT{next(_serials):02d}'
        self.args = ['-r', str(lost_per_thousand)] if lost_per_thousand else []
        self.process = None
        self.start()

    def start(self):
        self.process = subprocess.Popen(
            [self.executable, '-i', self.address, '-s', self.serial, *self.args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 10.0
        while True:  # up once it answers GVCP
            try:
                probe = self.Aravis.Camera.new(self.address)
            except Exception:  # noqa: BLE001 - GLib.Error until it listens
                if time.monotonic() > deadline or self.process.poll() is not None:
                    raise RuntimeError(f'fake camera on {self.address} did not come up') from None
                time.sleep(0.1)
                continue
            serial = probe.get_device_serial_number()
            del probe  # gives the control channel back
            gc.collect()
            if serial != self.serial:
                raise RuntimeError(
                    f'another GigE Vision camera ({serial}) answers on {self.address}: a fake '
                    'camera left running? (pkill arv-fake-gv-camera)'
                )
            return

    def kill(self):
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait(5)

    def monitor(self):
        """Open a second GVCP connection: it reads the registers the node's writes set."""
        return self.Aravis.Camera.new(self.address)


@pytest.fixture
def fake_camera():
    executable = shutil.which('arv-fake-gv-camera-0.8')
    if executable is None:
        missing('arv-fake-gv-camera-0.8 (Aravis simulated GigE Vision camera)', HOW)
    try:
        aravis = load_aravis()
    except SourceError as exc:
        missing('Aravis for this Python', str(exc))
    cameras = []

    def start(**kwargs):
        cameras.append(FakeCamera(executable, aravis, **kwargs))
        return cameras[-1]

    yield start
    for camera in cameras:
        camera.kill()


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(CONFIG)])
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _params(address, **overrides):
    values = {
        'camera.source': f'aravis:{address}',
        'camera.width': SENSOR,
        'camera.height': SENSOR,
        'camera.principal_point': [1023.5, 1023.5],
        **overrides,
    }
    return [Parameter(k, value=v) for k, v in values.items()]


class Run:
    """A CameraNode on `context` and a listener recording what it publishes, with arrival times."""

    def __init__(self, context, params):
        self._listen(context)
        self.camera = CameraNode(context=context, parameter_overrides=params)
        self.executor.add_node(self.camera)

    def _listen(self, context):
        from diagnostic_msgs.msg import DiagnosticArray

        self.node = rclpy.create_node('genicam_test_listener', context=context)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.images, self.arrivals, self.infos, self.status = [], [], [], []
        self.node.create_subscription(Image, '/camera/image_raw', self._image, qos)
        self.node.create_subscription(CameraInfo, '/camera/camera_info', self.infos.append, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics, 10)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def _image(self, msg):
        self.images.append(msg)
        self.arrivals.append(time.time_ns())

    def _diagnostics(self, msg):
        for status in msg.status:
            if status.name.startswith('camera'):
                values = {kv.key: kv.value for kv in status.values}
                level = status.level[0] if isinstance(status.level, bytes) else status.level
                self.status.append((level, status.message, values, len(self.images)))

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def close(self):
        self.executor.shutdown()
        self.camera.destroy_node()
        self.node.destroy_node()


class Listener(Run):
    """The listener of `Run` without a node in process (the node runs as its own process)."""

    def __init__(self, context):
        self._listen(context)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def run(context):
    runs = []

    def start(params):
        runs.append(Run(context, params))
        return runs[-1]

    yield start
    for r in runs:
        r.close()


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# [s] the fake camera's own timer jitter and then some (0.11 ms measured once, see below).
STAMP_JITTER_FLOOR = 0.25e-3


def _robust_jitter(diffs, period):
    """Spread of the frame intervals about the period, frames lost in between not counted [s]."""
    diffs = np.asarray(diffs, dtype=float)
    single = diffs[diffs < 1.5 * period]
    return 1.4826 * float(np.median(np.abs(single - np.median(single))))


def test_settings_reach_the_device_and_the_frames_honour_roi_binning_and_rate(
    fake_camera, context
):
    """The installed node, a process of its own as on a bench, at 150 frames/s through a ROI."""
    cam = fake_camera()
    rate, exposure = 150.0, 0.002
    overrides = {
        'camera.source': f'aravis:{cam.address}',
        'camera.width': SENSOR,
        'camera.height': SENSOR,
        'camera.principal_point': [1023.5, 1023.5],
        'camera.roi': [512, 256, 1024, 512],
        'camera.binning': [2, 2],
        'camera.rate': rate,
        'camera.exposure_time': exposure,
        'camera.gain': 2.0,
        'camera.pixel_format': 'Mono8',
    }
    listener = Listener(context)
    args = [str(EXECUTABLE), '--ros-args', '--params-file', str(CONFIG)]
    for key, value in overrides.items():
        text = str(value).replace(' ', '') if isinstance(value, list) else str(value)
        args += ['-p', f'{key}:={text}']
    node = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert listener.spin_until(lambda: len(listener.images) >= 20, 20.0), 'no frames'
        # Every frame from the node's first on, to a /diagnostics report after 450 of them.
        assert listener.spin_until(
            lambda: listener.status and listener.status[-1][3] >= 450, 15.0
        ), f'{len(listener.images)} frames in 15 s'
        # The device's registers, read over a connection of the test's own.
        monitor = cam.monitor()
        region, binning = monitor.get_region(), monitor.get_binning()
        assert (region.x, region.y, region.width, region.height) == (256, 128, 512, 256)
        assert (binning.dx, binning.dy) == (2, 2)
        assert monitor.get_exposure_time() == pytest.approx(exposure * 1e6)
        assert monitor.get_gain() == pytest.approx(2.0)
        device_rate = monitor.get_frame_rate()
        assert device_rate == pytest.approx(rate, rel=1e-3)  # a period in whole us
        assert monitor.get_pixel_format_as_string() == 'Mono8'
        del monitor
        assert listener.spin_until(lambda: listener.status, 3.0), 'no /diagnostics'
    finally:
        node.send_signal(signal.SIGINT)
        _, err = node.communicate(timeout=10)
    assert node.returncode == 0, err[-2000:]
    r = listener
    for msg in r.images:
        assert (msg.width, msg.height, msg.encoding) == (512, 256, 'mono8')
    info = r.infos[-1]
    assert (info.width, info.height) == (SENSOR, SENSOR)  # K is the full sensor's
    assert (info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height) == (
        512,
        256,
        1024,
        512,
    )
    assert (info.binning_x, info.binning_y) == (2, 2)
    # The frames of the stamps' span: received, skipped by the node (a newer one was ready),
    # sent while no buffer was free (a frame id never seen), or never sent: the fake camera
    # itself lets a frame slot pass now and then on a busy machine (its frame ids run on, its
    # timestamps jump), which nothing on the host can count.
    # Between two reports: the first after 20 frames had arrived (frames the node published
    # before this listener matched are in its counts, not in what arrived), one after 450.
    _, _, first, r0 = next(s for s in r.status if s[3] >= 20)
    _, _, values, received = next(s for s in r.status if s[3] >= 450)
    assert received - r0 >= 300, (r0, received)
    stamps = np.array([_ns(m.header.stamp) for m in r.images[r0:received]], dtype=np.int64)
    assert (np.diff(stamps) > 0).all()
    period = 1.0 / device_rate
    diffs = np.diff(stamps) * 1e-9
    assert statistics.median(diffs) == pytest.approx(period, rel=0.005)
    sent = round((stamps[-1] - stamps[0]) * 1e-9 / period) + 1
    published, skipped, lost = (
        int(values[k]) - int(first[k]) for k in ('frames', 'skipped', 'missing_frames')
    )
    counts = {
        'sent': sent,
        'received': received - r0,
        'published': published,
        'skipped': skipped,
        'missing_frames': lost,
        'incomplete': int(values['incomplete']),
    }
    # Frames published after a report's values and before it arrived: 0.1 s of them at most.
    in_flight = 0.1 * rate
    assert abs(published - counts['received']) <= in_flight, counts
    assert published + skipped + lost <= sent + in_flight, counts
    # Two cores for the fake camera, the node and this listener: most frames, not all.
    assert counts['received'] >= 0.85 * sent, counts
    # The stamps come from the device's clock: steadier than the arrivals, and close to them.
    # The fake camera times its frames by a software timer on this host, so its stamps jitter
    # too (0.11 ms in a fresh-clone CI run whose arrivals jittered only 0.09 ms: the check
    # failed there); below STAMP_JITTER_FLOOR the two cannot be told apart.
    arrivals = np.array(r.arrivals[r0:received], dtype=np.int64)
    stamp_jitter = _robust_jitter(diffs, period)
    arrival_jitter = _robust_jitter(np.diff(arrivals) * 1e-9, period)
    assert stamp_jitter < max(0.5 * arrival_jitter, STAMP_JITTER_FLOOR), (
        stamp_jitter, arrival_jitter)
    lead = (arrivals - stamps) * 1e-9  # ROS time is the system clock here
    assert -exposure < lead.min() and lead.max() < 0.05, (lead.min(), lead.max())
    assert values['stamp_source'] == 'device' and values['pixel_format'] == 'Mono8'
    # On loopback a starved receiver can still lose a packet (its socket buffer overflows:
    # 2 frames once in a fresh-clone CI run); such a frame is counted incomplete and not
    # published, so it is among those that did not arrive.
    assert counts['incomplete'] <= sent - counts['received'] + in_flight, counts
    record_figure(
        'genicam_roi_150hz',
        **counts,
        stamp_jitter_ms=round(stamp_jitter * 1e3, 4),
        arrival_jitter_ms=round(arrival_jitter * 1e3, 4),
        lead_p50_ms=round(float(np.median(lead)) * 1e3, 3),
    )


def test_mono16_is_published_with_its_full_depth(fake_camera, run):
    cam = fake_camera()
    r = run(
        _params(
            cam.address,
            **{
                'camera.encoding': 'mono16',
                'camera.roi': [0, 0, 256, 128],
                'camera.rate': 50.0,
                'camera.pixel_format': 'Mono16',
            },
        )
    )
    assert r.spin_until(lambda: len(r.images) >= 5, 10.0)
    image = image_to_numpy(r.images[-1])
    assert r.images[-1].encoding == 'mono16' and image.dtype == np.uint16
    assert image.shape == (128, 256) and image.max() > 255  # 16-bit samples, not 8 widened
    monitor = cam.monitor()
    assert monitor.get_pixel_format_as_string() == 'Mono16'
    info = r.infos[-1]
    assert (info.roi.width, info.roi.height, info.binning_x) == (256, 128, 1)


@pytest.mark.parametrize(
    'overrides, words',
    [
        ({'camera.exposure_time': 30.0}, ["'camera.exposure_time'", 'ExposureTime', '10']),
        ({'camera.gain': 50.0}, ["'camera.gain'", 'Gain', '[0, 10]']),
        ({'camera.rate': 1000.5}, None),  # outside the node's own range: the spec says
        ({'camera.roi': [1024, 0, 2048, 16]}, ["'camera.roi'", '2048x2048']),
        ({'camera.roi': [0, 0, 100, 16], 'camera.binning': [3, 1]}, ["'camera.roi'", 'binning 3']),
        ({'camera.binning': [32, 1]}, ["'camera.binning'", 'BinningHorizontal', '[1, 16]']),
        ({'camera.pixel_format': 'Mono12'}, ["'camera.pixel_format'", 'Mono16', 'offers']),
        ({'camera.pixel_format': 'Mono12Packed'}, ["'camera.pixel_format'", 'packed']),
        ({'camera.encoding': 'mono16', 'camera.pixel_format': 'RGB8'}, ['mono16']),
        ({'camera.width': 1360}, ["'camera.width'", '2048x2048']),
    ],
)
def test_settings_the_device_cannot_take_stop_the_node_naming_them(
    fake_camera, context, overrides, words
):
    cam = fake_camera()
    with pytest.raises(ParameterError) as info:
        CameraNode(context=context, parameter_overrides=_params(cam.address, **overrides))
    message = str(info.value)
    for word in words or [next(iter(overrides))]:
        assert word in message, message


def test_no_such_camera_and_genicam_settings_on_other_sources_are_named(context, tmp_path):
    pytest.importorskip('gi')
    with pytest.raises(ParameterError, match=r"'camera.source' = 'aravis:127.0.0.9'.*cannot open"):
        CameraNode(context=context, parameter_overrides=_params('127.0.0.9'))
    with pytest.raises(ParameterError, match=r"'camera.exposure_time'.*only a GenICam camera"):
        CameraNode(
            context=context,
            parameter_overrides=[
                Parameter('camera.source', value=str(tmp_path)),
                Parameter('camera.exposure_time', value=0.01),
            ],
        )


def test_lost_packets_are_counted_and_complete_frames_still_published(fake_camera, run):
    cam = fake_camera(lost_per_thousand=20)  # 2 % of the packets, about 12 to a frame
    r = run(_params(cam.address, **{'camera.roi': [0, 0, 128, 128], 'camera.rate': 50.0}))
    assert r.spin_until(lambda: len(r.images) >= 40, 15.0), f'{len(r.images)} frames'
    assert r.spin_until(lambda: r.status and int(r.status[-1][2]['missing_packets']) > 0, 5.0)
    values = r.status[-1][2]
    lost = int(values['missing_packets'])
    repaired = int(values['resent_packets'])
    incomplete = int(values['incomplete'])
    # Each lost packet is either resent (Aravis asks for it again) or leaves its frame
    # incomplete; both are counted, and incomplete frames are never published.
    assert repaired > 0 or incomplete > 0, values
    for msg in r.images:
        assert (msg.width, msg.height) == (128, 128)
    record_figure(
        'genicam_lost_packets',
        frames=len(r.images),
        missing_packets=lost,
        resent_packets=repaired,
        incomplete_frames=incomplete,
    )


def test_a_killed_camera_is_reported_and_rejoined(fake_camera, run):
    cam = fake_camera()
    r = run(_params(cam.address, **{'camera.roi': [0, 0, 256, 256], 'camera.rate': 100.0}))
    assert r.spin_until(lambda: len(r.images) >= 20, 10.0)
    cam.kill()
    killed = time.monotonic()
    assert r.spin_until(lambda: r.status and r.status[-1][0] == 2, 8.0), r.status[-1:]
    detected = time.monotonic() - killed
    assert 'no frame' in r.status[-1][1] or 'control' in r.status[-1][1], r.status[-1]
    before = len(r.images)
    cam.start()
    restarted = time.monotonic()
    assert r.spin_until(lambda: len(r.images) >= before + 20, 15.0), 'no frames after restart'
    rejoined = time.monotonic() - restarted
    assert r.spin_until(lambda: r.status[-1][0] == 0, 3.0), r.status[-1]
    assert r.images[-1].width == 256  # the settings again
    record_figure('genicam_killed', detected_s=round(detected, 2), rejoined_s=round(rejoined, 2))


def test_a_roi_set_while_running_is_written_to_the_device_between_two_frames(fake_camera, run):
    """
    The acquisition policy's switch on a GenICam device: stopped, the region written, started.

    The device's registers say the new region, the frames and their camera_info show it from
    the first frame after the switch on; a region that does not fit the sensor is refused at
    the parameter and the window streams on.  (A region the device itself refuses, as one of
    a wrong increment, cannot be made on the fake camera: its increments are 1.)
    """
    cam = fake_camera()
    r = run(_params(cam.address, **{'camera.rate': 100.0, 'camera.roi': [512, 512, 1024, 1024],
                                    'camera.pixel_format': 'Mono8'}))
    assert r.spin_until(lambda: len(r.images) >= 5, 15.0), 'no frames'
    assert (r.images[-1].width, r.images[-1].height) == (1024, 1024)
    roi = [896, 896, 256, 256]
    assert r.camera.set_parameters([Parameter('camera.roi', value=roi)])[0].successful
    count = len(r.images)
    assert r.spin_until(lambda: any(m.width == 256 for m in r.images[count:]), 10.0)
    first = next(k for k in range(count, len(r.images)) if r.images[k].width == 256)
    assert r.spin_until(lambda: len(r.images) >= first + 10, 5.0)
    assert all((m.width, m.height) == (256, 256) for m in r.images[first:])
    monitor = cam.monitor()
    region = monitor.get_region()
    assert (region.x, region.y, region.width, region.height) == tuple(roi)
    del monitor
    stamp = _ns(r.images[first].header.stamp)
    assert r.spin_until(lambda: any(_ns(i.header.stamp) == stamp for i in r.infos), 5.0)
    info = next(i for i in r.infos if _ns(i.header.stamp) == stamp)
    assert (info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height) == tuple(roi)
    # the fake camera's Width increment is 1, its Width at most the sensor: 2049 is refused
    # at the parameter (it does not fit the sensor), without reaching the device
    bad = r.camera.set_parameters([Parameter('camera.roi', value=[0, 0, 2049, 256])])[0]
    assert not bad.successful and 'does not fit' in bad.reason
    count = len(r.images)
    assert r.spin_until(lambda: len(r.images) >= count + 5, 5.0)
    assert all(m.width == 256 for m in r.images[count:])
