"""Motion blur over a camera's exposure and where its stamp lies (imaging.exposure, render)."""

import math
import time

import numpy as np
import pytest
from risley_core.imaging import (
    exposure_window,
    MarkerDetector,
    MAX_SUBFRAMES,
    Renderer,
    RenderSettings,
    subframe_times,
)
from risley_core.optics import project, Solver

QUIET = RenderSettings(noise_sigma=0.0)


def aim(system, x, y):
    s = Solver(system.prisms).solve((x, y, system.target_plane_z))
    return s.theta1, s.theta2


def test_window_and_stamp_conventions():
    assert exposure_window(1.0, 0.0, 'start') == (1.0, 1.0, 1.0)
    assert exposure_window(1.0, 0.02, 'start') == pytest.approx((0.98, 1.0, 0.98))
    assert exposure_window(1.0, 0.02, 'middle') == pytest.approx((0.98, 1.0, 0.99))
    assert exposure_window(1.0, 0.02, 'end') == pytest.approx((0.98, 1.0, 1.0))
    with pytest.raises(ValueError, match='stamp_at'):
        exposure_window(1.0, 0.02, 'readout')
    assert np.mean(subframe_times(0.0, 1.0, 7)) == pytest.approx(0.5)
    assert subframe_times(2.0, 2.0, 1) == [2.0]


def test_zero_exposure_is_todays_frame_bit_for_bit(system):
    th1, th2 = aim(system, 0.1, 0.02)
    today = Renderer(system).render(th1, th2, (0.1, 0.02), marker_shift_px=(0.3, -0.2))
    blurred = Renderer(system).render_exposure(
        lambda t: (th1, th2, (0.1 + 0.2 * t, 0.02)), 0.0, 0.0, marker_shift_px=(0.3, -0.2)
    )
    assert np.array_equal(today, blurred)


@pytest.mark.parametrize('rate_deg', [0.0, 150.0])
def test_blur_is_the_average_of_instantaneous_frames(system, rate_deg):
    """The streak equals the mean of exactly traced frames, the prisms moving or not."""
    th1, th2 = aim(system, 0.1, 0.0)
    rate = math.radians(rate_deg)

    def poses(t):
        return th1 + rate * t, th2 - 0.5 * rate * t, (0.1 + 0.2 * t, 0.0)

    times = subframe_times(0.0, 0.02, 8)
    renderer = Renderer(system, QUIET)
    mean = np.mean([renderer.render(*poses(t)).astype(float) for t in times], axis=0)
    blurred = renderer.render_exposure(poses, 0.0, 0.02, n=8).astype(float)
    # The background is drawn once at the middle: compare the marker's light only.
    still = renderer.render_exposure(lambda t: (*poses(t)[:2], None), 0.0, 0.02, n=8)
    instants = np.mean([renderer.render(*poses(t)[:2], None) for t in times], axis=0)
    assert np.abs((blurred - still) - (mean - instants)).max() <= 2.0  # uint8 rounding


@pytest.mark.parametrize('stamp_at', ['start', 'middle', 'end'])
def test_moving_target_blurs_to_its_position_at_the_exposure_middle(system, stamp_at):
    v, exposure = 0.2, 0.02  # [m/s], [s]: 4 mm on the plane, about 10 px
    th1, th2 = aim(system, 0.1, 0.0)
    z = system.target_plane_z

    def poses(t):
        return th1, th2, (0.1 + v * t, 0.0)

    start, end, stamp = exposure_window(0.5, exposure, stamp_at)
    renderer = Renderer(system, QUIET)
    assert renderer.subframes(poses, start, end) > 30
    found = MarkerDetector().detect(renderer.render_exposure(poses, start, end))
    middle = project(system, (*poses(0.5 * (start + end))[2], z), th1, th2)
    at_stamp = project(system, (*poses(stamp)[2], z), th1, th2)
    assert found.u == pytest.approx(middle[0], abs=0.15)
    assert found.v == pytest.approx(middle[1], abs=0.15)
    # What a tracker taking the truth at the stamp sees: a bias of v T / 2 at 'start'.
    bias = math.hypot(found.u - at_stamp[0], found.v - at_stamp[1])
    expected = {'start': 0.5, 'middle': 0.0, 'end': 0.5}[stamp_at] * math.hypot(
        *np.subtract(
            project(system, (0.1 + v * exposure, 0.0, z), th1, th2),
            project(system, (0.1, 0.0, z), th1, th2),
        )
    )
    assert bias == pytest.approx(expected, abs=0.15)
    if stamp_at != 'middle':
        assert bias > 4.0  # px: far above the detector's 0.1 px


def test_prism_motion_blurs_a_static_target_to_the_middle_angles(system):
    th1, th2 = aim(system, 0.1, 0.03)
    rate = math.radians(100.0)  # [rad/s] both prisms, over 20 ms

    def poses(t):
        return th1 + rate * t, th2 + rate * t, (0.1, 0.03)

    renderer = Renderer(system, QUIET)
    image = renderer.render_exposure(poses, -0.01, 0.01)
    found = MarkerDetector().detect(image)
    middle = project(system, (0.1, 0.03, system.target_plane_z), th1, th2)
    still = project(system, (0.1, 0.03, system.target_plane_z), *poses(-0.01)[:2])
    assert math.hypot(still[0] - middle[0], still[1] - middle[1]) > 2.0  # it does move
    assert found.u == pytest.approx(middle[0], abs=0.15)
    assert found.v == pytest.approx(middle[1], abs=0.15)


def test_subframes_are_capped(system):
    th1, th2 = aim(system, 0.1, 0.0)
    renderer = Renderer(system, QUIET)
    n = renderer.subframes(lambda t: (th1, th2, (0.1 + 2.0 * t, 0.0)), 0.0, 0.03)
    assert n == MAX_SUBFRAMES


def test_render_cost_per_frame(system):
    """Print what a blurred 1360 x 1024 frame costs (not a pass/fail figure but the cap)."""
    th1, th2 = aim(system, 0.1, 0.0)
    renderer = Renderer(system)
    costs = {}
    for exposure in (0.0, 0.005, 0.01, 0.02, 0.033):
        def poses(t):
            return th1, th2, (0.1 + 0.2 * t, 0.0)
        n = renderer.subframes(poses, 0.0, exposure)
        times = []
        for _ in range(5):
            start = time.perf_counter()
            renderer.render_exposure(poses, 0.0, exposure)
            times.append(time.perf_counter() - start)
        costs[exposure] = (n, 1e3 * float(np.median(times)))
    print('render cost at 200 mm/s [exposure s: (sub-frames, ms)]', costs)
    assert costs[0.0][0] == 1
