"""
`risley ranging`: the measured figures of ranging without a known D2.

The geometry of the two solution sets and of the best pair of orientations on a grid
(baseline, first-order sigma(D2)), and the in-process loop (render + detect) with the
true D2 different from the configured one.  The estimator itself is
`risley_core.control.ranging`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from risley_core.apps.arguments import add_common
from risley_core.config.files import default_config_path, load_config, load_system
from risley_core.control.ranging import observation_rays, triangulate
from risley_core.control.targets import paper_dynamic_path, paper_static_points, TargetPath
from risley_core.control.tracking import Tracker, TrackerSettings
from risley_core.optics.geometry import perturbed, System
from risley_core.optics.solve import Solver
from risley_core.optics.trace import project
from risley_core.simulation.loop import LoopSettings, simulate

__all__ = ['ranging_study', 'pair_for_target', 'add_arguments', 'main']


def pair_for_target(system: System, solver, point, current=None):
    """Return both solution sets of pointing at `point`: ((theta1, theta2), (theta1', theta2'))."""
    sol = solver.solve(point, current=current)
    return (sol.theta1, sol.theta2), tuple(sol.alternative)


def _best_pair_search(system: System, point, steps: int = 48):
    """
    Find the pair of rays with the largest exit-point baseline that image `point`.

    Searched over a grid of prism orientations where `point` is imaged; returns (baseline [m],
    parallax [rad], observations), or None when fewer than two orientations image it.
    """
    cam = system.camera
    grid = np.linspace(-math.pi, math.pi, steps, endpoint=False)
    seen = []
    for t1 in grid:
        for t2 in grid:
            p = project(system, point, float(t1), float(t2))
            if not cam.in_image(p):
                continue
            seen.append((p[0], p[1], float(t1), float(t2)))
    if len(seen) < 2:
        return None
    a = np.asarray(seen, float)
    o, d = observation_rays(system, a[:, 0], a[:, 1], a[:, 2], a[:, 3])
    mean = d.mean(axis=0)
    mean /= np.linalg.norm(mean)
    perp = o - np.outer(o @ mean, mean)
    diff = np.sqrt(((perp[:, None, :] - perp[None, :, :]) ** 2).sum(-1))
    i, j = np.unravel_index(int(np.argmax(diff)), diff.shape)
    return (
        float(diff[i, j]),
        float(np.arccos(np.clip(d[i] @ d[j], -1, 1))),
        [tuple(a[i]), tuple(a[j])],
    )


def ranging_study(
    system: System | None = None,
    sigma_px: float = 0.1,
    quick: bool = False,
    print_table: bool = True,
) -> dict:
    """
    Measured figures of ranging, printed as tables (see the module docstring).

    1. geometry: baseline and first-order sigma(D2) at `sigma_px`, for the two solution
       sets of one pointing and for the best pair found on a grid of orientations, over
       D2 = 0.5 .. 5 m (the target 8 deg off axis, or 0.8 of the pair's largest pitch);
    2. the in-process loop (render + detect) with the true D2 different from the
       configured 1 m: the tracker's ranging estimate and the static one-shot RMSE and
       a slow dynamic path's RMSE, ranging against the configured (wrong) D2 and the
       known true D2.
    """
    if system is None:
        system = load_system(default_config_path())
    solver = Solver(system.prisms)
    d1 = system.prisms.plane_separation
    distances = (0.5, 1.0, 2.0, 5.0) if quick else (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0)
    geometry_rows = []
    # 8 deg off axis, or within the pair's reach for a pair that deflects less.
    pitch = min(math.radians(8.0), 0.8 * solver.annulus(distances[0]).max_pitch)
    for d2 in distances:
        r = d2 * math.tan(pitch)
        point = (r * math.cos(0.6), r * math.sin(0.6), d1 + d2)
        sys_d = System(system.prisms, system.camera, d2, system.camera_pose)
        a, b = pair_for_target(sys_d, solver, point)
        cx, cy = system.camera.principal_point
        obs = [(cx, cy, *a), (cx, cy, *b)]
        est = triangulate(sys_d, obs, sigma_px=sigma_px)
        row = {
            'distance': d2,
            'alt_baseline': est.baseline,
            'alt_parallax': est.parallax,
            'alt_sigma': est.sigma_distance,
            'alt_error': est.distance - d2,
        }
        found = None
        if not quick or d2 in (1.0, 5.0):
            found = _best_pair_search(sys_d, point, steps=36 if quick else 48)
        if found is not None:
            bl, par, pair = found
            row.update(
                best_baseline=bl,
                best_parallax=par,
                best_sigma=triangulate(sys_d, pair, sigma_px=sigma_px).sigma_distance,
            )
        geometry_rows.append(row)
    loop_distances = (0.5, 2.0, 4.0) if quick else (0.5, 1.0, 2.0, 3.0, 5.0)
    loop_rows = [_loop_run(system, d2, quick) for d2 in loop_distances]
    if print_table:
        _print_tables(geometry_rows, loop_rows, sigma_px, pitch)
    return {'geometry': geometry_rows, 'loop': loop_rows}


class _HoldThenPath:
    """A target resting at the start of `path` for `hold` s, then moving along it."""

    def __init__(self, path, hold: float):
        self.path, self.hold = path, hold
        self.duration = hold + path.duration

    def at(self, t: float):
        return self.path.at(max(0.0, t - self.hold))


def _loop_run(system: System, true_d2: float, quick: bool) -> dict:
    """Run static one-shot and slow dynamic runs at true D2 = `true_d2`, configured 1 m."""
    true = perturbed(system, target_distance=true_d2 - system.target_distance)
    scale = true_d2 / 1.0  # keep the paper's angular layout at every distance
    npts = 4 if quick else 8
    # Visited in order of azimuth, as the experiment does (neighbours stay in view).
    points = tuple(
        sorted(
            ((x * scale, y * scale) for x, y in paper_static_points(npts)),
            key=lambda p: math.atan2(p[1], p[0]),
        )
    )
    out: dict = {'true_distance': true_d2}

    def start(path):
        x, y, _ = path.at(0.0)
        s = Solver(true.prisms).solve((x, y, true.target_plane_z))
        return (s.theta1, s.theta2)

    static = TargetPath('static', points, dwell=3.0, loop=False)
    dyn_pts = tuple((x * scale, y * scale) for x, y in paper_dynamic_path())
    dynamic: Any = _HoldThenPath(
        TargetPath('waypoints', dyn_pts, speed=0.05 * scale, loop=False, acceleration=0.5 * scale),
        hold=3.0,
    )
    for label, nominal, ranging in (
        ('known', true, False),
        ('wrong', system, False),
        ('ranging', system, True),
    ):
        # Static: the error at the end of each dwell (after its adjustments).
        tr = Tracker(nominal, settings=TrackerSettings(mode='one_shot', ranging=ranging))
        recs = simulate(
            nominal,
            true,
            static,
            LoopSettings(duration=static.duration - 0.01, start_angles=start(static)),
            tr.settings,
            tracker=tr,
        )
        last = {}
        for r in recs:
            last[static.at(r.stamp)[2]] = r.error_px
        err = np.array(list(last.values()))
        out[f'static_{label}'] = float(np.sqrt(np.nanmean(err**2)))
        if tr.ranger is not None:
            out['static_estimate'] = tr.ranger.distance
            out['static_sigma'] = tr.ranger.sigma
        tr = Tracker(nominal, settings=TrackerSettings(ranging=ranging))
        recs = simulate(
            nominal,
            true,
            dynamic,
            LoopSettings(duration=dynamic.duration, start_angles=start(dynamic)),
            tr.settings,
            tracker=tr,
        )
        e = np.array([r.error_px for r in recs if r.stamp >= dynamic.hold])
        out[f'dynamic_{label}'] = float(np.sqrt(np.nanmean(e**2)))
        if tr.ranger is not None:
            out['dynamic_estimate'] = tr.ranger.distance
            out['dynamic_used'] = tr.distance
            out['dynamic_sigma'] = tr.ranger.sigma
    return out


def _print_tables(geometry_rows, loop_rows, sigma_px, pitch: float) -> None:
    print(f'Ranging geometry (target {math.degrees(pitch):.3g} deg off axis, '
          f'sigma = {sigma_px:g} px, first order):')
    print(
        ' D2 [m] | both sets: baseline [mm] parallax [mrad] sigma(D2) [mm] noiseless err [um]'
        ' | best grid pair: baseline [mm] sigma(D2) [mm]'
    )
    for r in geometry_rows:
        best = (
            f'{r["best_baseline"] * 1e3:8.2f} {r["best_sigma"] * 1e3:10.1f}'
            if 'best_baseline' in r
            else '       -          -'
        )
        print(
            f' {r["distance"]:6.2f} | {r["alt_baseline"] * 1e3:8.2f}'
            f' {r["alt_parallax"] * 1e3:10.3f}'
            f' {r["alt_sigma"] * 1e3:12.1f} {r["alt_error"] * 1e6:14.3f}       | {best}'
        )
    print(
        '\nIn-process loop, configured D2 = 1 m; RMSE [px] of known true D2 / configured (wrong)'
        ' D2 / ranging:'
    )
    print(
        ' true D2 [m] | estimate [m] +- sigma | static one-shot: known wrong ranging'
        ' | dynamic (50 mm/s at 1 m, scaled): known wrong ranging | dyn. estimate'
    )
    for r in loop_rows:
        print(
            f' {r["true_distance"]:11.2f} | {r["static_estimate"]:8.4f} +- {r["static_sigma"]:.4f}'
            f' | {r["static_known"]:6.2f} {r["static_wrong"]:6.2f} {r["static_ranging"]:6.2f}'
            f' | {r["dynamic_known"]:6.2f} {r["dynamic_wrong"]:6.2f} {r["dynamic_ranging"]:6.2f}'
            f' | {r["dynamic_estimate"]:.4f} +- {r["dynamic_sigma"]:.4f}'
            f' (used {r["dynamic_used"]:.4f})'
        )


def main(args) -> int:
    """`risley ranging`: run `ranging_study` and print it; return the exit status."""
    system, _ = load_config(args.config)
    result = ranging_study(
        system, sigma_px=args.sigma_px, quick=args.quick, print_table=not args.json
    )
    if args.json:
        import json

        print(json.dumps(result))
    return 0


HELP = 'ranging without D2: baseline, sigma(D2) and tracking against distance (0.5-5 m)'
DESCRIPTION = ranging_study.__doc__


def add_arguments(p) -> None:
    """Add the flags of `risley ranging` to the parser `p`."""
    add_common(p)
    p.add_argument('--sigma-px', type=float, default=0.1, help='detection noise assumed [px]')
    p.add_argument(
        '--quick', action='store_true', help='fewer distances and points (about 1 minute)'
    )
