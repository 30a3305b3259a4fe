"""Message helpers shared by the nodes: joint states, camera info, checks."""

from __future__ import annotations

from dataclasses import replace
import math

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.qos import QoSProfile, ReliabilityPolicy
from risley_core.control import check_stage_state, MAX_FUTURE_STAMP
from risley_core.imaging import SensorWindow
from risley_core.optics import Camera
from sensor_msgs.msg import CameraInfo, JointState

JOINTS = ('prism1', 'prism2')

# The control streams, /prisms/joint_states (200 Hz) and /prisms/command (camera
# rate), are published reliable, so that any subscriber matches (a reliable one such
# as a recorder, too), and taken best effort by the nodes that act on them: on a
# reliable reader one lost sample holds back every later one until the writer repairs
# it, and the tracker then had no joint states for up to a second.  A lost sample of
# these streams is replaced by the next one a few milliseconds later.
JOINT_STATE_PUB_QOS = QoSProfile(depth=200)
JOINT_STATE_SUB_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
COMMAND_PUB_QOS = QoSProfile(depth=1)
COMMAND_SUB_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


def stamp_seconds(stamp: TimeMsg) -> float:
    """
    Return a header stamp in seconds.

    Raises ValueError for one that is no time: negative seconds (rclpy's Time.from_msg
    raises on them too, from inside a callback) or nanoseconds of 1e9 or more.
    """
    if stamp.sec < 0:
        raise ValueError(f'stamp {stamp.sec} s {stamp.nanosec} ns is negative')
    if stamp.nanosec >= 1_000_000_000:
        raise ValueError(f'stamp nanosec = {stamp.nanosec} is not below 1e9')
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_nanoseconds(stamp) -> int:
    """
    Return a stamp (builtin_interfaces/Time, or a bag's deserialised one) as integer nanoseconds.

    An exact key to join messages of one frame by.
    """
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def clock_seconds(node) -> float:
    """Return the node's clock (ROS time: simulated with use_sim_time) in seconds."""
    return node.get_clock().now().nanoseconds * 1e-9


def to_stamp(seconds: float) -> TimeMsg:
    """Convert seconds (>= 0) to a header stamp."""
    ns = int(round(seconds * 1e9))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def fresh_stamp(stamp: TimeMsg, now: float, max_future: float = MAX_FUTURE_STAMP) -> float:
    """
    Return `stamp_seconds`, checked to be not later than `now` + `max_future`.

    A sample from the future would hide the real ones that follow it (they arrive "out of
    order").
    """
    t = stamp_seconds(stamp)
    if t > now + max_future:
        raise ValueError(
            f'stamped {t - now:.3f} s in the future (more than {max_future:g} s ahead of '
            "this node's clock)"
        )
    return t


def joint_state(stamp, positions, velocities, names=JOINTS) -> JointState:
    """Build a /prisms/joint_states message: joints `names` (prism 1, 2) [rad, rad/s]."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    msg.position = [float(a) for a in positions]
    msg.velocity = [float(w) for w in velocities]
    return msg


def read_joint_state(msg: JointState, names=JOINTS):
    """
    Return (theta1, theta2, omega1, omega2) of joints `names` (prism 1, 2) from a JointState.

    Other joints and their order do not matter (joint_state_broadcaster publishes every joint
    of a robot).  Or raise ValueError saying what is wrong (missing joints, NaN, implausible
    values; `check_stage_state`).
    """
    try:
        i, j = msg.name.index(names[0]), msg.name.index(names[1])
        positions = (msg.position[i], msg.position[j])
    except (ValueError, IndexError):
        raise ValueError(
            f'joint_states must name {names[0]} and {names[1]} with positions, '
            f'got names {list(msg.name)}'
        ) from None
    velocities = (
        (msg.velocity[i], msg.velocity[j]) if len(msg.velocity) > max(i, j) else (0.0, 0.0)
    )
    check_stage_state(positions, velocities)
    return positions + velocities


def camera_info_from(
    camera: Camera, frame_id: str = 'camera', window: SensorWindow | None = None
) -> CameraInfo:
    """
    Return the CameraInfo of the camera, its images showing `window` (None: the whole sensor).

    K from f / pixel size and the principal point; `distortion_model` and D the camera's
    (`camera.distortion_model`, `camera.distortion`), and with none plumb_bob with five zeros
    (what camera_calibration writes for an undistorted lens).  R the identity and P = [K | 0]:
    the image is not rectified.
    """
    fx = camera.focal_length / camera.pixel_size
    cx, cy = camera.principal_point
    info = CameraInfo()
    info.header.frame_id = frame_id
    info.width, info.height = camera.width, camera.height
    if camera.distortion_model == 'none':
        info.distortion_model, info.d = 'plumb_bob', [0.0] * 5
    else:
        info.distortion_model = camera.distortion_model
        info.d = [float(c) for c in camera.distortion]
    info.k = [fx, 0.0, cx, 0.0, fx, cy, 0.0, 0.0, 1.0]
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    info.p = [fx, 0.0, cx, 0.0, 0.0, fx, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    if window is not None:
        # REP 104: roi all zeros is the whole sensor; binning 1 and 0 both mean none.
        if not window.is_full((camera.width, camera.height)):
            roi = info.roi
            roi.x_offset, roi.y_offset = window.x, window.y
            roi.width, roi.height = window.width, window.height
        info.binning_x, info.binning_y = window.binning_x, window.binning_y
    return info


def window_from_info(info: CameraInfo, sensor: tuple[int, int]) -> SensorWindow:
    """Return the part of the sensor the images of `info` show (REP 104's roi and binning)."""
    roi = info.roi
    return SensorWindow.from_roi(
        (roi.x_offset, roi.y_offset, roi.width, roi.height),
        (info.binning_x, info.binning_y),
        sensor,
    )


def camera_from_info(info: CameraInfo, camera: Camera) -> Camera:
    """
    Return `camera` with the intrinsics of `info`: f, principal point, lens distortion.

    The inverse of `camera_info_from`, as image_geometry reads a CameraInfo (OpenCV's
    conventions): f = K[0] * the configured pixel size; plumb_bob with every coefficient 0
    is no distortion.  Raises ValueError saying what does not fit this camera model: another
    image size, K not finite or not square-pixel (|f_x - f_y| > 1e-3 f_x) or skewed, a lens
    model other than plumb_bob / rational_polynomial, or D not of its length.
    """
    if (info.width, info.height) != (camera.width, camera.height):
        raise ValueError(
            f'camera_info is {info.width}x{info.height} px, camera.width/height say '
            f'{camera.width}x{camera.height}'
        )
    k = [float(v) for v in info.k]
    if len(k) != 9 or not all(math.isfinite(v) for v in k) or k[0] <= 0.0:
        raise ValueError(f'camera_info K = {k} is not a camera matrix')
    fx, skew, cx, fy, cy = k[0], k[1], k[2], k[4], k[5]
    if abs(fx - fy) > 1e-3 * fx or skew != 0.0:
        raise ValueError(
            f'camera_info K has f_x = {fx:g}, f_y = {fy:g}, skew {skew:g}: this camera model '
            'has square pixels and no skew'
        )
    d = [float(v) for v in info.d]
    lengths = {'plumb_bob': 5, 'rational_polynomial': 8}
    if info.distortion_model not in lengths or len(d) != lengths[info.distortion_model]:
        raise ValueError(
            f'camera_info distortion {info.distortion_model!r} with {len(d)} coefficients: '
            'plumb_bob (5) or rational_polynomial (8) are supported'
        )
    model = 'none' if not any(d) else info.distortion_model
    return replace(
        camera,
        focal_length=fx * camera.pixel_size,
        principal_point=(cx, cy),
        distortion_model=model,
        distortion=tuple(d) if model != 'none' else (),
    )
