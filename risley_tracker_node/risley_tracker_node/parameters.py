"""
The tracker node's parameters, and the settings made of their values.

docs/nodes/tracker.md is generated from `SPECS` (names, defaults, units, ranges).
"""

from __future__ import annotations

from risley_core.config import (
    JOINT_NAMES_SPEC,
    MAX_ACCELERATION_SPEC,
    MAX_VELOCITY_SPEC,
    ParameterError,
    ParamSpec,
)
from risley_core.control import (
    ESTIMATORS,
)
from risley_core.imaging import DetectorSettings
from risley_core.optics import METHODS
from risley_tracker_node import acquisition, debug_image
from risley_tracker_node.command_outputs import OUTPUTS

SPECS = (
    ParamSpec(
        'tracker.mode',
        'continuous',
        'one_shot: one adjustment per new target (static test); continuous: track a moving target',
        choices=('continuous', 'one_shot'),
        read_only=False,
    ),
    ParamSpec('tracker.method', 'exact', 'inverse solver', choices=METHODS, read_only=False),
    ParamSpec(
        'tracker.estimator',
        'kalman',
        "the target's motion on the plane: kalman (position, velocity, acceleration) or "
        'line_fit (constant velocity over velocity_window)',
        choices=ESTIMATORS,
        read_only=False,
    ),
    ParamSpec(
        'tracker.estimator_noise_px',
        0.2,
        'kalman: noise of a located target point, in image pixels',
        'px',
        1e-4,
        100.0,
        read_only=False,
    ),
    ParamSpec(
        'tracker.jerk_density',
        2.0,
        "kalman: white-noise jerk, how fast the target's acceleration may change",
        'm^2/s^5',
        1e-6,
        1e6,
        read_only=False,
    ),
    ParamSpec(
        'tracker.estimator_gate',
        5.0,
        'kalman: a target point this many standard deviations off the prediction restarts '
        'the motion estimate (a start, stop or corner)',
        '',
        1.0,
        1e6,
        read_only=False,
    ),
    ParamSpec(
        'tracker.velocity_window', 0.2, 'line_fit: observations used for the velocity', 's',
        0.0, 10.0,
        read_only=False,
    ),
    ParamSpec(
        'tracker.maneuver_threshold',
        0.5e-3,
        'line_fit: prediction miss that restarts the velocity estimate',
        'm',
        1e-6,
        1.0,
        read_only=False,
    ),
    ParamSpec(
        'tracker.feed_forward',
        True,
        'continuous: command the target predicted for when the command takes effect, with '
        'prism velocities (false: the located target, no velocity)',
        read_only=False,
    ),
    ParamSpec(
        'tracker.command_latency',
        0.005,
        'from publishing a command to its effect at the motors (transport and the motor '
        "cycle; with forward_position the stages' whole lag: docs/actuators/ros2_control.md); "
        'commands are computed and stamped for then',
        's',
        0.0,
        1.0,
        read_only=False,
    ),
    ParamSpec(
        'tracker.max_prediction',
        0.25,
        'a frame processed later than this after its exposure sends no new command',
        's',
        0.0,
        10.0,
        read_only=False,
    ),
    ParamSpec(
        'tracker.new_target_px',
        3.0,
        'one_shot: marker motion with the prisms at rest that means a new target',
        'px',
        0.0,
        1e5,
        read_only=False,
    ),
    ParamSpec(
        'tracker.settle_velocity_deg',
        0.5,
        'one_shot: prisms count as at rest below',
        'deg/s',
        0.0,
        1e4,
        read_only=False,
    ),
    ParamSpec(
        'tracker.settle_time', 0.2, 'one_shot: wait at least this after a command', 's', 0.0, 60.0,
        read_only=False
    ),
    ParamSpec(
        'tracker.lost_hold_time', 0.1, 'hold where the marker was before searching', 's', 0.0,
        3600.0,
        read_only=False,
    ),
    ParamSpec(
        'tracker.search_time',
        5.0,
        'search the field of regard this long for a lost marker, then hold (a marker never '
        'seen is searched for until it is)',
        's',
        0.0,
        3600.0,
        read_only=False,
    ),
    ParamSpec(
        'tracker.search_dwell_frames', 2, 'frames looked at rest at each look of the search', '',
        1, 1000,
        read_only=False,
    ),
    ParamSpec(
        'tracker.search_margin_px',
        48.0,
        'the search counts a point as seen if it is imaged this far inside the image border '
        "(at least the marker's radius in the image)",
        'px',
        0.0,
        10000.0,
        read_only=False,
    ),
    ParamSpec(
        'tracker.warn_error_px',
        10.0,
        '/diagnostics warns when the 95th percentile of the '
        'pointing error over the last 2 s exceeds this',
        'px',
        0.01,
        1e5,
        read_only=False,
    ),
    ParamSpec(
        'tracker.ranging',
        False,
        'estimate D2 by triangulation over prism orientations (the '
        'configured target.distance is then only the prior); switches solution sets once per '
        'static target',
    ),
    ParamSpec(
        'tracker.camera_info',
        'check',
        'what camera/camera_info does: check (warn on /diagnostics when its K or D differ '
        'from the configured camera), use (take its focal length, principal point and lens '
        "distortion: the tracker's model is rebuilt, tracking starts over) or ignore",
        choices=('check', 'use', 'ignore'),
    ),
    ParamSpec(
        'tracker.command_output',
        'prism_command',
        'what the commands are sent as: prism_command (risley_msgs/PrismCommand on '
        "prisms/command, for the motor node or the sim), joint_trajectory (for ros2_control's "
        'joint_trajectory_controller, on prism_controller/joint_trajectory), forward_position or '
        'forward_velocity (std_msgs/Float64MultiArray for a forward_command_controller, on '
        "prism_controller/commands); remap the topic to the controller's",
        choices=OUTPUTS,
    ),
    ParamSpec(
        'tracker.trajectory_horizon',
        0.1,
        "joint_trajectory: the trajectory runs at the command's velocities this long past its "
        'effect time, then slows to rest in as long (the coast when commands stop: twice it)',
        's',
        0.001,
        10.0,
    ),
    ParamSpec(
        'tracker.velocity_gain',
        20.0,
        'forward_velocity: velocity sent per radian of angle error at the effect time, '
        'besides the feed-forward',
        '1/s',
        0.0,
        1000.0,
    ),
    JOINT_NAMES_SPEC,
    MAX_VELOCITY_SPEC,
    MAX_ACCELERATION_SPEC,
    ParamSpec(
        'motor.encoder_offset_deg',
        [0.0, 0.0],
        'encoder zero offsets from a calibration: true '
        'prism angle = encoder reading + offset (commands are sent in encoder angles)',
        'deg',
        -180.0,
        180.0,
        read_only=False,
    ),
    ParamSpec(
        'solver.tolerance', 1e-7, 'boresight miss allowed on the target plane', 'm', 1e-12, 1e-2,
        read_only=False
    ),
    ParamSpec('solver.max_iterations', 50, 'iterations of the inverse solver', '', 1, 10000,
              read_only=False),
    ParamSpec('detector.min_area', 30.0, 'smallest marker blob', 'px', 1.0, 1e7, read_only=False),
    ParamSpec('detector.max_area', 60000.0, 'largest marker blob', 'px', 1.0, 1e8,
              read_only=False),
    ParamSpec('detector.min_contrast', 60.0, 'marker above background', 'DN', 1.0, 65535.0,
              read_only=False),
    ParamSpec(
        'detector.min_fill_ratio', 0.6, 'blob area / box area (a disc: 0.785)', '', 0.0, 1.0,
        read_only=False
    ),
    ParamSpec(
        'detector.roi_half_size',
        160,
        'half size of the search window at the last position',
        'px',
        8,
        100000,
        read_only=False,
    ),
) + debug_image.SPECS + acquisition.SPECS


def detector_settings(p: dict) -> DetectorSettings:
    """Return the marker detector's settings from the node's parameter values."""
    return DetectorSettings(
        min_area=p['detector.min_area'],
        max_area=p['detector.max_area'],
        min_contrast=p['detector.min_contrast'],
        min_fill_ratio=p['detector.min_fill_ratio'],
        roi_half_size=p['detector.roi_half_size'],
    )


def check_values(p: dict) -> None:
    """Raise ParameterError naming the parameters when values do not fit together."""
    if p['detector.min_area'] > p['detector.max_area']:
        raise ParameterError(
            f"parameter 'detector.min_area' = {p['detector.min_area']!r} is not allowed: must be "
            f"<= detector.max_area = {p['detector.max_area']!r}"
        )
