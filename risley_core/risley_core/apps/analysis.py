"""
`risley analyze`: the paper's analyses (Sec. 2.3, 3.1, 3.2) as figures, tables and a report.

The computations are `risley_core.studies`; this module only runs them at the paper's
settings, plots (matplotlib), writes CSV and assembles `report.md`.  One function per figure:
each writes its files and returns its part of the report and the values the findings quote,
so every number in the report is computed in the same run.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
from risley_core.apps.arguments import add_common
from risley_core.optics.geometry import System
from risley_core.optics.trace import trace_batch
from risley_core.studies.exit_point import (
    exit_offset_curve,
    exit_offset_extremes,
    exit_offset_map,
    with_prisms,
)
from risley_core.studies.regions import (
    paper_comparison,
    radius_at_pitch,
    speed_ratios,
    tracking_region,
)
from risley_core.studies.sensitivity import sensitivities

__all__ = ['write_report', 'add_arguments', 'main']

BENCH_MOTOR_SPEED = math.radians(150.0)  # [rad/s], Sec. 4
BENCH_TARGET_SPEED = 0.05  # [m/s], Sec. 4.2
SENSITIVITY_ANGLES = (math.radians(135.0), math.radians(135.0))  # Fig. 4, 5
SENSITIVITY_PIXEL = (100, 100)  # (du, dv) [px] from the principal point, Fig. 4-6


class _Output:
    """The report's folder: CSV and PNG files in it, and the markdown lines collected."""

    def __init__(self, folder: Path, plt):
        self.folder = folder
        self.plt = plt
        self.lines: list[str] = []

    def csv(self, name: str, header, rows) -> None:
        """Write one CSV table."""
        with open(self.folder / name, 'w', newline='') as handle:
            writer = csv.writer(handle)
            writer.writerow(header)
            writer.writerows(rows)

    def figure(self, name: str, fig, dpi: int = 100) -> None:
        """Save and close one figure."""
        fig.tight_layout()
        fig.savefig(self.folder / name, dpi=dpi)
        self.plt.close(fig)

    def text(self, *lines: str) -> None:
        """Append markdown lines."""
        self.lines.extend(lines)


def _sensitivity_curves(system: System, out: _Output) -> dict:
    """Fig. 4, 5: the derivatives over f and over alpha at (135, 135) deg."""
    plt = out.plt
    t1, t2 = SENSITIVITY_ANGLES
    du, dv = SENSITIVITY_PIXEL
    fs = np.linspace(0.008, 0.05, 85)
    sf = sensitivities(system, t1, t2, du, dv, 'f', f=fs)
    alphas = np.radians(np.linspace(2.0, 20.0, 91))
    sa = sensitivities(system, t1, t2, du, dv, 'alpha', alpha=alphas)
    out.csv('fig4_sensitivity_f.csv', ['f_m', 'dxa4_df', 'dya4_df', 'dxm4_df', 'dym4_df'],
            np.column_stack([fs, *sf]))
    out.csv('fig5_sensitivity_alpha.csv',
            ['alpha_deg', 'dxa4_da', 'dya4_da', 'dxm4_da', 'dym4_da'],
            np.column_stack([np.degrees(alphas), *sa]))
    for name, x, label, ds, unit in (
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
            a.set_xlabel(label)
            a.legend(fontsize=8)
        out.figure(name, fig)
    i16 = int(np.argmin(np.abs(fs - 0.016)))
    at16 = [abs(s[i16]) for s in sf]
    out.text(
        '## Fig. 4, 5: sensitivity of the inverse trace',
        '',
        f'At f = 16 mm: η_fax = {at16[0]:.4g} /m, η_fay = {at16[1]:.4g} /m, '
        f'η_fmx = {at16[2]:.4g}, η_fmy = {at16[3]:.4g} (m/m). '
        'The paper gives these only as curves; its statements are checked in '
        '`test_analysis.py`: the x and y parts are about equal at (135, 135) deg, all fall as '
        'f grows.',
        '',
        '![](fig4_sensitivity_f.png)',
        '',
        '![](fig5_sensitivity_alpha.png)',
        '',
    )
    return {'eta_fax_per_mm': at16[0] * 1e-3, 'eta_fmx': at16[2]}


def _sensitivity_maps(system: System, out: _Output) -> dict:
    """Fig. 6: the eight derivatives over both prism orientations."""
    plt = out.plt
    du, dv = SENSITIVITY_PIXEL
    grid = np.radians(np.arange(0.0, 361.0, 3.0))
    t1, t2 = np.meshgrid(grid, grid, indexing='ij')
    maps_f = sensitivities(system, t1, t2, du, dv, 'f')
    maps_a = sensitivities(system, t1, t2, du, dv, 'alpha')
    names = ['η_fax', 'η_fay', 'η_fmx', 'η_fmy', 'η_αax', 'η_αay', 'η_αmx', 'η_αmy']
    fig, axes = plt.subplots(2, 4, figsize=(16, 7.5))
    for ax, name, m in zip(axes.ravel(), names, [*maps_f, *maps_a]):
        im = ax.pcolormesh(np.degrees(grid), np.degrees(grid), np.abs(m).T, shading='auto')
        ax.set_title(name)
        ax.set_xlabel('θr10 [deg]')
        ax.set_ylabel('θr20 [deg]')
        fig.colorbar(im, ax=ax)
    out.figure('fig6_sensitivity_maps.png', fig, dpi=90)
    out.csv('fig6_sensitivity_maps.csv', ['theta10_deg', 'theta20_deg', *names],
            np.column_stack([np.degrees(t1).ravel(), np.degrees(t2).ravel(),
                             *[np.abs(m).ravel() for m in (*maps_f, *maps_a)]]))
    out.text('## Fig. 6: maps over the prism orientations', '', '![](fig6_sensitivity_maps.png)',
             '')
    at90 = sensitivities(system, math.pi / 2, math.pi / 2, du, dv, 'alpha')
    ay = np.abs(maps_a[1])
    i, j = np.unravel_index(int(np.argmax(ay)), ay.shape)
    return {'eta_alpha_ax_at_90': abs(at90[0]),
            'eta_alpha_ay_at_90_vs_max': abs(at90[1]) / float(ay.max()),
            'eta_alpha_ay_max_at_deg': (math.degrees(grid[i]), math.degrees(grid[j]))}


def _exit_offset(system: System, out: _Output) -> dict:
    """Fig. 7: d_m over the emergent direction, over the pitch, and its extremes."""
    plt = out.plt
    deltas = np.linspace(0.0, math.pi, 181)
    rho, dm = exit_offset_curve(system, deltas)
    fig, axes = plt.subplots(1, 4, figsize=(19, 4))
    # (a) over the emergent direction: pitch and azimuth from (Delta, common angle).
    pitch, azimuth, dm_map = exit_offset_map(system, np.linspace(0.0, math.pi, 46),
                                             np.linspace(-math.pi, math.pi, 73))
    pitch_deg = np.degrees(pitch)
    sc = axes[0].scatter(pitch_deg * np.cos(azimuth), pitch_deg * np.sin(azimuth),
                         c=dm_map * 1e3, s=4)
    fig.colorbar(sc, ax=axes[0], label='d_m [mm]')
    axes[0].set_xlabel('ρ_x [deg]')
    axes[0].set_ylabel('ρ_y [deg]')
    axes[0].set_aspect('equal')
    # (b) over the pitch, for several plane separations D1.
    for d1 in (0.045, 0.067, 0.1, 0.15):
        largest_pitch, curve = exit_offset_curve(with_prisms(system, plane_separation=d1),
                                                 deltas)
        axes[1].plot(np.degrees(largest_pitch), curve * 1e3, label=f'D1 = {d1 * 1e3:.0f} mm')
    axes[1].set_xlabel('pitch ρ [deg]')
    axes[1].set_ylabel('d_m [mm]')
    axes[1].legend(fontsize=8)
    # (c, d) the extremes over the wedge angle and the thin-end thickness.
    extremes = []
    for ax, key, values, label in (
        (axes[2], 'wedge_angle', np.radians(np.linspace(4, 16, 25)), 'α [deg]'),
        (axes[3], 'thin_end_thickness', np.linspace(0.002, 0.015, 27), 'd0 [mm]'),
    ):
        largest, smallest = exit_offset_extremes(system, key, values)
        extremes += [(key, float(v), hi, lo) for v, hi, lo in zip(values, largest, smallest)]
        x = np.degrees(values) if key == 'wedge_angle' else values * 1e3
        ax.plot(x, largest * 1e3, label='d_m,max')
        ax.plot(x, smallest * 1e3, label='d_m,min')
        ax.set_xlabel(label)
        ax.set_ylabel('d_m [mm]')
        ax.legend(fontsize=8)
    out.figure('fig7_exit_offset.png', fig)
    out.csv('fig7_exit_offset.csv', ['delta_rad', 'pitch_deg', 'dm_m'],
            np.column_stack([deltas, np.degrees(rho), dm]))
    out.csv('fig7_exit_offset_extremes.csv', ['parameter', 'value', 'dm_max_m', 'dm_min_m'],
            extremes)
    out.text(
        '## Fig. 7: exit-point offset d_m',
        '',
        f'd_m runs from {dm.min() * 1e3:.3f} mm (ρ = 0, Δ = π: the pair as a tilted parallel '
        f'plate) to {dm.max() * 1e3:.3f} mm (ρ = ρ_max); the paper: about 5 mm. It depends on '
        'the pitch alone (rotational symmetry), grows with D1 and α and shrinks as d0 grows, as '
        'the paper states.',
        '',
        '![](fig7_exit_offset.png)',
        '',
    )
    return {'dm_min_mm': float(dm.min()) * 1e3, 'dm_max_mm': float(dm.max()) * 1e3}


def _spiral(system: System, out: _Output) -> dict:
    """Fig. 9: a spiral of targets at D2, solved two-step and by IRM."""
    from risley_core.apps.demo import run_spiral, spiral_targets
    from risley_core.optics.solve import Solver

    plt = out.plt
    solver = Solver(system.prisms)
    annulus = solver.annulus(system.target_distance)
    targets = spiral_targets(
        system, 2 * annulus.inner_radius, 0.95 * annulus.outer_radius, 4.0, 200
    )
    spiral = run_spiral(system, solver, targets)
    hits = {}
    for method in ('two-step', 'irm'):
        points = []
        for target in targets:
            s = solver.solve(tuple(target), method=method)
            points.append(trace_batch(system.prisms, s.theta1, s.theta2,
                                      system.target_distance).target_point[:2])
        hits[method] = np.array(points) * 1e3
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5))
    a1.plot(targets[:, 0] * 1e3, targets[:, 1] * 1e3, 'k:', label='target path')
    a1.plot(hits['two-step'][:, 0], hits['two-step'][:, 1], label='I: two-step')
    a1.plot(hits['irm'][:, 0], hits['irm'][:, 1], '--', label='II: IRM')
    a1.set_aspect('equal')
    a1.set_xlabel('x [mm]')
    a1.set_ylabel('y [mm]')
    a1.legend(fontsize=8)
    a2.plot([r['two_step_error'] * 1e3 for r in spiral], label='two-step')
    a2.plot([r['irm_error'] * 1e3 for r in spiral], label='IRM')
    a2.set_xlabel('point along the spiral')
    a2.set_ylabel('miss on the target plane [mm]')
    a2.legend(fontsize=8)
    out.figure('fig9_spiral.png', fig)
    out.csv('fig9_spiral.csv', list(spiral[0]), [list(r.values()) for r in spiral])
    iterations = [r['irm_iterations'] for r in spiral]
    two_step = [r['two_step_error'] * 1e3 for r in spiral]
    out.text(
        '## Fig. 9: two-step against IRM, D2 = 1 m',
        '',
        f'Two-step miss {min(two_step):.2f} .. {max(two_step):.2f} mm; IRM miss at most '
        f'{max(r["irm_error"] for r in spiral) * 1e9:.1f} nm in {min(iterations)} .. '
        f'{max(iterations)} iterations (paper: fewer than nine).',
        '',
        '![](fig9_spiral.png)',
        '',
    )
    return {}


def _speed_ratios(system: System, out: _Output) -> dict:
    """Fig. 11: the radial and tangential speed ratios over the pitch."""
    plt = out.plt
    deltas = np.linspace(1e-4, math.pi - 1e-4, 4000)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2))
    for d2 in (0.5, 1.0, 1.5):
        pitch, _, radial, tangential = speed_ratios(system, d2, deltas)
        a1.semilogy(np.degrees(pitch), radial * 1e-3, label=f'D2 = {d2 * 1e3:.0f} mm')
        a2.semilogy(np.degrees(pitch), tangential * 1e-3, label=f'D2 = {d2 * 1e3:.0f} mm')
    a1.set_ylabel('Δω_r / v_r [rad/mm]')
    a2.set_ylabel('ω_r / v_t [rad/mm]')
    for a in (a1, a2):
        a.set_xlabel('pitch ρ [deg]')
        a.legend(fontsize=8)
    out.figure('fig11_speed_ratios.png', fig)
    return {}


def _tracking_region(system: System, out: _Output) -> dict:
    """Fig. 12: the tracking regions on the bench's target plane (150 deg/s, 50 mm/s)."""
    plt = out.plt
    d2 = system.target_distance
    bench = tracking_region(system, d2, BENCH_MOTOR_SPEED, BENCH_TARGET_SPEED)
    inner, outer, largest = radius_at_pitch(
        system, d2, [bench.rho_inner, bench.rho_outer, bench.rho_max]
    )
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    for radius, color, label in (
        (largest, '#f4b6b6', 'R4: radial speed limit'),
        (outer, '#b8e0b8', 'R1: smooth'),
        (inner, '#f7dca0', 'R3: tangential speed limit'),
        (bench.blind_radius, '#555555', 'R2: blind zone'),
    ):
        ax.add_patch(plt.Circle((0, 0), radius * 1e3, color=color,
                                label=f'{label} (< {radius * 1e3:.1f} mm)'))
    lim = largest * 1.05e3
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect('equal')
    ax.set_xlabel('x on the target plane [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_title(f'Tracking regions, D2 = {d2 * 1e3:.0f} mm, 150 deg/s, 50 mm/s')
    ax.legend(fontsize=7, loc='upper right')
    out.figure('fig12_tracking_region.png', fig)
    out.text(
        f'Fig. 12 for the bench (150 deg/s motors, 50 mm/s, D2 = {d2:g} m, exact model): R2 '
        f'blind zone r < {bench.blind_radius * 1e3:.2f} mm; R3 up to rho_i = '
        f'{math.degrees(bench.rho_inner):.3f} deg (r = {inner * 1e3:.1f} mm); R1 up to rho_o = '
        f'{math.degrees(bench.rho_outer):.3f} deg (r = {outer * 1e3:.1f} mm); R4 to rho_max = '
        f'{math.degrees(bench.rho_max):.3f} deg.',
        '',
        '![](fig12_tracking_region.png)',
        '',
    )
    return {}


def _comparison(system: System, out: _Output) -> dict:
    """Tabulate the numbers of Sec. 3.2 and 4 beside ours, exact and far-field."""
    rows = paper_comparison(system)
    out.csv('sec32_paper_comparison.csv', ['quantity', 'paper', 'exact', 'far_field', 'note'],
            [[r['quantity'], r['paper'], r['exact'], r['far_field'], r['note']] for r in rows])
    out.text(
        '## Fig. 11, 12 and the case example of Sec. 3.2',
        '',
        'Definitions in `risley_core/studies/regions.py`: Δω/v_r = 1/|dR/dΔ|, ω/v_t = 1/R with '
        "R the boresight's radius on the target plane; limits 2 ω_max / v_max and "
        "ω_max / v_max. 'exact' uses the traced hit point, 'far-field' R = D2 tan ρ (exit "
        'offset ignored).',
        '',
        '| quantity | paper | ours, exact | ours, far-field | far-field vs paper | note |',
        '|---|---|---|---|---|---|',
    )
    for r in rows:
        rel = (r['far_field'] - r['paper']) / r['paper']
        out.text(f'| {r["quantity"]} | {r["paper"]:.5g} | {r["exact"]:.5g} | '
                 f'{r["far_field"]:.5g} | {rel:+.2%} | {r["note"]} |')
    return {'comparison': {r['quantity']: r for r in rows}}


def _largest_difference(rows) -> float:
    """Return the largest |far-field - paper| / paper over comparison rows."""
    return max(abs(r['far_field'] - r['paper']) / r['paper'] for r in rows)


def _findings(values: dict) -> str:
    """Return what the comparison shows, every number from this run's `values`."""
    c = values['comparison']

    def both(quantity: str, model: str = 'far_field') -> str:
        return (f"{c['rho_o' + quantity][model]:.3f} / {c['rho_i' + quantity][model]:.3f}")

    limit = c['2 omega_max / v_max, 50 rpm, 200 mm/s [rad/mm]']
    b150 = 'bench, 150 deg/s, 50 mm/s, D2 = 1000 mm: '
    b50_1000 = c['bench, 50 rpm, 50 mm/s, D2 = 1000 mm: rho_o [deg]']
    b50_1500 = c['bench, 50 rpm, 50 mm/s, D2 = 1500 mm: rho_i [deg]']
    r150 = {k: c[b150 + k + ' [deg]'] for k in ('rho_i', 'rho_o')}
    ay_max = values['eta_alpha_ay_max_at_deg']
    zero = ' (zero to rounding: its minimum)' if values['eta_alpha_ax_at_90'] < 1e-12 else ''
    moved = [r for q, r in c.items() if ' at D2 = ' in q]
    stated = [c[f'{k}, D2 = {d} mm [deg]'] for k in ('rho_o', 'rho_i') for d in (1000, 1500)]
    moved_off, stated_off = _largest_difference(moved), _largest_difference(stated)
    shifted = f'are within {moved_off:.1%} of'
    reading = (' We read this as mislabelled distances in the paper.'
               if moved_off < 0.1 * stated_off else '')
    return '\n'.join([
        'What the comparison shows (measured in this run, nothing fitted):',
        '',
        f"* rho_max = {c['rho_max [deg]']['exact']:.2f} deg and the limit "
        f"{limit['exact']:.5f} rad/mm agree with the paper's 10.48 deg and 0.05233; 0.05233 "
        f'is 2 x 50 rpm / 200 mm/s with pi taken as 3.14 ({4 * math.pi * 50 / 60 / 200:.5f} '
        'with the exact pi): a rounding in the paper.',
        "* The paper's rho_o and rho_i follow the far-field model R = D2 tan(rho): at D2 = "
        f"500 mm it gives {both(', D2 = 500 mm [deg]')} deg (paper 9.57 / 4.371) while the "
        'exact trace, which adds the exit-point offset, gives '
        f"{both(', D2 = 500 mm [deg]', 'exact')} deg.",
        '* The values the paper lists for D2 = 1000 and 1500 mm (10.38 / 1.461 and 10.44 / '
        f'0.88 deg) {shifted} the far-field values at D2 = 1500 and 2500 mm '
        f"({both(' at D2 = 1500 mm [deg]')} and {both(' at D2 = 2500 mm [deg]')} deg); at "
        f"the stated distances the model gives {both(', D2 = 1000 mm [deg]')} and "
        f"{both(', D2 = 1500 mm [deg]')} deg (up to {stated_off:.0%} off).{reading}",
        '* The bench range 0.37 .. 10.46 deg of Sec. 4, against the stated 150 deg/s motors, '
        f"50 mm/s and D2 = 1000 mm: {r150['rho_i']['exact']:.2f} .. "
        f"{r150['rho_o']['exact']:.2f} deg exact, {r150['rho_i']['far_field']:.2f} .. "
        f"{r150['rho_o']['far_field']:.2f} far-field. With 50 rpm motors rho_o at 1000 mm "
        f"is {b50_1000['exact']:.3f} deg and rho_i at 1500 mm {b50_1500['far_field']:.3f} deg "
        "far-field: the paper may have reused the case example's motor speed. We adjust "
        'nothing to match.',
        '* Sec. 2.3: at (135, 135) deg the x and y parts of each derivative are equal in size '
        '(the ray lies in the principal section, as the paper says); eta_fa is in 1/m and '
        'eta_fm in m/m, so "less influence on the beam than on the exit point" holds in the '
        f"paper's millimetre units (eta_fax {values['eta_fax_per_mm']:.2g} /mm against eta_fmx "
        f"{values['eta_fmx']:.2g} mm/mm at f = 16 mm). At (90, 90) deg eta_alpha_ax is "
        f"{values['eta_alpha_ax_at_90']:.1g} /rad{zero} and eta_alpha_ay is "
        f"{values['eta_alpha_ay_at_90_vs_max']:.1%} of its largest value over the map "
        f'(largest at ({ay_max[0]:.0f}, {ay_max[1]:.0f}) deg for this off-centre pixel).',
    ])


SECTIONS = (
    ('Fig. 4/5: sensitivities to f and alpha at (135, 135) deg, (du, dv) = (100, 100) px',
     _sensitivity_curves),
    ('Fig. 6: sensitivity maps over both prism orientations', _sensitivity_maps),
    ('Fig. 7: the exit-point offset', _exit_offset),
    ('Fig. 9: spiral, two-step against IRM', _spiral),
    ('Fig. 11: speed ratios', _speed_ratios),
    ('Fig. 12: tracking regions', _tracking_region),
    ('Sec. 3.2: the paper beside ours', _comparison),
)


def write_report(system: System, out: Path, progress=print) -> Path:
    """
    Compute every analysis, write CSV + PNG into `out` and `out/report.md`.

    Returns
    -------
    Path
        The report's path.

    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    report = _Output(out, plt)
    report.text("# risley analyze: the paper's analyses reproduced", '',
                'All derivatives by complex step (exact to rounding). Units as labelled.', '')
    values: dict = {}
    for title, section in SECTIONS:
        progress(title)
        values.update(section(system, report))
    report.text('', _findings(values), '', '![](fig11_speed_ratios.png)', '')
    path = out / 'report.md'
    path.write_text('\n'.join(report.lines) + '\n')
    progress(f'report: {path}')
    return path


def main(args) -> int:
    """Run `risley analyze`: write the report into `args.output`; return the exit status."""
    from risley_core.config.files import load_config

    system, _ = load_config(args.config)
    report = write_report(
        system, Path(args.output), progress=lambda m: print(f'[analyze] {m}', flush=True)
    )
    print(f'wrote {report} and its figures (PNG) and tables (CSV)')
    return 0


HELP = "the paper's analyses (Fig. 4-7, 9, 11, 12, Sec. 3.2) as a report"
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    """Add the flags of `risley analyze` to the parser `p`."""
    add_common(p)
    p.add_argument('--output', default='output/analysis', help='output folder')
