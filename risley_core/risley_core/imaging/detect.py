"""
Detection of the white circular marker with a sub-pixel centroid (OpenCV).

Search a region of interest around the last position first, then the whole frame.
Inside it, pixels brighter than halfway between the local background (median) and
the brightest pixel form blobs; a blob is the marker only if its area, fill ratio
(a disc fills pi/4 of its box), aspect ratio and contrast fit, and it does not touch
the frame border (its centroid would be biased).  The centroid is weighted by the
intensity above that threshold over the blob grown by two pixels: a textured
background then adds nothing (subtracting the median instead let the texture around
the marker pull the centroid, a bias the calibration could not explain;
docs/results.md#calibration), and anti-aliased edges still count by their
coverage.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

__all__ = ['Detection', 'DetectorSettings', 'MarkerDetector']


@dataclass(frozen=True)
class Detection:
    """The marker found in a frame: sub-pixel centroid and the blob's measures."""

    u: float  # column [px]
    v: float  # row [px]
    area: float  # [px]
    fill_ratio: float  # area / bounding-box area (pi / 4 for a disc)
    contrast: float  # blob peak minus background [DN]


@dataclass(frozen=True)
class DetectorSettings:
    """Which blobs `MarkerDetector` takes for the marker, and its search window."""

    min_area: float = 30.0  # [px]
    max_area: float = 60000.0  # [px]
    min_fill_ratio: float = 0.6
    max_aspect_ratio: float = 1.6
    min_contrast: float = 60.0  # [DN]
    roi_half_size: int = 160  # [px]


class MarkerDetector:
    """
    Finds the marker in mono8 (or any 2-D intensity) frames; see the module docstring.

    Parameters
    ----------
    settings : DetectorSettings | None
        blob limits and window; None: `DetectorSettings()`.

    """

    def __init__(self, settings: DetectorSettings | None = None):
        self.settings = settings or DetectorSettings()
        self._kernel = np.ones((5, 5), np.uint8)

    def detect(self, image: np.ndarray, near=None) -> Detection | None:
        """
        Detect the marker in a 2-D intensity image, searched near (u, v) first.

        Parameters
        ----------
        image : np.ndarray
            the frame, (rows, columns).
        near
            (u, v) [px] to search a window of `roi_half_size` around first (the whole frame if
            not found there); among several blobs the nearest wins. None: the whole frame, the
            largest blob.

        Returns
        -------
        Detection | None
            The `Detection`, or None if no blob passes the checks.

        Raises
        ------
        ValueError
            `image` is not 2-D.

        """
        if image.ndim != 2:
            raise ValueError(f'image must be 2-D (intensity), got shape {image.shape}')
        if near is not None:
            h = self.settings.roi_half_size
            u0, v0 = int(round(near[0])), int(round(near[1]))
            ua, va = max(0, u0 - h), max(0, v0 - h)
            ub, vb = min(image.shape[1], u0 + h + 1), min(image.shape[0], v0 + h + 1)
            if ua < ub and va < vb:
                found = self._detect_in(image, ua, va, ub, vb, near)
                if found is not None:
                    return found
        return self._detect_in(image, 0, 0, image.shape[1], image.shape[0], near)

    def _detect_in(self, image, ua, va, ub, vb, near) -> Detection | None:
        s = self.settings
        roi = image[va:vb, ua:ub]
        background, peak = _median_and_peak(roi)
        if peak - background < s.min_contrast:
            return None
        level = 0.5 * (background + peak)
        if roi.dtype == np.uint8:
            _, binary = cv2.threshold(roi, level, 1, cv2.THRESH_BINARY)  # roi > level
        else:
            binary = (roi > level).astype(np.uint8)
        # Label only the box around every pixel above the level (3 px more for the centroid's
        # grown blob): the marker's few hundred pixels, not the whole frame.
        bx, by, bw, bh = cv2.boundingRect(binary)
        if bw == 0 or bh == 0:
            return None
        ox, oy = max(0, bx - 3), max(0, by - 3)
        crop = binary[oy:min(roi.shape[0], by + bh + 3), ox:min(roi.shape[1], bx + bw + 3)]
        count, labels, stats, _ = cv2.connectedComponentsWithStats(crop, connectivity=8)
        best = None
        for k in range(1, count):
            x, y, w, h, area = (int(c) for c in stats[k])
            x, y = x + ox, y + oy  # in the window
            if not (s.min_area <= area <= s.max_area):
                continue
            fill = area / float(w * h)
            if fill < s.min_fill_ratio or max(w, h) > s.max_aspect_ratio * min(w, h):
                continue
            if x <= 1 or y <= 1 or x + w >= roi.shape[1] - 1 or y + h >= roi.shape[0] - 1:
                # Cut by the search window (then the whole frame is searched) or by the
                # frame border: its centroid would be biased.
                continue
            found = self._centroid(
                image, labels, k, (x - ox, y - oy, w, h), ua + ox, va + oy, area, fill,
                background, level,
            )
            if found is None or found.contrast < s.min_contrast:
                continue
            score: float
            if near is None:
                score = -float(area)
            else:
                score = math.hypot(found.u - near[0], found.v - near[1])
            if best is None or score < best[0]:
                best = (score, found)
        return None if best is None else best[1]

    def _centroid(
        self, image, labels, k, box, ua, va, area, fill, background, level
    ) -> Detection | None:
        """Centroid of blob k of `labels` (its box x, y, w, h there; labels at ua, va)."""
        x, y, w, h = box
        ya, yb = max(0, y - 3), min(labels.shape[0], y + h + 3)
        xa, xb = max(0, x - 3), min(labels.shape[1], x + w + 3)
        mask = (labels[ya:yb, xa:xb] == k).astype(np.uint8)
        grown = cv2.dilate(mask, self._kernel) > 0
        patch = image[va + ya:va + yb, ua + xa:ua + xb].astype(np.float64)
        weight = np.where(grown, np.clip(patch - level, 0.0, None), 0.0)
        total = weight.sum()
        if total <= 0.0:
            return None
        rows, cols = np.mgrid[0:patch.shape[0], 0:patch.shape[1]]
        u = ua + xa + float((weight * cols).sum() / total)
        v = va + ya + float((weight * rows).sum() / total)
        contrast = float(patch[grown].max() - background)
        return Detection(u, v, float(area), fill, contrast)


def _median_and_peak(roi: np.ndarray) -> tuple[float, float]:
    """
    Return the median and the maximum of `roi`, as np.median and max give them.

    For mono8 from the histogram (a tenth of the time of a full-frame np.median, which
    partitions 1.4 million values).
    """
    if roi.dtype != np.uint8:
        return float(np.median(roi)), float(roi.max())
    histogram = cv2.calcHist([np.ascontiguousarray(roi)], [0], None, [256], [0, 256])
    counts = np.cumsum(histogram.ravel().astype(np.int64))  # float32 counts: exact below 2^24
    n = roi.size
    # The values of ranks (n - 1) // 2 and n // 2 (0-based) of the sorted pixels.
    low = int(np.searchsorted(counts, (n - 1) // 2 + 1))
    high = int(np.searchsorted(counts, n // 2 + 1))
    peak = int(np.flatnonzero(counts == counts[-1])[0])  # the largest value present
    return 0.5 * (low + high), float(peak)
