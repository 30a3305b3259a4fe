"""risley sim node (ROS 2 wrapper around risley_core)."""

from risley_ros.node_main import entry_point

# The executable's entry: it catches SIGINT and SIGTERM before the node's module is imported.
main = entry_point('risley_sim_node.sim_node:SimNode')
# A ros2_control controller's documented part on simulated stages (controller_standin.py).
controller_standin = entry_point('risley_sim_node.controller_standin:ControllerStandIn')
