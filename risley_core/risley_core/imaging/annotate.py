"""
The tracker's debug image: what it saw and what it made of a frame, drawn on a copy.

`annotate` turns a mono8 or mono16 frame into a bgr8 image with the image centre (the
principal point the pixel error is measured from) as a cross-hair, the detector's search
window around the predicted pixel, the detected marker (circle and centroid), the pixel
error as a line from the centre to the marker, and a status line.  Lines are drawn without
anti-aliasing, so each mark has exactly its colour (the tests look for them).  Nothing here
knows ROS; the tracker node publishes the result (`tracker.debug_image`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

__all__ = ['COLOURS', 'Marks', 'annotate']

# BGR; chosen apart from each other and from grey, so a mark is told by its colour.
COLOURS = {
    'centre': (255, 255, 0),  # cyan
    'window': (0, 255, 255),  # yellow
    'marker': (0, 255, 0),  # green
    'error': (0, 0, 255),  # red
    'text': (255, 255, 255),
}
_SHIFT = 4  # cv2 fractional bits: marks are placed to 1/16 px
_CROSS = 20  # half length of the centre cross-hair [px]


@dataclass(frozen=True)
class Marks:
    """
    What to draw on a frame; pixel coordinates are (u, v) = (column, row) [px].

    Parameters
    ----------
    centre : tuple[float, float]
        the image centre the pixel error is measured from (the principal point).
    marker : tuple[float, float] | None
        the detected marker's centroid; None: not detected (no circle, no error line).
    marker_radius : float
        radius of the circle drawn around the marker [px].
    window : tuple[float, float] | None
        centre of the detector's search window (the predicted pixel); None: the whole frame
        was searched.
    window_half_size : float
        half size of the search window [px] (`detector.roi_half_size`).
    status : str
        the tracker's status (ok, lost, searching, blind_zone, ...).
    error_px : float | None
        the pixel error to print; None: not printed.

    """

    centre: tuple[float, float]
    marker: tuple[float, float] | None = None
    marker_radius: float = 10.0
    window: tuple[float, float] | None = None
    window_half_size: float = 160.0
    status: str = ''
    error_px: float | None = None


def annotate(frame: np.ndarray, marks: Marks) -> np.ndarray:
    """
    Return a bgr8 copy of `frame` with `marks` drawn on it; `frame` is not modified.

    Parameters
    ----------
    frame : np.ndarray
        mono8 (uint8) or mono16 (uint16) image, (rows, columns); a mono16 frame is scaled so
        its brightest pixel is 255, whatever bit depth the camera fills.
    marks : Marks
        what to draw.

    Returns
    -------
    np.ndarray
        (rows, columns, 3) uint8, BGR.

    Raises
    ------
    ValueError
        `frame` is not a non-empty 2-D uint8 or uint16 array, or a mark is not finite.

    """
    if not isinstance(frame, np.ndarray):
        raise ValueError(f'frame must be a numpy array, got {type(frame).__name__}')
    if frame.ndim != 2 or frame.size == 0:
        raise ValueError(f'frame must be a non-empty 2-D (mono) image, got shape {frame.shape}')
    if frame.dtype == np.uint8:
        grey = frame
    elif frame.dtype == np.uint16:
        peak = int(frame.max())
        grey = (frame.astype(np.float32) * (255.0 / max(peak, 1))).astype(np.uint8)
    else:
        raise ValueError(f'frame must be uint8 (mono8) or uint16 (mono16), got {frame.dtype}')
    out = cv2.cvtColor(np.ascontiguousarray(grey), cv2.COLOR_GRAY2BGR)  # a new array
    rows, cols = frame.shape
    thick = max(1, round(cols / 700))  # 2 px on a 1360 px frame, legible when scaled down

    def point(name: str, uv) -> tuple[int, int]:
        u, v = (float(c) for c in uv)
        if not (math.isfinite(u) and math.isfinite(v)):
            raise ValueError(f'{name} must be finite pixel coordinates, got ({u}, {v})')
        # Clipped far outside the frame: cv2 takes int32 fixed point, and the drawing is the
        # same (it is clipped at the border anyway).
        u, v = min(max(u, -2.0 * cols), 3.0 * cols), min(max(v, -2.0 * rows), 3.0 * rows)
        return round(u * (1 << _SHIFT)), round(v * (1 << _SHIFT))

    def scaled(length: float) -> int:
        return round(length * (1 << _SHIFT))

    if marks.window is not None:
        cu, cv = point('window', marks.window)
        h = scaled(marks.window_half_size)
        cv2.rectangle(out, (cu - h, cv - h), (cu + h, cv + h), COLOURS['window'], thick,
                      cv2.LINE_8, _SHIFT)
    cu, cv = point('centre', marks.centre)
    # Under the cross-hair: the error line and the marker's circle, so the centre stays visible
    # when the marker sits on it (tracking well); the centroid on top of all.
    if marks.marker is not None:
        mu, mv = point('marker', marks.marker)
        cv2.line(out, (cu, cv), (mu, mv), COLOURS['error'], thick, cv2.LINE_8, _SHIFT)
        radius = scaled(max(marks.marker_radius, 1.0))
        cv2.circle(out, (mu, mv), radius, COLOURS['marker'], thick, cv2.LINE_8, _SHIFT)
    arm = scaled(_CROSS)
    cv2.line(out, (cu - arm, cv), (cu + arm, cv), COLOURS['centre'], thick, cv2.LINE_8, _SHIFT)
    cv2.line(out, (cu, cv - arm), (cu, cv + arm), COLOURS['centre'], thick, cv2.LINE_8, _SHIFT)
    if marks.marker is not None:
        cv2.circle(out, (mu, mv), scaled(thick), COLOURS['marker'], -1, cv2.LINE_8, _SHIFT)
    text = marks.status or 'no status'
    if marks.error_px is not None and math.isfinite(marks.error_px):
        text += f'  error {marks.error_px:.1f} px'
    scale = 0.5 * thick
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    cv2.rectangle(out, (0, 0), (w + 8, h + base + 8), (0, 0, 0), -1)  # legible on white
    cv2.putText(out, text, (4, h + 4), cv2.FONT_HERSHEY_SIMPLEX, scale, COLOURS['text'], thick,
                cv2.LINE_AA)
    return out
