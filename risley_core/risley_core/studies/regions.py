"""
Dynamic limits and tracking regions (Sec. 3.2, Fig. 11, 12), and the paper's numbers beside ours.

The quantities (boresight = the ray from the image centre):

* R(Delta; D2): radius on the target plane of the boresight's hit point, Delta =
  theta_r1 - theta_r2; rho(Delta): the emergent pitch.
* Radial tracking needs |omega_r1 - omega_r2| = v_r / |dR/dDelta|, so the ratio
  Delta-omega / v_r = 1 / |dR/dDelta| [rad/m]; smooth tracking needs it at most
  2 omega_max / v_max (the prisms counter-rotating at full speed).
* Tangential tracking by a common rotation omega moves the hit point at v_t = omega R,
  so omega / v_t = 1 / R; smooth tracking needs it at most omega_max / v_max.
* rho_o: the largest pitch meeting the radial limit (outer restricted ring R4 beyond);
  rho_i: the smallest pitch meeting the tangential limit (inner ring R3 within); R2:
  the blind zone R < R(pi); R1: the rest, where smooth tracking is possible.
* "far-field" variants take R = D2 tan(rho), ignoring the exit-point offset d_m; the
  paper's numbers follow that model (see `paper_comparison`).

dR/dDelta is exact, by complex step (`risley_core.studies.sensitivity`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from risley_core.optics.geometry import System
from risley_core.optics.trace import prism_constants, trace_components
from risley_core.studies.exit_point import exit_offset_curve
from risley_core.studies.sensitivity import A4, COMPLEX, COMPLEX_STEP, M5

__all__ = [
    'RPM_PAPER',
    'Region',
    'speed_ratios',
    'tracking_region',
    'radius_at_pitch',
    'paper_comparison',
]

RPM_PAPER = 2.0 * 3.14 / 60.0  # the paper's rpm -> rad/s (its 0.05233 implies pi = 3.14)


def speed_ratios(system: System, distance: float, deltas, far_field: bool = False):
    """
    Return the boresight's speed ratios on the plane at D2 = `distance` (Fig. 11).

    (pitch [rad], R [m], Delta-omega / v_r [rad/m], omega / v_t [rad/m]) at relative angles
    Delta = `deltas` [rad].
    """
    h = COMPLEX_STEP
    deltas = np.asarray(deltas, float) + 1j * h
    k = prism_constants(system.prisms)
    c, s = np.cos(0.5 * deltas), np.sin(0.5 * deltas)
    zero = 0.0 * deltas
    out = trace_components(
        k,
        c,
        s,
        c,
        -s,
        zero,
        zero,
        1.0 + zero,
        zero,
        zero,
        system.prisms.plane_separation + distance,
        COMPLEX,
    )
    a4x, a4y, a4z = out[A4]
    rho_c = np.arctan(np.sqrt(a4x * a4x + a4y * a4y) / a4z)  # analytic: complex-steppable
    if far_field:
        r_c = distance * np.tan(rho_c)
    else:
        x, y = out[M5][0], out[M5][1]
        r_c = np.sqrt(x * x + y * y)
    r, drdd = np.real(r_c), np.imag(r_c) / h
    return np.real(rho_c), r, 1.0 / np.abs(drdd), 1.0 / r


@dataclass(frozen=True)
class Region:
    """The tracking regions of Fig. 12 on the plane at D2 = `distance` [m] (Sec. 3.2)."""

    distance: float
    blind_radius: float  # R2 [m]
    rho_inner: float  # rho_i [rad]: below it the tangential speed limit is exceeded (R3)
    rho_outer: float  # rho_o [rad]: above it the radial speed limit is exceeded (R4)
    rho_max: float  # [rad]


def tracking_region(
    system: System,
    distance: float,
    omega_max: float,
    v_max: float,
    far_field: bool = False,
    samples: int = 200001,
) -> Region:
    """
    Return the pitch range of smooth tracking (Fig. 12).

    For motors of `omega_max` [rad/s] and a target of speed `v_max` [m/s] at D2 = `distance`
    [m]; rho_i or rho_o is NaN where no pitch meets its limit.
    """
    deltas = np.linspace(1e-6, math.pi - 1e-6, samples)
    rho, r, radial, tangential = speed_ratios(system, distance, deltas, far_field)
    ok_r = radial <= 2.0 * omega_max / v_max
    ok_t = tangential <= omega_max / v_max
    rho_outer = float(rho[ok_r].max()) if ok_r.any() else math.nan
    rho_inner = float(rho[ok_t].min()) if ok_t.any() else math.nan
    return Region(distance, float(r.min()), rho_inner, rho_outer, float(rho.max()))


def radius_at_pitch(system: System, distance: float, pitches, samples: int = 4000) -> list:
    """Return R [m], the boresight's radius on the plane at D2 = `distance`, at each pitch."""
    deltas = np.linspace(1e-4, math.pi - 1e-4, samples)
    rho, r, _, _ = speed_ratios(system, distance, deltas)
    # One sweep for all pitches; rho falls as Delta grows.
    return [float(v) for v in np.interp(np.asarray(pitches, float), rho[::-1], r[::-1])]


def paper_comparison(system: System) -> list[dict]:
    """
    Return every Sec. 3.2 / 4 number of the paper beside ours, exact and far-field.

    At the stated distances and (where the stated one does not reproduce) at the distance
    that does.  Each row: quantity, paper, exact, far_field [deg or as labelled], note.
    """
    w50, w150 = 50.0 * RPM_PAPER, math.radians(150.0)
    rows = []

    def add(quantity, paper, exact, far_field, note=''):
        rows.append(
            {'quantity': quantity, 'paper': paper, 'exact': exact, 'far_field': far_field,
             'note': note}
        )

    def add_region(label, d, w, v, paper_inner, paper_outer, note='', inner_first=False):
        exact = tracking_region(system, d, w, v, False)
        far = tracking_region(system, d, w, v, True)
        pair = [('rho_o', paper_outer, exact.rho_outer, far.rho_outer),
                ('rho_i', paper_inner, exact.rho_inner, far.rho_inner)]
        for name, paper, ours_exact, ours_far in pair[::-1] if inner_first else pair:
            add(label.format(name), paper, math.degrees(ours_exact), math.degrees(ours_far),
                note)

    rho_max = math.degrees(exit_offset_curve(system, [0.0])[0][0])
    add('rho_max [deg]', 10.48, rho_max, rho_max)
    limit = 2.0 * w50 / 200.0
    add('2 omega_max / v_max, 50 rpm, 200 mm/s [rad/mm]', 0.05233, limit, limit,
        'with pi = 3.14; 0.05236 with the exact pi')
    for d, paper_outer, paper_inner in ((0.5, 9.57, 4.371), (1.0, 10.38, 1.461),
                                        (1.5, 10.44, 0.88)):
        add_region(f'{{}}, D2 = {d * 1e3:.0f} mm [deg]', d, w50, 0.2, paper_inner, paper_outer)
    # The paper's "1000 mm" and "1500 mm" values beside ours at 1500 and 2500 mm.
    for d, stated, paper_outer, paper_inner in ((1.5, 1000, 10.38, 1.461),
                                                (2.5, 1500, 10.44, 0.88)):
        add_region(f'{{}} at D2 = {d * 1e3:.0f} mm [deg]', d, w50, 0.2, paper_inner, paper_outer,
                   f"ours at {d * 1e3:.0f} mm against the paper's {stated} mm value")
    for label, w, v, d in (
        ('bench, 150 deg/s, 50 mm/s, D2 = 1000 mm', w150, 0.05, 1.0),
        ('bench, 50 rpm, 50 mm/s, D2 = 1000 mm', w50, 0.05, 1.0),
        ('bench, 50 rpm, 50 mm/s, D2 = 1500 mm', w50, 0.05, 1.5),
    ):
        add_region(label + ': {} [deg]', d, w, v, 0.37, 10.46, inner_first=True)
    return rows
