"""ROS glue shared by the risley nodes; the optics live in risley_core."""
