"""
The optics of the paper, Sec. 2-3: geometry, refraction, traces and inverse solutions.

Frames and geometry (`geometry`), lens distortion (`distortion`), vector Snell refraction
(`snell`), the forward trace and the image-based inverse trace (`trace`), the inverse
solutions (`solve`: the interface; `methods`: the paper's methods on the pair as designed;
`reach`: the annulus, the true region near its edges and the status; `numerics`: the secant,
Newton and the closest-pointing search).

The public names are imported from here (``from risley_core.optics import Solver, trace``);
the kernels the modules share (`trace.trace_components`, `snell.ARRAY`, `numerics`, `methods`,
`reach.true_region`, ...) from their modules.  Inside risley_core, modules import from the
defining module.

The bottom layer: imports no other part of risley_core (numpy only).
"""

from risley_core.optics.distortion import (
    distort,
    distortion_jacobian,
    DISTORTION_MODELS,
    undistort,
)
from risley_core.optics.geometry import (
    Camera,
    CameraPose,
    GeometryError,
    max_wedge_angle,
    perturbed,
    perturbed_from_parameters,
    PrismPair,
    System,
)
from risley_core.optics.numerics import wrap_to_pi
from risley_core.optics.reach import Annulus, Reach
from risley_core.optics.snell import refract
from risley_core.optics.solve import (
    BatchSolution,
    choose_solution,
    METHODS,
    nearest_equivalent,
    Solution,
    Solver,
)
from risley_core.optics.trace import (
    BatchTrace,
    boresight,
    camera_ray,
    image_ray,
    locate,
    locate_batch,
    pixel_ray,
    posed_ray,
    project,
    RayTrace,
    trace,
    trace_batch,
    TraceStatus,
)

__all__ = [
    # geometry
    'Camera',
    'CameraPose',
    'GeometryError',
    'PrismPair',
    'System',
    'max_wedge_angle',
    'perturbed',
    'perturbed_from_parameters',
    # distortion
    'DISTORTION_MODELS',
    'distort',
    'undistort',
    'distortion_jacobian',
    # refraction and traces
    'refract',
    'TraceStatus',
    'RayTrace',
    'BatchTrace',
    'trace',
    'trace_batch',
    'pixel_ray',
    'image_ray',
    'posed_ray',
    'camera_ray',
    'boresight',
    'locate',
    'locate_batch',
    'project',
    # inverse solutions and reach
    'METHODS',
    'Solver',
    'Solution',
    'BatchSolution',
    'Reach',
    'Annulus',
    'choose_solution',
    'nearest_equivalent',
    'wrap_to_pi',
]
