"""risley motor node (ROS 2 wrapper around risley_core)."""
