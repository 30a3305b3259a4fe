"""
Target estimators: where the target is on the plane at D2, and where it will be.

The continuous tracking law commands the prisms for the time its command takes effect,
a frame's latency after the exposure, so it needs the target's motion, not just its
last position.  Two estimators, each fed the located target points (t, x, y) [s, m]:

* `KalmanEstimator` (the default): a Kalman filter per plane axis on position,
  velocity and acceleration with white-noise jerk (Bar-Shalom, "Estimation with
  Applications to Tracking and Navigation", Sec. 6.3.3).  A measurement that misses the
  prediction by more than `gate` standard deviations (a start, stop or corner) restarts
  the velocity and acceleration from their prior, keeping the position.
* `LineFitEstimator`: the least-squares line through the points of the last `window`
  s (constant velocity), restarted when a point misses its prediction by more than
  `maneuver_threshold` m; the law risley had first, kept as the baseline.

`risley loop` (`risley_core.apps.loop_study`) compares them in the in-process loop
(docs/results.md#the-tracking-loop-in-process).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

__all__ = ['TargetState', 'KalmanEstimator', 'LineFitEstimator', 'make_estimator', 'ESTIMATORS']

ESTIMATORS = ('kalman', 'line_fit')


@dataclass(frozen=True)
class TargetState:
    """Position [m], velocity [m/s] and acceleration [m/s^2] on the plane at one time."""

    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    ax: float = 0.0
    ay: float = 0.0


class LineFitEstimator:
    """
    Constant velocity from a least-squares line; see the module docstring.

    Parameters
    ----------
    window : float
        how far back [s] points enter the line.
    maneuver_threshold : float
        prediction miss [m] that restarts the line from the newest point.

    """

    def __init__(self, window: float = 0.2, maneuver_threshold: float = 0.5e-3):
        self.window = window
        self.maneuver_threshold = maneuver_threshold
        self._points: list[tuple[float, float, float]] = []
        self.restarts = 0  # manoeuvres detected

    def reset(self) -> None:
        """Forget every point."""
        self._points.clear()

    def update(self, t: float, x: float, y: float) -> bool:
        """Add the point (x, y) [m] located at t [s]; True if it restarted the estimate."""
        pts = self._points
        restarted = False
        if len(pts) >= 2:
            predicted = self.at(t)
            if math.hypot(predicted.x - x, predicted.y - y) > self.maneuver_threshold:
                del pts[:-1]
                restarted = True
                self.restarts += 1
        pts.append((t, x, y))
        while pts and pts[0][0] < t - self.window:
            pts.pop(0)
        return restarted

    def _velocity(self) -> tuple[float, float]:
        pts = self._points
        if len(pts) < 2:
            return 0.0, 0.0
        t0 = pts[-1][0]
        ts = [t - t0 for t, _, _ in pts]
        mt = sum(ts) / len(ts)
        den = sum((t - mt) ** 2 for t in ts)
        if den <= 0.0:
            return 0.0, 0.0
        mx = sum(x for _, x, _ in pts) / len(pts)
        my = sum(y for _, _, y in pts) / len(pts)
        vx = sum((t - mt) * (x - mx) for t, (_, x, _) in zip(ts, pts)) / den
        vy = sum((t - mt) * (y - my) for t, (_, _, y) in zip(ts, pts)) / den
        return vx, vy

    def at(self, t: float) -> TargetState:
        """Return the state extrapolated from the newest point to t [s] (ValueError if empty)."""
        if not self._points:
            raise ValueError('no target point yet')
        t0, x0, y0 = self._points[-1]
        vx, vy = self._velocity()
        return TargetState(x0 + vx * (t - t0), y0 + vy * (t - t0), vx, vy)


class KalmanEstimator:
    """
    Position, velocity and acceleration by a Kalman filter; see the module docstring.

    Parameters
    ----------
    measurement_sigma : float
        standard deviation [m] of a located point on the plane.
    jerk_density : float
        power spectral density [m^2/s^5] of the white-noise jerk: how fast the target's
        acceleration may change.
    gate : float
        innovation [standard deviations, both axes together] beyond which the motion
        restarts from the prior.
    velocity_prior : float
        standard deviation [m/s] of the velocity at a (re)start.
    acceleration_prior : float
        standard deviation [m/s^2] of the acceleration at a (re)start.

    """

    def __init__(
        self,
        measurement_sigma: float = 2e-5,
        jerk_density: float = 2.0,
        gate: float = 5.0,
        velocity_prior: float = 0.5,
        acceleration_prior: float = 2.0,
    ):
        self.r = measurement_sigma**2
        self.q = jerk_density
        self.gate = gate
        self.velocity_prior = velocity_prior
        self.acceleration_prior = acceleration_prior
        self.restarts = 0
        self.reset()

    def reset(self) -> None:
        """Forget every point."""
        self._t: float | None = None
        self._axes: list[tuple[list[float], list[list[float]]]] = []

    def _prior(self, position: float) -> tuple[list[float], list[list[float]]]:
        pv, pa = self.velocity_prior**2, self.acceleration_prior**2
        return [position, 0.0, 0.0], [[self.r, 0.0, 0.0], [0.0, pv, 0.0], [0.0, 0.0, pa]]

    def _predict(self, state, cov, dt: float):
        """Propagate one axis by dt [s] (constant acceleration, white-noise jerk)."""
        p, v, a = state
        h2 = 0.5 * dt * dt
        s = [p + v * dt + a * h2, v + a * dt, a]
        f = [[1.0, dt, h2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]]
        fp = [[sum(f[i][k] * cov[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        c = [[sum(fp[i][k] * f[j][k] for k in range(3)) for j in range(3)] for i in range(3)]
        q, d = self.q, dt
        qm = [
            [d**5 / 20.0, d**4 / 8.0, d**3 / 6.0],
            [d**4 / 8.0, d**3 / 3.0, d**2 / 2.0],
            [d**3 / 6.0, d**2 / 2.0, d],
        ]
        c = [[c[i][j] + q * qm[i][j] for j in range(3)] for i in range(3)]
        return s, c

    def update(self, t: float, x: float, y: float) -> bool:
        """Add the point (x, y) [m] located at t [s]; True if it restarted the motion."""
        if self._t is None or t < self._t:
            self._t = t
            self._axes = [self._prior(x), self._prior(y)]
            return False
        dt = t - self._t
        predicted = [self._predict(s, c, dt) for s, c in self._axes]
        innovations = [m - s[0] for m, (s, _) in zip((x, y), predicted)]
        nis = sum(nu * nu / (c[0][0] + self.r) for nu, (_, c) in zip(innovations, predicted))
        self._t = t
        if nis > self.gate**2:
            # A manoeuvre (start, stop, corner): the motion so far no longer predicts; the
            # next points estimate it anew.  (Keeping the old velocity with the prior's
            # covariance instead followed instantaneous corners worse: 35 against 22 px
            # at 200 mm/s in the in-process loop.)
            self.restarts += 1
            self._axes = [self._prior(x), self._prior(y)]
            return True
        updated = []
        for nu, (s, c) in zip(innovations, predicted):
            denominator = c[0][0] + self.r
            gain = [c[i][0] / denominator for i in range(3)]
            s = [s[i] + gain[i] * nu for i in range(3)]
            c = [[c[i][j] - gain[i] * c[0][j] for j in range(3)] for i in range(3)]
            updated.append((s, c))
        self._axes = updated
        return False

    def at(self, t: float) -> TargetState:
        """Return the state predicted at t [s] (ValueError if no point yet)."""
        if self._t is None:
            raise ValueError('no target point yet')
        dt = t - self._t
        (px, vx, ax), (py, vy, ay) = (s for s, _ in self._axes)
        h2 = 0.5 * dt * dt
        return TargetState(
            px + vx * dt + ax * h2, py + vy * dt + ay * h2, vx + ax * dt, vy + ay * dt, ax, ay
        )


def make_estimator(
    kind: str, measurement_sigma: float, window: float, maneuver_threshold: float,
    jerk_density: float, gate: float,
):
    """
    Return the estimator `kind` (one of `ESTIMATORS`) with its settings.

    Raises
    ------
    ValueError
        an unknown kind.

    """
    if kind == 'kalman':
        return KalmanEstimator(measurement_sigma, jerk_density, gate)
    if kind == 'line_fit':
        return LineFitEstimator(window, maneuver_threshold)
    raise ValueError(f"estimator {kind!r} must be one of {', '.join(ESTIMATORS)}")
