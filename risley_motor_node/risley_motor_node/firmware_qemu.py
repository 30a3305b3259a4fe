"""
firmware_qemu: the reference firmware's QEMU image as the stage controller on a pty.

The motor emulator's contract (motor_emulator) with the real firmware behind it: builds
`make -C firmware qemu` (firmware/README.md) with the power-up angles given, boots it in
`qemu-system-arm -M netduinoplus2` with USART1 on a pty, prints the pty's path as the first
line on stdout once the firmware answers a PING there, then passes QEMU's output to stderr.
It keeps the pty open (never reading it) while QEMU runs: QEMU's pty backend polls for a
reader only once a second and drops the guest's output until it sees one, so a host that
opens the device, or reopens it, would miss the replies of its first second (the motor node's
IDENTIFY waits 3 x 0.05 s, then reopens: it never got one).  SIGINT / SIGTERM are forwarded to
QEMU; the exit status is QEMU's (0 when it stopped on the signal).  Needs no ROS; needs the
ARM toolchain and QEMU (scripts/firmware_tools.sh) and the source tree's firmware/
($RISLEY_ROOT, else the working directory).

QEMU is not the chip: it emulates the instructions on the PC's CPU, so its reply times are
the PC's (firmware/README.md), not the protocol's 5 ms deadline.  Beside a busy node graph on
2 cores it did not keep up with the motor node's default 200 Hz SETPOINT stream (7800 bytes/s
into a USART model that takes one byte at a time): the replies fell behind serial.timeout
(0.05 s) and the motor node lost the link (3 of 3 runs); at motor.rate 100 Hz it kept up on an
otherwise idle machine, at 50 Hz also beside a busy process (measured,
test/graph/test_firmware_graph.py).

    firmware_qemu --initial-angles-deg 149.9 61.4
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import tty

from risley_core.hardware import HostLink, MessageType
from risley_motor_node.emulator import point_link
from risley_ros.node_main import stop_on_signals

PTY_LINE = re.compile(r'char device redirected to (\S+)')
BOOT_TIMEOUT = 10.0  # [s] for QEMU to name its pty
# The step generator's interrupt rate of the image: board.h's 40 kHz took QEMU half a core
# more while the stages moved (0.9-1.1 core in all at 40 kHz, 0.47 at 5 kHz; measured with a
# 100 Hz SETPOINT sine): 5 kHz still steps 2500/s, above the 1333 of 150 deg/s at 509.3/rad.
STEP_TICK_HZ = 5000
# QEMU's niceness: beside a node graph on 2 cores the scheduler's delays made its replies late
# (5-30 ms, against 3 ms alone), which a board with its own CPU never sees.
NICE = -10
ANSWER_TIMEOUT = 6.0  # [s] for the firmware's first reply on it (QEMU polls once a second)


def log(message: str) -> None:
    print(f'[firmware_qemu] [{time.monotonic():.4f}] {message}', file=sys.stderr, flush=True)


def default_firmware_dir() -> Path:
    """Return firmware/ of the source tree: $RISLEY_ROOT, else the working directory."""
    root = os.environ.get('RISLEY_ROOT')
    return (Path(root) if root else Path.cwd()) / 'firmware'


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of firmware_qemu."""
    ap = argparse.ArgumentParser(prog='firmware_qemu', description=__doc__.split('\n\n')[0])
    ap.add_argument(
        '--initial-angles-deg',
        type=float,
        nargs=2,
        default=(0.0, 0.0),
        metavar=('A1', 'A2'),
        help='prism angles at power-on [deg], built in as INITIAL_POSITION_1/2 (default 0 0)',
    )
    ap.add_argument(
        '--step-tick-hz',
        type=int,
        default=STEP_TICK_HZ,
        help="the step generator's interrupt rate, STEP_TICK_HZ (default %(default)s; the "
        "chip's 40000)",
    )
    ap.add_argument(
        '--firmware-dir',
        type=Path,
        default=None,
        help='the firmware sources (default: $RISLEY_ROOT/firmware, else ./firmware)',
    )
    ap.add_argument(
        '--qemu', default='qemu-system-arm', help='the QEMU binary (default %(default)s)'
    )
    ap.add_argument(
        '--link',
        default=None,
        help='also make this symlink point at the pty while QEMU runs (as motor_emulator '
        '--link; ros2 launch passes one); the printed path is then the link',
    )
    ap.add_argument(
        '--nice',
        type=int,
        default=NICE,
        help='the niceness QEMU runs at where the user may set it (root, CAP_SYS_NICE), else '
        "the inherited one; the emulated chip stands for a board's own CPU (default "
        '%(default)s)',
    )
    return ap


def build(firmware: Path, angles_rad: tuple[float, float], step_tick_hz: int,
          into: Path) -> Path:
    """Build the QEMU image with the power-up angles; return a copy of it in `into`."""
    settings = [f'INITIAL_POSITION_{k + 1}={a!r}' for k, a in enumerate(angles_rad)]
    settings.append(f'STEP_TICK_HZ={step_tick_hz}u')
    done = subprocess.run(
        ['make', '-C', str(firmware), 'qemu', *settings], capture_output=True, text=True
    )
    if done.returncode != 0:
        raise RuntimeError(f'make -C {firmware} qemu failed:\n{done.stdout}{done.stderr}')
    # A copy: a later build (other settings) rewrites build/qemu under a running QEMU.
    elf = into / 'risley.elf'
    shutil.copyfile(firmware / 'build' / 'qemu' / 'risley.elf', elf)
    return elf


def niceness_setter(nice: int):
    """Return a preexec_fn that sets the niceness `nice` where permitted."""

    def preexec() -> None:  # in the child, before exec: every QEMU thread inherits it
        try:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
        except OSError:
            pass  # not permitted: the inherited niceness (main logs it)

    return preexec


def niceness(pid: int) -> int | None:
    """Return the niceness of process `pid`, None if it is gone."""
    try:
        return os.getpriority(os.PRIO_PROCESS, pid)
    except OSError:
        return None


def hold_and_ping(device: str, timeout: float) -> int | None:
    """
    Open `device` raw and keep it open; return its fd once a PING is answered, else None.

    PING every 0.1 s until a reply comes (QEMU connects the pty within a second of the open).
    """
    fd = os.open(device, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)  # no echo: the guest must not read its own replies back
    host = HostLink(0.1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        os.write(fd, host.request(MessageType.PING, b'', time.monotonic()))
        until = time.monotonic() + 0.1
        while (left := until - time.monotonic()) > 0:
            ready, _, _ = select.select([fd], [], [], left)
            if ready and host.receive(os.read(fd, 4096), time.monotonic()):
                return fd
    os.close(fd)
    return None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    angles = tuple(math.radians(a) for a in args.initial_angles_deg)
    if not all(math.isfinite(a) for a in angles):
        print('firmware_qemu: --initial-angles-deg must be finite', file=sys.stderr)
        return 2
    if not 1000 <= args.step_tick_hz <= 100000:
        print('firmware_qemu: --step-tick-hz must be within 1000 .. 100000', file=sys.stderr)
        return 2
    firmware = args.firmware_dir or default_firmware_dir()
    for tool in ('make', 'arm-none-eabi-gcc', args.qemu):
        if shutil.which(tool) is None:
            print(f'firmware_qemu: {tool} is not installed: sudo bash scripts/firmware_tools.sh',
                  file=sys.stderr)
            return 2
    qemu: subprocess.Popen | None = None

    def forward(signum: int) -> None:
        if qemu is not None and qemu.poll() is None:
            qemu.send_signal(signum)

    stop = stop_on_signals(forward)
    with tempfile.TemporaryDirectory(prefix='risley-firmware-') as tmp:
        try:
            elf = build(firmware, angles, args.step_tick_hz, Path(tmp))
        except (RuntimeError, OSError) as exc:
            print(f'firmware_qemu: {exc}', file=sys.stderr)
            return 2
        qemu = subprocess.Popen(
            [args.qemu, '-M', 'netduinoplus2', '-nographic', '-monitor', 'none',
             '-kernel', str(elf), '-serial', 'pty'],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, bufsize=1, preexec_fn=niceness_setter(args.nice),
        )
        if stop.is_set():  # a signal before QEMU existed
            qemu.send_signal(signal.SIGTERM)
        assert qemu.stdout is not None
        found: list[str] = []
        before: list[str] = []  # after the path: the first line on stdout is the path
        timer = threading.Timer(BOOT_TIMEOUT, lambda: found or qemu.kill())
        timer.start()
        for line in qemu.stdout:
            match = PTY_LINE.search(line)
            if match:
                found.append(match.group(1))
                break
            before.append(line)
        timer.cancel()
        if not found:
            code = qemu.wait()
            sys.stderr.writelines(before)
            print(f'firmware_qemu: QEMU named no pty (status {code})', file=sys.stderr)
            return 2
        held = hold_and_ping(found[0], ANSWER_TIMEOUT)
        if held is None:
            qemu.kill()
            qemu.wait()
            sys.stderr.writelines(before)
            print(f'firmware_qemu: no reply to PING on {found[0]} within {ANSWER_TIMEOUT} s',
                  file=sys.stderr)
            return 2
        device = found[0]
        if args.link:
            device = args.link
            point_link(args.link, found[0])  # a stale link of an earlier run is replaced
        print(device, flush=True)
        sys.stderr.writelines(before)
        nice = niceness(qemu.pid)
        log(f'{device} ({found[0]}): {elf.name} of {firmware}, power-up angles '
            f'{args.initial_angles_deg[0]:g} {args.initial_angles_deg[1]:g} deg, '
            f'STEP_TICK_HZ {args.step_tick_hz}, niceness {nice}'
            + ('' if nice == args.nice else f' (--nice {args.nice} not permitted)'))
        for line in qemu.stdout:  # until QEMU exits
            sys.stderr.write(line)
        code = qemu.wait()
        os.close(held)
        if args.link and os.path.islink(args.link) and os.readlink(args.link) == found[0]:
            os.unlink(args.link)
    log(f'QEMU exited with status {code}')
    return 0 if code == 0 or (stop.is_set() and code in (-signal.SIGINT, -signal.SIGTERM)) \
        else 1


if __name__ == '__main__':
    sys.exit(main())
