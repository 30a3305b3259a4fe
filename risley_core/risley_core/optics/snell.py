"""
Vector Snell refraction (the paper's eq. 2) on scalars or numpy arrays.

Functions take vector components separately so that one implementation serves a
single ray with plain floats (fast in CPython, for the per-frame solve) and a batch
with numpy arrays; `ops` selects `math` or `numpy` for the few non-arithmetic calls.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

__all__ = ['SCALAR', 'ARRAY', 'refract']


def _clip_negative_scalar(x: float) -> float:
    return x if x > 0.0 else 0.0


SCALAR = SimpleNamespace(
    sqrt=math.sqrt,
    sin=math.sin,
    cos=math.cos,
    atan2=math.atan2,
    hypot=math.hypot,
    clip_negative=_clip_negative_scalar,
)
ARRAY = SimpleNamespace(
    sqrt=np.sqrt,
    sin=np.sin,
    cos=np.cos,
    atan2=np.arctan2,
    hypot=np.hypot,
    clip_negative=lambda x: np.maximum(x, 0.0),
)


def refract(ax, ay, az, nx, ny, nz, eta, ops=SCALAR):
    """
    Refract unit direction A at a surface of unit normal N, eta = n_in / n_out.

    N points along the direction of travel (A . N > 0), as the paper's N1..N4 do:
    A' = eta A + (sqrt(1 - eta^2 (1 - (A.N)^2)) - eta A.N) N.
    Returns (ax', ay', az', tir) where tir is True (or a boolean array) where the ray
    is totally internally reflected; the direction there is not meaningful.
    """
    c = ax * nx + ay * ny + az * nz
    k = 1.0 - eta * eta * (1.0 - c * c)
    g = ops.sqrt(ops.clip_negative(k)) - eta * c
    return eta * ax + g * nx, eta * ay + g * ny, eta * az + g * nz, k < 0.0
