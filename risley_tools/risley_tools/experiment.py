"""
`risley experiment`: the paper's Sec. 4 experiments through the node graph.

Each run starts the `sim` graph (sim node + tracker node, separate processes over DDS
on loopback) with a parameter overlay, listens to /tracker/observation, /sim/target
and /prisms/joint_states, records them to a rosbag2 MCAP bag, then scores the bag, every
frame the camera produced (`risley_tools.score`; `risley score` scores it again later;
figures `risley_tools.figures`):

* static (Sec. 4.1): 35 target points, the tracker in one_shot mode (one adjustment
  per new target); the deviation after the adjustment, RMSE beside the paper's 4.01 px;
* dynamic (Sec. 4.2): the path Q1 -> Q2 -> Q3 -> Q4 (shifted into the tracking region,
  see `risley_core.control.targets.PAPER_PATH_OFFSET`) at 50 mm/s and 200 mm/s, the tracker in
  continuous mode; RMSE over the frames beside the paper's 8.49 px.

Each once with the perfect model and once with an error set of
`risley_core.studies.error_sets` injected into the simulated bench (`--errors`:
`REALISTIC_ERRORS`, what the calibration fits, `BENCH_ERRORS`, also what it does not
model, or a parameter file of a bench's own `errors.*`).  With `--calibration FILE` (the
parameter file `risley calibrate --sim [--errors SET]` wrote for the tracker) those static
and dynamic runs are repeated with the tracker loading it.  The truth of each frame is
/sim/target and /sim/prism_angles (the true prism angles: with encoder errors the joint
states are not).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import json
import math
from pathlib import Path
import shutil
import time

from risley_core.apps.arguments import error_set_argument, ERRORS_HELP
from risley_core.config import (
    default_config_path,
    load_parameters,
    strict_json,
    system_from_parameters,
    write_parameters,
)
from risley_core.control import (
    paper_dynamic_path,
    PAPER_PATH_OFFSET,
    paper_static_points,
    TargetPath,
)
from risley_core.optics import Solver
from risley_core.studies import error_set as resolve_error_set
from risley_core.studies import error_set_label
from risley_ros.topics import stamp_nanoseconds
from risley_tools.arguments import number
from risley_tools.background import BackgroundNode
from risley_tools.figures import plot_dynamic, plot_static
from risley_tools.launcher import Graph
from risley_tools.load import busy_processes
from risley_tools.score import describe, score_run, write_run_files

# The target rests at its first point this long after the sim starts: DDS discovery between
# a new process and the recorder can take up to its 3 s announcement period here, and the
# bag must hold the run from before the target moves (with 2 s it once began 1 s too late).
START_DELAY = 4.0  # [s]
# A run whose sim publishes no /sim/target for this long has hung: it is stopped.
STALL_TIMEOUT = 10.0  # [s]

# What each run records, with the types (so the recorder subscribes before the graph runs).
RECORDED = {
    '/tracker/observation': 'risley_msgs/msg/TrackerObservation',
    '/sim/target': 'geometry_msgs/msg/PointStamped',
    '/sim/prism_angles': 'sensor_msgs/msg/JointState',
    '/prisms/joint_states': 'sensor_msgs/msg/JointState',
    '/prisms/command': 'risley_msgs/msg/PrismCommand',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}

PAPER_STATIC_RMSE = 4.0058
PAPER_DYNAMIC_RMSE = 8.487


@dataclass
class Run:
    name: str
    kind: str  # static | dynamic
    overlay: dict
    path: TargetPath
    start_delay: float
    errors: dict
    extra_files: tuple[str, ...] = ()  # parameter files after the overlay (the calibration)


class Listener(BackgroundNode):
    """Collects what the experiment scores, in the experiment's own process."""

    def __init__(self, bag_path: Path | None):
        from geometry_msgs.msg import PointStamped
        from rclpy.logging import LoggingSeverity
        from rclpy.qos import QoSProfile
        from risley_msgs.msg import TrackerObservation
        from sensor_msgs.msg import JointState

        super().__init__('risley_experiment', events=False)  # the recorder's MessageInfo
        self.node.get_logger().set_level(LoggingSeverity.WARN)  # the recorder's per-topic notes
        self.observations: list = []
        self.targets: dict[int, tuple[float, float, float]] = {}
        self.joints: dict[int, tuple[float, float]] = {}
        # The sim's true prism angles at each frame's stamp (/sim/prism_angles).
        self.true_prisms: dict[int, tuple[float, float]] = {}
        self.first_target_stamp: float | None = None
        self.newest_target_stamp = -math.inf
        q = QoSProfile(depth=200)
        self.node.create_subscription(TrackerObservation, '/tracker/observation', self._obs, q)
        self.node.create_subscription(PointStamped, '/sim/target', self._target, q)
        # Reliable: scoring wants every sample, late or not.
        self.node.create_subscription(JointState, '/prisms/joint_states', self._joints, q)
        self.node.create_subscription(JointState, '/sim/prism_angles', self._true_prisms, q)
        self.recorder = None
        if bag_path is not None:
            try:
                from risley_tools.recorder import BagRecorder

                # The scores come from this bag: subscribed before the graph starts, deep
                # enough (10 s at 30 Hz) that a starved moment loses nothing.
                self.recorder = BagRecorder(self.node, bag_path, list(RECORDED), depth=300,
                                            types=RECORDED)
            except ImportError as exc:
                self.node.get_logger().warning(f'no bag: {exc}')
        self.start()

    def _obs(self, m) -> None:
        self.observations.append(m)

    def _target(self, m) -> None:
        ns = stamp_nanoseconds(m.header.stamp)
        if self.first_target_stamp is None:
            self.first_target_stamp = ns * 1e-9
        self.targets[ns] = (m.point.x, m.point.y, m.point.z)
        self.newest_target_stamp = max(self.newest_target_stamp, ns * 1e-9)

    def _joints(self, m) -> None:
        if len(m.position) >= 2:
            self.joints[stamp_nanoseconds(m.header.stamp)] = (m.position[0], m.position[1])

    def _true_prisms(self, m) -> None:
        if len(m.position) >= 2:
            self.true_prisms[stamp_nanoseconds(m.header.stamp)] = (m.position[0], m.position[1])

    def close(self) -> None:
        self.stop_spinning()
        if self.recorder is not None:
            self.recorder.close()
        super().close()


def static_run(name: str, points, dwell: float, initial_angles_deg, errors: dict) -> Run:
    """Return the one-shot static test of `points` [m], each shown `dwell` s, as a Run."""
    return Run(
        name,
        'static',
        {
            'tracker.mode': 'one_shot',
            'target.mode': 'static',
            'target.waypoints': [c for p in points for c in p],
            'target.dwell': dwell,
            'target.loop': False,
            'sim.start_delay': START_DELAY,
            'motor.initial_angles_deg': list(initial_angles_deg),
        },
        TargetPath('static', tuple(points), dwell=dwell, loop=False),
        START_DELAY,
        errors,
    )


def build_runs(
    config: Path, quick: bool, calibration: Path | None = None, error_set: str = 'realistic'
) -> list[Run]:
    system = system_from_parameters(load_parameters(config))
    solver = Solver(system.prisms)
    z = system.target_plane_z
    count = 8 if quick else 35
    points = sorted(paper_static_points(count), key=lambda p: math.atan2(p[1], p[0]))
    dwell = 1.5
    runs = []
    for label, errors in (('perfect', {}),
                          (error_set_label(error_set), resolve_error_set(error_set))):
        runs.append(static_run(f'static-{label}', points, dwell, (0.0, 180.0), errors))
        speeds = (0.05,) if quick else (0.05, 0.2)
        corners = (0.5,) if label != 'perfect' or quick else (0.5, 0.0)
        for speed in speeds:
            for accel in corners:
                path = TargetPath(
                    'waypoints', paper_dynamic_path(), speed=speed, loop=False, acceleration=accel
                )
                x, y, _ = path.at(0.0)
                start = solver.solve((x, y, z))
                suffix = '' if accel else '-instant-corners'
                runs.append(
                    Run(
                        f'dynamic-{int(speed * 1000)}mm-{label}{suffix}',
                        'dynamic',
                        {
                            'tracker.mode': 'continuous',
                            'target.mode': 'waypoints',
                            'target.waypoints': [c for p in paper_dynamic_path() for c in p],
                            'target.speed': speed,
                            'target.acceleration': accel,
                            'target.loop': False,
                            'sim.start_delay': START_DELAY,
                            'motor.initial_angles_deg': [
                                math.degrees(start.theta1),
                                math.degrees(start.theta2),
                            ],
                        },
                        path,
                        START_DELAY,
                        errors,
                    )
                )
    if calibration is not None:
        calibrated = tuple(f'{kind}-{error_set_label(error_set)}'
                           for kind in ('static', 'dynamic-50mm', 'dynamic-200mm'))
        for run in [r for r in runs if r.name in calibrated]:
            runs.append(
                replace(run, name=f'{run.name}-calibrated', extra_files=(str(calibration),))
            )
    return runs


def execute(run: Run, config: Path, out: Path, echo: bool, run_dir: Path | None = None,
            graph: str = 'sim') -> dict:
    """Run `run` through `graph` into `run_dir` (default out/<name>); return its scores."""
    run_dir = out / run.name if run_dir is None else run_dir
    if run_dir.exists():
        # The run's folder is the experiment's own: a rerun replaces it.
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    overlay = run_dir / 'params.yaml'
    write_parameters(overlay, {**run.overlay, **run.errors})
    write_run_files(run_dir, run, config)  # what `risley score` needs besides the bag
    listener = Listener(run_dir / 'bag')
    graph = Graph(
        graph,
        [str(config), str(overlay), *run.extra_files],
        echo=echo,
        log_dir=str(run_dir / 'logs'),
    )
    try:
        deadline = time.monotonic() + 30.0
        while listener.first_target_stamp is None and time.monotonic() < deadline:
            if graph.failed():
                raise RuntimeError(f'{graph.failed()[0].name} exited; see {run_dir / "logs"}')
            time.sleep(0.05)
        if listener.first_target_stamp is None:
            raise RuntimeError('the sim did not start within 30 s')
        # A first guess to know how long to listen; the start is measured afterwards.
        end = listener.first_target_stamp + run.start_delay + run.path.duration + 0.5
        # Wall-clock bounds too: a sim that hangs without exiting must not block this.
        limit = (end - listener.first_target_stamp) + 60.0
        deadline = time.monotonic() + limit
        count, progress = len(listener.targets), time.monotonic()
        while listener.newest_target_stamp < end + 0.3:
            if graph.failed():
                raise RuntimeError(f'{graph.failed()[0].name} exited; see {run_dir / "logs"}')
            now = time.monotonic()
            if len(listener.targets) != count:
                count, progress = len(listener.targets), now
            elif now - progress > STALL_TIMEOUT:
                raise RuntimeError(
                    f'no /sim/target for {now - progress:.0f} s: the sim hangs; see '
                    f'{run_dir / "logs"}'
                )
            if now > deadline:
                raise RuntimeError(
                    f'the run did not end within {limit:.0f} s; see {run_dir / "logs"}'
                )
            time.sleep(0.1)
    finally:
        graph.stop()
        listener.close()
    # Scored from the bag, as `risley score` scores it again: every frame the camera produced.
    result = score_run(run_dir)
    (run_dir / 'result.json').write_text(json.dumps(strict_json(result), indent=1))
    return result


def main(args) -> int:
    config = Path(args.config) if args.config else default_config_path()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    calibration = Path(args.calibration) if args.calibration else None
    if calibration is not None and not calibration.is_file():
        print(
            f'risley experiment: --calibration {calibration}: no such file (write it with '
            '`risley calibrate --sim`)'
        )
        return 2
    runs = build_runs(config, args.quick, calibration, args.errors)
    if args.only:
        runs = [r for r in runs if any(key in r.name for key in args.only)]
    load = f', {args.load} busy processes beside each run' if args.load else ''
    print(
        f'risley experiment: {len(runs)} runs through the sim graph{load}; output in '
        f'{out.resolve()}'
    )
    ox, oy = PAPER_PATH_OFFSET
    print(
        f"dynamic path: the paper's Q1..Q4 shifted by ({ox * 1e3:+.0f}, {oy * 1e3:+.0f}) mm "
        'into the tracking region'
    )
    repeat = args.repeat or (1 if args.quick else 5)
    if repeat > 1:
        print(f'each run {repeat} times (<run>/1 ... <run>/{repeat}): median and range')
    results = []
    for i, run in enumerate(runs, 1):
        print(
            f'[{i}/{len(runs)}] {run.name} ({run.path.duration + run.start_delay:.0f} s'
            f'{f" x {repeat}" if repeat > 1 else ""}) ...',
            flush=True,
        )
        repetitions = []
        for k in range(1, repeat + 1):
            run_dir = out / run.name / str(k) if repeat > 1 else None
            if repeat > 1 and k == 1 and (out / run.name).exists():
                shutil.rmtree(out / run.name)  # the run's folder is the experiment's own
            with busy_processes(args.load):
                result = execute(run, config, out, args.verbose, run_dir)
            result['load'] = args.load
            repetitions.append(result)
            if repeat > 1:
                print(f'    {k}/{repeat}:')
            print(describe(result), flush=True)
        results.append(summarize_repetitions(repetitions))
    _report(results, out)
    return 0


# What the summary gives the median and range of, over a run's repetitions.
REPEATED = ('rmse', 'pointing_rmse', 'latency_p50_s', 'latency_p95_s', 'processed_fraction')


def summarize_repetitions(repetitions: list[dict]) -> dict:
    """
    Return the result of one run measured len(repetitions) times.

    The repetition with the median pointing RMSE (the lower one of the middle two for an even
    count) stands for the run (its series go to the figures); `repeated` holds each figure of
    REPEATED over all of them as {median, min, max, values}.  One repetition is returned as
    it is (what `risley score` gives of its bag).
    """
    import numpy as np

    if len(repetitions) == 1:
        return repetitions[0]

    def figure(r, key):
        if key == 'processed_fraction':
            return r['frames_processed'] / max(1, r['frames_produced'])
        return float(r[key])

    order = sorted(range(len(repetitions)), key=lambda k: repetitions[k]['pointing_rmse'])
    result = dict(repetitions[order[(len(order) - 1) // 2]])
    result['repetitions'] = len(repetitions)
    result['repeated'] = {
        key: {
            'median': float(np.median(values)), 'min': min(values), 'max': max(values),
            'values': values,
        }
        for key in REPEATED
        for values in [[figure(r, key) for r in repetitions]]
    }
    return result


def _report(results: list[dict], out: Path) -> None:
    static = {
        r['name'].removeprefix('static-'): r['points'] for r in results if r['kind'] == 'static'
    }
    if static:
        plot_static(static, out / 'fig15_static_errors.png', PAPER_STATIC_RMSE)
    dynamic = {
        r['name'].removeprefix('dynamic-'): r['series'] for r in results if r['kind'] == 'dynamic'
    }
    if dynamic:
        import numpy as np

        plot_dynamic(
            {k: tuple(np.asarray(v, float) for v in series) for k, series in dynamic.items()},
            out / 'fig18_dynamic_errors.png',
            PAPER_DYNAMIC_RMSE,
            detail='50mm-realistic',
        )
    repeated = max(r.get('repetitions', 1) for r in results) > 1
    lines = [
        '',
        "RMSE: image = marker's detected pixel minus the tracker's image centre (the "
        "paper's measure);",
        "pointing = the true target's image minus the true optical axis, over every frame the",
        'camera produced (static: the last 0.3 s of each dwell); image over the processed ones.',
        'bound = the least pointing RMSE the motor limits allow on the path, knowing it in',
        'advance / not knowing its instantaneous corners before them (risley_core/studies/',
        'bounds.py).',
        '',
        f'{"run":<40} {"image [px]":>11} {"pointing [px]":>14} {"bound [px]":>14} '
        f'{"paper [px]":>11} {"frames":>7} {"processed":>10} {"latency p95 [ms]":>17}',
    ]
    for r in results:
        paper = PAPER_STATIC_RMSE if r['kind'] == 'static' else PAPER_DYNAMIC_RMSE
        bound = (f'{r["bound_px"]:.2f} / {r["causal_bound_px"]:.2f}' if 'bound_px' in r
                 else '')
        lines.append(
            f'{r["name"]:<40} {r["rmse"]:>11.3f} {r["pointing_rmse"]:>14.3f} {bound:>14} '
            f'{paper:>11.2f} {r["frames_produced"]:>7} {r["frames_processed"]:>10} '
            f'{r["latency_p95_s"] * 1e3:>17.0f}'
        )
    if repeated:
        lines += [
            '',
            'over the repetitions, median [min, max] (the rows above: the repetition of the '
            'median pointing RMSE):',
            f'{"run":<40} {"N":>2} {"image [px]":>20} {"pointing [px]":>20} '
            f'{"processed":>18} {"latency p95 [ms]":>18}',
        ]
        for r in results:
            q = r['repeated']
            lines.append(
                f'{r["name"]:<40} {r["repetitions"]:>2} {_spread(q["rmse"]):>20} '
                f'{_spread(q["pointing_rmse"]):>20} '
                f'{_spread(q["processed_fraction"], 100, 1):>18} '
                f'{_spread(q["latency_p95_s"], 1e3, 0):>18}'
            )
    else:
        lines += ['', 'one run per row: --repeat 5 gives the median and range of five']
    lines.append('')
    lines.append(f'figures: {out / "fig15_static_errors.png"}, {out / "fig18_dynamic_errors.png"}')
    folder = f'{out}/<run>/<1..N>' if repeated else f'{out}/<run>'
    lines.append(f'bags and logs: {folder}/bag, {folder}/logs')
    text = '\n'.join(lines)
    print(text)
    (out / 'summary.txt').write_text(text + '\n')
    summary = [
        {k: v for k, v in r.items() if k not in ('series', 'points', 'pointing_points')}
        for r in results
    ]
    (out / 'summary.json').write_text(json.dumps(strict_json(summary), indent=1))


def _spread(v: dict, scale: float = 1.0, digits: int = 3) -> str:
    """Return 'median [min, max]' of one figure of `repeated`, times `scale`."""
    return (f'{v["median"] * scale:.{digits}f} [{v["min"] * scale:.{digits}f}, '
            f'{v["max"] * scale:.{digits}f}]')


HELP = "the paper's static and dynamic tests through the sim graph"
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    """Add the flags of `risley experiment` to the parser `p`."""
    p.add_argument('--config', default=None, help='parameter file (default config/risley.yaml)')
    p.add_argument('--output', default='output/experiment', help='output folder')
    p.add_argument('--quick', action='store_true', help='8 static points and 50 mm/s only')
    p.add_argument('--repeat', type=number(1, 100, 'repetitions', integer=True), default=None,
                   metavar='N',
                   help='run each row N times; the summary gives the median and range '
                   '(default 5, 1 with --quick)')
    p.add_argument('--only', nargs='*', help='run only the runs whose name contains one of these')
    p.add_argument('--verbose', action='store_true', help="show the nodes' output")
    p.add_argument('--load', type=number(0, 64, 'busy processes', integer=True), default=0,
                   metavar='N',
                   help='N processes keeping a core busy each, beside every run (default 0)')
    p.add_argument(
        '--errors',
        type=error_set_argument,
        default='realistic',
        metavar='SET',
        help='the errors of the second row of each test: ' + ERRORS_HELP,
    )
    p.add_argument(
        '--calibration',
        default=None,
        metavar='FILE',
        help="the tracker's calibrated parameter file (risley calibrate --sim): repeat the "
        'realistic static and 50 mm/s runs with it',
    )
