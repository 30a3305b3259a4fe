"""
The test command itself (`scripts/test.sh`): outside tools it needs, and its quick loop.

Without the upstream ros2 CLI the tests through it skip, saying how to get it; under CI=true
the run fails instead, naming the reason.
"""

import os
import subprocess

import pytest
from suite import missing, ROOT


def test_a_missing_tool_skips_saying_how_to_get_it_and_fails_under_ci(monkeypatch):
    monkeypatch.delenv('CI', raising=False)
    with pytest.raises(pytest.skip.Exception) as skipped:
        missing('the upstream ros2 CLI', 'run install.sh')
    assert 'the upstream ros2 CLI is not installed: run install.sh' in str(skipped.value)
    monkeypatch.setenv('CI', 'true')
    with pytest.raises(pytest.fail.Exception) as failed:
        missing('the upstream ros2 CLI', 'run install.sh')
    assert 'missing and CI=true requires it: run install.sh' in str(failed.value)


def run_test_command(tmp_path, ci: str | None):
    """Run scripts/test.sh with no ros2-tools folder; pytest only collects one small file."""
    env = dict(os.environ, RISLEY_ROS2_TOOLS=str(tmp_path / 'no-such-folder'))
    env.pop('CI', None)
    if ci is not None:
        env['CI'] = ci
    return subprocess.run(
        ['bash', str(ROOT / 'scripts' / 'test.sh'), '--collect-only', '-q',
         'test/project/test_test_command.py'],
        capture_output=True, text=True, timeout=300, env=env, cwd=ROOT,
    )


def test_the_test_command_fails_under_ci_without_the_ros2_tools(tmp_path):
    p = run_test_command(tmp_path, 'true')
    assert p.returncode == 1, p.stdout[-2000:] + p.stderr[-2000:]
    assert 'no-such-folder/install.sh' in p.stderr
    assert 'CI=true requires the upstream ros2 CLI and launch' in p.stderr
    assert 'collected' not in p.stdout  # it stopped before pytest
    p = run_test_command(tmp_path, None)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    assert 'the tests through the ros2 CLI skip' in p.stdout
