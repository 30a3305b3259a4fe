"""`risley demo`: the paper's Fig. 9 spiral, two-step against IRM at D2 = 1 m."""

from __future__ import annotations

import csv
import json
import math
import statistics
import time

import numpy as np
from risley_core.apps.arguments import add_common
from risley_core.optics.trace import trace


def spiral_targets(system, inner: float, outer: float, turns: float, count: int) -> np.ndarray:
    """Archimedean spiral on the target plane from radius `inner` to `outer` [m]."""
    s = np.linspace(0.0, 1.0, count)
    radius = inner + (outer - inner) * s
    angle = 2.0 * math.pi * turns * s
    z = np.full(count, system.target_plane_z)
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle), z])


def run_spiral(system, solver, targets) -> list[dict]:
    """Per target: boresight miss of each method (solution set 1) and IRM passes."""
    rows = []
    d2 = system.target_distance
    for x, y, z in targets:
        row = {'x': x, 'y': y}
        for method in ('first-order', 'two-step', 'irm', 'exact'):
            start = time.perf_counter()
            sol = solver.solve((x, y, z), method=method)
            elapsed = time.perf_counter() - start
            # Score every method by an independent forward trace of its angles.
            hit = trace(system.prisms, sol.theta1, sol.theta2, d2).target_point
            key = method.replace('-', '_')
            row[f'{key}_error'] = float(math.hypot(hit[0] - x, hit[1] - y))
            row[f'{key}_iterations'] = sol.iterations
            row[f'{key}_time'] = elapsed
            row[f'{key}_status'] = sol.status
        rows.append(row)
    return rows


def main(args) -> int:
    """`risley demo`: run the spiral, print (or write) the comparison; return the exit status."""
    from risley_core.config.files import load_config

    system, solver = load_config(args.config)
    annulus = solver.annulus(system.target_distance)
    outer = args.outer if args.outer is not None else 0.95 * annulus.outer_radius
    inner = args.inner if args.inner is not None else 2.0 * annulus.inner_radius
    targets = spiral_targets(system, inner, outer, args.turns, args.points)
    rows = run_spiral(system, solver, targets)
    if args.csv:
        with open(args.csv, 'w', newline='') as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)

    def col(name):
        return np.array([r[name] for r in rows])

    summary = {
        'distance': system.target_distance,
        'points': len(rows),
        'spiral_radius': [inner, outer],
        'blind_zone_radius': annulus.inner_radius,
        'outer_radius': annulus.outer_radius,
        'max_pitch_deg': math.degrees(annulus.max_pitch),
        'two_step_error_max': float(col('two_step_error').max()),
        'two_step_error_mean': float(col('two_step_error').mean()),
        'first_order_error_max': float(col('first_order_error').max()),
        'irm_error_max': float(col('irm_error').max()),
        'irm_iterations_max': int(col('irm_iterations').max()),
        'irm_iterations_mean': float(col('irm_iterations').mean()),
        'exact_error_max': float(col('exact_error').max()),
        'irm_time_median': statistics.median(col('irm_time')),
        'exact_time_median': statistics.median(col('exact_time')),
    }
    if args.json:
        print(json.dumps(summary))
        return 0
    print(
        f'Fig. 9: spiral target path at D2 = {system.target_distance:g} m, {len(rows)} points, '
        f'radius {inner * 1e3:.1f} .. {outer * 1e3:.1f} mm, {args.turns:g} turns'
    )
    print(
        f'reachable annulus: blind zone r < {annulus.inner_radius * 1e3:.3f} mm, '
        f'outer edge r = {annulus.outer_radius * 1e3:.2f} mm '
        f'(max pitch {math.degrees(annulus.max_pitch):.3f} deg)'
    )
    print('boresight miss on the target plane (solution set 1, checked by forward trace):')
    header = (
        f'{"x [mm]":>9} {"y [mm]":>9} {"first-order":>12} {"two-step":>10} '
        f'{"IRM":>10} {"IRM it":>6} {"exact":>10}'
    )
    print(header)
    step = max(1, len(rows) // 16)
    for r in rows[::step]:
        print(
            f'{r["x"] * 1e3:9.2f} {r["y"] * 1e3:9.2f} {r["first_order_error"] * 1e3:9.3f} mm'
            f' {r["two_step_error"] * 1e3:7.3f} mm {r["irm_error"] * 1e9:7.2f} nm'
            f' {r["irm_iterations"]:6d} {r["exact_error"] * 1e9:7.3f} nm'
        )
    print(
        f'two-step error: max {summary["two_step_error_max"] * 1e3:.3f} mm, '
        f'mean {summary["two_step_error_mean"] * 1e3:.3f} mm '
        '(the exit-point shift it neglects)'
    )
    print(
        f'IRM error: max {summary["irm_error_max"] * 1e9:.2f} nm (tolerance '
        f'{solver.tolerance * 1e9:.0f} nm); iterations max {summary["irm_iterations_max"]}, '
        f'mean {summary["irm_iterations_mean"]:.2f} (paper: fewer than nine)'
    )
    print(f'exact (default) error: max {summary["exact_error_max"] * 1e9:.3f} nm')
    print(
        f'median solve time: exact {summary["exact_time_median"] * 1e6:.1f} us, '
        f'IRM {summary["irm_time_median"] * 1e6:.1f} us (see `risley bench`)'
    )
    return 0


HELP = "the paper's Fig. 9 spiral: two-step vs IRM"
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    """Add the flags of `risley demo` to the parser `p`."""
    add_common(p)
    p.add_argument('--points', type=int, default=200, help='points on the spiral')
    p.add_argument('--turns', type=float, default=4.0, help='turns of the spiral')
    p.add_argument('--inner', type=float, default=None, help='start radius [m]')
    p.add_argument('--outer', type=float, default=None, help='end radius [m]')
    p.add_argument('--csv', metavar='FILE', help='write every point to a CSV file')
