"""
motor_emulator: the prism-stage controller on a pseudo-terminal, for tests and demos.

Runs `risley_core.hardware.device.Device` (the firmware model, the same `Axis` law as the
simulator) at about 1 kHz behind a pty in raw mode.  The first line on stdout is the
device path to open (a symlink, stable across replugs); events go to stderr.

SIGUSR1 unplugs the device: the pty is closed (a host that has it open sees EIO / no
data), the symlink is removed, and after --unplug-seconds a new pty appears behind
the same symlink.  The controller state (positions) survives, as when a USB-serial
cable is pulled from a powered controller.  SIGINT / SIGTERM exit cleanly (status 0).
Its IDENTITY carries `--device-id` (default: derived from the link path, so an
emulator restarted on the same link is the same unit and another link another one).
Events go to stderr with the monotonic time, among them when the watchdog trips and
when the stages have come to rest after it.  Needs no ROS.

    motor_emulator --link /tmp/risley-motor --counts-per-turn 65536
"""

from __future__ import annotations

import argparse
import errno
import hashlib
import math
import os
import select
import signal
import sys
import termios
import time
import tty

from risley_core.hardware import DEFAULT_COUNTS_PER_TURN, Device
from risley_ros.node_main import stop_on_signals

TICK = 0.001  # [s] device step period


def point_link(link: str, target: str) -> None:
    """Make the symlink `link` point at `target`, atomically (a host never sees it missing)."""
    tmp = f'{link}.{os.getpid()}.tmp'
    if os.path.lexists(tmp):
        os.unlink(tmp)
    os.symlink(target, tmp)
    os.replace(tmp, link)


class PtyPort:
    """A pty whose slave is reachable through a symlink at `link`."""

    def __init__(self, link: str):
        self.link = link
        self.master: int | None = None
        self.slave: int | None = None
        self.name = ''

    def open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave, termios.TCSANOW)
        os.set_blocking(master, False)
        self.master, self.slave = master, slave  # keep the slave open: no EIO on master reads
        self.name = os.ttyname(slave)
        point_link(self.link, self.name)

    def close(self) -> None:
        if os.path.islink(self.link):
            os.unlink(self.link)
        for fd in (self.master, self.slave):
            if fd is not None:
                os.close(fd)
        self.master = self.slave = None

    def read(self) -> bytes:
        assert self.master is not None
        try:
            return os.read(self.master, 4096)
        except BlockingIOError:
            return b''
        except OSError as exc:
            if exc.errno == errno.EIO:
                return b''
            raise

    def write(self, data: bytes) -> int:
        """Write what fits; a host that does not read loses replies (UART overrun)."""
        assert self.master is not None
        try:
            return os.write(self.master, data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError as exc:
            if exc.errno == errno.EIO:
                return 0
            raise


def log(message: str) -> None:
    print(f'[motor_emulator] [{time.monotonic():.4f}] {message}', file=sys.stderr, flush=True)


class EventLog:
    """Logs the watchdog tripping and the stages coming to rest after it."""

    def __init__(self, device: Device):
        self.device = device
        self.tripped = False
        self.resting = True

    def check(self) -> None:
        d = self.device
        if d.watchdog_tripped and not self.tripped:
            log(
                'watchdog tripped: no setpoint for '
                f'{d.watchdog_timeout:g} s, decelerating the stages'
            )
            self.resting = False
        self.tripped = d.watchdog_tripped
        at_rest = all(a.velocity == 0.0 for a in d.axes)
        if at_rest and not self.resting and not d.tracking:
            log('stages at rest')
        self.resting = at_rest


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of motor_emulator (docs/nodes/motor.md lists its flags)."""
    ap = argparse.ArgumentParser(prog='motor_emulator', description=__doc__.split('\n\n')[0])
    ap.add_argument(
        '--link',
        default=f'/tmp/risley-motor-{os.getpid()}',
        help='symlink to create, pointing at the pty slave (default %(default)s)',
    )
    ap.add_argument(
        '--counts-per-turn',
        type=int,
        default=DEFAULT_COUNTS_PER_TURN,
        help='encoder counts per turn (default %(default)s)',
    )
    ap.add_argument(
        '--max-velocity-deg',
        type=float,
        default=150.0,
        help='hardware velocity limit [deg/s] (default %(default)s)',
    )
    ap.add_argument(
        '--max-acceleration-deg',
        type=float,
        default=3000.0,
        help='hardware acceleration limit [deg/s^2] (default %(default)s)',
    )
    ap.add_argument(
        '--watchdog-timeout',
        type=float,
        default=0.2,
        help='watchdog timeout until CONFIGURE sets one [s] (default %(default)s)',
    )
    ap.add_argument(
        '--unplug-seconds',
        type=float,
        default=1.0,
        help='how long SIGUSR1 keeps the device unplugged [s] (default %(default)s)',
    )
    ap.add_argument(
        '--initial-angles-deg',
        type=float,
        nargs=2,
        default=(0.0, 0.0),
        metavar=('A1', 'A2'),
        help='prism angles at power-on [deg] (default 0 0)',
    )
    ap.add_argument(
        '--device-id',
        default=None,
        help="device_id of the IDENTITY reply (default: 'risley-emulator' and a hash of --link)",
    )
    ap.add_argument(
        '--duration',
        type=float,
        default=0.0,
        help='exit after this many seconds; 0 runs until SIGINT/SIGTERM',
    )
    return ap


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = build_parser()
    args = ap.parse_args(argv)
    checks = [
        ('--counts-per-turn', args.counts_per_turn, 1 <= args.counts_per_turn < 2**32),
        ('--max-velocity-deg', args.max_velocity_deg, args.max_velocity_deg > 0),
        ('--max-acceleration-deg', args.max_acceleration_deg, args.max_acceleration_deg > 0),
        ('--watchdog-timeout', args.watchdog_timeout, args.watchdog_timeout > 0),
        ('--unplug-seconds', args.unplug_seconds, args.unplug_seconds >= 0),
        ('--duration', args.duration, args.duration >= 0),
    ]
    for name, value, ok in checks:
        if not (ok and math.isfinite(value)):
            ap.error(f'{name} = {value} is out of range')
    if args.device_id is None:
        digest = hashlib.sha256(os.path.abspath(args.link).encode()).hexdigest()[:8]
        args.device_id = f'risley-emulator {digest}'
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    flags = {'unplug': False}

    def on_unplug(signum, frame):
        flags['unplug'] = True

    stop = stop_on_signals()
    signal.signal(signal.SIGUSR1, on_unplug)

    start = time.monotonic()
    try:
        device = Device(
            math.radians(args.max_velocity_deg),
            math.radians(args.max_acceleration_deg),
            args.counts_per_turn,
            args.watchdog_timeout,
            now=start,
            positions=tuple(math.radians(a) for a in args.initial_angles_deg),
            device_id=args.device_id,
        )
    except ValueError as exc:
        print(f'motor_emulator: {exc}', file=sys.stderr)
        return 2
    events = EventLog(device)
    port = PtyPort(args.link)
    port.open_pty()
    print(args.link, flush=True)
    log(f'{args.link} -> {port.name}, device_id {args.device_id!r}')
    next_tick = start + TICK
    try:
        while not stop.is_set():
            now = time.monotonic()
            if args.duration and now - start >= args.duration:
                break
            if flags['unplug']:
                flags['unplug'] = False
                port.close()
                log(f'unplugged for {args.unplug_seconds:g} s')
                until = now + args.unplug_seconds
                while not stop.is_set() and time.monotonic() < until:
                    time.sleep(min(0.01, max(0.0, until - time.monotonic())))
                    device.step(time.monotonic())
                if stop.is_set():
                    break
                port.open_pty()
                device.parser.reset()
                log(f'replugged: {args.link} -> {port.name}')
                continue
            assert port.master is not None
            ready, _, _ = select.select([port.master], [], [], max(0.0, next_tick - now))
            now = time.monotonic()
            if ready:
                data = port.read()
                if data:
                    replies = device.receive(data, now)
                    if replies:
                        port.write(replies)
            if now >= next_tick:
                device.step(now)
                events.check()
                next_tick += TICK
                if next_tick < now:  # fell behind: skip, do not catch up in a burst
                    next_tick = now + TICK
    finally:
        port.close()
    log('stopped')
    return 0


if __name__ == '__main__':
    sys.exit(main())
