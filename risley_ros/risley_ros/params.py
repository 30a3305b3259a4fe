"""Declare node parameters from risley_core ParamSpecs, with ROS descriptors."""

from __future__ import annotations

import math
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node

from risley_core.config import ConfigError, system_from_parameters
from risley_core.geometry import System
from risley_core.params import GEOMETRY_SPECS, ParameterError, ParamSpec

_BIG = 1e300  # FloatingPointRange needs finite bounds


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    text = spec.description + (f" [{spec.unit}]" if spec.unit else "") + f"; allowed {spec.allowed}"
    d = ParameterDescriptor(description=text, read_only=spec.read_only)
    scalar = spec.default[0] if isinstance(spec.default, (list, tuple)) and spec.default else spec.default
    if spec.choices is not None:
        d.additional_constraints = spec.allowed
    elif isinstance(scalar, bool) or isinstance(scalar, str):
        pass
    elif isinstance(scalar, int) and not isinstance(spec.default, (list, tuple)):
        d.integer_range = [IntegerRange(
            from_value=int(spec.low) if spec.low is not None else -(2**62),
            to_value=int(spec.high) if spec.high is not None and math.isfinite(spec.high) else 2**62,
            step=0)]
    elif isinstance(scalar, float) and not isinstance(spec.default, (list, tuple)):
        d.floating_point_range = [FloatingPointRange(
            from_value=spec.low if spec.low is not None and math.isfinite(spec.low) else -_BIG,
            to_value=spec.high if spec.high is not None and math.isfinite(spec.high) else _BIG,
            step=0.0)]
    return d


def declare(node: Node, specs) -> dict[str, Any]:
    """Declare each spec; return name -> value.  Raises ParameterError naming the
    parameter and its allowed range when a value given at start is not allowed."""
    values = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, descriptor(spec))
        except InvalidParameterValueException as exc:
            raise ParameterError(
                f"parameter '{spec.name}' is not allowed: must be {spec.allowed} ({exc})") from None
        except Exception as exc:  # noqa: BLE001 - wrong type given on the command line
            raise ParameterError(
                f"parameter '{spec.name}': {type(exc).__name__}: {exc}; must be {spec.allowed}") from None
        value = param.value
        if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
            value = list(value)
        values[spec.name] = spec.check(value)
    return values


def declare_system(node: Node) -> System:
    """Declare the geometry keys of config/risley.yaml and build the System."""
    values = declare(node, GEOMETRY_SPECS)
    try:
        return system_from_parameters(values)
    except ConfigError as exc:
        raise ParameterError(str(exc)) from None
