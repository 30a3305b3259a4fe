"""
`risley launch GRAPH`: start a node graph as separate processes and stop it cleanly.

The graphs are those `risley_bringup.graphs` describes, which the launch files of
risley_bringup/launch start on a Jazzy install (ROS 2 from PyPI wheels has no `ros2 launch`;
docs/running.md).  Every child gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the parameter
files in order (those given, else the graph's own of config/), and its output prefixed with its
name.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from risley_bringup.graphs import (
    emulator_angles,
    EMULATOR_DEVICE,
    GRAPHS,
    GraphSpec,
    NodeSpec,
    parameter_files,
)
from risley_core.config import default_config_path
from risley_tools.arguments import number, ros_namespace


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


def node_command(node: NodeSpec, files: Sequence[str], parameters: Sequence[str] = (),
                 namespace: str | None = None, device: str | None = None) -> list[str]:
    """
    Return the command line that starts `node` of a graph, as `ros2 run` with ROS arguments.

    Its name, `namespace`, the parameter `files` in order, `parameters` (NAME:=VALUE, for every
    node) and then its own overrides (EMULATOR_DEVICE: `device`), its remaps.
    """
    cmd = [executable(node.package, node.executable), '--ros-args', '-r', f'__node:={node.name}']
    if namespace:  # the nodes' topics are relative: the namespace moves them
        cmd += ['-r', f'__ns:={namespace}']
    for f in files:
        cmd += ['--params-file', str(f)]
    for p in parameters:
        cmd += ['-p', p]
    for key, value in node.overrides.items():
        cmd += ['-p', f'{key}:={_ros_value(device if value is EMULATOR_DEVICE else value)}']
    for source, target in node.remaps:
        cmd += ['-r', f'{source}:={target}']
    return cmd


def emulator_command(spec: GraphSpec, files: Sequence[str], namespace: str = '') -> list[str]:
    """Return the command line of `spec`'s emulator: it prints its device, then serves it."""
    emulator = spec.emulator
    assert emulator is not None
    cmd = [executable(emulator.package, emulator.executable)]
    angles = emulator_angles(spec, files, namespace)
    if angles is not None:  # the stages power on where the files have the sim's start
        cmd += ['--initial-angles-deg', *(str(float(a)) for a in angles)]
    return cmd


def _ros_value(value) -> str:
    """Return `value` as a `-p NAME:=VALUE` gives it (YAML, as rcl reads it)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return str(value)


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
        params_files: Sequence[str] = (),
        parameters: list[str] | None = None,
        echo: bool = True,
        log_dir: str | None = None,
        namespace: str | None = None,
        files: Mapping[str, Sequence[str]] | None = None,
    ):
        if graph not in GRAPHS:
            raise ValueError(f'unknown graph {graph!r}; choose one of {", ".join(GRAPHS)}')
        spec = GRAPHS[graph]
        # `params_files`: the graph's `params_file`; `files`: any of its file arguments.
        given = {'params_file': list(params_files), **(files or {})}
        unknown = set(given) - {f.name for f in spec.files} - {'params_file'}
        if unknown:
            raise ValueError(f'the {graph} graph takes no ' + ', '.join(
                f'{n} (--{n.replace("_", "-")})' for n in sorted(unknown)))
        self.files = parameter_files(spec, default_config_path().parent, given)
        for f in self.files:
            if not Path(f).is_file():
                raise FileNotFoundError(f'parameter file {f} does not exist')
        self.children: list[Child] = []
        self.echo = echo
        self.log_dir = Path(log_dir) if log_dir else None
        self._stopping = False
        env = ros_env()
        device = None
        try:
            if spec.emulator is not None:
                device = self._start_emulator(spec, env, namespace or '')
            for node in spec.nodes:
                cmd = node_command(node, self.files, parameters or [], namespace, device)
                self._spawn(node.executable, cmd, env)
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

    def _start_emulator(self, spec: GraphSpec, env: dict, namespace: str) -> str:
        """Start the graph's emulator; return the device path it prints."""
        assert spec.emulator is not None
        cmd = emulator_command(spec, self.files, namespace)
        child = self._spawn(spec.emulator.executable, cmd, env)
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


def _signal(process: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(process.pid, sig)
    except ProcessLookupError:
        pass


def main(args) -> int:
    try:
        files = {name: getattr(args, name) for name in FILE_ARGUMENTS if getattr(args, name)}
        graph = Graph(args.graph, parameters=args.param, namespace=args.namespace, files=files)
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


HELP = 'start a node graph (sim, sim-motor, sim-firmware, hardware)'
# Every graph's parameter-file arguments, each once: --params-file, ...
FILE_ARGUMENTS = {f.name: f for graph in GRAPHS.values() for f in graph.files}
DESCRIPTION = __doc__ + '\nGraphs:\n' + ''.join(
    f'  {name:<10} {graph.summary}\n' for name, graph in GRAPHS.items())
RAW_DESCRIPTION = True  # its list of graphs


def add_arguments(p) -> None:
    """Add the flags of `risley launch` to the parser `p`."""
    p.add_argument('graph', choices=sorted(GRAPHS))
    for name, argument in FILE_ARGUMENTS.items():
        p.add_argument(
            '--' + name.replace('_', '-'),
            action='append',
            default=[],
            metavar='FILE',
            help=f'{argument.description} (default: config/{argument.default}); repeat to overlay',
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
