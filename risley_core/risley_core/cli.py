"""The `risley` command: trace, locate, solve, demo and bench on the command line.

Subcommands that need ROS (launching and recording the graph) are not defined here:
node packages add them through the entry-point group `risley.commands`, each entry a
callable `register(subparsers)`, so this core stays free of ROS.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

from . import __version__
from .config import ConfigError, default_config_path, load_parameters, system_from_parameters
from .geometry import System
from .solve import METHODS, Solver
from .trace import locate, trace

PLUGIN_GROUP = "risley.commands"


class RequestError(ValueError):
    """A request (command-line or JSON line) is malformed; the message says how."""


def _vector(request: dict, key: str, length: int) -> list[float]:
    value = request.get(key)
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise RequestError(f"'{key}' must be a list of {length} numbers, got {value!r}")
    return [_finite(key, item) for item in value]


def _finite(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RequestError(f"'{key}' must be a number, got {value!r}")
    if not math.isfinite(value):
        raise RequestError(f"'{key}' must be finite, got {value!r}")
    return float(value)


def _scalar(request: dict, key: str, default: float | None = None) -> float:
    if key not in request or request[key] is None:
        if default is None:
            raise RequestError(f"missing key '{key}'")
        return default
    return _finite(key, request[key])


def _check_keys(request: Any, allowed: set[str]) -> dict:
    if not isinstance(request, dict):
        raise RequestError(f"a request must be a JSON object, got {type(request).__name__}")
    unknown = sorted(set(request) - allowed)
    if unknown:
        raise RequestError(f"unknown key(s) {', '.join(repr(k) for k in unknown)}; "
                           f"allowed: {', '.join(sorted(allowed))}")
    return request


def _trace_result(result) -> dict:
    return {
        "direction": result.direction.tolist(),
        "exit_point": result.exit_point.tolist(),
        "target_point": result.target_point.tolist(),
        "status": result.status,
    }


def do_trace(request: dict, system: System, solver: Solver) -> dict:
    _check_keys(request, {"theta1", "theta2", "distance"})
    distance = _scalar(request, "distance", system.target_distance)
    if distance <= 0.0:
        raise RequestError(f"'distance' = {distance!r} must be > 0 m")
    result = trace(system.prisms, _scalar(request, "theta1"), _scalar(request, "theta2"), distance)
    return _trace_result(result)


def do_locate(request: dict, system: System, solver: Solver) -> dict:
    _check_keys(request, {"pixel", "theta1", "theta2", "distance"})
    distance = _scalar(request, "distance", system.target_distance)
    if distance <= 0.0:
        raise RequestError(f"'distance' = {distance!r} must be > 0 m")
    result = locate(system, _vector(request, "pixel", 2), _scalar(request, "theta1"),
                    _scalar(request, "theta2"), distance)
    return _trace_result(result)


def do_solve(request: dict, system: System, solver: Solver) -> dict:
    _check_keys(request, {"target", "current", "method"})
    target = _vector(request, "target", 3)
    current = _vector(request, "current", 2) if request.get("current") is not None else None
    method = request.get("method", "exact")
    if method not in METHODS:
        raise RequestError(f"'method' must be one of {', '.join(METHODS)}, got {method!r}")
    try:
        solution = solver.solve(target, current=current, method=method)
    except ValueError as exc:
        raise RequestError(str(exc)) from exc
    return {
        "theta1": solution.theta1,
        "theta2": solution.theta2,
        "iterations": solution.iterations,
        "residual": solution.residual,
        "status": solution.status,
        "alternative": list(solution.alternative),
        "method": solution.method,
    }


COMMANDS: dict[str, Callable[[dict, System, Solver], dict]] = {
    "trace": do_trace,
    "locate": do_locate,
    "solve": do_solve,
}


def _format_human(name: str, result: dict) -> str:
    lines = []
    for key, value in result.items():
        if isinstance(value, list):
            text = "[" + ", ".join(f"{v: .9g}" for v in value) + "]"
        elif isinstance(value, float):
            text = f"{value:.9g}"
            if key.startswith("theta"):
                text += f" rad ({math.degrees(value):.6f} deg)"
        else:
            text = str(value)
        lines.append(f"{key:>13}: {text}")
    return "\n".join(lines)


def _run_batch(name: str, system: System, solver: Solver, stdin, stdout) -> int:
    handler = COMMANDS[name]
    failures = 0
    for number, line in enumerate(stdin, start=1):
        if not line.strip():
            continue
        try:
            request = json.loads(line)
        except json.JSONDecodeError as exc:
            result: dict = {"error": f"line {number}: not valid JSON: {exc.msg}", "line": number}
            failures += 1
        else:
            try:
                result = handler(request, system, solver)
            except RequestError as exc:
                result = {"error": f"line {number}: {exc}", "line": number}
                failures += 1
        stdout.write(json.dumps(result) + "\n")
    stdout.flush()
    return 1 if failures else 0


def load_config(path: str | None) -> tuple[System, Solver]:
    params = load_parameters(path or default_config_path())
    system = system_from_parameters(params)
    solver = Solver(system.prisms,
                    tolerance=float(params.get("solver.tolerance", 1e-7)),
                    max_iterations=int(params.get("solver.max_iterations", 50)))
    return system, solver


def _command_main(args: argparse.Namespace) -> int:
    system, solver = load_config(args.config)
    if args.batch:
        return _run_batch(args.command, system, solver, sys.stdin, sys.stdout)
    request: dict[str, Any] = {}
    for key in ("theta1", "theta2", "distance", "pixel", "target", "current", "method"):
        value = getattr(args, key, None)
        if value is not None:
            request[key] = value
    try:
        result = COMMANDS[args.command](request, system, solver)
    except RequestError as exc:
        if args.json:
            print(json.dumps({"error": str(exc)}))
        else:
            print(f"risley {args.command}: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result) if args.json else _format_human(args.command, result))
    return 0


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="ROS 2 parameter file (default: config/risley.yaml)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="risley", description="Risley-prism imaging tracker (Li et al., Opt. Express 2020).")
    parser.add_argument("--version", action="version", version=f"risley {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def command(name: str, help_text: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        _add_common(p)
        p.add_argument("--batch", action="store_true",
                       help="read JSON lines on stdin, write one JSON line per input")
        p.set_defaults(func=_command_main)
        return p

    p = command("trace", "forward trace of the boresight for prism angles theta1, theta2")
    p.add_argument("--theta1", type=float, help="theta_r1 [rad]")
    p.add_argument("--theta2", type=float, help="theta_r2 [rad]")
    p.add_argument("--distance", type=float, help="D2 [m] (default: target.distance)")
    p = command("locate", "image-based inverse trace: where the target seen at a pixel is")
    p.add_argument("--pixel", type=float, nargs=2, metavar=("U", "V"), help="pixel [px]")
    p.add_argument("--theta1", type=float, help="theta_r1 [rad]")
    p.add_argument("--theta2", type=float, help="theta_r2 [rad]")
    p.add_argument("--distance", type=float, help="D2 [m] (default: target.distance)")
    p = command("solve", "prism angles that point the boresight at a target point")
    p.add_argument("--target", type=float, nargs=3, metavar=("X", "Y", "Z"),
                   help="target in the prism frame [m]")
    p.add_argument("--current", type=float, nargs=2, metavar=("THETA1", "THETA2"),
                   help="current prism angles [rad], to choose and unwrap the solution")
    p.add_argument("--method", choices=METHODS, help="inverse method (default: exact)")

    from . import analysis, bench, demo, ranging

    demo.register(sub, _add_common)
    bench.register(sub, _add_common)
    analysis.register(sub, _add_common)
    ranging.register(sub, _add_common)
    _register_plugins(sub)
    return parser


def _register_plugins(sub) -> None:
    for entry in entry_points(group=PLUGIN_GROUP):
        try:
            register = entry.load()
            register(sub)
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not break the core
            message = f"command '{entry.name}' is unavailable: {type(exc).__name__}: {exc}"

            def unavailable(args, message=message) -> int:
                print(f"risley: {message}", file=sys.stderr)
                return 2

            p = sub.add_parser(entry.name, help=f"(unavailable: {exc})")
            p.set_defaults(func=unavailable)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"risley: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
