"""
The calibration's data: one `Sighting` of a known target per frame at rest.

The marker is fixed at one or more known positions (x, y) [m] of the prism frame on the
target plane z = D1 + D2 (D2 itself is a parameter).  The prisms are driven to the planned
orientations (`plan.orientations`); at each, with the prisms at rest, the encoder angles
(theta1, theta2) [rad] and the detected marker pixel (u, v) are one `Sighting`.
`synthesize` makes them from the exact projection plus pixel noise, `observe_rendered` as
the simulator does (a rendered frame, the marker detected).  `risley calibrate` makes them
in the node graph or from a bag.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from risley_core.calibration.model import predict
from risley_core.calibration.parameters import parameter_vector
from risley_core.calibration.plan import Planned
from risley_core.optics.geometry import System

__all__ = ['Sighting', 'synthesize', 'observe_rendered']


@dataclass(frozen=True)
class Sighting:
    """
    One frame at rest: encoder angles [rad], the detected marker pixel [px], which target.

    (Not `control.tracking.Observation`, the tracker's record of every frame.)
    """

    theta1: float
    theta2: float
    u: float
    v: float
    target: int


def _arrays(observations: Sequence[Sighting], targets):
    """Return the targets (N, 2) [m], encoder angles (N, 2) [rad], pixels (N, 2) [px]."""
    xy = np.array([targets[o.target] for o in observations], float).reshape(-1, 2)
    th = np.array([(o.theta1, o.theta2) for o in observations], float).reshape(-1, 2)
    uv = np.array([(o.u, o.v) for o in observations], float).reshape(-1, 2)
    return xy, th, uv


def synthesize(
    true: System,
    offsets: Sequence[float],
    targets,
    plan: Sequence[Planned],
    noise: float = 0.1,
    rng: np.random.Generator | None = None,
) -> list[Sighting]:
    """
    Synthesize observations of the plan on a true bench with encoder `offsets`.

    True angle = encoder + offset; the pixels are exact projections plus Gaussian
    pixel noise [px].
    """
    rng = rng or np.random.default_rng(0)
    p = parameter_vector(true, offsets)
    th1 = np.array([q.theta1 for q in plan])
    th2 = np.array([q.theta2 for q in plan])
    xy = np.array([targets[q.target] for q in plan], float)
    u, v, ok = predict(true, p, xy[:, 0], xy[:, 1], th1, th2)
    out = []
    for i, q in enumerate(plan):
        if ok[i]:
            du, dv = rng.normal(0.0, noise, 2) if noise > 0 else (0.0, 0.0)
            out.append(
                Sighting(q.theta1, q.theta2, float(u[i] + du), float(v[i] + dv), q.target)
            )
    return out


def observe_rendered(
    true: System,
    offsets: Sequence[float],
    targets,
    plan: Sequence[Planned],
    detection_noise: float = 0.1,
    encoder_counts: int = 2**16,
    rng: np.random.Generator | None = None,
    renderer=None,
    detector=None,
) -> list[Sighting]:
    """
    Make observations of the plan as the simulator makes them.

    The prisms at rest at the planned encoder angles (quantised; true = encoder +
    offset), a rendered frame (`render.Renderer`, marker shifted by `detection_noise`
    px as the sim node does), the marker found by `detect.MarkerDetector`.
    """
    from risley_core.control.motion import quantize
    from risley_core.imaging.detect import MarkerDetector
    from risley_core.imaging.render import Renderer

    rng = rng or np.random.default_rng(1)
    renderer = renderer or Renderer(true)
    detector = detector or MarkerDetector()
    out = []
    for q in plan:
        enc = (quantize(q.theta1, encoder_counts), quantize(q.theta2, encoder_counts))
        shift = tuple(rng.normal(0.0, detection_noise, 2)) if detection_noise > 0 else (0.0, 0.0)
        image = renderer.render(
            enc[0] + offsets[0], enc[1] + offsets[1], targets[q.target], marker_shift_px=shift
        )
        found = detector.detect(image, near=q.pixel)
        if found is not None:
            out.append(Sighting(enc[0], enc[1], found.u, found.v, q.target))
    return out
