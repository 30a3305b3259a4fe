"""
The exit-point offset d_m of the emergent beam (Sec. 3.1, Fig. 7).

d_m is the distance of the exit point M4 from the optical axis; the far-field model of the
paper's Sec. 3.2 neglects it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from risley_core.optics.geometry import System
from risley_core.optics.trace import trace_batch

__all__ = ['with_prisms', 'exit_offset_curve', 'exit_offset_map', 'exit_offset_extremes']


def with_prisms(system: System, **changes) -> System:
    """Return `system` with some fields of its `PrismPair` changed (e.g. plane_separation)."""
    return replace(system, prisms=replace(system.prisms, **changes))


def _pitch(a4) -> np.ndarray:
    """Return the pitch [rad] of emergent directions a4 (..., 3)."""
    return np.arctan2(np.hypot(a4[..., 0], a4[..., 1]), a4[..., 2])


def exit_offset_curve(system: System, deltas) -> tuple[np.ndarray, np.ndarray]:
    """Return (pitch [rad], d_m [m]) of the boresight at relative angles Delta (Fig. 7b)."""
    deltas = np.asarray(deltas, float)
    b = trace_batch(system.prisms, 0.5 * deltas, -0.5 * deltas)
    return _pitch(b.direction), np.hypot(b.exit_point[..., 0], b.exit_point[..., 1])


def exit_offset_map(system: System, deltas, common_angles):
    """
    Return (pitch [rad], azimuth [rad], d_m [m]) of the boresight over a grid (Fig. 7a).

    The grid is Delta = theta_r1 - theta_r2 (`deltas`) by the common angle
    (theta_r1 + theta_r2) / 2 (`common_angles`), each array of the shape of their meshgrid.
    """
    dd, cc = np.meshgrid(np.asarray(deltas, float), np.asarray(common_angles, float))
    b = trace_batch(system.prisms, cc + 0.5 * dd, cc - 0.5 * dd)
    a4, m4 = b.direction, b.exit_point
    return _pitch(a4), np.arctan2(a4[..., 1], a4[..., 0]), np.hypot(m4[..., 0], m4[..., 1])


def exit_offset_extremes(system: System, parameter: str, values) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (d_m at Delta = 0, d_m at Delta = pi) [m] with one prism parameter varied (Fig. 7c, d).

    `parameter` names a field of `PrismPair` (e.g. "wedge_angle" [rad], "thin_end_thickness"
    [m], "plane_separation" [m]), set to each of `values` in turn.
    """
    largest, smallest = [], []
    for value in values:
        moved = with_prisms(system, **{parameter: float(value)})
        largest.append(exit_offset_curve(moved, [0.0])[1][0])
        smallest.append(exit_offset_curve(moved, [np.pi])[1][0])
    return np.array(largest), np.array(smallest)
