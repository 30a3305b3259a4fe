"""The drive train of a stage: encoder errors and backlash (risley_core.control.drive)."""

import math

import numpy as np
import pytest
from risley_core.control import advance, Axis, AxisLimits, Backlash, Encoder, quantize

LIMITS = AxisLimits(math.radians(150.0), math.radians(3000.0))


def test_encoder_without_errors_reads_as_before_bit_for_bit():
    rng = np.random.default_rng(3)
    for angle, offset in rng.uniform(-7.0, 7.0, (200, 2)):
        enc = Encoder(65536, offset)
        assert enc.read(angle) == quantize(angle - offset, 65536)
        assert enc.servo_target(angle, 0.3) == angle + offset
        assert enc.motor_angle(angle) == angle + offset


def test_periodic_error_is_once_per_turn_with_its_amplitude_and_phase():
    a, phase = math.radians(0.01), math.radians(30.0)
    enc = Encoder(2**31 - 1, 0.0, a, phase)  # fine counts: the periodic error alone
    motors = np.linspace(0.0, 2.0 * math.pi, 721)
    err = np.array([enc.read(m) - m for m in motors])
    assert err.max() == pytest.approx(a, rel=1e-3)
    assert err.min() == pytest.approx(-a, rel=1e-3)
    # Zero crossing rising where motor + phase = 0 (mod 2 pi), i.e. at 330 deg.
    assert enc.read(math.radians(330.0)) - math.radians(330.0) == pytest.approx(0.0, abs=1e-8)
    assert err[90] == pytest.approx(a * math.sin(math.radians(45.0) + phase), abs=1e-8)


def test_motor_angle_inverts_the_reading():
    enc = Encoder(65536, math.radians(0.05), math.radians(0.02), 1.0)
    for motor in np.linspace(-4.0, 4.0, 50):
        reading = motor - enc.offset + enc.periodic(motor)
        assert enc.motor_angle(reading) == pytest.approx(motor, abs=1e-12)


def test_servo_on_the_reading_leaves_the_prism_off_by_the_periodic_error():
    enc = Encoder(2**31 - 1, 0.0, math.radians(0.02), 0.4)
    axis = Axis(LIMITS, 0.0)
    command = 1.0  # [rad] of reading
    for _ in range(2000):  # 2 s: settled
        axis.step(1e-3, enc.servo_target(command, axis.position))
    assert enc.read(axis.position) == pytest.approx(command, abs=1e-8)
    assert axis.position - command == pytest.approx(-enc.periodic(axis.position), abs=1e-8)


def test_backlash_holds_inside_the_play_and_drags_half_of_it_behind():
    b = Backlash(0.01, 0.0)
    assert b.update(0.004) == 0.0  # inside the play: the prism stays
    assert b.update(0.02) == pytest.approx(0.015)  # dragged, half the play behind
    assert b.update(0.03) == pytest.approx(0.025)
    # Reversal: the motor crosses the whole play before the prism moves back.
    assert b.update(0.025) == pytest.approx(0.025)
    assert b.update(0.021) == pytest.approx(0.025)
    assert b.update(0.019) == pytest.approx(0.024)
    assert b.update(0.0) == pytest.approx(0.005)
    # Hold: a motor standing still leaves the prism where it is.
    for _ in range(5):
        assert b.update(0.0) == pytest.approx(0.005)


def test_backlash_of_zero_is_the_motor_exactly():
    b = Backlash(0.0, 0.2)
    rng = np.random.default_rng(5)
    for motor in rng.uniform(-3.0, 3.0, 300):
        assert b.update(motor) == motor


def test_backlash_under_a_sine_motion_lags_by_half_the_play():
    width = math.radians(0.05)
    b = Backlash(width, 0.0)
    t = np.linspace(0.0, 2.0, 4001)
    motor = 0.2 * np.sin(2.0 * math.pi * t)
    prism = np.array([b.update(m) for m in motor])
    assert np.abs(prism - motor).max() == pytest.approx(0.5 * width, rel=1e-3)
    assert np.abs(prism - motor).max() <= 0.5 * width + 1e-15


def test_backlash_rejects_a_negative_width():
    with pytest.raises(ValueError, match='width'):
        Backlash(-1e-3)


def test_advance_calls_after_at_the_end_of_each_substep():
    axes = [Axis(LIMITS, 0.0), Axis(LIMITS, 0.0)]
    seen = []
    advance(axes, 1.0, 0.005, 1e-3, lambda t: [(0.1, 0.0), (0.1, 0.0)],
            after=lambda t: seen.append((t, axes[0].position)))
    assert [t for t, _ in seen] == pytest.approx([1.001, 1.002, 1.003, 1.004, 1.005])
    assert seen[-1][1] == axes[0].position > 0.0


# -- the in-process loop (risley_core.simulation.loop) with these errors ---------------------
def loop_rmse(system, **errors):
    from dataclasses import replace

    from risley_core.control import paper_dynamic_path, TargetPath, TrackerSettings
    from risley_core.optics import Solver
    from risley_core.simulation import LoopSettings, simulate

    path = TargetPath('waypoints', paper_dynamic_path(), speed=0.2, loop=False, acceleration=0.5)
    x, y, _ = path.at(0.0)
    s = Solver(system.prisms).solve((x, y, system.target_plane_z))
    settings = replace(LoopSettings(duration=2.0, start_angles=(s.theta1, s.theta2)), **errors)
    records = simulate(system, system, path, settings, TrackerSettings())
    err = np.array([r.error_px for r in records if r.stamp > 0.5])
    return float(np.sqrt(np.nanmean(err**2)))


@pytest.mark.slow
def test_loop_stamp_at_exposure_start_costs_far_more_than_the_blur(system):
    perfect = loop_rmse(system)
    middle = loop_rmse(system, exposure_time=0.02, stamp_at='middle')
    start = loop_rmse(system, exposure_time=0.02, stamp_at='start')
    # Stamped at the middle the blur costs little; at the start the tracker reads the prism
    # angles 10 ms before the instant the image shows, and the loop rings.
    assert middle < perfect + 1.5
    assert start > 3.0 * middle


@pytest.mark.slow
def test_loop_backlash_reaches_the_pointing_and_image_feedback_cancels_periodic_error(system):
    perfect = loop_rmse(system)
    assert loop_rmse(system, backlash=(math.radians(0.3), math.radians(0.3))) > perfect + 0.3
    # The tracker locates the target with the readings and the servo drives the readings: a
    # slowly varying encoder error enters both and cancels (as a constant offset does); what
    # is left comes from its change between exposure and command, A * dtheta.
    periodic = loop_rmse(system, encoder_periodic=(math.radians(0.2), math.radians(0.2)))
    assert periodic != perfect
    assert periodic == pytest.approx(perfect, abs=0.3)
