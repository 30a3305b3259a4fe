"""
The part of the sensor an image shows: a region of interest and binning, as CameraInfo has them.

`sensor_msgs/CameraInfo` (REP 104) gives `roi` in full-sensor, unbinned pixels and
`binning_x/y`; the image is roi.width / binning_x by roi.height / binning_y.  Pixel
centres are at integer coordinates on the sensor and in the image (the convention of the
detector and of `Camera.principal_point`), so image pixel u covers sensor pixels
x + b u ... x + b u + b - 1 and its centre is at x + b u + (b - 1) / 2.

Used by the camera node (which cuts or sets the window), the sim (which renders only it)
and the tracker (which maps what it detects back to the sensor).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ['SensorWindow']


@dataclass(frozen=True)
class SensorWindow:
    """A window of the sensor [sensor px] and its binning; `full` for the whole sensor."""

    x: int
    y: int
    width: int
    height: int
    binning_x: int = 1
    binning_y: int = 1

    @classmethod
    def full(cls, sensor: tuple[int, int]) -> SensorWindow:
        """Return the whole sensor, unbinned."""
        return cls(0, 0, int(sensor[0]), int(sensor[1]))

    @classmethod
    def from_roi(cls, roi, binning, sensor: tuple[int, int]) -> SensorWindow:
        """
        Return the window of a CameraInfo-style roi (x, y, width, height) and binning.

        A zero width or height runs to the sensor's edge (all zeros: the whole sensor, as
        CameraInfo's default means); binning 0 is 1, as CameraInfo's default means.
        """
        x, y, w, h = (int(v) for v in roi)
        bx, by = (max(1, int(b)) for b in binning)
        return cls(x, y, w or int(sensor[0]) - x, h or int(sensor[1]) - y, bx, by)

    @classmethod
    def from_parameters(cls, roi, binning, sensor: tuple[int, int]) -> SensorWindow:
        """
        Return the window of parameters `camera.roi` and `camera.binning` on `sensor`.

        Raises ValueError naming both parameters and what is wrong (`problem`).
        """
        window = cls.from_roi(roi, binning, sensor)
        problem = window.problem(sensor)
        if problem is not None:
            raise ValueError(
                f"parameter 'camera.roi' = {list(roi)} with 'camera.binning' = "
                f'{list(binning)}: {problem} (camera.width x camera.height)'
            )
        return window

    @property
    def image_size(self) -> tuple[int, int]:
        """Return the (width, height) of the images of this window [image px]."""
        return (self.width // self.binning_x, self.height // self.binning_y)

    def is_full(self, sensor: tuple[int, int]) -> bool:
        """Return True when the window is the whole sensor, unbinned."""
        return self == SensorWindow.full(sensor)

    def problem(self, sensor: tuple[int, int]) -> str | None:
        """Return what is wrong with the window on a sensor of `sensor` px, or None."""
        if (
            self.width <= 0
            or self.height <= 0
            or self.x < 0
            or self.y < 0
            or self.x + self.width > sensor[0]
            or self.y + self.height > sensor[1]
        ):
            return (
                f'the region {self.x}, {self.y}, {self.width} x {self.height} does not fit the '
                f'sensor {sensor[0]}x{sensor[1]}'
            )
        for name, value, size in (
            ('x offset', self.x, self.binning_x),
            ('y offset', self.y, self.binning_y),
            ('width', self.width, self.binning_x),
            ('height', self.height, self.binning_y),
        ):
            if value % size:
                return f'its {name} {value} is not a multiple of the binning {size}'
        return None

    def to_sensor(self, u: float, v: float) -> tuple[float, float]:
        """Map an image pixel (u, v) to the sensor [sensor px]."""
        return (
            self.x + self.binning_x * u + (self.binning_x - 1) / 2.0,
            self.y + self.binning_y * v + (self.binning_y - 1) / 2.0,
        )

    def to_image(self, u: float, v: float) -> tuple[float, float]:
        """Map a sensor pixel (u, v) to the image [image px]; the inverse of `to_sensor`."""
        return (
            (u - self.x - (self.binning_x - 1) / 2.0) / self.binning_x,
            (v - self.y - (self.binning_y - 1) / 2.0) / self.binning_y,
        )

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Return the sensor coordinates of the outermost pixel centres: u0, v0, u1, v1."""
        u0, v0 = self.to_sensor(0, 0)
        w, h = self.image_size
        u1, v1 = self.to_sensor(w - 1, h - 1)
        return (u0, v0, u1, v1)
