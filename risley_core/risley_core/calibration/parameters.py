"""
The calibrated parameters: one table, and the parameter vector of a `System`.

Each row of `PARAMETER_TABLE` is one `Parameter`: its name (the vector's entry, also the
calibrated file's comment), SI unit, display factor and unit, short name (the correlation
tables' heads), scale (the Jacobian columns are scaled by it: the prior sigma where there is
one, else a typical size), central-difference step, and default prior sigma (None: free).
The vector of a bench is in the table's order (`PARAMETERS`); code looks an entry up by
name (`INDEX`), never by position.  The lens coefficients the fit never frees are a second,
smaller table (`LENS_TABLE`: `identify` measures what the images tell of them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
import math

import numpy as np
from risley_core.optics.geometry import CameraPose, System

__all__ = [
    'Parameter',
    'PARAMETER_TABLE',
    'PARAMETERS',
    'INDEX',
    'parameter',
    'DEFAULT_PRIORS',
    'POSE_PARAMETERS',
    'DEFAULT_FREE_POSE',
    'CAMERA_FILE_FREE_POSE',
    'INTRINSICS',
    'LENS_TABLE',
    'DISTORTION_NAMES',
    'parameter_vector',
    'system_from_vector',
    'offsets_from_vector',
]


@dataclass(frozen=True)
class Parameter:
    """
    One calibrated quantity: how it is named, shown, scaled, differentiated and held.

    `unit` is the SI unit of its vector entry ('' dimensionless); `display` (factor, unit)
    what a report multiplies it by and the unit it then prints; `short` its column head;
    `scale` [unit] its typical size (the Jacobian's column scaling); `step` [unit] the
    central-difference step of its Jacobian column; `prior` [unit] its default prior sigma,
    None for one the images determine (no prior).
    """

    name: str
    unit: str
    display: tuple[float, str]
    short: str
    scale: float
    step: float
    prior: float | None = None


_DEG = (180 / math.pi, 'deg')
_MM = (1e3, 'mm')
_PX = (1.0, 'px')

# Priors: mechanical and catalogue tolerances of a bench of the paper's kind (`fitting`
# module doc); the pose's (config/tolerances.yaml: 0.1 deg, 0.5 mm) count only for a pose freed.
PARAMETER_TABLE = (
    Parameter('encoder_offset1', 'rad', _DEG, 'off1', math.radians(0.1), 1e-6),
    Parameter('encoder_offset2', 'rad', _DEG, 'off2', math.radians(0.1), 1e-6),
    # 1 % of 16 mm (lens tolerance)
    Parameter('focal_length', 'm', _MM, 'f', 0.16e-3, 1e-7, prior=0.16e-3),
    Parameter('principal_point_x', 'px', _PX, 'cx', 10.0, 1e-3),
    Parameter('principal_point_y', 'px', _PX, 'cy', 10.0, 1e-3),
    # 3 arcmin wedge tolerance
    Parameter('wedge_angle', 'rad', _DEG, 'alpha', math.radians(0.05), 1e-6,
              prior=math.radians(0.05)),
    # glass melt tolerance
    Parameter('refractive_index', '', (1.0, ''), 'n', 0.002, 1e-6, prior=0.002),
    Parameter('plane_separation', 'm', _MM, 'D1', 1.0e-3, 1e-6, prior=1.0e-3),  # assembly
    Parameter('sensor_to_prism', 'm', _MM, 'dt', 2.0e-3, 1e-6, prior=2.0e-3),  # camera mount
    # D2, measured with a rule
    Parameter('target_distance', 'm', _MM, 'D2', 5.0e-3, 1e-5, prior=5.0e-3),
    # The camera pose (`geometry.CameraPose`), its mount's tolerances.
    Parameter('pose_rotation_x', 'rad', _DEG, 'rx', math.radians(0.1), 1e-6,
              prior=math.radians(0.1)),
    Parameter('pose_rotation_y', 'rad', _DEG, 'ry', math.radians(0.1), 1e-6,
              prior=math.radians(0.1)),
    Parameter('pose_rotation_z', 'rad', _DEG, 'rz', math.radians(0.1), 1e-6,
              prior=math.radians(0.1)),
    Parameter('pose_offset_x', 'm', _MM, 'ox', 0.5e-3, 1e-6, prior=0.5e-3),
    Parameter('pose_offset_y', 'm', _MM, 'oy', 0.5e-3, 1e-6, prior=0.5e-3),
)
PARAMETERS = tuple(q.name for q in PARAMETER_TABLE)  # the vector's order
INDEX = {name: j for j, name in enumerate(PARAMETERS)}
DEFAULT_PRIORS = {q.name: q.prior for q in PARAMETER_TABLE if q.prior is not None}
# Derived columns of the table, for the vectorised fit.
_SCALES = np.array([q.scale for q in PARAMETER_TABLE])
_STEPS = np.array([q.step for q in PARAMETER_TABLE])

# The camera pose.  By default the fit frees its roll only: r_x, r_y are degenerate with the
# principal point and o_x, o_y with both (data-only correlations 0.9999 and 0.9997, `fit`
# module doc), r_z is not (0.55 with an encoder zero).  Given the intrinsics (a camera
# calibration file: f and c held), the tilt and offset separate and all five are freed
# (`CAMERA_FILE_FREE_POSE`).
POSE_PARAMETERS = (
    'pose_rotation_x', 'pose_rotation_y', 'pose_rotation_z', 'pose_offset_x', 'pose_offset_y',
)
_POSE_INDEX = [INDEX[name] for name in POSE_PARAMETERS]
_WITHOUT_POSE_INDEX = [j for j, name in enumerate(PARAMETERS) if name not in POSE_PARAMETERS]
DEFAULT_FREE_POSE = ('pose_rotation_z',)
CAMERA_FILE_FREE_POSE = POSE_PARAMETERS
INTRINSICS = ('focal_length', 'principal_point_x', 'principal_point_y')

# The lens distortion (plumb_bob k1, k2, p1, p2, k3) is never fitted (an intrinsic calibration
# of a checkerboard over the whole sensor does it far better); `identify` measures what these
# images could tell of it, per these scales (a checkerboard calibration's typical uncertainty).
LENS_TABLE = (
    Parameter('k1', '', (1.0, ''), 'k1', 0.01, 1e-4),
    Parameter('k2', '', (1.0, ''), 'k2', 0.05, 1e-4),
    Parameter('p1', '', (1.0, ''), 'p1', 2e-4, 1e-6),
    Parameter('p2', '', (1.0, ''), 'p2', 2e-4, 1e-6),
    Parameter('k3', '', (1.0, ''), 'k3', 0.1, 1e-4),
)
DISTORTION_NAMES = tuple(q.name for q in LENS_TABLE)
_DISTORTION_SCALES = np.array([q.scale for q in LENS_TABLE])
_DISTORTION_STEPS = np.array([q.step for q in LENS_TABLE])


def parameter(name: str) -> Parameter:
    """Return the row of `name` in `PARAMETER_TABLE` or `LENS_TABLE`; KeyError if none."""
    for q in PARAMETER_TABLE + LENS_TABLE:
        if q.name == name:
            return q
    raise KeyError(f'{name!r} is no calibration parameter; known: {", ".join(PARAMETERS)}')


def parameter_vector(system: System, offsets: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """Return the (15,) `PARAMETERS` vector [SI/rad] of `system` with encoder `offsets` [rad]."""
    cam, pr, pose = system.camera, system.prisms, system.camera_pose
    values = {
        'encoder_offset1': offsets[0],
        'encoder_offset2': offsets[1],
        'focal_length': cam.focal_length,
        'principal_point_x': cam.principal_point[0],
        'principal_point_y': cam.principal_point[1],
        'wedge_angle': pr.wedge_angle,
        'refractive_index': pr.refractive_index,
        'plane_separation': pr.plane_separation,
        'sensor_to_prism': cam.sensor_to_prism,
        'target_distance': system.target_distance,
        'pose_rotation_x': pose.rotation[0],
        'pose_rotation_y': pose.rotation[1],
        'pose_rotation_z': pose.rotation[2],
        'pose_offset_x': pose.offset[0],
        'pose_offset_y': pose.offset[1],
    }
    return np.array([values[name] for name in PARAMETERS], float)


def system_from_vector(nominal: System, p) -> System:
    """
    Return the System of parameter vector `p`.

    Fixed parts, the nominal's: d0, Dp, the prism tilts, pixel size, image size, lens
    distortion.  A vector without the pose (10 entries) keeps the nominal's pose.
    """
    p = _with_pose(nominal, p)
    v = {name: float(p[j]) for j, name in enumerate(PARAMETERS)}
    prisms = replace(
        nominal.prisms,
        refractive_index=v['refractive_index'],
        wedge_angle=v['wedge_angle'],
        plane_separation=v['plane_separation'],
    )
    camera = replace(
        nominal.camera,
        focal_length=v['focal_length'],
        principal_point=(v['principal_point_x'], v['principal_point_y']),
        sensor_to_prism=v['sensor_to_prism'],
    )
    pose = CameraPose(
        (v['pose_rotation_x'], v['pose_rotation_y'], v['pose_rotation_z']),
        (v['pose_offset_x'], v['pose_offset_y']),
    )
    return System(prisms, camera, v['target_distance'], pose)


def _with_pose(nominal: System, p) -> np.ndarray:
    """Return parameter rows `p` (..., 10 or 15) as (..., 15), the nominal's pose filled in."""
    p = np.asarray(p, float)
    if p.shape[-1] == len(PARAMETERS):
        return p
    pose = np.array([*nominal.camera_pose.rotation, *nominal.camera_pose.offset])
    out = np.empty(p.shape[:-1] + (len(PARAMETERS),))
    out[..., _WITHOUT_POSE_INDEX] = p
    out[..., _POSE_INDEX] = pose
    return out


def offsets_from_vector(p) -> tuple[float, float]:
    """Return the encoder offsets [rad] of parameter vector `p`."""
    return float(p[INDEX['encoder_offset1']]), float(p[INDEX['encoder_offset2']])
