"""
The paper's analyses (Sec. 2.3, 3.1, 3.2) as computations, figures and a report.

Derivatives are exact: complex-step differentiation, d f/d p = Im f(p + i h) / h with
h = 1e-30, through the same trace code (`trace.trace_components` with complex numpy
values); it has no subtractive cancellation, so it is exact to rounding.

Sec. 3.2, the quantities (boresight = the ray from the image centre):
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
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from risley_core.optics.geometry import System
from risley_core.optics.trace import (
    image_ray,
    pair_constants,
    prism_constants,
    trace_batch,
    trace_components,
)

__all__ = [
    'COMPLEX',
    'sensitivities',
    'exit_offset_curve',
    'speed_ratios',
    'tracking_region',
    'paper_comparison',
    'write_report',
]

H = 1e-30  # complex step
COMPLEX = SimpleNamespace(
    sqrt=np.sqrt,
    sin=np.sin,
    cos=np.cos,
    atan2=None,
    hypot=lambda a, b: np.sqrt(a * a + b * b),
    clip_negative=lambda x: x,
)
_M4, _M5, _A4 = slice(9, 12), slice(12, 15), slice(27, 30)


def _trace_image_point(system: System, theta1, theta2, xm, ym, f=None, alpha=None):
    """
    Trace image point(s) (x_m, y_m) with optional complex f or alpha; returns the
    trace_components tuple (complex where the inputs are).
    """
    pr, cam = system.prisms, system.camera
    f = cam.focal_length if f is None else f
    alpha = pr.wedge_angle if alpha is None else alpha
    k = pair_constants(
        pr.refractive_index,
        alpha,
        pr.thin_end_thickness,
        pr.clear_aperture,
        pr.plane_separation,
        np.sin,
        np.cos,
        np.tan,
    )
    a0, m1 = image_ray(xm, ym, f, cam.sensor_to_prism)
    theta1, theta2 = np.asarray(theta1, float), np.asarray(theta2, float)
    return trace_components(
        k,
        np.cos(theta1),
        np.sin(theta1),
        np.cos(theta2),
        np.sin(theta2),
        a0[..., 0],
        a0[..., 1],
        a0[..., 2],
        m1[..., 0],
        m1[..., 1],
        system.target_plane_z,
        COMPLEX,
    )


def sensitivities(
    system: System, theta1, theta2, du: float, dv: float, wrt: str, f=None, alpha=None
):
    """
    Partial derivatives (d x_a4, d y_a4, d x_m4, d y_m4) / d `wrt` ("f" [per m] or
    "alpha" [per rad]) of the inverse trace of the pixel (c_x + du, c_y + dv), at prism
    angles theta1, theta2 [rad] (arrays broadcast); f, alpha override the system's.
    """
    cam = system.camera
    xm, ym = du * cam.pixel_size, dv * cam.pixel_size
    f = cam.focal_length if f is None else np.asarray(f, float)
    alpha = system.prisms.wedge_angle if alpha is None else np.asarray(alpha, float)
    if wrt == 'f':
        out = _trace_image_point(system, theta1, theta2, xm, ym, f=f + 1j * H, alpha=alpha)
    elif wrt == 'alpha':
        out = _trace_image_point(system, theta1, theta2, xm, ym, f=f, alpha=alpha + 1j * H)
    else:
        raise ValueError(f"wrt = {wrt!r} must be 'f' or 'alpha'")
    xa4, ya4 = out[_A4][0], out[_A4][1]
    xm4, ym4 = out[_M4][0], out[_M4][1]
    return tuple(np.imag(v) / H for v in (xa4, ya4, xm4, ym4))


def exit_offset_curve(system: System, deltas) -> tuple[np.ndarray, np.ndarray]:
    """(pitch [rad], d_m [m]) of the boresight for relative angles Delta (Fig. 7b)."""
    deltas = np.asarray(deltas, float)
    b = trace_batch(system.prisms, 0.5 * deltas, -0.5 * deltas)
    a4, m4 = b.direction, b.exit_point
    return np.arctan2(np.hypot(a4[..., 0], a4[..., 1]), a4[..., 2]), np.hypot(
        m4[..., 0], m4[..., 1]
    )


def speed_ratios(system: System, distance: float, deltas, far_field: bool = False):
    """
    (pitch [rad], R [m], Delta-omega / v_r [rad/m], omega / v_t [rad/m]) of the
    boresight at relative angles Delta on the plane at D2 = `distance` (Fig. 11).
    """
    deltas = np.asarray(deltas, float) + 1j * H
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
    a4x, a4y, a4z = out[_A4]
    rho_c = np.arctan(np.sqrt(a4x * a4x + a4y * a4y) / a4z)  # analytic: complex-steppable
    if far_field:
        r_c = distance * np.tan(rho_c)
    else:
        x, y = out[_M5][0], out[_M5][1]
        r_c = np.sqrt(x * x + y * y)
    r, drdd = np.real(r_c), np.imag(r_c) / H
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
    Fig. 12: the pitch range of smooth tracking for motors of `omega_max` [rad/s] and
    a target of speed `v_max` [m/s] at D2 = `distance`.
    """
    deltas = np.linspace(1e-6, math.pi - 1e-6, samples)
    rho, r, radial, tangential = speed_ratios(system, distance, deltas, far_field)
    ok_r = radial <= 2.0 * omega_max / v_max
    ok_t = tangential <= omega_max / v_max
    rho_outer = float(rho[ok_r].max()) if ok_r.any() else math.nan
    rho_inner = float(rho[ok_t].min()) if ok_t.any() else math.nan
    return Region(distance, float(r.min()), rho_inner, rho_outer, float(rho.max()))


RPM_PAPER = 2.0 * 3.14 / 60.0  # the paper's rpm -> rad/s (its 0.05233 implies pi = 3.14)

# (label, what the paper states, value [deg or 1], how to compute ours)
PAPER_VALUES = [
    ('rho_max', 10.48),
    ('Delta-omega/v_r limit, 50 rpm, 200 mm/s [rad/mm]', 0.05233),
    ('rho_o, D2 = 500 mm', 9.57),
    ('rho_o, D2 = 1000 mm', 10.38),
    ('rho_o, D2 = 1500 mm', 10.44),
    ('rho_i, D2 = 500 mm', 4.371),
    ('rho_i, D2 = 1000 mm', 1.461),
    ('rho_i, D2 = 1500 mm', 0.88),
    ('bench rho_i (Sec. 4)', 0.37),
    ('bench rho_o (Sec. 4)', 10.46),
]


def paper_comparison(system: System) -> list[dict]:
    """
    Every Sec. 3.2 / 4 number of the paper beside ours, exact and far-field, at the
    stated distances and (where the stated one does not reproduce) at the distance
    that does.
    """
    w50, w150 = 50.0 * RPM_PAPER, math.radians(150.0)
    rows = []

    def region(d, w, v, far):
        return tracking_region(system, d, w, v, far)

    rho_max = math.degrees(exit_offset_curve(system, [0.0])[0][0])
    rows.append(
        dict(quantity='rho_max [deg]', paper=10.48, exact=rho_max, far_field=rho_max, note='')
    )
    lim = 2.0 * w50 / 200.0
    rows.append(
        dict(
            quantity='2 omega_max / v_max, 50 rpm, 200 mm/s [rad/mm]',
            paper=0.05233,
            exact=lim,
            far_field=lim,
            note='with pi = 3.14; 0.05236 with the exact pi',
        )
    )
    for d, po, pi_ in ((0.5, 9.57, 4.371), (1.0, 10.38, 1.461), (1.5, 10.44, 0.88)):
        e, f = region(d, w50, 0.2, False), region(d, w50, 0.2, True)
        rows.append(
            dict(
                quantity=f'rho_o, D2 = {d * 1e3:.0f} mm [deg]',
                paper=po,
                exact=math.degrees(e.rho_outer),
                far_field=math.degrees(f.rho_outer),
                note='',
            )
        )
        rows.append(
            dict(
                quantity=f'rho_i, D2 = {d * 1e3:.0f} mm [deg]',
                paper=pi_,
                exact=math.degrees(e.rho_inner),
                far_field=math.degrees(f.rho_inner),
                note='',
            )
        )
    # The paper's "1000 mm" and "1500 mm" values beside ours at 1500 and 2500 mm.
    for d, stated, po, pi_ in ((1.5, 1000, 10.38, 1.461), (2.5, 1500, 10.44, 0.88)):
        e, f = region(d, w50, 0.2, False), region(d, w50, 0.2, True)
        note = f"ours at {d * 1e3:.0f} mm against the paper's {stated} mm value"
        rows.append(
            dict(
                quantity=f'rho_o at D2 = {d * 1e3:.0f} mm [deg]',
                paper=po,
                exact=math.degrees(e.rho_outer),
                far_field=math.degrees(f.rho_outer),
                note=note,
            )
        )
        rows.append(
            dict(
                quantity=f'rho_i at D2 = {d * 1e3:.0f} mm [deg]',
                paper=pi_,
                exact=math.degrees(e.rho_inner),
                far_field=math.degrees(f.rho_inner),
                note=note,
            )
        )
    for label, w, v, d in (
        ('bench, 150 deg/s, 50 mm/s, D2 = 1000 mm', w150, 0.05, 1.0),
        ('bench, 50 rpm, 50 mm/s, D2 = 1000 mm', w50, 0.05, 1.0),
        ('bench, 50 rpm, 50 mm/s, D2 = 1500 mm', w50, 0.05, 1.5),
    ):
        e, f = region(d, w, v, False), region(d, w, v, True)
        rows.append(
            dict(
                quantity=f'{label}: rho_i [deg]',
                paper=0.37,
                exact=math.degrees(e.rho_inner),
                far_field=math.degrees(f.rho_inner),
                note='',
            )
        )
        rows.append(
            dict(
                quantity=f'{label}: rho_o [deg]',
                paper=10.46,
                exact=math.degrees(e.rho_outer),
                far_field=math.degrees(f.rho_outer),
                note='',
            )
        )
    return rows


def _csv(path: Path, header, rows) -> None:
    with open(path, 'w', newline='') as handle:
        w = csv.writer(handle)
        w.writerow(header)
        w.writerows(rows)


def main(args) -> int:
    """`risley analyze`: write the report into `args.output`; return the exit status."""
    from risley_core.config.files import load_config

    system, _ = load_config(args.config)
    report = write_report(
        system, Path(args.output), progress=lambda m: print(f'[analyze] {m}', flush=True)
    )
    print(f'wrote {report} and its figures (PNG) and tables (CSV)')
    return 0


def register(sub, add_common) -> None:
    """Add the `analyze` subcommand to the subparsers `sub` (`add_common`: --config, --json)."""
    p = sub.add_parser(
        'analyze',
        help="the paper's analyses (Fig. 4-7, 9, 11, 12, Sec. 3.2) as a report",
        description=__doc__,
    )
    add_common(p)
    p.add_argument('--output', default='output/analysis', help='output folder')
    p.set_defaults(func=main)


def write_report(system: System, out: Path, progress=print) -> Path:
    """Compute every analysis, write CSV + PNG into `out` and `out/report.md`."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    deg = math.radians
    lines = [
        "# risley analyze: the paper's analyses reproduced",
        '',
        'All derivatives by complex step (exact to rounding). Units as labelled.',
        '',
    ]

    progress('Fig. 4/5: sensitivities to f and alpha at (135, 135) deg, (du, dv) = (100, 100) px')
    fs = np.linspace(0.008, 0.05, 85)
    sf = sensitivities(system, deg(135), deg(135), 100, 100, 'f', f=fs)
    alphas = np.radians(np.linspace(2.0, 20.0, 91))
    sa = sensitivities(system, deg(135), deg(135), 100, 100, 'alpha', alpha=alphas)
    _csv(
        out / 'fig4_sensitivity_f.csv',
        ['f_m', 'dxa4_df', 'dya4_df', 'dxm4_df', 'dym4_df'],
        np.column_stack([fs, *sf]),
    )
    _csv(
        out / 'fig5_sensitivity_alpha.csv',
        ['alpha_deg', 'dxa4_da', 'dya4_da', 'dxm4_da', 'dym4_da'],
        np.column_stack([np.degrees(alphas), *sa]),
    )
    for name, x, xl, ds, unit in (
        ('fig4_sensitivity_f.png', fs * 1e3, 'focal length f [mm]', sf, '1/m'),
        ('fig5_sensitivity_alpha.png', np.degrees(alphas), 'wedge angle α [deg]', sa, '1/rad'),
    ):
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
        a1.plot(x, np.abs(ds[0]), label='η_ax = |∂x_a4|')
        a1.plot(x, np.abs(ds[1]), '--', label='η_ay = |∂y_a4|')
        a1.plot(x, np.hypot(ds[0], ds[1]), label='η_a')
        a1.set_ylabel(f'∂A4 [{unit}]')
        a2.plot(x, np.abs(ds[2]), label='η_mx = |∂x_m4|')
        a2.plot(x, np.abs(ds[3]), '--', label='η_my = |∂y_m4|')
        a2.plot(x, np.hypot(ds[2], ds[3]), label='η_m')
        a2.set_ylabel(f'∂M4 [m / {unit[2:]}]')
        for a in (a1, a2):
            a.set_xlabel(xl)
            a.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
    i16 = int(np.argmin(np.abs(fs - 0.016)))
    lines += [
        '## Fig. 4, 5: sensitivity of the inverse trace',
        '',
        f'At f = 16 mm: η_fax = {abs(sf[0][i16]):.4g} /m, η_fay = {abs(sf[1][i16]):.4g} /m, '
        f'η_fmx = {abs(sf[2][i16]):.4g}, η_fmy = {abs(sf[3][i16]):.4g} (m/m). '
        'The paper gives these only as curves; its statements are checked in `test_analysis.py`: '
        'the x and y parts are about equal at (135, 135) deg, all fall as f grows.',
        '',
        '![](fig4_sensitivity_f.png)',
        '',
        '![](fig5_sensitivity_alpha.png)',
        '',
    ]

    progress('Fig. 6: sensitivity maps over both prism orientations')
    grid = np.radians(np.arange(0.0, 361.0, 3.0))
    t1, t2 = np.meshgrid(grid, grid, indexing='ij')
    maps_f = sensitivities(system, t1, t2, 100, 100, 'f')
    maps_a = sensitivities(system, t1, t2, 100, 100, 'alpha')
    names = ['η_fax', 'η_fay', 'η_fmx', 'η_fmy', 'η_αax', 'η_αay', 'η_αmx', 'η_αmy']
    fig, axes = plt.subplots(2, 4, figsize=(16, 7.5))
    for ax, name, m in zip(axes.ravel(), names, [*maps_f, *maps_a]):
        im = ax.pcolormesh(np.degrees(grid), np.degrees(grid), np.abs(m).T, shading='auto')
        ax.set_title(name)
        ax.set_xlabel('θr10 [deg]')
        ax.set_ylabel('θr20 [deg]')
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(out / 'fig6_sensitivity_maps.png', dpi=90)
    plt.close(fig)
    _csv(
        out / 'fig6_sensitivity_maps.csv',
        ['theta10_deg', 'theta20_deg', *names],
        np.column_stack(
            [
                np.degrees(t1).ravel(),
                np.degrees(t2).ravel(),
                *[np.abs(m).ravel() for m in (*maps_f, *maps_a)],
            ]
        ),
    )
    lines += [
        '## Fig. 6: maps over the prism orientations',
        '',
        '![](fig6_sensitivity_maps.png)',
        '',
    ]

    progress('Fig. 7: the exit-point offset')
    deltas = np.linspace(0.0, math.pi, 181)
    rho, dm = exit_offset_curve(system, deltas)
    from dataclasses import replace

    fig, axes = plt.subplots(1, 4, figsize=(19, 4))
    # (a) over the emergent direction: pitch and azimuth from (Delta, common angle).
    dd, cc = np.meshgrid(np.linspace(0.0, math.pi, 46), np.linspace(-math.pi, math.pi, 73))
    bmap = trace_batch(system.prisms, cc + 0.5 * dd, cc - 0.5 * dd)
    a4m, m4m = bmap.direction, bmap.exit_point
    rho_m = np.degrees(np.arctan2(np.hypot(a4m[..., 0], a4m[..., 1]), a4m[..., 2]))
    phi_m = np.arctan2(a4m[..., 1], a4m[..., 0])
    dm_map = np.hypot(m4m[..., 0], m4m[..., 1]) * 1e3
    sc = axes[0].scatter(rho_m * np.cos(phi_m), rho_m * np.sin(phi_m), c=dm_map, s=4)
    fig.colorbar(sc, ax=axes[0], label='d_m [mm]')
    axes[0].set_xlabel('ρ_x [deg]')
    axes[0].set_ylabel('ρ_y [deg]')
    axes[0].set_aspect('equal')
    axes = axes[1:]
    for d1 in (0.045, 0.067, 0.1, 0.15):
        moved = replace(system, prisms=replace(system.prisms, plane_separation=d1))
        r2, dm2 = exit_offset_curve(moved, deltas)
        axes[0].plot(np.degrees(r2), dm2 * 1e3, label=f'D1 = {d1 * 1e3:.0f} mm')
    axes[0].set_xlabel('pitch ρ [deg]')
    axes[0].set_ylabel('d_m [mm]')
    axes[0].legend(fontsize=8)
    rows7 = []
    for ax, key, values, unit in (
        (axes[1], 'wedge_angle', np.radians(np.linspace(4, 16, 25)), 'α [deg]'),
        (axes[2], 'thin_end_thickness', np.linspace(0.002, 0.015, 27), 'd0 [mm]'),
    ):
        hi, lo = [], []
        for v in values:
            p = replace(system.prisms, **{key: float(v)})
            s2 = replace(system, prisms=p)
            hi.append(exit_offset_curve(s2, [0.0])[1][0])
            lo.append(exit_offset_curve(s2, [math.pi])[1][0])
            rows7.append((key, float(v), hi[-1], lo[-1]))
        x = np.degrees(values) if key == 'wedge_angle' else values * 1e3
        ax.plot(x, np.array(hi) * 1e3, label='d_m,max')
        ax.plot(x, np.array(lo) * 1e3, label='d_m,min')
        ax.set_xlabel(unit)
        ax.set_ylabel('d_m [mm]')
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'fig7_exit_offset.png', dpi=100)
    plt.close(fig)
    _csv(
        out / 'fig7_exit_offset.csv',
        ['delta_rad', 'pitch_deg', 'dm_m'],
        np.column_stack([deltas, np.degrees(rho), dm]),
    )
    _csv(
        out / 'fig7_exit_offset_extremes.csv',
        ['parameter', 'value', 'dm_max_m', 'dm_min_m'],
        rows7,
    )
    lines += [
        '## Fig. 7: exit-point offset d_m',
        '',
        f'd_m runs from {dm.min() * 1e3:.3f} mm (ρ = 0, Δ = π: the pair as a tilted parallel '
        f'plate) to {dm.max() * 1e3:.3f} mm (ρ = ρ_max); the paper: about 5 mm. It depends on the '
        'pitch alone (rotational symmetry), grows with D1 and α and shrinks as d0 grows, as the '
        'paper states.',
        '',
        '![](fig7_exit_offset.png)',
        '',
    ]

    progress('Fig. 9: spiral, two-step against IRM')
    from risley_core.apps.demo import run_spiral, spiral_targets
    from risley_core.optics.solve import Solver

    solver = Solver(system.prisms)
    annulus = solver.annulus(system.target_distance)
    targets = spiral_targets(
        system, 2 * annulus.inner_radius, 0.95 * annulus.outer_radius, 4.0, 200
    )
    spiral = run_spiral(system, solver, targets)
    hits = {}
    for method in ('two-step', 'irm'):
        pts = []
        for x, y, z in targets:
            s9 = solver.solve((x, y, z), method=method)
            pts.append(
                trace_batch(
                    system.prisms, s9.theta1, s9.theta2, system.target_distance
                ).target_point[:2]
            )
        hits[method] = np.array(pts)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5))
    a1.plot(targets[:, 0] * 1e3, targets[:, 1] * 1e3, 'k:', label='target path')
    a1.plot(hits['two-step'][:, 0] * 1e3, hits['two-step'][:, 1] * 1e3, label='I: two-step')
    a1.plot(hits['irm'][:, 0] * 1e3, hits['irm'][:, 1] * 1e3, '--', label='II: IRM')
    a1.set_aspect('equal')
    a1.set_xlabel('x [mm]')
    a1.set_ylabel('y [mm]')
    a1.legend(fontsize=8)
    a2.plot([r['two_step_error'] * 1e3 for r in spiral], label='two-step')
    a2.plot([r['irm_error'] * 1e3 for r in spiral], label='IRM')
    a2.set_xlabel('point along the spiral')
    a2.set_ylabel('miss on the target plane [mm]')
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'fig9_spiral.png', dpi=100)
    plt.close(fig)
    _csv(out / 'fig9_spiral.csv', list(spiral[0]), [list(r.values()) for r in spiral])
    its = [r['irm_iterations'] for r in spiral]
    lines += [
        '## Fig. 9: two-step against IRM, D2 = 1 m',
        '',
        f'Two-step miss {min(r["two_step_error"] for r in spiral) * 1e3:.2f} .. '
        f'{max(r["two_step_error"] for r in spiral) * 1e3:.2f} mm; IRM miss at most '
        f'{max(r["irm_error"] for r in spiral) * 1e9:.1f} nm in {min(its)} .. {max(its)} '
        'iterations (paper: fewer than nine).',
        '',
        '![](fig9_spiral.png)',
        '',
    ]

    progress('Fig. 11/12 and Sec. 3.2: speed ratios and tracking regions')
    dl = np.linspace(1e-4, math.pi - 1e-4, 4000)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2))
    for d2 in (0.5, 1.0, 1.5):
        r11, _, radial, tangential = speed_ratios(system, d2, dl)
        a1.semilogy(np.degrees(r11), radial * 1e-3, label=f'D2 = {d2 * 1e3:.0f} mm')
        a2.semilogy(np.degrees(r11), tangential * 1e-3, label=f'D2 = {d2 * 1e3:.0f} mm')
    a1.set_ylabel('Δω_r / v_r [rad/mm]')
    a2.set_ylabel('ω_r / v_t [rad/mm]')
    for a in (a1, a2):
        a.set_xlabel('pitch ρ [deg]')
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'fig11_speed_ratios.png', dpi=100)
    plt.close(fig)
    # Fig. 12: the regions on the target plane of the bench (150 deg/s, 50 mm/s, D2).
    bench = tracking_region(system, system.target_distance, math.radians(150.0), 0.05)
    radius_at = {}
    rho12, r12, _, _ = speed_ratios(system, system.target_distance, dl)
    for name, rho_limit in (('inner', bench.rho_inner), ('outer', bench.rho_outer)):
        radius_at[name] = float(np.interp(rho_limit, rho12[::-1], r12[::-1]))
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    edges = [
        (r12.max(), '#f4b6b6', 'R4: radial speed limit'),
        (radius_at['outer'], '#b8e0b8', 'R1: smooth'),
        (radius_at['inner'], '#f7dca0', 'R3: tangential speed limit'),
        (bench.blind_radius, '#555555', 'R2: blind zone'),
    ]
    for radius, color, label in edges:
        ax.add_patch(
            plt.Circle(
                (0, 0), radius * 1e3, color=color, label=f'{label} (< {radius * 1e3:.1f} mm)'
            )
        )
    lim = r12.max() * 1.05e3
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect('equal')
    ax.set_xlabel('x on the target plane [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_title(
        f'Tracking regions, D2 = {system.target_distance * 1e3:.0f} mm, 150 deg/s, 50 mm/s'
    )
    ax.legend(fontsize=7, loc='upper right')
    fig.tight_layout()
    fig.savefig(out / 'fig12_tracking_region.png', dpi=100)
    plt.close(fig)
    lines += [
        f'Fig. 12 for the bench (150 deg/s motors, 50 mm/s, D2 = {system.target_distance:g} m, exact '
        f'model): R2 blind zone r < {bench.blind_radius * 1e3:.2f} mm; R3 up to rho_i = '
        f'{math.degrees(bench.rho_inner):.3f} deg (r = {radius_at["inner"] * 1e3:.1f} mm); R1 up to '
        f'rho_o = {math.degrees(bench.rho_outer):.3f} deg (r = {radius_at["outer"] * 1e3:.1f} mm); '
        f'R4 to rho_max = {math.degrees(bench.rho_max):.3f} deg.',
        '',
        '![](fig12_tracking_region.png)',
        '',
    ]
    comparison = paper_comparison(system)
    _csv(
        out / 'sec32_paper_comparison.csv',
        ['quantity', 'paper', 'exact', 'far_field', 'note'],
        [[r['quantity'], r['paper'], r['exact'], r['far_field'], r['note']] for r in comparison],
    )
    lines += [
        '## Fig. 11, 12 and the case example of Sec. 3.2',
        '',
        'Definitions in `risley_core/apps/analysis.py`: Δω/v_r = 1/|dR/dΔ|, ω/v_t = 1/R with R the '
        "boresight's radius on the target plane; limits 2 ω_max / v_max and ω_max / v_max. "
        "'exact' uses the traced hit point, 'far-field' R = D2 tan ρ (exit offset ignored).",
        '',
        '| quantity | paper | ours, exact | ours, far-field | far-field vs paper | note |',
        '|---|---|---|---|---|---|',
    ]
    for r in comparison:
        rel = (r['far_field'] - r['paper']) / r['paper']
        lines.append(
            f'| {r["quantity"]} | {r["paper"]:.5g} | {r["exact"]:.5g} | {r["far_field"]:.5g} | '
            f'{rel:+.2%} | {r["note"]} |'
        )
    lines += ['', FINDINGS, '', '![](fig11_speed_ratios.png)', '']
    report = out / 'report.md'
    report.write_text('\n'.join(lines) + '\n')
    progress(f'report: {report}')
    return report


FINDINGS = """What the comparison shows (measured, nothing fitted):

* rho_max = 10.48 deg and the limit 0.05233 rad/mm agree; 0.05233 is 2 x 50 rpm / 200 mm/s
  with pi taken as 3.14 (0.05236 with the exact pi): a rounding in the paper.
* The paper's rho_o and rho_i follow the far-field model R = D2 tan(rho): at D2 = 500 mm it
  gives 9.569 and 4.371 deg (paper 9.57, 4.371) while the exact trace, which adds the 4..5 mm
  exit-point offset, gives about 9.67 and 4.11 deg.
* The values the paper lists for D2 = 1000 and 1500 mm (10.38 / 1.461 and 10.44 / 0.88 deg)
  are, to their last digit, the far-field values at D2 = 1500 and 2500 mm (10.383 / 1.459
  and 10.445 / 0.876 deg). At the stated distances the model gives 10.26 / 2.19 and
  10.38 / 1.46 deg. We read this as mislabelled distances in the paper.
* The bench range 0.37 .. 10.46 deg of Sec. 4 is not reproduced with the stated 150 deg/s
  motors, 50 mm/s and D2 = 1000 mm (1.04 .. 10.43 deg exact, 1.09 .. 10.43 far-field).
  Its 10.46 deg matches 50 rpm motors at 1000 mm (10.466 deg) and its 0.37 deg 50 rpm
  at 1500 mm (0.365 deg far-field): the paper seems to have reused the case example's
  motor speed, and its rho_i the shifted distance.  We adjust nothing to match.
* Sec. 2.3: at (135, 135) deg the x and y parts of each derivative are equal in size
  (the ray lies in the principal section, as the paper says); eta_fa is in 1/m and
  eta_fm in m/m, so "less influence on the beam than on the exit point" holds in the
  paper's millimetre units (0.0025 /mm against 0.30 mm/mm at f = 16 mm).  At (90, 90)
  deg eta_alpha_ax is zero (its minimum) and eta_alpha_ay is within 1.1 % of its largest
  value over the map (largest at (270, 270) deg for this off-centre pixel)."""
