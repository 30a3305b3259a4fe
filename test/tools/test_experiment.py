"""risley experiment: the runs it makes (the runs themselves are the e2e tests' graph)."""

import json
import subprocess

from risley_core.studies import REALISTIC_ERRORS
from risley_tools.experiment import _report, build_runs, main, summarize_repetitions
from suite import CONFIG


def test_runs_cover_both_tests_perfect_and_realistic():
    runs = build_runs(CONFIG, quick=False)
    names = [r.name for r in runs]
    assert names.count('static-perfect') == 1 and 'static-realistic' in names
    assert {'dynamic-50mm-perfect', 'dynamic-200mm-perfect', 'dynamic-50mm-realistic'} <= set(
        names
    )
    static = next(r for r in runs if r.name == 'static-perfect')
    assert len(static.path.waypoints) == 35 and static.overlay['tracker.mode'] == 'one_shot'
    assert next(r for r in runs if r.name == 'static-realistic').errors == REALISTIC_ERRORS
    assert all(not r.extra_files for r in runs)


def test_calibration_repeats_the_realistic_runs_with_the_tracker_file(tmp_path):
    calibration = tmp_path / 'calibrated.yaml'
    calibration.write_text('/tracker:\n  ros__parameters: {}\n')
    runs = {r.name: r for r in build_runs(CONFIG, quick=False, calibration=calibration)}
    for name in ('static-realistic', 'dynamic-50mm-realistic', 'dynamic-200mm-realistic'):
        calibrated = runs[f'{name}-calibrated']
        assert calibrated.extra_files == (str(calibration),)
        assert calibrated.errors == runs[name].errors and calibrated.overlay == runs[name].overlay


def test_a_missing_calibration_file_is_a_clear_error(tmp_path, capsys):
    class Args:
        config, output, quick, only, verbose = (
            str(CONFIG),
            str(tmp_path / 'out'),
            True,
            None,
            False,
        )
        calibration = str(tmp_path / 'nope.yaml')

    assert main(Args) == 2
    assert 'nope.yaml: no such file' in capsys.readouterr().out


def _scored(name, pointing, image, processed, produced, p95):
    return {
        'name': name, 'kind': 'dynamic', 'rmse': image, 'pointing_rmse': pointing,
        'frames_produced': produced, 'frames_processed': processed, 'latency_p50_s': p95 / 2,
        'latency_p95_s': p95, 'series': ([0.0, 0.1], [pointing, pointing]),
    }


def test_repetitions_give_the_median_run_and_each_figures_median_and_range(tmp_path):
    reps = [
        _scored('dynamic-50mm-perfect', p, i, n, 270, p95)
        for p, i, n, p95 in (
            (0.61, 0.60, 270, 0.019), (0.43, 0.45, 268, 0.015), (0.52, 0.50, 270, 0.017),
            (0.48, 0.49, 265, 0.030), (0.57, 0.58, 270, 0.016),
        )
    ]
    result = summarize_repetitions(reps)
    assert result['repetitions'] == 5
    assert result['pointing_rmse'] == 0.52 and result['rmse'] == 0.50  # the median repetition
    q = result['repeated']
    assert q['pointing_rmse']['median'] == 0.52
    assert (q['pointing_rmse']['min'], q['pointing_rmse']['max']) == (0.43, 0.61)
    assert q['rmse']['median'] == 0.50 and q['latency_p95_s']['median'] == 0.017
    assert q['processed_fraction']['min'] == 265 / 270 and q['processed_fraction']['max'] == 1.0
    assert q['rmse']['values'] == [0.60, 0.45, 0.50, 0.49, 0.58]
    # an even count: the lower of the middle two stands for the run, the median between them
    even = summarize_repetitions(reps[:4])
    assert even['pointing_rmse'] == 0.48 and even['repeated']['pointing_rmse']['median'] == 0.5
    # one: the run's own result, nothing added (risley score gives the same of its bag)
    assert summarize_repetitions(reps[:1]) == reps[0] and 'repeated' not in reps[0]

    _report([result], tmp_path)
    text = (tmp_path / 'summary.txt').read_text()
    row = next(line for line in text.splitlines()[::-1] if line.startswith('dynamic-50mm'))
    assert row.split()[1:5] == ['5', '0.500', '[0.450,', '0.600]'], row
    assert '0.520 [0.430, 0.610]' in row and '100.0 [98.1, 100.0]' in row and '17 [15, 30]' in row
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary[0]['repeated']['pointing_rmse']['values'] == [0.61, 0.43, 0.52, 0.48, 0.57]


def test_a_bench_file_of_errors_names_the_second_rows_and_a_bad_one_is_refused(tmp_path):
    path = tmp_path / 'lab_bench.yaml'
    path.write_text('/**:\n  ros__parameters:\n    errors.wedge_angle_deg: 0.05\n')
    calibration = tmp_path / 'calibrated.yaml'
    calibration.write_text('/tracker:\n  ros__parameters: {}\n')
    runs = {r.name: r for r in build_runs(CONFIG, quick=True, calibration=calibration,
                                          error_set=str(path))}
    assert runs['static-lab_bench'].errors == {'errors.wedge_angle_deg': 0.05}
    assert runs['dynamic-50mm-lab_bench'].errors == {'errors.wedge_angle_deg': 0.05}
    assert 'static-lab_bench-calibrated' in runs
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    errors.wedge_angle_deg: 9.0\n')
    for command in (['experiment'], ['calibrate', '--sim'], ['budget']):
        p = subprocess.run(['risley', *command, '--errors', str(bad)], capture_output=True,
                           text=True, timeout=60)
        assert p.returncode == 2, (command, p.stdout, p.stderr)
        assert 'argument --errors' in p.stderr and "'errors.wedge_angle_deg' = 9.0" in p.stderr
