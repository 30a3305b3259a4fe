"""
GenICam cameras (GigE Vision, USB3 Vision) through Aravis, free of ROS.

`camera.source: aravis:<device>` opens `<device>` as Aravis names it: an IP address
(``aravis:192.168.1.20``; opened directly, no discovery broadcast), a device id as
``arv-tool-0.8`` lists it (``aravis:Basler-21234567``), or ``aravis:`` alone for the first
camera found.  Aravis is used through GObject introspection (Debian's
``gir1.2-aravis-0.8``; PyGObject in the venv, ``scripts/aravis_tools.sh``); it is imported
only when such a source is opened.

Settings (`GenICamSettings`) are checked against the ranges the device reports (its
GenICam features), each before it is written; an error names the parameter, the value and the
device's range.  Regions of interest and binning are given as `CameraInfo` gives them: the
region in full-sensor (unbinned) pixels, the published image roi.width / binning_x wide.

Stamps: where the device stamps its frames (GigE Vision, USB3 Vision do), the device time
mapped to the host clock (`DeviceClock`: offset and drift tracked, reported) plus half the
exposure, the device's stamp taken as the start of the exposure as SFNC cameras latch it;
else the host's receive time minus half the exposure.  Either way the stamp means the
middle of the exposure; `camera.stamp_offset` adds what the device does not say (a camera
that latches at the end of the exposure, say: /diagnostics counts `late_stamps`, frames
stamped less than half an exposure before they arrived, which no exposure-start stamp can be).

Buffers: a pool of `buffers`; a frame is never served behind a newer one (older ready
buffers are handed back, counted as `skipped`); incomplete frames (lost packets), frames
the device sent while no buffer was free (`underruns`) and missing frame ids are counted.
A device that stops delivering for `stall_timeout` (or whose control channel is lost)
raises SourceError; `reopen` opens it again with the same settings.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
import threading
import time
from typing import Any

import cv2
import numpy as np

from .device_clock import DeviceClock
from .sources import FrameError, SettingError, Source, SourceError, window_from

__all__ = ['GenICamSettings', 'GenICamSource', 'PIXEL_FORMATS', 'load_aravis']

SCHEME = 'aravis:'

# PFNC names the source converts, with their sample depth [bits] (unpacked, little-endian,
# in 16-bit containers above 8) and how to make gray or BGR of them.
PIXEL_FORMATS = {
    'Mono8': 8,
    'Mono10': 10,
    'Mono12': 12,
    'Mono14': 14,
    'Mono16': 16,
    'RGB8': 8,
    'BGR8': 8,
    'BayerRG8': 8,
    'BayerBG8': 8,
    'BayerGB8': 8,
    'BayerGR8': 8,
}
# GenICam names the sensor's top-left 2 x 2; OpenCV names its pattern by the second row's
# second and third pixels: GenICam RG is OpenCV BG (as cv_bridge maps bayer_rggb8).
_BAYER_TO_BGR = {
    'BayerRG8': cv2.COLOR_BayerBG2BGR,
    'BayerBG8': cv2.COLOR_BayerRG2BGR,
    'BayerGB8': cv2.COLOR_BayerGR2BGR,
    'BayerGR8': cv2.COLOR_BayerGB2BGR,
}
# The device's pixel format each published encoding prefers, best first.
_PREFERRED = {
    'mono8': (
        'Mono8',
        'Mono16',
        'Mono12',
        'Mono10',
        'Mono14',
        'BayerRG8',
        'BayerBG8',
        'BayerGB8',
        'BayerGR8',
        'RGB8',
        'BGR8',
    ),
    'mono16': ('Mono16', 'Mono14', 'Mono12', 'Mono10', 'Mono8'),
    'bgr8': (
        'BGR8',
        'RGB8',
        'BayerRG8',
        'BayerBG8',
        'BayerGB8',
        'BayerGR8',
        'Mono8',
        'Mono16',
        'Mono12',
        'Mono10',
        'Mono14',
    ),
}


def load_aravis():
    """Import Aravis 0.8 through GObject introspection, or raise SourceError saying how."""
    try:
        import gi

        gi.require_version('Aravis', '0.8')
        from gi.repository import Aravis
    except (ImportError, ValueError) as exc:
        raise SourceError(
            f"Aravis is not available to this Python ({exc}): install Debian's "
            'gir1.2-aravis-0.8 and PyGObject (sudo bash scripts/aravis_tools.sh)'
        ) from None
    return Aravis


@dataclass(frozen=True)
class GenICamSettings:
    """What the camera node sets on the device; zero or negative means "the device's own"."""

    frame_rate: float = 0.0  # [Hz] AcquisitionFrameRate; 0: the device's
    exposure_time: float = 0.0  # [s] ExposureTime; 0: the device's
    gain: float = -1.0  # Gain in the device's unit (dB on most); negative: the device's
    pixel_format: str = ''  # PFNC name; '': the best for the encoding
    roi: tuple[int, int, int, int] = (0, 0, 0, 0)  # x, y, width, height [sensor px]; 0 w/h: full
    binning: tuple[int, int] = (1, 1)
    buffers: int = 4
    stall_timeout: float = 2.0  # [s] without a frame: the device is gone


@dataclass
class _Counts:
    frames: int = 0
    incomplete: int = 0
    skipped: int = 0
    stalls: int = 0
    late_stamps: int = 0


class GenICamSource(Source):
    """One GenICam device streaming through Aravis; see the module doc."""

    live = True

    def __init__(
        self,
        device: str,
        encoding: str = 'mono8',
        settings: GenICamSettings = GenICamSettings(),
        sensor_size: tuple[int, int] | None = None,
    ):
        self.Aravis = load_aravis()
        self.device = device
        self.encoding = encoding
        self.settings = settings
        self.expected_sensor = sensor_size
        self.description = f'GenICam camera {device or "(first found)"}'
        self.clock = DeviceClock()
        self.counts = _Counts()
        self.pixel_format = ''
        self.exposure = 0.0  # [s] as the device reports it after setting
        self.frame_rate = 0.0
        self._camera = None
        self._stream = None
        self._handler = 0
        self._lost = threading.Event()
        self._interrupted = threading.Event()
        self._stream_infos: dict[str, int] = {}
        self._last_frame_id: int | None = None
        self.missing_frames = 0
        self._leads: deque[int] = deque(maxlen=200)  # receipt minus stamp [ns]
        self._open()

    # --- opening ----------------------------------------------------------------------
    def _open(self) -> None:
        try:
            camera = self.Aravis.Camera.new(self.device or None)
        except Exception as exc:  # GLib.Error: no such device, unreachable
            raise SourceError(f'cannot open {self.description}: {_message(exc)}') from None
        try:
            self._configure(camera)
            stream = camera.create_stream(None, None)
            if stream is None:
                raise SourceError(f'{self.description}: no stream could be created')
            payload = camera.get_payload()
            for _ in range(self.settings.buffers):
                stream.push_buffer(self.Aravis.Buffer.new_allocate(payload))
            self._lost.clear()
            device = camera.get_device()
            lost = self._lost  # not self: the handler must not keep the source alive
            handler = device.connect('control-lost', lambda *_: lost.set())
            camera.start_acquisition()
        except Exception as exc:  # SettingError, or GLib.Error from a feature write
            _release(camera)
            # Drop the device now, not when the traceback goes: it holds the control channel.
            camera = stream = None
            if isinstance(exc, SourceError):
                raise
            raise SourceError(f'{self.description}: {_message(exc)}') from None
        self._camera, self._stream, self._handler = camera, stream, handler
        self._last_frame_id = None
        self.description = (
            f'GenICam camera {camera.get_vendor_name()} {camera.get_model_name()} '
            f'{camera.get_device_id()}'
        )

    def _configure(self, camera) -> None:
        """Check each setting against the device's range, then write it."""
        s = self.settings
        sensor = camera.get_sensor_size()
        sensor = (sensor.width, sensor.height) if hasattr(sensor, 'width') else tuple(sensor)
        self.sensor_size = sensor
        if self.expected_sensor is not None and tuple(self.expected_sensor) != sensor:
            raise SettingError(
                f"parameters 'camera.width' x 'camera.height' = "
                f'{self.expected_sensor[0]}x{self.expected_sensor[1]} are not the sensor of '
                f'{self.description}, {sensor[0]}x{sensor[1]}: the geometry (principal point, '
                'pixel pitch) must describe the whole sensor'
            )
        available = list(camera.dup_available_pixel_formats_as_strings() or [])
        self.pixel_format = self._choose_format(available)
        # Binning first: the offset and size ranges depend on it.
        bx, by = s.binning
        if camera.is_binning_available():
            _check_int(
                'camera.binning',
                bx,
                camera.get_x_binning_bounds(),
                camera.get_x_binning_increment(),
                'BinningHorizontal',
            )
            _check_int(
                'camera.binning',
                by,
                camera.get_y_binning_bounds(),
                camera.get_y_binning_increment(),
                'BinningVertical',
            )
            camera.set_binning(bx, by)
        elif (bx, by) != (1, 1):
            raise SettingError(
                f"parameter 'camera.binning' = {list(s.binning)}: "
                f'{self.description} has no binning'
            )
        window = window_from(s.roi, s.binning, sensor)
        x, y, w, h = window.x, window.y, window.width, window.height
        region = (x // bx, y // by, w // bx, h // by)  # GenICam: in binned pixels
        # Offsets to 0 first: the size's range depends on them, theirs on the size.
        if camera.is_region_offset_available():
            camera.set_integer('OffsetX', 0)
            camera.set_integer('OffsetY', 0)
        _check_int(
            'camera.roi',
            region[2],
            camera.get_width_bounds(),
            camera.get_width_increment(),
            'Width (binned px)',
        )
        _check_int(
            'camera.roi',
            region[3],
            camera.get_height_bounds(),
            camera.get_height_increment(),
            'Height (binned px)',
        )
        camera.set_region(0, 0, region[2], region[3])
        if camera.is_region_offset_available():
            _check_int(
                'camera.roi',
                region[0],
                camera.get_x_offset_bounds(),
                camera.get_x_offset_increment(),
                'OffsetX (binned px)',
            )
            _check_int(
                'camera.roi',
                region[1],
                camera.get_y_offset_bounds(),
                camera.get_y_offset_increment(),
                'OffsetY (binned px)',
            )
        elif region[:2] != (0, 0):
            raise SettingError(
                f"parameter 'camera.roi' = {list(s.roi)}: "
                f'{self.description} cannot offset its region'
            )
        camera.set_region(*region)
        self.roi = (x, y, w, h)
        if s.exposure_time > 0.0:
            if not camera.is_exposure_time_available():
                raise SettingError(
                    f"parameter 'camera.exposure_time': {self.description} has no ExposureTime"
                )
            low, high = _bounds(camera.get_exposure_time_bounds())
            _check_float(
                'camera.exposure_time',
                s.exposure_time,
                low * 1e-6,
                high * 1e-6,
                's',
                'ExposureTime',
            )
            camera.set_exposure_time(s.exposure_time * 1e6)
        if s.gain >= 0.0:
            if not camera.is_gain_available():
                raise SettingError(f"parameter 'camera.gain': {self.description} has no Gain")
            low, high = _bounds(camera.get_gain_bounds())
            _check_float('camera.gain', s.gain, low, high, '', 'Gain')
            camera.set_gain(s.gain)
        if s.frame_rate > 0.0:
            if not camera.is_frame_rate_available():
                raise SettingError(
                    f"parameter 'camera.rate': {self.description} has no AcquisitionFrameRate"
                )
            low, high = _bounds(camera.get_frame_rate_bounds())
            _check_float('camera.rate', s.frame_rate, low, high, 'Hz', 'AcquisitionFrameRate')
            camera.set_frame_rate(s.frame_rate)
        camera.set_pixel_format_from_string(self.pixel_format)
        self.exposure = (
            camera.get_exposure_time() * 1e-6 if camera.is_exposure_time_available() else 0.0
        )
        self.frame_rate = camera.get_frame_rate() if camera.is_frame_rate_available() else 0.0

    def _choose_format(self, available: list[str]) -> str:
        wanted = self.settings.pixel_format
        if wanted:
            if wanted not in PIXEL_FORMATS:
                raise SettingError(
                    f"parameter 'camera.pixel_format' = {wanted!r} is not one this node "
                    f'converts ({", ".join(PIXEL_FORMATS)}; packed formats are not)'
                )
            if wanted not in available:
                raise SettingError(
                    f"parameter 'camera.pixel_format' = {wanted!r}: {self.description} offers "
                    f'{", ".join(available) or "none"}'
                )
            if self.encoding == 'mono16' and not wanted.startswith('Mono'):
                raise SettingError(
                    f"parameter 'camera.pixel_format' = {wanted!r} cannot be published as "
                    'mono16 (a Mono format can)'
                )
            return wanted
        for name in _PREFERRED[self.encoding]:
            if name in available:
                return name
        raise SettingError(
            f'{self.description} offers no pixel format this node converts to '
            f'{self.encoding} ({", ".join(available) or "none"})'
        )

    # --- reading ----------------------------------------------------------------------
    def read(self, now: Callable[[], Any]):
        """Return (image, stamp, age): `now()` at the read, the exposure's middle age s before."""
        if self._stream is None:
            raise SourceError(f'{self.description} is closed')
        deadline = time.monotonic() + self.settings.stall_timeout
        while True:
            if self._lost.is_set():
                raise SourceError(f'{self.description}: control of the device lost')
            if self._interrupted.is_set():
                raise SourceError(f'{self.description}: interrupted')
            buffer = self._stream.timeout_pop_buffer(100_000)  # [us]
            if buffer is not None:
                buffer = self._newest(buffer)
                frame = self._take(buffer, now)
                if frame is not None:
                    return frame
                continue
            if time.monotonic() > deadline:
                self.counts.stalls += 1
                raise SourceError(
                    f'{self.description} delivered no frame for '
                    f'{self.settings.stall_timeout:g} s (unplugged, or its network down?)'
                )

    def _newest(self, buffer):
        """Hand back ready buffers older than the newest one: serve the newest frame."""
        self._note_frame_id(buffer)
        while True:
            newer = self._stream.try_pop_buffer()
            if newer is None:
                return buffer
            self._note_frame_id(newer)
            self._stream.push_buffer(buffer)
            self.counts.skipped += 1
            buffer = newer

    def _note_frame_id(self, buffer) -> None:
        """Count the frame ids never seen: frames the device sent and no buffer took."""
        frame_id = buffer.get_frame_id()
        last, self._last_frame_id = self._last_frame_id, frame_id
        if last is None:
            return
        gap = frame_id - last - 1
        if gap < 0 and last > 0xF000 and frame_id < 0x1000:
            gap += 0xFFFF  # GigE Vision 1 block ids: 16 bits, 0 reserved, 65535 then 1
        self.missing_frames += max(gap, 0)

    def _take(self, buffer, now):
        t_now = now()
        wall_ns = time.time_ns()
        try:
            status = buffer.get_status()
            if status != self.Aravis.BufferStatus.SUCCESS:
                self.counts.incomplete += 1
                return None
            image = self._image(buffer)
            device_ns = buffer.get_timestamp()
            host_ns = buffer.get_system_timestamp() or wall_ns
        finally:
            self._stream.push_buffer(buffer)
        half_exposure = round(self.exposure * 0.5e9)
        if device_ns > 0:
            self.clock.add(device_ns, host_ns)
            middle_ns = self.clock.to_host(device_ns) + half_exposure
        else:
            middle_ns = host_ns - half_exposure
        # The exposure ended before the frame arrived, so the middle is at least half an
        # exposure before the receipt: a stamp later than that says the device latches its
        # timestamp later than the exposure's start (camera.stamp_offset corrects it).
        if host_ns - middle_ns < half_exposure:
            self.counts.late_stamps += 1
        self._leads.append(host_ns - middle_ns)
        self.counts.frames += 1
        return image, t_now, (wall_ns - middle_ns) * 1e-9

    def _image(self, buffer) -> np.ndarray:
        width, height = buffer.get_image_width(), buffer.get_image_height()
        name = self.pixel_format
        bits = PIXEL_FORMATS[name]
        channels = 3 if name in ('RGB8', 'BGR8') else 1
        dtype = np.uint16 if bits > 8 else np.uint8
        data = buffer.get_image_data()
        row = width * channels * np.dtype(dtype).itemsize + buffer.get_image_padding().x_padding
        if len(data) < row * height:
            raise FrameError(
                f'{self.description}: {len(data)} bytes for a {width}x{height} {name} frame'
            )
        rows = np.frombuffer(data, np.uint8, row * height).reshape(height, row)
        pixels = rows[:, : width * channels * np.dtype(dtype).itemsize]
        pixels = pixels.view('<u2' if bits > 8 else np.uint8).reshape(height, width, channels)
        if channels == 1:
            pixels = pixels[:, :, 0]
        return _convert(pixels, name, bits, self.encoding)

    # --- status and life cycle ----------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """Counters and the clock estimate for /diagnostics; the same keys every time."""
        infos = {}
        if self._stream is not None:
            for key in ('n_underruns', 'n_missing_packets', 'n_resent_packets'):
                try:
                    infos[key] = self._stream.get_info_uint64_by_name(key)
                except Exception:  # noqa: BLE001 - an Aravis without that statistic
                    infos[key] = 0
            self._stream_infos = infos
        infos = self._stream_infos
        return {
            'pixel_format': self.pixel_format,
            'exposure': f'{self.exposure:.6g}',
            'device_rate': f'{self.frame_rate:.6g}',
            'roi': ' '.join(str(v) for v in self.roi),
            'binning': f'{self.settings.binning[0]} {self.settings.binning[1]}',
            'incomplete': self.counts.incomplete,
            'underruns': infos.get('n_underruns', 0),
            'missing_frames': self.missing_frames,
            'missing_packets': infos.get('n_missing_packets', 0),
            'resent_packets': infos.get('n_resent_packets', 0),
            'skipped': self.counts.skipped,
            'stamp_source': 'device' if self.clock.ready else 'host',
            'clock_offset': f'{self.clock.offset:.6f}',
            'clock_drift_ppm': f'{self.clock.drift_ppm:.2f}',
            'clock_resets': self.clock.resets,
            # receipt minus stamp, median of the last 200 frames: transfer + half the exposure
            'stamp_lead': f'{np.median(self._leads) * 1e-9:.6f}' if self._leads else '',
            'late_stamps': self.counts.late_stamps,
        }

    sets_window = True

    def set_window(self, window) -> None:
        """
        Stop, write the new region and binning, start again (the GenICam way).

        The device's ranges and increments are checked as at the start; refused, the old
        region is set again and SettingError says why.  A device that cannot be opened with
        the old region either has gone: SourceError, and `reopen` tries the old region.
        """
        old = self.settings
        self.settings = replace(old, roi=(window.x, window.y, window.width, window.height),
                                binning=(window.binning_x, window.binning_y))
        self.close()
        try:
            self._open()
        except SourceError as exc:
            self.settings = old
            self._open()  # raises SourceError when the device is gone
            raise SettingError(str(exc)) from None

    def interrupt(self) -> None:
        self._interrupted.set()

    def reopen(self) -> None:
        self.close()
        self._interrupted.clear()
        self._open()

    def close(self) -> None:
        """Stop acquiring and drop the device, which gives its control channel back."""
        camera, self._camera, self._stream = self._camera, None, None
        if camera is not None:
            camera.get_device().disconnect(self._handler)
            _release(camera)


def _convert(pixels: np.ndarray, name: str, bits: int, encoding: str) -> np.ndarray:
    """Convert a device frame to `encoding`: mono16 fills 16 bits, mono8 takes the top 8."""
    if name.startswith('Mono'):
        if bits > 8:
            full = pixels << (16 - bits) if bits < 16 else pixels
        else:
            full = None
        if encoding == 'mono16':
            return full if full is not None else pixels.astype(np.uint16) << 8
        gray = (full >> 8).astype(np.uint8) if full is not None else pixels
        return gray if encoding == 'mono8' else cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    if name in _BAYER_TO_BGR:
        bgr = cv2.cvtColor(np.ascontiguousarray(pixels), _BAYER_TO_BGR[name])
    elif name == 'RGB8':
        bgr = cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)
    else:
        bgr = np.ascontiguousarray(pixels)
    return bgr if encoding == 'bgr8' else cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


def _bounds(bounds) -> tuple[float, float]:
    return (bounds.min, bounds.max) if hasattr(bounds, 'min') else tuple(bounds)


def _check_int(param: str, value: int, bounds, increment: int, feature: str) -> None:
    low, high = _bounds(bounds)
    if not low <= value <= high or (increment > 1 and (value - low) % increment):
        step = f' in steps of {increment}' if increment > 1 else ''
        raise SettingError(
            f"parameter '{param}': {feature} {value} is outside the device's range "
            f'[{low}, {high}]{step}'
        )


def _check_float(param, value, low, high, unit, feature) -> None:
    if not low <= value <= high:
        unit = f' {unit}' if unit else ''
        raise SettingError(
            f"parameter '{param}' = {value:g}{unit} is outside the device's {feature} range "
            f'[{low:g}, {high:g}]{unit}'
        )


def _message(exc: Exception) -> str:
    return getattr(exc, 'message', None) or str(exc)


def _release(camera) -> None:
    try:
        camera.stop_acquisition()
    except Exception:  # noqa: BLE001 - a device already gone cannot be stopped
        pass
