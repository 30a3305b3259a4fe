"""risley tracker node (ROS 2 wrapper around risley_core)."""
