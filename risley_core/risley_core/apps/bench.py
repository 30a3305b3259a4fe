"""
`risley bench`: time the inverse solve, the frame pipeline and the image transport.

All measured in this run, each beside its baseline or target: one inverse solve, default
and IRM, beside scipy's least_squares; the tracker's frame pipeline in process (detection,
locate + solve on a camera-sized frame, the marker's last position known and searching the
whole frame); image transport between two processes over DDS (`risley_tools.transport_bench`,
run as a process of its own so this module stays free of ROS; skipped where it is not
installed).  `--graph ...` runs the loop through the node graph instead
(`risley_tools.graph_bench`, also a process of its own).
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass
import importlib.util
import json
import math
import statistics
import subprocess
import sys
import time

import numpy as np
from risley_core.apps.arguments import add_common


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


SOLVE_TARGET_S = 50e-6  # one inverse solve, the default method
SPEEDUP_TARGET = 20.0  # the default against scipy's least_squares, measured in the same run
PIPELINE_TARGET_NEAR_S = 1e-3  # detect + locate + solve, the marker's last position known
PIPELINE_TARGET_WHOLE_S = 5e-3  # the same, searching the whole frame
TRANSPORT_TARGET_S = 3e-3  # a camera frame, publish -> callback in another process


@dataclass(frozen=True)
class Target:
    """One performance target: a figure of the run, its bound and which side of it is met."""

    name: str
    figure: float
    limit: float
    at_most: bool  # True: met when figure <= limit; False: when figure >= limit
    unit: str

    @property
    def met(self) -> bool:
        """Tell whether the figure meets the target (NaN never does)."""
        return self.figure <= self.limit if self.at_most else self.figure >= self.limit

    def line(self) -> str:
        """Return the figure beside its target and the verdict, for the report."""
        scale = {'us': 1e6, 'ms': 1e3, 'x': 1.0}[self.unit]
        side = '<=' if self.at_most else '>='
        return (
            f'{self.name}: {self.figure * scale:.3g} {self.unit} (target {side} '
            f'{self.limit * scale:g} {self.unit}): {"met" if self.met else "MISSED"}'
        )


def targets(solve: dict, frame: dict, dds: dict | None) -> list[Target]:
    """
    Return every target of the run beside its figure, in the order they are reported.

    `solve`, `frame`, `dds` are what `run`, `pipeline` and `transport` returned (`dds` None:
    not measured, its target not reported).
    """
    out = [
        Target('inverse solve (default)', solve['exact_s'], SOLVE_TARGET_S, True, 'us'),
        Target('speed-up over least_squares', solve['speedup_vs_least_squares'],
               SPEEDUP_TARGET, False, 'x'),
        Target('pipeline, last position known', frame['pipeline_near_s'],
               PIPELINE_TARGET_NEAR_S, True, 'ms'),
        Target('pipeline, whole frame', frame['pipeline_whole_s'], PIPELINE_TARGET_WHOLE_S,
               True, 'ms'),
    ]
    if dds is not None:
        reliable = dds['reliable_depth_2']
        median = reliable['median_s'] if reliable['received'] else math.nan
        out.append(Target('image transport median', median, TRANSPORT_TARGET_S, True, 'ms'))
    return out


def pipeline(system, solver, frames: int = 60) -> dict:
    """
    Time the tracker's work on one frame in process: detect, then locate + solve.

    A frame of the camera's size rendered with the marker near the boresight; the tracker
    steps on it `frames` times (continuous mode).

    Returns
    -------
    dict
        Median times [s]: "detect_near_s", "detect_whole_s", "locate_solve_s",
        "pipeline_near_s", "pipeline_whole_s" (detect + locate + solve), "render_s" (the
        simulator's cost of that frame, for comparison); "width", "height", "frames".

    """
    from risley_core.control.tracking import Tracker
    from risley_core.imaging.detect import MarkerDetector
    from risley_core.imaging.render import Renderer

    target = (0.1, 0.03, system.target_plane_z)
    aim = solver.solve(target)
    renderer = Renderer(system)
    detector = MarkerDetector()
    times: dict[str, list[float]] = {k: [] for k in ('render', 'near', 'whole', 'step')}
    image = renderer.render(aim.theta1, aim.theta2, target[:2])
    found = detector.detect(image)
    if found is None:
        raise RuntimeError('the benchmark frame shows no marker')
    tracker = Tracker(system)
    for k in range(frames):
        t0 = time.perf_counter()
        image = renderer.render(aim.theta1, aim.theta2, target[:2])
        t1 = time.perf_counter()
        near = detector.detect(image, near=(found.u, found.v))
        t2 = time.perf_counter()
        if near is None:
            raise RuntimeError('the benchmark lost the marker')
        detector.detect(image)
        t3 = time.perf_counter()
        tracker.step(k / 30.0, (near.u, near.v), (aim.theta1, aim.theta2, 0.0, 0.0))
        t4 = time.perf_counter()
        for key, dt in (('render', t1 - t0), ('near', t2 - t1), ('whole', t3 - t2),
                        ('step', t4 - t3)):
            times[key].append(dt)
    median = {k: statistics.median(v) for k, v in times.items()}
    return {
        'detect_near_s': median['near'],
        'detect_whole_s': median['whole'],
        'locate_solve_s': median['step'],
        'pipeline_near_s': statistics.median(a + b for a, b in zip(times['near'],
                                                                   times['step'])),
        'pipeline_whole_s': statistics.median(a + b for a, b in zip(times['whole'],
                                                                    times['step'])),
        'render_s': median['render'],
        'width': system.camera.width,
        'height': system.camera.height,
        'frames': frames,
    }


def transport(system, rate: float = 30.0, frames: int = 90) -> dict | None:
    """
    Time camera-sized frames between two processes; None where risley_tools is not installed.

    Returns
    -------
    dict | None
        Per reader ("reliable_depth_2": the tracker's QoS, "sensor_data": best effort):
        received, sent, median_s, p95_s, max_s.

    """
    if importlib.util.find_spec('risley_tools') is None:
        return None
    cam = system.camera
    p = subprocess.run(
        [sys.executable, '-m', 'risley_tools.transport_bench', '--width', str(cam.width),
         '--height', str(cam.height), '--rate', str(rate), '--frames', str(frames)],
        capture_output=True, text=True, timeout=60.0,
    )
    if p.returncode != 0:
        raise RuntimeError(f'the transport benchmark failed: {p.stderr.strip()[-500:]}')
    return json.loads(p.stdout.strip().splitlines()[-1])


def _ms(seconds: float) -> str:
    return f'{seconds * 1e3:7.2f} ms'


def graph(args) -> int:
    """`risley bench --graph ...`: run `risley_tools.graph_bench`, a process of its own."""
    if importlib.util.find_spec('risley_tools') is None:
        print('risley bench --graph: needs risley_tools and ROS 2 (source install/setup.sh)')
        return 2
    config = ['--config', args.config] if args.config else []
    return subprocess.run(
        [sys.executable, '-m', 'risley_tools.graph_bench', *config, *args.graph]
    ).returncode


def main(args) -> int:
    """`risley bench`: run and print the timings; return the exit status."""
    from risley_core.config.files import load_config

    if getattr(args, 'graph', None) is not None:
        return graph(args)

    system, solver = load_config(args.config)
    r = run(system, solver, args.targets, args.repeats)
    frame = pipeline(system, solver)
    dds = None if args.no_transport else transport(system)
    verdicts = targets(r, frame, dds)
    # --check: the exit status says whether every target was met (a benchmark, not a test).
    status = 1 if args.check and not all(t.met for t in verdicts) else 0
    if args.json:
        print(json.dumps({**r, 'pipeline': frame, 'transport': dds,
                          'targets': [dict(asdict(t), met=t.met) for t in verdicts]}))
        return status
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
        f'(target: <= {SOLVE_TARGET_S * 1e6:g} us and >= {SPEEDUP_TARGET:g}x)'
    )
    print(
        f'frame pipeline in process, {frame["width"]} x {frame["height"]} mono8, median over '
        f'{frame["frames"]} frames'
    )
    print(f'  detect, last position known:  {_ms(frame["detect_near_s"])}')
    print(f'  detect, whole frame:          {_ms(frame["detect_whole_s"])}')
    print(f'  locate + solve (tracker step):{_ms(frame["locate_solve_s"])}')
    print(f'  pipeline, last position known:{_ms(frame["pipeline_near_s"])}   '
          f'(target: <= {PIPELINE_TARGET_NEAR_S * 1e3:g} ms)')
    print(f'  pipeline, whole frame:        {_ms(frame["pipeline_whole_s"])}   '
          f'(target: <= {PIPELINE_TARGET_WHOLE_S * 1e3:g} ms)')
    print(f'  (one render by the simulator: {_ms(frame["render_s"])})')
    if dds is None:
        print('image transport: not measured (--no-transport, or risley_tools not installed)')
    else:
        print('image transport between two processes (DDS on loopback), publish -> callback, '
              '30 Hz')
        for reader, label in (
            ('reliable_depth_2', "the tracker's QoS (reliable, keep last 2)"),
            ('sensor_data', 'sensor-data QoS (best effort), as ros2 topic hz'),
        ):
            d = dds[reader]
            if not d['received']:
                print(f'  {label}: 0 of {d["sent"]} frames received')
                continue
            print(f'  {label}: {d["received"]} of {d["sent"]} frames, median '
                  f'{_ms(d["median_s"])}, p95 {_ms(d["p95_s"])}, max {_ms(d["max_s"])}'
                  + (f'   (target: median <= {TRANSPORT_TARGET_S * 1e3:g} ms)'
                     if reader == 'reliable_depth_2' else ''))
    missed = [t for t in verdicts if not t.met]
    print(f'targets: {len(verdicts) - len(missed)} of {len(verdicts)} met')
    for t in verdicts:
        print(f'  {t.line()}')
    return status


HELP = 'benchmark of the inverse solvers'
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    """Add the flags of `risley bench` to the parser `p`."""
    add_common(p)
    p.add_argument('--targets', type=int, default=50)
    p.add_argument('--repeats', type=int, default=20)
    p.add_argument(
        '--graph', nargs=argparse.REMAINDER, default=None, metavar='...',
        help='instead: the loop through the node graph per camera rate, window and load '
        '(risley_tools/graph_bench.py), with its options after it: --rates HZ.. --windows '
        'full|SIDE.. --loads N.. --through sim|sim-motor --jumps (re-acquisition after '
        'jumps out of view) --repeat N (each case N times: median and range) --output DIR '
        '--verbose')
    p.add_argument('--no-transport', action='store_true',
                   help='skip the image transport between two processes (DDS)')
    p.add_argument('--check', action='store_true',
                   help='exit with status 1 when a figure misses its target (every target is '
                   'printed with its verdict either way)')
