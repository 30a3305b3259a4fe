"""
Every frame scored: the scoring of `risley experiment` and `risley score`.

The end-to-end test runs one short experiment through the graph and checks what it printed
and wrote against a re-scoring of its bag written here, apart from risley's scoring code: its
own bag reading, frame matching, interpolation and RMSE (the optics' `project` is shared; it
is checked against independent ray tracers elsewhere).
"""

import json
import math
import os
import subprocess

import numpy as np
import pytest
from risley_core.studies.scoring import (
    frame_counts,
    frame_rows,
    interpolate_angles,
    point_settle_times,
    rmse,
    settle_time,
    static_point_pointing,
)
from suite import CONFIG, record_figure

NS = 1_000_000_000


def test_a_frame_the_tracker_never_answered_still_counts():
    """Score every frame: one with no observation is counted, with its truth."""
    frames = [(1 * NS, (0.0, 0.0, 1.0)), (2 * NS, (0.0, 0.0, 1.0)), (3 * NS, (0.0, 0.0, 1.0))]
    observations = {1 * NS: (True, 1.0, 0.0, 'tracking', 1.02),
                    3 * NS: (False, math.nan, math.nan, 'lost', 3.05)}
    truths = {1 * NS: (3.0, 4.0), 2 * NS: (6.0, 8.0), 3 * NS: None}
    rows = frame_rows(frames, observations, lambda ns, target: truths[ns])
    assert [r.processed for r in rows] == [True, False, True]
    assert (rows[1].truth_u, rows[1].truth_v) == (6.0, 8.0) and not rows[1].detected
    assert math.isnan(rows[2].truth_u)  # no joint states: unknown, not zero
    counts = frame_counts(rows)
    assert counts['frames_produced'] == 3 and counts['frames_processed'] == 2
    assert counts['frames_not_processed'] == 1 and counts['truth_unknown'] == 1
    assert counts['latency_max_s'] == pytest.approx(0.05)
    # The pointing RMSE over every frame with a known truth: sqrt((25 + 100) / 2).
    assert rmse(math.hypot(r.truth_u, r.truth_v) for r in rows) == pytest.approx(
        math.sqrt(62.5)
    )


def test_a_static_dwell_is_where_the_truth_shows_the_target_at_one_place():
    """Score each static point over its own frames: the frame after a jump is the next one's."""
    a, b = (0.01, 0.0, 1.0), (0.02, 0.0, 1.0)
    frames = [(k * NS // 10, a if k < 5 else b) for k in range(10)]
    errors = {k * NS // 10: ((1.0, 0.0) if k < 5 else (200.0, 0.0) if k == 5 else (0.0, 2.0))
              for k in range(10)}
    rows = frame_rows(frames, {}, lambda ns, target: errors[ns])
    # Tail 0.25 s: frames 2-4 for point a, 7-9 for point b (not the jump frame 5).
    assert static_point_pointing(rows, 3, tail=0.25) == [(1.0, 0.0), (0.0, 2.0), None]


def test_the_settle_time_is_from_the_jump_to_the_first_frame_below_the_threshold_for_good():
    """A dip below the threshold that does not last is no settling; unknown frames say nothing."""
    stamps = [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6]
    assert settle_time(stamps, [900, 0.5, 40, 0.9, math.nan, 0.2, 0.1], 0.95) == (
        pytest.approx(0.35))
    assert math.isnan(settle_time(stamps, [900, 0.5, 0.4, 0.3, 0.2, 0.1, 1.5], 0.95))
    assert math.isnan(settle_time(stamps, [math.nan] * 7, 0.95))
    assert settle_time(stamps, [3.0] * 7, 0.95, threshold=5.0) == pytest.approx(0.05)
    # Per point after the first, its frames found from the truth: the jump frame 5 is b's.
    a, b, c = (0.01, 0.0, 1.0), (0.02, 0.0, 1.0), (0.03, 0.0, 1.0)
    frames = [(k * NS // 10, a if k < 5 else b if k < 10 else c) for k in range(15)]
    errors = [0.1] * 5 + [300, 90, 0.5, 0.4, 0.3] + [500, 0.2, 7, 0.3, 0.1]
    rows = frame_rows(frames, {}, lambda ns, target: (errors[ns * 10 // NS], 0.0))
    settled = point_settle_times(rows, 0.0, 0.5, 4)
    assert settled[:2] == [pytest.approx(0.2), pytest.approx(0.3)] and math.isnan(settled[2])


def test_angles_are_interpolated_only_between_close_samples():
    """Interpolate the joint angles at an exposure only where two close samples bracket it."""
    stamps = np.array([0.0, 0.005, 0.010, 0.5])
    angles = np.array([[0.0, 1.0], [0.5, 1.5], [1.0, 2.0], [2.0, 3.0]])
    assert interpolate_angles(stamps, angles, 0.005) == (0.5, 1.5)
    assert interpolate_angles(stamps, angles, 0.0025) == pytest.approx((0.25, 1.25))
    assert interpolate_angles(stamps, angles, 0.2) is None  # the samples are 0.49 s apart
    assert interpolate_angles(stamps, angles, -0.001) is None
    assert interpolate_angles(stamps, angles, 0.6) is None


def _run_path(run_dir):
    """Return the target's path of a run (its run.json)."""
    from risley_core.control import TargetPath

    spec = json.loads((run_dir / 'run.json').read_text())['path']
    return TargetPath(**dict(spec, waypoints=tuple(map(tuple, spec['waypoints'])),
                             center=tuple(spec['center'])))


def _read_run(run_dir):
    """Read a run's true bench, path and streams from its folder: (truth, path, streams)."""
    from risley_core.config import load_parameters, system_from_parameters
    from risley_core.optics import perturbed_from_parameters
    from risley_tools.recorder import make_typestore
    from rosbags.highlevel import AnyReader

    run = json.loads((run_dir / 'run.json').read_text())
    truth = perturbed_from_parameters(
        system_from_parameters(load_parameters(run_dir / 'config.yaml')), run['errors']
    )
    path = _run_path(run_dir)
    targets, prisms, observed = {}, {}, {}
    with AnyReader([run_dir / 'bag'], default_typestore=make_typestore()) as reader:
        for connection, _, raw in reader.messages():
            m = reader.deserialize(raw, connection.msgtype)
            if connection.topic in ('/sim/target', '/sim/prism_angles',
                                    '/tracker/observation'):
                key = m.header.stamp.sec * NS + m.header.stamp.nanosec
            if connection.topic == '/sim/target':
                targets[key] = (m.point.x, m.point.y, m.point.z)
            elif connection.topic == '/sim/prism_angles':
                prisms[key] = (m.position[0], m.position[1])
            elif connection.topic == '/tracker/observation':
                observed[key] = (m.detected, m.error_u, m.error_v)
    # The bag holds the run from before the path started (the recorder subscribes first).
    x0, y0, _ = path.at(0.0)
    x, y, _ = targets[min(targets)]
    assert math.hypot(x - x0, y - y0) < 1e-9, 'the recording began after the target moved'
    return truth, path, (targets, prisms, observed)


def _pointing(truth, target, angles):
    """Return the true target's image from the true optical axis (du, dv) [px], or None."""
    from risley_core.optics import project

    pixel = project(truth, target, *angles)
    if pixel is None:
        return None
    cx, cy = truth.camera.principal_point
    return pixel[0] - cx, pixel[1] - cy


def _rescore(run_dir):
    """Score a dynamic run's bag independently: (frames, processed, pointing RMSE, image RMSE)."""
    truth, path, (targets, prisms, observed) = _read_run(run_dir)
    # The start: the first frame off the path's start point, less the time the path takes to
    # get that far along its first segment (found by bisection on the path's own clock).
    x0, y0, _ = path.at(0.0)
    first = min(k for k, (x, y, _) in targets.items() if math.hypot(x - x0, y - y0) > 1e-9)
    x, y, _ = targets[first]
    gone, lo, hi = math.hypot(x - x0, y - y0), 0.0, path.duration
    while hi - lo > 1e-12:
        mid = 0.5 * (lo + hi)
        px, py, _ = path.at(mid)
        lo, hi = (mid, hi) if math.hypot(px - x0, py - y0) < gone else (lo, mid)
    t0 = first / NS - lo
    window = [k for k in sorted(targets) if t0 <= k / NS <= t0 + path.duration + 0.5]
    pointing, image = [], []
    for k in window:
        error = _pointing(truth, targets[k], prisms[k]) if k in prisms else None
        if error is not None:  # the sim publishes the true prism angles of each frame
            pointing.append(math.hypot(*error))
        if k in observed and observed[k][0]:
            image.append(math.hypot(observed[k][1], observed[k][2]))
    processed = sum(1 for k in window if k in observed)
    return (len(window), processed, math.sqrt(np.mean(np.square(pointing))),
            math.sqrt(np.mean(np.square(image))))


def _rescore_static(run_dir, tail=0.3):
    """
    Score a static run's bag independently: (points shown, pointing RMSE over the points).

    The run starts one dwell before the first frame at the second point; each point's error is
    the mean true pointing over the last `tail` s of the frames showing it.
    """
    truth, path, (targets, prisms, _) = _read_run(run_dir)
    x1, y1 = path.waypoints[1]
    t0 = min(k for k, (x, y, _) in targets.items() if math.hypot(x - x1, y - y1) < 1e-9) / NS
    t0 -= path.dwell
    window = [k for k in sorted(targets) if t0 <= k / NS <= t0 + path.duration]
    dwells = []
    for k in window:
        if dwells and targets[dwells[-1][-1]] == targets[k]:
            dwells[-1].append(k)
        else:
            dwells.append([k])
    errors = []
    for frames in dwells:
        held = [_pointing(truth, targets[k], prisms[k]) for k in frames
                if k in prisms and k / NS > frames[-1] / NS - tail]
        assert held and None not in held, 'a dwell without the true pointing'
        errors.append(math.hypot(*np.mean(held, axis=0)))
    return len(dwells), math.sqrt(np.mean(np.square(errors)))


# What the experiment test runs: `--quick` (8 static points, 50 mm/s), the static rows with the
# realistic errors uncalibrated and calibrated (`risley calibrate --sim --inprocess`: the same
# bench and procedure, rendered and detected in the test's process, 5 s) and the dynamic row
# with the perfect model.  The other quick rows (50 mm/s with the errors,
# calibrated or not) are left out to keep the suite short.
QUICK_RUNS = ('static-perfect', 'static-realistic', 'static-realistic-calibrated',
              'dynamic-50mm-perfect')


@pytest.fixture(scope='module')
def quick_experiment(tmp_path_factory):
    """Run `risley experiment --quick` once for the tests below: (folder, summaries, stdout)."""
    base = tmp_path_factory.mktemp('quick_experiment')
    calibration = base / 'calibrated.yaml'
    p = subprocess.run(
        ['risley', 'calibrate', '--sim', '--inprocess', '--config', str(CONFIG), '--output',
         str(calibration)],
        capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    out = base / 'experiment'
    p = subprocess.run(
        ['risley', 'experiment', '--quick', '--calibration', str(calibration), '--only',
         'static', 'dynamic-50mm-perfect', '--config', str(CONFIG), '--output', str(out)],
        capture_output=True, text=True, timeout=400,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    summary = {row['name']: row for row in json.loads((out / 'summary.json').read_text())}
    assert sorted(summary) == sorted(QUICK_RUNS), tuple(summary)
    return out, summary, p.stdout


@pytest.mark.graph
def test_the_experiment_scores_every_frame_as_an_independent_rescoring_does(
    tmp_path, quick_experiment
):
    """Compare the quick experiment's summary with an independent scoring of its bags."""
    out, summaries, stdout = quick_experiment
    summary = dict(summaries['dynamic-50mm-perfect'])
    frames, processed, pointing, image = _rescore(out / 'dynamic-50mm-perfect')
    assert summary['frames_produced'] == frames > 100
    assert summary['recording_began_after_start_s'] == 0.0
    assert summary['frames_processed'] == processed
    assert summary['frames_not_processed'] == frames - processed
    assert summary['pointing_rmse'] == pytest.approx(pointing, rel=1e-6)
    assert summary['rmse'] == pytest.approx(image, rel=1e-6)
    # What it printed says the same.
    assert f'{frames} produced, {processed} processed' in stdout
    assert f'pointing RMSE {pointing:.3f} px over every frame' in stdout
    for name in QUICK_RUNS[:3]:
        shown, pointing = _rescore_static(out / name)
        assert summaries[name]['count'] == shown == 8
        assert summaries[name]['pointing_rmse'] == pytest.approx(pointing, rel=1e-6), name
    # `risley score` scores the recorded run again, the same way.
    again = subprocess.run(
        ['risley', 'score', str(out / 'dynamic-50mm-perfect' / 'bag'), '--json',
         str(tmp_path / 'again.json')],
        capture_output=True, text=True, timeout=120,
    )
    assert again.returncode == 0, again.stdout + again.stderr
    (rescored,) = json.loads((tmp_path / 'again.json').read_text())
    assert summary.pop('load') == 0  # the experiment adds how many busy processes ran beside
    assert rescored == summary


# Bounds on the pointing RMSE [px] of the quick rows, on the independent re-scoring of their
# bags (the true target's image from the true optical axis; static: each point's mean over
# the last 0.3 s of its dwell, 8 points).  Measured over 9 runs on this machine (2 cores, kept
# busy by other processes: load 5-6); docs/results.md's rows (35 static points, idle) beside.
QUICK_BOUNDS = {
    # 0.037-0.042 px (docs/results.md, 35 points: 0.04-0.05); bound 2.4x the worst.
    'static-perfect': (0.0, 0.1),
    # 3.17-3.25 px (35 points: 2.68), set by the injected errors, not by timing; bound
    # +-15 %: below it the errors did not reach the bench, so the calibration's gain is void.
    'static-realistic': (2.7, 3.75),
    # 0.08-0.15 px (35 points: 0.14-0.17); bound 2x the worst, the bench target of
    # docs/results.md.
    'static-realistic-calibrated': (0.0, 0.3),
    # Real time: docs/results.md idle 0.43, beside one busy process 0.59 (latency p95 16-22
    # ms); bound 1.7x that, test_graph_e2e's bound of the same run.  Judged only when the run
    # kept up (KEPT_UP): here, with other processes keeping both cores busy (load 5-6), 9 runs
    # gave 0.68-24 px, the worst with 177 of 270 frames processed and p95 latency 191 ms; the
    # three recorded with their latency were not judged (p95 58-191 ms).
    'dynamic-50mm-perfect': (0.0, 1.0),
}


def _outside(figures, bounds):
    """Return {row: what is wrong} for each row of `bounds` whose figure [px] lies outside."""
    return {name: f'{figures[name]:.3f} px not in {(lo, hi)}'
            for name, (lo, hi) in bounds.items() if not lo <= figures[name] <= hi}


# A real-time run kept up when the sim produced and the tracker processed 95 % of its frames
# (the target of docs/results.md) and the latency p95 stayed below 50 ms (14-22 ms there, idle
# and beside one busy process).
KEPT_UP = 0.95, 0.05  # [-], [s]


@pytest.mark.graph
def test_the_quick_experiments_rows_point_within_their_bounds(quick_experiment):
    """
    Bound each quick row's pointing RMSE, from its bag, and check every point was held.

    The calibrated static row's bound lies below the uncalibrated one's lower bound: the
    calibration, applied by the tracker node, is what takes the error away.  The real-time
    dynamic row is judged when the run kept up (`KEPT_UP`); else the test fails under CI=true
    and is skipped elsewhere (a machine busy with other work), saying so with the figures,
    after the static rows are judged.
    """
    out, summaries, _ = quick_experiment
    figures = {}
    for name in QUICK_RUNS:
        if name.startswith('static'):
            _, figures[name] = _rescore_static(out / name)
            assert summaries[name]['reached'] == summaries[name]['count'], name
        else:
            frames, processed, figures[name], _ = _rescore(out / name)
    dynamic = summaries['dynamic-50mm-perfect']
    record_figure('quick_experiment_pointing_rmse', **figures, dynamic_frames=frames,
                  dynamic_processed=processed,
                  dynamic_latency_p95_ms=dynamic['latency_p95_s'] * 1e3)
    outside = _outside(figures, QUICK_BOUNDS)
    expected = 30.0 * (_run_path(out / 'dynamic-50mm-perfect').duration + 0.5)  # the window
    share, p95 = KEPT_UP
    if not (frames >= share * expected and processed >= share * frames
            and dynamic['latency_p95_s'] <= p95):
        starved = (f'{frames} frames of {expected:.0f}, {processed} processed, latency p95 '
                   f'{dynamic["latency_p95_s"] * 1e3:.0f} ms')
        # CI runs the suite alone on its machine: there a starved run is a failure (a slower
        # tracker must not pass as a busy machine).
        assert os.environ.get('CI') != 'true', f'the real-time run did not keep up: {starved}'
        outside.pop('dynamic-50mm-perfect', None)
        assert not outside, outside
        pytest.skip(f'dynamic-50mm-perfect ({figures["dynamic-50mm-perfect"]:.2f} px) not '
                    f'judged: the machine starved the graph ({starved}); under CI=true this '
                    'fails')
    assert not outside, outside


# The headline static rows as docs/results.md gives them (35 points, `risley experiment` without
# --quick), pointing RMSE [px] re-scored from their bags; five runs there, idle, 2026-12-20:
# perfect 0.045 [0.045, 0.045], realistic 2.689 [2.685, 2.697], calibrated 0.172 [0.172, 0.173].
HEADLINE_STATIC_BOUNDS = {
    'static-perfect': (0.0, 0.1),  # 2.2x the figure
    'static-realistic': (2.3, 3.1),  # +-15 %: the injected errors must reach the bench
    'static-realistic-calibrated': (0.0, 0.35),  # 2x the figure, below the uncalibrated row
}


@pytest.mark.graph
def test_the_headline_static_rows_point_within_their_bounds(quick_experiment, tmp_path):
    """
    Run the three static rows of the published table, 35 points each, and bound them.

    The quick rows above hold 8 points; these are the rows docs/results.md publishes, with the
    quick experiment's calibration file.  Every point must be held and shown.
    """
    out, _, _ = quick_experiment
    calibration = out.parent / 'calibrated.yaml'
    p = subprocess.run(
        ['risley', 'experiment', '--calibration', str(calibration), '--only', 'static',
         '--repeat', '1', '--config', str(CONFIG), '--output', str(tmp_path)],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    summaries = {row['name']: row for row in json.loads((tmp_path / 'summary.json').read_text())}
    assert sorted(summaries) == sorted(HEADLINE_STATIC_BOUNDS), tuple(summaries)
    figures = {}
    for name, row in summaries.items():
        shown, figures[name] = _rescore_static(tmp_path / name)
        assert shown == row['count'] == row['reached'] == 35, (name, shown, row)
    record_figure('headline_static_pointing_rmse', **figures)
    outside = _outside(figures, HEADLINE_STATIC_BOUNDS)
    assert not outside, outside


def test_score_names_a_folder_that_is_no_run(tmp_path):
    """Refuse a folder without run.json with a clear message, exit status 2."""
    p = subprocess.run(['risley', 'score', str(tmp_path)], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and 'no run.json' in p.stdout


def test_score_names_a_run_whose_bag_is_damaged(tmp_path):
    """Refuse a run folder whose bag cannot be read: the folder and the reason, no traceback."""
    (tmp_path / 'run.json').write_text(json.dumps({
        'name': 'x', 'kind': 'dynamic', 'errors': {}, 'start_delay': 2.0, 'extra_files': [],
        'path': {'mode': 'waypoints', 'waypoints': [[0.1, 0.0], [0.12, 0.0]], 'speed': 0.05,
                 'dwell': 2.0, 'center': [0.08, 0.0], 'radius': 0.05, 'loop': False,
                 'acceleration': 0.5},
    }))
    (tmp_path / 'config.yaml').write_text(CONFIG.read_text())
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'metadata.yaml').write_text('not: a bag\n')
    p = subprocess.run(['risley', 'score', str(tmp_path)], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and str(tmp_path) in p.stdout, p.stdout + p.stderr
    assert 'Traceback' not in p.stdout + p.stderr


def test_observations_the_bag_lacks_are_counted_between_the_trackers_reports():
    """Count as lost only what the tracker published after its first report in the bag."""
    from risley_tools.score import tracker_counts

    # First report: 100 processed, 40 in the bag (the recorder matched late: no loss).
    # Last report: 400 processed, 330 in the bag: 300 published since, 290 recorded.
    values = {'frames': '400', 'dropped': '2', 'observations_in_bag': '330',
              'first': {'frames': '100', 'observations_in_bag': '40'},
              'time_detect_ms': 'mean 2.50 p95 3.00 max 9.00'}
    counts = tracker_counts(values)
    assert counts['observations_missing_from_bag'] == 10
    assert (counts['tracker_processed'], counts['tracker_dropped'], counts['tracker_skipped']) == (
        400, 2, 0)
    assert counts['tracker_times_ms'] == {'detect': {'mean': 2.5, 'p95': 3.0, 'max': 9.0}}
    assert tracker_counts({})['observations_missing_from_bag'] is None
