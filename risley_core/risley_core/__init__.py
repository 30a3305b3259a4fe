"""
risley_core: the ROS-free optics of a Risley-prism imaging tracker.

Implements Li et al., "Risley-prism-based tracking model for fast locating a target
using imaging feedback", Opt. Express 28 (2020): the forward trace by vector Snell
refraction (`trace`), the image-based inverse ray trace (`trace.locate`), the
inverse solutions (`solve`) and reachability (`reach.Annulus`).  Frames and angle
conventions are defined once, in `risley_core.optics.geometry`.
"""

from risley_core.optics.geometry import Camera, GeometryError, PrismPair, System
from risley_core.optics.reach import Annulus
from risley_core.optics.solve import Solution, Solver
from risley_core.optics.trace import locate, RayTrace, trace

__all__ = [
    'Camera',
    'GeometryError',
    'PrismPair',
    'System',
    'Annulus',
    'Solution',
    'Solver',
    'RayTrace',
    'locate',
    'trace',
]
__version__ = '0.1.0'
