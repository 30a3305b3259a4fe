"""
`risley bench`: time one inverse solve, default and IRM, beside scipy's least_squares.

All three on the same problem, all measured in this run.
"""

from __future__ import annotations

import json
import math
import statistics
import time

import numpy as np


def _median_time(fn, targets, repeats: int) -> float:
    times = []
    for target in targets:
        fn(target)  # warm the caches (annulus) before timing
        start = time.perf_counter()
        for _ in range(repeats):
            fn(target)
        times.append((time.perf_counter() - start) / repeats)
    return statistics.median(times)


def run(system, solver, count: int = 50, repeats: int = 20, seed: int = 1) -> dict:
    """
    Time `solver` on `count` random reachable targets at the system's D2.

    Parameters
    ----------
    system
        the system (its D2 and prisms).
    solver
        the solver timed; its "exact" and "irm" methods.
    count : int
        random targets, uniform in radius over the annulus (edges kept clear).
    repeats : int
        solves per target for the timing (IRM a quarter, least_squares a tenth).
    seed : int
        of the random targets.

    Returns
    -------
    dict
        {"exact_s", "irm_s", "least_squares_s": median time of one solve [s], "..._max_residual_m":
        largest miss [m], "speedup_vs_least_squares", "targets"}.

    """
    from risley_core.optics.snell import SCALAR
    from risley_core.optics.trace import prism_constants, trace_components
    from scipy.optimize import least_squares

    annulus = solver.annulus(system.target_distance)
    rng = np.random.default_rng(seed)
    radius = rng.uniform(1.5 * annulus.inner_radius, 0.95 * annulus.outer_radius, count)
    angle = rng.uniform(-math.pi, math.pi, count)
    z = system.target_plane_z
    targets = [(r * math.cos(a), r * math.sin(a), z) for r, a in zip(radius, angle)]
    k = prism_constants(system.prisms)

    def miss(theta, target):
        out = trace_components(
            k,
            math.cos(theta[0]),
            math.sin(theta[0]),
            math.cos(theta[1]),
            math.sin(theta[1]),
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            z,
            SCALAR,
        )
        return [out[12] - target[0], out[13] - target[1]]

    def scipy_solve(target):
        start = solver.solve(target, method='first-order')  # same kind of initial guess
        return least_squares(
            miss, [start.theta1, start.theta2], args=(target,), xtol=1e-15, ftol=1e-15, gtol=1e-15
        )

    results = {
        'exact_s': _median_time(lambda t: solver.solve(t), targets, repeats),
        'irm_s': _median_time(
            lambda t: solver.solve(t, method='irm'), targets, max(1, repeats // 4)
        ),
        'least_squares_s': _median_time(scipy_solve, targets, max(1, repeats // 10)),
    }
    results['exact_max_residual_m'] = max(solver.solve(t).residual for t in targets)
    results['irm_max_residual_m'] = max(solver.solve(t, method='irm').residual for t in targets)
    results['least_squares_max_residual_m'] = max(
        float(np.hypot(*scipy_solve(t).fun)) for t in targets
    )
    results['speedup_vs_least_squares'] = results['least_squares_s'] / results['exact_s']
    results['targets'] = count
    return results


def main(args) -> int:
    """`risley bench`: run and print the timings; return the exit status."""
    from risley_core.config.files import load_config

    system, solver = load_config(args.config)
    r = run(system, solver, args.targets, args.repeats)
    if args.json:
        print(json.dumps(r))
        return 0
    print(
        f'inverse solve at D2 = {system.target_distance:g} m, median over {r["targets"]} '
        f'random reachable targets (tolerance {solver.tolerance * 1e9:.0f} nm)'
    )
    print(
        f'  exact (default):        {r["exact_s"] * 1e6:9.1f} us   max miss '
        f'{r["exact_max_residual_m"] * 1e9:.3g} nm'
    )
    print(
        f'  IRM (paper):            {r["irm_s"] * 1e6:9.1f} us   max miss '
        f'{r["irm_max_residual_m"] * 1e9:.3g} nm'
    )
    print(
        f'  scipy least_squares:    {r["least_squares_s"] * 1e6:9.1f} us   max miss '
        f'{r["least_squares_max_residual_m"] * 1e9:.3g} nm'
    )
    print(
        f'  default is {r["speedup_vs_least_squares"]:.1f}x faster than least_squares '
        '(target: <= 50 us and >= 20x)'
    )
    return 0


def register(sub, add_common) -> None:
    """Add the `bench` subcommand to the subparsers `sub` (`add_common`: --config, --json)."""
    p = sub.add_parser('bench', help='benchmark of the inverse solvers', description=__doc__)
    add_common(p)
    p.add_argument('--targets', type=int, default=50)
    p.add_argument('--repeats', type=int, default=20)
    p.set_defaults(func=main)
