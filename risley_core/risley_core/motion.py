"""Prism rotation stages: limits, the servo law, and command semantics.

Shared by the simulator's motors, the serial device emulator and the motor node, so
all three move the prisms the same way.

Command semantics (risley_msgs/PrismCommand): a position setpoint `angle` [rad,
continuous] valid at `stamp`, with a feed-forward velocity [rad/s]; between
commands the reference moves on as angle + velocity * (t - stamp), for at most
`max_extrapolation` s, then holds.  The servo follows the reference with a
time-optimal braking law inside the velocity and acceleration limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["AxisLimits", "Axis", "Reference", "clamp", "unwrap_near", "quantize"]

TWO_PI = 2.0 * math.pi


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def unwrap_near(angle: float, reference: float) -> float:
    """`angle` plus a multiple of 2 pi, nearest `reference`; the tie at exactly pi
    goes to the negative side (same rule as risley_core.solve.wrap_to_pi)."""
    d = angle - reference
    return reference + d - TWO_PI * math.floor((d + math.pi) / TWO_PI)


@dataclass(frozen=True)
class AxisLimits:
    """Velocity [rad/s] and acceleration [rad/s^2] limits of one rotation stage."""

    max_velocity: float
    max_acceleration: float

    def __post_init__(self) -> None:
        for name, value in (("max_velocity", self.max_velocity),
                            ("max_acceleration", self.max_acceleration)):
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"{name} = {value!r} must be > 0 and finite")


@dataclass
class Reference:
    """A setpoint with feed-forward, extrapolated along its velocity."""

    angle: float
    velocity: float
    stamp: float
    # Three camera frames at 30 Hz: bridges a late command, but a stalled tracker
    # does not drive the prisms on along a stale feed-forward for long.
    max_extrapolation: float = 0.1

    def at(self, t: float) -> tuple[float, float]:
        """(angle, velocity) of the reference at time t [s]."""
        dt = t - self.stamp
        if dt <= 0.0:
            return self.angle, self.velocity
        if dt > self.max_extrapolation:
            return self.angle + self.velocity * self.max_extrapolation, 0.0
        return self.angle + self.velocity * dt, self.velocity


class Axis:
    """One rotation stage: position and velocity driven towards a reference."""

    def __init__(self, limits: AxisLimits, position: float = 0.0, gain: float = 40.0):
        self.limits = limits
        self.position = float(position)
        self.velocity = 0.0
        self.gain = gain  # [1/s] of the position loop near the setpoint

    def step(self, dt: float, target: float, feed_forward: float = 0.0) -> None:
        """Advance by dt [s] towards `target` [rad] moving at `feed_forward` [rad/s]."""
        if dt <= 0.0:
            return
        vmax, amax = self.limits.max_velocity, self.limits.max_acceleration
        error = target - self.position
        # Brake in time: the fastest speed from which the stage still stops at the
        # target, blended into a linear loop near it; plus the reference's own speed.
        braking = math.sqrt(2.0 * amax * abs(error))
        desired = math.copysign(min(braking, self.gain * abs(error)), error)
        desired = clamp(desired + clamp(feed_forward, -vmax, vmax), -vmax, vmax)
        dv = clamp(desired - self.velocity, -amax * dt, amax * dt)
        new_velocity = self.velocity + dv
        self.position += 0.5 * (self.velocity + new_velocity) * dt
        self.velocity = new_velocity

    def stop(self, dt: float) -> None:
        """Decelerate towards standstill at the acceleration limit."""
        amax = self.limits.max_acceleration
        dv = clamp(-self.velocity, -amax * dt, amax * dt)
        new_velocity = self.velocity + dv
        self.position += 0.5 * (self.velocity + new_velocity) * dt
        self.velocity = new_velocity


def quantize(angle: float, counts_per_turn: int) -> float:
    """Encoder reading of `angle` for an encoder of `counts_per_turn` counts."""
    step = TWO_PI / counts_per_turn
    return math.floor(angle / step + 0.5) * step
