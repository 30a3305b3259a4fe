"""
The pointing requests of `risley trace`, `locate` and `solve`: checks, answers, batches.

A request is a dict (the flags, or one JSON line of `--batch`); each handler checks it
(`RequestError` says what is wrong) and answers with a dict.  `run_batch` answers a stream
of JSON lines, one strict-JSON line each; `main` runs one command from its flags.  The
commands themselves are `risley_core.apps.trace`, `locate` and `solve`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
import io
import json
import math
import sys
from typing import Any

from risley_core.apps.arguments import add_common
from risley_core.config.files import load_config, strict_json
from risley_core.optics.geometry import System
from risley_core.optics.solve import METHODS, Solver
from risley_core.optics.trace import locate, trace


class RequestError(ValueError):
    """A request (command-line or JSON line) is malformed; the message says how."""


# Sane bounds, far beyond any real use: past them the optics lose all precision (cos of
# 1e300 rad) or overflow to inf/NaN, so such input is rejected, not traced.
MAX_ANGLE = 1e6  # |theta| [rad]
MAX_LENGTH = 1e6  # |target coordinate|, D2 [m]
MAX_LINE_BYTES = 1_000_000  # a batch line, without its line end
# A pixel may lie off the image (extrapolation), but at most one image size beyond an edge.
PIXEL_MARGIN = 1.0  # [image sizes]


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else f'{text[:limit]}... ({len(text)} characters)'


def _show(value: Any, limit: int = 60) -> str:
    """Return the repr of a request value, cut short: an answer must not echo a 1 MB input."""
    try:
        text = repr(value)
    except (ValueError, RecursionError):  # an int past the digit limit, deep nesting
        text = f'<{type(value).__name__}>'
    return _cut(text, limit)


def _vector(request: dict, key: str, length: int, limit: float, unit: str) -> list[float]:
    value = request.get(key)
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise RequestError(f"'{key}' must be a list of {length} numbers, got {_show(value)}")
    return [_finite(key, item, limit, unit) for item in value]


def _finite(key: str, value: Any, limit: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RequestError(f"'{key}' must be a number, got {_show(value)}")
    try:
        number = float(value)
    except OverflowError:  # an int of hundreds of digits
        raise RequestError(
            f"'{key}' = {_show(value)} is too large: it overflows a float"
        ) from None
    if math.isnan(number):
        raise RequestError(f"'{key}' must be finite, got {number!r}")
    if math.isinf(number):
        raise RequestError(
            f"'{key}' must be finite, got {number!r} (a number beyond +-1.8e308 overflows to inf)"
        )
    if abs(number) > limit:
        raise RequestError(
            f"'{key}' = {number:g} {unit} is out of range: |{key}| must be <= {limit:g} {unit}"
        )
    return number


def _scalar(
    request: dict, key: str, limit: float, unit: str, default: float | None = None
) -> float:
    if key not in request or request[key] is None:
        if default is None:
            raise RequestError(f"missing key '{key}'")
        return default
    return _finite(key, request[key], limit, unit)


def _distance(request: dict, system: System) -> float:
    distance = _scalar(request, 'distance', MAX_LENGTH, 'm', system.target_distance)
    if distance <= 0.0:
        raise RequestError(f"'distance' = {distance!r} must be > 0 m (and <= {MAX_LENGTH:g} m)")
    return distance


def _check_keys(request: Any, allowed: set[str]) -> dict:
    if not isinstance(request, dict):
        raise RequestError(f'a request must be a JSON object, got {type(request).__name__}')
    unknown = sorted(set(request) - allowed)
    if unknown:
        shown = ', '.join(_show(k) for k in unknown[:5]) + (', ...' if len(unknown) > 5 else '')
        raise RequestError(f'unknown key(s) {shown}; allowed: {", ".join(sorted(allowed))}')
    return request


def _trace_result(result) -> dict:
    return {
        'direction': result.direction.tolist(),
        'exit_point': result.exit_point.tolist(),
        'target_point': result.target_point.tolist(),
        'status': result.status.label,
    }


def do_trace(request: dict, system: System, solver: Solver) -> dict:
    """
    `risley trace`: trace the boresight at `theta1`, `theta2` [rad] to D2 = `distance` [m].

    `distance` defaults to the system's; raises RequestError for a malformed request.
    """
    _check_keys(request, {'theta1', 'theta2', 'distance'})
    distance = _distance(request, system)
    result = trace(
        system.prisms,
        _scalar(request, 'theta1', MAX_ANGLE, 'rad'),
        _scalar(request, 'theta2', MAX_ANGLE, 'rad'),
        distance,
    )
    return _trace_result(result)


def do_locate(request: dict, system: System, solver: Solver) -> dict:
    """
    `risley locate`: locate the target seen at `pixel` [u, v] [px] at `theta1`, `theta2` [rad].

    The target is on the plane at `distance` [m]; raises RequestError for a malformed request.
    """
    _check_keys(request, {'pixel', 'theta1', 'theta2', 'distance'})
    distance = _distance(request, system)
    pixel = _vector(request, 'pixel', 2, math.inf, 'px')
    camera = system.camera
    for name, value, size, side in (
        ('u', pixel[0], camera.width, 'wide'),
        ('v', pixel[1], camera.height, 'high'),
    ):
        lo, hi = -PIXEL_MARGIN * size, (1.0 + PIXEL_MARGIN) * size
        if not lo <= value <= hi:
            raise RequestError(
                f"'pixel' {name} = {value:g} px is out of range: it must be in "
                f'[{lo:g}, {hi:g}] px (the image is {size} px {side}, and a pixel '
                f'may lie at most that far beyond an edge)'
            )
    result = locate(
        system,
        pixel,
        _scalar(request, 'theta1', MAX_ANGLE, 'rad'),
        _scalar(request, 'theta2', MAX_ANGLE, 'rad'),
        distance,
    )
    return _trace_result(result)


def do_solve(request: dict, system: System, solver: Solver) -> dict:
    """
    `risley solve`: solve for the prism angles that point at `target` [x, y, z] [m].

    Optional `current` [rad] and `method`; raises RequestError for a malformed request or
    target.
    """
    _check_keys(request, {'target', 'current', 'method'})
    target = _vector(request, 'target', 3, MAX_LENGTH, 'm')
    current = (
        _vector(request, 'current', 2, MAX_ANGLE, 'rad')
        if request.get('current') is not None
        else None
    )
    method = request.get('method', 'exact')
    if method not in METHODS:
        raise RequestError(f"'method' must be one of {', '.join(METHODS)}, got {_show(method)}")
    try:
        solution = solver.solve(target, current=current, method=method)
    except ValueError as exc:
        raise RequestError(str(exc)) from exc
    return {
        'theta1': solution.theta1,
        'theta2': solution.theta2,
        'iterations': solution.iterations,
        'residual': solution.residual,
        'status': solution.status,
        'alternative': list(solution.alternative),
        'method': solution.method,
    }


HANDLERS: dict[str, Callable[[dict, System, Solver], dict]] = {
    'trace': do_trace,
    'locate': do_locate,
    'solve': do_solve,
}


def _format_human(name: str, result: dict) -> str:
    lines = []
    for key, value in result.items():
        if isinstance(value, list):
            text = '[' + ', '.join(f'{v: .9g}' for v in value) + ']'
        elif isinstance(value, float):
            text = f'{value:.9g}'
            if key.startswith('theta'):
                text += f' rad ({math.degrees(value):.6f} deg)'
        else:
            text = str(value)
        lines.append(f'{key:>13}: {text}')
    return '\n'.join(lines)


# Exit statuses of a batch: every line answered; some lines malformed; an internal error.
EXIT_OK, EXIT_MALFORMED, EXIT_INTERNAL = 0, 1, 3
_JSON_SPACE = b' \t\r\n'


def _dumps(value: Any) -> str:
    return json.dumps(strict_json(value), allow_nan=False)


def _as_bytes(chunk: bytes | str) -> bytes:
    if isinstance(chunk, bytes):
        return chunk
    # A text stream: undo surrogateescape so a bad byte is reported, not re-encoded.
    try:
        return chunk.encode('utf-8', 'surrogateescape')
    except UnicodeEncodeError:
        return chunk.encode('utf-8', 'surrogatepass')


def _read_lines(stream) -> Iterator[tuple[bytes, int]]:
    """
    Yield the lines of `stream` (binary or text) without their line end, with their length.

    Lines are split at LF only (a CR before it is dropped), each with its length in bytes.  A
    line longer than MAX_LINE_BYTES is cut there and the rest is skipped, so memory stays
    bounded.
    """
    while True:
        chunk = stream.readline(MAX_LINE_BYTES + 2)
        if not chunk:
            return
        full = len(chunk) >= MAX_LINE_BYTES + 2
        line = _as_bytes(chunk)
        end = line
        size = len(line)
        if full and not line.endswith(b'\n'):
            while True:  # skip the rest of an over-long line
                rest = stream.readline(1 << 16)
                if not rest:
                    break
                end = _as_bytes(rest)
                size += len(end)
                if end.endswith(b'\n'):
                    break
        if end.endswith(b'\n'):
            size -= 2 if end.endswith(b'\r\n') else 1
            if line is end:
                line = line[:size]
        yield line, size


def _parse_line(raw: bytes, size: int, first: bool) -> Any:
    """Return the JSON value of one batch line; RequestError says why there is none."""
    if size > MAX_LINE_BYTES:
        raise RequestError(f'line too long: {size} bytes, the limit is {MAX_LINE_BYTES}')
    if not raw.strip(_JSON_SPACE):
        raise RequestError('empty line')
    try:
        text = raw.decode('utf-8-sig' if first else 'utf-8')  # a BOM may open the input
    except UnicodeDecodeError as exc:
        raise RequestError(
            f'not valid UTF-8: byte 0x{raw[exc.start]:02x} at byte offset {exc.start} '
            f'(counting from 0)'
        ) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RequestError(f'not valid JSON: {exc.msg} at column {exc.colno}') from None
    except RecursionError:
        raise RequestError('not valid JSON: nesting too deep') from None
    except ValueError as exc:  # an int past sys.get_int_max_str_digits()
        raise RequestError(
            f'not valid JSON: a number is too long ({_cut(str(exc), 80)})'
        ) from None


def _internal(exc: BaseException) -> str:
    return f'internal error: {type(exc).__name__}: {_cut(str(exc), 200)}'


def run_batch(name: str, system: System, solver: Solver, stdin, stdout) -> int:
    """
    Answer the JSON lines of `stdin` (a binary or text stream) on `stdout`.

    Each input line, blank ones included, gets exactly one strict-JSON line, in order,
    flushed at once so a caller driving the batch through a pipe can wait for it.  A
    malformed line (not UTF-8, not JSON, empty, too long, a bad or out-of-range value)
    gets {"error": "line N: ...", "line": N}; an exception that is not the request's
    fault (a bug or a limit of the core) gets {"error": "line N: internal error: ...",
    "line": N, "internal": true}.  The batch always goes on.  Returns the exit status:
    0 every line answered without error, 1 some lines malformed, 3 some line hit an
    internal error (whether or not others were malformed).
    """
    handler = HANDLERS[name]
    malformed = internal = 0
    for number, (raw, size) in enumerate(_read_lines(stdin), start=1):
        try:
            text = _dumps(handler(_parse_line(raw, size, number == 1), system, solver))
        except RequestError as exc:
            text = _dumps({'error': f'line {number}: {exc}', 'line': number})
            malformed += 1
        except Exception as exc:  # noqa: BLE001 - one line must not abort the batch
            text = _dumps(
                {'error': f'line {number}: {_internal(exc)}', 'line': number, 'internal': True}
            )
            internal += 1
        stdout.write(text + '\n')
        stdout.flush()
    return EXIT_INTERNAL if internal else EXIT_MALFORMED if malformed else EXIT_OK


def main(name: str, args: argparse.Namespace) -> int:
    """Run the command `name` (trace, locate, solve) from its flags; return the exit status."""
    system, solver = load_config(args.config)
    if args.batch:
        stdin = getattr(sys.stdin, 'buffer', sys.stdin)  # bytes: a bad byte costs one line only
        return run_batch(
            name, system, solver, stdin if stdin is not None else io.BytesIO(), sys.stdout
        )
    request: dict[str, Any] = {}
    for key in ('theta1', 'theta2', 'distance', 'pixel', 'target', 'current', 'method'):
        value = getattr(args, key, None)
        if value is not None:
            request[key] = value
    try:
        result = HANDLERS[name](request, system, solver)
    except RequestError as exc:
        message, status = str(exc), 2
    except Exception as exc:  # noqa: BLE001 - a message and a status, as in a batch
        message, status = _internal(exc), EXIT_INTERNAL
    else:
        print(_dumps(result) if args.json else _format_human(name, result))
        return 0
    if args.json:
        print(_dumps({'error': message}))
    else:
        print(f'risley {name}: {message}', file=sys.stderr)
    return status


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags every pointing command has: --config, --json, --batch."""
    add_common(parser)
    parser.add_argument(
        '--batch',
        action='store_true',
        help='read JSON lines on stdin, write one JSON line per input line '
        '(an error object for a bad one); exit status 0 if every line '
        'was answered without error, 1 if some were malformed, 3 if '
        'some hit an internal error',
    )
