"""
A camera's clock mapped to the host's: host = device + offset + drift * (device - reference).

A frame's device timestamp is when the camera took it; the host learns of it a transfer
later, never earlier, so every pair (device time, host receive time) lies on or above the
true mapping, by the transfer delay.  The mapping is the lower envelope of the pairs: the
smallest offset in each block of `block` seconds (device time) over the last `window`
seconds, a straight line fitted through those minima (its slope the drift of the camera's
oscillator against the host's; from `min_blocks` blocks on, before that an offset alone),
the line pushed down onto the lowest pair it passes.  A pair below the line by more than
`reset_below`, once a block has set it (the camera was reset, its clock set, or the host's
stepped), starts the estimate again, as does device time running backwards.  The mapping is
late by the shortest transfer, which no host can tell from the clock offset (tens of
microseconds on GigE Vision): `camera.stamp_offset` may take it off.

Used by the GenICam source (`genicam.py`); free of ROS, in integer nanoseconds.
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ['DeviceClock']


class DeviceClock:
    """The running estimate; `add` each frame's pair, `to_host` maps a device time."""

    def __init__(
        self,
        window: float = 30.0,
        block: float = 1.0,
        reset_below: float = 2e-3,
        min_blocks: int = 10,
    ):
        if not 0.0 < block < window:
            raise ValueError(f'need 0 < block ({block} s) < window ({window} s)')
        self.min_blocks = max(3, min_blocks)
        self.window_ns = int(window * 1e9)
        self.block_ns = int(block * 1e9)
        self.reset_below_ns = int(reset_below * 1e9)
        self.resets = 0
        self._pairs: deque[tuple[int, int]] = deque()  # (device, host - device)
        self._reference = 0
        self._offset = 0.0  # [ns] at the reference
        self._drift = 0.0  # [ns/ns]
        self._fitted_blocks = -1

    @property
    def ready(self) -> bool:
        """Return True once a pair has been added."""
        return bool(self._pairs)

    @property
    def offset(self) -> float:
        """Return host minus device time at the newest pair [s]."""
        if not self._pairs:
            return 0.0
        return self._line(self._pairs[-1][0]) * 1e-9

    @property
    def drift_ppm(self) -> float:
        """Return the camera clock's rate against the host's, minus one, in parts per million."""
        return self._drift * 1e6

    def delay(self, device_ns: int, host_ns: int) -> float:
        """Host receipt minus the mapped device time [s]: the transfer delay, >= 0."""
        return (host_ns - self.to_host(device_ns)) * 1e-9

    def to_host(self, device_ns: int) -> int:
        """Map a device time to host time [ns]."""
        return device_ns + round(self._line(device_ns))

    def add(self, device_ns: int, host_ns: int) -> None:
        """Take one frame's device timestamp and the host time it was received at [ns]."""
        offset = host_ns - device_ns
        if self._pairs:
            last_device = self._pairs[-1][0]
            # Far below the line is a jump only once a block has set the line: before,
            # it is a faster transfer than the first few.
            settled = last_device - self._pairs[0][0] >= self.block_ns
            if (
                device_ns <= last_device
                or device_ns - last_device > self.window_ns
                or (settled and offset < self._line(device_ns) - self.reset_below_ns)
            ):
                self.resets += 1
                self._pairs.clear()
        if not self._pairs:
            self._reference = device_ns
            self._offset = float(offset)
            self._drift = 0.0
            self._fitted_blocks = -1
        self._pairs.append((device_ns, offset))
        while device_ns - self._pairs[0][0] > self.window_ns:
            self._pairs.popleft()
        if offset < self._line(device_ns):  # a faster transfer than any yet: lower the line
            self._offset += offset - self._line(device_ns)
        blocks = (device_ns - self._pairs[0][0]) // self.block_ns
        if blocks != self._fitted_blocks:  # refit once per completed block
            self._fitted_blocks = blocks
            self._fit()

    def _line(self, device_ns: int) -> float:
        return self._offset + self._drift * (device_ns - self._reference)

    def _fit(self) -> None:
        pairs = np.array(self._pairs, dtype=np.int64)
        start = pairs[0, 0]
        block = (pairs[:, 0] - start) // self.block_ns
        minima = []
        for b in np.unique(block):
            rows = pairs[block == b]
            lowest = rows[np.argmin(rows[:, 1])]
            minima.append(lowest)
        minima = np.array(minima, dtype=np.int64)
        self._reference = int(pairs[-1, 0])
        x = (minima[:, 0] - self._reference).astype(float)
        y = minima[:, 1].astype(float)
        # A drift only from `min_blocks` blocks on: from fewer, the scatter of the minima
        # (~0.1 ms over a few seconds) would pass for hundreds of ppm.
        if len(minima) >= self.min_blocks:
            drift, offset = np.polyfit(x, y, 1)
        else:
            drift, offset = 0.0, float(y.min())
        # Onto the lower envelope: no pair of the window lies below the line.
        residual = pairs[:, 1].astype(float) - (
            offset + drift * (pairs[:, 0] - self._reference).astype(float)
        )
        self._drift = float(drift)
        self._offset = float(offset + residual.min())
