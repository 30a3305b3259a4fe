"""
Calibration of the bench from frames at known targets (`fit`).

The paper says the system must be calibrated but gives no procedure; this is one.  One
module per concern, their public names re-exported here (import them from
`risley_core.calibration`):

* `parameters`: the table of the 15 calibrated parameters (`PARAMETER_TABLE`: name, unit,
  display, scale, step, prior), the parameter vector of a `System` and back;
* `model`: the pixels at which a candidate bench sees the targets (`predict`);
* `plan`: the prism orientations to visit (`orientations`, `SIM_TARGETS`);
* `observe`: the frames at rest (`Sighting`), synthesized or rendered as the simulator does;
* `fitting`: the least-squares fit with priors (`fit`, `CalibrationResult`);
* `identifiability`: what the images can and cannot separate (`identify`, `Held`);
* `output`: the calibrated parameter file and the report;
* `camera_file`: intrinsics and lens distortion from a camera calibration file.

The studies that use it (the error sets of a bench, its error budget, the shares of its
errors) are `risley_core.studies`.

May import `risley_core.optics`, `.imaging`, `.control` and `.config`.
"""

from risley_core.calibration.camera_file import (
    ASPECT_TOLERANCE,
    CameraCalibration,
    CameraFileError,
    lens_calibration_of,
    load_camera_file,
    read_camera_file,
    ros_camera_file_text,
    SKEW_TOLERANCE,
    write_ros_camera_file,
)
from risley_core.calibration.fitting import CalibrationResult, fit
from risley_core.calibration.identifiability import Held, identifiability, identify
from risley_core.calibration.model import predict
from risley_core.calibration.observe import observe_rendered, Sighting, synthesize
from risley_core.calibration.output import (
    CAMERA_NODE,
    parameter_file,
    report,
    TRACKER_NODE,
    unidentifiable_lines,
    write_parameter_file,
)
from risley_core.calibration.parameters import (
    CAMERA_FILE_FREE_POSE,
    DEFAULT_FREE_POSE,
    DEFAULT_PRIORS,
    DISTORTION_NAMES,
    INDEX,
    INTRINSICS,
    LENS_TABLE,
    offsets_from_vector,
    Parameter,
    parameter,
    PARAMETER_TABLE,
    parameter_vector,
    PARAMETERS,
    POSE_PARAMETERS,
    system_from_vector,
)
from risley_core.calibration.plan import orientations, Planned, SIM_TARGETS

__all__ = [
    # parameters
    'Parameter',
    'PARAMETER_TABLE',
    'PARAMETERS',
    'INDEX',
    'parameter',
    'DEFAULT_PRIORS',
    'POSE_PARAMETERS',
    'DEFAULT_FREE_POSE',
    'CAMERA_FILE_FREE_POSE',
    'INTRINSICS',
    'LENS_TABLE',
    'DISTORTION_NAMES',
    'parameter_vector',
    'system_from_vector',
    'offsets_from_vector',
    # model
    'predict',
    # plan
    'SIM_TARGETS',
    'Planned',
    'orientations',
    # observe
    'Sighting',
    'synthesize',
    'observe_rendered',
    # fitting
    'CalibrationResult',
    'fit',
    # identifiability
    'identifiability',
    'Held',
    'identify',
    # output
    'TRACKER_NODE',
    'CAMERA_NODE',
    'parameter_file',
    'write_parameter_file',
    'unidentifiable_lines',
    'report',
    # camera_file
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
