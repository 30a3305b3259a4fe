"""
The firmware core (firmware/core, C11) behaves as the device model risley_core.hardware.device.

firmware/host/device_session runs a scripted session through the C core (bytes received at a
time, steps of the servo) and prints every reply and the axes' state; the same script runs
through `Device` with the same constructor arguments.  The replies must be byte-identical and
the trajectories equal within `TRAJECTORY_TOL`.  The golden frames and the golden device session
of risley_core/test/hardware/test_motor_protocol.py are read from that file, so the C core is
held to the bytes recorded there.
"""

import ast
import hashlib
import math
import random
import re
import shutil
import struct
import subprocess

import pytest
from risley_core.control import quantize
from risley_core.hardware import Device
from risley_core.hardware import protocol as p
from suite import missing, ROOT

CORE_TESTS = ROOT / 'risley_core' / 'test' / 'hardware' / 'test_motor_protocol.py'
HOST = ROOT / 'firmware' / 'host'

# The C core performs the same IEEE 754 binary64 operations as motion.py in the same order
# (no fused multiply-add: -ffp-contract=off; SSE2 doubles on x86-64, soft double on the MCU,
# correctly rounded sqrt), so the trajectories come out bit-identical (the reply bytes, compared
# exactly, carry the raw velocities).  The bound is far below an encoder count (9.6e-5 rad at
# 65536 counts per turn) and would still pass an ulp of difference accumulated over a long
# session, were a libm ever to round differently; reply bytes stay exact either way.
TRAJECTORY_TOL = 1e-9  # [rad], [rad/s]

VMAX = math.radians(150.0)
AMAX = math.radians(3000.0)
DEFAULTS = {
    'max_velocity': VMAX,
    'max_acceleration': AMAX,
    'counts_per_turn': 65536,
    'watchdog_timeout': 0.2,
    'now': 0.0,
    'positions': (0.0, 0.0),
    'max_substep': 0.001,
    'device_id': 'risley emulator',
}


@pytest.fixture(scope='module')
def session_bin(tmp_path_factory):
    """Build firmware/host into a temporary directory; return the device_session program."""
    if shutil.which('cc') is None or shutil.which('make') is None:
        missing(
            'the C toolchain (cc and make)',
            'install them, e.g. `sudo apt-get install build-essential` (Debian, Ubuntu)',
        )
    out = tmp_path_factory.mktemp('firmware-host')
    build = subprocess.run(
        ['make', '-C', str(HOST), f'O={out}'], capture_output=True, text=True, timeout=120
    )
    assert build.returncode == 0, f'make -C firmware/host failed:\n{build.stdout}{build.stderr}'
    return out / 'device_session'


# -- running a script through both ---------------------------------------------------------


def step(t):
    return ('step', t)


def rx(t, data):
    return ('rx', t, bytes(data))


def script_text(script):
    lines = []
    for item in script:
        if item[0] == 'step':
            lines.append(f'step {item[1]!r}')
        else:
            lines.append(f'{item[1]!r} {item[2].hex() or "-"}')
    return '\n'.join(lines) + '\n'


def arguments(settings):
    s = {**DEFAULTS, **settings}
    return [
        '--max-velocity', repr(float(s['max_velocity'])),
        '--max-acceleration', repr(float(s['max_acceleration'])),
        '--counts-per-turn', str(s['counts_per_turn']),
        '--watchdog-timeout', repr(float(s['watchdog_timeout'])),
        '--now', repr(float(s['now'])),
        '--positions', repr(float(s['positions'][0])), repr(float(s['positions'][1])),
        '--max-substep', repr(float(s['max_substep'])),
        '--device-id', s['device_id'],
    ]


def run_program(session_bin, args, text):
    done = subprocess.run(
        [str(session_bin), *args], input=text, capture_output=True, text=True, timeout=60
    )
    return done.returncode, done.stdout, done.stderr


def run_c(session_bin, settings, script):
    """Return [(reply bytes or None for a step, (p1, v1, p2, v2), enabled, tracking)]."""
    code, out, err = run_program(session_bin, arguments(settings), script_text(script))
    assert code == 0, err
    rows = []
    for line in out.splitlines():
        words = line.split()
        if words[0] == 'R':
            reply = b'' if words[1] == '-' else bytes.fromhex(words[1])
            rest = words[2:]
        else:
            assert words[0] == 'S', line
            reply, rest = None, words[1:]
        rows.append((reply, tuple(map(float, rest[:4])), int(rest[4]), int(rest[5])))
    assert len(rows) == len(script)
    return rows


def run_python(settings, script):
    """Return the same rows from risley_core.hardware.device.Device."""
    dev = Device(**{**DEFAULTS, **settings})
    rows = []
    for item in script:
        if item[0] == 'step':
            dev.step(item[1])
            reply = None
        else:
            reply = dev.receive(item[2], item[1])
        a1, a2 = dev.axes
        state = (a1.position, a1.velocity, a2.position, a2.velocity)
        rows.append((reply, state, int(dev.enabled), int(dev.tracking)))
    return rows


def assert_alike(session_bin, settings, script):
    """Run `script` through the C core and Device; assert identical replies and trajectories."""
    c_rows = run_c(session_bin, settings, script)
    py_rows = run_python(settings, script)
    for k, (c, py, item) in enumerate(zip(c_rows, py_rows, script)):
        where = f'directive {k} {item[:2]}'
        assert c[0] == py[0], (
            f'{where}: C replied {c[0].hex() if c[0] else c[0]}, Device '
            f'{py[0].hex() if py[0] else py[0]}'
        )
        assert c[2:] == py[2:], f'{where}: (enabled, tracking) C {c[2:]}, Device {py[2:]}'
        worst = max(abs(a - b) for a, b in zip(c[1], py[1]))
        assert worst <= TRAJECTORY_TOL, f'{where}: axes C {c[1]}, Device {py[1]}'
    return c_rows


def statuses(replies):
    """Decode the STATUS frames (and skip IDENTITY) in a byte string."""
    events = p.StreamParser().feed(replies)
    assert all(isinstance(e, p.Frame) for e in events)
    return [p.decode_status(e) for e in events if e.type == p.MessageType.STATUS]


# -- the golden frames and session of the core's tests -------------------------------------


def core_tests():
    return ast.parse(CORE_TESTS.read_text())


def golden_frames():
    """Return GOLDEN_FRAMES of the core's protocol test, {name: bytes}."""
    for node in core_tests().body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == 'GOLDEN_FRAMES' for t in node.targets
        ):
            return {k: bytes.fromhex(v) for k, v in ast.literal_eval(node.value).items()}
    raise AssertionError(f'no GOLDEN_FRAMES in {CORE_TESTS}')


def golden_session_hash():
    """Return the sha256 the core's test records for its device session's replies."""
    for node in core_tests().body:
        if isinstance(node, ast.FunctionDef) and (
            node.name == 'test_device_session_replies_are_the_recorded_bytes'
        ):
            found = [
                c.value for c in ast.walk(node)
                if isinstance(c, ast.Constant) and isinstance(c.value, str)
                and len(c.value) == 64 and set(c.value) <= set('0123456789abcdef')
            ]
            assert len(found) == 1, found
            return found[0]
    raise AssertionError(f'no golden device session in {CORE_TESTS}')


def golden_session():
    """Return the session of test_device_session_replies_are_the_recorded_bytes (copied)."""
    bad = bytearray(p.encode_enable(5))
    bad[-1] ^= 0xFF
    return [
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


def test_every_golden_frame_is_encoded_byte_for_byte_by_the_c_core(session_bin):
    """The C encoders write each golden frame from its content: every type, STATUS included."""
    golden = golden_frames()
    assert len(golden) == len(p.MessageType)  # one of each type
    lines = []
    for frame in golden.values():
        f = p.decode_frame(frame)
        if f.type == p.MessageType.STATUS:
            s = p.decode_status(f)
            values = (s.seq, int(s.error), int(s.state), s.request, s.counts_per_turn, s.time,
                      s.position1, s.velocity1, s.position2, s.velocity2)
            lines.append('encode_status ' + ' '.join(map(repr, values)))
        else:
            lines.append(f'encode {f.type} {f.seq} {f.payload.hex() or "-"}')
    code, out, err = run_program(session_bin, [], '\n'.join(lines) + '\n')
    assert code == 0, err
    written = [bytes.fromhex(line.split()[1]) for line in out.splitlines()]
    assert dict(zip(golden, written)) == golden


def test_the_golden_identity_is_what_the_c_device_answers(session_bin):
    """An IDENTIFY with SEQ 9 to a C device of the golden unit gives the golden IDENTITY."""
    golden = golden_frames()
    settings = {'counts_per_turn': 4096, 'max_velocity': 2.5, 'max_acceleration': 50.0,
                'device_id': 'acme RS-2 SN00417'}
    rows = assert_alike(session_bin, settings, [rx(0.0, p.encode_identify(9))])
    assert rows[0][0] == golden['IDENTITY 9']


def test_every_golden_request_gets_the_device_models_reply(session_bin):
    """Each golden request frame, alone to a fresh device and all in one session, as Device."""
    requests = [f for f in golden_frames().values() if p.decode_frame(f).type < 0x80]
    assert len(requests) == len(p.REQUEST_TYPES)
    for frame in requests:
        assert_alike(session_bin, {}, [rx(0.25, frame)])
    script = [rx(0.01 * k, frame) for k, frame in enumerate(requests)]
    assert_alike(session_bin, {}, [*script, step(0.5)])


def test_the_golden_device_session_gets_the_recorded_replies(session_bin):
    """The core's recorded device session: the C core's 668 reply bytes hash as recorded."""
    settings = {'max_velocity': VMAX, 'max_acceleration': AMAX, 'counts_per_turn': 4096}
    rows = assert_alike(session_bin, settings, [rx(t, f) for t, f in golden_session()])
    replies = b''.join(r[0] for r in rows)
    assert len(replies) == 668
    assert hashlib.sha256(replies).hexdigest() == golden_session_hash()


# -- hand-written sessions -----------------------------------------------------------------


def host_session(vmax_cfg=100.0, amax_cfg=1000.0, watchdog=0.1, t0=0.0, cycles=200):
    """IDENTIFY, CONFIGURE, ENABLE, SETPOINTs at 200 Hz with feed-forward, DISABLE; 1 kHz steps."""
    script = [
        rx(t0, p.encode_identify(0)),
        rx(t0 + 0.001, p.encode_configure(1, p.Configure(vmax_cfg, amax_cfg, watchdog))),
        rx(t0 + 0.002, p.encode_enable(2)),
    ]
    seq = 3
    t = t0 + 0.002
    for k in range(cycles):
        t = t0 + 0.005 + 0.005 * k
        phase = 2.0 * math.pi * 1.5 * (t - t0)
        sp = p.Setpoint(0.8 * math.sin(phase), 0.8 * 2.0 * math.pi * 1.5 * math.cos(phase),
                        -2.0 * (t - t0), -2.0 + 30.0 * (k % 50 == 0))
        script.append(rx(t, p.encode_setpoint(seq % 256, sp)))
        seq += 1
        script += [step(t + 0.001 * j) for j in range(1, 5)]
    script.append(rx(t + 0.005, p.encode_disable(seq % 256)))
    script += [step(t + 0.005 + 0.01 * j) for j in range(1, 40)]
    script.append(rx(t + 0.5, p.encode_read_status((seq + 1) % 256)))
    return script


def test_a_host_session_runs_as_on_the_device_model(session_bin):
    """
    IDENTIFY, CONFIGURE above the maxima, ENABLE, 1 s of SETPOINTs with feed-forward, DISABLE.

    The CLAMPED flags, the tracking and the standstill after DISABLE are checked too.
    """
    script = host_session()
    rows = assert_alike(session_bin, {}, script)
    sts = statuses(b''.join(r[0] for r in rows if r[0]))
    assert sts[0].error == p.ErrorFlag.CLAMPED  # CONFIGURE 100 rad/s > 2.6 rad/s: clamped
    assert any(s.error & p.ErrorFlag.CLAMPED for s in sts[2:])  # the 28 rad/s feed-forwards
    assert all(s.state & p.StateFlag.TRACKING for s in sts[1:-2])
    assert max(abs(r[1][1]) for r in rows) > 1.0  # it really moved
    assert rows[-1][1][1] == 0.0 and rows[-1][1][3] == 0.0  # stopped after DISABLE


@pytest.mark.parametrize(
    'settings',
    [
        {},
        {'counts_per_turn': 1, 'now': 1234.5678, 'positions': (3.0, -7.25)},
        {'counts_per_turn': 2**32 - 1, 'max_substep': 0.00025, 'watchdog_timeout': 0.05},
        {'max_velocity': 20.0, 'max_acceleration': 400.0, 'max_substep': 0.0037,
         'device_id': '~' * 32},
    ],
    ids=['defaults', 'one-count-late-start', 'fine-encoder', 'fast-stage'],
)
def test_device_settings_are_taken_as_the_device_model_takes_them(session_bin, settings):
    """Constructor settings (encoder, start time and angles, substep, limits) act alike."""
    t0 = settings.get('now', 0.0)
    script = host_session(vmax_cfg=5.0, amax_cfg=60.0, watchdog=0.08, t0=t0, cycles=60)
    assert_alike(session_bin, settings, script)


def test_the_watchdog_stops_the_stages_and_flags_every_reply(session_bin):
    """
    Silence longer than the watchdog: the stages decelerate to rest, WATCHDOG in every reply.

    Checked on the C core's own replies (the flags, TRACKING, the standstill) as well as
    against Device, until a SETPOINT clears it.
    """
    script = [
        rx(0.0, p.encode_configure(0, p.Configure(2.0, 40.0, 0.1))),
        rx(0.001, p.encode_enable(1)),
    ]
    for k in range(20):  # ramping up along a 1.5 rad/s feed-forward
        t = 0.005 * (k + 1)
        script.append(rx(t, p.encode_setpoint(2 + k, p.Setpoint(1.5 * t, 1.5, -1.5 * t, -1.5))))
        script.append(step(t + 0.0025))
    last = 0.1  # the last SETPOINT; silence from here
    script += [step(last + 0.01 * j) for j in range(1, 60)]  # 0.59 s, the watchdog is 0.1 s
    script += [rx(last + 0.6, p.encode_read_status(30)), rx(last + 0.61, p.encode_ping(31))]
    script.append(rx(last + 0.62, p.encode_setpoint(32, p.Setpoint(0.0, 0.0, 0.0, 0.0))))
    rows = run_c(session_bin, {}, script)  # the C core's own behaviour first, then Device's
    moving = rows[2 * 20 - 1][1]
    assert abs(moving[1]) > 1.0, moving  # it followed the feed-forward
    after = rows[-3:-1]
    for reply, state, enabled, tracking in after:
        (st,) = statuses(reply)
        assert st.error & p.ErrorFlag.WATCHDOG, f'no WATCHDOG flag in {st}'
        assert not st.state & p.StateFlag.TRACKING and enabled and not tracking, st
        assert state[1] == 0.0 and state[3] == 0.0, f'still moving after the watchdog: {state}'
    (cleared,) = statuses(rows[-1][0])
    assert not cleared.error & p.ErrorFlag.WATCHDOG and cleared.state & p.StateFlag.TRACKING
    assert_alike(session_bin, {}, script)


def frames_with_faults():
    """Return a script of line faults, each between valid frames; chunks as written below."""
    good = p.encode_setpoint(7, p.Setpoint(0.3, 0.5, -0.3, -0.5))
    wrong_crc = bytearray(good)
    wrong_crc[-2] ^= 0x01
    corrupt_payload = bytearray(good)
    corrupt_payload[9] ^= 0x40
    long_len = bytearray(p.encode_ping(20))
    long_len[2] = 200  # over-long LEN
    len_up = bytearray(p.encode_read_status(21))
    len_up[2] = 40  # LEN corrupted upwards: a complete frame follows inside
    wrong_size = p.encode_frame(p.MessageType.CONFIGURE, 22, bytes(8))
    unknown = [p.encode_frame(t, 23, bytes(n)) for t, n in ((0x00, 0), (0x08, 3), (0x81, 48),
                                                            (0x82, 56), (0xFF, 64))]
    ping = p.encode_ping(30)
    t = 0.0
    items = [rx(0.0, p.encode_enable(1))]

    def at(data, dt=0.003):
        nonlocal t
        t += dt
        items.append(rx(t, data))

    at(good)
    at(bytes(wrong_crc))
    at(bytes(corrupt_payload))
    at(b'\x00\xa5\x11\x5a\xa5\xa5\xff\x42\xa5')  # garbage ending in SYNC0
    at(b'\x5a' + bytes(3))  # ... whose SYNC1 comes in the next chunk
    at(bytes(long_len) + ping)
    at(bytes(len_up))  # waits for its 40 bytes
    at(ping)  # ... until a whole valid frame appears inside: BAD_LENGTH, then the PING
    at(good[:20])  # truncated frame
    at(ping + good)  # cut short by the next frame
    at(wrong_size)
    for frame in unknown:
        at(frame)
    at(ping + b'\x13\x37' + good + b'\xde\xad')  # garbage after the frames of one chunk
    at(b'\xa5\x5a')  # a lone SYNC pair
    at(b'\x00' * 70 + ping)
    at(good[:3])
    at(good[3:30])
    at(good[30:] + ping[:1])
    at(ping[1:])
    stream = b''.join([good, bytes(wrong_crc), ping, b'\x99', bytes(len_up), ping, good])
    for k in range(0, len(stream), 5):  # the same faults, 5 bytes a chunk
        at(stream[k:k + 5], dt=0.0005)
    for seq, values in ((40, (math.inf, 0.0, 0.0, 0.0)), (41, (0.0, math.nan, 0.0, 0.0))):
        at(p.encode_frame(p.MessageType.SETPOINT, seq, struct.pack('<dddd', *values)))
    for values in ((0.0, 1.0, 0.1), (1.0, -1.0, 0.1), (1.0, 1.0, math.inf), (math.nan, 1.0, 1.0),
                   (1.0, 1e9, 0.5), (1e300, 1e300, 1e-3)):
        at(p.encode_frame(p.MessageType.CONFIGURE, 42, struct.pack('<ddd', *values)))
    at(p.encode_disable(50))
    at(good)  # NOT_ENABLED
    items.append(step(t + 0.2))
    return items


def test_line_faults_are_answered_as_the_device_model_answers_them(session_bin):
    """
    Wrong CRC, corrupted bytes, garbage, over-long or wrong LEN, truncated frames, unknown types.

    Also bad values, and frames split across chunks and packed several to a chunk: the same
    replies (RESYNC included) as Device for the same chunks.
    """
    script = frames_with_faults()
    rows = assert_alike(session_bin, {}, script)
    errors = [s.error for s in statuses(b''.join(r[0] for r in rows if r[0]))]
    seen = 0
    for e in errors:
        seen |= e
    for flag in p.ErrorFlag:
        if flag != p.ErrorFlag.WATCHDOG:
            assert seen & flag, f'no reply carried {flag.name}: the script misses a case'


@pytest.mark.parametrize('chunk', [1, 8, 64])
def test_a_stream_fed_in_small_chunks_is_answered_as_the_device_model_answers_it(
    session_bin, chunk
):
    """The fault script's bytes re-cut into chunks of 1, 8 (the STM32 glue's) and 64 bytes."""
    data = b''.join(item[2] for item in frames_with_faults() if item[0] == 'rx')
    script = [rx(0.0005 * k, data[i:i + chunk])
              for k, i in enumerate(range(0, len(data), chunk))]
    assert_alike(session_bin, {}, [*script, step(script[-1][1] + 0.3)])


def test_bad_device_settings_are_refused_as_the_device_model_refuses_them(session_bin):
    """Settings Device's constructor raises for make device_session exit with 2, saying why."""
    for settings in ({'counts_per_turn': 0}, {'watchdog_timeout': 0.0},
                     {'max_velocity': math.inf}, {'max_acceleration': -1.0},
                     {'device_id': 'x' * 33}, {'device_id': 'tab\there'}):
        with pytest.raises((ValueError, p.ProtocolError)):
            Device(**{**DEFAULTS, **settings})
        code, _, err = run_program(session_bin, arguments(settings), '')
        assert code == 2 and 'bad settings' in err, (settings, code, err)


def test_crc_is_ccitt_false_with_its_check_value(session_bin):
    """The C CRC of "123456789" is 0x29B1, and of random bytes what protocol.crc16 gives."""
    rng = random.Random(3)
    data = [b'123456789', b'', *(rng.randbytes(rng.randint(1, 80)) for _ in range(40))]
    text = ''.join(f'crc {d.hex() or "-"}\n' for d in data)
    code, out, err = run_program(session_bin, [], text)
    assert code == 0, err
    crcs = [int(line.split()[1], 16) for line in out.splitlines()]
    assert crcs[0] == 0x29B1
    assert crcs == [p.crc16(d) for d in data]


def test_status_time_is_rounded_and_clamped_as_the_encoder_does(session_bin):
    """STATUS time in whole microseconds, ties to even, clamped to u64, as encode_status."""
    rng = random.Random(5)
    times = [2.5e-6, 3.5e-6, 0.5e-6, 1.5e-6, -1.0, 0.0, 1e14, 2e13, 1.8446744073709552e13,
             *(rng.uniform(0, 1e4) for _ in range(50)),
             *(k * 0.5e-6 for k in range(40))]
    statuses_ = [p.Status(k % 256, 0, 0, 5, 4096, t, 1.0, -1.0, 2.0, -2.0)
                 for k, t in enumerate(times)]
    lines = ['encode_status ' + ' '.join(repr(v) for v in (
        s.seq, s.error, s.state, s.request, s.counts_per_turn, s.time,
        s.position1, s.velocity1, s.position2, s.velocity2)) for s in statuses_]
    code, out, err = run_program(session_bin, [], '\n'.join(lines) + '\n')
    assert code == 0, err
    written = [bytes.fromhex(line.split()[1]) for line in out.splitlines()]
    assert written == [p.encode_status(s) for s in statuses_]


# -- randomized sessions -------------------------------------------------------------------


def random_settings(rng):
    return {
        'max_velocity': rng.uniform(0.5, 6.0),
        'max_acceleration': rng.uniform(5.0, 120.0),
        'counts_per_turn': rng.choice([1, 3, 4096, 65536, 2**20, 2**32 - 1]),
        'watchdog_timeout': rng.uniform(0.02, 0.3),
        'now': rng.choice([0.0, rng.uniform(0.0, 1e4)]),
        'positions': (rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0)),
        'max_substep': rng.choice([0.001, 0.0005, 0.0023]),
        'device_id': ''.join(chr(rng.randint(0x20, 0x7E)) for _ in range(rng.randint(1, 32))),
    }


def random_frame(rng, seq, vmax, amax, position):
    """One request (valid or not), or damaged bytes."""
    kind = rng.choices(
        ['setpoint', 'configure', 'enable', 'disable', 'ping', 'read', 'identify', 'bad_value',
         'flip', 'crc', 'truncate', 'unknown', 'long_len', 'wrong_size', 'garbage'],
        weights=[30, 3, 3, 1, 2, 2, 1, 2, 3, 2, 2, 2, 2, 2, 3],
    )[0]
    if kind in ('setpoint', 'flip', 'crc', 'truncate'):
        jump = rng.choice([0.01, 0.1, 3.0]) * rng.uniform(-1.0, 1.0)
        sp = p.Setpoint(position[0] + jump, rng.uniform(-2.0, 2.0) * vmax,
                        position[1] - jump, rng.uniform(-2.0, 2.0) * vmax)
        position[0], position[1] = sp.position1, sp.position2
        frame = bytearray(p.encode_setpoint(seq, sp))
        if kind == 'flip':
            frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
        elif kind == 'crc':
            frame[-rng.randint(1, 2)] ^= rng.randint(1, 255)
        elif kind == 'truncate':
            frame = frame[:rng.randrange(1, len(frame))]
        return bytes(frame)
    if kind == 'configure':
        return p.encode_configure(seq, p.Configure(
            vmax * rng.uniform(0.2, 2.0), amax * rng.uniform(0.2, 2.0), rng.uniform(0.02, 0.3)))
    if kind == 'bad_value':
        bad = rng.choice([math.nan, math.inf, -math.inf, 0.0, -1.0])
        if rng.random() < 0.5:
            values = [1.0, 1.0, 0.1]
            values[rng.randrange(3)] = bad
            return p.encode_frame(p.MessageType.CONFIGURE, seq, struct.pack('<ddd', *values))
        values = [0.0, 0.0, 0.0, 0.0]
        values[rng.randrange(4)] = rng.choice([math.nan, math.inf, -math.inf])
        return p.encode_frame(p.MessageType.SETPOINT, seq, struct.pack('<dddd', *values))
    simple = {'enable': p.encode_enable, 'disable': p.encode_disable, 'ping': p.encode_ping,
              'read': p.encode_read_status, 'identify': p.encode_identify}
    if kind in simple:
        return simple[kind](seq)
    if kind == 'unknown':
        type_ = rng.choice([0x00, 0x08, 0x42, 0x81, 0x82, 0xFF])
        return p.encode_frame(type_, seq, rng.randbytes(rng.randint(0, 64)))
    if kind == 'long_len':
        return bytes([0xA5, 0x5A, rng.randint(65, 255), 0x05, seq]) + rng.randbytes(10)
    if kind == 'wrong_size':
        type_ = rng.choice(p.REQUEST_TYPES)
        size = p.PAYLOAD_SIZE[type_] + rng.choice([-8, -1, 1, 8])
        return p.encode_frame(type_, seq, bytes(max(1, size)))
    alphabet = [0xA5, 0x5A, 0x00, 0xFF, 0x05, 0x20]
    return bytes(rng.choice(alphabet) if rng.random() < 0.5 else rng.randrange(256)
                 for _ in range(rng.randint(1, 12)))


def random_script(rng, settings):
    """Return a random session: frames and faults in random chunks, steps, silences."""
    vmax, amax = settings['max_velocity'], settings['max_acceleration']
    t = settings['now']
    position = list(settings['positions'])
    stream = p.encode_identify(0) + p.encode_enable(1)
    for seq in range(2, rng.randint(40, 160)):
        stream += random_frame(rng, seq % 256, vmax, amax, position)
    script = []
    k = 0
    while k < len(stream):
        r = rng.random()
        n = rng.choice([1, 2, 5, 7, 39, 55, 90]) if r < 0.5 else rng.randint(1, 120)
        silence = settings['watchdog_timeout'] * 2.5  # 1.25-2.5 watchdog timeouts
        gap = rng.choices([0.0, 0.001, 0.005, 0.02, silence, -0.002],
                          weights=[2, 5, 20, 4, 1.5, 0.3])[0]
        t += gap * rng.uniform(0.5, 1.0)
        if gap > 0.01 and rng.random() < 0.7:
            script += [step(t - gap * j / 4) for j in (3, 2, 1)]
        script.append(rx(t, stream[k:k + n]))
        k += n
    script.append(step(t + 0.5))
    return script


@pytest.mark.parametrize('seed', range(30))
def test_random_sessions_run_as_on_the_device_model(session_bin, seed):
    """Random settings and sessions of valid and damaged frames in random chunks, as Device."""
    rng = random.Random(seed)
    settings = random_settings(rng)
    assert_alike(session_bin, settings, random_script(rng, settings))


# -- docs/protocol.md's worked session: the page, Device and the C core ---------------------

PROTOCOL_PAGE = ROOT / 'docs' / 'protocol.md'


def worked_session():
    """
    Return the rows of docs/protocol.md's worked session.

    Each row is (t [s], the request's bytes, the reply's TYPE, the answered request byte, the
    error flags, the state flags), read from its table.
    """
    doc = PROTOCOL_PAGE.read_text()
    section = doc[doc.index('## A worked session'):]
    rows = []
    for t, frame, reply, error, state in re.findall(
        r'^\| ([\d.]+) \| [^|]+ \| `([0-9a-f ]+)` \| ([^|]+) \| ([^|]+) \| ([^|]+) \|$',
        section, re.M,
    ):
        kind, _, answered = reply.strip().partition(' ')
        answered = answered.strip('()')
        request = None
        if answered:
            request = int(answered, 16) if answered.startswith('0x') else p.MessageType[answered]

        def flags(text, cls):
            return cls(0) if text.strip() == '-' else cls(
                sum(cls[name.strip()] for name in text.split(','))
            )

        rows.append((
            float(t), bytes.fromhex(frame), p.MessageType[kind], request,
            flags(error, p.ErrorFlag), flags(state, p.StateFlag),
        ))
    return rows


def test_the_worked_session_shows_every_request_and_every_error_flag():
    rows = worked_session()
    assert len(rows) >= 15, f'{PROTOCOL_PAGE.name}: {len(rows)} rows of the worked session'
    requests = {row[3] for row in rows if row[2] == p.MessageType.STATUS} | {
        p.MessageType.IDENTIFY for row in rows if row[2] == p.MessageType.IDENTITY
    }
    assert set(p.REQUEST_TYPES) <= requests, set(p.REQUEST_TYPES) - requests
    shown = p.ErrorFlag(0)
    for row in rows:
        shown |= row[4]
    assert shown == p.ErrorFlag(sum(p.ErrorFlag)), f'not shown: {p.ErrorFlag(~shown & 0xFF)!r}'
    times = [row[0] for row in rows]
    assert times == sorted(times)


def test_the_worked_session_gets_the_pages_replies_from_device_and_the_c_core(session_bin):
    """The page's frames at its times: the replies it gives, the same bytes from both."""
    rows = worked_session()
    script = [rx(t, frame) for t, frame, *_ in rows]
    replies = assert_alike(session_bin, {}, script)  # the defaults: the page's device
    for (t, frame, kind, request, error, state), (reply, *_) in zip(rows, replies):
        events = p.StreamParser().feed(reply)
        assert len(events) == 1 and isinstance(events[0], p.Frame), (t, reply.hex())
        got = events[0]
        assert got.type == kind and got.seq == frame[frame.index(p.SYNC) + 4], (t, got)
        if kind == p.MessageType.STATUS:
            status = p.decode_status(got)
            assert (status.request, p.ErrorFlag(status.error), p.StateFlag(status.state)) == (
                request, error, state,
            ), f't = {t}: the page says {request!r}, {error!r}, {state!r}; replied {status}'


# -- encoders: what device_measure does ------------------------------------------------------


def test_with_encoders_status_reports_their_positions_and_the_law_goes_on(session_bin):
    """
    device_measure (the firmware's encoders, ENCODER=1): STATUS reports the measured angles.

    The drive lost steps: the encoders read 0.01 and 0.02 rad behind the law.  From the first
    reading on, every STATUS carries the encoder positions, quantised as the law's would be;
    the velocities, flags and the law's own trajectory are the device model's, which has no
    encoders.
    """
    lead = [rx(0.0, p.encode_enable(0)),
            rx(0.001, p.encode_setpoint(1, p.Setpoint(0.5, 0.0, -0.3, 0.0))), step(0.1)]
    tail = [rx(0.1, p.encode_read_status(2)), step(0.2),
            rx(0.2, p.encode_setpoint(3, p.Setpoint(0.5, 0.0, -0.3, 0.0)))]
    model = run_python({}, lead + tail)
    law = model[2][1]  # the axes at 0.1 s
    readings = (law[0] - 0.01, law[2] + 0.02)
    text = script_text(lead) + f'measure 0 {readings[0]!r}\nmeasure 1 {readings[1]!r}\n'
    text += script_text(tail)
    code, out, err = run_program(session_bin, arguments({}), text)
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == len(lead) + 2 + len(tail)
    replies = [bytes.fromhex(line.split()[1]) for line in lines if line.startswith('R ')]
    before, after = statuses(b''.join(replies[:2])), statuses(b''.join(replies[2:]))
    expected = [reply for reply, *_ in model if reply is not None]
    assert before == statuses(b''.join(expected[:2]))  # no reading yet: the law's positions
    for got, want in zip(after, statuses(b''.join(expected[2:]))):
        assert got.positions == (
            quantize(readings[0], 65536), quantize(readings[1], 65536)
        ), got
        assert got.positions != want.positions
        assert (got.velocities, got.error, got.state, got.time) == (
            want.velocities, want.error, want.state, want.time
        )
    # the law itself is untouched by the readings
    c_axes = [tuple(map(float, line.split()[-6:-2])) for line in lines]
    del c_axes[len(lead):len(lead) + 2]
    assert c_axes == [row[1] for row in model]
