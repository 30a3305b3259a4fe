"""
The camera node: frames from a GenICam camera, a V4L2 camera, a video file or an image folder.

Publishes (relative names, so a namespace or remap moves them):

* ``camera/image_raw`` (sensor_msgs/Image, ``mono8`` or ``bgr8``), reliable, keep-last 10
  (REP 2003: drivers publish reliable; consumers may subscribe best effort);
* ``camera/camera_info`` (sensor_msgs/CameraInfo) with the same header, built from the
  geometry of config/risley.yaml: K = [f/p, 0, c_x; 0, f/p, c_y; 0, 0, 1] with f the
  focal length and p the pixel pitch, "plumb_bob" with zero distortion, R = I,
  P = [K | 0]; its ``roi`` and ``binning_x/y`` are ``camera.roi`` and ``camera.binning``
  (the region the published images show, in full-sensor pixels);
* ``/diagnostics``: source, frames published, measured rate, frame size; for a GenICam
  camera also its incomplete, lost and skipped frames and its clock's offset and drift.

The stamp of a frame is the node clock at the moment it was grabbed (devices: when
the driver handed the buffer over, before decoding; files: when the file was read) plus
``camera.stamp_offset``; a GenICam camera's is the middle of its exposure as the device's
own timestamp says (`genicam.py`), plus ``camera.stamp_offset``.  The tracker reads the
prism angles at the stamp, so it must be the middle of the exposure: the grab comes half
an exposure, the readout and the transfer later (with the simulated bench, a 20 ms
exposure stamped 10 ms off its middle raised the 200 mm/s error from 1.7 to 20 px;
docs/theory.md#the-simulated-benchs-error-modes).
Frames are read on a capture thread, so a device blocking in its read never blocks the
executor; files and folders are paced there at ``camera.rate``.  A frame whose size is
not camera.width x camera.height is published as it is, with a warning (once per size):
the tracker rejects such frames.  The reading itself (no ROS) is `sources.py`.

Run: ``ros2 run risley_camera_node camera_node --ros-args --params-file config/risley.yaml
-p camera.source:=/dev/video0``
(in a venv install: ``install/risley_camera_node/lib/risley_camera_node/camera_node``).
"""

from __future__ import annotations

from dataclasses import replace
import sys
import threading
import time

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from risley_core.config import BINNING_SPEC, ParameterError, ParamSpec, ROI_SPEC
from risley_ros.diagnostics import Diagnostics, ERROR, OK, Rejections, WARN
from risley_ros.images import numpy_to_image
from risley_ros.node_main import run
from risley_ros.params import declare, declare_system, serve_changes
from risley_ros.topics import camera_info_from
from sensor_msgs.msg import CameraInfo, Image

from .genicam import GenICamSettings
from .sources import (
    ENCODINGS,
    FrameError,
    open_source,
    SettingError,
    SourceError,
    window_from,
    WindowedSource,
)

CAMERA_SPECS = (
    # `-p camera.source:=0` reaches the node as an integer: taken as its text.
    ParamSpec(
        'camera.source',
        '0',
        "frame source: a GenICam camera ('aravis:192.168.1.20', 'aravis:<device id>'), a V4L2 "
        "device number ('0') or path ('/dev/video0'), a video file, or a folder of "
        'png/jpg/bmp/tif images',
        coerce_str=True,
    ),
    ParamSpec(
        'camera.rate',
        30.0,
        'frame rate of video files, image folders and GenICam cameras (AcquisitionFrameRate; '
        'V4L2 devices run at their own rate)',
        'Hz',
        0.01,
        1000.0,
    ),
    ParamSpec(
        'camera.loop', False, 'replay a video file or image folder from the start at its end'
    ),
    ParamSpec('camera.encoding', 'mono8', 'encoding of the published images', choices=ENCODINGS),
    ParamSpec(
        'camera.frame_id',
        'camera',
        'frame_id of the images and camera_info (as the sim node)',
        coerce_str=True,
    ),
    # set on a GenICam device, cut from the frames of other sources; settable (the tracker's
    # acquisition policy sets it): the capture thread takes it before its next read
    replace(ROI_SPEC, read_only=False),
    BINNING_SPEC,  # the device's on a GenICam camera, block means of other frames
    ParamSpec(
        'camera.exposure_time',
        0.0,
        'GenICam ExposureTime; 0: the device keeps its own (checked against its range)',
        's',
        0.0,
        100.0,
    ),
    ParamSpec(
        'camera.gain',
        -1.0,
        "GenICam Gain in the device's unit (dB on most); negative: the device keeps its own",
        '',
        -1.0,
        1000.0,
    ),
    ParamSpec(
        'camera.pixel_format',
        '',
        'GenICam PixelFormat (Mono8, Mono10/12/14/16, RGB8, BGR8, Bayer*8); empty: the best '
        'the device offers for camera.encoding',
        coerce_str=True,
    ),
    ParamSpec(
        'camera.buffers',
        4,
        'GenICam stream buffers (a frame waiting behind a newer one is skipped, not queued)',
        '',
        2,
        64,
    ),
    ParamSpec(
        'camera.stamp_offset',
        0.0,
        'added to the grab time to stamp a frame: minus the time from the middle of the '
        'exposure to the grab (half the exposure, readout, transfer), so the stamp is the '
        'instant the tracker reads the prism angles at',
        's',
        -1.0,
        1.0,
        read_only=False,
    ),
)


# REP 2003: sensor drivers publish reliable.
DRIVER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

RECONNECT_PERIOD = 1.0  # [s] between attempts to reopen a device that stopped delivering


class CameraNode(Node):
    """Publishes the frames of `camera.source`; see the module doc."""

    def __init__(self, **kwargs):
        super().__init__('camera', **kwargs)
        self._camera = declare_system(self).camera
        params = declare(self, CAMERA_SPECS)
        self._rate = params['camera.rate']
        self._encoding = params['camera.encoding']
        self._frame_id = params['camera.frame_id']
        self._stamp_offset = params['camera.stamp_offset']
        spec = params['camera.source']
        sensor = self._sensor = (self._camera.width, self._camera.height)
        self._binning = params['camera.binning']
        self._new_window = None  # a camera.roi set while running, for the capture thread
        serve_changes(self, CAMERA_SPECS, params, self._apply, self._check)
        settings = _genicam_settings(params, spec)
        try:
            self._source = open_source(
                spec, self._encoding, params['camera.loop'], size=sensor, settings=settings
            )
        except SettingError as exc:
            raise ParameterError(str(exc)) from None
        except SourceError as exc:
            raise ParameterError(f"parameter 'camera.source' = {spec!r}: {exc}") from None
        window = window_from(settings.roi, settings.binning, sensor)  # checked by open_source
        self._image_size = window.image_size
        self._info = camera_info_from(self._camera, self._frame_id, window)
        self._image_pub = self.create_publisher(Image, 'camera/image_raw', DRIVER_QOS)
        self._info_pub = self.create_publisher(CameraInfo, 'camera/camera_info', DRIVER_QOS)
        self._diag = Diagnostics(self, hardware_id=self._source.description)
        self._rejected = Rejections(self)
        # Every key up front: the capture thread only changes values, never the dict's size.
        self._diag.set(
            OK,
            'capturing',
            source=self._source.description,
            frames=0,
            rate=0.0,
            size='',
            encoding=self._encoding,
            **self._source.status(),
        )
        self._frames = 0
        self._sizes_warned: set[tuple[int, int]] = set()
        self._rate_window: list[float] = []

        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._capture_loop, name='camera_capture', daemon=True
        )
        self.get_logger().info(
            f'publishing {self._source.description} as {self._encoding}'
            + ('' if self._source.live else f' at {self._rate:g} Hz')
        )
        self._thread.start()

    @property
    def frames_published(self) -> int:
        return self._frames

    # --- capture thread -------------------------------------------------------------
    def _capture_loop(self) -> None:
        period = 1.0 / self._rate
        next_time = time.monotonic()
        try:
            while not self._stop.is_set():
                if self._new_window is not None:
                    try:
                        self._take_window()
                    except SourceError as exc:  # the device went away while switching
                        if self._stop.is_set():
                            break
                        self._reconnect(exc)
                        continue
                if not self._source.live:
                    delay = next_time - time.monotonic()
                    if delay > 0.0 and self._stop.wait(delay):
                        break
                    # Behind by more than a period (slow read): drop the backlog, no burst.
                    next_time = max(next_time + period, time.monotonic() - period)
                try:
                    frame = self._source.read(self.get_clock().now)
                except FrameError as exc:
                    self._rejected('frame', str(exc))
                    self._diag.update(**self._rejected.as_values())
                    continue
                except SourceError as exc:
                    if self._stop.is_set():  # interrupted by close()
                        break
                    self._reconnect(exc)
                    continue
                if frame is None:
                    self.get_logger().info(
                        f'end of {self._source.description} after {self._frames} '
                        'frames (camera.loop is false); no more frames'
                    )
                    self._diag.set(WARN, 'end of source')
                    break
                self._publish(*frame)
        except Exception as exc:  # noqa: BLE001 - report, never die silently
            if self.context.ok() and not self._stop.is_set():
                self.get_logger().error(f'capture stopped: {type(exc).__name__}: {exc}')
                self._diag.set(ERROR, f'capture stopped: {exc}')

    def _reconnect(self, exc: SourceError) -> None:
        self.get_logger().error(f'{exc}; reopening every {RECONNECT_PERIOD:g} s')
        self._diag.set(ERROR, str(exc))
        while not self._stop.wait(RECONNECT_PERIOD):
            try:
                self._source.reopen()
            except SourceError:
                continue
            self.get_logger().info(f'{self._source.description} reopened')
            self._diag.set(OK, 'capturing')
            return

    def _check(self, p: dict) -> None:
        """Refuse a camera.roi that does not fit the sensor with camera.binning."""
        try:
            window_from(p['camera.roi'], p['camera.binning'], self._sensor)
        except SettingError as exc:
            raise ParameterError(str(exc)) from None

    def _apply(self, changes: dict) -> None:
        """Take `camera.stamp_offset` from the next frame, `camera.roi` before the next read."""
        self._stamp_offset = changes.get('camera.stamp_offset', self._stamp_offset)
        if 'camera.roi' in changes:
            self._new_window = window_from(changes['camera.roi'], self._binning, self._sensor)

    def _take_window(self) -> None:
        """In the capture thread: make the frames show the camera.roi set while running."""
        window, self._new_window = self._new_window, None
        source = self._source
        try:
            if isinstance(source, WindowedSource) or source.sets_window:
                source.set_window(window)  # a GenICam device: stopped, set, started again
            else:
                self._source = WindowedSource(source, window, self._sensor)
        except SettingError as exc:
            self._rejected('window', f'{source.description} refused camera.roi: {exc}')
            self._diag.set(WARN, f'camera.roi refused: {exc}', **self._rejected.as_values())
            return
        except SourceError as exc:  # reopened later with the window it had
            self._rejected('window', f'camera.roi not applied: {exc}')
            raise
        self._image_size = window.image_size
        self._info = camera_info_from(self._camera, self._frame_id, window)
        self.get_logger().info(
            f'camera.roi: now {window.x}, {window.y}, {window.width} x {window.height}')

    def _publish(self, image, stamp, age: float = 0.0) -> None:
        """Publish a frame; its exposure's middle was `age` s before `stamp` (GenICam)."""
        height, width = image.shape[:2]
        expected = self._image_size
        if (width, height) != expected and (width, height) not in self._sizes_warned:
            self._sizes_warned.add((width, height))
            self.get_logger().warning(
                f'frame size {width}x{height} of {self._source.description} differs from '
                f'the {expected[0]}x{expected[1]} of camera.width x camera.height, camera.roi '
                'and camera.binning; publishing as is, but the tracker rejects frames of '
                'another size'
            )
            self._diag.set(
                WARN,
                f'frame size {width}x{height} is not the configured {expected[0]}x{expected[1]}',
            )
        offset = Duration(nanoseconds=round((self._stamp_offset - age) * 1e9))
        stamp_msg = (stamp + offset).to_msg()
        self._image_pub.publish(numpy_to_image(image, self._encoding, stamp_msg, self._frame_id))
        self._info.header.stamp = stamp_msg
        self._info_pub.publish(self._info)
        self._frames += 1
        now = time.monotonic()
        self._rate_window = [t for t in self._rate_window if now - t < 1.0] + [now]
        rate = (
            (len(self._rate_window) - 1) / max(now - self._rate_window[0], 1e-9)
            if len(self._rate_window) > 1
            else 0.0
        )
        self._diag.update(
            frames=self._frames,
            rate=f'{rate:.1f}',
            size=f'{width}x{height}',
            **self._source.status(),
        )

    # --- shutdown -------------------------------------------------------------------
    def close(self) -> None:
        """Stop the capture thread and release the source (called by node_main.run)."""
        if not hasattr(self, '_thread'):  # the constructor failed before the thread existed
            return
        self._stop.set()
        self._source.interrupt()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=3.0)
        if self._thread.is_alive():
            self.get_logger().warning(
                'capture thread still blocked in a read; not releasing the source'
            )
            return
        self._source.close()

    def destroy_node(self):
        self.close()
        return super().destroy_node()


GENICAM_ONLY = ('camera.exposure_time', 'camera.gain', 'camera.pixel_format')


def _genicam_settings(params: dict, spec: str) -> GenICamSettings:
    """Return the device settings of the parameters; GenICam-only ones refused elsewhere."""
    genicam = str(spec).strip().startswith('aravis:')
    defaults = {p.name: p.default for p in CAMERA_SPECS}
    if not genicam:
        for name in GENICAM_ONLY:
            if params[name] != defaults[name]:
                raise ParameterError(
                    f"parameter '{name}' = {params[name]!r} is set, but only a GenICam camera "
                    f"takes it (camera.source 'aravis:<device>', not {spec!r})"
                )
    return GenICamSettings(
        frame_rate=params['camera.rate'] if genicam else 0.0,
        exposure_time=params['camera.exposure_time'],
        gain=params['camera.gain'],
        pixel_format=params['camera.pixel_format'],
        roi=tuple(int(v) for v in params['camera.roi']),
        binning=tuple(int(v) for v in params['camera.binning']),
        buffers=params['camera.buffers'],
    )


def main(argv=None) -> int:
    return run(CameraNode, argv)


if __name__ == '__main__':
    sys.exit(main())
