"""Start-up and clean shutdown shared by the node executables (after demo_nodes_py)."""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

from risley_core.params import ParameterError


def run(make_node: Callable[[], object], args=None, threads: int = 1) -> int:
    """rclpy.init, build the node, spin until Ctrl-C or shutdown, tear down.

    A ParameterError at construction is a fatal start-up error: it is printed with
    the parameter's name and allowed range and the process exits with status 2."""
    rclpy.init(args=sys.argv if args is None else args)
    node = None
    try:
        try:
            node = make_node()
        except ParameterError as exc:
            print(f"[FATAL] {exc}", file=sys.stderr)
            return 2
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        executor.add_node(node)
        try:
            executor.spin()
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
