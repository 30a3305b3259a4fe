"""
Camera images of the target plane seen through the prism pair (the simulator).

Each pixel looks along its inverse-traced ray (`trace.locate_batch`) to the plane at
D2.  Two levels of exactness:

* the marker (a white disc of diameter `marker_diameter` on the plane) is shaded from
  an exact per-pixel trace of every pixel in a box around its projection, with
  analytic edge coverage (anti-aliasing over one pixel footprint);
* the textured dark background is looked up through plane coordinates traced exactly
  on a coarse grid (every `grid_step` px) and bilinearly interpolated, at a quarter of
  the resolution and scaled up; its error is irrelevant to tracking and stated by
  `interpolation_error`.

Sensor noise is Gaussian, `noise_sigma` digital numbers.  Lens distortion and pose are the
true camera's (`Camera.distortion_model`, `CameraPose`): every pixel's ray is that of
`camera_ray`, which undistorts the pixel first and places it as the camera is posed, and
the marker's centre pixel comes from `project`, which does the same and distorts; the rays
of the coarse grid are computed once, not per frame.  `render` is an instantaneous
exposure; `render_exposure` integrates the marker over an exposure window (motion blur,
see `imaging.exposure`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
from risley_core.imaging.exposure import subframe_times
from risley_core.imaging.window import SensorWindow
from risley_core.optics.geometry import System
from risley_core.optics.trace import camera_ray, locate_batch, project, trace_batch

__all__ = ['RenderSettings', 'Renderer', 'SUBFRAME_STEP_PX', 'MAX_SUBFRAMES']

_BACKGROUND_SCALE = 4  # the background is drawn at 1/4 resolution
# Motion blur: the marker's image moves at most this far between two sub-frames (its edge
# coverage is anti-aliased over one pixel, so a quarter pixel gives a smooth streak) ...
SUBFRAME_STEP_PX = 0.25
MAX_SUBFRAMES = 64  # ... and a frame has at most this many (a 16 px streak at full smoothness)
# The marker's box is traced exactly once per degree of prism rotation over the exposure.
_KEY_STEP = math.radians(1.0)


@dataclass(frozen=True)
class RenderSettings:
    """What `Renderer` draws: the marker, the background texture, the sensor noise."""

    marker_diameter: float = 0.02  # [m]
    marker_level: float = 230.0  # [DN]
    background_level: float = 35.0  # mean [DN]
    background_contrast: float = 20.0  # texture peak-to-peak-ish [DN]
    texture_scale: float = 0.01  # feature size of the texture on the plane [m]
    noise_sigma: float = 2.0  # [DN]
    grid_step: int = 16  # [px] of the coarse background trace
    seed: int = 0


class Renderer:
    """
    Renders mono8 frames of `system` (the true one: model errors go in here).

    Parameters
    ----------
    system : System
        the true bench the frames are seen through.
    settings : RenderSettings | None
        what to draw; None: `RenderSettings()`.
    window : SensorWindow | None
        the part of the sensor the frames show (a region of interest, binned): only it is
        traced and drawn, at a cost in proportion to its area; None: the whole sensor.

    Raises
    ------
    ValueError
        `settings.grid_step` < 1 px, or a window that does not fit the sensor.

    """

    def __init__(
        self,
        system: System,
        settings: RenderSettings | None = None,
        window: SensorWindow | None = None,
    ):
        self.system = system
        self.settings = settings or RenderSettings()
        cam = system.camera
        s = self.settings
        if s.grid_step < 1:
            raise ValueError(f'grid_step = {s.grid_step} must be >= 1 px')
        window = window or SensorWindow.full((cam.width, cam.height))
        problem = window.problem((cam.width, cam.height))
        if problem is not None:
            raise ValueError(f'render window: {problem}')
        self.window = window
        # The window's sensor pixels, unbinned: (u, v) in them is sensor (x0 + u, y0 + v).
        self.x0, self.y0 = window.x, window.y
        self.width, self.height = window.width, window.height
        # Coarse grid reaching past the last pixel, so pixel u sits at index u / step.
        self._gu = self.x0 + np.arange(0, self.width + s.grid_step, s.grid_step, dtype=float)
        self._gv = self.y0 + np.arange(0, self.height + s.grid_step, s.grid_step, dtype=float)
        # The coarse grid's camera rays (A0, M1) do not change from frame to frame.
        self._grid_rays = camera_ray(system, *np.meshgrid(self._gu, self._gv))
        # The background is drawn at a quarter of the resolution and scaled up: it only
        # has to look like a textured scene.  Pixel u of the small image is at 4u + 1.5.
        b = _BACKGROUND_SCALE
        self._bg_size = (-(-self.width // b), -(-self.height // b))
        uu, vv = np.meshgrid(
            b * np.arange(self._bg_size[0], dtype=np.float32) + 0.5 * (b - 1),
            b * np.arange(self._bg_size[1], dtype=np.float32) + 0.5 * (b - 1),
        )
        self._maps = cv2.convertMaps(uu / s.grid_step, vv / s.grid_step, cv2.CV_16SC2)
        self._rng = np.random.default_rng(s.seed)
        # A bank of noise larger than the frame; each frame takes a random window.
        self._noise_bank = self._rng.normal(
            0.0, s.noise_sigma, (self.height + 97, self.width + 89)
        ).astype(np.float32)
        self._make_texture()
        # Footprint of one pixel on the plane, for the marker's edge coverage.
        self._footprint = system.target_distance * cam.pixel_size / cam.focal_length

    def _make_texture(self) -> None:
        s, d2 = self.settings, self.system.target_distance
        cam = self.system.camera
        half_fov = math.atan(
            0.5 * math.hypot(cam.width, cam.height) * cam.pixel_size / cam.focal_length
        )
        self._tex_half = (d2 + self.system.prisms.plane_separation) * math.tan(
            half_fov + 0.25
        ) + 0.05
        texel = s.texture_scale / 4.0
        n = int(min(4096, math.ceil(2 * self._tex_half / texel)))
        self._texel = 2 * self._tex_half / n
        rng = np.random.default_rng(s.seed + 1)
        noise = rng.normal(0.0, 1.0, (n, n)).astype(np.float32)
        sigma = max(1.0, s.texture_scale / self._texel / 2.0)
        tex = np.asarray(cv2.GaussianBlur(noise, (0, 0), sigma), dtype=np.float32)
        gain = s.background_contrast / (4.0 * float(tex.std()) + 1e-12)
        self._texture = (tex * gain + s.background_level).astype(np.float32)

    def _coarse(self, theta1: float, theta2: float):
        a0, m1 = self._grid_rays
        system = self.system
        hits = trace_batch(
            system.prisms, theta1, theta2, system.target_distance, a0, m1[..., :2]
        ).target_point
        return hits[..., 0].astype(np.float32), hits[..., 1].astype(np.float32)

    def background_coordinates(self, theta1: float, theta2: float):
        """
        Return plane (x, y) [m] at the quarter-resolution background pixels.

        Interpolated from the coarse exact trace: two float32 arrays.
        """
        gx, gy = self._coarse(theta1, theta2)
        x = cv2.remap(gx, self._maps[0], self._maps[1], cv2.INTER_LINEAR)
        y = cv2.remap(gy, self._maps[0], self._maps[1], cv2.INTER_LINEAR)
        return x, y

    def interpolation_error(self, theta1: float, theta2: float, samples: int = 2000) -> float:
        """
        Return the largest error of the interpolated background coordinates at random pixels.

        Against the exact trace, in pixel footprints (i.e. in pixels).
        """
        gx, gy = self._coarse(theta1, theta2)
        u = self._rng.uniform(0, self.width - 1, samples).astype(np.float32)
        v = self._rng.uniform(0, self.height - 1, samples).astype(np.float32)
        mu, mv = (u / self.settings.grid_step)[None, :], (v / self.settings.grid_step)[None, :]
        x = cv2.remap(gx, mu, mv, cv2.INTER_LINEAR)[0]
        y = cv2.remap(gy, mu, mv, cv2.INTER_LINEAR)[0]
        exact = locate_batch(
            self.system, u.astype(float) + self.x0, v.astype(float) + self.y0, theta1, theta2
        ).target_point
        err = np.hypot(x - exact[:, 0], y - exact[:, 1])
        return float(err.max() / self._footprint)

    def render(
        self, theta1: float, theta2: float, marker_xy, marker_shift_px=(0.0, 0.0)
    ) -> np.ndarray:
        """
        Render a mono8 frame with prism angles theta1, theta2 [rad].

        The marker is centred at `marker_xy` [m] on the plane (None: no marker).
        `marker_shift_px` moves the marker by that many pixels' footprint (detection-noise
        injection).

        Returns
        -------
        np.ndarray
            A uint8 array of the window's image size (the sensor's, without a window).

        """
        frame = self._background(theta1, theta2)
        if marker_xy is not None:
            mx = float(marker_xy[0]) + marker_shift_px[0] * self._footprint
            my = float(marker_xy[1]) + marker_shift_px[1] * self._footprint
            self._draw_marker(frame, theta1, theta2, mx, my)
        return self._finish(frame)

    def _background(self, theta1: float, theta2: float) -> np.ndarray:
        x, y = self.background_coordinates(theta1, theta2)
        x += self._tex_half
        x /= self._texel
        y += self._tex_half
        y /= self._texel
        half = cv2.remap(self._texture, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        b = _BACKGROUND_SCALE
        frame = np.asarray(
            cv2.resize(
                half, (b * self._bg_size[0], b * self._bg_size[1]), interpolation=cv2.INTER_LINEAR
            ),
            dtype=np.float32,
        )
        return frame[: self.height, : self.width]

    def _finish(self, frame: np.ndarray) -> np.ndarray:
        """Bin (block means), add the sensor noise, clip and convert to mono8."""
        s = self.settings
        bx, by = self.window.binning_x, self.window.binning_y
        if (bx, by) != (1, 1):
            w, h = self.window.image_size
            frame = frame.reshape(h, by, w, bx).mean(axis=(1, 3), dtype=np.float32)
        height, width = frame.shape
        if s.noise_sigma > 0:
            i = int(self._rng.integers(0, self._noise_bank.shape[0] - height + 1))
            j = int(self._rng.integers(0, self._noise_bank.shape[1] - width + 1))
            frame += self._noise_bank[i:i + height, j:j + width]
        np.clip(frame, 0, 255, out=frame)
        return frame.astype(np.uint8)

    def _draw_marker(self, frame, theta1, theta2, mx, my) -> None:
        drawn = self._marker_coverage(theta1, theta2, mx, my)
        if drawn is None:
            return
        (va, vb, ua, ub), coverage = drawn
        box = frame[va:vb, ua:ub]
        box += (coverage * (self.settings.marker_level - box)).astype(np.float32)

    def _marker_centre(self, theta1, theta2, mx, my):
        return project(self.system, (mx, my, self.system.target_plane_z), theta1, theta2)

    def _marker_coverage(self, theta1, theta2, mx, my):
        """Return ((va, vb, ua, ub), coverage) of the marker's box in the frame, or None."""
        s = self.settings
        centre = self._marker_centre(theta1, theta2, mx, my)
        if centre is None:
            return None
        radius_px = 0.5 * s.marker_diameter / self._footprint
        half = int(math.ceil(1.3 * radius_px + 3))
        u0, v0 = int(round(centre[0])) - self.x0, int(round(centre[1])) - self.y0
        ua, ub = max(0, u0 - half), min(self.width, u0 + half + 1)
        va, vb = max(0, v0 - half), min(self.height, v0 + half + 1)
        if ua >= ub or va >= vb:
            return None
        uu, vv = self._sensor_grid(ua, ub, va, vb)
        hits = locate_batch(self.system, uu, vv, theta1, theta2).target_point
        dist = np.hypot(hits[..., 0] - mx, hits[..., 1] - my)
        coverage = np.clip(0.5 + (0.5 * s.marker_diameter - dist) / self._footprint, 0.0, 1.0)
        return (va, vb, ua, ub), coverage

    def _sensor_grid(self, ua, ub, va, vb):
        """Return the sensor coordinates of the window's pixels [ua, ub) x [va, vb)."""
        return np.meshgrid(
            np.arange(ua, ub, dtype=float) + self.x0, np.arange(va, vb, dtype=float) + self.y0
        )

    def _streak_box(self, marks):
        """Return (va, vb, ua, ub) around the marker's images at the first, middle, last mark."""
        if not marks:
            return None
        centres = [self._marker_centre(*m) for m in (marks[0], marks[len(marks) // 2], marks[-1])]
        centres = [c for c in centres if c is not None]
        if not centres:
            return None
        radius_px = 0.5 * self.settings.marker_diameter / self._footprint
        half = int(math.ceil(1.3 * radius_px + 3))
        u0, u1 = (int(round(f([c[0] for c in centres]))) - self.x0 for f in (min, max))
        v0, v1 = (int(round(f([c[1] for c in centres]))) - self.y0 for f in (min, max))
        ua, ub = max(0, u0 - half), min(self.width, u1 + half + 1)
        va, vb = max(0, v0 - half), min(self.height, v1 + half + 1)
        if ua >= ub or va >= vb:
            return None
        return va, vb, ua, ub

    def _key_traces(self, box, times, samples):
        """
        Return k -> plane (x, y) [m] of the box's pixels at sub-frame k.

        Traced exactly at key instants (one when the prisms stand still, else one per
        `_KEY_STEP` of prism rotation and at least the first and last sub-frame) and linearly
        interpolated in time between them: the pixel-to-plane map is smooth in the angles
        (the interpolation's error is far below a pixel, `test_exposure.py`).
        """
        va, vb, ua, ub = box
        uu, vv = self._sensor_grid(ua, ub, va, vb)
        turn = max(
            abs(samples[-1][0] - samples[0][0]), abs(samples[-1][1] - samples[0][1])
        )
        m = 1 if turn == 0.0 else min(len(times), max(2, math.ceil(turn / _KEY_STEP) + 1))
        keys = np.linspace(0, len(times) - 1, m).round().astype(int) if m > 1 else [0]
        traced = {}
        for k in keys:
            th1, th2, _ = samples[k]
            hit = locate_batch(self.system, uu, vv, th1, th2).target_point
            traced[int(k)] = (hit[..., 0], hit[..., 1])
        order = sorted(traced)

        def hits(k):
            if k in traced:
                return traced[k]
            j = max(i for i in order if i < k)
            nxt = min(i for i in order if i > k)
            w = (times[k] - times[j]) / (times[nxt] - times[j])
            (x0, y0), (x1, y1) = traced[j], traced[nxt]
            return x0 + w * (x1 - x0), y0 + w * (y1 - y0)

        if m == 1:
            return lambda k: traced[0]
        return hits

    def subframes(self, poses, start: float, end: float) -> int:
        """
        Return how many sub-frames integrate the exposure [start, end] [s] smoothly.

        Enough that the marker's image moves at most `SUBFRAME_STEP_PX` between two, from
        its image at the start, middle and end of the window (`poses(t)` as in
        `render_exposure`); at most `MAX_SUBFRAMES`; 1 for a window of no length.
        """
        if end <= start:
            return 1
        centres = []
        for t in (start, 0.5 * (start + end), end):
            theta1, theta2, xy = poses(t)
            if xy is not None:
                centres.append(self._marker_centre(theta1, theta2, float(xy[0]), float(xy[1])))
        centres = [c for c in centres if c is not None]
        path = sum(
            math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(centres, centres[1:])
        )
        return int(min(MAX_SUBFRAMES, max(1, math.ceil(path / SUBFRAME_STEP_PX))))

    def render_exposure(
        self, poses, start: float, end: float, marker_shift_px=(0.0, 0.0), n: int | None = None
    ) -> np.ndarray:
        """
        Render a mono8 frame exposed over [start, end] [s]: the marker motion-blurred.

        `poses(t)` gives (theta1 [rad], theta2 [rad], marker_xy [m] or None) at time t.
        The marker's light is averaged over `n` sub-frames at the middles of equal slices
        of the window (`exposure.subframe_times`), each traced exactly at its own prism
        angles and marker position, so both the target's and the prisms' motion blur it.
        The background, which carries nothing the tracker measures, is drawn once at the
        window's middle, unblurred.  With n = 1 (a window of no length, or a marker whose
        image stands still) this is `render` at the middle of the window, bit for bit.

        Parameters
        ----------
        poses : callable
            t -> (theta1, theta2, marker_xy).
        start, end : float
            the exposure window [s].
        marker_shift_px : tuple[float, float]
            as in `render`, the same for every sub-frame.
        n : int | None
            sub-frames; None: `subframes(poses, start, end)`.

        Returns
        -------
        np.ndarray
            A (height, width) uint8 array.

        """
        n = self.subframes(poses, start, end) if n is None else n
        times = subframe_times(start, end, n)
        if n == 1:
            th1, th2, xy = poses(times[0])
            return self.render(th1, th2, xy, marker_shift_px=marker_shift_px)
        theta1, theta2, _ = poses(0.5 * (start + end))
        frame = self._background(theta1, theta2)
        samples = [poses(t) for t in times]
        shift = (marker_shift_px[0] * self._footprint, marker_shift_px[1] * self._footprint)
        marks = [
            (th1, th2, float(xy[0]) + shift[0], float(xy[1]) + shift[1])
            for th1, th2, xy in samples
            if xy is not None
        ]
        box = self._streak_box(marks)
        if box is not None:
            va, vb, ua, ub = box
            hits = self._key_traces(box, times, samples)
            total = np.zeros((vb - va, ub - ua))
            for k, (_, _, xy) in enumerate(samples):
                if xy is None:
                    continue
                x, y = hits(k)
                mx, my = float(xy[0]) + shift[0], float(xy[1]) + shift[1]
                dist = np.hypot(x - mx, y - my)
                total += np.clip(
                    0.5 + (0.5 * self.settings.marker_diameter - dist) / self._footprint, 0.0, 1.0
                )
            total /= n  # the time average: sub-frames where the marker is not seen add 0
            region = frame[va:vb, ua:ub]
            region += (total * (self.settings.marker_level - region)).astype(np.float32)
        return self._finish(frame)
