"""
The tracker's debug image on tracker/debug_image: off by default, rate-limited.

With `tracker.debug_image` the tracker publishes, at most `tracker.debug_image_rate` times a
second, the frame it processed as bgr8 with the image centre, the detector's search window
around the predicted pixel, the marker it found and the pixel error drawn on it
(`risley_core.imaging.annotate`), for rqt_image_view or Foxglove.  It is drawn by the worker
after the frame's command and observation are published, so it never delays a command, and
only while someone subscribes.
"""

from __future__ import annotations

import math
import time

from rclpy.node import Node
from rclpy.qos import QoSProfile
from risley_core.config import ParamSpec
from risley_core.imaging import annotate, Marks
from risley_ros.images import numpy_to_image
from sensor_msgs.msg import Image

SPECS = (
    ParamSpec(
        'tracker.debug_image',
        False,
        'publish tracker/debug_image: the processed frame (bgr8) with the image centre, the '
        'search window, the marker found and the pixel error drawn on it',
        read_only=False,
    ),
    ParamSpec(
        'tracker.debug_image_rate', 5.0, 'tracker.debug_image: at most this many images a second',
        'Hz', 0.1, 60.0, read_only=False,
    ),
)


class DebugImage:
    """
    Publish the annotated frame on `tracker/debug_image` when enabled, at most at `rate`.

    Parameters
    ----------
    node : Node
        the tracker node (its namespace moves the topic).
    enabled : bool
        `tracker.debug_image`; false: no publisher is created.
    rate : float
        `tracker.debug_image_rate` [Hz].
    centre : tuple[float, float]
        the image centre the pixel error is measured from (the principal point) [px].
    window_half_size : float
        `detector.roi_half_size` [px].

    """

    def __init__(self, node: Node, enabled: bool, rate: float, centre, window_half_size: float):
        self._node = node
        self.centre = (float(centre[0]), float(centre[1]))
        self.published = 0
        self._last = -math.inf
        self.pub = None
        self.enabled = False
        self.configure(enabled, rate, window_half_size)

    def configure(self, enabled: bool, rate: float, window_half_size: float) -> None:
        """Take the settings (also while running: `ros2 param set`); on: publisher made once."""
        self.period = 1.0 / rate  # [s]
        self.window_half_size = float(window_half_size)
        if enabled and self.pub is None:
            # Keep last 1: a viewer wants the newest picture, never a backlog of 4 MB images.
            self.pub = self._node.create_publisher(
                Image, 'tracker/debug_image', QoSProfile(depth=1)
            )
        self.enabled = enabled

    def publish(self, gray, header, found, near, obs, window=None) -> None:
        """
        Publish `gray` annotated, unless off, nobody listens or the last one is too recent.

        Parameters
        ----------
        gray : np.ndarray
            the processed frame, mono8 or mono16.
        header
            the frame's std_msgs/Header (its stamp: the exposure time).
        found : Detection | None
            what the detector found.
        near : tuple[float, float] | None
            the predicted pixel the detector searched around first [px].
        obs
            the frame's observation (status, pixel error).
        window : SensorWindow | None
            the part of the sensor the frame shows; the centre is drawn where it falls in it.

        """
        if not self.enabled or self.pub.get_subscription_count() == 0:
            return
        now = time.monotonic()
        if now - self._last < self.period:
            return
        self._last = now
        marks = Marks(
            centre=self.centre if window is None else window.to_image(*self.centre),
            marker=None if found is None else (found.u, found.v),
            marker_radius=10.0 if found is None else math.sqrt(found.area / math.pi) + 4.0,
            window=near,
            window_half_size=self.window_half_size,
            status=str(obs.status) if obs.status_text in ('', obs.status)
            else f'{obs.status}: {obs.status_text}',
            error_px=obs.error if obs.detected else None,
        )
        self.pub.publish(
            numpy_to_image(annotate(gray, marks), 'bgr8', header.stamp, header.frame_id)
        )
        self.published += 1
