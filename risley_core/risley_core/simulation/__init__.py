"""
The closed loop in one process (`loop`): render, detect, track and move the stages without ROS.

For tests and for trying settings before the node graph.  The public names are imported from
here (``from risley_core.simulation import LoopSettings, simulate``).

May import `risley_core.optics`, `.imaging` and `.control`.
"""

from risley_core.simulation.loop import FrameRecord, LoopSettings, simulate

__all__ = ['LoopSettings', 'FrameRecord', 'simulate']
