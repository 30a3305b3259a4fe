"""
The prism-stage controller (firmware model) behind the serial protocol.

ROS-free.  A `Device` answers protocol frames (`risley_core.hardware.protocol`) and moves two
rotation stages with the servo law of `risley_core.control.motion.Axis`, so the emulator and
the simulator move the prisms alike.  What the firmware does:

* limits in the device: every setpoint is followed inside the configured velocity
  and acceleration limits (the Axis law), the feed-forward velocity is clamped to
  the velocity limit (flag CLAMPED), CONFIGURE values above the hardware maxima are
  clamped to them (flag CLAMPED), non-finite or non-positive values are rejected
  (flag BAD_VALUE);
* between SETPOINTs each stage follows the last setpoint moved on along its velocity
  (`motion.Reference`, extrapolated for at most the watchdog timeout);
* watchdog: enabled and no accepted SETPOINT for longer than the watchdog timeout,
  the stages decelerate to standstill (`Axis.stop`) and every reply carries the
  WATCHDOG flag until the next accepted SETPOINT, ENABLE or DISABLE;
* DISABLE decelerates to standstill and leaves the motors unpowered; SETPOINTs are
  then ignored (flag NOT_ENABLED);
* positions are reported quantised to the encoder (`counts_per_turn`);
* IDENTIFY is answered with an IDENTITY: protocol version, encoder resolution,
  hardware maxima and `device_id`.

Time is whatever clock the caller passes as `now` [s] (monotonic in the emulator).
"""

from __future__ import annotations

import math

from risley_core.control.motion import advance, Axis, AxisLimits, quantize, Reference
import risley_core.hardware.protocol as p

__all__ = ['Device', 'DEFAULT_COUNTS_PER_TURN']

DEFAULT_COUNTS_PER_TURN = 65536


class Device:
    """
    Two stages, their controller and its end of the serial protocol.

    Parameters
    ----------
    max_velocity : float
        hardware maximum [rad/s], the limit until a CONFIGURE.
    max_acceleration : float
        hardware maximum [rad/s^2].
    counts_per_turn : int
        encoder resolution.
    watchdog_timeout : float
        the power-up watchdog timeout [s].
    now : float
        the device's power-up time [s] on the caller's clock.
    positions : tuple[float, float]
        starting angles of both stages [rad].
    max_substep : float
        longest integration step [s] of the servo law.
    device_id : str
        what IDENTITY reports (printable ASCII, at most 32 bytes).

    Raises
    ------
    ValueError
        counts_per_turn outside [1, 2^32), or watchdog_timeout or a limit not > 0 and finite.
    ProtocolError
        a device_id the protocol cannot carry.

    """

    def __init__(
        self,
        max_velocity: float = math.radians(150.0),
        max_acceleration: float = math.radians(3000.0),
        counts_per_turn: int = DEFAULT_COUNTS_PER_TURN,
        watchdog_timeout: float = 0.2,
        now: float = 0.0,
        positions: tuple[float, float] = (0.0, 0.0),
        max_substep: float = 0.001,
        device_id: str = 'risley emulator',
    ):
        if not (isinstance(counts_per_turn, int) and 1 <= counts_per_turn < 2**32):
            raise ValueError(
                f'counts_per_turn = {counts_per_turn!r} must be an integer in [1, 2^32)'
            )
        if not (watchdog_timeout > 0.0 and math.isfinite(watchdog_timeout)):
            raise ValueError(f'watchdog_timeout = {watchdog_timeout!r} must be > 0 and finite')
        self.hardware_limits = AxisLimits(max_velocity, max_acceleration)
        self.limits = self.hardware_limits
        self.counts_per_turn = counts_per_turn
        self.device_id = device_id
        p.encode_identity(self._identity(0))  # a device_id the protocol cannot carry fails here
        self.watchdog_timeout = float(watchdog_timeout)
        self.max_substep = max_substep
        self.axes = (Axis(self.limits, positions[0]), Axis(self.limits, positions[1]))
        self.references = [Reference(a.position, 0.0, now) for a in self.axes]
        self.enabled = False
        self.configured = False
        self.watchdog_tripped = False
        self.t0 = now
        self._last_step = now
        self._last_setpoint = now
        self.parser = p.StreamParser()
        self.requests = 0  # frames answered

    # -- dynamics ---------------------------------------------------------------------
    @property
    def tracking(self) -> bool:
        """Return True when enabled and following setpoints (the watchdog has not stopped it)."""
        return self.enabled and not self.watchdog_tripped

    def step(self, now: float) -> None:
        """
        Advance the stages to time `now` [s] (in substeps of at most max_substep).

        A step across the watchdog's deadline is split there, so the stages start to stop at
        the deadline itself, whatever the caller's step times (the firmware's 1 kHz tick,
        the emulator's replies).
        """
        if not now - self._last_step > 0.0:  # also NaN
            return
        deadline = self._last_setpoint + self.watchdog_timeout
        if self.tracking and self._last_step < deadline < now:
            self._advance_to(deadline)
        self._advance_to(now)

    def _advance_to(self, t: float) -> None:
        advance(self.axes, self._last_step, t - self._last_step, self.max_substep,
                self._targets_at)
        self._last_step = t

    def _targets_at(self, t: float):
        """
        Return the servo's targets at t, or None (stop).

        None when disabled, or when the watchdog tripped (no setpoint for
        watchdog_timeout s).
        """
        if self.tracking and t > self._last_setpoint + self.watchdog_timeout:  # as in step
            self.watchdog_tripped = True
        if not self.tracking:
            return None
        return [ref.at(t) for ref in self.references]

    # -- protocol ---------------------------------------------------------------------
    def receive(self, data: bytes, now: float) -> bytes:
        """
        Take bytes from the line (any chunking); return the replies to the frames they complete.

        Each reply is a STATUS, or an IDENTITY to an IDENTIFY.
        """
        return b''.join(self._answer(event, now) for event in self.parser.feed(data))

    def handle(self, frame_bytes: bytes, now: float) -> bytes:
        """
        Return the reply to one frame as written by the host (STATUS, or IDENTITY to an IDENTIFY).

        Bytes that do not hold a complete frame are answered with BAD_LENGTH (SEQ 0, request 0x00).
        """
        parser = p.StreamParser()
        events = parser.feed(frame_bytes)
        if not events:
            self.step(now)
            return self._reply(0, 0, p.ErrorFlag.BAD_LENGTH | p.ErrorFlag.RESYNC)
        extra = p.ErrorFlag.RESYNC if parser.take_discarded() else p.ErrorFlag(0)
        return b''.join(self._answer(event, now, extra) for event in events)

    def status(self, seq: int = 0, request: int = 0, error: int = 0) -> p.Status:
        """Return the STATUS the device would send now, with the `error` flags (`ErrorFlag`)."""
        cpt = self.counts_per_turn
        a1, a2 = self.axes
        moving = max(abs(a1.velocity), abs(a2.velocity)) > 2.0 * math.pi / cpt
        state = p.StateFlag(0)
        for flag, on in (
            (p.StateFlag.ENABLED, self.enabled),
            (p.StateFlag.CONFIGURED, self.configured),
            (p.StateFlag.MOVING, moving),
            (p.StateFlag.TRACKING, self.tracking),
        ):
            if on:
                state |= flag
        flags = p.ErrorFlag(error)
        if self.watchdog_tripped:
            flags |= p.ErrorFlag.WATCHDOG
        return p.Status(
            seq,
            flags,
            state,
            request,
            cpt,
            self._last_step - self.t0,
            quantize(a1.position, cpt),
            a1.velocity,
            quantize(a2.position, cpt),
            a2.velocity,
        )

    def _reply(self, seq: int, request: int, error: p.ErrorFlag) -> bytes:
        self.requests += 1
        return p.encode_status(self.status(seq, request, error))

    def _answer(self, event: p.Frame | p.BadFrame, now: float, extra: int = 0) -> bytes:
        self.step(now)
        error = p.ErrorFlag(extra) | (p.ErrorFlag.RESYNC if self.parser.take_discarded() else 0)
        if isinstance(event, p.BadFrame):
            error |= p.ErrorFlag.BAD_CRC if event.reason == 'crc' else p.ErrorFlag.BAD_LENGTH
            return self._reply(event.seq, 0, error)
        if event.type not in p.REQUEST_TYPES:
            return self._reply(event.seq, event.type, error | p.ErrorFlag.UNKNOWN_TYPE)
        kind = p.MessageType(event.type)
        if len(event.payload) != p.PAYLOAD_SIZE[kind]:
            return self._reply(event.seq, kind, error | p.ErrorFlag.BAD_LENGTH)
        if kind == p.MessageType.IDENTIFY:
            self.requests += 1
            return p.encode_identity(self._identity(event.seq))
        if kind == p.MessageType.ENABLE:
            self._enable(now)
        elif kind == p.MessageType.DISABLE:
            self.enabled = False
            self.watchdog_tripped = False
        elif kind == p.MessageType.CONFIGURE:
            error |= self._configure(p.decode_configure(event.payload), now)
        elif kind == p.MessageType.SETPOINT:
            error |= self._setpoint(p.decode_setpoint(event.payload), now)
        return self._reply(event.seq, kind, error)

    def _identity(self, seq: int) -> p.Identity:
        hw = self.hardware_limits
        return p.Identity(
            seq,
            p.PROTOCOL_VERSION,
            self.counts_per_turn,
            hw.max_velocity,
            hw.max_acceleration,
            self.device_id,
        )

    def _hold(self, now: float) -> None:
        self.references = [
            Reference(a.position, 0.0, now, self.watchdog_timeout) for a in self.axes
        ]

    def _enable(self, now: float) -> None:
        # Hold the present position at power-up, and after a watchdog stop: the setpoint that
        # stopped coming is stale, and the stages must not resume it.
        if not self.enabled or self.watchdog_tripped:
            self._hold(now)
        self.enabled = True
        self.watchdog_tripped = False
        self._last_setpoint = now

    def _configure(self, cfg: p.Configure, now: float) -> p.ErrorFlag:
        values = (cfg.max_velocity, cfg.max_acceleration, cfg.watchdog_timeout)
        if not all(math.isfinite(v) and v > 0.0 for v in values):
            return p.ErrorFlag.BAD_VALUE
        hw = self.hardware_limits
        vmax = min(cfg.max_velocity, hw.max_velocity)
        amax = min(cfg.max_acceleration, hw.max_acceleration)
        clamped = vmax < cfg.max_velocity or amax < cfg.max_acceleration
        self.limits = AxisLimits(vmax, amax)
        for axis in self.axes:
            axis.limits = self.limits
        self.watchdog_timeout = cfg.watchdog_timeout
        for ref in self.references:
            ref.max_extrapolation = self.watchdog_timeout
        self.configured = True
        return p.ErrorFlag.CLAMPED if clamped else p.ErrorFlag(0)

    def _setpoint(self, sp: p.Setpoint, now: float) -> p.ErrorFlag:
        values = (sp.position1, sp.velocity1, sp.position2, sp.velocity2)
        if not all(math.isfinite(v) for v in values):
            return p.ErrorFlag.BAD_VALUE
        if not self.enabled:
            return p.ErrorFlag.NOT_ENABLED
        vmax = self.limits.max_velocity
        v1 = min(vmax, max(-vmax, sp.velocity1))
        v2 = min(vmax, max(-vmax, sp.velocity2))
        self.references = [
            Reference(sp.position1, v1, now, self.watchdog_timeout),
            Reference(sp.position2, v2, now, self.watchdog_timeout),
        ]
        self._last_setpoint = now
        self.watchdog_tripped = False
        clamped = v1 != sp.velocity1 or v2 != sp.velocity2
        return p.ErrorFlag.CLAMPED if clamped else p.ErrorFlag(0)
