"""risley sim node (ROS 2 wrapper around risley_core)."""
