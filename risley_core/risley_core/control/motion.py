"""
Prism rotation stages: limits, the servo law, and command semantics.

Shared by the simulator's motors, the serial device emulator and the motor node, so
all three move the prisms the same way.

Command semantics (risley_msgs/PrismCommand): a position setpoint `angle` [rad,
continuous] valid at `stamp`, with a feed-forward velocity [rad/s]; between
commands the reference moves on as angle + velocity * (t - stamp), for at most
`max_extrapolation` s, then holds.  The servo follows the reference with a
time-optimal braking law inside the velocity and acceleration limits.

`CommandInput` is the receiving end shared by the simulator and the motor node: it
checks each command (finite, angles within `MAX_COMMAND_ANGLE`, stamp neither older
than the command timeout nor in the future), clamps the feed-forward to the velocity
limit before anything is extrapolated along it, unwraps the angles against the
measured ones, and says when the command stream has gone stale: with no fresh
command for `command_timeout` s the stages decelerate to rest (ros2_control's
command timeout), whatever the last command was.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

__all__ = [
    'AxisLimits',
    'Axis',
    'Reference',
    'advance',
    'substeps',
    'unwrap_near',
    'quantize',
    'CommandInput',
    'CommandRejectedError',
    'check_stage_state',
    'MAX_COMMAND_ANGLE',
    'MAX_STAGE_VELOCITY',
    'MAX_EXTRAPOLATION',
    'MAX_FUTURE_STAMP',
]

TWO_PI = 2.0 * math.pi
# Three camera frames at 30 Hz: bridges a late command, but a stalled tracker does not
# drive the prisms on along a stale feed-forward for long.
MAX_EXTRAPOLATION = 0.1  # [s]
MAX_COMMAND_ANGLE = 1e6  # [rad]; beyond that unwrapping loses all precision
# No rotation stage turns faster (about 10^4 rpm): a larger reading is a fault.
MAX_STAGE_VELOCITY = 1000.0  # [rad/s]
# Clocks of one machine agree; this allows for a stamp taken on another, NTP-synced one.
MAX_FUTURE_STAMP = 0.05  # [s]


def _clamp(x: float, lo: float, hi: float) -> float:
    """`x` limited to [lo, hi]."""
    return lo if x < lo else hi if x > hi else x


def unwrap_near(angle: float, reference: float) -> float:
    """
    Return `angle` plus a multiple of 2 pi, nearest `reference`.

    The tie at exactly pi goes to the negative side (same rule as
    risley_core.optics.solve.wrap_to_pi).
    """
    d = angle - reference
    return reference + d - TWO_PI * math.floor((d + math.pi) / TWO_PI)


@dataclass(frozen=True)
class AxisLimits:
    """
    Velocity [rad/s] and acceleration [rad/s^2] limits of one rotation stage.

    Raises
    ------
    ValueError
        a limit not > 0 and finite.

    """

    max_velocity: float
    max_acceleration: float

    def __post_init__(self) -> None:
        for name, value in (
            ('max_velocity', self.max_velocity),
            ('max_acceleration', self.max_acceleration),
        ):
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f'{name} = {value!r} must be > 0 and finite')


@dataclass
class Reference:
    """A setpoint with feed-forward, extrapolated along its velocity."""

    angle: float
    velocity: float
    stamp: float
    max_extrapolation: float = MAX_EXTRAPOLATION

    def at(self, t: float) -> tuple[float, float]:
        """
        (angle, velocity) of the reference at time t [s].

        Before its stamp too: a command is stamped for when it takes effect, which the
        tracker estimates (`tracking.TrackerSettings.command_latency`); one that arrives
        early is followed along its velocity, not held at its future angle.
        """
        dt = t - self.stamp
        if dt <= 0.0:
            return self.angle + self.velocity * max(dt, -self.max_extrapolation), self.velocity
        if dt > self.max_extrapolation:
            return self.angle + self.velocity * self.max_extrapolation, 0.0
        return self.angle + self.velocity * dt, self.velocity


class Axis:
    """
    One rotation stage: position and velocity driven towards a reference.

    Parameters
    ----------
    limits : AxisLimits
        velocity and acceleration limits.
    position : float
        starting angle [rad] (at rest).
    gain : float
        position-loop gain [1/s] near the setpoint.

    """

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
        desired = _clamp(desired + _clamp(feed_forward, -vmax, vmax), -vmax, vmax)
        dv = _clamp(desired - self.velocity, -amax * dt, amax * dt)
        new_velocity = self.velocity + dv
        self.position += 0.5 * (self.velocity + new_velocity) * dt
        self.velocity = new_velocity

    def stop(self, dt: float) -> None:
        """Decelerate towards standstill at the acceleration limit."""
        amax = self.limits.max_acceleration
        dv = _clamp(-self.velocity, -amax * dt, amax * dt)
        new_velocity = self.velocity + dv
        self.position += 0.5 * (self.velocity + new_velocity) * dt
        self.velocity = new_velocity


def substeps(dt: float, max_substep: float) -> int:
    """Return how many equal substeps `advance` takes over dt [s]: each at most max_substep."""
    return max(1, math.ceil(dt / max_substep))


def advance(axes, t_start: float, dt: float, max_substep: float, targets, after=None) -> None:
    """
    Integrate the servo law of `axes` from t_start over dt [s], in equal substeps.

    The substeps are at most max_substep s whatever the caller's cycle.

    The one servo integration of the simulator, the device emulator and the motor
    node's setpoint shaper.  `targets(t)` gives, at the end of each substep, one
    (target [rad], feed-forward [rad/s]) per axis, or None: then every axis
    decelerates to rest at its acceleration limit.  `after(t)`, when given, is called
    at the end of each substep, once the axes are at time t (the simulator moves the
    prisms behind the motors' backlash there).
    """
    if dt <= 0.0:
        return
    n = substeps(dt, max_substep)
    h = dt / n
    for i in range(1, n + 1):
        refs = targets(t_start + h * i)
        if refs is None:
            for axis in axes:
                axis.stop(h)
        else:
            for axis, (target, feed_forward) in zip(axes, refs):
                axis.step(h, target, feed_forward)
        if after is not None:
            after(t_start + h * i)


def quantize(angle: float, counts_per_turn: int) -> float:
    """Encode reading of `angle` for an encoder of `counts_per_turn` counts."""
    step = TWO_PI / counts_per_turn
    return math.floor(angle / step + 0.5) * step


def check_stage_state(positions, velocities) -> None:
    """
    Raise ValueError unless the measured state of both stages is plausible.

    Plausible: finite, angles within MAX_COMMAND_ANGLE, speeds within MAX_STAGE_VELOCITY.
    """
    for name, values, bound in (
        ('position', positions, MAX_COMMAND_ANGLE),
        ('velocity', velocities, MAX_STAGE_VELOCITY),
    ):
        for i, value in enumerate(values, 1):
            if not math.isfinite(value):
                raise ValueError(f'{name}{i} = {value!r} is not finite')
            if abs(value) > bound:
                raise ValueError(f'{name}{i} = {value!r} is beyond +-{bound:g}')


class CommandRejectedError(ValueError):
    """A command that must not move the stages; the message says why."""


class CommandInput:
    """
    The receiving end of /prisms/command for both stages (see the module doc).

    `accept` takes a command (encoder angles, feed-forward, stamp) at time `now`
    and raises CommandRejectedError saying why when it is not allowed; `references(now)`
    gives the two references to follow, or None when the stages must stop: no
    command yet, or none fresh for `command_timeout` s.  Times are seconds of one
    clock (the node's).

    Parameters
    ----------
    max_velocity : float
        feed-forward clamp [rad/s] (the stages' velocity limit).
    command_timeout : float
        age [s] beyond which a command is rejected, and without a fresh one the stages stop.
    max_future : float
        how far [s] a stamp may lie ahead of `now`.

    Raises
    ------
    ValueError
        max_velocity or command_timeout not > 0 and finite.

    """

    def __init__(
        self, max_velocity: float, command_timeout: float, max_future: float = MAX_FUTURE_STAMP
    ):
        if not (max_velocity > 0.0 and math.isfinite(max_velocity)):
            raise ValueError(f'max_velocity = {max_velocity!r} must be > 0 and finite')
        if not (command_timeout > 0.0 and math.isfinite(command_timeout)):
            raise ValueError(f'command_timeout = {command_timeout!r} must be > 0 and finite')
        self.max_velocity = max_velocity
        self.command_timeout = command_timeout
        self.max_future = max_future
        self._refs: tuple[Reference, Reference] | None = None
        self.accepted = 0
        self.clamped = 0  # accepted with the feed-forward clamped to the limit
        self.timeouts = 0  # times the stream went stale while the stages followed it
        self.unstamped = 0  # accepted with stamp 0, taken as stamped on arrival
        self._timed_out = True

    def accept(
        self,
        angles: tuple[float, float],
        velocities: tuple[float, float],
        stamp: float,
        now: float,
        measured: tuple[float, float] | None = None,
    ) -> bool:
        """
        Take a command; True if its feed-forward had to be clamped.

        `stamp` 0 means "now": in ROS a zero stamp is one never set, so the command is taken as
        stamped on arrival, and counted (`unstamped`) for the receivers to report; `measured`
        angles, when given, unwrap it.

        Parameters
        ----------
        angles : tuple[float, float]
            setpoints (theta1, theta2) [rad], continuous.
        velocities : tuple[float, float]
            feed-forward (omega1, omega2) [rad/s].
        stamp : float
            time [s] the setpoint holds for.
        now : float
            the receiver's time [s].
        measured : tuple[float, float] | None
            present angles [rad] to unwrap the setpoints against (`unwrap_near`); None: taken
            as they are.

        Raises
        ------
        CommandRejectedError
            a non-finite value, an angle beyond `MAX_COMMAND_ANGLE`, a stamp more than
            `max_future` ahead or older than `command_timeout`.

        """
        values = (*angles, *velocities, stamp)
        if not all(math.isfinite(v) for v in values):
            raise CommandRejectedError(
                f'values must be finite, got angles {angles}, velocities '
                f'{velocities}, stamp {stamp}'
            )
        if max(abs(angles[0]), abs(angles[1])) > MAX_COMMAND_ANGLE:
            raise CommandRejectedError(
                f'angles {angles} rad are beyond +-{MAX_COMMAND_ANGLE:g} rad'
            )
        if stamp == 0.0:
            stamp = now
            self.unstamped += 1
        if stamp > now + self.max_future:
            raise CommandRejectedError(f'stamped {stamp - now:.3f} s in the future')
        if now - stamp > self.command_timeout:
            raise CommandRejectedError(
                f'stale: stamped {now - stamp:.3f} s ago, more than '
                f'motor.command_timeout = {self.command_timeout:g} s'
            )
        vmax = self.max_velocity
        v1, v2 = (_clamp(v, -vmax, vmax) for v in velocities)
        a1, a2 = angles
        if measured is not None:
            a1, a2 = unwrap_near(a1, measured[0]), unwrap_near(a2, measured[1])
        self._refs = (Reference(a1, v1, stamp), Reference(a2, v2, stamp))
        self._timed_out = False
        self.accepted += 1
        clamped = (v1, v2) != tuple(velocities)
        self.clamped += clamped
        return clamped

    def references(self, now: float) -> tuple[Reference, Reference] | None:
        """Return what to follow at `now`, or None: stop (decelerate to rest)."""
        if self._refs is None or self._timed_out:
            return None
        if now - self._refs[0].stamp > self.command_timeout:
            self._timed_out = True
            self.timeouts += 1
            return None
        return self._refs

    @property
    def stale(self) -> bool:
        """Tell whether the last `references` call found no fresh command."""
        return self._timed_out

    def clear(self) -> None:
        """Forget the command: stop until the next one."""
        self._refs = None
        self._timed_out = True
