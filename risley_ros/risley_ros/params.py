"""
Declare node parameters from risley_core ParamSpecs, with ROS descriptors.

Every value a node starts with is checked by its spec before it is declared: type
(an integer is taken for a float parameter, as YAML and `-p` write 15 for 15.0),
range and list length.  A value that is not allowed stops the node with the
parameter's name and what is allowed (`ParameterError`, a FATAL line from
`node_main.run`), never a silent default.

rcl merges the values it reads for one name from parameter files and `-p` into one
record, and when their types differ rclpy reads only one of them (a `-p
sim.camera_rate:=abc` after a file holding 30.0 arrives as 30.0).  So the start-up
arguments are checked too, each value as written (`check_startup_arguments`), typed
as rcl types it (`load_rcl_yaml`).

While a node runs, `ros2 param set` changes the parameters whose spec is not read-only
(`serve_changes`): each value is checked by its spec and the node's cross-checks, refused
with the reason otherwise, and handed to the node to apply.  The others (the geometry,
ports, rates) are read-only: rclpy refuses them and `ros2 param describe` says so.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from risley_core.config import (
    ConfigError,
    GEOMETRY_SPECS,
    load_rcl_yaml,
    node_matches,
    ParameterError,
    ParamSpec,
    system_from_parameters,
)
from risley_core.optics import System
import yaml

_BIG = 1e300  # FloatingPointRange needs finite bounds
_startup_arguments: list[str] = []


def set_startup_arguments(args: list[str]) -> None:
    """Store the process's command line, as given to rclpy.init (node_main.run)."""
    _startup_arguments[:] = list(args)


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    text = (
        spec.description + (f' [{spec.unit}]' if spec.unit else '') + f'; allowed {spec.allowed}'
        + ('; read-only while the node runs: give it at start (parameter file or -p)'
           if spec.read_only else '; settable while the node runs (ros2 param set)')
    )
    # A settable one is typed by its spec in `serve_changes`, so that a value of the wrong
    # type is refused with the allowed values instead of rclpy's bare type names.
    d = ParameterDescriptor(
        description=text, read_only=spec.read_only, dynamic_typing=not spec.read_only
    )
    scalar = (
        spec.default[0]
        if isinstance(spec.default, (list, tuple)) and spec.default
        else spec.default
    )
    if spec.choices is not None:
        d.additional_constraints = spec.allowed
    elif isinstance(scalar, bool) or isinstance(scalar, str):
        pass
    elif isinstance(scalar, int) and not isinstance(spec.default, (list, tuple)):
        d.integer_range = [
            IntegerRange(
                from_value=int(spec.low) if spec.low is not None else -(2**62),
                to_value=int(spec.high)
                if spec.high is not None and math.isfinite(spec.high)
                else 2**62,
                step=0,
            )
        ]
    elif isinstance(scalar, float) and not isinstance(spec.default, (list, tuple)):
        d.floating_point_range = [
            FloatingPointRange(
                from_value=spec.low if spec.low is not None and math.isfinite(spec.low) else -_BIG,
                to_value=spec.high if spec.high is not None and math.isfinite(spec.high) else _BIG,
                step=0.0,
            )
        ]
    return d


def declare(node: Node, specs) -> dict[str, Any]:
    """
    Declare each spec; return name -> value.

    Raises ParameterError naming the parameter and what is allowed when a value given at start is
    not allowed.
    """
    specs = list(specs)
    check_startup_arguments(node, specs, _startup_arguments)
    # rclpy's table of the values given at start (parameter files, -p, and the
    # parameter_overrides of the constructor), merged by name.
    overrides = getattr(node, '_parameter_overrides', {})
    values = {}
    for spec in specs:
        given = overrides.get(spec.name)
        value = spec.check(_plain(given.value) if given is not None else spec.default)
        try:
            # The checked value, of the declared type: an integer given for a float is
            # declared as that float instead of failing rclpy's strict type check.
            param = node.declare_parameter(
                spec.name, value, descriptor(spec), ignore_override=True
            )
        except InvalidParameterValueException as exc:
            raise ParameterError(
                f"parameter '{spec.name}' is not allowed: must be {spec.allowed} ({exc})"
            ) from None
        values[spec.name] = spec.check(_plain(param.value))
    return values


def _plain(value: Any) -> Any:
    """Return array values as rclpy gives them (array.array, numpy) as lists."""
    if isinstance(value, (list, tuple)) or type(value).__name__ in ('array', 'ndarray'):
        return list(value)
    return value


def check_startup_arguments(node: Node, specs, args: list[str]) -> None:
    """
    Check every value the ROS arguments in `args` give this node for one of `specs`.

    The values as written: `-p NAME:=VALUE` / `--param` (optionally `NODE:NAME:=VALUE`) and
    the sections of each `--params-file` that apply to the node.  Raises ParameterError
    naming the parameter, the value, where it came from and what is allowed.
    """
    by_name = {s.name: s for s in specs}
    fqn = node.get_fully_qualified_name()
    for source, name, value in startup_values(args, fqn):
        spec = by_name.get(name)
        if spec is None:
            continue
        try:
            spec.check(value)
        except ParameterError as exc:
            raise ParameterError(f'{exc} (given by {source})') from None


def startup_values(args: list[str], fqn: str) -> list[tuple[str, str, Any]]:
    """
    Return (source, name, value) for every parameter value `args` give the node, in order.

    The node is named by `fqn` (e.g. "/tracker").
    """
    out: list[tuple[str, str, Any]] = []
    inside = False
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg in ('-p', '--param') and i + 1 < len(args):
            i += 1
            text = args[i]
            name, sep, raw = text.partition(':=')
            if sep:
                node_part, colon, param = name.rpartition(':')
                if not colon or node_matches(node_part, fqn):
                    out.append((f'{arg} {text}', param if colon else name, _yaml_value(raw)))
        elif inside and arg == '--params-file' and i + 1 < len(args):
            i += 1
            out += _file_values(args[i], fqn)
        i += 1
    return out


def _yaml_value(text: str) -> Any:
    """Parse a `-p` value as rcl reads it: YAML ('15' an integer, 'abc' a string)."""
    try:
        return load_rcl_yaml(text)
    except yaml.YAMLError:
        return text


def _file_values(path: str, fqn: str) -> list[tuple[str, str, Any]]:
    try:
        doc = load_rcl_yaml(Path(path).read_text())
    except (OSError, ValueError, yaml.YAMLError):  # ValueError: not UTF-8 text
        return []  # rcl reports an unreadable file itself, at rclpy.init
    out = []
    for pattern, section in (doc or {}).items() if isinstance(doc, dict) else ():
        params = section.get('ros__parameters') if isinstance(section, dict) else None
        if isinstance(pattern, str) and isinstance(params, dict) and node_matches(pattern, fqn):
            for name, value in _flatten(params).items():
                out.append((f'--params-file {path} ({pattern})', name, value))
    return out


def _flatten(tree: dict, prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def serve_changes(
    node: Node,
    specs,
    values: dict[str, Any],
    apply: Callable[[dict[str, Any]], None],
    cross_check: Callable[[dict[str, Any]], None] | None = None,
) -> None:
    """
    Let `ros2 param set` change the parameters of `specs` that are not read-only.

    Call after `declare`.  A value is checked by its spec (an integer is taken for a float)
    and then `cross_check(proposed)` sees every value the node would have, raising
    ParameterError to refuse; a refusal reaches the caller as the reason, nothing changes.
    Accepted values update `values` (the dict `declare` returned) and go to `apply(changes)`,
    name -> checked value, in the thread that serves the parameter services.
    """
    settable = {s.name: s for s in specs if not s.read_only}
    floats = {name for name, s in settable.items() if _is_float(s)}

    def to_float(params: list[Parameter]) -> list[Parameter]:
        # `ros2 param set NAME 1` sends an integer; a float parameter takes it as 1.0.
        out = []
        for param in params:
            value = param.value
            if param.name in floats and param.type_ == Parameter.Type.INTEGER:
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(value))
            elif param.name in floats and param.type_ == Parameter.Type.INTEGER_ARRAY:
                param = Parameter(
                    param.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in value]
                )
            out.append(param)
        return out

    def checked(params: list[Parameter]) -> dict[str, Any]:
        return {
            p.name: settable[p.name].check(_plain(p.value)) for p in params if p.name in settable
        }

    def check(params: list[Parameter]) -> SetParametersResult:
        try:
            changes = checked(params)
            if changes and cross_check is not None:
                cross_check({**values, **changes})
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def changed(params: list[Parameter]) -> None:
        changes = checked(params)
        if not changes:
            return
        values.update(changes)
        said = ', '.join(f'{name} = {value!r}' for name, value in changes.items())
        try:
            apply(changes)
        except Exception as exc:  # noqa: BLE001 - a parameter service must not end the node
            node.get_logger().error(f'set {said}, but applying it failed: '
                                    f'{type(exc).__name__}: {exc}')
            return
        node.get_logger().info(f'set {said}')

    node.add_pre_set_parameters_callback(to_float)
    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(changed)


def _is_float(spec: ParamSpec) -> bool:
    scalar = spec.default[0] if spec.is_list and spec.default else spec.default
    return isinstance(scalar, float)


def declare_system(node: Node) -> System:
    """Declare the geometry keys of config/risley.yaml and build the System."""
    values = declare(node, GEOMETRY_SPECS)
    try:
        return system_from_parameters(values)
    except ConfigError as exc:
        raise ParameterError(str(exc)) from None
