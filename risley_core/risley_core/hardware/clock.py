"""
The device's clock on the host's: when a STATUS was measured, in the host's time.

A STATUS carries the device time its positions were sampled at (`protocol.Status.time`, since
power-up).  The device samples between the host writing the request and reading the reply,
so each exchange bounds the offset host - device to [sent - time, received - time].  Over a
short window every exchange's bounds hold at once (the clocks drift by some 1e-4 at most,
0.1 ms a second); their intersection is the offset's estimate, its midpoint the value and
half its width the uncertainty.  So the bound is as tight as the fastest round trip in the
window, whatever the host's scheduling does to the others.  With the offset, each exchange
also tells how long its request took to reach the device (write to sample, `request_delay`):
what a host leads its next setpoint by, so that it holds when the device takes it.  Round
trips cannot tell one way from the other: on a link slower back than forth by d the delay
comes out d / 2 long (and the sample times d / 2 late).  Bounds that do not intersect (the
device restarted, a clock jumped, drift beyond the window's width) start the window over.
A camera's frames come one way only: `risley_camera_node.device_clock` fits their lower
envelope instead.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import statistics

__all__ = ['RoundTripClock']


@dataclass
class _Bound:
    device_time: float
    low: float  # sent - device_time: the offset is at least this
    high: float  # received - device_time: at most this


class RoundTripClock:
    """
    Map device times to host times from the exchanges' send and receive times.

    Parameters
    ----------
    window : float
        how long [s of device time] an exchange's bounds are kept.

    """

    def __init__(self, window: float = 1.0):
        if not window > 0.0:
            raise ValueError(f'window = {window!r} must be > 0')
        self.window = window
        self._bounds: deque[_Bound] = deque()
        self._lows: deque[_Bound] = deque()  # decreasing lows: the window's highest first
        self._highs: deque[_Bound] = deque()  # increasing highs: the window's lowest first
        self.restarts = 0  # windows started over (bounds that did not intersect)

    def add(self, sent: float, device_time: float, received: float) -> None:
        """Take one exchange: request written at `sent`, reply read at `received` (host s)."""
        if not sent <= received:
            raise ValueError(f'reply read at {received!r} before its request at {sent!r}')
        bound = _Bound(device_time, sent - device_time, received - device_time)
        if self._bounds and (
            device_time < self._bounds[-1].device_time  # the device restarted
            or bound.low > self._highs[0].high
            or bound.high < self._lows[0].low
        ):
            self.restarts += 1
            self._bounds.clear()
            self._lows.clear()
            self._highs.clear()
        self._bounds.append(bound)
        while self._lows and self._lows[-1].low <= bound.low:
            self._lows.pop()
        self._lows.append(bound)
        while self._highs and self._highs[-1].high >= bound.high:
            self._highs.pop()
        self._highs.append(bound)
        while self._bounds[0].device_time < device_time - self.window:
            old = self._bounds.popleft()
            if self._lows[0] is old:
                self._lows.popleft()
            if self._highs[0] is old:
                self._highs.popleft()

    @property
    def offset(self) -> float | None:
        """Return host - device time [s], or None before the first exchange."""
        if not self._bounds:
            return None
        return 0.5 * (self._lows[0].low + self._highs[0].high)

    @property
    def uncertainty(self) -> float | None:
        """Return the largest error [s] of `offset` over the window: half the bounds' width."""
        if not self._bounds:
            return None
        return 0.5 * (self._highs[0].high - self._lows[0].low)

    @property
    def request_delay(self) -> float | None:
        """
        Return the median time [s] from a request's write to the device's sample, over the window.

        Each exchange's is `device_time + offset - sent`: at least 0 and, like the offset, known
        to within `uncertainty`.  None before the first exchange.
        """
        offset = self.offset
        if offset is None:
            return None
        return statistics.median(offset - b.low for b in self._bounds)

    def to_host(self, device_time: float) -> float | None:
        """Return the host time of a device time, or None before the first exchange."""
        offset = self.offset
        return None if offset is None else device_time + offset
