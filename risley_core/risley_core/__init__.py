"""
risley_core: the ROS-free optics of a Risley-prism imaging tracker.

Implements Li et al., "Risley-prism-based tracking model for fast locating a target
using imaging feedback", Opt. Express 28 (2020): the forward trace by vector Snell
refraction (`trace`), the image-based inverse ray trace (`trace.locate`), the
inverse solutions (`solve`) and reachability (`reach.Annulus`).  Frames and angle
conventions are defined once, in `risley_core.optics.geometry`.
"""

from risley_core.optics import (
    Annulus,
    Camera,
    GeometryError,
    locate,
    PrismPair,
    RayTrace,
    Reach,
    Solution,
    Solver,
    System,
    trace,
    TraceStatus,
)

__all__ = [
    'Camera',
    'GeometryError',
    'PrismPair',
    'System',
    'Annulus',
    'Reach',
    'Solution',
    'Solver',
    'RayTrace',
    'TraceStatus',
    'locate',
    'trace',
]
__version__ = '0.1.0'
