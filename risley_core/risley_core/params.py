"""Parameter specifications shared by the nodes, free of ROS.

Each node declares its parameters from a list of `ParamSpec` (name, default,
description, unit, allowed range); `risley_ros.params` turns them into ROS parameter
descriptors, so the range is enforced by rclpy and printed by `ros2 param describe`.
The same specs validate values outside ROS (`check`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["ParameterError", "ParamSpec", "GEOMETRY_SPECS", "check_all", "INF"]

INF = math.inf


class ParameterError(ValueError):
    """A parameter value is outside its allowed range; the message names both."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: `low`/`high` bound numbers (inclusive), `choices` strings."""

    name: str
    default: Any
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True

    @property
    def allowed(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        scalar = self.default[0] if isinstance(self.default, (list, tuple)) and self.default else self.default
        if isinstance(scalar, bool):
            return "true or false"
        if isinstance(scalar, str):
            return "a string"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        return f"in [{lo}, {hi}]" + (f" {self.unit}" if self.unit else "")

    def check(self, value: Any) -> Any:
        """Return `value` if allowed, else raise ParameterError naming the range."""
        def fail() -> ParameterError:
            return ParameterError(
                f"parameter '{self.name}' = {value!r} is not allowed: must be {self.allowed}")

        if self.choices is not None:
            if value not in self.choices:
                raise fail()
            return value
        items = value if isinstance(value, (list, tuple)) else [value]
        for item in items:
            if isinstance(item, bool) or isinstance(item, str):
                if isinstance(self.default, (bool, str)) or (
                        isinstance(self.default, (list, tuple)) and self.default
                        and isinstance(self.default[0], str)):
                    continue
                raise fail()
            if isinstance(item, (int, float)):
                if math.isnan(item):
                    raise fail()
                if self.low is not None and item < self.low:
                    raise fail()
                if self.high is not None and item > self.high:
                    raise fail()
        return value


# The geometry keys of config/risley.yaml.  The ranges are the single-value limits;
# cross-parameter limits (prisms overlapping, TIR) are checked by risley_core.geometry.
GEOMETRY_SPECS = (
    ParamSpec("prism.refractive_index", 1.517, "refractive index n of both prisms", "", 1.0, 4.0),
    ParamSpec("prism.wedge_angle_deg", 10.0, "wedge angle alpha of both prisms", "deg", 0.0, 45.0),
    ParamSpec("prism.thin_end_thickness", 0.005, "thin-end thickness d0", "m", 0.0, 1.0),
    ParamSpec("prism.clear_aperture", 0.08, "clear aperture Dp (diameter)", "m", 0.0, 2.0),
    ParamSpec("prism.plane_separation", 0.067, "distance D1 between surfaces 1 and 4", "m", 0.0, 10.0),
    ParamSpec("camera.focal_length", 0.016, "focal length f", "m", 0.0, 10.0),
    ParamSpec("camera.pixel_size", 6.45e-6, "pixel pitch", "m", 0.0, 1e-3),
    ParamSpec("camera.width", 1360, "image width", "px", 1, 100000),
    ParamSpec("camera.height", 1024, "image height", "px", 1, 100000),
    ParamSpec("camera.principal_point", [679.5, 511.5], "principal point (c_x, c_y)", "px",
              -1.0, 100000.0),
    ParamSpec("camera.sensor_to_prism", 0.06, "distance dt from image sensor to surface 1", "m", 0.0, 10.0),
    ParamSpec("target.distance", 1.0, "distance D2 from surface 4 to the target plane", "m", 0.0, 1e6),
)


def check_all(specs, values: dict[str, Any]) -> dict[str, Any]:
    """Check every spec's value (default where missing); return name -> value."""
    out = {}
    for spec in specs:
        out[spec.name] = spec.check(values.get(spec.name, spec.default))
    return out
