"""
Intrinsics and lens distortion from an existing camera calibration file (ROS-free).

Two formats are read (`load_camera_file` tells them apart by their content):

* ROS `camera_calibration` / `camera_info_manager` YAML (ost.yaml): ``image_width``,
  ``image_height``, ``camera_name``, ``camera_matrix`` and ``distortion_coefficients``
  (each ``{rows, cols, data}``), ``distortion_model``; ``rectification_matrix`` and
  ``projection_matrix`` are read only for their shapes (a monocular camera's R is I and P
  is K with a zero column; they are not used).
* OpenCV ``cv::FileStorage`` YAML (``%YAML:1.0``, from OpenCV 5 ``%YAML 1.2``;
  ``!!opencv-matrix`` ``camera_matrix`` and
  ``distortion_coefficients`` as ``{rows, cols, dt, data}``, ``image_width``,
  ``image_height``), as OpenCV's calibration sample writes it.  It has no model name: 4 or
  5 coefficients are plumb_bob (k3 = 0 for 4), 8 rational_polynomial; 12 or 14 (thin prism,
  tilted sensor) only if the extra ones are zero.

This bench's camera has square pixels (f_x = f_y = f / pixel_size, no skew:
`geometry.Camera`).  A file whose f_x and f_y differ by at most `ASPECT_TOLERANCE` (relative)
is taken with their mean (`CameraCalibration.focal_length_px`; the difference is kept in
`CameraCalibration.aspect_error` and reported by `risley calibrate`); beyond it, or with a
skew beyond `SKEW_TOLERANCE` f_x, the file is refused.  Converted to the project's
parameters (`CameraCalibration.camera`): camera.focal_length = f_px * camera.pixel_size,
with the pixel size the configured one (a calibration file gives the focal length in pixels
only), camera.principal_point = (c_x, c_y), camera.distortion_model and camera.distortion
= D.  The image size must equal the configured camera.width and camera.height (a file of a
binned or cropped mode is refused, not rescaled).

Every problem raises `CameraFileError`, naming the file, the key and what is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from pathlib import Path

import numpy as np
from risley_core.optics import distortion as lens
from risley_core.optics.geometry import Camera, GeometryError
import yaml

__all__ = [
    'ASPECT_TOLERANCE',
    'SKEW_TOLERANCE',
    'CameraFileError',
    'CameraCalibration',
    'load_camera_file',
    'read_camera_file',
    'ros_camera_file_text',
    'write_ros_camera_file',
    'lens_calibration_of',
]

ASPECT_TOLERANCE = 2e-3  # |f_x - f_y| / mean: 0.2 %, about the scatter of a checkerboard fit
SKEW_TOLERANCE = 1e-6  # |K[0, 1]| / f_x


class CameraFileError(ValueError):
    """A camera calibration file that cannot be used; the message says where and why."""


@dataclass(frozen=True)
class CameraCalibration:
    """
    What a camera calibration file says: K's entries [px], the lens model and D, the size.

    `source` is the file it was read from, `file_format` 'ros' or 'opencv'.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str
    distortion: tuple[float, ...]
    width: int
    height: int
    camera_name: str = ''
    source: str = ''
    file_format: str = 'ros'

    @property
    def focal_length_px(self) -> float:
        """Return the focal length in pixels this model uses: the mean of f_x and f_y."""
        return 0.5 * (self.fx + self.fy)

    @property
    def aspect_error(self) -> float:
        """Return (f_x - f_y) / their mean, what the square-pixel model leaves out."""
        return (self.fx - self.fy) / self.focal_length_px

    def camera(self, base: Camera) -> Camera:
        """
        Return `base` with this file's intrinsics and distortion; its pixel size and dt kept.

        Raises
        ------
        CameraFileError
            the image size differs from `base`'s, or the camera refuses the values (a
            principal point off the sensor, a distortion that is not one-to-one).

        """
        if (self.width, self.height) != (base.width, base.height):
            raise CameraFileError(
                f'{self.source}: image size {self.width} x {self.height} px does not match '
                f'the configured camera.width x camera.height = {base.width} x {base.height} px '
                '(a file of another sensor mode is not rescaled)'
            )
        try:
            return replace(
                base,
                focal_length=self.focal_length_px * base.pixel_size,
                principal_point=(self.cx, self.cy),
                distortion_model=self.distortion_model,
                distortion=self.distortion,
            )
        except GeometryError as exc:
            raise CameraFileError(f'{self.source}: {exc}') from None

    def parameters(self, base: Camera) -> dict:
        """Return the converted camera's camera.* keys of config/risley.yaml with their values."""
        cam = self.camera(base)
        return {
            'camera.focal_length': float(cam.focal_length),
            'camera.principal_point': [float(c) for c in cam.principal_point],
            'camera.distortion_model': cam.distortion_model,
            'camera.distortion': [float(c) for c in cam.distortion] or [0.0] * 5,
        }


def _opencv_loader():
    """Return a SafeLoader that reads ``!!opencv-matrix`` (and ``!!opencv-nd-matrix``) as maps."""

    class Loader(yaml.SafeLoader):
        pass

    def mapping(loader, node):
        return loader.construct_mapping(node, deep=True)

    for tag in ('opencv-matrix', 'opencv-nd-matrix'):
        Loader.add_constructor(f'tag:yaml.org,2002:{tag}', mapping)
    return Loader


def _matrix(doc: dict, key: str, shapes, where: str) -> np.ndarray:
    """Return the matrix `key` of `doc` ({rows, cols, data}) if its shape is one of `shapes`."""
    if key not in doc:
        raise CameraFileError(f'{where}: no {key!r}')
    m = doc[key]
    if not isinstance(m, dict) or not {'rows', 'cols', 'data'} <= set(m):
        raise CameraFileError(f'{where}: {key!r} must be a mapping with rows, cols and data')
    rows, cols, data = m['rows'], m['cols'], m['data']
    if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in (rows, cols)):
        raise CameraFileError(f'{where}: {key!r} rows and cols must be integers >= 0')
    if not isinstance(data, list) or len(data) != rows * cols:
        count = len(data) if isinstance(data, list) else type(data).__name__
        raise CameraFileError(
            f'{where}: {key!r} data must be a list of rows x cols = {rows * cols} numbers '
            f'(found {count})'
        )
    if not all(
        isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in data
    ):
        raise CameraFileError(f'{where}: {key!r} data must be finite numbers')
    if (rows, cols) not in shapes:
        allowed = ' or '.join(f'{r} x {c}' for r, c in shapes)
        raise CameraFileError(f'{where}: {key!r} is {rows} x {cols}; must be {allowed}')
    return np.array(data, float).reshape(rows, cols)


def _size(doc: dict, key: str, where: str) -> int:
    if key not in doc:
        raise CameraFileError(f'{where}: no {key!r}')
    value = doc[key]
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise CameraFileError(f'{where}: {key!r} = {value!r} must be an integer >= 1 px')
    return value


def _model_and_d(model, d: np.ndarray, where: str, opencv: bool) -> tuple[str, tuple[float, ...]]:
    coeffs = [float(c) for c in d.ravel()]
    if opencv:  # no model name: by the number of coefficients
        extra = coeffs[8:] if len(coeffs) in (12, 14) else []
        if any(c != 0.0 for c in extra):
            raise CameraFileError(
                f'{where}: distortion_coefficients has {len(coeffs)} coefficients with thin '
                'prism / tilt terms (k >= 9) not zero; this camera model takes plumb_bob (4 or '
                '5) or rational_polynomial (8)'
            )
        if len(coeffs) in (12, 14):
            coeffs = coeffs[:8]
        if len(coeffs) == 4:
            coeffs.append(0.0)  # k3 = 0
        if len(coeffs) == 5:
            return 'plumb_bob', tuple(coeffs)
        if len(coeffs) == 8:
            return 'rational_polynomial', tuple(coeffs)
        raise CameraFileError(
            f'{where}: distortion_coefficients has {len(coeffs)} coefficients; must be 4, 5, '
            '8 (or 12, 14 with the extra ones zero)'
        )
    if not isinstance(model, str):
        raise CameraFileError(f'{where}: no distortion_model (a string)')
    if model not in lens.DISTORTION_MODELS:
        raise CameraFileError(
            f'{where}: distortion_model {model!r} is not one this camera model takes: '
            + ', '.join(repr(m) for m in lens.DISTORTION_MODELS)
        )
    count = lens.DISTORTION_MODELS[model]
    if model == 'none':
        if any(coeffs):
            raise CameraFileError(f"{where}: distortion_model 'none' with coefficients not 0")
        return model, ()
    if model == 'plumb_bob' and len(coeffs) == 4:
        coeffs.append(0.0)
    if len(coeffs) != count:
        raise CameraFileError(
            f'{where}: distortion_coefficients has {len(coeffs)} numbers; {model!r} takes '
            f'{count}'
        )
    return model, tuple(coeffs)


def read_camera_file(text: str, source: str = '<text>') -> CameraCalibration:
    """
    Parse a camera calibration file's text (ROS or OpenCV YAML: module docstring).

    Raises
    ------
    CameraFileError
        not YAML, a missing key, a matrix of the wrong shape, an unknown distortion model or
        coefficients that do not fit it, f_x and f_y apart by more than `ASPECT_TOLERANCE`,
        a skew, a K whose last row is not (0, 0, 1).

    """
    text = text.lstrip()
    opencv = text.startswith('%YAML:') or '!!opencv-matrix' in text
    if text.startswith('%YAML'):  # OpenCV 4 writes '%YAML:1.0', 5 '%YAML 1.2': not for PyYAML
        text = text.split('\n', 1)[1] if '\n' in text else ''
    try:
        doc = yaml.load(text, Loader=_opencv_loader())  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        raise CameraFileError(f'{source}: not YAML: {exc}') from None
    if not isinstance(doc, dict):
        raise CameraFileError(f'{source}: must be a mapping (camera_matrix, ...)')
    k = _matrix(doc, 'camera_matrix', [(3, 3)], source)
    d = _matrix(
        doc,
        'distortion_coefficients',
        [(1, n) for n in (0, 4, 5, 8, 12, 14)] + [(n, 1) for n in (4, 5, 8, 12, 14)],
        source,
    )
    if not opencv:
        for key, shape in (('rectification_matrix', (3, 3)), ('projection_matrix', (3, 4))):
            if key in doc:
                _matrix(doc, key, [shape], source)
    width, height = _size(doc, 'image_width', source), _size(doc, 'image_height', source)
    model, coeffs = _model_and_d(doc.get('distortion_model'), d, source, opencv)
    fx, fy, cx, cy = float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])
    if not (fx > 0 and fy > 0):
        raise CameraFileError(f'{source}: camera_matrix f_x = {fx:g}, f_y = {fy:g} must be > 0')
    if abs(k[1, 0]) > 0 or np.any(k[2] != (0.0, 0.0, 1.0)):
        raise CameraFileError(
            f'{source}: camera_matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]]'
        )
    if abs(k[0, 1]) > SKEW_TOLERANCE * fx:
        raise CameraFileError(
            f'{source}: camera_matrix has a skew {k[0, 1]:g} px; this camera model has none '
            f'(allowed: |skew| <= {SKEW_TOLERANCE:g} f_x)'
        )
    aspect = abs(fx - fy) / (0.5 * (fx + fy))
    if aspect > ASPECT_TOLERANCE:
        raise CameraFileError(
            f'{source}: f_x = {fx:.6g} px and f_y = {fy:.6g} px differ by {100 * aspect:.3g} %; '
            f'this camera model has square pixels (f_x = f_y) and takes their mean only within '
            f'{100 * ASPECT_TOLERANCE:g} %'
        )
    name = doc.get('camera_name', '')
    return CameraCalibration(
        fx, fy, cx, cy, model, coeffs, width, height,
        name if isinstance(name, str) else str(name), source, 'opencv' if opencv else 'ros',
    )


def load_camera_file(path: str | Path) -> CameraCalibration:
    """Read the camera calibration file `path` (`read_camera_file`); CameraFileError if not."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise CameraFileError(f'cannot read camera file {path}: {exc}') from None
    return read_camera_file(text, str(path))


def ros_camera_file_text(camera: Camera, name: str = 'camera') -> str:
    """Return the ROS camera_calibration YAML (ost.yaml) of `camera` (R = I, P = [K | 0])."""
    cx, cy = camera.principal_point
    k = [camera.fx, 0.0, cx, 0.0, camera.fx, cy, 0.0, 0.0, 1.0]
    d = list(camera.distortion) if camera.distortion_model != 'none' else []
    model = camera.distortion_model if camera.distortion_model != 'none' else 'plumb_bob'
    doc = {
        'image_width': int(camera.width),
        'image_height': int(camera.height),
        'camera_name': name,
        'camera_matrix': {'rows': 3, 'cols': 3, 'data': [float(c) for c in k]},
        'distortion_model': model,
        'distortion_coefficients': {
            'rows': 1,
            'cols': len(d) or 5,
            'data': [float(c) for c in d] or [0.0] * 5,
        },
        'rectification_matrix': {
            'rows': 3, 'cols': 3, 'data': [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        },
        'projection_matrix': {
            'rows': 3, 'cols': 4,
            'data': [float(c) for c in (k[0], 0.0, cx, 0.0, 0.0, k[4], cy, 0.0, 0, 0, 1, 0)],
        },
    }
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def write_ros_camera_file(camera: Camera, path: str | Path, name: str = 'camera') -> Path:
    """Write `ros_camera_file_text(camera)` to `path` (folders created); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(ros_camera_file_text(camera, name))
    return path


def lens_calibration_of(true: Camera, nominal: Camera) -> Camera:
    """
    Return what an intrinsic calibration finds of a simulated bench's camera `true`.

    Its true f and principal point, and the lens of `nominal` (the design's): the simulator's
    `errors.distortion` is the residual such a calibration leaves, added to the file's lens
    by `risley calibrate --sim --camera-file` and to the nominal's by the experiment, so both
    simulate the same lens and the tracker does not know the residual.
    """
    return replace(true, distortion_model=nominal.distortion_model,
                   distortion=nominal.distortion)
