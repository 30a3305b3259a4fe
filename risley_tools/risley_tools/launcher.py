"""
`risley launch GRAPH`: start a node graph as separate processes and stop it cleanly.

ROS 2 from PyPI wheels has no `ros2 launch`; on a Jazzy install the launch files in
risley_bringup/launch do the same (docs/running.md).  Every child gets
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the parameter files in order, and its output prefixed
with its name.

Graphs:
  sim        sim (camera + motors simulated) + tracker
  sim-alone  the sim alone, for a tool that commands the prisms itself (calibrate)
  sim-motor  motor emulator on a pty + motor node + sim (rendering only) + tracker
  hardware   camera + motor + tracker
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from risley_core.config.files import default_config_path
from risley_tools.arguments import number, ros_namespace

GRAPHS = {
    'sim': [('risley_sim_node', 'sim_node', []), ('risley_tracker_node', 'tracker_node', [])],
    'sim-alone': [('risley_sim_node', 'sim_node', [])],
    'sim-motor': [
        ('risley_motor_node', 'motor_node', ['-p', 'serial.port:={port}']),
        ('risley_sim_node', 'sim_node', ['-p', 'sim.simulate_motors:=false']),
        ('risley_tracker_node', 'tracker_node', []),
    ],
    'hardware': [
        ('risley_camera_node', 'camera_node', []),
        ('risley_motor_node', 'motor_node', []),
        ('risley_tracker_node', 'tracker_node', []),
    ],
}


def executable(package: str, name: str) -> str:
    """Find a node executable as `ros2 run` does: <prefix>/lib/<package>/<name>."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise FileNotFoundError(
            f'package {package} is not built or not sourced (. ./env.sh)'
        ) from None
    path = Path(prefix) / 'lib' / package / name
    if not path.is_file():
        raise FileNotFoundError(f'{path} does not exist: rebuild with scripts/setup.sh')
    return str(path)


def ros_env(extra: dict | None = None) -> dict:
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # never leave loopback
    if 'FASTRTPS_DEFAULT_PROFILES_FILE' not in env:  # a profile the user set wins
        transport = default_config_path().parent / 'fastdds.xml'
        if transport.is_file():  # shared memory for camera frames, UDP on loopback
            env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(transport)
    env.setdefault('PYTHONUNBUFFERED', '1')
    env.update(extra or {})
    return env


@dataclass
class Child:
    name: str
    process: subprocess.Popen
    lines: list[str] = field(default_factory=list)


class Graph:
    """A running graph; use as a context manager or call `stop()`."""

    def __init__(
        self,
        graph: str,
        params_files: list[str],
        parameters: list[str] | None = None,
        echo: bool = True,
        log_dir: str | None = None,
        namespace: str | None = None,
    ):
        if graph not in GRAPHS:
            raise ValueError(f'unknown graph {graph!r}; choose one of {", ".join(GRAPHS)}')
        for f in params_files:
            if not Path(f).is_file():
                raise FileNotFoundError(f'parameter file {f} does not exist')
        self.children: list[Child] = []
        self.echo = echo
        self.log_dir = Path(log_dir) if log_dir else None
        self._stopping = False
        env = ros_env()
        port = None
        try:
            if graph == 'sim-motor':
                # The emulated stages power on where the parameter files put the sim's.
                angles = None
                for f in params_files:
                    angles = _first_section(f).get('motor', {}).get('initial_angles_deg', angles)
                port = self._start_emulator(env, angles)
            for package, name, args in GRAPHS[graph]:
                cmd = [executable(package, name), '--ros-args']
                if namespace:  # the nodes' topics are relative: the namespace moves them
                    cmd += ['-r', f'__ns:={namespace}']
                for f in params_files:
                    cmd += ['--params-file', str(f)]
                for p in parameters or []:
                    cmd += ['-p', p]
                cmd += [a.format(port=port) for a in args]
                self._spawn(name, cmd, env)
        except BaseException:
            self.stop()
            raise

    def _spawn(self, name: str, cmd: list[str], env: dict) -> Child:
        process = subprocess.Popen(
            cmd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        child = Child(name, process)
        self.children.append(child)
        threading.Thread(target=self._pump, args=(child,), daemon=True).start()
        return child

    def _start_emulator(self, env: dict, initial_angles_deg) -> str:
        cmd = [executable('risley_motor_node', 'motor_emulator')]
        if initial_angles_deg is not None:
            cmd += ['--initial-angles-deg', *(str(float(a)) for a in initial_angles_deg)]
        child = self._spawn('motor_emulator', cmd, env)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            if child.lines:
                return child.lines[0].strip()
            if child.process.poll() is not None:
                break
            time.sleep(0.02)
        raise RuntimeError('the motor emulator did not print its device path')

    def _pump(self, child: Child) -> None:
        log = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log = open(self.log_dir / f'{child.name}.log', 'w')
        assert child.process.stdout is not None
        for line in child.process.stdout:
            child.lines.append(line)
            if log:
                log.write(line)
                log.flush()
            if self.echo:
                sys.stdout.write(f'[{child.name}] {line}')
                sys.stdout.flush()
        if log:
            log.close()

    def failed(self) -> list[Child]:
        """Return the children that exited on their own (before stop)."""
        return [c for c in self.children if c.process.poll() is not None]

    def stop(self, timeout: float = 8.0) -> dict[str, int]:
        """
        Stop the children, last started first, each before the next: SIGINT, then SIGTERM, SIGKILL.

        Each before the next, so that the motor node disables the motors before its emulator goes.
        """
        self._stopping = True
        for c in reversed(self.children):
            for sig, wait in (
                (signal.SIGINT, timeout),
                (signal.SIGTERM, 2.0),
                (signal.SIGKILL, 2.0),
            ):
                if c.process.poll() is not None:
                    break
                _signal(c.process, sig)
                try:
                    c.process.wait(wait)
                except subprocess.TimeoutExpired:
                    continue
        return {c.name: c.process.wait() for c in self.children}

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _first_section(path: str) -> dict:
    """Return the nested ros__parameters of a file's `/**` section ({} if none)."""
    from risley_core.config.rcl_yaml import load_rcl_yaml
    import yaml

    try:
        doc = load_rcl_yaml(Path(path).read_text()) or {}
        return doc.get('/**', {}).get('ros__parameters', {}) or {}
    except (OSError, ValueError, yaml.YAMLError, AttributeError):
        return {}


def _signal(process: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(process.pid, sig)
    except ProcessLookupError:
        pass


def main(args) -> int:
    try:
        graph = Graph(args.graph, args.params_file, args.param, namespace=args.namespace)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f'risley launch: {exc}', file=sys.stderr)
        return 2
    stop = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    start = time.monotonic()
    try:
        while not stop.is_set():
            if args.duration is not None and time.monotonic() - start >= args.duration:
                break
            dead = graph.failed()
            if dead:
                print(
                    f'risley launch: {dead[0].name} exited with status '
                    f'{dead[0].process.returncode}; stopping the graph',
                    file=sys.stderr,
                )
                graph.stop()
                return 1
            stop.wait(0.1)
    finally:
        signal.signal(signal.SIGINT, previous)
        codes = graph.stop()
    bad = {n: c for n, c in codes.items() if c not in (0, -signal.SIGINT, 130)}
    if bad:
        print(f'risley launch: unclean exits: {bad}', file=sys.stderr)
    return 0


HELP = 'start a node graph (sim, sim-motor, hardware)'
DESCRIPTION = __doc__
RAW_DESCRIPTION = True  # its list of graphs


def add_arguments(p) -> None:
    """Add the flags of `risley launch` to the parser `p`."""
    p.add_argument('graph', choices=sorted(GRAPHS))
    p.add_argument(
        '--params-file',
        action='append',
        required=True,
        metavar='FILE',
        help='ROS 2 parameter file; repeat to overlay',
    )
    p.add_argument(
        '-p',
        '--param',
        action='append',
        default=[],
        metavar='NAME:=VALUE',
        help='parameter for every node, as with --ros-args -p',
    )
    p.add_argument(
        '--namespace',
        type=ros_namespace,
        default=None,
        metavar='NS',
        help='run every node in this namespace (their topics move with it), e.g. /bench2',
    )
    p.add_argument(
        '--duration',
        type=number(1e-3, 1e9, 's'),
        default=None,
        metavar='SECONDS',
        help='stop after this long (default: until Ctrl-C)',
    )
