"""
A camera's exposure window and where in it the image stamp lies.

A frame integrates the light of its exposure, `exposure_time` s long.  A camera or driver
stamps it at one instant of that window, `stamp_at`:

* 'start': the start of exposure (V4L2 drivers that set V4L2_BUF_FLAG_TSTAMP_SRC_SOE,
  uvcvideo among them since the flag was introduced in Linux 3.15, as the UVC 1.1
  specification defines the stamp: "when the raw frame capture begins"; many
  machine-vision cameras latch their own timestamp there too, which is device-specific);
* 'middle': the middle of exposure, the instant a target moving at constant velocity is
  seen at (the centroid of its blur);
* 'end': the end of exposure (V4L2_BUF_FLAG_TSTAMP_SRC_EOF, V4L2's default, is the end
  of the frame's readout, later still; so is a stamp taken when the buffer is dequeued,
  the grab time risley's camera node uses).

A tracker that reads the prism angles at the stamp sees a moving target's blurred centroid
where it was at the middle of the exposure, so a stamp at the start (end) biases it by
v * exposure_time / 2 behind (ahead).  With `exposure_time` 0 all three coincide.
"""

from __future__ import annotations

__all__ = ['STAMP_AT', 'exposure_window', 'subframe_times']

STAMP_AT = ('start', 'middle', 'end')


def exposure_window(end: float, exposure_time: float, stamp_at: str):
    """
    Return (start, end, stamp) [s] of an exposure that ends at `end` [s].

    Parameters
    ----------
    end : float
        time [s] the exposure ends (the simulator renders a frame once it is over).
    exposure_time : float
        length [s] of the exposure, >= 0.
    stamp_at : str
        one of `STAMP_AT`: where in the window the stamp lies.

    Returns
    -------
    tuple[float, float, float]
        start, end and stamp of the exposure [s]; with exposure_time 0 all are `end`.

    Raises
    ------
    ValueError
        a negative exposure_time or an unknown stamp_at.

    """
    if not exposure_time >= 0.0:
        raise ValueError(f'exposure_time = {exposure_time!r} must be >= 0')
    if stamp_at not in STAMP_AT:
        raise ValueError(f'stamp_at = {stamp_at!r} must be one of {STAMP_AT}')
    if exposure_time == 0.0:
        return end, end, end
    start = end - exposure_time
    stamp = {'start': start, 'middle': end - 0.5 * exposure_time, 'end': end}[stamp_at]
    return start, end, stamp


def subframe_times(start: float, end: float, n: int) -> list[float]:
    """
    Return the middles [s] of `n` equal slices of the window [start, end].

    Their mean is the window's middle; n = 1 gives the middle alone.
    """
    if n < 1:
        raise ValueError(f'n = {n} must be >= 1')
    step = (end - start) / n
    return [start + (k + 0.5) * step for k in range(n)]
