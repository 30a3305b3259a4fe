"""
Start-up and clean shutdown shared by the node executables (after demo_nodes_py).

SIGINT and SIGTERM only set a flag: the executor stops between callbacks, the node's
`close()` runs (the motor node stops its motors there) while the context is still
valid, then the node and the context are torn down.  rclpy's own handler would
invalidate the context under a running callback instead.

The executables enter through `entry_point`, which sets that flag's handlers before the
node's module (rclpy, numpy, OpenCV: a second or more) is imported, so a launch that
stops a node still starting ends it cleanly (status 0), not by an uncaught
KeyboardInterrupt (-2).  This module imports only the standard library at its top.
"""

from __future__ import annotations

from collections.abc import Callable
import gc
import importlib
from pathlib import Path
import signal
import sys
import threading


def _unreadable_parameter_file(args: list[str]) -> str | None:
    """
    Return why a --params-file of `args` cannot be used, or None.

    rcl would say it less clearly.
    """
    from risley_core.config import load_rcl_yaml
    import yaml

    for i, arg in enumerate(args[:-1]):
        if arg != '--params-file':
            continue
        path = args[i + 1]
        try:
            # Typed as rcl types it: PyYAML's own typing fails on values rcl reads
            # as strings (2024-13-01 is an impossible date to PyYAML).
            doc = load_rcl_yaml(Path(path).read_text())
        except OSError as exc:
            return f'parameter file {path}: {exc.strerror}'
        except UnicodeDecodeError as exc:
            return f'parameter file {path} is not UTF-8 text: {exc}'
        except yaml.YAMLError as exc:
            return f'parameter file {path} is not valid YAML: {exc}'.replace('\n', ' ')
        if not isinstance(doc, dict):
            return f'parameter file {path} must map node names to {{ros__parameters: ...}}'
    return None


def stop_on_signals(forward: Callable[[int], None] | None = None) -> threading.Event:
    """
    Return an Event that SIGINT and SIGTERM set from now on (each also passed to `forward`).

    After the first, further SIGINTs are ignored: Ctrl-C under `ros2 launch` reaches a process
    twice (from the terminal, to the whole process group, and from launch), and one arriving
    while Python finalizes, which restores the default handler, would end a clean exit with
    status -2.  SIGTERM keeps its handler, so launch's escalation still works.  The node
    executables, motor_emulator and firmware_qemu all stop through this.
    """
    stop = threading.Event()

    def on_stop(signum, frame):
        stop.set()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if forward is not None:
            forward(signum)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_stop)
    return stop


def entry_point(target: str) -> Callable[..., int]:
    """
    Return the `main(args=None)` of the node class `target` ('module:Class').

    The stop signals are caught before the module is imported; a stop that comes while it
    imports ends the process with status 0 before rclpy.init.
    """
    module_name, _, class_name = target.partition(':')

    def main(args=None) -> int:
        stop = stop_on_signals()
        make_node = getattr(importlib.import_module(module_name), class_name)
        if stop.is_set():
            print(f'[INFO] {class_name}: stopped while starting', file=sys.stderr)
            return 0
        return run(make_node, args, stop)

    return main


EXECUTOR_ENV = 'RISLEY_EXECUTOR'
EXECUTORS = ('events', 'single')


def executor_choice() -> str:
    """Return RISLEY_EXECUTOR's value, `events` when unset (ValueError if unknown)."""
    import os

    choice = os.environ.get(EXECUTOR_ENV, 'events')
    if choice not in EXECUTORS:
        raise ValueError(f'{EXECUTOR_ENV}={choice!r} is not allowed: must be events or single')
    return choice


def make_executor(single, context=None):
    """
    Return the executor a node spins in: rclpy's EventsExecutor, or `single` (one thread).

    The EventsExecutor (rclpy.experimental, in Jazzy since rclpy 7.1.4) waits in C++ instead
    of rebuilding the wait set in Python at every wake: the motor node's 200 Hz cycle took 16 %
    of a core with it against 36 % (docs/results.md).  RISLEY_EXECUTOR=single chooses the
    SingleThreadedExecutor; an rclpy without the EventsExecutor gets it too.  `context`: the
    context to spin in (None: rclpy's default).
    """
    if executor_choice() == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return single(context=context)
        return EventsExecutor(context=context)
    return single(context=context)


def run(
    make_node: Callable[[], object], args=None, stop: threading.Event | None = None
) -> int:
    """
    Call rclpy.init, build the node, spin until Ctrl-C or SIGTERM, tear down.

    A ParameterError at construction, a parameter file that cannot be read and
    arguments rcl refuses are fatal start-up errors: one [FATAL] line saying what is
    wrong (for a parameter its name and what is allowed) and exit status 2.  `stop`:
    an Event the signals already set (`entry_point`), else the handlers are set here.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from risley_core.config import ParameterError
    from risley_ros.params import set_startup_arguments

    stop = stop_on_signals() if stop is None else stop
    args = sys.argv if args is None else args
    problem = _unreadable_parameter_file(args)
    try:
        executor_choice()
    except ValueError as exc:
        problem = problem or str(exc)
    if problem:
        print(f'[FATAL] {problem}', file=sys.stderr)
        return 2
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's own reason, without a traceback
        print(f'[FATAL] cannot start: {exc}', file=sys.stderr)
        return 2
    set_startup_arguments(args)
    node = None
    try:
        try:
            node = make_node()
        except ParameterError as exc:
            print(f'[FATAL] {exc}', file=sys.stderr)
            return 2
        # What start-up made (modules, the node, its models: some 45 000 objects) lives as
        # long as the process: out of the collector's reach, a full collection scans only what
        # came since (a pause of 37-197 ms in the 200 Hz loop before, measured in
        # docs/results.md, "The loop at the camera's speed").
        gc.freeze()
        # One thread: rclpy's MultiThreadedExecutor spun at more than a core in the
        # tracker; the nodes keep callbacks short and do heavy work in their own threads.
        executor = make_executor(SingleThreadedExecutor)
        executor.add_node(node)
        try:
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            executor.shutdown()
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
