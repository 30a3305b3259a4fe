"""
RoundTripClock: the device's sample times on the host's clock, from request/reply times.

Exchanges are made with a known offset and drift: the host writes a request at `sent`, the
device samples after a forward delay, the host reads the reply a return delay later (each a
wire time plus a scheduling tail, some of them a busy host's 20 ms).  The mapped sample
time is checked against the truth, bounded by the fastest round trip in the window, and the
reported uncertainty must cover the true error.
"""

import numpy as np
import pytest
from risley_core.hardware import RoundTripClock

RATE = 200.0  # [exchanges/s]: motor.rate
WIRE = 0.4e-3  # [s] a 39-byte request or a 55-byte reply at 1 Mbaud, about


def _exchanges(seconds, offset, drift_ppm, rng, start=3.0):
    sent = start + np.arange(int(seconds * RATE)) / RATE
    forward = WIRE + rng.exponential(1e-3, sent.size)
    back = WIRE + 0.15e-3 + rng.exponential(1e-3, sent.size)
    busy = rng.random(sent.size) < 0.05
    back[busy] += 0.02  # the reply read a cycle late, or the host busy
    sampled = np.maximum.accumulate(sent + forward)  # host time of the sample, in order
    device = (sampled - offset) / (1.0 + drift_ppm * 1e-6)
    return sent, device, sampled + back, sampled


@pytest.mark.parametrize('drift_ppm', [0.0, 100.0, -150.0])
def test_sample_times_are_found_within_the_fastest_round_trip(drift_ppm):
    rng = np.random.default_rng(3)
    sent, device, received, truth = _exchanges(30.0, 1234.5, drift_ppm, rng)
    clock = RoundTripClock()
    errors, bounds = [], []
    for s, d, r, t in zip(sent, device, received, truth):
        clock.add(s, d, r)
        errors.append(clock.to_host(d) - t)
        bounds.append(clock.uncertainty)
    errors, bounds = np.array(errors[400:]), np.array(bounds[400:])
    # The fastest exchanges of a window take 2 WIRE + a little: the estimate is within
    # about half of that, far inside one exchange's own spread (1 ms tails, 20 ms bursts).
    assert np.abs(errors).max() < 0.6e-3, np.abs(errors).max()
    assert np.median(np.abs(errors)) < 0.3e-3
    # the uncertainty covers the error (drift moves the truth by 1.5e-4 s over the window)
    assert np.all(np.abs(errors) <= bounds + abs(drift_ppm) * 1e-6 * clock.window + 1e-9)
    # against stamping with the request's time, as a host without the device clock does
    naive = np.abs(sent - truth)[400:]
    assert np.median(np.abs(errors)) < 0.5 * np.median(naive)


@pytest.mark.parametrize('forward_extra, return_extra', [
    (0.0, 0.0), (0.006, 0.006), (0.012, 0.012), (0.006, 0.0), (0.0, 0.006),
])
def test_the_request_delay_is_the_median_write_to_sample_time(forward_extra, return_extra):
    """
    A link that holds each request and reply longer (a slow emulator, a USB latency timer).

    Round trips cannot tell one way from the other: the estimate is the truth's median within
    the clock's uncertainty, and on a link as fast each way within 0.5 ms of it; where one
    way is slower by `d` it is off by about d / 2 (the bias docs/nodes/motor.md states).
    """
    rng = np.random.default_rng(7)
    sent, device, received, truth = _exchanges(5.0, -20.0, 100.0, rng)
    sampled = truth + forward_extra
    device = (sampled + 20.0) / (1.0 + 100e-6)
    received = received + forward_extra + return_extra
    clock = RoundTripClock()
    for s, d, r in zip(sent, device, received):
        clock.add(s, d, r)
    window = device > device[-1] - clock.window
    expected = np.median((sampled - sent)[window])
    error = clock.request_delay - expected
    assert abs(error) <= clock.uncertainty + 1e-9, (clock.request_delay, expected)
    bias = 0.5 * (return_extra - forward_extra)
    assert abs(error - bias) < 0.5e-3, (clock.request_delay, expected, bias)
    assert RoundTripClock().request_delay is None


def test_a_restarted_device_or_a_clock_jump_starts_the_window_over():
    rng = np.random.default_rng(5)
    sent, device, received, truth = _exchanges(4.0, 50.0, 0.0, rng)
    clock = RoundTripClock()
    for s, d, r in zip(sent, device, received):
        clock.add(s, d, r)
    assert clock.restarts == 0
    # powered up again: device time from 0, the host's time goes on
    later = sent[-1] + 0.005
    clock.add(later, 0.001, later + 2 * WIRE)
    assert clock.restarts == 1
    assert clock.to_host(0.001) == pytest.approx(later + WIRE, abs=WIRE + 1e-9)
    # the host's clock stepped forward by 10 s (bounds cannot intersect the window's)
    clock.add(later + 10.005, 0.006, later + 10.005 + 2 * WIRE)
    assert clock.restarts == 2
    assert clock.to_host(0.006) == pytest.approx(later + 10.005 + WIRE, abs=WIRE + 1e-9)


def test_nothing_mapped_before_the_first_exchange_and_bad_times_named():
    clock = RoundTripClock()
    assert clock.to_host(1.0) is None and clock.offset is None and clock.uncertainty is None
    with pytest.raises(ValueError, match='before its request'):
        clock.add(2.0, 1.0, 1.999)
    with pytest.raises(ValueError, match='window'):
        RoundTripClock(window=0.0)
