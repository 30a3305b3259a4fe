"""
The motor node's and the camera node's settable parameters: a new value set while they run.

The motor node beside a fake stage controller on a pty (faultlib.FakeDevice, through the
conftest `harness`): what the device is told (its configured limits, the SETPOINTs it takes)
and how its stages move (its own trace).  The camera node on a folder of frames: the stamps
of what it publishes against when they arrive.

Test code only; `EFFECTS` is read by test_live_parameters.py.
"""

import math
import statistics
import time

from live_rigs import stamp_of
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from risley_core.hardware import protocol as p
from sensor_msgs.msg import Image


def set_one(node, name, value):
    return node.set_parameters([Parameter(name, value=value)])[0]


def started(device, harness, **params):
    h = harness(
        device.link,
        **{'motor.max_velocity_deg': 100.0, 'motor.max_acceleration_deg': 2000.0, **params},
    )
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    return h


def motor_max_velocity(effect, device, harness):
    """
    Check a velocity limit lowered while moving, then raised.

    The device is configured with it, the stream brakes to it and follows it; raised again, the
    stream speeds up; no setpoint above what the device was configured for (none clamped),
    none above its hardware maximum (refused).
    """
    h = started(device, harness)
    amax = math.radians(2000.0)
    # Every SETPOINT the device took, with its time and whether the device clamped it.
    streamed = []
    taken = device.device._setpoint

    def spy(sp, now):
        error = taken(sp, now)
        fastest = max(abs(sp.velocity1), abs(sp.velocity2))
        streamed.append((now, fastest, error & p.ErrorFlag.CLAMPED))
        return error

    device.device._setpoint = spy
    result = set_one(h.node, 'motor.max_velocity_deg', 500.0)
    assert not result.successful and "400 deg/s, the maximum of 'fake stage 0001'" in (
        result.reason
    ), result.reason
    base = h.last().position[0]
    v = 1.5  # [rad/s], within 100 deg/s
    start = time.monotonic()

    def ramp(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            tau = time.monotonic() - start
            h.command(base + v * tau, 0.0, v, 0.0, stamp=h.node.get_clock().now())
            h.spin_for(1 / 60)

    ramp(0.6)
    lowered = time.monotonic()
    slow = math.radians(effect.value)
    assert set_one(h.node, 'motor.max_velocity_deg', effect.value).successful
    ramp(0.6)
    raised = time.monotonic()
    configured = device.device.limits.max_velocity
    assert set_one(h.node, 'motor.max_velocity_deg', 100.0).successful
    ramp(0.6)
    braking = (v - slow) / amax
    settled = [s for t, s, _ in streamed if lowered + braking + 0.05 < t < raised]
    fast_again = [s for t, s, _ in streamed if t > raised + 0.1]
    clamped = sum(c != 0 for _, _, c in streamed)
    assert math.isclose(configured, slow)  # the device was told, once the stream was slow
    assert math.isclose(device.device.limits.max_velocity, math.radians(100.0))
    assert settled and max(settled) <= slow * (1 + 1e-9)
    assert max(fast_again) > 1.2 * slow  # the raised limit is followed
    assert clamped == 0  # never streamed above what the device was configured for
    return {'setpoints': len(streamed), 'clamped': clamped,
            'speed_while_lowered': max(settled), 'speed_after_raise': max(fast_again)}


def motor_max_acceleration(effect, device, harness):
    """Set at rest: the device is configured with it, and a move then ramps at it."""
    h = started(device, harness)
    amax = math.radians(effect.value)
    assert set_one(h.node, effect.name, effect.value).successful
    assert h.spin_until(
        lambda: math.isclose(device.device.limits.max_acceleration, amax), 2.0
    ), 'CONFIGURE with the new limit did not reach the device'
    here = h.last().position
    t0 = time.monotonic()
    h.command(here[0] + 0.5, here[1])  # held (re-sent) until the end
    h.spin_for(1.2)
    trace = [(t, v) for t, _, _, v, _ in device.trace if t >= t0]
    peak = max(v for _, v in trace)
    # The stage's own speed while it speeds up: the slope of a line through it.
    ramp = [(t, v) for t, v in trace if 0.1 * peak < v < 0.9 * peak]
    ramp = ramp[:next((i for i, (a, b) in enumerate(zip(ramp, ramp[1:])) if b[1] < a[1]),
                      len(ramp))]  # until it brakes
    n = len(ramp)
    mt, mv = sum(t for t, _ in ramp) / n, sum(v for _, v in ramp) / n
    slope = sum((t - mt) * (v - mv) for t, v in ramp) / sum((t - mt) ** 2 for t, _ in ramp)
    # sampled every millisecond by the device; measured within 1 %; bound 5 %
    assert n >= 5 and abs(slope - amax) < 0.05 * amax, (n, math.degrees(slope))
    return {'ramp_deg_s2': math.degrees(slope)}


def motor_command_timeout(effect, device, harness):
    """Check a command stamped 0.5 s ago: refused under 0.25 s, followed under 1 s."""
    h = started(device, harness)
    here = h.last().position
    goal = (here[0] + 0.3, here[1])

    def send_old():
        h.command(*goal, stamp=h.node.get_clock().now() - Duration(seconds=0.5))
        h.spin_for(0.5)
        return device.device.axes[0].position

    stayed = send_old()
    assert h.rejected() == 1 and abs(stayed - here[0]) < 1e-3, (h.rejected(), stayed, here)
    assert set_one(h.node, effect.name, effect.value).successful
    moved = send_old()
    assert h.rejected() == 1 and abs(moved - goal[0]) < 0.01, (h.rejected(), moved, goal)
    return {}


def camera_stamp_offset(effect, graph, folder):
    """Check that the stamps move by the new offset against when the frames arrive."""
    from risley_camera_node.camera_node import CameraNode
    from test_parameter_faults import SMALL_CAMERA

    camera = graph.add(CameraNode, **SMALL_CAMERA, **{
        'camera.source': str(folder), 'camera.loop': True, 'camera.rate': 100.0})
    got = []
    graph.probe.create_subscription(
        Image, '/camera/image_raw', lambda m: got.append((time.time(), m)), 100
    )
    assert graph.spin_until(lambda: len(got) >= 10, 10.0)
    before = [stamp_of(m) - at for at, m in got]
    assert set_one(camera, effect.name, effect.value).successful
    since = time.time() + 0.05
    assert graph.spin_until(lambda: sum(at > since for at, _ in got) >= 10, 10.0)
    after = [stamp_of(m) - at for at, m in got if at > since]
    shift = statistics.median(after) - statistics.median(before)
    # stamp - arrival: a few ms, its spread some ms on a busy machine; bound 30 ms
    assert abs(shift - effect.value) < 0.03, shift
    return {'stamp_shift_s': shift}


def camera_roi(effect, graph, folder):
    """Check that the frames after the set are the window, their camera_info naming it."""
    from risley_camera_node.camera_node import CameraNode
    from sensor_msgs.msg import CameraInfo
    from test_parameter_faults import SMALL_CAMERA

    camera = graph.add(CameraNode, **SMALL_CAMERA, **{
        'camera.source': str(folder), 'camera.loop': True, 'camera.rate': 100.0})
    got = graph.collect(Image, '/camera/image_raw')
    infos = graph.collect(CameraInfo, '/camera/camera_info')
    assert graph.spin_until(lambda: len(got) >= 3, 10.0)
    full = (got[-1][1].width, got[-1][1].height)
    assert set_one(camera, effect.name, effect.value).successful
    count = len(got)
    x, y, w, h = effect.value
    assert graph.spin_until(lambda: any(m.width == w for _, m in got[count:]), 10.0), full
    first = next(k for k in range(count, len(got)) if got[k][1].width == w)
    assert graph.spin_until(lambda: len(got) >= first + 3 and len(infos) >= first + 3, 5.0)
    assert all((m.width, m.height) == (w, h) for _, m in got[first:])
    stamps = {stamp_of(m) for _, m in got[first:]}
    rois = {(i.roi.x_offset, i.roi.y_offset, i.roi.width, i.roi.height)
            for _, i in infos if stamp_of(i) in stamps}
    assert rois == {tuple(effect.value)}, rois
    return {'before': full, 'after': (w, h)}


# (node, parameter, new value, base overrides, observe function)
DEVICES = [
    ('motor', 'motor.max_velocity_deg', 20.0, {}, motor_max_velocity),
    ('motor', 'motor.max_acceleration_deg', 500.0, {}, motor_max_acceleration),
    ('motor', 'motor.command_timeout', 1.0, {}, motor_command_timeout),
    ('camera', 'camera.stamp_offset', 0.3, {}, camera_stamp_offset),
    ('camera', 'camera.roi', [16, 8, 32, 24], {}, camera_roi),
]
