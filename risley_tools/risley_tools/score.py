"""
`risley score`: score a recorded run of `risley experiment` from its bag, every frame.

A run folder holds `run.json` (what was run: the target path, the errors injected into the
simulated bench), `config.yaml` (the parameter file it started from), `bag/` and `logs/`.
The experiment scores each run with `score_run` once the run has ended; `risley score RUN`
does the same afterwards, from the same files, so any recorded run can be scored again.

Every frame the camera produced counts, not only those the tracker answered: the simulator
publishes the truth of each frame on /sim/target under the frame's exposure stamp, the joint
states give the prism angles at that instant, and the true pointing error is the true target
imaged through the true bench at those angles against the true optical axis.  The tracker's
own measure (its detected pixel error, the paper's) exists only for the frames it processed;
the frames it did not are counted, with the latency from exposure to each observation's
arrival in the bag.
"""

from __future__ import annotations

from dataclasses import asdict
import json
import math
from pathlib import Path
import shutil

import numpy as np
from risley_core.config import load_parameters, strict_json, system_from_parameters
from risley_core.control import encoder_offsets_from_parameters, TargetPath
from risley_core.optics import perturbed_from_parameters, project
from risley_core.studies.scoring import (
    dynamic_errors,
    frame_counts,
    frame_rows,
    interpolate_angles,
    path_start_time,
    point_settle_times,
    rmse,
    static_point_errors,
    static_point_pointing,
)
from risley_ros.topics import stamp_nanoseconds

__all__ = ['RUN_FILE', 'write_run_files', 'score_run', 'describe', 'add_arguments', 'main']

RUN_FILE = 'run.json'
CONFIG_COPY = 'config.yaml'
TRACKER_DIAGNOSTICS = 'risley tracker'  # the tracker's hardware_id on /diagnostics


def write_run_files(run_dir: Path, run, config: Path) -> None:
    """Write what `score_run` needs besides the bag: run.json and a copy of the config."""
    shutil.copyfile(config, run_dir / CONFIG_COPY)
    record = {
        'name': run.name,
        'kind': run.kind,
        'path': asdict(run.path),
        'start_delay': run.start_delay,
        'errors': run.errors,
        'extra_files': list(run.extra_files),
    }
    (run_dir / RUN_FILE).write_text(json.dumps(record, indent=1))


def _run_folder(path: Path) -> Path:
    """Return the run folder of `path`: the folder itself, or the parent of its bag."""
    for candidate in (path, path.parent):
        if (candidate / RUN_FILE).is_file():
            return candidate
    raise FileNotFoundError(
        f'{path}: no {RUN_FILE} here or in the parent folder (a run folder of '
        '`risley experiment` holds run.json, config.yaml and bag/)'
    )


def read_recording(bag: Path) -> dict:
    """
    Return the streams a run is scored from, read from its bag.

    frames: (stamp [ns], (x, y, z) [m]) of /sim/target; prism_angles: stamp [ns] -> the true
    prism angles [rad] of /sim/prism_angles (bags of older runs have none); joint_stamps [s]
    and joint_angles (n, 2) [rad] of /prisms/joint_states; observations: stamp [ns] ->
    (detected, error_u, error_v, status_text, arrival [s]); tracker: the last counters the
    tracker put on /diagnostics.
    """
    from risley_tools.recorder import read_bag

    frames, joints, observations, tracker, prisms = [], [], {}, {}, {}
    first_report = None  # (tracker's processed count, observations in the bag) at its first
    topics = ['/sim/target', '/sim/prism_angles', '/prisms/joint_states', '/tracker/observation',
              '/diagnostics']
    for topic, arrival_ns, m in read_bag(bag, topics):
        if topic == '/sim/target':
            frames.append((stamp_nanoseconds(m.header.stamp), (m.point.x, m.point.y, m.point.z)))
        elif topic == '/sim/prism_angles' and len(m.position) >= 2:
            prisms[stamp_nanoseconds(m.header.stamp)] = (m.position[0], m.position[1])
        elif topic == '/prisms/joint_states' and len(m.position) >= 2:
            joints.append((stamp_nanoseconds(m.header.stamp) * 1e-9, m.position[0], m.position[1]))
        elif topic == '/tracker/observation':
            observations[stamp_nanoseconds(m.header.stamp)] = (
                bool(m.detected), float(m.error_u), float(m.error_v), str(m.status_text),
                arrival_ns * 1e-9,
            )
        elif topic == '/diagnostics':
            for status in m.status:
                if status.hardware_id == TRACKER_DIAGNOSTICS:
                    tracker = {kv.key: kv.value for kv in status.values}
                    # What the bag held when the tracker counted its processed frames, now
                    # and at its first report in the bag (before it, the recorder may not yet
                    # have matched the tracker: those frames are no loss of the bag's).
                    tracker['observations_in_bag'] = str(len(observations))
                    if first_report is None:
                        first_report = {'frames': tracker.get('frames'),
                                        'observations_in_bag': tracker['observations_in_bag']}
                    tracker['first'] = first_report
    joints.sort()
    return {
        'frames': frames,
        'joint_stamps': np.array([j[0] for j in joints], float),
        'joint_angles': np.array([j[1:] for j in joints], float).reshape(-1, 2),
        'observations': observations,
        'tracker': tracker,
        'prism_angles': prisms,
    }


def tracker_counts(values: dict) -> dict:
    """Return the tracker's own whole-run counters (processed, dropped, skipped) as integers."""
    def count(key):
        try:
            return int(values[key])
        except (KeyError, ValueError):
            return None

    if not values:  # no diagnostics from the tracker in the bag
        return {'tracker_processed': None, 'tracker_dropped': None, 'tracker_skipped': None,
                'observations_missing_from_bag': None, 'tracker_times_ms': {}}
    times = {}
    for key, text in values.items():  # time_<stage>_ms: "mean M p95 P max X"
        if key.startswith('time_') and key.endswith('_ms'):
            words = text.split()
            try:
                times[key[5:-3]] = {words[i]: float(words[i + 1]) for i in range(0, 6, 2)}
            except (IndexError, ValueError):
                continue
    processed, in_bag = count('frames'), count('observations_in_bag')
    first = values.get('first', {})
    try:
        # Observations the tracker published between its first and last report in the bag
        # that the bag does not hold (a frame it processed then counts as not processed): a
        # starved recorder, not the loop.
        missing = max(0, (processed - int(first['frames']))
                      - (in_bag - int(first['observations_in_bag'])))
    except (KeyError, TypeError, ValueError):
        missing = None
    return {'tracker_processed': processed, 'tracker_dropped': count('dropped'),
            'tracker_skipped': count('rejected_frame') or 0,  # absent: nothing rejected
            'observations_missing_from_bag': missing,
            'tracker_times_ms': times}


def score_run(path: Path) -> dict:
    """
    Score one run of `risley experiment` from its folder (or its bag folder), every frame.

    Returns
    -------
    dict
        name, kind, the frame counts and latencies (`frame_counts`), the tracker's own
        counters, and for a static run the per-point errors, points reached and RMSEs, for a
        dynamic run the RMSEs, misses, maxima and the time series.

    """
    run_dir = _run_folder(Path(path))
    run = json.loads((run_dir / RUN_FILE).read_text())
    parameters = load_parameters(run_dir / CONFIG_COPY)
    nominal = system_from_parameters(parameters)
    truth = perturbed_from_parameters(nominal, run['errors'])  # the sim's own error model
    offsets = encoder_offsets_from_parameters(run['errors'])
    spec = dict(run['path'])
    spec['waypoints'] = tuple(tuple(p) for p in spec['waypoints'])
    spec['center'] = tuple(spec['center'])
    target_path = TargetPath(**spec)
    rec = read_recording(run_dir / 'bag')
    axis = truth.camera.principal_point

    def pointing(ns, target):
        # The sim's true prism angles, published with the frame's own stamp; for older bags
        # the joint states (encoder readings) plus the offsets, which are the truth without
        # encoder errors.
        angles = rec['prism_angles'].get(ns)
        if angles is None:
            angles = interpolate_angles(rec['joint_stamps'], rec['joint_angles'], ns * 1e-9)
            if angles is None:
                return None
            angles = (angles[0] + offsets[0], angles[1] + offsets[1])
        pix = project(truth, target, angles[0], angles[1])
        return None if pix is None else (pix[0] - axis[0], pix[1] - axis[1])

    samples = [(ns * 1e-9, x, y) for ns, (x, y, _) in sorted(rec['frames'])]
    t0 = path_start_time(samples, target_path)
    # A bag that begins after the target started moving misses frames no score can count.
    late = samples[0][0] - t0 if samples and samples[0][0] > t0 else 0.0
    kind = run['kind']
    end = t0 + target_path.duration + (0.0 if kind == 'static' else 0.5)
    in_window = [f for f in rec['frames'] if t0 <= f[0] * 1e-9 <= end]
    rows = frame_rows(in_window, rec['observations'], pointing)
    result: dict = {'name': run['name'], 'kind': kind, **frame_counts(rows),
                    'recording_began_after_start_s': late, **tracker_counts(rec['tracker'])}
    if kind == 'static':
        count = len(target_path.waypoints)
        points = static_point_errors(rows, t0, target_path.dwell, count)
        good = [p for p in points if p is not None]
        pointing_points = static_point_pointing(rows, count)
        result.update(
            points=points,
            reached=len(good),
            count=count,
            rmse=rmse(math.hypot(*p) for p in good),
            pointing_points=pointing_points,
            pointing_rmse=rmse(math.hypot(*p) for p in pointing_points if p is not None),
            # After each jump, when the true pointing error stayed below 1 px [s].
            settled_s=point_settle_times(rows, t0, target_path.dwell, count),
        )
    else:
        processed = [r for r in rows if r.processed]
        image = dynamic_errors(processed, t0, end)
        truth_e = np.array([math.hypot(r.truth_u, r.truth_v) for r in rows])
        result.update(
            rmse=rmse(image),
            missed=int(sum(map(math.isnan, image))),
            max=float(np.nanmax(image)) if np.isfinite(image).any() else math.nan,
            pointing_rmse=rmse(truth_e),
            pointing_max=float(np.nanmax(truth_e)) if np.isfinite(truth_e).any() else math.nan,
            **corner_bounds(truth, target_path, parameters),
            series=[
                [r.stamp - t0 for r in processed],
                [float(e) for e in image],
                [r.error_u for r in processed],
                [r.error_v for r in processed],
            ],
        )
    return result


def corner_bounds(system, path: TargetPath, parameters: dict) -> dict:
    """
    Return the lower bounds on a dynamic run's pointing RMSE (`studies.bounds`).

    `bound_px`: the least any stage trajectory within the motor limits allows, knowing the
    path in advance; `causal_bound_px`: the least for a tracker that knows of no
    instantaneous corner before it happens (`causal_corner_bound`).  The true bench, the
    config's motor limits, on a 1 ms grid over the path and the run's 0.5 s after.
    """
    from risley_core.optics import Solver
    from risley_core.studies.bounds import causal_corner_bound, pointing_lower_bound

    vmax = math.radians(parameters.get('motor.max_velocity_deg', 150.0))
    amax = math.radians(parameters.get('motor.max_acceleration_deg', 3000.0))
    times = np.arange(0.0, path.duration + 0.5, 1e-3)
    points = np.array([path.at(t)[:2] for t in times])
    solver = Solver(system.prisms)
    bound = pointing_lower_bound(system, solver, times, points, vmax, amax)
    corners = path.corner_times()
    # Without corners there is nothing to know in advance: the causal bound is this one.
    causal = causal_corner_bound(system, solver, times, points, corners, vmax, amax) \
        if corners else bound
    return {'bound_px': bound.rmse_px, 'causal_bound_px': causal.rmse_px}


def describe(result: dict) -> str:
    """Return the lines that report one scored run."""
    if result['kind'] == 'static':
        extra = f'{result["reached"]}/{result["count"]} points held'
    else:
        extra = (f'max {result["max"]:.2f} px image, {result["pointing_max"]:.2f} px pointing, '
                 f'{result["missed"]} processed frames without detection; lower bound '
                 f'{result["bound_px"]:.3f} px knowing the path, {result["causal_bound_px"]:.3f}'
                 ' px not knowing its corners before them')
    latency = ', '.join(f'{result[f"latency_{k}_s"] * 1e3:.0f}' for k in ('p50', 'p95', 'max'))
    text = (
        f'      pointing RMSE {result["pointing_rmse"]:.3f} px over every frame, image RMSE '
        f'{result["rmse"]:.3f} px over the processed ones ({extra})\n'
        f'      frames: {result["frames_produced"]} produced, {result["frames_processed"]} '
        f'processed, {result["frames_not_processed"]} not; latency p50/p95/max {latency} ms'
    )
    times = result.get('tracker_times_ms') or {}
    if times:
        text += '\n      tracker per frame, mean/max [ms]: ' + ', '.join(
            f'{stage} {t["mean"]:.1f}/{t["max"]:.0f}' for stage, t in times.items())
    if result.get('tracker_dropped') is not None:
        text += (f'; the tracker dropped {result["tracker_dropped"]} (worker behind), '
                 f'skipped {result["tracker_skipped"]}')
    if result.get('recording_began_after_start_s'):
        text += (f'\n      the bag began {result["recording_began_after_start_s"]:.2f} s after '
                 'the target started: the frames before it are not scored')
    if result.get('observations_missing_from_bag'):
        text += (f'\n      {result["observations_missing_from_bag"]} observations the tracker '
                 'published are not in the bag (the recorder fell behind)')
    return text


def main(args) -> int:
    """Run `risley score`: print each run's scores; with --json, write them too."""
    results = []
    for path in args.runs:
        try:
            result = score_run(Path(path))
        except Exception as exc:  # noqa: BLE001 - a run that cannot be scored: say which, why
            print(f'risley score: {path}: {type(exc).__name__}: {exc}')
            return 2
        print(f'{result["name"]} ({path})')
        print(describe(result))
        results.append(result)
    if args.json:
        summary = [{k: v for k, v in r.items() if k != 'series'} for r in results]
        Path(args.json).write_text(json.dumps(strict_json(summary), indent=1))
    return 0


HELP = 'score recorded runs of risley experiment again, every frame, from their bags'
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    """Add the flags of `risley score` to the parser `p`."""
    p.add_argument('runs', nargs='+', metavar='RUN',
                   help='run folder (output/experiment/<run>) or its bag folder')
    p.add_argument('--json', default=None, metavar='FILE', help='also write the scores here')
