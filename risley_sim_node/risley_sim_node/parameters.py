"""
The sim node's parameters, and the target path made of their values.

docs/nodes/sim.md is generated from `SPECS`.
"""

from __future__ import annotations

from dataclasses import replace

from risley_core.config import (
    BINNING_SPEC,
    COMMAND_TIMEOUT_SPEC,
    ERROR_SPECS,
    JOINT_NAMES_SPEC,
    MAX_ACCELERATION_SPEC,
    MAX_VELOCITY_SPEC,
    ParameterError,
    ParamSpec,
    ROI_SPEC,
)
from risley_core.control import (
    PATH_MODES,
    TargetPath,
)
from risley_core.imaging import (
    STAMP_AT,
)

SPECS = (
    ParamSpec('sim.camera_rate', 30.0, 'camera frame rate', 'Hz', 0.1, 500.0),
    ParamSpec(
        'sim.motor_rate',
        200.0,
        'motor simulation and /prisms/joint_states rate',
        'Hz',
        10.0,
        5000.0,
    ),
    ParamSpec(
        'sim.simulate_motors', True, 'simulate the motors (false: the motor node drives them)'
    ),
    ParamSpec('sim.publish_clock', False, 'publish /clock and run on simulated time'),
    ParamSpec(
        'sim.render_thread',
        True,
        'render the frames in a thread of their own beside the stages: joint states at '
        'sim.motor_rate whatever a frame costs (not with sim.publish_clock; false: in the '
        'stage timer)',
    ),
    ParamSpec(
        'sim.time_scale',
        1.0,
        'simulated seconds per wall second with sim.publish_clock',
        '',
        0.01,
        100.0,
    ),
    ParamSpec('sim.noise_sigma', 2.0, 'sensor noise, standard deviation', 'DN', 0.0, 100.0,
              read_only=False),
    ParamSpec('sim.seed', 0, 'random seed of texture and noise', '', 0, 2**31 - 1),
    ParamSpec('sim.start_delay', 0.0, 'time before the target starts moving', 's', 0.0, 3600.0),
    ParamSpec(
        'sim.exposure_delay',
        0.0,
        'with the motor node: the exposure ends this long before the frame falls due',
        's',
        0.0,
        1.0,
    ),
    ParamSpec(
        'sim.joint_state_wait',
        0.05,
        "with the motor node: the longest a frame waits for joint states past its exposure's "
        'end (then extrapolated by 0.01 s at most, or not rendered)',
        's',
        0.0,
        1.0,
    ),
    ParamSpec(
        'sim.exposure_time',
        0.0,
        'camera exposure: the marker is motion-blurred over it (0: instantaneous)',
        's',
        0.0,
        0.1,
        read_only=False,
    ),
    ParamSpec(
        'sim.stamp_at',
        'middle',
        'where in the exposure the image stamp (and /sim/target) lies',
        choices=STAMP_AT,
        read_only=False,
    ),
    ParamSpec(
        'marker.diameter', 0.02, 'diameter of the white marker on the target plane', 'm', 1e-4, 1.0
    ),
    # rendered alone, at a cost in proportion to its area; settable, as a camera driver's ROI
    # is (the tracker's acquisition policy sets it), after sim.roi_switch_time without frames
    replace(ROI_SPEC, read_only=False),
    ParamSpec(
        'sim.roi_switch_time',
        0.05,
        "a camera's reconfiguration for a new camera.roi: no frames for this long",
        's',
        0.0,
        5.0,
        read_only=False,
    ),
    JOINT_NAMES_SPEC,  # of prisms/joint_states, in and out
    BINNING_SPEC,
    MAX_VELOCITY_SPEC,
    MAX_ACCELERATION_SPEC,
    COMMAND_TIMEOUT_SPEC,
    ParamSpec('motor.encoder_counts', 65536, 'encoder counts per turn', '', 16, 2**31 - 1),
    ParamSpec('motor.initial_angles_deg', [0.0, 0.0], 'prism angles at start', 'deg', -1e6, 1e6),
    ParamSpec('target.mode', 'waypoints', 'target motion', choices=PATH_MODES, read_only=False),
    ParamSpec(
        'target.waypoints',
        [0.08, -0.05, 0.11, 0.0, 0.08, 0.05],
        'flat list x1, y1, x2, y2, ... in the prism frame',
        'm',
        -100.0,
        100.0,
        fixed_length=False,
        read_only=False,
    ),
    ParamSpec('target.speed', 0.05, 'target speed along the path', 'm/s', 1e-6, 100.0,
              read_only=False),
    ParamSpec(
        'target.acceleration',
        0.0,
        'acceleration of waypoint moves (0: instant corners)',
        'm/s^2',
        0.0,
        1e4,
        read_only=False,
    ),
    ParamSpec('target.dwell', 2.0, 'time at each point in static mode', 's', 1e-3, 1e6,
              read_only=False),
    ParamSpec(
        'target.center', [0.1, 0.0], 'centre (x, y) of circle and figure_eight', 'm', -100.0,
        100.0, read_only=False,
    ),
    ParamSpec('target.radius', 0.03, 'radius of circle and figure_eight', 'm', 1e-6, 100.0,
              read_only=False),
    ParamSpec('target.loop', True, 'start the waypoints over after the last one', read_only=False),
    *ERROR_SPECS,  # the simulated bench's model errors, unknown to the tracker
)


def target_path(p: dict) -> TargetPath:
    flat = p['target.waypoints']
    if len(flat) % 2 or not flat:
        raise ParameterError(
            f"parameter 'target.waypoints' = {flat!r} is not allowed: must be a "
            'flat list x1, y1, x2, y2, ... with an even number of values'
        )
    points = tuple((flat[i], flat[i + 1]) for i in range(0, len(flat), 2))
    try:
        return TargetPath(
            p['target.mode'],
            points,
            speed=p['target.speed'],
            dwell=p['target.dwell'],
            center=tuple(p['target.center']),
            radius=p['target.radius'],
            loop=p['target.loop'],
            acceleration=p['target.acceleration'],
        )
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
