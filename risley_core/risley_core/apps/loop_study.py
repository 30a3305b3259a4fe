"""
`risley loop`: the tracking loop in process (`simulation.loop`), for trying tracking settings.

Two studies, each on the perfect model, with the stage limits and the camera of the config:

* dynamic (default): pointing RMSE over every frame for each target estimator on the
  experiment's paths (Q1..Q4 at 50 and 200 mm/s, trapezoidal moves and instantaneous
  corners) and three more (a circle, a figure eight, a zigzag of faster moves), beside the
  lower bound the stage limits allow without foreknowledge of corners
  (`studies.bounds.causal_corner_bound`).  The Kalman defaults (`tracker.jerk_density`,
  `tracker.estimator_gate`) were chosen on these seven paths
  (docs/results.md#the-tracking-loop-in-process).
* `--jumps D2`: a one-shot static test whose points alternate between near-opposite rims
  of the field of regard at D2, so that jumps leave the view: per jump, whether the marker
  stayed in view, when the error settled below 1 px for good, and the least time the
  stages need for that move (`control.search.move_time`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import numpy as np
from risley_core.apps.arguments import add_common, number
from risley_core.config.files import strict_json
from risley_core.control.estimator import ESTIMATORS
from risley_core.control.search import move_time
from risley_core.control.targets import paper_dynamic_path, TargetPath
from risley_core.control.tracking import TrackerSettings
from risley_core.optics.solve import Solver
from risley_core.simulation.loop import LoopSettings, simulate
from risley_core.studies.bounds import causal_corner_bound
from risley_core.studies.scoring import settle_time

__all__ = ['study_paths', 'dynamic_study', 'jump_points', 'fastest_move', 'stage_limits',
           'jump_study']


def study_paths() -> dict[str, TargetPath]:
    """Return the dynamic study's paths by name."""
    q = paper_dynamic_path()
    return {
        'Q1-Q4 50 mm/s': TargetPath('waypoints', q, speed=0.05, loop=False, acceleration=0.5),
        'Q1-Q4 200 mm/s': TargetPath('waypoints', q, speed=0.2, loop=False, acceleration=0.5),
        'Q1-Q4 50 mm/s, instant corners': TargetPath('waypoints', q, speed=0.05, loop=False),
        'Q1-Q4 200 mm/s, instant corners': TargetPath('waypoints', q, speed=0.2, loop=False),
        'circle r 40 mm, 100 mm/s': TargetPath(
            'circle', center=(0.1, 0.02), radius=0.04, speed=0.1
        ),
        'figure eight 40 mm, 150 mm/s': TargetPath(
            'figure_eight', center=(-0.11, 0.06), radius=0.04, speed=0.15
        ),
        'zigzag 120 mm/s, 1.5 m/s^2': TargetPath(
            'waypoints',
            ((0.12, -0.05), (0.08, 0.03), (0.13, 0.08), (0.06, 0.12)),
            speed=0.12,
            loop=False,
            acceleration=1.5,
        ),
    }


def _start(solver: Solver, system, path: TargetPath) -> tuple[float, float]:
    x, y, _ = path.at(0.0)
    s = solver.solve((x, y, system.target_plane_z))
    return s.theta1, s.theta2


def dynamic_study(
    system, estimators, latency: float, noise: float, limits, only=None
) -> list[dict]:
    """
    Return per path the pointing RMSE [px] of each estimator and the causal lower bound.

    Circle and figure eight start at speed: their first 0.5 s (the acquisition) is left out
    of the RMSE and of the bound.  `only`: the paths whose names contain one of these.
    """
    solver = Solver(system.prisms)
    vmax, amax = limits
    rows = []
    for name, path in study_paths().items():
        if only and not any(key in name for key in only):
            continue
        duration = min(path.duration, 10.0) + 0.5
        skip = 0.5 if path.mode in ('circle', 'figure_eight') else 0.0
        loop = LoopSettings(
            duration=duration, latency=latency, detection_noise=noise, max_velocity=vmax,
            max_acceleration=amax, start_angles=_start(solver, system, path),
        )
        row: dict = {'path': name}
        for estimator in estimators:
            records = simulate(system, system, path, loop, TrackerSettings(
                estimator=estimator, max_velocity=vmax, max_acceleration=amax))
            errors = [r.error_px for r in records if r.stamp >= skip]
            row[estimator] = float(math.sqrt(np.nanmean(np.square(errors))))
        times = np.arange(0.0, duration, 1e-3)
        points = np.array([path.at(t)[:2] for t in times])
        bound = causal_corner_bound(system, solver, times, points, path.corner_times(), vmax,
                                    amax)
        row['causal_bound'] = float(math.sqrt(np.mean(bound.errors_px[times >= skip] ** 2)))
        rows.append(row)
    return rows


def jump_points(solver: Solver, distance: float, count: int = 6, radius: float = 0.9):
    """Return static points alternating between near-opposite rims at `radius` of the edge."""
    r = radius * solver.annulus(distance).outer_radius
    return tuple(
        (r * math.cos((math.pi + 0.3) * k), r * math.sin((math.pi + 0.3) * k))
        for k in range(count + 1)
    )


def fastest_move(solver: Solver, a, b, z: float, limits) -> float:
    """Return the least time [s] the stages need from pointing at a to b (x, y [m]) at z."""
    start, goal = solver.solve((*a, z)), solver.solve((*b, z))
    return min(move_time((start.theta1, start.theta2), g, *limits)
               for g in ((goal.theta1, goal.theta2), goal.alternative))


def stage_limits(parameters: dict) -> tuple[float, float]:
    """Return the stages' velocity [rad/s] and acceleration [rad/s^2] limits of `parameters`."""
    return (math.radians(parameters.get('motor.max_velocity_deg', 150.0)),
            math.radians(parameters.get('motor.max_acceleration_deg', 3000.0)))


def jump_study(system, distance: float, limits, dwell: float = 1.8,
               acquisition=None) -> list[dict]:
    """
    Return per jump of the opposite-rim static test: in view, settled after, fastest move.

    `acquisition`: the tracker's window policy (`AcquisitionSettings`), None: the whole
    sensor throughout.
    """
    bench = dataclasses.replace(system, target_distance=distance)
    solver = Solver(bench.prisms)
    vmax, amax = limits
    path = TargetPath('static', jump_points(solver, distance), dwell=dwell, loop=False)
    records = simulate(
        bench, bench, path,
        LoopSettings(duration=path.duration - 0.01, max_velocity=vmax, max_acceleration=amax,
                     start_angles=_start(solver, bench, path)),
        TrackerSettings(mode='one_shot', max_velocity=vmax, max_acceleration=amax),
        acquisition=acquisition,
    )
    z = bench.target_plane_z
    rows = []
    for i in range(1, len(path.waypoints)):
        frames = [r for r in records if i * dwell <= r.stamp < (i + 1) * dwell]
        settled = settle_time([r.stamp for r in frames], [r.error_px for r in frames],
                              i * dwell)
        fastest = fastest_move(solver, path.waypoints[i - 1], path.waypoints[i], z, limits)
        rows.append({'jump': i, 'in_view': frames[0].detected is not None,
                     'settled_s': settled, 'fastest_move_s': fastest,
                     'final_px': frames[-1].error_px,
                     'windowed_frames': sum(f.windowed for f in frames),
                     'ends_windowed': frames[-1].windowed})
    return rows


def main(args) -> int:
    """Run `risley loop`; return the exit status."""
    from risley_core.config.files import default_config_path, load_config, load_parameters

    config = args.config or default_config_path()
    system, _ = load_config(config)
    parameters = load_parameters(config, 'tracker')
    limits = stage_limits(parameters)
    if args.jumps is not None:
        acquisition = None
        if args.roi is not None:
            from risley_core.imaging import AcquisitionSettings

            acquisition = AcquisitionSettings(roi_size=(args.roi, args.roi))
        rows = jump_study(system, args.jumps, limits, acquisition=acquisition)
        if args.json:
            print(json.dumps(strict_json(rows)))
            return 0
        window = ('' if acquisition is None else
                  f', tracking through a central {args.roi} px window once held')
        print(f'one-shot static test, points on opposite rims at D2 = {args.jumps:g} m{window}')
        print(f'{"jump":>4} {"in view":>8} {"settled [s]":>12} {"fastest move [s]":>17} '
              f'{"final [px]":>11}')
        for r in rows:
            print(f'{r["jump"]:>4} {str(r["in_view"]):>8} {r["settled_s"]:>12.2f} '
                  f'{r["fastest_move_s"]:>17.2f} {r["final_px"]:>11.2f}')
        return 0
    rows = dynamic_study(system, args.estimator, args.latency, args.noise, limits, args.path)
    if not rows:
        print(f'risley loop: no path matches {args.path}; the paths: '
              + '; '.join(study_paths()), file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(strict_json(rows)))
        return 0
    print(f'pointing RMSE [px] over every frame, in process: latency {args.latency * 1e3:.0f} '
          f'ms, detection noise {args.noise:g} px, perfect model')
    print(f'{"path":<34}' + ''.join(f'{e:>10}' for e in args.estimator) + f'{"bound":>10}')
    for r in rows:
        print(f'{r["path"]:<34}' + ''.join(f'{r[e]:>10.3f}' for e in args.estimator)
              + f'{r["causal_bound"]:>10.3f}')
    print('bound: the least the stage limits allow without foreknowledge of corners')
    return 0


HELP = 'the tracking loop in process: estimators, search'
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    """Add the flags of `risley loop` to the parser `p`."""
    add_common(p)
    p.add_argument('--estimator', nargs='+', choices=ESTIMATORS, default=list(ESTIMATORS),
                   help='target estimators to compare')
    p.add_argument('--latency', type=number(0.005, 0.5), default=0.02,
                   help='exposure to command at the motors [s], 0.005 .. 0.5')
    p.add_argument('--noise', type=number(0.0, 10.0), default=0.1,
                   help='detection noise [px], 0 .. 10')
    p.add_argument('--path', nargs='+', metavar='TEXT', default=None,
                   help='only the dynamic paths whose names contain one of these')
    p.add_argument('--jumps', type=number(0.05, 1e3), metavar='D2', default=None,
                   help='instead: the opposite-rim static test at D2 [m]')
    p.add_argument('--roi', type=number(16, 65535, 'px', integer=True), metavar='SIDE',
                   default=None,
                   help='with --jumps: the acquisition policy (tracker.acquisition: roi), '
                   'the whole sensor to acquire, a central SIDE x SIDE window once held')
