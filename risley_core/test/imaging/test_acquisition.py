"""The acquisition policy: the whole sensor to acquire, a central window to track."""

import pytest
from risley_core.imaging import (
    AcquisitionPolicy,
    AcquisitionSettings,
    central_window,
    SensorWindow,
)

SENSOR = (1360, 1024)
CENTRE = (679.5, 511.5)


def test_the_window_is_centred_on_the_principal_point_aligned_and_on_the_sensor():
    w = central_window((256, 256), 16, SENSOR, CENTRE)
    assert w == SensorWindow(544, 384, 256, 256)
    u0, v0, u1, v1 = w.bounds
    assert ((u0 + u1) / 2, (v0 + v1) / 2) == pytest.approx(CENTRE, abs=8)
    assert all(v % 16 == 0 for v in (w.x, w.y, w.width, w.height))
    # rounded to the increments, clipped to the sensor, near an edge too
    assert central_window((250, 100), 16, SENSOR, CENTRE).width == 256
    assert central_window((5000, 5000), 16, SENSOR, CENTRE) == SensorWindow(0, 0, 1360, 1024)
    edge = central_window((256, 256), 16, SENSOR, (10.0, 1000.0))
    assert (edge.x, edge.y + edge.height) == (0, 1024) and edge.problem(SENSOR) is None


def frames(policy, rows, start=0.0, period=0.005):
    """Feed (window, pixel) rows; return the requests, one per row (None: none)."""
    return [policy.update(start + k * period, window, pixel) for k, (window, pixel) in
            enumerate(rows)]


def test_it_asks_for_the_window_once_the_marker_is_held_and_waits_for_it():
    policy = AcquisitionPolicy(AcquisitionSettings(hold_frames=5), SENSOR, CENTRE)
    full, roi = policy.full, policy.roi
    far, near = (100.0, 100.0), (685.0, 515.0)
    # not held: nothing asked (the camera stays as it was set)
    assert frames(policy, [(full, far)] * 10 + [(full, None)] * 3) == [None] * 13
    # held in five frames in a row: the window, asked once
    got = frames(policy, [(full, near)] * 8, start=1.0)
    assert got == [None] * 4 + [roi] + [None] * 3
    assert policy.switches == 1 and policy.tracking_window
    # the frames show it: tracking in it, no more requests
    assert frames(policy, [(roi, near)] * 20, start=1.1) == [None] * 20


def test_it_goes_back_to_the_whole_sensor_when_the_marker_is_lost_or_leaving():
    s = AcquisitionSettings(lost_frames=2, edge_margin=24.0)
    for leaving in (False, True):
        policy = AcquisitionPolicy(s, SENSOR, CENTRE)
        full, roi = policy.full, policy.roi
        frames(policy, [(full, CENTRE)] * s.hold_frames)
        assert policy.requested == roi
        u0, v0, u1, v1 = roi.bounds
        if leaving:  # detected, 20 px from the right-hand edge: about to leave
            got = frames(policy, [(roi, CENTRE), (roi, (u1 - 20.0, CENTRE[1]))], start=1.0)
            assert got == [None, full]
        else:  # lost in two frames in a row
            got = frames(policy, [(roi, CENTRE), (roi, None), (roi, None)], start=1.0)
            assert got == [None, None, full]
        # on the way back: frames still in the window with the marker at the centre ask
        # nothing new; the whole sensor again needs hold_frames held frames
        assert frames(policy, [(roi, CENTRE)] * 3, start=1.1) == [None] * 3
        got = frames(policy, [(full, CENTRE)] * s.hold_frames, start=1.2)
        assert got == [None] * (s.hold_frames - 1) + [roi]
        assert policy.switches == 3


def test_a_request_the_frames_do_not_show_is_made_again_after_the_timeout():
    s = AcquisitionSettings(hold_frames=1, switch_timeout=0.5)
    policy = AcquisitionPolicy(s, SENSOR, CENTRE)
    full, roi = policy.full, policy.roi
    assert policy.update(0.0, full, CENTRE) == roi
    policy.refused()
    assert [policy.update(t, full, CENTRE) for t in (0.1, 0.3, 0.5)] == [None] * 3
    assert policy.update(0.6, full, CENTRE) == roi  # 0.6 s on: asked again
    assert policy.update(0.7, full, CENTRE) is None
    assert (policy.switches, policy.retries, policy.refusals) == (1, 1, 1)
    # lost while the switch is on the way: the whole sensor after all
    assert [policy.update(t, full, None) for t in (0.8, 0.9)] == [None, full]
