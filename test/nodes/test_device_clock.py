"""
The GenICam source's device clock mapping, on pairs made with a known offset, drift and delay.

Each pair is (device time, host receive time) = (t, t + offset + drift * t + delay), the
delays drawn from a transfer-like distribution (a floor plus an exponential tail, with
bursts of a busy host).  The host cannot see the floor (the shortest transfer): the mapping
is the device time plus the offset plus that floor, which the estimate must find to 100 us,
the drift to a few ppm; it starts over when the camera's clock restarts.
"""

import numpy as np
import pytest
from risley_camera_node.device_clock import DeviceClock

RATE = 100.0  # [frames/s]
FLOOR = 300e-6  # [s] the shortest transfer


def _pairs(seconds, offset_s, drift_ppm, rng, floor_s=FLOOR, tail_s=2e-3, start_s=5.0):
    device = (start_s + np.arange(int(seconds * RATE)) / RATE) * 1e9
    delay = floor_s + rng.exponential(tail_s, device.size)
    busy = rng.random(device.size) < 0.05  # a busy host: 5 % of the frames 20 ms late
    delay[busy] += 0.02
    host = device + offset_s * 1e9 + drift_ppm * 1e-6 * device + delay * 1e9
    return device.astype(np.int64), host.astype(np.int64), delay


@pytest.mark.parametrize('drift_ppm', [0.0, 40.0, -120.0])
def test_offset_and_drift_are_found_from_the_lower_envelope(drift_ppm):
    rng = np.random.default_rng(7)
    clock = DeviceClock()
    device, host, delay = _pairs(40.0, offset_s=12.5, drift_ppm=drift_ppm, rng=rng)
    for d, h in zip(device, host):
        clock.add(int(d), int(h))
    assert clock.drift_ppm == pytest.approx(drift_ppm, abs=3.0)
    # The mapped time of the last frames against the truth (host minus its delay).
    truth = host[-200:] - (delay[-200:] - FLOOR) * 1e9
    mapped = np.array([clock.to_host(int(d)) for d in device[-200:]])
    error = (mapped - truth) * 1e-9
    assert np.abs(error).max() < 100e-6, np.abs(error).max()
    # The delays it reports are the transfers: never below zero by more than the scatter.
    assert min(clock.delay(int(d), int(h)) for d, h in zip(device[-200:], host[-200:])) > -1e-4
    assert clock.resets == 0


def test_a_restarted_camera_clock_starts_the_estimate_over():
    rng = np.random.default_rng(8)
    clock = DeviceClock()
    device, host, _ = _pairs(15.0, offset_s=3.0, drift_ppm=0.0, rng=rng)
    for d, h in zip(device, host):
        clock.add(int(d), int(h))
    # The camera restarts: its clock from zero, the host's runs on.
    device2, host2, delay2 = _pairs(3.0, offset_s=3.0 + 20.0, drift_ppm=0.0, rng=rng, start_s=0)
    for d, h in zip(device2, host2):
        clock.add(int(d), int(h))
    assert clock.resets == 1
    truth = host2[-1] - (delay2[-1] - FLOOR) * 1e9
    assert abs(clock.to_host(int(device2[-1])) - truth) * 1e-9 < 100e-6
    # Before enough blocks, an offset alone: no drift from a few seconds of scatter.
    assert clock.drift_ppm == 0.0


def test_a_host_clock_stepped_back_is_a_reset_not_a_negative_delay():
    rng = np.random.default_rng(9)
    clock = DeviceClock()
    device, host, _ = _pairs(5.0, offset_s=1.0, drift_ppm=0.0, rng=rng)
    for d, h in zip(device, host):
        clock.add(int(d), int(h))
    step = int(0.5e9)  # the host's clock stepped back 0.5 s (an NTP correction)
    clock.add(int(device[-1] + 1e7), int(host[-1] + 1e7 - step))
    assert clock.resets == 1
    assert clock.offset == pytest.approx(1.0 - 0.5, abs=0.03)
