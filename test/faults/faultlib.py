"""
Fault injectors for the fault-injection suite.

A stage controller on a pty whose replies can be made hostile, a man-in-the-middle serial relay
that damages bytes in either direction, and small process helpers.  Test code only; nothing here
is used by the product.
"""

from dataclasses import dataclass, field
import errno
import math
import os
import random
import select
import subprocess
import termios
import threading
import time
import tty

from risley_core.hardware import Device
from risley_core.hardware import protocol as p


def _raw_pty():
    master, slave = os.openpty()
    tty.setraw(slave, termios.TCSANOW)
    os.set_blocking(master, False)
    return master, slave


def _write_all(fd, data: bytes, deadline: float = 0.2) -> None:
    end = time.monotonic() + deadline
    while data and time.monotonic() < end:
        try:
            n = os.write(fd, data)
            data = data[n:]
        except BlockingIOError:
            time.sleep(0.0005)
        except OSError as exc:
            if exc.errno == errno.EIO:
                return
            raise


@dataclass
class Faults:
    """What a FakeDevice does to its replies (all off by default)."""

    silent: bool = False  # answer nothing
    delay: float = 0.0  # [s] each reply is written this late
    error_flags: int = 0  # ORed into every STATUS error byte
    seq_offset: int = 0  # added to every reply's SEQ
    positions: tuple[float, float] | None = None  # reported instead of the true positions
    velocities: tuple[float, float] | None = None
    identify: str = 'ok'  # "ok", "silent" (no answer), "status" (a STATUS), "version"
    damaged: frozenset = frozenset()  # request types answered as if they arrived damaged


class FakeDevice:
    """
    risley_core.hardware.device.Device on a pty, in a thread, with `faults` applied to its replies.

    `executed` lists the SETPOINTs the device took (to check that nothing damaged was executed);
    `requests` counts the frames of each type it answered; `trace` samples the stages (time,
    positions, velocities) about every millisecond.
    """

    def __init__(self, link: str, device_id: str = 'fake stage 0001', **device_args):
        self.link = link
        self.faults = Faults()
        self.device = Device(now=time.monotonic(), device_id=device_id, **device_args)
        self.executed: list[p.Setpoint] = []
        self.trace: list[tuple[float, float, float, float, float]] = []  # t, positions, velocities
        self.requests: dict[int, int] = {}
        self.lock = threading.Lock()
        original = self.device._setpoint

        def spy(sp, now):
            error = original(sp, now)
            if not error & (p.ErrorFlag.BAD_VALUE | p.ErrorFlag.NOT_ENABLED):
                self.executed.append(sp)
            return error

        self.device._setpoint = spy
        self._master, self._slave = _raw_pty()
        if os.path.lexists(link):
            os.unlink(link)
        os.symlink(os.ttyname(self._slave), link)
        self._queue: list[tuple[float, bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _reply(self, event, now) -> bytes:
        f = self.faults
        if isinstance(event, p.Frame):
            self.requests[event.type] = self.requests.get(event.type, 0) + 1
        identify = isinstance(event, p.Frame) and event.type == p.MessageType.IDENTIFY
        if identify and f.identify != 'ok':
            if f.identify == 'silent':
                return b''
            if f.identify == 'status':
                return p.encode_status(
                    self.device.status(event.seq, event.type, p.ErrorFlag.UNKNOWN_TYPE)
                )
            ident = self.device._identity(event.seq)
            return p.encode_identity(
                p.Identity(
                    ident.seq,
                    1,
                    ident.counts_per_turn,
                    ident.max_velocity,
                    ident.max_acceleration,
                    ident.device_id,
                )
            )
        if isinstance(event, p.Frame) and event.type in f.damaged:
            return p.encode_status(self.device.status(event.seq, 0, p.ErrorFlag.BAD_CRC))
        data = self.device._answer(event, now)
        frame = p.decode_frame(data)
        if frame.type != p.MessageType.STATUS:
            return p.encode_frame(frame.type, (frame.seq + f.seq_offset) & 0xFF, frame.payload)
        st = p.decode_status(frame)
        pos = f.positions if f.positions is not None else st.positions
        vel = f.velocities if f.velocities is not None else st.velocities
        st = p.Status(
            (st.seq + f.seq_offset) & 0xFF,
            st.error | f.error_flags,
            st.state,
            st.request,
            st.counts_per_turn,
            st.time,
            pos[0],
            vel[0],
            pos[1],
            vel[1],
        )
        return p.encode_status(st)

    def _run(self) -> None:
        parser = self.device.parser
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.001)
            now = time.monotonic()
            with self.lock:
                if ready:
                    try:
                        data = os.read(self._master, 4096)
                    except (BlockingIOError, OSError):
                        data = b''
                    for event in parser.feed(data):
                        if self.faults.silent:
                            continue
                        out = self._reply(event, now)
                        if out:
                            self._queue.append((now + self.faults.delay, out))
                self.device.step(now)
                a1, a2 = self.device.axes
                self.trace.append((now, a1.position, a2.position, a1.velocity, a2.velocity))
                del self.trace[:-50000]
                due = [q for q in self._queue if q[0] <= now]
                self._queue = [q for q in self._queue if q[0] > now]
            for _, out in due:
                _write_all(self._master, out)

    def close(self) -> None:
        """Unplug: the pty and the link go (once; later calls do nothing)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(2.0)
        if os.path.realpath(self.link) == os.ttyname(self._slave):
            os.unlink(self.link)
        for fd in (self._master, self._slave):
            os.close(fd)


@dataclass
class Damage:
    """What a Relay does to the bytes of one direction (all off by default)."""

    bit_error_rate: float = 0.0  # each bit flipped with this probability
    garbage_rate: float = 0.0  # per chunk: random bytes inserted before it
    fake_header_rate: float = 0.0  # per chunk: a SYNC + random header (+ bytes) inserted
    drop_rate: float = 0.0  # per chunk: the chunk is lost
    silent: bool = False  # nothing passes
    rng: random.Random = field(default_factory=lambda: random.Random(7))

    def apply(self, data: bytes) -> bytes:
        rng = self.rng
        if self.silent or (self.drop_rate and rng.random() < self.drop_rate):
            return b''
        out = bytearray(data)
        if self.bit_error_rate:
            bits = len(out) * 8
            # Geometric gaps between flipped bits: exact for any rate, cheap for small ones.
            i = int(math.log(1.0 - rng.random()) / math.log(1.0 - self.bit_error_rate))
            while i < bits:
                out[i // 8] ^= 1 << (i % 8)
                i += 1 + int(math.log(1.0 - rng.random()) / math.log(1.0 - self.bit_error_rate))
        prefix = b''
        if self.garbage_rate and rng.random() < self.garbage_rate:
            prefix += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
        if self.fake_header_rate and rng.random() < self.fake_header_rate:
            header = [
                rng.randrange(0, 80),
                rng.choice((0x81, 0x82, 0x05, rng.randrange(256))),
                rng.randrange(256),
            ]
            prefix += (
                p.SYNC
                + bytes(header)
                + bytes(rng.randrange(256) for _ in range(rng.randrange(0, 60)))
            )
        return prefix + bytes(out)


class Relay:
    """
    A man-in-the-middle on a serial line.

    The host opens `link` (a pty), the relay opens `device_path` and passes bytes both ways,
    damaged by `to_device` and `to_host`.  `from_device` and `from_host` keep the undamaged
    bytes, to tell what the far end really sent.
    """

    def __init__(self, link: str, device_path: str):
        self.link = link
        self.to_device, self.to_host = Damage(), Damage(rng=random.Random(11))
        self.from_device, self.from_host = bytearray(), bytearray()
        self._dev = os.open(device_path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self._dev, termios.TCSANOW)
        self._master, self._slave = _raw_pty()
        if os.path.lexists(link):
            os.unlink(link)
        os.symlink(os.ttyname(self._slave), link)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master, self._dev], [], [], 0.01)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except (BlockingIOError, OSError):
                    continue
                if fd == self._master:
                    self.from_host += data
                    _write_all(self._dev, self.to_device.apply(data))
                else:
                    self.from_device += data
                    _write_all(self._master, self.to_host.apply(data))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        if os.path.islink(self.link):
            os.unlink(self.link)
        for fd in (self._master, self._slave, self._dev):
            os.close(fd)


def frames_in(data: bytes, kind: int) -> list[p.Frame]:
    """Return the valid frames of type `kind` in a byte stream."""
    return [
        e for e in p.StreamParser().feed(bytes(data)) if isinstance(e, p.Frame) and e.type == kind
    ]


def rss_mb(pid: int) -> float:
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    raise ValueError(f'no VmRSS for {pid}')


class Output:
    """The lines a process writes (stdout and stderr merged), collected by a thread."""

    def __init__(self, proc: subprocess.Popen):
        self.lines: list[tuple[float, str]] = []
        self._thread = threading.Thread(target=self._pump, args=(proc,), daemon=True)
        self._thread.start()

    def _pump(self, proc) -> None:
        for line in proc.stdout:
            self.lines.append((time.monotonic(), line))

    def text(self) -> str:
        return ''.join(line for _, line in self.lines)

    def count(self, needle: str, since: float = 0.0) -> int:
        return sum(1 for t, line in self.lines if t >= since and needle in line)

    def wait_for(self, needle: str, timeout: float, since: float = 0.0) -> float | None:
        """Monotonic time of the first line with `needle` after `since`, or None."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for t, line in list(self.lines):
                if t >= since and needle in line:
                    return t
            time.sleep(0.01)
        return None


class InProcess:
    """Nodes in one process with a probe node on one executor, spun by the test."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '41')))
        self.probe = rclpy.create_node('fault_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.probe)
        self.nodes: list = []

    def add(self, cls, **params):
        """Add a node of `cls` with `params`; a sim renders in its timer (suite.IN_ONE_PROCESS)."""
        from rclpy.parameter import Parameter
        from suite import IN_ONE_PROCESS

        if cls.__name__ == 'SimNode':
            params = {**IN_ONE_PROCESS, **params}
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        node = cls(context=self.context, parameter_overrides=overrides)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, condition, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)
            if condition():
                return True
        return False

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def publisher(self, msg_type, topic: str, depth: int = 10):
        pub = self.probe.create_publisher(msg_type, topic, depth)
        assert self.spin_until(lambda: pub.get_subscription_count() > 0, 5.0), (
            f'no subscriber on {topic}'
        )
        return pub

    def collect(self, msg_type, topic: str, depth: int = 200) -> list:
        """(monotonic time, message) of every message on `topic` from now on."""
        got: list = []
        self.probe.create_subscription(
            msg_type, topic, lambda m: got.append((time.monotonic(), m)), depth
        )
        return got

    def now(self):
        return self.probe.get_clock().now()

    def close(self) -> None:
        for node in self.nodes:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
        self.executor.shutdown()
        for node in [*self.nodes, self.probe]:
            node.destroy_node()
        self.context.try_shutdown()
