"""
Target motion on the plane at D2 for the simulator (x, y in the prism frame, m).

Modes: ``static`` (jump from waypoint to waypoint, `dwell` s at each; the paper's
static test), ``waypoints`` (straight lines through the waypoints at `speed`, the
paper's Q1 -> Q4 path; with `acceleration` > 0 each segment is a trapezoidal move that
stops at the next waypoint, as a manipulator moving point to point does; with 0 the
direction changes instantly), ``circle`` and ``figure_eight`` (about `center` with
`radius`, at `speed` along the path).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

__all__ = ['TargetPath', 'PATH_MODES', 'paper_static_points', 'paper_dynamic_path']

PATH_MODES = ('static', 'waypoints', 'circle', 'figure_eight')


@dataclass(frozen=True)
class TargetPath:
    """
    How the target moves on the plane (see the module docstring for the modes).

    Raises
    ------
    ValueError
        an unknown mode, no waypoints for static or waypoints, speed not > 0 (except static) or
        dwell not > 0.

    """

    mode: str
    waypoints: tuple[tuple[float, float], ...] = ((0.05, 0.05),)
    speed: float = 0.05  # [m/s]
    dwell: float = 2.0  # [s]
    center: tuple[float, float] = (0.08, 0.0)
    radius: float = 0.05  # [m]
    loop: bool = True  # static/waypoints: start over after the last point
    acceleration: float = 0.0  # [m/s^2] of waypoint moves; 0: instant corners

    def __post_init__(self) -> None:
        if self.mode not in PATH_MODES:
            raise ValueError(f'target.mode {self.mode!r} must be one of {", ".join(PATH_MODES)}')
        if self.mode in ('static', 'waypoints') and not self.waypoints:
            raise ValueError('target.waypoints must hold at least one point (x, y)')
        if self.speed <= 0.0 and self.mode != 'static':
            raise ValueError(f'target.speed = {self.speed!r} must be > 0 m/s')
        if self.dwell <= 0.0:
            raise ValueError(f'target.dwell = {self.dwell!r} must be > 0 s')

    @property
    def duration(self) -> float:
        """Time for one pass [s]."""
        if self.mode == 'static':
            return self.dwell * len(self.waypoints)
        if self.mode == 'waypoints':
            return sum(self._segment_time(seg) for seg in self._segments())
        perimeter = (
            2 * math.pi * self.radius if self.mode == 'circle' else _lemniscate_length(self.radius)
        )
        return perimeter / self.speed

    def corner_times(self) -> tuple[float, ...]:
        """
        Return the times [s] of one pass where the velocity changes at once.

        Waypoints with `acceleration` 0: the start (from rest to `speed`), every waypoint
        between and, not looping, the stop at the last; circle and figure eight: the start.
        None for trapezoidal moves and static.
        """
        if self.mode == 'static' or (self.mode == 'waypoints' and self.acceleration > 0.0):
            return ()
        if self.mode != 'waypoints':
            return (0.0,)
        times, t = [0.0], 0.0
        segments = self._segments()
        for length in segments if not self.loop else segments[:-1]:
            t += self._segment_time(length)
            times.append(t)
        return tuple(times)

    def _segments(self) -> list[float]:
        w = self.waypoints
        return [math.dist(w[i], w[i + 1]) for i in range(len(w) - 1)]

    def _segment_time(self, length: float) -> float:
        v, a = self.speed, self.acceleration
        if a <= 0.0:
            return length / v
        if length >= v * v / a:  # accelerate, cruise, brake
            return length / v + v / a
        return 2.0 * math.sqrt(length / a)  # triangular: never reaches `speed`

    def _distance_along(self, length: float, tau: float) -> float:
        """Distance covered after tau s on a segment of `length` m."""
        v, a = self.speed, self.acceleration
        if a <= 0.0:
            return min(length, v * tau)
        total = self._segment_time(length)
        tau = min(max(tau, 0.0), total)
        peak = min(v, math.sqrt(a * length))
        ramp = peak / a
        if tau < ramp:
            return 0.5 * a * tau * tau
        if tau > total - ramp:
            left = total - tau
            return length - 0.5 * a * left * left
        return 0.5 * a * ramp * ramp + peak * (tau - ramp)

    def at(self, t: float) -> tuple[float, float, int]:
        """(x, y, index) at time t >= 0; index is the waypoint (static) or segment."""
        t = max(0.0, t)
        if self.mode == 'static':
            i = int(t // self.dwell)
            i = i % len(self.waypoints) if self.loop else min(i, len(self.waypoints) - 1)
            return self.waypoints[i][0], self.waypoints[i][1], i
        if self.mode == 'waypoints':
            segments = self._segments()
            total = self.duration
            if total == 0.0:
                return self.waypoints[0][0], self.waypoints[0][1], 0
            t = t % total if self.loop else min(t, total)
            for i, length in enumerate(segments):
                span = self._segment_time(length)
                if t <= span or i == len(segments) - 1:
                    w = 0.0 if length == 0.0 else self._distance_along(length, t) / length
                    a, b = self.waypoints[i], self.waypoints[i + 1]
                    return a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), i
                t -= span
        phase = 2 * math.pi * t / self.duration
        cx, cy = self.center
        if self.mode == 'circle':
            return cx + self.radius * math.cos(phase), cy + self.radius * math.sin(phase), 0
        # Gerono lemniscate: a figure eight of half-width `radius`.
        return cx + self.radius * math.sin(phase), cy + 0.5 * self.radius * math.sin(2 * phase), 0


def _lemniscate_length(radius: float, n: int = 2000) -> float:
    total = 0.0
    prev = (0.0, 0.0)
    for i in range(1, n + 1):
        p = 2 * math.pi * i / n
        cur = (radius * math.sin(p), 0.5 * radius * math.sin(2 * p))
        total += math.dist(prev, cur)
        prev = cur
    return total


# Sec. 4.2's path, manipulator frame [m], and where risley puts it in the prism frame:
# shifted by (+270, -60) mm, the whole path stays 95 .. 152 mm off axis at D2 = 1 m,
# inside the tracking region (blind zone 4 mm, outer edge 190 mm) and clear of the
# centre, where the prisms would need unbounded speed (docs/results.md#what-the-experiments-run).
PAPER_Q = ((-0.230, -0.070), (-0.200, -0.020), (-0.140, 0.100), (-0.244, -0.090))
PAPER_PATH_OFFSET = (0.270, -0.060)


def paper_dynamic_path() -> tuple[tuple[float, float], ...]:
    """
    Return the waypoints Q1..Q4 of the paper's dynamic test (Sec. 4.2) in the prism frame [m].

    `PAPER_Q` shifted by `PAPER_PATH_OFFSET`.
    """
    ox, oy = PAPER_PATH_OFFSET
    return tuple((x + ox, y + oy) for x, y in PAPER_Q)


def paper_static_points(count: int = 35, inner: float = 0.03, outer: float = 0.16) -> tuple:
    """
    Return `count` target points spread over the tracking region.

    The paper's 35 points are not listed; these fill the annulus from `inner` to `outer` m
    evenly.
    """
    golden = math.pi * (3.0 - math.sqrt(5.0))
    points = []
    for i in range(count):
        r = math.sqrt(inner**2 + (outer**2 - inner**2) * (i + 0.5) / count)
        a = i * golden
        points.append((round(r * math.cos(a), 6), round(r * math.sin(a), 6)))
    return tuple(points)
