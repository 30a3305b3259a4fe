"""
The tracker's acquisition policy on its camera: the window set through `camera.roi`.

With `tracker.acquisition: roi` the tracker asks its camera node (`tracker.camera_node`: the
camera node, or the sim) for the whole sensor while it acquires and for a central region of
interest once the marker is held (`risley_core.imaging.acquisition`), through the node's
parameter service, as `ros2 param set /camera camera.roi ...` would.  The frames' camera_info
says when the switch is done.  `fixed` (the default) never touches the camera.
"""

from __future__ import annotations

import threading

from rclpy.parameter import Parameter
from risley_core.config import ParamSpec
from risley_core.imaging import AcquisitionPolicy, AcquisitionSettings, SensorWindow
from risley_ros.diagnostics import ThrottledLog

SPECS = (
    ParamSpec(
        'tracker.acquisition',
        'fixed',
        'fixed: track through whatever window the camera shows; roi: ask the camera node '
        '(tracker.camera_node) for the whole sensor to acquire and a central region of interest '
        '(tracker.roi_size) once the marker is held, through its camera.roi parameter',
        choices=('fixed', 'roi'),
    ),
    ParamSpec('tracker.camera_node', 'camera',
              'the node whose camera.roi tracker.acquisition: roi sets (the sim graph: sim)'),
    ParamSpec('tracker.roi_size', [256, 256], 'width, height of the tracking window, centred on '
              'the principal point, rounded to tracker.roi_align', 'px', 16, 65535),
    ParamSpec('tracker.roi_align', 16, "the camera's increments of ROI offsets and sizes", 'px',
              1, 1024),
    ParamSpec('tracker.roi_hold_error', 20.0, 'held: the marker within this of the principal '
              'point ...', 'px', 0.0, 1e5),
    ParamSpec('tracker.roi_hold_frames', 5, '... in this many frames of the whole sensor in a '
              'row: switch to the window', '', 1, 100000),
    ParamSpec('tracker.roi_edge_margin', 24.0, "the marker this near the window's edge: back to "
              'the whole sensor', 'px', 0.0, 1e5),
    ParamSpec('tracker.roi_lost_frames', 2, 'not detected in this many frames in a row: back to '
              'the whole sensor', '', 1, 100000),
)


class CameraWindow:
    """Ask the camera node for the window the acquisition policy wants."""

    def __init__(self, node, p: dict, sensor: tuple[int, int], principal_point):
        self.node = node
        self.enabled = p['tracker.acquisition'] == 'roi'
        self.policy = AcquisitionPolicy(
            AcquisitionSettings(
                roi_size=tuple(p['tracker.roi_size']), align=p['tracker.roi_align'],
                hold_error=p['tracker.roi_hold_error'], hold_frames=p['tracker.roi_hold_frames'],
                edge_margin=p['tracker.roi_edge_margin'],
                lost_frames=p['tracker.roi_lost_frames'],
            ),
            sensor, principal_point,
        )
        self.camera = p['tracker.camera_node']
        self.log = ThrottledLog(node.get_logger(), period=5.0)
        # The worker updates the policy, the executor's thread takes the camera's answers.
        self._lock = threading.Lock()
        self.client = None
        if self.enabled:
            from rclpy.parameter_client import AsyncParameterClient

            self.client = AsyncParameterClient(node, self.camera)

    def frame(self, stamp: float, window: SensorWindow, pixel) -> None:
        """Take a processed frame: its window, the marker's sensor pixel or None."""
        if not self.enabled:
            return
        with self._lock:
            want = self.policy.update(stamp, window, pixel)
        if want is None:
            return
        roi = [0, 0, 0, 0] if want == self.policy.full else [
            want.x, want.y, want.width, want.height]
        if not self.client.services_are_ready():
            with self._lock:
                self.policy.refused()
            self.log.warning(
                'no_camera_node',
                f"tracker.acquisition: no parameter service of node '{self.camera}' "
                '(tracker.camera_node) to set camera.roi on')
            return
        future = self.client.set_parameters(
            [Parameter('camera.roi', Parameter.Type.INTEGER_ARRAY, roi)])
        future.add_done_callback(lambda f, roi=roi: self._done(f, roi))

    def _done(self, future, roi) -> None:
        try:
            result = future.result().results[0]
            ok, reason = result.successful, result.reason
        except Exception as exc:  # noqa: BLE001 - a failed call is a refusal, named
            ok, reason = False, f'{type(exc).__name__}: {exc}'
        if not ok:
            with self._lock:
                self.policy.refused()
            self.log.warning(
                'refused',
                f"tracker.acquisition: '{self.camera}' refused camera.roi = {roi}: {reason}")

    def expects(self, width: int, height: int) -> bool:
        """Tell whether a frame of this size may be the window the policy asks for."""
        return self.enabled and (width, height) == self.policy.roi.image_size

    def values(self) -> dict:
        """Return the policy's state and counts for /diagnostics."""
        if not self.enabled:
            return {}
        p = self.policy
        with self._lock:
            return {'acquisition': 'roi' if p.tracking_window else 'whole sensor',
                    'window_switches': p.switches, 'window_retries': p.retries,
                    'window_refusals': p.refusals}
