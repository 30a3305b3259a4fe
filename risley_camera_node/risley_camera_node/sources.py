"""
Frame sources of the camera node, free of ROS: cameras, video files, image folders.

`open_source(spec, encoding, loop, size, settings)` parses the `camera.source` string:

* ``"aravis:<device>"``: a GigE Vision or USB3 Vision camera through Aravis (`genicam.py`);
* ``"0"``, ``"1"``, ... : V4L2 device number (``/dev/video0``, ...), through OpenCV
  ``VideoCapture(index, CAP_V4L2)``;
* ``"/dev/..."``: V4L2 device path;
* a directory: the images in it (png, jpg, jpeg, bmp, tif, tiff), in natural order of
  their names (``f2.png`` before ``f10.png``);
* any other file: a video file, decoded by OpenCV (FFmpeg).

Every source's `read(now)` returns ``(image, stamp)`` with the image already in the
requested encoding (``mono8``: 2-D uint8, ``mono16``: 2-D uint16, ``bgr8``: H x W x 3 uint8)
and ``stamp = now()`` taken the moment the frame was grabbed (for a device: when the driver
handed the buffer over, before decoding), or ``None`` at the end of a file or folder that
does not loop.  A GenICam source returns ``(image, stamp, age)``: its frame's exposure was
`age` seconds before `stamp` (the device says when).  A region of interest and binning
(`window_from`, as CameraInfo gives them) are the device's for GenICam cameras and applied to
the frames of the other sources (`WindowedSource`).  Errors are `SourceError` (cannot
open; a device that stopped delivering), `SettingError` (a parameter the source cannot
take) or `FrameError` (one unreadable file in a folder; the next one may be fine).
"""

from __future__ import annotations

from collections.abc import Callable
import os
from pathlib import Path
import re
from typing import Any

import cv2
import numpy as np
from risley_core.imaging import SensorWindow

__all__ = [
    'ENCODINGS',
    'IMAGE_SUFFIXES',
    'SourceError',
    'SettingError',
    'FrameError',
    'Source',
    'FolderSource',
    'VideoSource',
    'DeviceSource',
    'window_from',
    'WindowedSource',
    'open_source',
    'convert',
]

ENCODINGS = ('mono8', 'mono16', 'bgr8')
IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff')


class SourceError(RuntimeError):
    """A source cannot be opened or stopped delivering frames; the message names it."""


class SettingError(SourceError):
    """A setting the source cannot take; the message names the parameter and what is allowed."""


class FrameError(RuntimeError):
    """One frame could not be read (e.g. a corrupt file); the source itself is usable."""


def convert(image: np.ndarray, encoding: str) -> np.ndarray:
    """
    Convert an OpenCV image (gray, BGR or BGRA; 8 or 16 bit) to `encoding`.

    mono16 keeps 16-bit samples and widens 8-bit ones (x 257: 255 becomes 65535); mono8 and
    bgr8 keep the top 8 bits of 16-bit ones.
    """
    if encoding not in ENCODINGS:
        raise ValueError(f'unsupported encoding {encoding!r} (supported: {", ".join(ENCODINGS)})')
    if image.dtype not in (np.uint8, np.uint16):
        raise FrameError(f'unsupported pixel type {image.dtype}')
    channels = 1 if image.ndim == 2 else image.shape[2]
    if channels != 1:
        code = cv2.COLOR_BGRA2GRAY if channels == 4 else cv2.COLOR_BGR2GRAY
        if encoding == 'bgr8':
            image = image if channels == 3 else cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
            return (image >> 8).astype(np.uint8) if image.dtype == np.uint16 else image
        image = cv2.cvtColor(image, code)
    gray = image.reshape(image.shape[:2])
    if encoding == 'mono16':
        return gray if gray.dtype == np.uint16 else gray.astype(np.uint16) * 257
    if gray.dtype == np.uint16:
        gray = (gray >> 8).astype(np.uint8)
    return gray if encoding == 'mono8' else cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)


def window_from(roi, binning, sensor: tuple[int, int]) -> SensorWindow:
    """Return the window of `camera.roi` and `camera.binning`; SettingError naming them."""
    try:
        return SensorWindow.from_parameters(roi, binning, sensor)
    except ValueError as exc:
        raise SettingError(str(exc)) from None


def _natural_key(path: Path) -> list[Any]:
    return [
        int(part) if part.isdigit() else part.lower() for part in re.split(r'(\d+)', path.name)
    ]


class Source:
    """
    Base of the frame sources.

    `live` sources (devices) pace themselves; the others are paced by the caller at `camera.rate`.
    """

    live = False
    description = ''

    def read(self, now: Callable[[], Any]) -> tuple[np.ndarray, Any] | None:
        raise NotImplementedError

    # A source that sets the window on its device (GenICam) says so; the others' frames are
    # cut by a WindowedSource.
    sets_window = False

    def set_window(self, window: SensorWindow) -> None:
        """Make the frames show `window` from the next one (SettingError if the device cannot)."""
        raise SettingError(f'{self.description} cannot set a region of interest itself')

    def reopen(self) -> None:
        """Try to open the source again after a SourceError (raises SourceError)."""
        raise SourceError(f'{self.description}: cannot be reopened')

    def status(self) -> dict[str, Any]:
        """Values for /diagnostics beyond the node's own (the same keys every call)."""
        return {}

    def interrupt(self) -> None:
        """Make a `read` blocked on the device return soon (with SourceError); for shutdown."""

    def close(self) -> None:
        """Release the source; safe to call more than once."""


class FolderSource(Source):
    """The images of a directory, read in natural order of their names."""

    def __init__(self, folder: str | os.PathLike, encoding: str = 'mono8', loop: bool = False):
        self.folder = Path(folder)
        self.encoding = encoding
        self.loop = loop
        self.description = f'folder {self.folder}'
        try:
            self.files = sorted(
                (
                    p
                    for p in self.folder.iterdir()
                    if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES
                ),
                key=_natural_key,
            )
        except OSError as exc:
            raise SourceError(f'cannot list folder {self.folder}: {exc.strerror}') from None
        if not self.files:
            raise SourceError(
                f'folder {self.folder} holds no images ({", ".join(IMAGE_SUFFIXES)})'
            )
        self._next = 0
        # 16-bit files keep their depth: mono16 publishes it, the others take the top 8 bits.
        self._flag = cv2.IMREAD_ANYDEPTH | (
            cv2.IMREAD_COLOR if encoding == 'bgr8' else cv2.IMREAD_GRAYSCALE
        )

    def read(self, now):
        if self._next >= len(self.files):
            if not self.loop:
                return None
            self._next = 0
        path = self.files[self._next]
        self._next += 1
        image = cv2.imread(str(path), self._flag)
        stamp = now()
        if image is None:
            raise FrameError(f'cannot read image {path}')
        return convert(image, self.encoding), stamp


class _CaptureSource(Source):
    """Common part of video files and devices (an OpenCV VideoCapture)."""

    def __init__(self, encoding: str):
        self.encoding = encoding
        self._cap: cv2.VideoCapture | None = None

    def _open(self) -> cv2.VideoCapture:
        raise NotImplementedError

    def reopen(self) -> None:
        self.close()
        self._cap = self._open()

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class VideoSource(_CaptureSource):
    """A video file decoded by OpenCV; replays from the start when `loop`."""

    def __init__(self, path: str | os.PathLike, encoding: str = 'mono8', loop: bool = False):
        super().__init__(encoding)
        self.path = Path(path)
        self.loop = loop
        self.description = f'video file {self.path}'
        self._cap = self._open()
        # A file that opens but yields no frame is not a video (or an empty one).
        ok = self._cap.grab()
        if not ok:
            self.close()
            raise SourceError(f'video file {self.path} holds no decodable frame')
        self._pending = True  # the grabbed first frame has not been returned yet

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            cap.release()
            raise SourceError(
                f'cannot open video file {self.path} (not a video OpenCV can decode)'
            )
        return cap

    def read(self, now):
        if self._cap is None:
            return None
        if self._pending:
            self._pending = False
            ok = True
        else:
            ok = self._cap.grab()
            if not ok and self.loop:
                self.reopen()
                ok = self._cap.grab()
        if not ok:
            return None
        stamp = now()
        ok, image = self._cap.retrieve()
        if not ok or image is None:
            raise FrameError(f'{self.description}: cannot decode a frame')
        return convert(image, self.encoding), stamp


class DeviceSource(_CaptureSource):
    """
    A V4L2 camera (device number or /dev path).

    Requests `size` (width, height) and a one-frame driver queue, so the frame grabbed is the
    newest one.
    """

    live = True

    def __init__(
        self, device: int | str, encoding: str = 'mono8', size: tuple[int, int] | None = None
    ):
        super().__init__(encoding)
        self.device = device
        self.size = size
        path = f'/dev/video{device}' if isinstance(device, int) else str(device)
        self.description = f'V4L2 device {path}'
        if not os.path.exists(path):
            raise SourceError(f'V4L2 device {path} does not exist')
        self._cap = self._open()

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(self.device, cv2.CAP_V4L2)
        if not cap.isOpened():
            cap.release()
            raise SourceError(
                f'cannot open {self.description} (busy, no permission, or not a capture device)'
            )
        if self.size is not None:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.size[0])
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.size[1])
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        return cap

    def read(self, now):
        if self._cap is None:
            raise SourceError(f'{self.description} is closed')
        if not self._cap.grab():
            raise SourceError(f'{self.description} delivered no frame (unplugged?)')
        stamp = now()
        ok, image = self._cap.retrieve()
        if not ok or image is None:
            raise FrameError(f'{self.description}: cannot decode a frame')
        return convert(image, self.encoding), stamp


class WindowedSource(Source):
    """Another source's frames cut to a region of interest and binned (block means)."""

    def __init__(self, source: Source, window: SensorWindow, sensor: tuple[int, int]):
        self.source = source
        self.window = window
        self.sensor = sensor
        self.live = source.live
        self.description = source.description

    def read(self, now):
        frame = self.source.read(now)
        if frame is None:
            return None
        image = frame[0]
        if image.shape[1::-1] != self.sensor:
            raise FrameError(
                f'{self.description}: a {image.shape[1]}x{image.shape[0]} frame, not the '
                f'sensor {self.sensor[0]}x{self.sensor[1]} the region of interest is cut from'
            )
        win = self.window
        rows, cols = slice(win.y, win.y + win.height), slice(win.x, win.x + win.width)
        image = image[rows, cols]
        bx, by = win.binning_x, win.binning_y
        if (bx, by) != (1, 1):
            w, h = win.image_size
            blocks = image.reshape(h, by, w, bx, *image.shape[2:])
            image = blocks.mean(axis=(1, 3)).round().astype(image.dtype)
        return (np.ascontiguousarray(image), *frame[1:])

    def set_window(self, window: SensorWindow) -> None:
        """Cut `window` from the next frame on (checked against the sensor)."""
        problem = window.problem(self.sensor)
        if problem is not None:
            raise SettingError(f"parameter 'camera.roi': {problem}")
        self.window = window

    def reopen(self) -> None:
        self.source.reopen()

    def status(self):
        return self.source.status()

    def interrupt(self) -> None:
        self.source.interrupt()

    def close(self) -> None:
        self.source.close()


def open_source(
    spec: str,
    encoding: str = 'mono8',
    loop: bool = False,
    size: tuple[int, int] | None = None,
    settings=None,
) -> Source:
    """
    Open the source named by a `camera.source` string (see the module doc).

    SourceError when it does not exist or cannot be opened.  `size` (the sensor's width and
    height) is requested from V4L2 devices and checked against GenICam ones; `settings` (a
    `genicam.GenICamSettings`) are a GenICam camera's, their `roi` and `binning` applied to
    the frames of any other source.
    """
    if encoding not in ENCODINGS:
        raise SourceError(f'unsupported encoding {encoding!r} (supported: {", ".join(ENCODINGS)})')
    spec = spec.strip()
    if not spec:
        raise SourceError('empty source')
    if spec.startswith('aravis:'):
        from .genicam import GenICamSettings, GenICamSource  # Aravis only when asked for

        device = spec.removeprefix('aravis:')
        return GenICamSource(device, encoding, settings or GenICamSettings(), size)
    window = None
    if settings is not None and size is not None:
        window = window_from(settings.roi, settings.binning, size)  # before opening
    source = _open_plain(spec, encoding, loop, size)
    if window is not None and not window.is_full(size):
        return WindowedSource(source, window, size)
    return source


def _open_plain(spec, encoding, loop, size) -> Source:
    if spec.isdigit():
        return DeviceSource(int(spec), encoding, size)
    if spec.startswith('/dev/'):
        return DeviceSource(spec, encoding, size)
    path = Path(spec).expanduser()
    if path.is_dir():
        return FolderSource(path, encoding, loop)
    if path.is_file():
        return VideoSource(path, encoding, loop)
    raise SourceError(
        f'{spec} is no device number, device, file, folder or aravis:<camera> (not found)'
    )
