"""The `risley` command as a user runs it: a separate process, text and JSON."""

import json
import math
import os
import shutil
import subprocess
import sys

from paper import CONFIG, ROOT
import pytest


def risley(*args, stdin=None):
    exe = shutil.which('risley')
    cmd = [exe] if exe else [sys.executable, '-m', 'risley_core.apps.cli']
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    return subprocess.run(
        cmd + list(args),
        input=stdin,
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=120,
    )


def test_trace_json_has_the_documented_fields():
    p = risley('trace', '--theta1', '0', '--theta2', '0', '--json', '--config', str(CONFIG))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert set(out) >= {'direction', 'exit_point', 'target_point'}
    a4 = out['direction']
    assert math.degrees(math.atan2(math.hypot(a4[0], a4[1]), a4[2])) == pytest.approx(
        10.48, abs=0.005
    )
    assert out['target_point'][2] == pytest.approx(1.067)
    assert out['status'] == 'ok'


def test_batch_locate_prints_each_rays_status_by_its_name():
    """A ray's status goes out as "ok" or "vignetted" (`TraceStatus.label`), never a code."""
    lines = [
        {'pixel': [679.5, 511.5], 'theta1': 0.0, 'theta2': 0.0},
        # A corner beyond the image: its ray crosses a prism face outside the clear aperture.
        {'pixel': [-1300.0, -1000.0], 'theta1': 0.0, 'theta2': 0.0},
    ]
    p = risley('locate', '--batch', stdin=''.join(json.dumps(line) + '\n' for line in lines))
    assert p.returncode == 0, p.stderr
    assert [json.loads(line)['status'] for line in p.stdout.splitlines()] == ['ok', 'vignetted']


def test_human_output_names_units():
    p = risley('solve', '--target', '0.1', '0.05', '1.067')
    assert p.returncode == 0, p.stderr
    assert 'theta1:' in p.stdout and 'rad (' in p.stdout and 'status: ok' in p.stdout


def test_batch_solve_keeps_order_and_reports_bad_lines():
    lines = [
        {'target': [0.1, 0.05, 1.067]},
        'this is not json',
        {'target': [0.1, 0.05]},
        {'target': [0.0, 0.0, 1.067], 'method': 'irm'},
        {'target': [0.1, 0.0, 1.067], 'method': 'bogus'},
        {'target': [0.1, 0.0, 1.067], 'current': [3.0, -3.0], 'method': 'two-step'},
        {'target': [0.1, 0.0, 1.067], 'speed': 3},
        {'target': [0.1, 0.0, 0.01]},
        {'target': [0.6, 0.0, 1.067]},
    ]
    text = '\n'.join(line if isinstance(line, str) else json.dumps(line) for line in lines) + '\n'
    p = risley('solve', '--batch', stdin=text)
    out = [json.loads(line) for line in p.stdout.splitlines()]
    assert len(out) == len(lines)
    assert out[0]['status'] == 'ok' and out[0]['residual'] < 1e-7
    assert set(out[0]) >= {'theta1', 'theta2', 'iterations', 'residual', 'status'}
    assert 'line 2' in out[1]['error'] and 'JSON' in out[1]['error']
    assert "'target'" in out[2]['error'] and '3 numbers' in out[2]['error']
    assert out[3]['status'] == 'blind_zone'
    assert "'method'" in out[4]['error']
    assert out[5]['method'] == 'two-step' and abs(out[5]['theta1'] - 3.0) <= math.pi
    assert 'unknown key' in out[6]['error'] and 'speed' in out[6]['error']
    assert 'beyond surface 4' in out[7]['error']
    assert out[8]['status'] == 'out_of_range'
    assert p.returncode == 1  # some lines failed; every line still answered


def test_batch_locate_and_trace_agree():
    trace_in = json.dumps({'theta1': 0.4, 'theta2': -1.0, 'distance': 2.0})
    locate_in = json.dumps(
        {'pixel': [679.5, 511.5], 'theta1': 0.4, 'theta2': -1.0, 'distance': 2.0}
    )
    t = json.loads(risley('trace', '--batch', stdin=trace_in + '\n').stdout)
    loc = json.loads(risley('locate', '--batch', stdin=locate_in + '\n').stdout)
    assert loc['target_point'] == pytest.approx(t['target_point'], abs=1e-15)
    bad = risley('locate', '--batch', stdin='{"pixel": [NaN, 1], "theta1": 0, "theta2": 0}\n')
    assert 'finite' in json.loads(bad.stdout)['error']


def test_thousands_of_cases_in_one_process():
    text = ''.join(
        json.dumps({'target': [0.001 * (i % 150) + 0.01, 0.02, 1.067]}) + '\n' for i in range(3000)
    )
    p = risley('solve', '--batch', stdin=text)
    out = p.stdout.splitlines()
    assert p.returncode == 0 and len(out) == 3000
    assert all(json.loads(line)['residual'] < 1e-7 for line in out[::97])


def test_missing_argument_and_bad_config_are_clear(tmp_path):
    p = risley('trace', '--theta1', '0')
    assert p.returncode == 2 and "missing key 'theta2'" in p.stderr
    bad = tmp_path / 'bad.yaml'
    bad.write_text(CONFIG.read_text().replace('refractive_index: 1.517', 'refractive_index: 0.8'))
    p = risley('trace', '--theta1', '0', '--theta2', '0', '--config', str(bad))
    assert p.returncode == 2 and 'prism.refractive_index' in p.stderr and '> 1' in p.stderr


def test_demo_prints_the_fig9_comparison():
    p = risley('demo', '--points', '40', '--json')
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert 3e-3 < s['two_step_error_max'] < 6e-3
    assert s['irm_error_max'] <= 1e-7 and s['exact_error_max'] <= 1e-7
    assert s['irm_iterations_max'] < 9


def test_ranging_command_is_there():
    p = risley('ranging', '--help')
    assert p.returncode == 0 and '--sigma-px' in p.stdout


@pytest.mark.slow
def test_loop_compares_the_estimators_and_refuses_bad_flags():
    p = risley('loop', '--path', 'circle', '--json')
    assert p.returncode == 0, p.stderr
    (row,) = json.loads(p.stdout)
    assert row['path'].startswith('circle')
    # The default predicts acceleration too: on a circle it wins by far (0.36 vs 2.3 px).
    assert row['kalman'] < 0.5 * row['line_fit']
    assert 0.0 <= row['causal_bound'] < row['kalman']
    p = risley('loop', '--latency', '0')
    assert p.returncode == 2 and '--latency' in p.stderr and '0.005' in p.stderr
    p = risley('loop', '--path', 'no such path')
    assert p.returncode == 2 and 'Q1-Q4 50 mm/s' in p.stderr


def test_a_reader_that_goes_away_ends_the_command_quietly():
    # `risley solve --batch ... | head -1`: the pipe closes while answers are still coming.
    exe = shutil.which('risley')
    cmd = [exe] if exe else [sys.executable, '-m', 'risley_core.apps.cli']
    line = json.dumps({'target': [0.05, 0.02, 1.067]}) + '\n'
    p = subprocess.Popen(cmd + ['solve', '--batch'], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT,
                         env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)))
    p.stdin.write((line * 1200).encode())  # 48 kB: within the pipe's buffer, never blocks
    p.stdin.close()  # 1200 answers, some 300 kB: more than stdout's pipe holds
    assert json.loads(p.stdout.readline())['status'] == 'ok'
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141 and 'Traceback' not in err, err


# -- the subcommand contract (risley_core/risley_core/apps/cli.py) -------------------------

IMPORTED = """
import json, sys
from risley_core.apps.cli import main
try:
    status = main(sys.argv[1:])
except SystemExit as exc:  # --help
    status = exc.code
print(json.dumps({'status': status, 'modules': sorted(sys.modules)}))
"""


def modules_imported_by(*args):
    """Return (exit status, the modules imported) of `risley ARGS` run in a fresh process."""
    p = subprocess.run([sys.executable, '-c', IMPORTED, *args], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)), cwd=ROOT,
                       timeout=120)
    report = json.loads(p.stdout.splitlines()[-1])
    return report['status'], set(report['modules'])


def command_modules():
    from importlib.metadata import entry_points

    return {e.name: e.value for e in entry_points(group='risley.commands')}


def test_a_subcommand_imports_its_own_module_only_and_trace_no_ros():
    """`risley trace` loads no other subcommand's module and no rclpy; `launch` no rclpy."""
    commands = command_modules()
    status, modules = modules_imported_by('trace', '--theta1', '0', '--theta2', '0',
                                          '--config', str(CONFIG))
    assert status == 0
    assert not {m for m in modules if m == 'rclpy' or m.startswith('rclpy.')}
    assert {m for m in commands.values() if m in modules} == {commands['trace']}
    status, modules = modules_imported_by('launch', '--help')
    assert status == 0 and 'rclpy' not in modules
    assert {m for m in commands.values() if m in modules} == {commands['launch']}
    # The listing needs them all: `risley --help` loads every subcommand's module.
    status, modules = modules_imported_by('--help')
    assert status == 0 and set(commands.values()) <= modules


def test_every_subcommand_is_one_module_of_the_one_group():
    """Both packages list each subcommand as a module (no `:attr`), the help order names them."""
    from risley_core.apps.cli import LISTING_ORDER

    commands = command_modules()
    assert {'trace', 'locate', 'solve', 'analyze', 'launch', 'experiment', 'view'} <= set(commands)
    assert all(':' not in value for value in commands.values()), commands
    assert {v.split('.')[0] for v in commands.values()} == {'risley_core', 'risley_tools'}
    assert set(LISTING_ORDER) <= set(commands)


def test_a_broken_plugin_leaves_the_core_working(tmp_path):
    """A command whose module is missing or whose flags raise is unavailable; the rest works."""
    info = tmp_path / 'risley_broken_plugins-0.0.dist-info'
    info.mkdir()
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: risley-broken-plugins\n'
                                   'Version: 0.0\n')
    (info / 'entry_points.txt').write_text('[risley.commands]\n'
                                           'missing = risley_no_such_module\n'
                                           'halfway = risley_halfway_plugin\n')
    (tmp_path / 'risley_halfway_plugin.py').write_text(
        "HELP = 'imports, then fails adding its flags'\n\n"
        'def add_arguments(parser):\n'
        "    raise RuntimeError('no flags today')\n\n"
        'def main(args):\n'
        '    return 0\n')
    exe = [sys.executable, '-m', 'risley_core.apps.cli']
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), *sys.path]))

    def run(*args):
        return subprocess.run([*exe, *args], capture_output=True, text=True, env=env, cwd=ROOT,
                              timeout=120)

    listing = run('--help')
    assert listing.returncode == 0, listing.stderr
    assert "(unavailable: No module named 'risley_no_such_module')" in listing.stdout
    assert '(unavailable: no flags today)' in listing.stdout
    assert 'forward trace of the boresight' in listing.stdout  # the core's are all there
    p = run('trace', '--theta1', '0', '--theta2', '0', '--json', '--config', str(CONFIG))
    assert p.returncode == 0 and json.loads(p.stdout)['status'] == 'ok', p.stderr
    p = run('missing')
    assert p.returncode == 2
    assert ("risley: command 'missing' is unavailable: ModuleNotFoundError: No module named "
            "'risley_no_such_module'") in p.stderr
    p = run('halfway', '--anything')
    assert p.returncode == 2
    assert "command 'halfway' is unavailable: RuntimeError: no flags today" in p.stderr
