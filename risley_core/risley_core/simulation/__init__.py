"""
The closed loop in one process (`loop`): render, detect, track and move the stages without ROS.

For tests and for trying settings before the node graph.

May import `risley_core.optics`, `.imaging` and `.control`.
"""
