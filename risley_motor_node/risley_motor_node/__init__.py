"""risley motor node (ROS 2 wrapper around risley_core)."""

from risley_ros.node_main import entry_point

# The executable's entry: it catches SIGINT and SIGTERM before the node's module is imported.
main = entry_point('risley_motor_node.motor_node:MotorNode')
