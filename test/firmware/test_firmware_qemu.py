"""
The reference firmware's real ARM image in QEMU, talked to by the project's host side.

Builds `make -C firmware qemu` (the STM32F405 image built for QEMU's netduinoplus2 model: the
same code as the chip's but for the timer rate and the device_id, firmware/stm32/board.h),
boots it with USART1 on a pty and drives it over protocol version 2 with
`risley_core.hardware.host.HostLink`: IDENTIFY, CONFIGURE above the maxima, ENABLE, a 200 Hz
SETPOINT stream whose replies are checked against the reference device model
(`risley_core.hardware.device.Device`, fed the same frames at the firmware's own times),
corrupted frames, and host silence past the watchdog; through QEMU's monitor it reads how many
steps the step generator emitted (GPIO is not modelled: the count, not the pulses).

QEMU is not the chip: it emulates the instructions on a shared host CPU, so the reply
timeout here is REPLY_TIMEOUT, far looser than the protocol's 5 ms deadline, which only a
bench can check (firmware/README.md).  The reply times are printed and recorded as figures.
"""

import contextlib
import math
import os
from pathlib import Path
import re
import select
import shutil
import socket
import statistics
import struct
import subprocess
import tempfile
import time
import tty

import pytest
from risley_core.hardware import Device, HostLink
from risley_core.hardware import protocol as p
from suite import missing, record_figure, ROOT
from test_firmware_core import worked_session

pytestmark = pytest.mark.slow  # about 10 s: a build, a boot, seconds of streaming

FIRMWARE = ROOT / 'firmware'
ELF = FIRMWARE / 'build' / 'qemu' / 'risley.elf'
QEMU_DEVICE_ID = 'risley qemu-netduinoplus2'  # QEMU_DEVICE_ID of firmware/stm32/board.h
# [s]; QEMU is not the chip: the 5 ms deadline is not checked here.  1 s is the most the motor
# node allows (serial.timeout); with both cores of this machine busy beside it QEMU's replies
# took up to 0.2 s (measured).
REPLY_TIMEOUT = 1.0
HOW = (
    'sudo bash scripts/firmware_tools.sh (Debian: apt-get install gcc-arm-none-eabi '
    'libnewlib-arm-none-eabi qemu-system-arm)'
)
RATE = 200.0  # [Hz] of the SETPOINT stream, as the motor node's default
WINDOW = 4  # SETPOINTs in flight at most
WATCHDOG = 0.2  # [s]
Q = 2.0 * math.pi / 65536  # one count of the firmware's default COUNTS_PER_TURN
STEPS_PER_STAGE_RAD = 200 * 16 / (2.0 * math.pi) * 1.0  # board.h's STEPS_PER_RAD x GEAR_RATIO


class Monitor:
    """QEMU's human monitor on a unix socket: reads the guest's memory."""

    def __init__(self, path: Path):
        self.sock = socket.socket(socket.AF_UNIX)
        self.sock.settimeout(5.0)
        self.sock.connect(str(path))
        self._until_prompt()

    def _until_prompt(self) -> str:
        out = b''
        while not out.endswith(b'(qemu) '):
            out += self.sock.recv(65536)
        return out.decode(errors='replace')

    def words(self, address: int, n: int) -> list[int]:
        """Return n 32-bit words of the guest's memory from `address`."""
        self.sock.sendall(f'xp /{n}wx {address:#x}\n'.encode())
        text = self._until_prompt()
        values = []
        for line in text.splitlines():
            match = re.match(r'^[0-9a-f]{8,}:((?:\s+0x[0-9a-f]+)+)', line.strip())
            if match:
                values += [int(v, 16) for v in match.group(1).split()]
        assert len(values) == n, text
        return values

    def int64s(self, address: int, n: int) -> list[int]:
        """Return n little-endian int64 of the guest's memory from `address`."""
        w = self.words(address, 2 * n)
        return [struct.unpack('<q', struct.pack('<II', w[2 * i], w[2 * i + 1]))[0]
                for i in range(n)]

    def close(self) -> None:
        self.sock.close()


def _symbol(name: str) -> int:
    """Return the address of `name` in the QEMU image."""
    out = subprocess.run(['arm-none-eabi-nm', str(ELF)], capture_output=True, text=True,
                         check=True).stdout
    for line in out.splitlines():
        fields = line.split()
        if len(fields) == 3 and fields[2] == name:
            return int(fields[0], 16)
    raise AssertionError(f'{name} not in {ELF}')


class Firmware:
    """The QEMU process, its pty, its monitor and the host's end of the link."""

    def __init__(self, qemu: subprocess.Popen, log: Path, fd: int, monitor: Monitor):
        self.qemu = qemu
        self.log = log
        self.fd = fd
        self.monitor = monitor
        self.host = HostLink(REPLY_TIMEOUT)
        self.boot_seconds = math.nan  # [s] pty opened -> first reply

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self.fd, view):]

    def exchange(self, type_, payload=b'', mangle=None, prefix=b'', timeout=REPLY_TIMEOUT):
        """
        Send one request (its bytes through `mangle`, after `prefix`); return its reply.

        A late reply to an earlier request (one this method gave up on) is passed over.
        """
        sent = time.monotonic()
        frame = self.host.request(type_, payload, sent)
        seq = frame[4]
        if mangle is not None:
            frame = mangle(frame)
        self.write(prefix + frame)
        deadline = sent + timeout
        while True:
            ready, _, _ = select.select([self.fd], [], [], max(0.0, deadline - time.monotonic()))
            data = os.read(self.fd, 4096) if ready else b''
            now = time.monotonic()
            for reply in self.host.receive(data, now):
                if reply.seq == seq:
                    return reply
            if now >= deadline:
                raise AssertionError(
                    f'no reply to 0x{type_:02X} within {timeout} s; QEMU log:\n'
                    + self.log.read_text(errors='replace')[-2000:]
                )

    def send(self, type_, payload=b'') -> tuple[int, float]:
        """Write one request without waiting for its reply; return its SEQ and when it went."""
        sent = time.monotonic()
        frame = self.host.request(type_, payload, sent)
        self.write(frame)
        return frame[4], sent

    def poll(self, timeout: float) -> list:
        """Return the replies to pending requests that are there within `timeout` s."""
        ready, _, _ = select.select([self.fd], [], [], max(0.0, timeout))
        data = os.read(self.fd, 4096) if ready else b''
        return self.host.receive(data, time.monotonic())

    def status(self, type_, payload=b'', **kwargs) -> p.Status:
        reply = self.exchange(type_, payload, **kwargs)
        assert isinstance(reply, p.Status), reply
        return reply


def _boot(tmp: Path) -> tuple[subprocess.Popen, Path, str]:
    log = tmp / 'qemu.log'
    with open(log, 'wb') as out:
        qemu = subprocess.Popen(
            ['qemu-system-arm', '-M', 'netduinoplus2', '-nographic',
             '-monitor', f'unix:{tmp / "monitor"},server,nowait',
             '-kernel', str(ELF), '-serial', 'pty'],
            stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
        )
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        match = re.search(r'char device redirected to (\S+)', log.read_text(errors='replace'))
        if match:
            return qemu, log, match.group(1)
        if qemu.poll() is not None:
            break
        time.sleep(0.02)
    qemu.kill()
    qemu.wait()
    raise AssertionError('QEMU printed no pty path:\n' + log.read_text(errors='replace'))


@pytest.fixture(scope='module')
def image():
    """Build the QEMU image with `make -C firmware qemu`; return the ELF."""
    for tool in ('arm-none-eabi-gcc', 'qemu-system-arm'):
        if shutil.which(tool) is None:
            missing(tool, HOW)
    built = subprocess.run(
        ['make', '-C', str(FIRMWARE), 'qemu'], capture_output=True, text=True, timeout=600
    )
    assert built.returncode == 0, f'make -C firmware qemu failed:\n{built.stdout}{built.stderr}'
    return ELF


@contextlib.contextmanager
def running(tmp: Path):
    """Boot the image, open its USART1; yield a Firmware that has answered an IDENTIFY."""
    qemu, log, pty = _boot(tmp)
    fd = os.open(pty, os.O_RDWR | os.O_NOCTTY)
    monitor = None
    try:
        tty.setraw(fd)
        monitor = Monitor(tmp / 'monitor')
        fw = Firmware(qemu, log, fd, monitor)
        started = time.monotonic()
        # Bytes sent before QEMU sees the pty opened, or before the firmware enabled
        # USART1, are lost: IDENTIFY until the first answer.
        while True:
            try:
                fw.exchange(p.MessageType.IDENTIFY, timeout=0.5)
                break
            except AssertionError:
                if time.monotonic() - started > 15.0 or qemu.poll() is not None:
                    raise
        fw.boot_seconds = time.monotonic() - started
        # The IDENTIFYs that went before USART1 was on are lost, not late: forget them now,
        # or they expire during a later test and count as missing there.
        fw.host.expire(math.inf)
        yield fw
    finally:
        if monitor is not None:
            monitor.close()
        os.close(fd)
        qemu.terminate()
        try:
            qemu.wait(timeout=5)
        except subprocess.TimeoutExpired:
            qemu.kill()
            qemu.wait()


@pytest.fixture(scope='module')
def firmware(image):
    """Boot the image once for the module's tests (they leave it configured, enabled...)."""
    with tempfile.TemporaryDirectory(prefix='risley-fw-') as tmp, running(Path(tmp)) as fw:
        yield fw


def test_identify_answers_identity_of_protocol_2(firmware):
    reply = firmware.exchange(p.MessageType.IDENTIFY)
    assert isinstance(reply, p.Identity), reply
    assert reply.protocol_version == p.PROTOCOL_VERSION == 2
    assert reply.device_id == QEMU_DEVICE_ID
    assert reply.counts_per_turn == 65536
    assert reply.max_velocity == pytest.approx(math.radians(150.0))
    assert reply.max_acceleration == pytest.approx(math.radians(3000.0))
    record_figure('firmware_qemu', boot_to_first_reply_s=firmware.boot_seconds)
    print(f'firmware in QEMU: first reply {firmware.boot_seconds:.2f} s after boot')


def test_configure_above_the_maxima_is_clamped_and_flagged(firmware):
    ident = firmware.exchange(p.MessageType.IDENTIFY)
    over = p.configure_payload(
        p.Configure(10.0 * ident.max_velocity, 10.0 * ident.max_acceleration, WATCHDOG)
    )
    reply = firmware.status(p.MessageType.CONFIGURE, over)
    assert reply.error == p.ErrorFlag.CLAMPED, p.describe_errors(reply.error)
    assert reply.request == p.MessageType.CONFIGURE
    assert p.StateFlag.CONFIGURED in reply.state

    # not > 0: rejected
    bad = over[:16] + struct.pack('<d', 0.0)  # watchdog_timeout = 0
    reply = firmware.status(p.MessageType.CONFIGURE, bad)
    assert reply.error == p.ErrorFlag.BAD_VALUE, p.describe_errors(reply.error)

    # the limits were clamped to the maxima: a feed-forward above them is clamped too
    assert p.ErrorFlag.CLAMPED not in firmware.status(p.MessageType.ENABLE).error
    hold = firmware.status(p.MessageType.READ_STATUS)
    fast = p.setpoint_payload(
        p.Setpoint(hold.position1, 2.0 * ident.max_velocity, hold.position2, 0.0)
    )
    reply = firmware.status(p.MessageType.SETPOINT, fast)
    assert reply.error == p.ErrorFlag.CLAMPED, p.describe_errors(reply.error)
    firmware.status(p.MessageType.DISABLE)
    time.sleep(0.2)  # standstill after the DISABLE


def _setpoint(t: float) -> p.Setpoint:
    """Return the streamed trajectory at t [s]: a sine on stage 1, a raised cosine on 2."""
    w1, w2 = 2.0 * math.pi * 0.5, 2.0 * math.pi * 0.4
    return p.Setpoint(
        0.5 * math.sin(w1 * t), 0.5 * w1 * math.cos(w1 * t),
        0.4 * (1.0 - math.cos(w2 * t)), 0.4 * w2 * math.sin(w2 * t),
    )


def test_setpoint_stream_follows_the_law(firmware):
    ident = firmware.exchange(p.MessageType.IDENTIFY)
    limits = p.Configure(ident.max_velocity, ident.max_acceleration, WATCHDOG)
    configure = p.configure_payload(limits)
    assert firmware.status(p.MessageType.CONFIGURE, configure).error == 0
    rest = firmware.status(p.MessageType.READ_STATUS)
    assert rest.velocities == (0.0, 0.0)
    enabled = firmware.status(p.MessageType.ENABLE)
    assert p.StateFlag.ENABLED in enabled.state and p.StateFlag.TRACKING in enabled.state

    # The reference model, powered up where the firmware stands, fed the same frames at the
    # firmware's own times (the STATUS time of each reply).
    model = Device(
        ident.max_velocity, ident.max_acceleration, ident.counts_per_turn, WATCHDOG,
        now=enabled.time, positions=enabled.positions,
    )
    model.receive(p.encode_configure(0, limits), enabled.time)
    model.receive(p.encode_enable(0), enabled.time)

    missing_before = firmware.host.missing
    ticks_address = _symbol('steps_ticks')
    ticks_before = firmware.monitor.words(ticks_address, 1)[0]
    # Streamed as the motor node streams: one SETPOINT per cycle, its reply taken whenever it
    # comes (the next may go first), at most WINDOW unanswered: a starved QEMU slows the
    # stream down instead of piling up requests past the reply timeout.
    sent: dict[int, tuple[float, p.Setpoint]] = {}  # SEQ -> (time written, setpoint)
    times, deviation, tracking = [], [], []

    def take(timeout: float) -> None:
        for reply in firmware.poll(timeout):
            now = time.monotonic()
            at, sp = sent.pop(reply.seq)
            times.append(now - at)
            assert isinstance(reply, p.Status), reply
            assert reply.error == 0, p.describe_errors(reply.error)
            assert p.StateFlag.TRACKING in reply.state
            expected = p.decode_status(p.decode_frame(
                model.receive(p.encode_setpoint(reply.seq, sp), reply.time)
            ))
            deviation.append(
                max(abs(a - b) for a, b in zip(reply.positions, expected.positions))
            )
            if at - start > 1.0:  # past the start, the stages follow the setpoints
                tracking.append(max(abs(reply.position1 - sp.position1),
                                    abs(reply.position2 - sp.position2)))

    start = time.monotonic()
    k = 0
    while k / RATE <= 3.0:
        while (delay := start + k / RATE - time.monotonic()) > 0 or len(sent) >= WINDOW:
            take(delay if delay > 0 else REPLY_TIMEOUT)
        sp = _setpoint(time.monotonic() - start)  # for when it is sent, as the motor node does
        seq, at = firmware.send(p.MessageType.SETPOINT, p.setpoint_payload(sp))
        sent[seq] = (at, sp)
        k += 1
    elapsed = time.monotonic() - start
    deadline = time.monotonic() + REPLY_TIMEOUT
    while sent and time.monotonic() < deadline:
        take(deadline - time.monotonic())
    assert not sent, f'{len(sent)} SETPOINTs unanswered'
    ticks = (firmware.monitor.words(ticks_address, 1)[0] - ticks_before) % 2**32
    times.sort()
    figures = {
        'setpoints': k,
        'setpoints_per_s': k / elapsed,
        'reply_p50_ms': 1e3 * statistics.median(times),
        'reply_p99_ms': 1e3 * times[min(len(times) - 1, int(0.99 * len(times)))],
        'reply_max_ms': 1e3 * times[-1],
        'replies_over_5ms': sum(x > 0.005 for x in times),
        'law_max_deviation_rad': max(deviation),
        'tracking_max_error_rad': max(tracking),
        'step_interrupts_per_s': ticks / elapsed,  # 40000 on the chip while a stage moves
    }
    record_figure('firmware_qemu', **figures)
    print('firmware in QEMU, 200 Hz SETPOINT stream: '
          + ', '.join(f'{key}={value:.4g}' for key, value in figures.items()))
    # QEMU's timing is the PC's, not the chip's: the rate and reply times are figures, the
    # checks are that every SETPOINT was answered, in time for the host, and followed the law
    assert firmware.host.missing == missing_before, (
        f'{firmware.host.missing - missing_before} SETPOINTs without a reply within '
        f'{REPLY_TIMEOUT} s; {firmware.host.unmatched} unmatched, {firmware.host.invalid} invalid'
    )
    # the same law, integrated over other substeps: a few encoder counts at most
    assert max(deviation) < 20 * Q, f'{max(deviation):.2e} rad from the reference model'
    # the stages move with the setpoints (0.5 and 0.8 rad swings); how closely depends on how
    # late QEMU delivers them (largest error 0.003 rad idle, 0.04 with both cores busy, once
    # 0.48 when QEMU stalled): a sanity bound on the typical error only
    assert statistics.median(tracking) < 0.05, f'median {statistics.median(tracking):.3f} rad'


def _settle(firmware) -> tuple[bytes, p.Status]:
    """Hold the stages where they are until they stand; return the hold SETPOINT and the STATUS."""
    here = firmware.status(p.MessageType.READ_STATUS)
    hold = p.setpoint_payload(p.Setpoint(here.position1, 0.0, here.position2, 0.0))
    deadline = time.monotonic() + 2.0
    while True:
        reply = firmware.status(p.MessageType.SETPOINT, hold)
        assert reply.error == 0, p.describe_errors(reply.error)
        if p.StateFlag.MOVING not in reply.state:
            return hold, reply
        assert time.monotonic() < deadline, f'the stages do not come to rest: {reply}'
        time.sleep(0.02)


def _configure(firmware, watchdog: float) -> p.Identity:
    """CONFIGURE the hardware maxima and `watchdog` [s]; return the IDENTITY."""
    ident = firmware.exchange(p.MessageType.IDENTIFY)
    cfg = p.Configure(ident.max_velocity, ident.max_acceleration, watchdog)
    assert firmware.status(p.MessageType.CONFIGURE, p.configure_payload(cfg)).error == 0
    return ident


def test_corrupted_frames_are_answered_with_the_error_and_not_executed(firmware):
    _configure(firmware, 5.0)  # no watchdog stop however slowly QEMU answers here
    firmware.status(p.MessageType.ENABLE)
    _, here = _settle(firmware)
    far = p.setpoint_payload(p.Setpoint(here.position1 + 1.0, 0.0, here.position2 - 1.0, 0.0))

    def bad_crc(frame: bytes) -> bytes:
        return frame[:-1] + bytes([frame[-1] ^ 0x40])

    reply = firmware.status(p.MessageType.SETPOINT, far, mangle=bad_crc)
    assert p.ErrorFlag.BAD_CRC in reply.error, p.describe_errors(reply.error)
    assert reply.request == 0

    def flipped_payload(frame: bytes) -> bytes:  # a bit flipped on the line: CRC mismatch
        return frame[:12] + bytes([frame[12] ^ 0x01]) + frame[13:]

    reply = firmware.status(p.MessageType.SETPOINT, far, mangle=flipped_payload)
    assert p.ErrorFlag.BAD_CRC in reply.error, p.describe_errors(reply.error)

    reply = firmware.status(p.MessageType.SETPOINT, far[:8])  # LEN not a SETPOINT's
    assert p.ErrorFlag.BAD_LENGTH in reply.error, p.describe_errors(reply.error)
    reply = firmware.status(0x42)  # no such request
    assert p.ErrorFlag.UNKNOWN_TYPE in reply.error, p.describe_errors(reply.error)
    reply = firmware.status(p.MessageType.PING, prefix=b'\x00\xa5\x13garbage')
    assert p.ErrorFlag.RESYNC in reply.error, p.describe_errors(reply.error)

    time.sleep(0.05)  # a far setpoint would have moved them by now
    after = firmware.status(p.MessageType.READ_STATUS)
    assert after.error == 0 and p.StateFlag.TRACKING in after.state
    assert abs(after.position1 - here.position1) <= 2 * Q
    assert abs(after.position2 - here.position2) <= 2 * Q
    assert p.StateFlag.MOVING not in after.state


def test_host_silence_past_the_watchdog_stops_the_stages(firmware):
    ident = _configure(firmware, WATCHDOG)
    firmware.status(p.MessageType.ENABLE)
    _, here = _settle(firmware)
    v = 1.0  # [rad/s] on both stages
    start = time.monotonic()
    last = here
    for k in range(int(0.5 * RATE)):
        delay = start + k / RATE - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        t = time.monotonic() - start  # for when it is sent: a late frame is no jump back
        sp = p.Setpoint(here.position1 + v * t, v, here.position2 - v * t, -v)
        last = firmware.status(p.MessageType.SETPOINT, p.setpoint_payload(sp))
        assert last.error == 0, p.describe_errors(last.error)
    # moving at about v (QEMU's uneven delivery shakes the servo by 40/s x the jitter)
    assert last.velocity1 > 0.5 * v and last.velocity2 < -0.5 * v, last
    silent = time.monotonic()
    time.sleep(3 * WATCHDOG)
    stopped = firmware.status(p.MessageType.READ_STATUS)
    assert p.ErrorFlag.WATCHDOG in stopped.error, p.describe_errors(stopped.error)
    assert p.StateFlag.TRACKING not in stopped.state
    assert p.StateFlag.ENABLED in stopped.state
    assert stopped.velocities == (0.0, 0.0)
    # moved on along the last setpoint for at most the watchdog timeout, then braked
    reach = v * (WATCHDOG + 0.05) + v * v / (2.0 * ident.max_acceleration) + 0.02
    assert abs(stopped.position1 - last.position1) < reach
    assert abs(stopped.position2 - last.position2) < reach
    time.sleep(0.1)
    still = firmware.status(p.MessageType.READ_STATUS)
    assert still.positions == stopped.positions
    assert p.ErrorFlag.WATCHDOG in still.error
    record_figure('firmware_qemu', watchdog_silence_s=time.monotonic() - silent)

    # The step generator (TIM2's interrupt) emitted as many steps as the law moved the stages,
    # at the default STEPS_PER_RAD x GEAR_RATIO (GPIO is not modelled: the count, not the pins)
    emitted = firmware.monitor.int64s(_symbol('steps_emitted'), 2)
    expected = [round(x * STEPS_PER_STAGE_RAD) for x in still.positions]
    assert all(abs(a - b) <= 1 for a, b in zip(emitted, expected)), (emitted, expected)
    record_figure('firmware_qemu', steps_emitted=emitted)

    # an accepted SETPOINT clears it
    hold = p.setpoint_payload(p.Setpoint(still.position1, 0.0, still.position2, 0.0))
    reply = firmware.status(p.MessageType.SETPOINT, hold)
    assert p.ErrorFlag.WATCHDOG not in reply.error and p.StateFlag.TRACKING in reply.state
    assert firmware.status(p.MessageType.DISABLE).error == 0


def _next_frame(fw: Firmware, parser: p.StreamParser, timeout: float) -> p.Frame:
    """Return the next frame the firmware writes within `timeout` s."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        ready, _, _ = select.select([fw.fd], [], [], left)
        for event in parser.feed(os.read(fw.fd, 4096) if ready else b''):
            assert isinstance(event, p.Frame), f'the firmware wrote a damaged frame: {event}'
            return event
    raise AssertionError(f'no reply within {timeout} s; QEMU log:\n'
                         + fw.log.read_text(errors='replace')[-2000:])


def test_the_protocol_pages_worked_session_runs_on_the_image(image, tmp_path):
    """
    docs/protocol.md's worked session, on a freshly booted image at the page's times.

    Each request goes when the previous reply is in and its time has come.  The replies must
    carry the page's flags, and be what the device model answers to the same frames at the
    firmware's own times (its STATUS time); the page's margins (e.g. 0.05 s of a 0.1 s
    watchdog) absorb QEMU's lateness.
    """
    rows = worked_session()
    replies = []
    with running(tmp_path) as fw:
        parser = p.StreamParser()
        start = time.monotonic()
        for t, frame, *_ in rows:
            time.sleep(max(0.0, start + t - time.monotonic()))
            fw.write(frame)
            replies.append(_next_frame(fw, parser, REPLY_TIMEOUT))
    statuses = [p.decode_status(r) if r.type == p.MessageType.STATUS else None for r in replies]
    model = Device()  # the page's device: the image's maxima (test_identify_...), at power-up
    for k, ((t, frame, kind, request, error, state), reply) in enumerate(zip(rows, replies)):
        where = f't = {t} of the page'
        assert reply.type == kind and reply.seq == frame[frame.index(p.SYNC) + 4], (where, reply)
        # an IDENTIFY changes nothing: the model takes it at the next reply's time
        at = next(s.time for s in statuses[k:] if s is not None)
        expected = p.StreamParser().feed(model.receive(frame, at))[0]
        if kind != p.MessageType.STATUS:
            assert p.decode_identity(reply).device_id == QEMU_DEVICE_ID
            continue
        got, want = statuses[k], p.decode_status(expected)
        assert (got.request, p.ErrorFlag(got.error), p.StateFlag(got.state)) == (
            request, error, state
        ), f'{where}: it says {request!r}, {error!r}, {state!r}; the image replied {got}'
        assert (got.error, got.state) == (want.error, want.state), (where, got, want)
        worst = max(abs(a - b) for a, b in zip(got.positions, want.positions))
        assert worst < 20 * Q, f'{where}: {worst:.2e} rad from the device model'
