"""risley experiment: the runs it makes (the runs themselves are the e2e tests' graph)."""

from risley_core.studies import REALISTIC_ERRORS
from risley_tools.experiment import build_runs, main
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
