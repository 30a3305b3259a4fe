"""
Serial protocol between the host (motor node) and the prism-stage controller.

ROS-free; used by the motor node (host side), the device model `risley_core.hardware.device`
and the pty emulator.  This is protocol version 2 (`PROTOCOL_VERSION`).  The firmware writer's
reference (line settings, frame layout, CRC and its check value, message types, payloads,
flags, timing, session and example frames) is docs/protocol.md; test_motor_protocol.py checks
it against this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag
import math
import struct

from risley_core.control.motion import check_stage_state

__all__ = [
    'SYNC',
    'MAX_PAYLOAD',
    'HEADER_SIZE',
    'OVERHEAD',
    'PROTOCOL_VERSION',
    'DEVICE_ID_SIZE',
    'MessageType',
    'REQUEST_TYPES',
    'PAYLOAD_SIZE',
    'ErrorFlag',
    'StateFlag',
    'ProtocolError',
    'Frame',
    'BadFrame',
    'Configure',
    'Setpoint',
    'Status',
    'Identity',
    'crc16',
    'encode_frame',
    'decode_frame',
    'encode_ping',
    'encode_enable',
    'encode_disable',
    'encode_read_status',
    'encode_configure',
    'encode_setpoint',
    'configure_payload',
    'setpoint_payload',
    'encode_status',
    'decode_configure',
    'decode_setpoint',
    'decode_status',
    'check_status',
    'encode_identify',
    'encode_identity',
    'decode_identity',
    'describe_errors',
    'StreamParser',
]

SYNC = b'\xa5\x5a'
MAX_PAYLOAD = 64
HEADER_SIZE = 5  # SYNC0 SYNC1 LEN TYPE SEQ
OVERHEAD = HEADER_SIZE + 2  # header + CRC

PROTOCOL_VERSION = 2


class MessageType(IntEnum):
    """The TYPE byte of a frame: the requests the host sends, the replies the device sends."""

    PING = 0x01
    ENABLE = 0x02
    DISABLE = 0x03
    CONFIGURE = 0x04
    SETPOINT = 0x05
    READ_STATUS = 0x06
    IDENTIFY = 0x07
    STATUS = 0x81  # device -> host: the reply to every request but IDENTIFY
    IDENTITY = 0x82  # device -> host: the reply to IDENTIFY


REQUEST_TYPES = tuple(t for t in MessageType if t < 0x80)  # what the host may send
DEVICE_ID_SIZE = 32

_CONFIGURE = struct.Struct('<ddd')
_SETPOINT = struct.Struct('<dddd')
_STATUS = struct.Struct('<BBBBIQdddd')
_IDENTITY = struct.Struct(f'<HHIdd{DEVICE_ID_SIZE}s')
PAYLOAD_SIZE = {
    MessageType.PING: 0,
    MessageType.ENABLE: 0,
    MessageType.DISABLE: 0,
    MessageType.CONFIGURE: _CONFIGURE.size,
    MessageType.SETPOINT: _SETPOINT.size,
    MessageType.READ_STATUS: 0,
    MessageType.IDENTIFY: 0,
    MessageType.STATUS: _STATUS.size,
    MessageType.IDENTITY: _IDENTITY.size,
}


class ErrorFlag(IntFlag):
    """The error flags of a STATUS (byte 0), concerning the request it answers."""

    BAD_CRC = 0x01
    UNKNOWN_TYPE = 0x02
    BAD_LENGTH = 0x04
    WATCHDOG = 0x08
    CLAMPED = 0x10
    NOT_ENABLED = 0x20
    BAD_VALUE = 0x40
    RESYNC = 0x80


class StateFlag(IntFlag):
    """The state flags of a STATUS (byte 1)."""

    ENABLED = 0x01
    CONFIGURED = 0x02
    MOVING = 0x04
    TRACKING = 0x08


class ProtocolError(ValueError):
    """A frame or payload that cannot be encoded or decoded; the message says why."""


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_TABLE = _crc_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """Compute the CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0)."""
    table = _TABLE
    for byte in bytes(data):
        crc = ((crc << 8) & 0xFFFF) ^ table[((crc >> 8) ^ byte) & 0xFF]
    return crc


@dataclass(frozen=True)
class Frame:
    """A frame that passed the length and CRC checks."""

    type: int  # noqa: A003 (the frame's TYPE field, public API across the project)
    seq: int
    payload: bytes


@dataclass(frozen=True)
class BadFrame:
    """
    A frame start whose frame was rejected.

    `reason` is "crc", "length" (LEN above the maximum) or "truncated" (a complete
    valid frame began inside its LEN).
    """

    reason: str
    type: int  # noqa: A003 (the frame's TYPE field, as in Frame.type)
    seq: int


@dataclass(frozen=True)
class Configure:
    """CONFIGURE payload: limits of both stages and the watchdog timeout (SI)."""

    max_velocity: float
    max_acceleration: float
    watchdog_timeout: float


@dataclass(frozen=True)
class Setpoint:
    """SETPOINT payload: continuous positions [rad] and feed-forward [rad/s]."""

    position1: float
    velocity1: float
    position2: float
    velocity2: float


@dataclass(frozen=True)
class Status:
    """STATUS payload, plus the SEQ of the frame it answers."""

    seq: int
    error: ErrorFlag
    state: StateFlag
    request: int  # the TYPE answered (a MessageType, or 0 for a frame rejected unread)
    counts_per_turn: int
    time: float  # device time [s]
    position1: float
    velocity1: float
    position2: float
    velocity2: float

    @property
    def positions(self) -> tuple[float, float]:
        """(position1, position2) [rad]."""
        return self.position1, self.position2

    @property
    def velocities(self) -> tuple[float, float]:
        """(velocity1, velocity2) [rad/s]."""
        return self.velocity1, self.velocity2


@dataclass(frozen=True)
class Identity:
    """IDENTITY payload, plus the SEQ of the IDENTIFY it answers."""

    seq: int
    protocol_version: int
    counts_per_turn: int
    max_velocity: float  # hardware maximum [rad/s]
    max_acceleration: float  # hardware maximum [rad/s^2]
    device_id: str


def describe_errors(error: int) -> str:
    """Return the names of the set error flags, e.g. "bad_crc|resync"; "" when none."""
    # Iterating a flag class gives its single-bit members, each named.
    return '|'.join(str(flag.name).lower() for flag in ErrorFlag if error & flag)


def _byte(name: str, value: int) -> int:
    if not isinstance(value, int) or not 0 <= value <= 255:
        raise ProtocolError(f'{name} = {value!r} must be an integer in [0, 255]')
    return value


def encode_frame(type_: int, seq: int, payload: bytes = b'') -> bytes:
    """
    Return the frame SYNC, LEN, TYPE, SEQ, PAYLOAD, CRC as bytes.

    Raises
    ------
    ProtocolError
        type_ or seq not a byte, or a payload over `MAX_PAYLOAD` bytes.

    """
    _byte('type', type_)
    _byte('seq', seq)
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f'payload of {len(payload)} bytes is longer than {MAX_PAYLOAD}')
    body = bytes((len(payload), type_, seq)) + bytes(payload)
    return SYNC + body + struct.pack('<H', crc16(body))


def decode_frame(data: bytes) -> Frame:
    """
    Decode exactly one frame; raise ProtocolError saying what is wrong with it.

    Examples
    --------
    >>> from risley_core.hardware import protocol as p
    >>> frame = p.decode_frame(bytes.fromhex('a55a000100adff'))
    >>> p.MessageType(frame.type), frame.seq, frame.payload
    (<MessageType.PING: 1>, 0, b'')
    >>> try:
    ...     p.decode_frame(bytes.fromhex('a55a000100adfe'))
    ... except p.ProtocolError as exc:
    ...     print(exc)
    CRC mismatch: frame carries 0xFEAD, content gives 0xFFAD

    """
    data = bytes(data)
    if len(data) < OVERHEAD:
        raise ProtocolError(
            f'frame of {len(data)} bytes is shorter than the {OVERHEAD}-byte minimum'
        )
    if data[:2] != SYNC:
        raise ProtocolError(f'frame starts with {data[:2].hex()}, not the sync bytes {SYNC.hex()}')
    n = data[2]
    if n > MAX_PAYLOAD:
        raise ProtocolError(f'LEN = {n} is above the maximum payload of {MAX_PAYLOAD} bytes')
    if len(data) != OVERHEAD + n:
        raise ProtocolError(f'frame of {len(data)} bytes, but LEN = {n} makes it {OVERHEAD + n}')
    (received,) = struct.unpack_from('<H', data, HEADER_SIZE + n)
    computed = crc16(data[2:HEADER_SIZE + n])
    if received != computed:
        raise ProtocolError(
            f'CRC mismatch: frame carries 0x{received:04X}, content gives 0x{computed:04X}'
        )
    return Frame(type=data[3], seq=data[4], payload=data[HEADER_SIZE:HEADER_SIZE + n])


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ProtocolError(f'{name} = {value!r} must be finite')
    return value


def encode_ping(seq: int) -> bytes:
    """
    Return the PING frame with sequence number `seq`.

    Examples
    --------
    The example of docs/protocol.md:

    >>> from risley_core.hardware import protocol as p
    >>> p.encode_ping(0).hex(' ')
    'a5 5a 00 01 00 ad ff'

    """
    return encode_frame(MessageType.PING, seq)


def encode_enable(seq: int) -> bytes:
    """Return the ENABLE frame with sequence number `seq`."""
    return encode_frame(MessageType.ENABLE, seq)


def encode_disable(seq: int) -> bytes:
    """Return the DISABLE frame with sequence number `seq`."""
    return encode_frame(MessageType.DISABLE, seq)


def encode_read_status(seq: int) -> bytes:
    """Return the READ_STATUS frame with sequence number `seq`."""
    return encode_frame(MessageType.READ_STATUS, seq)


def encode_identify(seq: int) -> bytes:
    """Return the IDENTIFY frame with sequence number `seq`."""
    return encode_frame(MessageType.IDENTIFY, seq)


def encode_identity(identity: Identity) -> bytes:
    """
    Return the device's IDENTITY frame.

    Raises ProtocolError for a device_id that is not printable ASCII of at most
    DEVICE_ID_SIZE bytes, or limits that are not > 0.
    """
    text = identity.device_id
    if not (text.isascii() and text.isprintable() and 0 < len(text) <= DEVICE_ID_SIZE):
        raise ProtocolError(
            f'device_id {text!r} must be 1 to {DEVICE_ID_SIZE} printable ASCII characters'
        )
    for name in ('max_velocity', 'max_acceleration'):
        if not _finite(name, getattr(identity, name)) > 0.0:
            raise ProtocolError(f'{name} = {getattr(identity, name)!r} must be > 0')
    payload = _IDENTITY.pack(
        identity.protocol_version & 0xFFFF,
        0,
        identity.counts_per_turn,
        identity.max_velocity,
        identity.max_acceleration,
        text.encode('ascii'),
    )
    return encode_frame(MessageType.IDENTITY, identity.seq, payload)


def decode_identity(frame: Frame) -> Identity:
    """Decode an IDENTITY frame; raise ProtocolError saying what is wrong with it."""
    if frame.type != MessageType.IDENTITY:
        raise ProtocolError(
            f'frame of type 0x{frame.type:02X} is not an IDENTITY (0x{MessageType.IDENTITY:02X})'
        )
    _check_size(MessageType.IDENTITY, frame.payload)
    version, _, cpt, vmax, amax, raw = _IDENTITY.unpack(frame.payload)
    text = raw.rstrip(b'\0')
    try:
        device_id = text.decode('ascii')
    except UnicodeDecodeError:
        raise ProtocolError(f'device_id {text!r} is not ASCII') from None
    if not device_id.isprintable() or not device_id:
        raise ProtocolError(f'device_id {text!r} is empty or not printable')
    if not (math.isfinite(vmax) and vmax > 0.0 and math.isfinite(amax) and amax > 0.0) or cpt < 1:
        raise ProtocolError(
            f'IDENTITY limits are not plausible: max_velocity {vmax!r}, '
            f'max_acceleration {amax!r}, counts_per_turn {cpt}'
        )
    return Identity(frame.seq, version, cpt, vmax, amax, device_id)


def configure_payload(cfg: Configure) -> bytes:
    """Return the 24-byte CONFIGURE payload; raise ProtocolError for a value not finite and > 0."""
    values = [
        _finite(name, getattr(cfg, name))
        for name in ('max_velocity', 'max_acceleration', 'watchdog_timeout')
    ]
    for name, value in zip(('max_velocity', 'max_acceleration', 'watchdog_timeout'), values):
        if value <= 0.0:
            raise ProtocolError(f'{name} = {value!r} must be > 0')
    return _CONFIGURE.pack(*values)


def setpoint_payload(sp: Setpoint) -> bytes:
    """Return the 32-byte SETPOINT payload; raise ProtocolError for a value that is not finite."""
    names = ('position1', 'velocity1', 'position2', 'velocity2')
    return _SETPOINT.pack(*(_finite(name, getattr(sp, name)) for name in names))


def encode_configure(seq: int, cfg: Configure) -> bytes:
    """Return the CONFIGURE frame (`configure_payload`) with sequence number `seq`."""
    return encode_frame(MessageType.CONFIGURE, seq, configure_payload(cfg))


def encode_setpoint(seq: int, sp: Setpoint) -> bytes:
    """
    Return the SETPOINT frame (`setpoint_payload`) with sequence number `seq`.

    Examples
    --------
    The example of docs/protocol.md: the header, the four doubles, the CRC.

    >>> from risley_core.hardware import protocol as p
    >>> frame = p.encode_setpoint(2, p.Setpoint(1.0, 0.5, -1.0, 0.0))
    >>> frame[:5].hex(' '), frame[-2:].hex(' ')
    ('a5 5a 20 05 02', 'a1 6d')
    >>> frame[5:-2].hex(' ', 8)
    '000000000000f03f 000000000000e03f 000000000000f0bf 0000000000000000'

    """
    return encode_frame(MessageType.SETPOINT, seq, setpoint_payload(sp))


def encode_status(status: Status) -> bytes:
    """
    Return the device's STATUS frame answering SEQ `status.seq`.

    The time is sent in whole microseconds (clamped to the u64 range); the values are
    not checked.
    """
    time_us = max(0, min(2**64 - 1, int(round(status.time * 1e6))))
    payload = _STATUS.pack(
        status.error & 0xFF,
        status.state & 0xFF,
        status.request & 0xFF,
        0,
        status.counts_per_turn,
        time_us,
        status.position1,
        status.velocity1,
        status.position2,
        status.velocity2,
    )
    return encode_frame(MessageType.STATUS, status.seq, payload)


def _check_size(type_: MessageType, payload: bytes) -> None:
    want = PAYLOAD_SIZE[type_]
    if len(payload) != want:
        raise ProtocolError(f'{type_.name} payload of {len(payload)} bytes, expected {want}')


def decode_configure(payload: bytes) -> Configure:
    """Decode a CONFIGURE payload (values not checked); raise ProtocolError if not 24 bytes."""
    _check_size(MessageType.CONFIGURE, payload)
    return Configure(*_CONFIGURE.unpack(payload))


def decode_setpoint(payload: bytes) -> Setpoint:
    """Decode a SETPOINT payload (values not checked); raise ProtocolError if not 32 bytes."""
    _check_size(MessageType.SETPOINT, payload)
    return Setpoint(*_SETPOINT.unpack(payload))


def decode_status(frame: Frame) -> Status:
    """
    Decode a STATUS frame; raise ProtocolError for another type or a payload not of 48 bytes.

    The values are checked by `check_status`.
    """
    if frame.type != MessageType.STATUS:
        raise ProtocolError(
            f'frame of type 0x{frame.type:02X} is not a STATUS (0x{MessageType.STATUS:02X})'
        )
    _check_size(MessageType.STATUS, frame.payload)
    error, state, request, _, cpt, time_us, p1, v1, p2, v2 = _STATUS.unpack(frame.payload)
    return Status(
        frame.seq, ErrorFlag(error), StateFlag(state), request, cpt, time_us * 1e-6,
        p1, v1, p2, v2,
    )


def check_status(status: Status) -> Status:
    """Return `status` if its values are in the documented ranges, else raise ProtocolError."""
    try:
        check_stage_state(status.positions, status.velocities)
    except ValueError as exc:
        raise ProtocolError(f'STATUS {exc}') from None
    if status.counts_per_turn < 1:
        raise ProtocolError(f'STATUS counts_per_turn = {status.counts_per_turn} is not >= 1')
    return status


class StreamParser:
    """
    Frames out of a byte stream in any chunking; never raises on bad input.

    `feed` returns, in order, a `Frame` for every valid frame and a `BadFrame` for
    every frame start that was rejected (LEN above `max_payload`, bad CRC, or cut
    short).  After a rejection the search resumes one byte after the rejected SYNC0.
    A frame that is not complete yet is kept until more bytes come, unless a
    complete valid frame already starts inside it (a frame cut short, or a LEN
    corrupted upwards): then it is dropped at once rather than delaying that frame.
    The buffer never holds more than one frame's worth of bytes.

    Parameters
    ----------
    max_payload : int
        largest LEN taken for a frame; a larger one is a "length" BadFrame.

    """

    def __init__(self, max_payload: int = MAX_PAYLOAD):
        self.max_payload = max_payload
        self._buf = bytearray()
        self.frames = 0
        self.bad_crc = 0
        self.bad_length = 0
        self.discarded = 0  # bytes skipped, in total
        self._discarded_unreported = 0

    def reset(self) -> None:
        """Forget buffered bytes (after reopening a port)."""
        self._buf.clear()

    def take_discarded(self) -> int:
        """Return how many bytes were discarded since the previous call."""
        n, self._discarded_unreported = self._discarded_unreported, 0
        return n

    def _discard(self, n: int) -> None:
        self.discarded += n
        self._discarded_unreported += n

    def _complete_frame_after(self, start: int) -> int | None:
        """Return the start of the first complete, valid frame at or after `start`, or None."""
        buf = self._buf
        k = buf.find(SYNC, start)
        while 0 <= k <= len(buf) - OVERHEAD:
            n = buf[k + 2]
            end = k + OVERHEAD + n
            if (
                n <= self.max_payload
                and end <= len(buf)
                and crc16(memoryview(buf)[k + 2:end - 2]) == buf[end - 2] | (buf[end - 1] << 8)
            ):
                return k
            k = buf.find(SYNC, k + 1)
        return None

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame | BadFrame]:
        """
        Take the next bytes of the stream; return the events they complete.

        The events are the frames and rejected frame starts completed by the bytes, in
        order (incomplete ones wait for more bytes).
        """
        buf = self._buf
        buf += data
        events: list[Frame | BadFrame] = []
        i = 0
        while True:
            j = buf.find(SYNC, i)
            if j < 0:
                keep = 1 if len(buf) > i and buf[-1] == SYNC[0] else 0
                self._discard(len(buf) - i - keep)
                i = len(buf) - keep
                break
            self._discard(j - i)
            i = j
            if len(buf) - i < HEADER_SIZE:
                break
            n, type_, seq = buf[i + 2], buf[i + 3], buf[i + 4]
            if n > self.max_payload:
                self.bad_length += 1
                events.append(BadFrame('length', type_, seq))
                self._discard(1)
                i += 1
                continue
            end = i + OVERHEAD + n
            if len(buf) < end:
                k = self._complete_frame_after(i + 1)
                if k is None:
                    break  # wait for the rest
                self.bad_length += 1  # cut short: a whole frame already follows
                events.append(BadFrame('truncated', type_, seq))
                self._discard(k - i)
                i = k
                continue
            received = buf[end - 2] | (buf[end - 1] << 8)
            if crc16(memoryview(buf)[i + 2:end - 2]) != received:
                self.bad_crc += 1
                events.append(BadFrame('crc', type_, seq))
                self._discard(1)
                i += 1
                continue
            self.frames += 1
            events.append(Frame(type_, seq, bytes(buf[i + HEADER_SIZE:end - 2])))
            i = end
        del buf[:i]
        return events
