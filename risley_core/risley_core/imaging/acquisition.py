"""
The acquisition policy: the whole sensor to find the marker, a central window to track it.

A Risley tracker holds the marker at the image centre (the principal point), so a region of
interest around it is all that tracking needs, and it is what lets a machine-vision camera
read out at hundreds of frames a second.  The whole sensor is needed only to acquire: before
the marker is found and held, and when it is lost or about to leave the window.

`AcquisitionPolicy.update` takes each processed frame (the window it shows, the marker's
sensor pixel or None) and says when to ask the camera for another window; the camera takes
it through its `camera.roi` parameter (the mechanism a camera driver offers, e.g. GenICam's
OffsetX/OffsetY/Width/Height), and the frames that show it say when the switch is done.
ROS-free; the tracker node makes the requests.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from risley_core.imaging.window import SensorWindow

__all__ = ['AcquisitionPolicy', 'AcquisitionSettings']


@dataclass(frozen=True)
class AcquisitionSettings:
    """
    When to track through a region of interest, and which.

    roi_size : (width, height) of the tracking window [sensor px], centred on the principal
        point, rounded to multiples of `align` and clipped to the sensor.
    align : offsets and sizes are multiples of this [px] (a camera's increments; 16 suits
        most GenICam devices).
    hold_error : the marker within this of the principal point [px] ...
    hold_frames : ... in this many processed frames in a row of the whole sensor: switch to
        the window.
    edge_margin : the marker detected within this of the window's edge [px]: back to the whole
        sensor (it is about to leave the window).
    lost_frames : not detected in this many processed frames in a row: back to the whole sensor.
    switch_timeout : a requested window not shown by the frames this long after [s]: ask again.
    """

    roi_size: tuple[int, int] = (256, 256)
    align: int = 16
    hold_error: float = 20.0
    hold_frames: int = 5
    edge_margin: float = 24.0
    lost_frames: int = 2
    switch_timeout: float = 1.0


def central_window(size: tuple[int, int], align: int, sensor: tuple[int, int],
                   centre: tuple[float, float]) -> SensorWindow:
    """
    Return a window of about `size` [px] centred on `centre`, aligned to `align`, on the sensor.

    Offsets and sizes are multiples of `align` (sizes at least one `align`), the window kept on
    the sensor.
    """
    a = max(1, int(align))
    w = min(max(a, round(size[0] / a) * a), sensor[0] // a * a or sensor[0])
    h = min(max(a, round(size[1] / a) * a), sensor[1] // a * a or sensor[1])
    x = round((centre[0] + 0.5 - w / 2.0) / a) * a
    y = round((centre[1] + 0.5 - h / 2.0) / a) * a
    x = min(max(0, x), (sensor[0] - w) // a * a)
    y = min(max(0, y), (sensor[1] - h) // a * a)
    return SensorWindow(int(x), int(y), int(w), int(h))


class AcquisitionPolicy:
    """
    Decide, frame by frame, whether the camera should show the whole sensor or the window.

    Parameters
    ----------
    settings : AcquisitionSettings
        the thresholds and the window's size.
    sensor : (width, height)
        of the sensor [px].
    principal_point : (c_x, c_y)
        where the tracker holds the marker [sensor px]: the window's centre.

    """

    def __init__(self, settings: AcquisitionSettings, sensor: tuple[int, int],
                 principal_point: tuple[float, float]):
        self.settings = settings
        self.full = SensorWindow.full(sensor)
        self.roi = central_window(settings.roi_size, settings.align, sensor, principal_point)
        self.principal_point = (float(principal_point[0]), float(principal_point[1]))
        self.requested: SensorWindow | None = None  # the last window asked for
        self.requested_at = -math.inf
        self._window: SensorWindow | None = None  # what the last frame showed
        self.held = 0  # processed frames in a row of that window with the marker held
        self.missed = 0  # processed frames in a row without the marker
        self.switches = 0  # windows asked for
        self.retries = 0  # asked again after switch_timeout
        self.refusals = 0  # requests the camera refused

    @property
    def tracking_window(self) -> bool:
        """Return True when the window is what the camera was last asked for."""
        return self.requested == self.roi

    def update(self, stamp: float, window: SensorWindow, pixel) -> SensorWindow | None:
        """
        Take one processed frame; return the window to ask the camera for now, or None.

        `window`: what the frame shows; `pixel`: the marker's (u, v) [sensor px], None if not
        detected; `stamp` [s]: the frame's.
        """
        s = self.settings
        if window != self._window:  # held counts frames of the window the camera shows
            self._window, self.held = window, 0
        if pixel is None:
            self.held, self.missed = 0, self.missed + 1
        else:
            self.missed = 0
            error = math.hypot(pixel[0] - self.principal_point[0],
                               pixel[1] - self.principal_point[1])
            self.held = self.held + 1 if error <= s.hold_error else 0
        want = self._wanted(window, pixel)
        if want is None:
            return None
        if want != self.requested:
            self.requested, self.requested_at = want, stamp
            self.switches += 1
            return want
        if window != want and stamp - self.requested_at > s.switch_timeout:
            self.requested_at = stamp  # asked, but the frames still show the old window
            self.retries += 1
            return want
        return None

    def refused(self) -> None:
        """Note that the camera refused the last request: ask again only after the timeout."""
        self.refusals += 1

    def _wanted(self, window: SensorWindow, pixel) -> SensorWindow | None:
        """Return the window the camera should show after this frame (None: no opinion yet)."""
        s = self.settings
        if window == self.roi:
            if self.requested == self.full:
                return self.full  # on the way back: no new request before the whole sensor
            if self.missed >= s.lost_frames:
                return self.full
            if pixel is not None:
                u0, v0, u1, v1 = window.bounds
                inside = min(pixel[0] - u0, u1 - pixel[0], pixel[1] - v0, v1 - pixel[1])
                if inside < s.edge_margin:
                    return self.full  # about to leave the window
            return self.roi
        if self.requested == self.roi:
            # asked for the window, the frames do not show it yet: on the way, unless the
            # marker was lost meanwhile
            return self.full if self.missed >= s.lost_frames else self.roi
        if self.held >= s.hold_frames:
            return self.roi
        return self.requested  # the whole sensor, or None: nothing asked yet
