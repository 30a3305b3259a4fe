"""
The error sets of a bench: its model errors after a careful but ordinary calibration.

`REALISTIC_ERRORS` are errors of the quantities the calibration fits.  `BENCH_ERRORS` adds
the ones a bench has and the calibration does not model: the camera's pose
against the prism pair, the residual of the lens's intrinsic calibration, the encoders'
once-per-turn error, gear backlash, and the exposure's motion blur.  Sizes are estimates
for a machined camera mount, a 16 mm machine-vision lens calibrated with
camera_calibration, and good rotation stages (the error budget, docs/results.md#error-budget,
shows what each costs).

What the experiments and `risley calibrate --sim` inject into the simulated bench
(keys and units of the sim node's `errors.*` parameters).  The pointing error they
cause is measured by `risley experiment`
(docs/results.md#the-experiments-through-the-node-graph); the paper's 4.01 px speaks of larger
ones.

A lab describes its own bench's suspected errors in a parameter file instead (`error_set`):
the `errors.*` parameters of the sim node, e.g.

    /**:
      ros__parameters:
        errors.wedge_angle_deg: 0.05
        errors.principal_point: [3.0, -2.0]

checked as the sim node checks them (the file also runs the sim node: `--params-file`).
"""

from __future__ import annotations

from pathlib import Path

from risley_core.config.files import ConfigError, load_parameters
from risley_core.config.specs import ERROR_SPECS, ParameterError

__all__ = ['REALISTIC_ERRORS', 'BENCH_ERRORS', 'ERROR_SETS', 'error_set', 'error_set_label']

REALISTIC_ERRORS = {
    'errors.focal_length': 0.048e-3,  # +0.3 % of f = 16 mm (intrinsic calibration)
    'errors.principal_point': [2.0, -1.5],  # px (intrinsic calibration)
    'errors.wedge_angle_deg': 0.03,  # about 2 arcmin, within a +-3' wedge tolerance
    'errors.refractive_index': 0.001,  # glass melt tolerance
    'errors.plane_separation': 0.3e-3,  # D1 assembly
    'errors.sensor_to_prism': 0.5e-3,  # dt, camera-to-prism mounting
    'errors.target_distance': 2.0e-3,  # D2 of the manipulator's plane
    'errors.encoder_offset_deg': [0.05, -0.04],  # encoder zero of each stage
    'errors.detection_noise': 0.1,  # px per frame
}

BENCH_ERRORS = {
    **REALISTIC_ERRORS,
    'errors.camera_rotation_deg': [0.1, -0.08, 0.05],  # mount: tilt against the prism axis, roll
    'errors.camera_offset': [0.4e-3, -0.3e-3],  # [m] optical centre off the prism axis
    'errors.distortion': [0.004, -0.002, 1e-4, -1e-4, 0.0],  # lens calibration residual, D
    'errors.encoder_periodic_deg': [0.01, 0.01],  # eccentricity of the code discs
    'errors.encoder_periodic_phase_deg': [30.0, -70.0],
    'errors.backlash_deg': [0.01, 0.01],  # gear play of each stage
    'sim.exposure_time': 0.005,  # [s] a lit marker at 30 Hz, stamped at the middle
}

ERROR_SETS = {'realistic': REALISTIC_ERRORS, 'bench': BENCH_ERRORS}


def error_set(text: str) -> dict:
    """
    Return the error set named `text` (`ERROR_SETS`), or the errors.* of the file at `text`.

    Raises
    ------
    ValueError
        neither a set's name nor a readable parameter file; a file with a key that is not one
        of the sim node's errors.* (named, with those allowed), or a value out of its range
        (the parameter's name and the range, as the sim node says it).

    """
    if text in ERROR_SETS:
        return dict(ERROR_SETS[text])
    path = Path(text)
    if not path.is_file():
        raise ValueError(f'{text!r} is neither an error set ({", ".join(sorted(ERROR_SETS))}) '
                         'nor a parameter file of errors.* values')
    try:
        values = load_parameters(path)
    except ConfigError as exc:
        raise ValueError(str(exc)) from None
    specs = {spec.name: spec for spec in ERROR_SPECS}
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise ValueError(f'{path}: {", ".join(unknown)} not errors of the simulated bench; '
                         f'these are: {", ".join(specs)}')
    if not values:
        raise ValueError(f'{path}: no errors.* values')
    try:
        return {name: specs[name].check(value) for name, value in values.items()}
    except ParameterError as exc:
        raise ValueError(f'{path}: {exc}') from None


def error_set_label(text: str) -> str:
    """Return the name a run of error set `text` is called by: the set's, or the file's stem."""
    return text if text in ERROR_SETS else Path(text).stem
