"""
A serial port read by a thread of its own, each chunk stamped with the time it arrived.

The motor node's cycle reads once per cycle; a reply that comes after the cycle stopped
waiting for it (a link slower than `serial.reply_wait`: a USB adapter, an emulator) would
otherwise be stamped when the next cycle reads it, up to a cycle late.  Those stamps are the
round trips' receive times (`risley_core.hardware.RoundTripClock`): late ones widen the
clock's bounds on one side only, which moves its offset and the measured request delay by
half the lateness.  The thread stamps the bytes when the kernel hands them over.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
import os
import select
import threading
import time

import serial

__all__ = ['Chunk', 'PortReader']

Chunk = tuple[float, float, bytes]  # (arrival [clock s], arrival [monotonic s], data)


class PortReader:
    """
    Read `port` in a daemon thread until `stop`; `take` returns what arrived, in order.

    A read error ends the thread; `take` raises it once every chunk before it was taken, so
    the caller meets it where it used to read.

    Parameters
    ----------
    port : serial.Serial
        an open port (timeout 0); this thread only reads it, the caller only writes.
    clock : callable
        the time [s] to stamp arrivals with (the node's clock).

    """

    def __init__(self, port: serial.Serial, clock: Callable[[], float]):
        self._port = port
        self._clock = clock
        self._chunks: deque[Chunk] = deque()
        self._error: BaseException | None = None
        self._arrived = threading.Condition()
        self._stopping = threading.Event()
        self._wake_r, self._wake_w = os.pipe()  # `stop` wakes the thread's select at once
        self._thread = threading.Thread(target=self._run, name='serial-reader', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        fd = self._port.fileno()
        while not self._stopping.is_set():
            try:
                ready, _, _ = select.select([fd, self._wake_r], [], [])
                if fd not in ready:
                    continue
                data = self._port.read(4096)
            except (serial.SerialException, OSError, ValueError) as exc:
                if self._stopping.is_set():  # closed under us on purpose
                    return
                with self._arrived:
                    self._error = exc
                    self._arrived.notify_all()
                return
            if data:
                chunk = (self._clock(), time.monotonic(), data)
                with self._arrived:
                    self._chunks.append(chunk)
                    self._arrived.notify_all()

    def take(self) -> list[Chunk]:
        """Return the chunks that arrived since the last call; raise the read error after them."""
        with self._arrived:
            if self._chunks:
                chunks = list(self._chunks)
                self._chunks.clear()
                return chunks
            if self._error is not None:
                raise self._error
            return []

    def wait(self, timeout: float) -> bool:
        """Wait at most `timeout` s for a chunk or the read error; return whether one came."""
        with self._arrived:
            return self._arrived.wait_for(
                lambda: bool(self._chunks) or self._error is not None, max(timeout, 0.0)
            )

    def stop(self) -> None:
        """Stop the thread; the port stays open for the caller to close."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        os.write(self._wake_w, b'x')
        if self._thread is not threading.current_thread():
            self._thread.join(1.0)
        os.close(self._wake_r)
        os.close(self._wake_w)
