"""
Parameter specifications shared by the nodes, free of ROS.

Each node declares its parameters from a list of `ParamSpec` (name, default,
description, unit, allowed range); `risley_ros.params` turns them into ROS parameter
descriptors, so the range is enforced by rclpy and printed by `ros2 param describe`.
The same specs validate values outside ROS (`check`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

__all__ = [
    'ParameterError',
    'ParamSpec',
    'GEOMETRY_SPECS',
    'COMMAND_TIMEOUT_SPEC',
    'MAX_VELOCITY_SPEC',
    'MAX_ACCELERATION_SPEC',
    'check_all',
    'INF',
]

INF = math.inf


class ParameterError(ValueError):
    """A parameter value is outside its allowed range; the message names both."""


@dataclass(frozen=True)
class ParamSpec:
    """
    One parameter: `low`/`high` bound numbers (inclusive), `choices` strings.

    The type is the default's: bool, int, float (an int is taken as that float), str
    (with `coerce_str` a number is taken as its text, e.g. a device number), or a list
    of numbers or strings, of the default's length unless `fixed_length` is false.
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True  # False: settable while the node runs (`ros2 param set`)
    fixed_length: bool = True
    coerce_str: bool = False
    distinct: bool = False  # a list of names: different and non-empty

    @property
    def _element(self) -> Any:
        d = self.default
        return (d[0] if d else 0.0) if isinstance(d, (list, tuple)) else d

    @property
    def is_list(self) -> bool:
        """Return True when the parameter is a list (its default is one)."""
        return isinstance(self.default, (list, tuple))

    @property
    def allowed(self) -> str:
        """
        Return what is allowed, as the error messages and descriptors say it.

        E.g. "a number in [0.1, 500] Hz".
        """
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        scalar = self._element
        if isinstance(scalar, bool):
            one, many = 'true or false', 'booleans'
        elif isinstance(scalar, str):
            one, many = 'a string', 'strings'
        else:
            integer = isinstance(scalar, int)

            def bound(x: float | None, inf: str) -> str:
                return (
                    inf if x is None else f'{int(x)}' if integer and math.isfinite(x) else f'{x:g}'
                )

            bounds = f' in [{bound(self.low, "-inf")}, {bound(self.high, "inf")}]' + (
                f' {self.unit}' if self.unit else ''
            )
            one = ('an integer' if integer else 'a number') + bounds
            many = ('integers' if integer else 'numbers') + bounds
        if not self.is_list:
            return one
        if self.distinct:
            many = f'different, non-empty {many}'
        return (
            f'a list of {len(self.default)} {many}' if self.fixed_length else f'a list of {many}'
        )

    def check(self, value: Any) -> Any:
        """
        Return `value` converted to the parameter's type if allowed.

        Else raise ParameterError naming the parameter, the value and what is allowed.
        """

        def fail(why: str = '') -> ParameterError:
            return ParameterError(
                f"parameter '{self.name}' = {value!r} is not allowed: must be {self.allowed}{why}"
            )

        if self.choices is not None:
            if not isinstance(value, str) or value not in self.choices:
                raise fail()
            return value
        if not self.is_list:
            return self._check_one(value, fail)
        if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
            raise fail()
        items = list(value)
        if self.fixed_length and len(items) != len(self.default):
            raise fail(f' (got {len(items)} values)')
        items = [self._check_one(item, fail) for item in items]
        if self.distinct and (len(set(items)) != len(items) or not all(items)):
            raise fail()
        return items

    def _check_one(self, item: Any, fail) -> Any:
        kind = self._element
        if isinstance(kind, bool):
            if not isinstance(item, bool):
                raise fail()
            return item
        if isinstance(kind, str):
            if isinstance(item, str):
                return item
            if self.coerce_str and isinstance(item, int) and not isinstance(item, bool):
                return str(item)
            raise fail()
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            raise fail()
        if isinstance(kind, int) and not isinstance(item, int):
            raise fail()
        if isinstance(kind, float):
            item = float(item)
        if (
            math.isnan(item)
            or (self.low is not None and item < self.low)
            or (self.high is not None and item > self.high)
        ):
            raise fail()
        return item


# The geometry keys of config/risley.yaml.  The ranges are the single-value limits;
# cross-parameter limits (prisms overlapping, TIR) are checked by risley_core.optics.geometry.
GEOMETRY_SPECS = (
    ParamSpec('prism.refractive_index', 1.517, 'refractive index n of both prisms', '', 1.0, 4.0),
    ParamSpec('prism.wedge_angle_deg', 10.0, 'wedge angle alpha of both prisms', 'deg', 0.0, 45.0),
    ParamSpec('prism.thin_end_thickness', 0.005, 'thin-end thickness d0', 'm', 0.0, 1.0),
    ParamSpec('prism.clear_aperture', 0.08, 'clear aperture Dp (diameter)', 'm', 0.0, 2.0),
    ParamSpec(
        'prism.plane_separation', 0.067, 'distance D1 between surfaces 1 and 4', 'm', 0.0, 10.0
    ),
    ParamSpec('camera.focal_length', 0.016, 'focal length f', 'm', 0.0, 10.0),
    ParamSpec('camera.pixel_size', 6.45e-6, 'pixel pitch', 'm', 0.0, 1e-3),
    ParamSpec('camera.width', 1360, 'image width', 'px', 1, 100000),
    ParamSpec('camera.height', 1024, 'image height', 'px', 1, 100000),
    ParamSpec(
        'camera.principal_point',
        [679.5, 511.5],
        'principal point (c_x, c_y)',
        'px',
        -1.0,
        100000.0,
    ),
    ParamSpec(
        'camera.distortion_model',
        'none',
        "lens distortion model of camera.distortion, OpenCV's as in CameraInfo ('none': the "
        "paper's pinhole)",
        choices=('none', 'plumb_bob', 'rational_polynomial'),
    ),
    ParamSpec(
        'camera.distortion',
        [0.0] * 5,
        'distortion coefficients D of normalized image coordinates: k1, k2, p1, p2, k3 '
        '(plumb_bob, 5) or k1, k2, p1, p2, k3, k4, k5, k6 (rational_polynomial, 8); all zero '
        'with none',
        '',
        -1e6,
        1e6,
        fixed_length=False,
    ),
    ParamSpec(
        'camera.sensor_to_prism',
        0.06,
        'distance dt from image sensor to surface 1',
        'm',
        0.0,
        10.0,
    ),
    ParamSpec(
        'target.distance', 1.0, 'distance D2 from surface 4 to the target plane', 'm', 0.0, 1e6
    ),
    # The prisms' tilts (optics.geometry.PrismPair axis_tilt, face_tilt); zero: the paper's.
    ParamSpec(
        'prism.axis_tilt_deg',
        [0.0] * 4,
        "tilt of each prism's rotation axis against Z_P about X_P, Y_P (x1, y1, x2, y2), "
        "the whole prism turned about its plane face's centre, fixed in space",
        'deg',
        -5.0,
        5.0,
    ),
    ParamSpec(
        'prism.face_tilt_deg',
        [0.0] * 4,
        "tilt of each prism's plane face about the prism's own x (thin end), y axes "
        '(x1, y1, x2, y2), turning with the prism',
        'deg',
        -5.0,
        5.0,
    ),
    # The camera's pose against the pair (optics.geometry.CameraPose); zero: the paper's.
    ParamSpec(
        'camera.pose_rotation_deg',
        [0.0, 0.0, 0.0],
        'camera turned about its optical centre about X_P, Y_P, Z_P (R = Rz Ry Rx): '
        'tilt of its axis against the prism axis, roll of the image',
        'deg',
        -30.0,
        30.0,
    ),
    ParamSpec(
        'camera.pose_offset',
        [0.0, 0.0],
        "the camera's optical centre moved across the prism axis (x, y)",
        'm',
        -0.1,
        0.1,
    ),
)


# The rotation stages, as the sim simulates them, the motor node drives them and the
# tracker plans for them: one spec each, declared by every node that needs it.
MAX_VELOCITY_SPEC = ParamSpec(
    'motor.max_velocity_deg', 150.0, 'velocity limit of each stage', 'deg/s', 0.001, 36000.0,
    read_only=False,
)
MAX_ACCELERATION_SPEC = ParamSpec(
    'motor.max_acceleration_deg', 3000.0, 'acceleration limit of each stage', 'deg/s^2', 0.001,
    1e7, read_only=False,
)

# The part of the sensor the images show, as CameraInfo (REP 104) gives it: the camera node
# sets it on a GenICam device or cuts it from other frames, the sim renders only it, the tracker
# reads it from camera_info.
ROI_SPEC = ParamSpec(
    'camera.roi',
    [0, 0, 0, 0],
    'region of interest the images show, as CameraInfo.roi: x offset, y offset, width, height '
    'in full-sensor (unbinned) pixels; width or height 0: to the sensor edge',
    'px',
    0,
    65535,
)
BINNING_SPEC = ParamSpec(
    'camera.binning',
    [1, 1],
    'binning x, y as CameraInfo.binning_x/y: an image pixel is the mean of binning_x x '
    'binning_y sensor pixels',
    '',
    1,
    64,
)

# The simulated bench's model errors (the sim node's errors.*): true minus nominal, unknown to
# the tracker, all zero by default; an error set (risley_core.studies.error_sets) gives some.
ERROR_SPECS = (
    ParamSpec('errors.focal_length', 0.0, 'true minus nominal focal length', 'm', -0.01, 0.01,
              read_only=False),
    ParamSpec(
        'errors.principal_point',
        [0.0, 0.0],
        'true minus nominal principal point',
        'px',
        -500.0,
        500.0,
        read_only=False,
    ),
    ParamSpec('errors.wedge_angle_deg', 0.0, 'true minus nominal wedge angle', 'deg', -5.0, 5.0,
              read_only=False),
    ParamSpec(
        'errors.refractive_index', 0.0, 'true minus nominal refractive index', '', -0.2, 0.2,
        read_only=False
    ),
    ParamSpec('errors.plane_separation', 0.0, 'true minus nominal D1', 'm', -0.05, 0.05,
              read_only=False),
    ParamSpec('errors.sensor_to_prism', 0.0, 'true minus nominal dt', 'm', -0.05, 0.05,
              read_only=False),
    ParamSpec(
        'errors.camera_rotation_deg', [0.0, 0.0, 0.0],
        'true minus nominal camera.pose_rotation_deg (tilt of the camera against the prism '
        'axis, roll)', 'deg', -5.0, 5.0, read_only=False,
    ),
    ParamSpec(
        'errors.camera_offset', [0.0, 0.0],
        "true minus nominal camera.pose_offset (the camera's optical centre off the prism axis)",
        'm', -0.01, 0.01, read_only=False,
    ),
    ParamSpec(
        'errors.axis_tilt_deg', [0.0] * 4,
        "true minus nominal prism.axis_tilt_deg (each prism's rotation axis tilted against "
        'Z_P about X_P, Y_P: x1, y1, x2, y2)', 'deg', -2.0, 2.0, read_only=False,
    ),
    ParamSpec(
        'errors.face_tilt_deg', [0.0] * 4,
        "true minus nominal prism.face_tilt_deg (each prism's plane face tilted about its "
        'own x, y axes, turning with it: x1, y1, x2, y2)', 'deg', -2.0, 2.0, read_only=False,
    ),
    ParamSpec('errors.target_distance', 0.0, 'true minus nominal D2', 'm', -10.0, 10.0,
              read_only=False),
    ParamSpec(
        'errors.encoder_offset_deg',
        [0.0, 0.0],
        'true prism angle minus encoder reading',
        'deg',
        -180.0,
        180.0,
        read_only=False,
    ),
    ParamSpec(
        'errors.distortion',
        [0.0] * 5,
        'true minus nominal lens distortion coefficients D, in camera.distortion_model '
        '(plumb_bob, 5, when that is none; rational_polynomial, 8)',
        '',
        -10.0,
        10.0,
        read_only=False,
        fixed_length=False,
    ),
    ParamSpec(
        'errors.encoder_periodic_deg',
        [0.0, 0.0],
        'once-per-turn (eccentricity) error of each encoder: reading = true - offset + '
        'A sin(motor + phase), amplitude A',
        'deg',
        0.0,
        5.0,
        read_only=False,
    ),
    ParamSpec(
        'errors.encoder_periodic_phase_deg',
        [0.0, 0.0],
        "phase of each encoder's once-per-turn error",
        'deg',
        -360.0,
        360.0,
        read_only=False,
    ),
    ParamSpec(
        'errors.backlash_deg',
        [0.0, 0.0],
        "play of each stage's gear between motor (encoder) and prism",
        'deg',
        0.0,
        5.0,
        read_only=False,
    ),
    ParamSpec(
        'errors.detection_noise',
        0.0,
        'random shift of the rendered marker per frame, std',
        'px',
        0.0,
        100.0,
        read_only=False,
    ),
)

# The prisms' joints as joint states and commands name them: prism 1's, prism 2's (a ros2_control
# set-up: the joints of its URDF, as joint_state_broadcaster and the controllers name them).
JOINT_NAMES_SPEC = ParamSpec(
    'prisms.joint_names',
    ['prism1', 'prism2'],
    'the joint names of prism 1 and prism 2 in joint states and commands (ros2_control: the '
    "URDF's joints); other joints of a message are ignored, in any order",
    distinct=True,
)


# The receiving end of /prisms/command (sim and motor node;
# risley_core.control.motion.CommandInput).
COMMAND_TIMEOUT_SPEC = ParamSpec(
    'motor.command_timeout',
    0.25,
    'with no fresh /prisms/command for this long the stages decelerate '
    'to rest; a command stamped longer ago is rejected (the tracker sends one per frame)',
    's',
    0.01,
    60.0,
    read_only=False,
)


def check_all(specs, values: dict[str, Any]) -> dict[str, Any]:
    """
    Check every spec's value (default where missing); return name -> value.

    Raises
    ------
    ParameterError
        the first value that is not allowed.

    """
    out = {}
    for spec in specs:
        out[spec.name] = spec.check(values.get(spec.name, spec.default))
    return out
