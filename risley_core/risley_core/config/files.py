"""
Read the system geometry from a ROS 2 parameter file (config/risley.yaml).

The file is an ordinary ROS 2 parameter file (`/**/*:`, `/**:` or a node name, then
`ros__parameters:`); nested mappings become dotted parameter names, as ROS does.
Keys ending in `_deg` hold degrees and are converted here; everything else is SI.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import os
from pathlib import Path
from typing import Any

from risley_core.config.rcl_yaml import every_node, load_rcl_yaml, node_matches
from risley_core.optics.geometry import Camera, CameraPose, GeometryError, PrismPair, System
from risley_core.optics.solve import Solver
import yaml

__all__ = [
    'strict_json',
    'ConfigError',
    'default_config_path',
    'load_parameters',
    'system_from_parameters',
    'load_system',
    'load_config',
    'GEOMETRY_KEYS',
    'parameter_document',
    'dump_parameter_document',
    'write_parameters',
]

# The fixed keys scripts and tools depend on (lengths in metres).
GEOMETRY_KEYS = (
    'prism.refractive_index',
    'prism.wedge_angle_deg',
    'prism.thin_end_thickness',
    'prism.clear_aperture',
    'prism.plane_separation',
    'camera.focal_length',
    'camera.pixel_size',
    'camera.width',
    'camera.height',
    'camera.principal_point',
    'camera.sensor_to_prism',
    'camera.distortion_model',  # optional: 'none' when absent
    'camera.distortion',  # optional: none when absent
    'target.distance',
)


class ConfigError(ValueError):
    """The parameter file is missing, malformed or holds a bad value."""


def default_config_path() -> Path:
    """
    Return the parameter file of the paper's system.

    That is config/risley.yaml of the source tree ($RISLEY_ROOT, else the working
    directory), else the copy the risley_bringup package installs,
    share/risley_bringup/config/risley.yaml under a prefix of $AMENT_PREFIX_PATH (set
    by sourcing a ROS workspace; read here as ament_index does, without importing ROS)
    or beside this module.  The one way everything here finds the default file.
    """
    root = os.environ.get('RISLEY_ROOT')
    candidates = [Path(root) / 'config' / 'risley.yaml'] if root else []
    candidates.append(Path.cwd() / 'config' / 'risley.yaml')
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    # <prefix>/lib/python3.X/site-packages/risley_core/config/files.py in a plain install.
    prefixes += list(Path(__file__).parents)
    candidates += [
        prefix / 'share' / 'risley_bringup' / 'config' / 'risley.yaml' for prefix in prefixes
    ]
    for path in candidates:
        if path.is_file():
            return path
    return candidates[0]


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(f'{prefix}.{key}' if prefix else str(key), item, out)
    else:
        out[prefix] = value


def load_parameters(
    path: str | os.PathLike | Sequence[str | os.PathLike], node_name: str | None = None
) -> dict[str, Any]:
    """
    Return the flat {dotted name: value} parameters the file or files at `path` give a node.

    Read as rcl reads a node's `--params-file`s: each section (`/**`, `/**/*`, `tracker`,
    `/**/tracker`, ...) merged across the files by its name, a later file's value over an
    earlier one's; then the sections that apply to node `node_name` (by rcl's rule,
    `node_matches`; without a name, those that apply to every node, `/**` and `/**/*`) in the
    order each first appeared, a later section over an earlier one.  So a later file's `/**`
    does not override a node's own section of an earlier file whose `/**` came first; and
    `-p NAME:=VALUE`, which rcl writes to `/**`, neither.  `node_name` may be fully qualified
    (`/bench2/tracker`).

    Raises
    ------
    ConfigError
        a file cannot be read or is not UTF-8 or YAML, no section applies, or one that does
        is without `ros__parameters`.

    """
    paths = [Path(path)] if isinstance(path, (str, os.PathLike)) else [Path(p) for p in path]
    fqn = None if node_name is None else '/' + node_name.lstrip('/')
    sections: dict[str, dict[str, Any]] = {}  # in the order of first appearance
    for file in paths:
        for section, body in _parameter_document(file).items():
            applies = isinstance(section, str) and (
                every_node(section) if fqn is None else node_matches(section, fqn))
            if not applies:
                continue
            if not isinstance(body, dict) or 'ros__parameters' not in body:
                raise ConfigError(f"{file}: section '{section}' has no 'ros__parameters'")
            _flatten('', body['ros__parameters'], sections.setdefault(section, {}))
    if not sections:
        where = ', '.join(str(p) for p in paths)
        raise ConfigError(f"{where}: no '/**' or '/**/*' section with 'ros__parameters'"
                          + (f' nor one for {fqn}' if fqn else ''))
    params: dict[str, Any] = {}
    for flat in sections.values():
        params.update(flat)
    return params


def _parameter_document(path: Path) -> dict:
    try:
        document = load_rcl_yaml(path.read_text())  # values typed as the nodes get them
    except OSError as exc:
        raise ConfigError(f'cannot read parameter file {path}: {exc.strerror}') from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f'parameter file {path} is not UTF-8 text: {exc}') from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f'parameter file {path} is not valid YAML: {exc}') from exc
    if not isinstance(document, dict):
        raise ConfigError(f"parameter file {path} must map node names to 'ros__parameters'")
    return document


def _number(params: dict[str, Any], key: str) -> float:
    if key not in params:
        raise ConfigError(f"parameter '{key}' is missing")
    value = params[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"parameter '{key}' = {value!r} must be a number")
    return float(value)


def _integer(params: dict[str, Any], key: str) -> int:
    value = params.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"parameter '{key}' = {value!r} must be an integer")
    return value


def _fixed_numbers(params: dict[str, Any], key: str, count: int) -> list[float]:
    """Return the list of `count` numbers under `key`, zeros when the key is absent."""
    values = params.get(key, [0.0] * count)
    if not (
        isinstance(values, (list, tuple))
        and len(values) == count
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    ):
        raise ConfigError(f"parameter '{key}' = {values!r} must be a list of {count} numbers")
    return [float(v) for v in values]


def _numbers(params: dict[str, Any], key: str) -> tuple[float, ...]:
    value = params.get(key, ())
    if not isinstance(value, (list, tuple)) or any(
        isinstance(v, bool) or not isinstance(v, (int, float)) for v in value
    ):
        raise ConfigError(f"parameter '{key}' = {value!r} must be a list of numbers")
    return tuple(float(v) for v in value)


def system_from_parameters(params: dict[str, Any]) -> System:
    """
    Build and validate the `System` from flat parameters (see GEOMETRY_KEYS).

    Raises
    ------
    ConfigError
        a key missing, of the wrong type, or a geometry that is not allowed (the
        `GeometryError` message).

    """
    pp = params.get('camera.principal_point')
    if not (isinstance(pp, (list, tuple)) and len(pp) == 2):
        raise ConfigError(
            f"parameter 'camera.principal_point' = {pp!r} must be two numbers [c_x, c_y] in px"
        )
    try:
        prisms = PrismPair(
            refractive_index=_number(params, 'prism.refractive_index'),
            wedge_angle=math.radians(_number(params, 'prism.wedge_angle_deg')),
            thin_end_thickness=_number(params, 'prism.thin_end_thickness'),
            clear_aperture=_number(params, 'prism.clear_aperture'),
            plane_separation=_number(params, 'prism.plane_separation'),
            # Optional keys: a file without them has the paper's untilted prisms.
            axis_tilt=tuple(
                math.radians(a) for a in _fixed_numbers(params, 'prism.axis_tilt_deg', 4)
            ),
            face_tilt=tuple(
                math.radians(a) for a in _fixed_numbers(params, 'prism.face_tilt_deg', 4)
            ),
        )
        camera = Camera(
            focal_length=_number(params, 'camera.focal_length'),
            pixel_size=_number(params, 'camera.pixel_size'),
            width=_integer(params, 'camera.width'),
            height=_integer(params, 'camera.height'),
            principal_point=(float(pp[0]), float(pp[1])),
            sensor_to_prism=_number(params, 'camera.sensor_to_prism'),
            distortion_model=params.get('camera.distortion_model', 'none'),
            distortion=_numbers(params, 'camera.distortion'),
        )
        # Optional keys: a file without them places the camera as the paper does.
        rx, ry, rz = (
            math.radians(a) for a in _fixed_numbers(params, 'camera.pose_rotation_deg', 3)
        )
        ox, oy = _fixed_numbers(params, 'camera.pose_offset', 2)
        pose = CameraPose((rx, ry, rz), (ox, oy))
        return System(prisms, camera, _number(params, 'target.distance'), pose)
    except GeometryError as exc:
        raise ConfigError(str(exc)) from exc
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(str(exc)) from exc


def load_system(path: str | os.PathLike | None = None) -> System:
    """Load the `System` described by a parameter file (default: config/risley.yaml)."""
    return system_from_parameters(load_parameters(path or default_config_path()))


def load_config(path: str | os.PathLike | None) -> tuple[System, Solver]:
    """
    Load the `System` and a `Solver` with the file's `solver.*` settings, as the tracker has them.

    The default file is config/risley.yaml.
    """
    params = load_parameters(path or default_config_path(), 'tracker')
    system = system_from_parameters(params)
    solver = Solver.for_system(
        system,
        tolerance=float(params.get('solver.tolerance', 1e-7)),
        max_iterations=int(params.get('solver.max_iterations', 50)),
    )
    return system, solver


def parameter_document(params: dict[str, Any]) -> dict:
    """
    Build a ROS 2 parameter file document (`/**` / `ros__parameters`) from flat dotted names.

    The names are nested as ROS writes them: the inverse of `load_parameters`.
    """
    tree: dict = {}
    for key, value in params.items():
        node = tree
        *parents, leaf = key.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return {'/**': {'ros__parameters': tree}}


class _NoAliasDumper(yaml.SafeDumper):

    def ignore_aliases(self, data) -> bool:
        return True


def dump_parameter_document(document: dict) -> str:
    """
    Return the YAML text of a parameter file document.

    Never with anchors and aliases (PyYAML writes them for a list used twice): rcl's parser refuses
    them ("Will not support aliasing") and the node does not start.
    """
    return yaml.dump(document, Dumper=_NoAliasDumper, sort_keys=False)


def write_parameters(path: str | os.PathLike, params: dict[str, Any]) -> Path:
    """Write flat dotted parameters as a ROS 2 parameter file (an overlay)."""
    path = Path(path)
    path.write_text(dump_parameter_document(parameter_document(params)))
    return path


def strict_json(value: Any) -> Any:
    """
    Return `value` with non-finite floats as None, for strict JSON (no NaN or Infinity).

    Dicts, lists and tuples are converted through; a TIR trace's target point, an RMSE over no
    frames and the like become null.
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value
