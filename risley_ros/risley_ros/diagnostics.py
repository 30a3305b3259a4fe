"""Publishing /diagnostics without diagnostic_updater (not on PyPI), counting what a node skips."""

from __future__ import annotations

import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

OK, WARN, ERROR, STALE = (
    DiagnosticStatus.OK,
    DiagnosticStatus.WARN,
    DiagnosticStatus.ERROR,
    DiagnosticStatus.STALE,
)


def percentile(values, q: float) -> float:
    """Return the nearest-rank `q` quantile (0 < q < 1) of the non-empty `values`."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


class Diagnostics:
    """
    One DiagnosticStatus per node, published on /diagnostics at `period` s.

    `set` may be called from any thread (the tracker's worker, the camera's capture
    thread) while the timer publishes: a lock keeps the values consistent.
    """

    def __init__(self, node: Node, hardware_id: str = '', period: float = 1.0):
        self._node = node
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._name = f'{node.get_name()}'
        self._hardware_id = hardware_id
        self._lock = threading.Lock()
        self.level, self.message = OK, 'starting'
        self._values: dict[str, str] = {}
        self._timer = node.create_timer(period, self.publish)

    def set(self, level: bytes | int, message: str, **values) -> None:  # noqa: A003 public API
        with self._lock:
            self.level = level
            self.message = message
            self._values.update({k: str(v) for k, v in values.items()})

    def update(self, **values) -> None:
        """Change values, keep level and message."""
        with self._lock:
            self._values.update({k: str(v) for k, v in values.items()})

    @property
    def values(self) -> dict[str, str]:
        """Return a copy of the present values."""
        with self._lock:
            return dict(self._values)

    def publish(self) -> None:
        with self._lock:
            status = DiagnosticStatus(
                name=self._name, hardware_id=self._hardware_id, message=self.message
            )
            status.level = self.level if isinstance(self.level, bytes) else bytes([self.level])
            status.values = [KeyValue(key=k, value=v) for k, v in self._values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [status]
        self._pub.publish(msg)


class ThrottledLog:
    """
    A logger's lines at most one per `period` s for each key, decided before rclpy is called.

    rclpy's own `throttle_duration_sec` and `once` filter only after finding the caller,
    which reads its source file through `inspect` (0.6 ms a call on the development
    machine): on a 200 Hz path a suppressed line cost as much as a logged one, and a node
    that fell behind logged its way further behind.  Safe from any thread.
    """

    def __init__(self, logger, period: float = 2.0):
        self._logger = logger
        self._period = period
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}

    def _due(self, key: str, period: float) -> bool:
        now = time.monotonic()
        with self._lock:
            if now - self._last.get(key, -math.inf) < period:
                return False
            self._last[key] = now
            return True

    def warning(self, key: str, message: str, period: float | None = None) -> None:
        """Log `message` as a warning unless a line of `key` went out less than `period` ago."""
        if self._due(key, self._period if period is None else period):
            self._logger.warning(message)

    def error(self, key: str, message: str, period: float | None = None) -> None:
        """Log `message` as an error unless a line of `key` went out less than `period` ago."""
        if self._due(key, self._period if period is None else period):
            self._logger.error(message)

    def info_once(self, key: str, message: str) -> None:
        """Log `message` the first time `key` is seen."""
        if self._due(key, math.inf):
            self._logger.info(message)


class Rejections:
    """
    Counts the inputs a node skips (or changes), per kind, and logs them rate-limited per kind.

    The log: the first at once, then at most one line per `period` s saying how many more
    came.  `counts` maps "rejected_<kind>" (or a key given to `note`) to totals, which the
    node puts on /diagnostics.
    """

    def __init__(self, node: Node, period: float = 2.0):
        self._logger = node.get_logger()
        self._period = period
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}
        self.last: dict[str, str] = {}  # the latest message of each key
        self._last_log: dict[str, float] = {}
        self._unlogged: dict[str, int] = {}

    def __call__(self, kind: str, reason: str) -> None:
        """Note that a message of `kind` ("command", "joint_state", "frame", ...) was skipped."""
        self.note(f'rejected_{kind}', f'skipped a {kind.replace("_", " ")}: {reason}')

    def note(self, key: str, message: str) -> None:
        """
        Count one event under `key` and log `message`, rate-limited per kind.

        `message` is logged unless one of its kind was logged less than `period` s ago.
        """
        now = time.monotonic()
        with self._lock:
            self.counts[key] = self.counts.get(key, 0) + 1
            self.last[key] = message
            if now - self._last_log.get(key, -1e18) < self._period:
                self._unlogged[key] = self._unlogged.get(key, 0) + 1
                return
            more = self._unlogged.pop(key, 0)
            self._last_log[key] = now
            total = self.counts[key]
        suffix = (
            f' ({more} more since the last report, {total} in all)'
            if more
            else f' ({total} in all)'
        )
        self._logger.warning(message + suffix)

    def as_values(self) -> dict[str, int]:
        """Return a copy of the counts, for /diagnostics."""
        with self._lock:
            return dict(self.counts)


class StageTimes:
    """
    Where the time of each processed frame goes, stage by stage, for /diagnostics.

    Per stage: the mean and the largest time over every frame since the start (what a run
    is summarised by), and the 95th percentile over the last `recent` frames (the live view).
    `as_values` gives one key per stage, `time_<stage>_ms`, valued "mean M p95 P max X".
    """

    def __init__(self, stages, recent: int = 100):
        self.stages = tuple(stages)
        self._recent = {s: [] for s in self.stages}
        self._sum = dict.fromkeys(self.stages, 0.0)
        self._max = dict.fromkeys(self.stages, 0.0)
        self._count = dict.fromkeys(self.stages, 0)
        self._size = recent

    def add(self, stage: str, seconds: float) -> None:
        """Count `seconds` spent in `stage` by one frame."""
        window = self._recent[stage]
        window.append(seconds)
        if len(window) > self._size:
            del window[0]
        self._sum[stage] += seconds
        self._count[stage] += 1
        self._max[stage] = max(self._max[stage], seconds)

    def as_values(self) -> dict[str, str]:
        """Return the `time_<stage>_ms` values of the stages that have run."""
        values = {}
        for stage in self.stages:
            n = self._count[stage]
            if not n:
                continue
            p95 = percentile(self._recent[stage], 0.95)
            values[f'time_{stage}_ms'] = (
                f'mean {self._sum[stage] / n * 1e3:.2f} p95 {p95 * 1e3:.2f} '
                f'max {self._max[stage] * 1e3:.2f}'
            )
        return values
