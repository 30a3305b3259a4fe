"""
A node of a tool's own, in a context of its own, spun by one executor in a daemon thread.

The experiment's listener, the calibration's driver and the soak's monitor each listen to (or
drive) the graph from the tool's process this way: subclass, create the subscriptions on
`self.node`, then `start()`; `close()` stops the thread and tears the rest down.
"""

from __future__ import annotations

import threading

__all__ = ['BackgroundNode']


class BackgroundNode:
    """
    `node` in a fresh context; `start()` spins it in a thread until `close()`.

    `events`: spin in the EventsExecutor as the nodes do (RISLEY_EXECUTOR), which waits in
    C++; the SingleThreadedExecutor rebuilt its wait set in Python at every message (about
    20 % of a core for the soak's monitor).  False for a node with a recorder: rclpy's
    EventsExecutor (7.1) fails with "SystemError: null argument to internal routine" on a
    subscription whose callback takes the MessageInfo, which holds the reception time the
    bag is stamped with.
    """

    def __init__(self, name: str, events: bool = True):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from risley_ros.node_main import make_executor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = (make_executor(SingleThreadedExecutor, context=self.context) if events
                         else SingleThreadedExecutor(context=self.context))
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def start(self) -> None:
        """Spin the node from now on (its callbacks run in the thread)."""
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def stop_spinning(self) -> None:
        """Stop the thread (no callback runs after this returns, within 2 s)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def close(self) -> None:
        """Stop spinning, then shut the executor, node and context down."""
        self.stop_spinning()
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()
