"""The serial protocol and the device model (risley_core.hardware.protocol, .device); no ROS."""

import math
import struct

from paper import ROOT
import pytest
from risley_core.control import AxisLimits
from risley_core.hardware import Device, HostLink, SetpointShaper
from risley_core.hardware import protocol as p

VMAX = math.radians(150.0)
AMAX = math.radians(3000.0)


def reply(data):
    """Return the one STATUS in `data`."""
    return p.decode_status(p.decode_frame(data))


def enabled_device(**kwargs):
    dev = Device(VMAX, AMAX, **kwargs)
    assert reply(dev.handle(p.encode_enable(0), 0.0)).error == 0
    return dev


def run(dev, t0, t1, dt=0.001):
    """Step the device from t0 to t1 at 1 kHz; return [(t, velocity1, position1)]."""
    out = []
    n = round((t1 - t0) / dt)
    for k in range(1, n + 1):
        t = t0 + k * dt
        dev.step(t)
        out.append((t, dev.axes[0].velocity, dev.axes[0].position))
    return out


# -- CRC and frames ----------------------------------------------------------------------


def test_crc16_ccitt_false_check_value():
    assert p.crc16(b'123456789') == 0x29B1
    assert p.crc16(b'') == 0xFFFF


def test_frame_layout_is_sync_len_type_seq_payload_crc_little_endian():
    frame = p.encode_frame(0x05, 7, b'\x01\x02\x03')
    assert frame[:5] == bytes([0xA5, 0x5A, 3, 0x05, 7])
    assert frame[5:8] == b'\x01\x02\x03'
    assert struct.unpack('<H', frame[8:])[0] == p.crc16(frame[2:8])
    assert len(frame) == p.OVERHEAD + 3
    assert p.encode_ping(0).hex() == 'a55a000100adff'  # the example in the docstring


def test_payload_sizes_match_the_documented_layout():
    assert p.PAYLOAD_SIZE == {
        p.MessageType.PING: 0,
        p.MessageType.ENABLE: 0,
        p.MessageType.DISABLE: 0,
        p.MessageType.CONFIGURE: 24,
        p.MessageType.SETPOINT: 32,
        p.MessageType.READ_STATUS: 0,
        p.MessageType.IDENTIFY: 0,
        p.MessageType.STATUS: 48,
        p.MessageType.IDENTITY: 56,
    }
    assert max(p.PAYLOAD_SIZE.values()) <= p.MAX_PAYLOAD


def test_round_trips():
    cfg = p.Configure(2.5, 50.0, 0.2)
    frame = p.decode_frame(p.encode_configure(9, cfg))
    assert (frame.type, frame.seq) == (p.MessageType.CONFIGURE, 9)
    assert p.decode_configure(frame.payload) == cfg

    sp = p.Setpoint(7.123456789012345, -0.5, -1e3, 2.0)
    frame = p.decode_frame(p.encode_setpoint(255, sp))
    assert (frame.type, frame.seq) == (p.MessageType.SETPOINT, 255)
    assert p.decode_setpoint(frame.payload) == sp  # float64: exact

    st = p.Status(
        seq=3,
        error=p.ErrorFlag.WATCHDOG | p.ErrorFlag.RESYNC,
        state=p.StateFlag.ENABLED,
        request=p.MessageType.SETPOINT,
        counts_per_turn=65536,
        time=12.345678,
        position1=1.0,
        velocity1=-2.0,
        position2=3.0,
        velocity2=-4.0,
    )
    back = reply(p.encode_status(st))
    assert back.time == pytest.approx(st.time, abs=1e-6)  # microseconds on the wire
    assert back == p.Status(**{**st.__dict__, 'time': back.time})
    assert p.describe_errors(back.error) == 'watchdog|resync'

    for encode, kind in (
        (p.encode_ping, p.MessageType.PING),
        (p.encode_enable, p.MessageType.ENABLE),
        (p.encode_disable, p.MessageType.DISABLE),
        (p.encode_read_status, p.MessageType.READ_STATUS),
    ):
        assert p.decode_frame(encode(1)) == p.Frame(kind, 1, b'')


# Recorded from the encoders and the device at protocol version 2 (the commit that made the
# message types and flags enums); a refactor must leave every byte on the wire as it was.
GOLDEN_FRAMES = {
    'PING 0': 'a55a000100adff',
    'ENABLE 1': 'a55a000201dfba',
    'DISABLE 254': 'a55a0003fe1e97',
    'READ_STATUS 17': 'a55a0006112a64',
    'IDENTIFY 3': 'a55a0007036865',
    'CONFIGURE 9': 'a55a180409000000000000044000000000000049409a9999999999c93f5b9a',
    'SETPOINT 2': 'a55a200502000000000000f03f000000000000e03f000000000000f0bf0000000000000000a16d',
    'STATUS 3': 'a55a308103980d0500000001004e61bc0000000000000000000000f03f00000000000000c0'
                '000000000000084000000000000010c09e37',
    'IDENTITY 9': 'a55a38820902000000001000000000000000000440000000000000494061636d652052532d'
                  '3220534e30303431370000000000000000000000000000001357',
}


def golden_encodings():
    """Return {name: frame} of one frame of every type, encoded now."""
    status = p.Status(3, 0x08 | 0x80 | 0x10, 0x01 | 0x08 | 0x04, 0x05, 65536, 12.345678,
                      1.0, -2.0, 3.0, -4.0)
    return {
        'PING 0': p.encode_ping(0),
        'ENABLE 1': p.encode_enable(1),
        'DISABLE 254': p.encode_disable(254),
        'READ_STATUS 17': p.encode_read_status(17),
        'IDENTIFY 3': p.encode_identify(3),
        'CONFIGURE 9': p.encode_configure(9, p.Configure(2.5, 50.0, 0.2)),
        'SETPOINT 2': p.encode_setpoint(2, p.Setpoint(1.0, 0.5, -1.0, 0.0)),
        'STATUS 3': p.encode_status(status),
        'IDENTITY 9': p.encode_identity(
            p.Identity(9, p.PROTOCOL_VERSION, 4096, 2.5, 50.0, 'acme RS-2 SN00417')
        ),
    }


def test_every_frame_type_encodes_to_the_recorded_bytes():
    """Each encoder writes, byte for byte, the frame recorded at protocol version 2."""
    written = {name: frame.hex() for name, frame in golden_encodings().items()}
    assert written == GOLDEN_FRAMES


def test_device_session_replies_are_the_recorded_bytes():
    """
    A device session answers, byte for byte, as recorded.

    IDENTIFY, SETPOINT while disabled, a clamped CONFIGURE, ENABLE, a clamped SETPOINT, the
    watchdog, a bad CRC, an unknown type, garbage and a bad length, a non-finite value, DISABLE:
    the (seq, error, state, request) of every STATUS and a hash of all reply bytes.
    """
    import hashlib

    dev = Device(VMAX, AMAX, counts_per_turn=4096)
    bad = bytearray(p.encode_enable(5))
    bad[-1] ^= 0xFF
    session = [
        (0.000, p.encode_identify(0)),
        (0.001, p.encode_setpoint(1, p.Setpoint(0.5, 0.0, 0.0, 0.0))),
        (0.002, p.encode_configure(2, p.Configure(100.0, 50.0, 0.1))),
        (0.003, p.encode_enable(3)),
        (0.004, p.encode_setpoint(4, p.Setpoint(0.5, 90.0, -0.25, 0.1))),
        (0.050, p.encode_read_status(5)),
        (0.400, p.encode_ping(6)),
        (0.401, bytes(bad)),
        (0.402, p.encode_frame(0x42, 8)),
        (0.403, b'\x13\x37' + p.encode_frame(0x05, 9, bytes(16))),
        (0.404, p.encode_frame(0x05, 10, struct.pack('<dddd', math.nan, 0.0, 0.0, 0.0))),
        (0.500, p.encode_disable(11)),
    ]
    replies = b''.join(dev.receive(frame, t) for t, frame in session)
    events = p.StreamParser().feed(replies)
    assert [(e.type, e.seq) for e in events[:1]] == [(0x82, 0)]  # the IDENTITY
    assert [(s.seq, s.error, s.state, s.request) for s in map(p.decode_status, events[1:])] == [
        (1, 0x20, 0x00, 0x05),  # NOT_ENABLED
        (2, 0x10, 0x02, 0x04),  # CLAMPED; CONFIGURED
        (3, 0x00, 0x0B, 0x02),  # ENABLED | CONFIGURED | TRACKING
        (4, 0x10, 0x0B, 0x05),  # CLAMPED
        (5, 0x00, 0x0F, 0x06),  # ... | MOVING
        (6, 0x08, 0x03, 0x01),  # WATCHDOG; no longer TRACKING
        (5, 0x89, 0x03, 0x00),  # BAD_CRC | WATCHDOG | RESYNC, request unknown
        (8, 0x0A, 0x03, 0x42),  # UNKNOWN_TYPE | WATCHDOG
        (9, 0x8C, 0x03, 0x05),  # BAD_LENGTH | WATCHDOG | RESYNC
        (10, 0x48, 0x03, 0x05),  # BAD_VALUE | WATCHDOG
        (11, 0x00, 0x02, 0x03),  # disabled
    ]
    assert len(replies) == 668
    assert hashlib.sha256(replies).hexdigest() == (
        'f8091a88ed569a4439ee3c910fb9f500e0f245e5a64eb5d05377998e4d8819cc'
    )


@pytest.mark.parametrize(
    'data, match',
    [
        (b'\xa5\x5a\x00', 'shorter'),
        (b'\x00\x5a\x00\x01\x00\xad\xff', 'sync'),
        (p.encode_ping(0) + b'\x00', 'LEN = 0 makes it 7'),
        (p.encode_ping(0)[:-1] + b'\x00', 'CRC mismatch'),
        (b'\xa5\x5a\xff\x01\x00' + bytes(257), 'above the maximum'),
    ],
)
def test_decode_frame_says_what_is_wrong(data, match):
    with pytest.raises(p.ProtocolError, match=match):
        p.decode_frame(data)


def test_encoders_refuse_bad_values():
    with pytest.raises(p.ProtocolError, match='velocity2 = nan must be finite'):
        p.encode_setpoint(0, p.Setpoint(0.0, 0.0, 0.0, math.nan))
    with pytest.raises(p.ProtocolError, match='watchdog_timeout = 0.0 must be > 0'):
        p.encode_configure(0, p.Configure(1.0, 1.0, 0.0))
    with pytest.raises(p.ProtocolError, match='seq = 256'):
        p.encode_ping(256)
    with pytest.raises(p.ProtocolError, match='longer than 64'):
        p.encode_frame(p.MessageType.PING, 0, bytes(65))
    with pytest.raises(p.ProtocolError, match='payload of 3 bytes, expected 32'):
        p.decode_setpoint(b'abc')
    with pytest.raises(p.ProtocolError, match='not a STATUS'):
        p.decode_status(p.decode_frame(p.encode_ping(0)))


# -- stream parser ------------------------------------------------------------------------

FRAMES = [
    p.encode_ping(1),
    p.encode_setpoint(2, p.Setpoint(1.0, 2.0, 3.0, 4.0)),
    p.encode_configure(3, p.Configure(1.0, 2.0, 0.5)),
    p.encode_read_status(4),
]


def frames_of(events):
    return [(e.type, e.seq) for e in events if isinstance(e, p.Frame)]


def test_parser_finds_frames_in_any_chunking():
    stream = b''.join(FRAMES)
    kinds = p.MessageType
    want = [(kinds.PING, 1), (kinds.SETPOINT, 2), (kinds.CONFIGURE, 3), (kinds.READ_STATUS, 4)]
    for chunk in (1, 2, 5, 7, 64, len(stream)):
        parser = p.StreamParser()
        events = []
        for i in range(0, len(stream), chunk):
            events += parser.feed(stream[i:i + chunk])
        assert frames_of(events) == want and len(events) == 4, chunk
        assert parser.discarded == 0


def test_parser_resyncs_after_garbage():
    garbage = bytes([0x00, 0xA5, 0x11, 0x5A, 0xA5, 0xA5, 0xFF, 0x42]) + b'\xa5'
    parser = p.StreamParser()
    events = parser.feed(garbage + FRAMES[0] + garbage + b'\xa5\x5a' + FRAMES[1])
    assert frames_of(events) == [(p.MessageType.PING, 1), (p.MessageType.SETPOINT, 2)]
    assert parser.discarded >= 2 * len(garbage)
    assert parser.take_discarded() == parser.discarded and parser.take_discarded() == 0


def test_parser_rejects_a_corrupted_frame_and_keeps_the_next():
    bad = bytearray(FRAMES[1])
    bad[10] ^= 0x04  # one bit flipped in the payload
    parser = p.StreamParser()
    events = parser.feed(bytes(bad) + FRAMES[2])
    assert events[0] == p.BadFrame('crc', p.MessageType.SETPOINT, 2)
    assert frames_of(events) == [(p.MessageType.CONFIGURE, 3)]
    assert parser.bad_crc == 1


def test_parser_finds_frames_behind_a_corrupted_length():
    bad = bytearray(FRAMES[0])
    bad[2] = 60  # LEN corrupted upwards: the "frame" would swallow the next two
    parser = p.StreamParser()
    events = parser.feed(bytes(bad) + FRAMES[1] + FRAMES[3])
    assert isinstance(events[0], p.BadFrame) and events[0].reason == 'truncated'
    assert frames_of(events) == [(p.MessageType.SETPOINT, 2), (p.MessageType.READ_STATUS, 4)]


def test_truncated_frame_waits_for_the_rest():
    parser = p.StreamParser()
    frame = FRAMES[1]
    assert parser.feed(frame[:3]) == []
    assert parser.feed(frame[3:20]) == []
    assert frames_of(parser.feed(frame[20:])) == [(p.MessageType.SETPOINT, 2)]
    assert parser.discarded == 0


def test_length_above_maximum_is_rejected_at_once():
    parser = p.StreamParser()
    events = parser.feed(b'\xa5\x5a\xc8\x05\x09' + FRAMES[0])
    assert events[0] == p.BadFrame('length', p.MessageType.SETPOINT, 9)
    assert frames_of(events) == [(p.MessageType.PING, 1)]
    assert parser.bad_length == 1


def test_parser_never_raises_and_stays_bounded_on_random_bytes():
    import random

    rng = random.Random(1)
    parser = p.StreamParser()
    found = 0
    for _ in range(300):
        junk = bytes(
            rng.choice((0xA5, 0x5A, rng.randrange(256))) for _ in range(rng.randrange(80))
        )
        found += len(frames_of(parser.feed(junk + (FRAMES[0] if rng.random() < 0.3 else b''))))
        assert len(parser._buf) <= p.OVERHEAD + p.MAX_PAYLOAD
    assert found > 50  # the frames sprinkled in are still found


# -- device ------------------------------------------------------------------------------


def test_device_answers_every_request_with_its_seq_and_type():
    dev = Device()
    for seq, frame in enumerate(
        [p.encode_ping(10), p.encode_read_status(11), p.encode_enable(12), p.encode_disable(13)]
    ):
        st = reply(dev.handle(frame, 0.001 * seq))
        assert (st.seq, st.request, st.error) == (10 + seq, frame[3], 0)
        assert st.counts_per_turn == 65536


def test_device_flags_bad_crc_and_executes_nothing():
    dev = Device()
    bad = bytearray(p.encode_enable(5))
    bad[-1] ^= 0xFF
    st = reply(dev.handle(bytes(bad), 0.0))
    assert st.error & p.ErrorFlag.BAD_CRC and st.seq == 5 and st.request == 0
    assert not st.state & p.StateFlag.ENABLED and not dev.enabled


def test_device_flags_unknown_type_and_bad_length():
    dev = Device()
    st = reply(dev.handle(p.encode_frame(0x42, 6), 0.0))
    assert st.error == p.ErrorFlag.UNKNOWN_TYPE and st.request == 0x42
    st = reply(dev.handle(p.encode_frame(p.MessageType.SETPOINT, 7, bytes(16)), 0.0))
    assert st.error == p.ErrorFlag.BAD_LENGTH and st.request == p.MessageType.SETPOINT
    st = reply(dev.handle(p.encode_ping(8)[:-2], 0.0))  # cut short
    assert st.error & p.ErrorFlag.BAD_LENGTH


def test_device_over_a_stream_reports_resync_after_garbage():
    dev = Device()
    out = dev.receive(b'\x13\x37' + p.encode_ping(1) + p.encode_ping(2), 0.0)
    parser = p.StreamParser()
    statuses = [p.decode_status(f) for f in parser.feed(out)]
    assert [s.seq for s in statuses] == [1, 2]
    assert statuses[0].error == p.ErrorFlag.RESYNC and statuses[1].error == 0


def test_setpoint_rejections():
    dev = Device()
    st = reply(dev.handle(p.encode_setpoint(1, p.Setpoint(1.0, 0.0, 1.0, 0.0)), 0.0))
    assert st.error == p.ErrorFlag.NOT_ENABLED
    dev.handle(p.encode_enable(2), 0.0)
    nan = p.encode_frame(p.MessageType.SETPOINT, 3, struct.pack('<dddd', math.nan, 0.0, 0.0, 0.0))
    st = reply(dev.handle(nan, 0.01))
    assert st.error == p.ErrorFlag.BAD_VALUE
    run(dev, 0.01, 0.1)
    assert dev.axes[0].position == 0.0  # nothing executed
    negative = p.encode_frame(p.MessageType.CONFIGURE, 4, struct.pack('<ddd', 1.0, -1.0, 0.2))
    st = reply(dev.handle(negative, 0.1))
    assert st.error == p.ErrorFlag.BAD_VALUE and dev.limits.max_acceleration == AMAX


def test_far_setpoint_is_approached_at_max_velocity_never_faster():
    dev = enabled_device()
    target = 10.0  # rad: about 3.8 s at 150 deg/s
    t, trace = 0.0, []
    while t < 5.0:  # stream the same setpoint at 100 Hz (feeds the watchdog)
        st = reply(dev.handle(p.encode_setpoint(1, p.Setpoint(target, 0.0, -target, 0.0)), t))
        assert st.error == 0
        trace += run(dev, t, t + 0.01)
        t += 0.01
    speeds = [abs(v) for _, v, _ in trace]
    assert max(speeds) <= VMAX * (1 + 1e-12)
    assert max(speeds) == pytest.approx(VMAX, rel=1e-9)
    # cruise: position advances at exactly max velocity
    (ta, _, pa), (tb, _, pb) = trace[1000], trace[3000]
    assert (pb - pa) / (tb - ta) == pytest.approx(VMAX, rel=1e-6)
    accel = [abs(b[1] - a[1]) / (b[0] - a[0]) for a, b in zip(trace, trace[1:])]
    assert max(accel) <= AMAX * (1 + 1e-6)
    assert dev.axes[0].position == pytest.approx(target, abs=1e-6)
    assert dev.axes[1].position == pytest.approx(-target, abs=1e-6)


def test_feed_forward_is_clamped_and_flagged():
    dev = enabled_device()
    st = reply(dev.handle(p.encode_setpoint(1, p.Setpoint(0.0, 10 * VMAX, 0.0, 0.0)), 0.0))
    assert st.error == p.ErrorFlag.CLAMPED
    trace = run(dev, 0.0, 0.15)
    assert max(abs(v) for _, v, _ in trace) <= VMAX * (1 + 1e-12)


def test_configure_limits_are_clamped_to_the_hardware_and_enforced():
    dev = enabled_device()
    st = reply(dev.handle(p.encode_configure(1, p.Configure(2 * VMAX, AMAX / 2, 0.3)), 0.0))
    assert st.error == p.ErrorFlag.CLAMPED and st.state & p.StateFlag.CONFIGURED
    assert dev.limits == AxisLimits(VMAX, AMAX / 2) and dev.watchdog_timeout == 0.3
    dev.handle(p.encode_setpoint(2, p.Setpoint(5.0, 0.0, 0.0, 0.0)), 0.0)
    trace = run(dev, 0.0, 0.25)
    accel = [abs(b[1] - a[1]) / (b[0] - a[0]) for a, b in zip(trace, trace[1:])]
    assert max(accel) <= AMAX / 2 * (1 + 1e-6)


def test_watchdog_stops_the_motors_and_flags_until_next_setpoint():
    dev = enabled_device(watchdog_timeout=0.2)
    dev.handle(p.encode_setpoint(1, p.Setpoint(100.0, 0.0, 100.0, 0.0)), 0.0)
    run(dev, 0.0, 0.2)
    st = reply(dev.handle(p.encode_read_status(2), 0.2))
    assert not st.error & p.ErrorFlag.WATCHDOG and st.state & p.StateFlag.TRACKING
    v_at_trip = abs(dev.axes[0].velocity)
    assert v_at_trip > 0.5 * VMAX
    trace = run(dev, 0.2, 0.6)
    st = reply(dev.handle(p.encode_ping(3), 0.6))
    assert st.error & p.ErrorFlag.WATCHDOG and not st.state & p.StateFlag.TRACKING
    assert st.state & p.StateFlag.ENABLED
    # decelerated at the acceleration limit to standstill, within v / a of the trip
    stop_time = v_at_trip / AMAX
    stopped = [t for t, v, _ in trace if v == 0.0]
    assert stopped and stopped[0] == pytest.approx(0.2 + 0.001 + stop_time, abs=0.003)
    assert st.velocity1 == 0.0 and st.velocity2 == 0.0 and not st.state & p.StateFlag.MOVING
    assert reply(dev.handle(p.encode_read_status(4), 0.7)).error & p.ErrorFlag.WATCHDOG  # latched
    st = reply(
        dev.handle(p.encode_setpoint(5, p.Setpoint(st.position1, 0.0, st.position2, 0.0)), 0.7)
    )
    assert st.error == 0 and st.state & p.StateFlag.TRACKING


def test_the_watchdog_stops_the_stages_at_its_deadline_whatever_the_step_times():
    """
    The stop starts at the last SETPOINT + the timeout, not at the tick before or after.

    The firmware steps at 1 kHz with its own phase (late ticks in QEMU), the emulator at each
    frame: where the stages stop must not depend on it (the firmware in QEMU stopped up to
    2.2 mrad from the model at 2.6 rad/s).  At the velocity limit (the servo saturated, so
    the step times change nothing else) it stops at the same place for every phase.
    """
    stops = []
    for phase in [k * 1e-4 for k in range(10)]:
        dev = enabled_device(watchdog_timeout=0.2)
        dev.handle(p.encode_setpoint(1, p.Setpoint(0.0, VMAX, 0.0, VMAX)), 0.0)
        for t in [phase + k * 1e-3 for k in range(1, 400)]:
            dev.step(t)
        assert dev.axes[0].velocity == 0.0 and dev.watchdog_tripped
        stops.append(dev.axes[0].position)
    assert max(stops) - min(stops) < 2e-5, stops  # 1 ms of a trip tick early: 2.6e-3 rad
    # v^2 / 2a behind the reference after the start from rest, v^2 / 2a of braking after 0.2 s
    assert stops[0] == pytest.approx(VMAX * 0.2, abs=2e-5)


def test_watchdog_flag_ends_with_disable_or_enable_as_the_protocol_says():
    for request in (p.encode_disable, p.encode_enable):
        dev = enabled_device(watchdog_timeout=0.2)
        run(dev, 0.0, 0.5)  # no setpoint: tripped
        assert reply(dev.handle(p.encode_ping(1), 0.5)).error & p.ErrorFlag.WATCHDOG
        st = reply(dev.handle(request(2), 0.5))  # its own reply no longer carries it
        assert not st.error & p.ErrorFlag.WATCHDOG
        assert not reply(dev.handle(p.encode_ping(3), 0.55)).error & p.ErrorFlag.WATCHDOG


def test_enable_after_a_watchdog_stop_holds_and_never_resumes_the_stale_setpoint():
    dev = enabled_device(watchdog_timeout=0.2)
    dev.handle(p.encode_setpoint(1, p.Setpoint(100.0, 0.0, -100.0, 0.0)), 0.0)
    run(dev, 0.0, 0.5)  # tripped at 0.2, stopped far from 100 rad
    stopped = reply(dev.handle(p.encode_read_status(2), 0.5))
    assert stopped.error & p.ErrorFlag.WATCHDOG and stopped.velocities == (0.0, 0.0)
    st = reply(dev.handle(p.encode_enable(3), 0.5))
    assert st.state & p.StateFlag.TRACKING
    trace = run(dev, 0.5, 0.65)  # within the new watchdog period: holding, not moving
    assert max(abs(v) for _, v, _ in trace) == 0.0
    after = reply(dev.handle(p.encode_read_status(4), 0.65))
    assert after.positions == stopped.positions and not after.state & p.StateFlag.MOVING


def test_disable_stops_and_ignores_setpoints():
    dev = enabled_device()
    dev.handle(p.encode_setpoint(1, p.Setpoint(50.0, 0.0, 0.0, 0.0)), 0.0)
    run(dev, 0.0, 0.1)
    dev.handle(p.encode_disable(2), 0.1)
    run(dev, 0.1, 0.3)
    assert dev.axes[0].velocity == 0.0
    st = reply(dev.handle(p.encode_setpoint(3, p.Setpoint(50.0, 0.0, 0.0, 0.0)), 0.3))
    assert st.error == p.ErrorFlag.NOT_ENABLED and not st.state & p.StateFlag.ENABLED


def test_encoder_quantization():
    dev = Device(VMAX, AMAX, counts_per_turn=1000)
    dev.handle(p.encode_enable(0), 0.0)
    dev.handle(p.encode_setpoint(1, p.Setpoint(0.123456, 0.0, -2.5, 0.0)), 0.0)
    run(dev, 0.0, 0.1)
    count = 2 * math.pi / 1000
    st = reply(dev.handle(p.encode_read_status(2), 0.1))
    for reported, axis in zip(st.positions, dev.axes):
        assert reported / count == pytest.approx(round(reported / count), abs=1e-9)
        assert abs(reported - axis.position) <= count / 2 + 1e-12
    assert st.counts_per_turn == 1000
    assert st.positions != (dev.axes[0].position, dev.axes[1].position)


def test_device_time_is_microseconds_since_power_up():
    dev = Device(now=100.0)
    assert reply(dev.handle(p.encode_ping(0), 101.25)).time == pytest.approx(1.25, abs=1e-6)


# -- host side -------------------------------------------------------------------------


def test_host_link_matches_replies_and_counts_missing_ones():
    dev = Device()
    link = HostLink(reply_timeout=0.05)
    first = link.request(p.MessageType.PING, b'', 0.0)
    lost = link.request(p.MessageType.READ_STATUS, b'', 0.0)  # never delivered
    third = link.request(p.MessageType.ENABLE, b'', 0.0)
    assert [first[4], lost[4], third[4]] == [0, 1, 2]
    replies = link.receive(dev.handle(first, 0.0) + dev.handle(third, 0.0), 0.01)
    assert [(r.seq, r.request) for r in replies] == [
        (0, p.MessageType.PING), (2, p.MessageType.ENABLE)
    ]
    assert link.missing == 0 and link.pending == 1
    link.receive(b'', 0.1)
    assert link.missing == 1 and link.consecutive_missing == 1 and link.pending == 0
    stray = p.encode_status(dev.status(seq=77, request=p.MessageType.PING))
    assert link.receive(stray, 0.1) == [] and link.unmatched == 1
    link.receive(dev.handle(link.request(p.MessageType.PING, b'', 0.2), 0.2), 0.2)
    assert link.consecutive_missing == 0 and link.replies == 3


def test_setpoint_shaper_streams_inside_the_limits():
    limits = AxisLimits(VMAX, AMAX)
    shaper = SetpointShaper(limits)
    shaper.reset((0.0, 0.0), (0.0, 0.0))
    sps = [shaper.step(0.005, (3.0, -3.0), (0.0, 0.0)) for _ in range(600)]
    v = [sp.velocity1 for sp in sps]
    pos = [0.0] + [sp.position1 for sp in sps]
    assert max(abs(x) for x in v) <= VMAX * (1 + 1e-12)
    assert max(abs(b - a) for a, b in zip(pos, pos[1:])) <= VMAX * 0.005 * (1 + 1e-9)
    assert sps[-1].position1 == pytest.approx(3.0, abs=1e-6)
    assert sps[-1].position2 == pytest.approx(-3.0, abs=1e-6)
    shaper.reset((0.0, 0.0), (100.0, -100.0))
    assert shaper.axes[0].velocity == VMAX and shaper.axes[1].velocity == -VMAX


@pytest.mark.parametrize('rate', [30.0, 100.0, 200.0, 1000.0])
def test_setpoint_shaper_streams_a_ramp_on_the_reference_not_ahead_of_it(rate):
    """
    On a ramp with its feed-forward the streamed setpoints are the reference, at every rate.

    The reference taken at each step's end and held through its substeps put the stream ahead
    of a ramp by about half a step plus one substep (5.6 ms at 100 Hz, 3.3 ms at 200 Hz).
    """
    speed, dt = 0.5, 1.0 / rate
    shaper = SetpointShaper(AxisLimits(VMAX, AMAX))
    shaper.reset((0.0, 1.0), (speed, -speed))
    leads = []
    for k in range(1, round(2.0 * rate)):
        t = k * dt
        sp = shaper.step(dt, (speed * t, 1.0 - speed * t), (speed, -speed))
        leads += [(sp.position1 - speed * t) / speed, (1.0 - speed * t - sp.position2) / speed]
    assert max(abs(x) for x in leads[len(leads) // 2:]) < 1e-6  # [s]


# -- docs/protocol.md is the firmware writer's spec: its examples and tables must hold -------
PROTOCOL_PAGE = ROOT / 'docs' / 'protocol.md'


def test_protocol_page_example_frames_are_what_the_encoders_write():
    import re

    doc = PROTOCOL_PAGE.read_text()
    examples = doc[doc.index('### Examples'):doc.index('## Exchange')]
    found = {
        name: re.search(rf'{name} with SEQ (\d+) is `([0-9a-f ]+)`', examples)
        for name in ('PING', 'ENABLE', 'IDENTIFY')
    }
    encoders = {'PING': p.encode_ping, 'ENABLE': p.encode_enable, 'IDENTIFY': p.encode_identify}
    for name, m in found.items():
        assert m, f'no {name} example in {PROTOCOL_PAGE.name}'
        assert encoders[name](int(m.group(1))).hex(' ') == m.group(2).strip(), name
    setpoint = re.search(
        r'SETPOINT with SEQ 2.*?`([0-9a-f ]+)`, then the four doubles'
        r'\s+`([0-9a-f ]+)`, then `([0-9a-f ]+)`',
        examples,
        re.S,
    )
    assert setpoint, 'no SETPOINT example'
    written = p.encode_setpoint(2, p.Setpoint(1.0, 0.5, -1.0, 0.0)).hex()
    assert written == ''.join(g.replace(' ', '') for g in setpoint.groups())


def test_protocol_page_tables_give_the_payload_sizes_flags_and_the_protocol_version():
    import re

    doc = PROTOCOL_PAGE.read_text()
    for kind in (p.MessageType.STATUS, p.MessageType.IDENTITY):
        assert re.search(rf'^## {kind.name} payload \({p.PAYLOAD_SIZE[kind]} bytes\)', doc, re.M)
    types = doc[doc.index('## Message types'):doc.index('## STATUS payload')]
    rows = re.findall(r'^\| (0x[0-9A-F]{2}) \| (\w+) \| (\d+) \|', types, re.M)
    assert {name: (int(code, 16), int(size)) for code, name, size in rows} == {
        kind.name: (kind.value, p.PAYLOAD_SIZE[kind]) for kind in p.MessageType
    }
    errors = doc[doc.index('## Error flags'):doc.index('## State flags')]
    rows = dict(re.findall(r'^\| (0x[0-9A-F]{2}) \| (\w+) \|', errors, re.M))
    assert {name: int(bit, 16) for bit, name in rows.items()} == {
        flag.name: flag.value for flag in p.ErrorFlag
    }
    states = doc[doc.index('## State flags'):doc.index('## Dynamics')]
    rows = dict(re.findall(r'^\| (0x[0-9A-F]{2}) \| (\w+) \|', states, re.M))
    assert {name: int(bit, 16) for bit, name in rows.items()} == {
        flag.name: flag.value for flag in p.StateFlag
    }
    check = re.search(r'"123456789"\) is 0x([0-9A-F]{4})', doc)
    assert check and int(check.group(1), 16) == p.crc16(b'123456789')
    assert f'0 .. {p.MAX_PAYLOAD} (`MAX_PAYLOAD`)' in doc
    assert (
        f'**protocol version {p.PROTOCOL_VERSION}**' in doc
        and '8N1' in doc
        and 'within 5 ms' in doc
    )


def test_the_module_docstring_points_to_the_protocol_page():
    assert 'docs/protocol.md' in p.__doc__ and PROTOCOL_PAGE.is_file()


def test_identity_round_trip_and_refusals():
    ident = p.Identity(9, p.PROTOCOL_VERSION, 4096, 2.5, 50.0, 'acme RS-2 SN00417')
    back = p.decode_identity(p.decode_frame(p.encode_identity(ident)))
    assert back == ident
    with pytest.raises(p.ProtocolError, match='printable ASCII'):
        p.encode_identity(p.Identity(0, 2, 1, 1.0, 1.0, 'x' * 33))
    with pytest.raises(p.ProtocolError, match='must be > 0'):
        p.encode_identity(p.Identity(0, 2, 1, 0.0, 1.0, 'ok'))
    raw = p.decode_frame(p.encode_identity(ident))
    bad = p.Frame(p.MessageType.IDENTITY, 9, raw.payload[:24] + b'\xff' + raw.payload[25:])
    with pytest.raises(p.ProtocolError, match='not ASCII'):
        p.decode_identity(bad)


def test_device_answers_identify_with_its_identity():
    dev = Device(VMAX, AMAX, counts_per_turn=1000, device_id='emulated unit 7')
    ident = p.decode_identity(p.decode_frame(dev.handle(p.encode_identify(5), 0.0)))
    assert (ident.seq, ident.protocol_version, ident.counts_per_turn, ident.device_id) == (
        5,
        p.PROTOCOL_VERSION,
        1000,
        'emulated unit 7',
    )
    assert ident.max_velocity == VMAX and ident.max_acceleration == AMAX
    assert not dev.enabled and not dev.configured  # nothing else changes


def test_host_link_takes_no_implausible_status_and_counts_it_missing():
    dev = Device()
    link = HostLink(reply_timeout=0.05)
    req = link.request(p.MessageType.READ_STATUS, b'', 0.0)
    good = dev.status(seq=req[4], request=p.MessageType.READ_STATUS)
    for bad in (math.nan, math.inf, 1e300):
        st = p.Status(**{**good.__dict__, 'position1': bad})
        assert link.receive(p.encode_status(st), 0.0) == []
        req = link.request(p.MessageType.READ_STATUS, b'', 0.0)
        good = dev.status(seq=req[4], request=p.MessageType.READ_STATUS)
    assert link.invalid == 3 and link.consecutive_missing == 3 and 'position1' in link.last_invalid
    assert link.receive(p.encode_status(good), 0.0) == [good]
    assert link.consecutive_missing == 0
    # An IDENTITY answers an IDENTIFY only; a STATUS may answer one (protocol 1 devices).
    ping = link.request(p.MessageType.PING, b'', 0.0)
    assert link.receive(dev.handle(p.encode_identify(ping[4]), 0.0), 0.0) == []
    ident = link.request(p.MessageType.IDENTIFY, b'', 0.0)
    old = p.encode_status(
        dev.status(seq=ident[4], request=p.MessageType.IDENTIFY, error=p.ErrorFlag.UNKNOWN_TYPE)
    )
    assert [r.error for r in link.receive(old, 0.0)] == [p.ErrorFlag.UNKNOWN_TYPE]
