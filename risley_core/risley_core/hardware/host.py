"""
The host's end of the serial link, free of any serial library.

`HostLink` keeps the session: sequence numbers, the stream parser, replies matched to
their requests by SEQ, missing and invalid replies.  `SetpointShaper` is what the host
streams: the device's own servo law (`risley_core.control.motion.Axis`) following the
command inside the limits, so that a far command goes out as a ramp.  The bytes on the
line are `risley_core.hardware.protocol`.
"""

from __future__ import annotations

from risley_core.control.motion import advance, Axis, AxisLimits, substeps
from risley_core.hardware.protocol import (
    BadFrame,
    check_status,
    decode_identity,
    decode_status,
    encode_frame,
    Frame,
    Identity,
    MessageType,
    ProtocolError,
    Setpoint,
    Status,
    StreamParser,
)

__all__ = ['HostLink', 'SetpointShaper']


class HostLink:
    """
    Host-side bookkeeping of the serial link, free of any serial library.

    Sequence numbers, the parser, replies matched to requests by SEQ, and missing
    replies.

    `request` returns the bytes to write; `receive` takes the bytes read and returns
    the replies (STATUS, or IDENTITY to an IDENTIFY) that answer a pending request.
    A request without a reply after `reply_timeout` s counts as missing (`missing`,
    `consecutive_missing`); so does a reply whose values are outside the documented
    ranges (`check_status`), which is counted in `invalid` and never returned, its
    reason kept in `last_invalid`.

    Parameters
    ----------
    reply_timeout : float
        time [s] after which a request without a reply is missing (`serial.timeout`).

    """

    def __init__(self, reply_timeout: float):
        self.reply_timeout = reply_timeout
        self.parser = StreamParser()
        self._seq = 0
        self._pending: dict[int, tuple[int, float]] = {}
        self.sent = 0
        self.replies = 0
        self.missing = 0
        self.consecutive_missing = 0
        self.invalid = 0
        self.last_invalid = ''
        self.unmatched = 0  # frames that answer no pending request, or are no reply

    def reset(self) -> None:
        """Forget pending requests and buffered bytes (after reopening the port)."""
        self.parser.reset()
        self._pending.clear()
        self.consecutive_missing = 0

    @property
    def pending(self) -> int:
        """Return the number of requests sent and neither answered nor expired."""
        return len(self._pending)

    def request(self, type_: int, payload: bytes, now: float) -> bytes:
        """
        Return the frame to write for a request of `type_` with `payload`, sent at `now` [s].

        The request takes the next SEQ (0 .. 255, wrapping) and awaits its reply.
        """
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFF
        frame = encode_frame(type_, seq, payload)
        self._pending[seq] = (type_, now)
        self.sent += 1
        return frame

    def receive(self, data: bytes, now: float) -> list[Status | Identity]:
        """
        Take the bytes read at `now` [s]; return the valid replies to pending requests.

        The replies that answer a pending request are returned in order; then the
        requests past the timeout are expired.
        """
        out = []
        for event in self.parser.feed(data):
            reply = self._match(event)
            if reply is not None:
                out.append(reply)
        self.expire(now)
        return out

    def _match(self, event: Frame | BadFrame) -> Status | Identity | None:
        replies = (MessageType.STATUS, MessageType.IDENTITY)
        if not isinstance(event, Frame) or event.type not in replies:
            self.unmatched += 1
            return None
        pending = self._pending.get(event.seq)
        # An IDENTITY answers only an IDENTIFY; a STATUS names the request it answers
        # (0x00: rejected before its TYPE could be trusted; an IDENTIFY that a device of
        # protocol version 1 does not know is answered by a STATUS too).
        if (
            pending is None
            or (event.type == MessageType.IDENTITY and pending[0] != MessageType.IDENTIFY)
            or (
                event.type == MessageType.STATUS
                and len(event.payload) > 2
                and event.payload[2] not in (0, pending[0])
            )
        ):
            self.unmatched += 1
            return None
        del self._pending[event.seq]
        try:
            reply: Status | Identity = (
                check_status(decode_status(event))
                if event.type == MessageType.STATUS
                else decode_identity(event)
            )
        except ProtocolError as exc:
            self.invalid += 1
            self.consecutive_missing += 1
            self.last_invalid = str(exc)
            return None
        self.replies += 1
        self.consecutive_missing = 0
        return reply

    def expire(self, now: float) -> int:
        """Count requests older than the reply timeout as missing; return how many."""
        late = [seq for seq, (_, sent) in self._pending.items() if now - sent > self.reply_timeout]
        for seq in late:
            del self._pending[seq]
        self.missing += len(late)
        self.consecutive_missing += len(late)
        return len(late)


class SetpointShaper:
    """
    What the host streams, kept inside the limits.

    One `Axis` per stage (the device's own servo law) follows the reference; its
    position and velocity are the SETPOINT.  So a command far away is streamed as a
    ramp at most at max velocity, never as a jump.

    Parameters
    ----------
    limits : AxisLimits
        the limits the device was configured with.
    max_substep : float
        longest integration step [s] of the servo law.

    """

    def __init__(self, limits: AxisLimits, max_substep: float = 0.002):
        self.limits = limits
        self.max_substep = max_substep
        self.axes = (Axis(limits), Axis(limits))

    def set_limits(self, limits: AxisLimits) -> None:
        """Follow new limits from the next step; faster stages brake to the new velocity."""
        self.limits = limits
        for axis in self.axes:
            axis.limits = limits

    @property
    def speed(self) -> float:
        """Return the faster stage's streamed speed [rad/s]."""
        return max(abs(axis.velocity) for axis in self.axes)

    def reset(self, positions: tuple[float, float], velocities: tuple[float, float]) -> None:
        """Start from the measured state; velocities are clamped to the limit."""
        vmax = self.limits.max_velocity
        for axis, p, v in zip(self.axes, positions, velocities):
            axis.position = float(p)
            axis.velocity = max(-vmax, min(vmax, float(v)))

    def step(
        self,
        dt: float,
        targets: tuple[float, float] | None,
        feed_forward: tuple[float, float] = (0.0, 0.0),
    ) -> Setpoint:
        """
        Advance by dt [s] towards `targets` moving at `feed_forward`; return the SETPOINT.

        With targets None, decelerate to rest at the acceleration limit (a stale command
        stream).
        """
        if targets is None:
            advance(self.axes, 0.0, dt, self.max_substep, lambda t: None)
        else:
            # The reference moves on along its feed-forward through the step, as the device
            # moves a setpoint on, and is at `targets` at the step's end: held there, the
            # substeps before would chase a target ahead of them (the stream ~dt/2 ahead of
            # a ramp).  And the law takes each substep's target at the substep's end, which
            # puts it one substep h ahead of the reference: each target is taken h earlier.
            h = dt / substeps(dt, self.max_substep)  # advance's substep
            refs = tuple(zip(targets, feed_forward))
            advance(self.axes, 0.0, dt, self.max_substep,
                    lambda t: [(x + v * (t - dt - h), v) for x, v in refs])
        a1, a2 = self.axes
        return Setpoint(a1.position, a1.velocity, a2.position, a2.velocity)
