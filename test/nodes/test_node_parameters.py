"""
The nodes' parameter specs meet the core.

The tracking law takes every tracker.* parameter it has a field for; the sim declares the tilt
errors the budget knows; rcl reads the calibration file the fit writes.
"""

import math

import numpy as np
import pytest
from risley_core import calibration as cal
from risley_core.config import load_parameters, load_system
from risley_core.control import TrackerSettings
from suite import CONFIG


def test_the_law_takes_every_tracker_node_parameter_it_has_a_field_for():
    from dataclasses import fields

    from risley_core.config import MAX_ACCELERATION_SPEC, MAX_VELOCITY_SPEC
    from risley_core.control import settings_from_parameters
    from risley_tracker_node.parameters import SPECS

    specs = {s.name: s for s in (*SPECS, MAX_VELOCITY_SPEC, MAX_ACCELERATION_SPEC)}
    defaults = {name: spec.default for name, spec in specs.items()}
    # The node's defaults are the law's (in SI units), and the file may leave any out.
    assert settings_from_parameters(defaults) == TrackerSettings()
    assert settings_from_parameters({}) == TrackerSettings()
    # Each field but the ranging internals set from a parameter: changing it changes the field.
    taken = set()
    for name, spec in specs.items():
        value = spec.default
        if isinstance(value, bool):
            changed = not value
        elif isinstance(value, str):
            changed = next((c for c in spec.choices or () if c != value), None)
        elif isinstance(value, (int, float)):
            changed = value + 1
        else:
            continue  # lists: encoder offsets, stage limits of the joints, not the law's
        if changed is None or not name.startswith(('tracker.', 'motor.max_')):
            continue
        try:
            got = settings_from_parameters({**defaults, name: changed})
        except ValueError:
            continue  # not a value the law takes (a choice of another parameter)
        taken |= {f.name for f in fields(TrackerSettings)
                  if getattr(got, f.name) != getattr(TrackerSettings(), f.name)}
    internal = {'ranging_sigma_px', 'ranging_goal', 'ranging_frames', 'ranging_static_rate'}
    assert {f.name for f in fields(TrackerSettings)} - taken == internal


def test_the_sim_declares_the_tilt_errors_settable_and_the_budget_knows_them():
    from risley_core.studies import load_tolerances, SOURCES
    from risley_sim_node.parameters import SPECS

    specs = {s.name: s for s in SPECS}
    for name in ('errors.axis_tilt_deg', 'errors.face_tilt_deg'):
        assert specs[name].default == [0.0] * 4 and not specs[name].read_only
        assert SOURCES[name] == (4, 'deg')
    tolerances = load_tolerances(CONFIG.parent / 'tolerances.yaml')
    assert tolerances['errors.axis_tilt_deg'] == [0.02] * 4


@pytest.mark.graph  # rcl itself parses the file
def test_rcl_reads_the_calibration_file_the_fit_writes(tmp_path):
    """Check rcl takes the file: it refuses YAML aliases, which PyYAML writes for a shared list."""
    system = load_system(CONFIG)
    p = cal.parameter_vector(system, (math.radians(0.05), math.radians(-0.04)))
    n = len(cal.PARAMETERS)
    result = cal.CalibrationResult(
        system, cal.PARAMETERS, p, p, np.zeros(n), np.eye(n), (True,) * n, 0.0, 0.0, 1
    )
    path = cal.write_parameter_file(result, tmp_path / 'calibrated.yaml')
    assert '&' not in path.read_text() and '*id' not in path.read_text()
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(path)])
    context.try_shutdown()
    assert load_parameters(path, 'tracker')['motor.encoder_offset_deg'] == pytest.approx(
        [0.05, -0.04])
