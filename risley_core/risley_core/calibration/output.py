"""
The calibration's output: the calibrated parameter file and the report of a fit.

`parameter_file` is the ROS 2 parameter document of the calibrated geometry (for the tracker
and the camera node), `write_parameter_file` writes it headed by the estimates; `report` is
the text `risley calibrate` prints (estimates, standard errors, correlations, the data-only
singular values and the weakest direction), `unidentifiable_lines` its part on what the
images leave undetermined and why.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from risley_core.calibration.fitting import CalibrationResult
from risley_core.calibration.parameters import INDEX, parameter
from risley_core.config.files import dump_parameter_document

__all__ = [
    'TRACKER_NODE',
    'CAMERA_NODE',
    'parameter_file',
    'write_parameter_file',
    'unidentifiable_lines',
    'report',
]


TRACKER_NODE = 'tracker'  # the node that uses the calibration (risley_tracker_node)
CAMERA_NODE = 'camera'  # publishes CameraInfo from camera.* (risley_camera_node)


def parameter_file(result: CalibrationResult) -> dict:
    """
    Return the calibrated geometry as a ROS 2 parameter file document.

    For the tracker node (`/**/tracker` / `ros__parameters`) the keys of
    config/risley.yaml plus motor.encoder_offset_deg, for the camera node the camera.*
    keys (its CameraInfo).  Not for every node (`/**`): a simulator given the same file
    would build its true bench from the calibrated one.
    """
    s, (o1, o2) = result.system, result.encoder_offsets
    pr, cam = s.prisms, s.camera
    camera = {
        'focal_length': float(cam.focal_length),
        'pixel_size': float(cam.pixel_size),
        'width': int(cam.width),
        'height': int(cam.height),
        'principal_point': [float(c) for c in cam.principal_point],
        'sensor_to_prism': float(cam.sensor_to_prism),
        # Fitted where freed (`fit(free_pose=...)`), else carried through as configured.
        'pose_rotation_deg': [math.degrees(r) for r in s.camera_pose.rotation],
        'pose_offset': [float(o) for o in s.camera_pose.offset],
        # Not fitted: the nominal's, as the intrinsic calibration gave them.
        'distortion_model': cam.distortion_model,
        'distortion': [float(c) for c in cam.distortion] or [0.0] * 5,
    }
    tree = {
        'prism': {
            'refractive_index': float(pr.refractive_index),
            'wedge_angle_deg': math.degrees(pr.wedge_angle),
            'thin_end_thickness': float(pr.thin_end_thickness),
            'clear_aperture': float(pr.clear_aperture),
            'plane_separation': float(pr.plane_separation),
            # Carried through as configured (the calibration does not fit the tilts).
            'axis_tilt_deg': [math.degrees(a) for a in pr.axis_tilt],
            'face_tilt_deg': [math.degrees(a) for a in pr.face_tilt],
        },
        'camera': camera,
        'target': {'distance': float(s.target_distance)},
        'motor': {'encoder_offset_deg': [math.degrees(o1), math.degrees(o2)]},
    }
    return {
        # In any namespace (a tracker launched under /bench2 is /bench2/tracker).
        f'/**/{TRACKER_NODE}': {'ros__parameters': tree},
        f'/**/{CAMERA_NODE}': {'ros__parameters': {'camera': camera}},
    }


def write_parameter_file(result: CalibrationResult, path: str | Path) -> Path:
    """
    Write `parameter_file(result)` to `path` (folders created); return the path.

    The file is headed by comments with the estimates and standard errors.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [
        f'# risley calibration: {result.observations} observations, reprojection RMS '
        f'{result.residual_rms:.3f} px.  Load after config/risley.yaml:',
        '#   --params-file config/risley.yaml --params-file THIS_FILE',
        '# estimate +- standard error:',
    ]
    for j, name in enumerate(result.names):
        factor, unit = parameter(name).display
        se = result.standard_error[j] * factor
        lines.append(f'#   {name:<18} {result.estimate[j] * factor:.8g} +- {se:.3g} {unit}')
    text = '\n'.join(lines) + '\n' + dump_parameter_document(parameter_file(result))
    path.write_text(text)
    return path


def _size(name: str, value: float) -> str:
    """Format `value` [SI/rad] of parameter or lens coefficient `name` in its display unit."""
    if name in INDEX:
        factor, unit = parameter(name).display
        return f'{value * factor:.3g} {unit}'.rstrip()
    return f'{value:.3g}'  # a lens coefficient


def unidentifiable_lines(result: CalibrationResult) -> list[str]:
    """
    Say which parameters the images leave undetermined and why, from the measured numbers.

    The free ones whose data-only standard error exceeds their prior sigma (held by the prior),
    then every held one (`CalibrationResult.held`): degenerate (|data-only correlation| >=
    0.999 with a free parameter, which then takes up a bench error in it), seen less well than
    its prior sigma, or identifiable but held.
    """
    out = ['free, held by their priors (data-only SE > prior sigma):']
    weak = [
        f'{name} (data-only SE {_size(name, result.data_standard_error[j])} > prior '
        f'{_size(name, result.priors[name])})'
        for j, name in enumerate(result.names)
        if result.free[j] and name in result.priors
        and result.data_standard_error[j] > result.priors[name]
    ]
    out.append('  ' + (', '.join(weak) if weak else 'none'))
    out.append('held (not fitted): what the images tell of each, per prior sigma / typical size')
    for h in result.held:
        if abs(h.correlation) >= 0.999:
            verdict = (
                f'unidentifiable: degenerate with {h.partner} (data-only correlation '
                f'{h.correlation:+.5f}); a bench error of {_size(h.name, h.scale)} is taken up as '
                f'{h.partner} {_size(h.partner, h.absorbed)} (freed, its data-only SE would be '
                f'{_size(h.name, h.data_se)}, and {h.partner} would share it)'
            )
        elif not h.identifiable:
            verdict = (
                f'unidentifiable: the images tell less than its size (data-only SE '
                f'{_size(h.name, h.data_se)}; most with {h.partner}, {h.correlation:+.2f})'
            )
        else:
            verdict = (
                f'identifiable but held: freed its data-only SE would be '
                f'{_size(h.name, h.data_se)} (most correlated: {h.partner}, {h.correlation:+.2f})'
            )
        out.append(
            f'  {h.name:<18} {_size(h.name, h.scale):>9}: moves the pixels {h.seen:.3g} px RSS, '
            f'{h.left:.3g} px not taken up by the free parameters; {verdict}'
        )
    return out


def report(result: CalibrationResult, truth: np.ndarray | None = None) -> str:
    """
    Report the calibration `result` as text.

    Estimates with standard errors (and z-scores against `truth`), correlations and
    the data-only singular values.
    """
    out = [
        f'{result.observations} observations, reprojection RMS {result.residual_rms:.3f} px, '
        f'residual sigma {result.residual_sigma:.3f} px'
    ]
    z = None if truth is None else result.z_scores(truth)
    head = f'{"parameter":<18} {"nominal":>12} {"estimate":>12} {"SE":>9} {"unit":<4} {"prior":>8}'
    out.append(head + ('' if truth is None else f' {"true":>12} {"z":>6}'))
    for j, name in enumerate(result.names):
        factor, unit = parameter(name).display
        prior = result.priors.get(name)
        line = (
            f'{name:<18} {result.start[j] * factor:>12.6f} {result.estimate[j] * factor:>12.6f} '
            f'{result.standard_error[j] * factor:>9.2g} {unit:<4} '
            f'{"-" if prior is None else f"{prior * factor:.2g}":>8}'
        )
        if truth is not None and z is not None:
            line += f' {truth[j] * factor:>12.6f} {z[j]:>6.2f}'
        out.append(line)
    free = [j for j, f in enumerate(result.free) if f]
    short = [parameter(name).short for name in result.names]
    out.append('posterior correlation (free parameters):')
    out.append('       ' + ' '.join(f'{short[j]:>6}' for j in free))
    for i in free:
        out.append(f'{short[i]:>6} ' + ' '.join(f'{result.correlation[i, j]:>6.2f}' for j in free))
    out.append('data-only (no priors) correlation:')
    for i in free:
        out.append(
            f'{short[i]:>6} ' + ' '.join(f'{result.data_correlation[i, j]:>6.2f}' for j in free)
        )
    out.append(
        'data-only singular values [px per prior sigma / typical size]: '
        + ' '.join(f'{v:.2g}' for v in result.data_singular_values)
    )
    out.append(
        'weakest direction: '
        + ', '.join(
            f'{short[j]} {c:+.2f}' for j, c in enumerate(result.weakest_direction) if abs(c) > 0.05
        )
    )
    out.extend(unidentifiable_lines(result))
    return '\n'.join(out)
