"""
Parameters: node specs, parameter files and the system built from a file.

The specs every node declares (`specs`), parameter files read as rcl reads them
(`rcl_yaml`), and the system built from a file (`files`).  The public names are imported
from here (``from risley_core.config import load_parameters, ParamSpec``).

May import `risley_core.optics` (to build the `System`).
"""

from risley_core.config.files import (
    ConfigError,
    default_config_path,
    dump_parameter_document,
    GEOMETRY_KEYS,
    load_config,
    load_parameters,
    load_system,
    parameter_document,
    strict_json,
    system_from_parameters,
    write_parameters,
)
from risley_core.config.rcl_yaml import every_node, load_rcl_yaml, node_matches, rcl_scalar
from risley_core.config.specs import (
    BINNING_SPEC,
    check_all,
    COMMAND_TIMEOUT_SPEC,
    ERROR_SPECS,
    GEOMETRY_SPECS,
    JOINT_NAMES_SPEC,
    MAX_ACCELERATION_SPEC,
    MAX_VELOCITY_SPEC,
    ParameterError,
    ParamSpec,
    ROI_SPEC,
)

__all__ = [
    'ParameterError',
    'ParamSpec',
    'GEOMETRY_SPECS',
    'COMMAND_TIMEOUT_SPEC',
    'ERROR_SPECS',
    'ROI_SPEC',
    'JOINT_NAMES_SPEC',
    'BINNING_SPEC',
    'MAX_VELOCITY_SPEC',
    'MAX_ACCELERATION_SPEC',
    'check_all',
    'load_rcl_yaml',
    'every_node',
    'node_matches',
    'rcl_scalar',
    'ConfigError',
    'strict_json',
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
