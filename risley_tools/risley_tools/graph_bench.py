"""
`risley bench --graph`: the tracking loop through the node graph, per camera rate and window.

A benchmark, not a test: it prints what it measured and judges nothing.  For each camera rate
(`--rates`), window (`--windows`: `full`, or the side in px of a central region of interest
the sim renders and the tracker maps back to the sensor) and load (`--loads`: busy processes
beside the graph) it runs the 50 mm/s dynamic path of `risley experiment`, perfect model,
through the `sim` graph (or `--through sim-motor`: the motor node and its emulator drive the
stages), records it and scores the bag as the experiment does: every frame the camera
produced against the truth.  Per case: frames produced per second, the fraction the tracker
processed, the latency from exposure to the observation's arrival in another process (the
tracker publishes the command just before it) p50 / p95, the joint states per second and the
longest gap between them, the longest gap between processed frames (a stall of the
loop), the pointing RMSE over every frame, and the share of the machine's CPU its hypervisor
gave to other machines meanwhile (steal: a VM's figures carry it).  `--repeat N` runs each
case N times and adds the median and range of each figure: single runs spread widely.

`--jumps`: instead, the re-acquisition: a one-shot static test whose points alternate between
near-opposite rims of the field of regard (`risley loop --jumps`, now through the graph), so
that each jump leaves the view; per case how long after each jump the true pointing error
stayed below 1 px, against the least time the stages need for the move.  Through a window
(`--windows 256`) the tracker runs its acquisition policy (`tracker.acquisition: roi`): the
whole sensor to find the marker, the window once it is held, each switch with the sim's
reconfiguration time.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
from pathlib import Path
import sys

import numpy as np
from risley_core.imaging import central_window
from risley_tools.arguments import number

# The cases by default: camera rates [Hz], windows (full, or a central ROI's side [px]), loads.
DEFAULT_RATES = (30.0, 100.0, 200.0)
DEFAULT_WINDOWS = ('full', '256')
DEFAULT_LOADS = (0, 1)


def central_roi(side: int, width: int, height: int) -> list[int]:
    """Return camera.roi of a side x side window at the sensor's centre [px], on the sensor."""
    w = central_window((side, side), 1, (width, height), ((width - 1) / 2, (height - 1) / 2))
    return [w.x, w.y, w.width, w.height]


def joint_state_figures(stamps: np.ndarray, start: float, end: float) -> dict:
    """Return the joint states' rate [1/s] and longest gap [s] within [start, end] [s]."""
    inside = stamps[(stamps >= start) & (stamps <= end)]
    if len(inside) < 2:
        return {'joint_states_per_s': 0.0, 'joint_state_gap_max_s': float('nan')}
    return {'joint_states_per_s': (len(inside) - 1) / float(inside[-1] - inside[0]),
            'joint_state_gap_max_s': float(np.diff(inside).max())}


def processed_gap_max(observation_stamps, start: float, end: float) -> float:
    """Return the longest time [s] between processed frames' stamps within [start, end] [s]."""
    inside = np.sort([s for s in observation_stamps if start <= s <= end])
    return float(np.diff(inside).max()) if len(inside) > 1 else float('nan')


def bench_case(config: Path, out: Path, rate: float, window: str, load: int, graph: str,
               echo: bool = False, suffix: str = '') -> dict:
    """Run one case through the graph; return its figures."""
    import time

    from risley_core.config import load_parameters, system_from_parameters
    from risley_tools.experiment import build_runs, execute
    from risley_tools.load import busy_processes, steal_fraction, steal_seconds
    from risley_tools.score import read_recording

    camera = system_from_parameters(load_parameters(config)).camera
    base = next(r for r in build_runs(config, quick=True) if r.name == 'dynamic-50mm-perfect')
    overlay = {**base.overlay, 'sim.camera_rate': float(rate)}
    if window != 'full':
        overlay['camera.roi'] = central_roi(int(window), camera.width, camera.height)
    name = f'{graph}-{rate:g}hz-{window}-load{load}{suffix}'
    run = replace(base, name=name, overlay=overlay)
    began, stolen = time.monotonic(), steal_seconds()
    with busy_processes(load):
        result = execute(run, config, out, echo, graph=graph)
    steal = steal_fraction(began, stolen)
    rec = read_recording(out / name / 'bag')
    stamps = sorted(ns * 1e-9 for ns, _ in rec['frames'])
    start, end = stamps[0], stamps[-1]
    produced = result['frames_produced']
    return {
        'graph': graph, 'rate_hz': rate, 'window': window, 'load': load,
        'frames_per_s': (len(stamps) - 1) / (end - start) if len(stamps) > 1 else 0.0,
        'frames_produced': produced, 'frames_processed': result['frames_processed'],
        'processed_fraction': result['frames_processed'] / max(1, produced),
        'latency_p50_s': result['latency_p50_s'], 'latency_p95_s': result['latency_p95_s'],
        'pointing_rmse_px': result['pointing_rmse'], 'image_rmse_px': result['rmse'],
        'processed_gap_max_s': processed_gap_max(
            [ns * 1e-9 for ns in rec['observations']], start, end),
        'steal_fraction': steal,
        **joint_state_figures(rec['joint_stamps'], start, end),
    }


JUMP_DWELL = 1.8  # [s] per point: the fastest opposite-rim move (about 1 s) and a hold


def jump_case(config: Path, out: Path, rate: float, window: str, load: int, graph: str,
              echo: bool = False, suffix: str = '') -> dict:
    """Run the opposite-rim jumps through the graph in one case; return its figures."""
    import math

    from risley_core.apps.loop_study import fastest_move, jump_points, stage_limits
    from risley_core.config import load_parameters, system_from_parameters
    from risley_core.optics import Solver
    from risley_tools.experiment import execute, static_run
    from risley_tools.load import busy_processes

    system = system_from_parameters(load_parameters(config))
    solver = Solver(system.prisms)
    z = system.target_plane_z
    points = jump_points(solver, system.target_distance)
    first = solver.solve((*points[0], z))
    run = static_run(f'{graph}-jumps-{rate:g}hz-{window}-load{load}{suffix}', points, JUMP_DWELL,
                     (math.degrees(first.theta1), math.degrees(first.theta2)), {})
    run.overlay['sim.camera_rate'] = float(rate)
    if window != 'full':
        run.overlay.update({'tracker.acquisition': 'roi', 'tracker.camera_node': 'sim',
                            'tracker.roi_size': [int(window), int(window)]})
    with busy_processes(load):
        result = execute(run, config, out, echo, graph=graph)
    limits = stage_limits(load_parameters(config, 'tracker'))
    fastest = [fastest_move(solver, a, b, z, limits) for a, b in zip(points, points[1:])]
    settled = result['settled_s']
    margins = [s - f for s, f in zip(settled, fastest)]
    finals = [math.hypot(*p) for p in result['pointing_points'][1:] if p is not None]
    produced = result['frames_produced']
    return {
        'graph': graph, 'rate_hz': rate, 'window': window, 'load': load, 'jumps': len(settled),
        'settled': sum(map(math.isfinite, settled)), 'settled_s': settled,
        'fastest_move_s': fastest, 'after_fastest_move_s': margins,
        'final_px': finals, 'frames_produced': produced,
        'processed_fraction': result['frames_processed'] / max(1, produced),
    }


def jump_table(rows: list[dict]) -> str:
    """Return the figures of jump cases `rows` as a text table."""
    def span(values, digits=2):
        v = [x for x in values if x == x]
        return f'{min(v):.{digits}f}-{max(v):.{digits}f}' if v else 'n/a'

    lines = [f'{"graph":<10} {"rate":>6} {"window":>7} {"load":>4} {"processed":>10} '
             f'{"settled":>8} {"settled after [s]":>18} {"after fastest move [s]":>23} '
             f'{"final [px]":>11}']
    for r in rows:
        lines.append(
            f'{r["graph"]:<10} {r["rate_hz"]:>6g} {r["window"]:>7} {r["load"]:>4} '
            f'{100 * r["processed_fraction"]:>9.1f}% {r["settled"]:>4}/{r["jumps"]:<3} '
            f'{span(r["settled_s"]):>18} {span(r["after_fastest_move_s"]):>23} '
            f'{span(r["final_px"]):>11}'
        )
    return '\n'.join(lines)


def table(rows: list[dict]) -> str:
    """Return the figures of `rows` as a text table."""
    lines = [
        f'{"graph":<10} {"rate":>6} {"window":>7} {"load":>4} {"frames/s":>9} '
        f'{"processed":>10} {"latency p50/p95 [ms]":>21} {"joint states/s":>15} '
        f'{"gap max [ms]":>13} {"pointing RMSE [px]":>19} {"stall [ms]":>11} {"steal":>6}',
    ]
    for r in rows:
        lines.append(
            f'{r["graph"]:<10} {r["rate_hz"]:>6g} {r["window"]:>7} {r["load"]:>4} '
            f'{r["frames_per_s"]:>9.1f} {100 * r["processed_fraction"]:>9.1f}% '
            f'{r["latency_p50_s"] * 1e3:>10.1f} / {r["latency_p95_s"] * 1e3:>8.1f} '
            f'{r["joint_states_per_s"]:>15.0f} {r["joint_state_gap_max_s"] * 1e3:>13.0f} '
            f'{r["pointing_rmse_px"]:>19.3f} {r["processed_gap_max_s"] * 1e3:>11.0f} '
            f'{100 * r["steal_fraction"]:>5.1f}%'
        )
    return '\n'.join(lines)


# The figures `repeats` summarises: (key, heading, scale, format).
REPEATED = (
    ('processed_fraction', 'processed [%]', 100.0, '.1f'),
    ('latency_p50_s', 'p50 [ms]', 1e3, '.1f'),
    ('latency_p95_s', 'p95 [ms]', 1e3, '.1f'),
    ('pointing_rmse_px', 'RMSE [px]', 1.0, '.3f'),
    ('processed_gap_max_s', 'stall [ms]', 1e3, '.0f'),
)


def repeats(rows: list[dict]) -> str:
    """Return, per case of `rows` run more than once, each figure's median [min-max]."""
    cases: dict[tuple, list[dict]] = {}
    for r in rows:
        cases.setdefault((r['graph'], r['rate_hz'], r['window'], r['load']), []).append(r)
    lines = [f'{"graph":<10} {"rate":>6} {"window":>7} {"load":>4} {"runs":>4} '
             + ' '.join(f'{h:>24}' for _, h, _, _ in REPEATED)]
    for (graph, rate, window, load), runs in cases.items():
        cells = []
        for key, _, scale, fmt in REPEATED:
            v = np.array([r[key] for r in runs], dtype=float) * scale
            cells.append(f'{np.median(v):{fmt}} [{v.min():{fmt}}-{v.max():{fmt}}]')
        lines.append(f'{graph:<10} {rate:>6g} {window:>7} {load:>4} {len(runs):>4} '
                     + ' '.join(f'{c:>24}' for c in cells))
    return '\n'.join(lines)


_ROI_SIDE = number(16, 100000, 'px', integer=True)


def _window(text: str) -> str:
    """Return 'full', or a ROI side [px] as text; refuse anything else."""
    if text == 'full':
        return text
    try:
        return str(_ROI_SIDE(text))
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f'full, or a central ROI side: {exc}') from None


def add_arguments(p) -> None:
    """Add the flags of the graph benchmark to the parser `p`."""
    p.add_argument('--rates', nargs='+', type=number(1.0, 1000.0, 'Hz'),
                   default=list(DEFAULT_RATES),
                   metavar='HZ', help='camera rates [Hz] (default 30 100 200)')
    p.add_argument('--windows', nargs='+', type=_window, default=list(DEFAULT_WINDOWS),
                   metavar='W', help='full, or the side [px] of a central ROI (default full 256)')
    p.add_argument('--loads', nargs='+', type=number(0, 64, 'busy processes', integer=True),
                   default=list(DEFAULT_LOADS), metavar='N',
                   help='busy processes beside the graph, per case (default 0 1)')
    p.add_argument('--through', choices=('sim', 'sim-motor'), default='sim',
                   help='the graph: sim (simulated stages) or sim-motor (motor node, emulator)')
    p.add_argument('--jumps', action='store_true',
                   help='instead of the 50 mm/s path: jumps between opposite rims, re-acquired '
                   '(through a window: the acquisition policy); settle times per jump')
    p.add_argument('--repeat', type=number(1, 100, 'runs', integer=True), default=1,
                   metavar='N', help='runs of each case (default 1); N > 1 adds each '
                   "figure's median and range")
    p.add_argument('--output', default='output/bench-graph', help='output folder')
    p.add_argument('--verbose', action='store_true', help="show the nodes' output")


def main(argv=None) -> int:
    """Run every case, print the table, write summary.json; return the exit status."""
    from risley_core.config import default_config_path

    parser = argparse.ArgumentParser(prog='risley bench --graph', description=__doc__)
    parser.add_argument('--config', default=None,
                        help='parameter file (default config/risley.yaml)')
    add_arguments(parser)
    args = parser.parse_args(argv)
    config = Path(args.config) if args.config else default_config_path()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    cases = [(r, w, n, i) for n in args.loads for w in args.windows for r in args.rates
             for i in range(args.repeat)]
    what = ('jumps between opposite rims' if args.jumps else 'the 50 mm/s path')
    print(f'risley bench --graph: {len(cases)} cases through the {args.through} graph, '
          f'{what}, perfect model; output in {out.resolve()}', flush=True)
    case, show = (jump_case, jump_table) if args.jumps else (bench_case, table)
    rows = []
    for i, (rate, window, load, run) in enumerate(cases, 1):
        print(f'[{i}/{len(cases)}] {rate:g} Hz, window {window}, load {load} ...', flush=True)
        suffix = f'-run{run + 1}' if args.repeat > 1 else ''
        rows.append(case(config, out, rate, window, load, args.through, args.verbose, suffix))
        print(show(rows[-1:]).splitlines()[-1], flush=True)
    text = show(rows)
    if args.repeat > 1 and not args.jumps:
        text += '\n\nmedian [range] of each case\n' + repeats(rows)
    print('\n' + text)
    (out / 'summary.txt').write_text(text + '\n')
    (out / 'summary.json').write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
