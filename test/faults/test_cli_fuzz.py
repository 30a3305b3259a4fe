"""
`risley trace/locate/solve --batch` under fuzzed input.

Every line gets exactly one strict JSON answer, in order, and no input can make the batch crash
or abort.
"""

import io
import json
import math
import os
import random
import select
import shutil
import subprocess
import sys
import time

import pytest
from risley_core.apps import cli
from risley_core.apps.pointing import HANDLERS, MAX_ANGLE, MAX_LENGTH, MAX_LINE_BYTES, run_batch
from risley_core.config import load_config
from risley_core.optics import METHODS
from suite import CONFIG, record_figure, ROOT

LINES = 2000


@pytest.fixture(scope='module')
def loaded():
    return load_config(str(CONFIG))


def strict_loads(text):
    def no_constant(name):
        raise ValueError(f'{name} is not strict JSON')

    return json.loads(text, parse_constant=no_constant)


def report(case, **figures):
    print(f'{case}: ' + ', '.join(f'{k}={v}' for k, v in figures.items()))
    record_figure(case, **figures)


# -- the fuzzer ---------------------------------------------------------------------------


class Raw:
    """JSON text put into a request as is (1e400, NaN, 10^5 brackets: json.dumps can't)."""

    def __init__(self, text):
        self.text = text


def encode(request):
    """json.dumps of `request`, with Raw values spliced in as their text."""
    raws = []

    def mark(value):
        if isinstance(value, Raw):
            raws.append(value.text)
            return f'\x00RAW{len(raws) - 1}'
        if isinstance(value, dict):
            return {k: mark(v) for k, v in value.items()}
        if isinstance(value, list):
            return [mark(v) for v in value]
        return value

    text = json.dumps(mark(request))
    for i, raw in enumerate(raws):
        text = text.replace(json.dumps(f'\x00RAW{i}'), raw, 1)
    return text


DEEP = Raw('[' * 100_000 + ']' * 100_000)


def bad_value(rng):
    """Return a value no request should hold."""
    digits = ''.join(rng.choice('0123456789') for _ in range(rng.randint(100, 600)))
    return rng.choice(
        [
            Raw('9' + digits),
            Raw('-9' + digits),
            Raw('1' + '0' * 5000),
            Raw('1e308'),
            Raw('-1e308'),
            Raw('1e400'),
            Raw('-1e400'),
            Raw('NaN'),
            Raw('Infinity'),
            Raw('-Infinity'),
            Raw('1e-400'),
            'abc',
            '',
            '1.0',
            None,
            True,
            False,
            [],
            {},
            {'a': 1},
            [[1, 2], [3]],
            [1],
            [1, 2, 3, 4],
            DEEP,
            Raw('[' * 100_000),
            10 ** rng.randint(7, 30),
            -(10 ** rng.randint(7, 30)),
            rng.uniform(-1e300, 1e300),
            2.5e6,
            -3e6,
            1e6 + 1,
        ]
    )


def valid(name, rng, system):
    """Return a request that must be answered without error."""
    angles = {'theta1': rng.uniform(-10, 10), 'theta2': rng.uniform(-10, 10)}
    if name == 'trace':
        request = angles
    elif name == 'locate':
        cam = system.camera
        request = {
            'pixel': [rng.uniform(0, cam.width - 1), rng.uniform(0, cam.height - 1)],
            **angles,
        }
    else:
        request = {
            'target': [rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(0.3, 5.0)],
            'method': rng.choice(METHODS),
        }
        if rng.random() < 0.5:
            request['current'] = [rng.uniform(-10, 10), rng.uniform(-10, 10)]
        return request
    if rng.random() < 0.5:
        request['distance'] = rng.uniform(0.1, 10.0)
    return request


def extreme(rng, limit):
    """Return a number within [-limit, limit], often right at it or tiny."""
    return rng.choice(
        [
            limit,
            -limit,
            0.0,
            5e-324,
            -1e-300,
            math.copysign(10 ** rng.uniform(-300, math.log10(limit)), rng.random() - 0.5),
        ]
    )


def edge(name, rng, system):
    """
    Return a request with every value inside the allowed range but at its extremes.

    It may be refused (a target behind the prisms) but never crash.
    """
    request = valid(name, rng, system)
    for key in ('theta1', 'theta2'):
        if key in request and rng.random() < 0.7:
            request[key] = extreme(rng, MAX_ANGLE)
    if 'distance' in request or name != 'solve' and rng.random() < 0.5:
        request['distance'] = rng.choice([MAX_LENGTH, 5e-324, 1e-300, 10 ** rng.uniform(-300, 6)])
    if name == 'locate':
        w, h = system.camera.width, system.camera.height
        request['pixel'] = [
            rng.choice([-w, 2 * w, rng.uniform(-w, 2 * w)]),
            rng.choice([-h, 2 * h, rng.uniform(-h, 2 * h)]),
        ]
    if name == 'solve':
        d1 = system.prisms.plane_separation
        request['target'] = [
            extreme(rng, MAX_LENGTH),
            extreme(rng, MAX_LENGTH),
            rng.choice(
                [MAX_LENGTH, d1 * (1 + 1e-15), d1, -MAX_LENGTH, d1 + 10 ** rng.uniform(-300, 6)]
            ),
        ]
        if 'current' in request:
            request['current'] = [extreme(rng, MAX_ANGLE), extreme(rng, MAX_ANGLE)]
    return request


def mutated(name, rng, system):
    """Return a valid request with keys or values broken."""
    request = valid(name, rng, system)
    for _ in range(rng.randint(1, 3)):
        key = rng.choice(list(request))
        kind = rng.random()
        if kind < 0.15:
            del request[key]
            if not request:
                break
        elif kind < 0.3:
            request[rng.choice([key.upper(), key + '_', '', key + '\x00', 'é' + key])] = (
                request.pop(key)
            )
            break
        elif kind < 0.45 and isinstance(request[key], list):
            request[key][rng.randrange(len(request[key]))] = bad_value(rng)
        else:
            request[key] = bad_value(rng)
    text = encode(request)
    if rng.random() < 0.1:  # a duplicate key, which json accepts (the last one wins)
        text = text.replace('{', '{"theta1": 1e999, ', 1)
    return text.encode('utf-8')


def noise(rng):
    """Random bytes without a line feed: invalid UTF-8, NUL, CR, control bytes."""
    return bytes(
        rng.choice([b for b in range(256) if b != 0x0A]) for _ in range(rng.randint(1, 200))
    )


def fuzz_lines(name, seed, system):
    """LINES lines as (kind, bytes), and the batch input with mixed LF and CR LF ends."""
    rng = random.Random(seed)
    lines = []
    for i in range(LINES):
        r = rng.random()
        if i < 3:  # over-long lines, early so the rest shows the batch went on after them
            kind, line = (
                'long',
                b'{"theta1": ' + b'1' * (MAX_LINE_BYTES + rng.randint(0, 300_000)) + b'}',
            )
        elif r < 0.25:
            kind, line = 'valid', encode(valid(name, rng, system)).encode()
        elif r < 0.30:
            kind = 'valid'  # padded to just under the limit: still answered
            body = encode(valid(name, rng, system)).encode()
            line = body + b' ' * (rng.choice([1000, MAX_LINE_BYTES - len(body)]))
        elif r < 0.45:
            kind, line = 'edge', encode(edge(name, rng, system)).encode()
        elif r < 0.70:
            kind, line = 'mutated', mutated(name, rng, system)
        elif r < 0.75:
            kind, line = 'blank', rng.choice([b'', b' ', b'\t', b' \r', b'  \t  '])
        elif r < 0.82:
            kind = 'bad_utf8'
            body = encode(valid(name, rng, system)).encode()
            cut = rng.randrange(len(body))
            bad = rng.choice([b'\xff', b'\xc3\x28', b'\xed\xa0\x80', b'\xe2\x82', b'\x80'])
            line = body[:cut] + bad + body[cut:]
        elif r < 0.87:
            kind, line = 'noise', noise(rng)
        elif r < 0.92:
            kind = 'broken'  # a valid request cut short, with a NUL, or a BOM mid-input
            body = encode(valid(name, rng, system)).encode()
            line = rng.choice(
                [
                    body[: rng.randrange(len(body))],
                    body.replace(b':', b':\x00', 1),
                    b'\xef\xbb\xbf' + body,
                    b'\x00' * rng.randint(1, 50),
                ]
            )
        else:
            kind = 'not_object'
            line = rng.choice(
                [
                    b'[1, 2]',
                    b'3',
                    b'"theta1"',
                    b'null',
                    b'true',
                    b'[' * 100_000,
                    b'{' * 100_000,
                    b'{"a":' * 50_000 + b'1' + b'}' * 50_000,
                ]
            )
        assert b'\n' not in line
        lines.append((kind, line))
    ends = [rng.choice([b'\n', b'\r\n']) for _ in lines]
    data = b''.join(line + end for (_, line), end in zip(lines, ends))
    return lines, data[: -len(ends[-1])]  # the last line without a line end


@pytest.mark.parametrize('name', ['trace', 'locate', 'solve'])
def test_fuzzed_batch_answers_every_line(name, loaded):
    system, solver = loaded
    lines, data = fuzz_lines(name, seed=7 + len(name), system=system)
    out = io.StringIO()
    start = time.perf_counter()
    status = run_batch(name, system, solver, io.BytesIO(data), out)
    seconds = time.perf_counter() - start
    answers = out.getvalue().split('\n')
    assert answers[-1] == ''  # every answer ends with a line feed
    answers = [strict_loads(a) for a in answers[:-1]]
    assert len(answers) == len(lines) == LINES
    figures = {
        'lines': len(lines),
        'answered': len(answers),
        'ok': 0,
        'malformed': 0,
        'internal': 0,
    }
    for number, ((kind, line), answer) in enumerate(zip(lines, answers), start=1):
        assert isinstance(answer, dict)
        assert 'internal' not in answer, (kind, line[:200], answer)
        if 'error' not in answer:
            figures['ok'] += 1
            continue
        figures['malformed'] += 1
        assert answer['line'] == number and answer['error'].startswith(f'line {number}: ')
        assert len(answer['error']) < 1000  # a 1 MB input is not echoed back
        assert kind not in ('valid',), (line[:200], answer)
        if kind == 'blank':
            assert answer['error'] == f'line {number}: empty line'
        elif kind == 'bad_utf8':
            assert 'not valid UTF-8' in answer['error'] and 'byte offset' in answer['error']
        elif kind == 'long':
            assert (
                answer['error']
                == f'line {number}: line too long: {len(line)} bytes, the limit is 1000000'
            )
    assert figures['ok'] + figures['malformed'] == LINES
    assert status == 1  # some lines malformed, none internal
    report(f'cli_fuzz_{name}', **figures, seconds=round(seconds, 2))


def test_text_stream_and_known_limits_are_request_errors(loaded):
    system, solver = loaded
    big = '123456789' * 50
    text = (
        '\n'.join(
            [
                '{"theta1": 0.1, "theta2": 0.2}',
                '\udcff',  # a byte a text stream decoded with surrogateescape
                f'{{"theta1": {big}, "theta2": 0}}',
                '{"theta1": 1e400, "theta2": 0}',
                '{"theta1": 2e6, "theta2": 0}',
                '{"theta1": 0, "theta2": 0, "distance": 1e7}',
                '[' * 100_000,
                '{"theta1": ' + '1' * 5000 + ', "theta2": 0}',
                '{"theta1": 0, "theta2": 0}',
            ]
        )
        + '\r\n'
    )
    out = io.StringIO()
    assert run_batch('trace', system, solver, io.StringIO(text), out) == 1
    answers = [strict_loads(a) for a in out.getvalue().splitlines()]
    assert len(answers) == 9
    errors = [a.get('error', '') for a in answers]
    assert 'error' not in answers[0] and 'error' not in answers[8]
    assert 'not valid UTF-8: byte 0xff at byte offset 0' in errors[1]
    assert 'too large' in errors[2] and 'overflows a float' in errors[2] and len(errors[2]) < 200
    assert 'must be finite' in errors[3]
    assert 'out of range' in errors[4] and '1e+06 rad' in errors[4]
    assert 'out of range' in errors[5] and '1e+06 m' in errors[5]
    assert 'nesting too deep' in errors[6]
    assert 'number is too long' in errors[7]

    out = io.StringIO()
    request = (
        '{"pixel": [1e300, 1], "theta1": 0, "theta2": 0}\n'
        '{"pixel": [100000, 1], "theta1": 0, "theta2": 0}\n'
    )
    assert run_batch('locate', system, solver, io.BytesIO(request.encode()), out) == 1
    for answer in map(strict_loads, out.getvalue().splitlines()):
        assert "'pixel' u" in answer['error'] and '[-1360, 2720] px' in answer['error']


def test_non_finite_results_are_null(loaded, monkeypatch):
    system, solver = loaded
    # Within the allowed input range the optics stay finite, so fake a result that is not.
    monkeypatch.setitem(
        HANDLERS,
        'trace',
        lambda request, system, solver: {
            'target_point': [math.nan, math.inf, 1.0],
            'residual': -math.inf,
            'status': 'tir',
        },
    )
    out = io.StringIO()
    assert run_batch('trace', system, solver, io.BytesIO(b'{}\n'), out) == 0
    assert strict_loads(out.getvalue()) == {
        'target_point': [None, None, 1.0],
        'residual': None,
        'status': 'tir',
    }


def test_internal_error_is_contained_and_exits_3(loaded, monkeypatch):
    system, solver = loaded
    real = HANDLERS['trace']

    def flaky(request, system, solver):
        if request.get('theta1') == 0.5:
            raise ZeroDivisionError('float division by zero')
        return real(request, system, solver)

    monkeypatch.setitem(HANDLERS, 'trace', flaky)
    lines = [
        b'{"theta1": 0.1, "theta2": 0}',
        b'{"theta1": 0.5, "theta2": 0}',
        b'{bad',
        b'{"theta1": 0.2, "theta2": 0}',
    ]
    out = io.StringIO()
    assert run_batch('trace', system, solver, io.BytesIO(b'\n'.join(lines) + b'\n'), out) == 3
    answers = [strict_loads(a) for a in out.getvalue().splitlines()]
    assert len(answers) == 4
    assert answers[1] == {
        'error': 'line 2: internal error: ZeroDivisionError: float division by zero',
        'line': 2,
        'internal': True,
    }
    assert 'internal' not in answers[2] and answers[2]['line'] == 3
    assert answers[0]['status'] == answers[3]['status'] == 'ok'


def test_flag_mode_huge_pixel_is_a_clear_error(capsys):
    status = cli.main(
        [
            'locate',
            '--pixel',
            '1e300',
            '1',
            '--theta1',
            '0',
            '--theta2',
            '0',
            '--config',
            str(CONFIG),
        ]
    )
    captured = capsys.readouterr()
    assert status == 2
    assert "risley locate: 'pixel' u = 1e+300 px is out of range" in captured.err
    assert 'Traceback' not in captured.err and captured.out == ''


def risley_env(**changes):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    env.pop('PYTHONIOENCODING', None)
    env.update(changes)
    return env


@pytest.mark.parametrize(
    'env',
    [
        {'LC_ALL': 'C.UTF-8', 'PYTHONUTF8': '1'},
        {'LC_ALL': 'C.UTF-8', 'PYTHONIOENCODING': 'utf-8:strict'},
    ],
    ids=['utf8-mode', 'strict-io'],
)
def test_console_script_survives_a_bad_byte(env):
    exe = shutil.which('risley')
    assert exe, 'risley is not on PATH: source env.sh'
    stdin = b'{"theta1": 0.1, "theta2": 0}\n{"theta1": \xff}\n\n{"theta1": 0.2, "theta2": 0}\n'
    p = subprocess.run(
        [exe, 'trace', '--batch', '--config', str(CONFIG)],
        input=stdin,
        capture_output=True,
        env=risley_env(**env),
        cwd=ROOT,
        timeout=60,
    )
    assert 'Traceback' not in p.stderr.decode(errors='replace'), p.stderr
    answers = [strict_loads(a) for a in p.stdout.decode().splitlines()]
    assert len(answers) == 4 and p.returncode == 1
    assert answers[0]['status'] == 'ok' and answers[3]['status'] == 'ok'
    assert (
        answers[1]['error']
        == 'line 2: not valid UTF-8: byte 0xff at byte offset 11 (counting from 0)'
    )
    assert answers[2]['error'] == 'line 3: empty line'


def test_console_script_answers_each_line_as_it_comes():
    """A caller driving the batch through a pipe gets each answer before sending the next."""
    exe = shutil.which('risley')
    assert exe, 'risley is not on PATH: source env.sh'
    proc = subprocess.Popen(
        [exe, 'solve', '--batch', '--config', str(CONFIG)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=risley_env(),
        cwd=ROOT,
    )
    try:
        for line in (
            b'{"target": [0.1, 0.05, 1.067]}\n',
            b'\n',
            b'{"target": [0.05, 0.1, 2.0]}\n',
        ):
            proc.stdin.write(line)
            proc.stdin.flush()
            ready, _, _ = select.select([proc.stdout], [], [], 60)
            assert ready, 'no answer within 60 s: the answer was not flushed'
            assert isinstance(strict_loads(proc.stdout.readline()), dict)
        proc.stdin.close()
        assert proc.wait(timeout=60) == 1  # the blank line
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
