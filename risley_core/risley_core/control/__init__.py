"""
The tracking law and the stages: tracker, stage motion, target paths and ranging.

The tracker (`tracking`, its policies `policies`, the status of an observation `status`),
the target estimators (`estimator`), the search for a lost marker (`search`), the command
semantics and servo law of the rotation stages (`motion`), the drive train of a stage:
encoder errors and backlash (`drive`), target paths (`targets`), and the range estimate by
triangulation over prism orientations (`ranging`).  The public names are imported from here
(``from risley_core.control import Tracker, TrackStatus``).

May import `risley_core.optics`; works on detections, not on images.
"""

from risley_core.control.drive import (
    Backlash,
    backlash_from_parameters,
    Encoder,
    encoder_offsets_from_parameters,
    encoders_from_parameters,
)
from risley_core.control.estimator import (
    ESTIMATORS,
    KalmanEstimator,
    LineFitEstimator,
    make_estimator,
    TargetState,
)
from risley_core.control.motion import (
    advance,
    Axis,
    AxisLimits,
    check_stage_state,
    CommandInput,
    CommandRejectedError,
    MAX_COMMAND_ANGLE,
    MAX_EXTRAPOLATION,
    MAX_FUTURE_STAMP,
    MAX_STAGE_VELOCITY,
    quantize,
    Reference,
    unwrap_near,
)
from risley_core.control.policies import (
    ContinuousPolicy,
    LostPolicy,
    OneShotPolicy,
    RangingPolicy,
)
from risley_core.control.ranging import (
    closest_point,
    distance_jacobian,
    observation_rays,
    RangeAccumulator,
    RangeEstimate,
    RangeObservation,
    RangingError,
    triangulate,
)
from risley_core.control.search import FieldOfRegard, move_time, Search
from risley_core.control.status import TrackStatus
from risley_core.control.targets import (
    paper_dynamic_path,
    PAPER_PATH_OFFSET,
    paper_static_points,
    PATH_MODES,
    TargetPath,
)
from risley_core.control.tracking import (
    AngleHistory,
    Command,
    Observation,
    settings_from_parameters,
    Tracker,
    TrackerSettings,
)

__all__ = [
    # the tracker
    'Tracker',
    'TrackerSettings',
    'settings_from_parameters',
    'Command',
    'Observation',
    'TrackStatus',
    'AngleHistory',
    'OneShotPolicy',
    'ContinuousPolicy',
    'RangingPolicy',
    'LostPolicy',
    'ESTIMATORS',
    'TargetState',
    'KalmanEstimator',
    'LineFitEstimator',
    'make_estimator',
    'FieldOfRegard',
    'Search',
    'move_time',
    # the stages
    'AxisLimits',
    'Axis',
    'Reference',
    'advance',
    'unwrap_near',
    'quantize',
    'CommandInput',
    'CommandRejectedError',
    'check_stage_state',
    'MAX_COMMAND_ANGLE',
    'MAX_STAGE_VELOCITY',
    'MAX_EXTRAPOLATION',
    'MAX_FUTURE_STAMP',
    'Encoder',
    'Backlash',
    'encoders_from_parameters',
    'encoder_offsets_from_parameters',
    'backlash_from_parameters',
    # target paths
    'PATH_MODES',
    'TargetPath',
    'PAPER_PATH_OFFSET',
    'paper_static_points',
    'paper_dynamic_path',
    # ranging
    'RangingError',
    'RangeObservation',
    'RangeEstimate',
    'RangeAccumulator',
    'observation_rays',
    'closest_point',
    'triangulate',
    'distance_jacobian',
]
