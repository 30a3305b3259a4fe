"""Publishing /diagnostics without diagnostic_updater (not on PyPI)."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)


class Diagnostics:
    """One DiagnosticStatus per node, published on /diagnostics at `period` s."""

    def __init__(self, node: Node, hardware_id: str = "", period: float = 1.0):
        self._node = node
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._name = f"{node.get_name()}"
        self._hardware_id = hardware_id
        self.level, self.message, self.values = OK, "starting", {}
        self._timer = node.create_timer(period, self.publish)

    def set(self, level: bytes | int, message: str, **values) -> None:
        self.level = level
        self.message = message
        self.values.update({k: str(v) for k, v in values.items()})

    def publish(self) -> None:
        status = DiagnosticStatus(name=self._name, hardware_id=self._hardware_id,
                                  message=self.message)
        status.level = self.level if isinstance(self.level, bytes) else bytes([self.level])
        status.values = [KeyValue(key=k, value=v) for k, v in self.values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [status]
        self._pub.publish(msg)
