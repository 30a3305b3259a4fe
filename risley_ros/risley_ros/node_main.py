"""Start-up and clean shutdown shared by the node executables (after demo_nodes_py).

SIGINT and SIGTERM only set a flag: the executor stops between callbacks, the node's
`close()` runs (the motor node stops its motors there) while the context is still
valid, then the node and the context are torn down.  rclpy's own handler would
invalidate the context under a running callback instead.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from risley_core.params import ParameterError


def run(make_node: Callable[[], object], args=None) -> int:
    """rclpy.init, build the node, spin until Ctrl-C or SIGTERM, tear down.

    A ParameterError at construction is a fatal start-up error: it is printed with
    the parameter's name and allowed range and the process exits with status 2."""
    rclpy.init(args=sys.argv if args is None else args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    try:
        try:
            node = make_node()
        except ParameterError as exc:
            print(f"[FATAL] {exc}", file=sys.stderr)
            return 2
        # One thread: rclpy's MultiThreadedExecutor spun at more than a core in the
        # tracker; the nodes keep callbacks short and do heavy work in their own threads.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            executor.shutdown()
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
