"""
Parameters set while the nodes run (`ros2 param set`), in process.

Every settable spec of every node refuses every bad value of test_parameter_faults'
`bad_values` with a reason naming the parameter and what is allowed, and keeps its value; it
takes its default and, for a float, an integer.  Every read-only spec (the geometry, ports,
rates) refuses any set.  The changes act: the sim's target path and encoder error, the
tracker's mode, estimator and encoder offsets, and the motor node's limits, which reach the
device inside both the old and the new limits and never above its hardware maxima.

Each case records its figures (conftest.record_figure).
"""

import math
import time

from conftest import record_figure
from faultlib import InProcess
from geometry_msgs.msg import PointStamped
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from risley_core.hardware import protocol as p
from risley_ros.topics import joint_state, to_stamp
from risley_sim_node.sim_node import SimNode
from risley_tracker_node.tracker_node import TrackerNode
from sensor_msgs.msg import JointState
import test_message_faults
import test_parameter_faults
from test_parameter_faults import (
    bad_values,
    base_values,
    build,
    close,
    collect,
    element,
    int_candidates,
    is_float,
    NODES,
    same,
    SMALL_CAMERA,
)

pytestmark = pytest.mark.graph

# Their fixtures: one Context per node class, a folder of frames for the camera node, a fake
# stage controller on a pty.
context = test_parameter_faults.context
image_folder = test_parameter_faults.image_folder
device = test_message_faults.device


def set_one(node, name, value):
    """Set one parameter as `ros2 param set` does; return the SetParametersResult."""
    return node.set_parameters([Parameter(name, value=value)])[0]


def plain(value):
    return list(value) if type(value).__name__ in ('array', 'ndarray', 'list') else value


def refusal_problems(spec, value, result):
    """Return what is wrong with `result` as the refusal of `value` for `spec` ([] if fine)."""
    if result.successful:
        return [f'{spec.name} = {value!r} was taken']
    reason = result.reason
    names_the_range = spec.allowed in reason or 'out of range' in reason
    if spec.name not in reason or not names_the_range:
        return [f'{spec.name} = {value!r}: reason {reason!r} lacks the name or the range']
    return []


@pytest.mark.parametrize('name', list(NODES))
def test_every_spec_set_while_running_is_checked_or_read_only(name, context, image_folder):
    cls, specs, _ = NODES[name]
    node = build(cls, context(name), base_values(name, image_folder))
    assert not isinstance(node, str), node
    problems, bad, settable, read_only = [], 0, 0, 0
    try:
        for spec in specs:
            before = plain(node.get_parameter(spec.name).value)
            if spec.read_only:
                read_only += 1
                result = set_one(node, spec.name, before)
                if result.successful or 'read-only' not in result.reason:
                    problems.append(f'read-only {spec.name}: {result}')
                continue
            settable += 1
            for label, value in bad_values(spec):
                bad += 1
                try:
                    result = set_one(node, spec.name, value)
                except TypeError:  # rclpy cannot even express it (a mixed list)
                    continue
                problems += [f'[{label}] {x}' for x in refusal_problems(spec, value, result)]
                now = plain(node.get_parameter(spec.name).value)
                if not same(now, before):
                    problems.append(f'[{label}] {spec.name} changed to {now!r} though refused')
            valid = [before]
            if is_float(element(spec)):  # the nearest: the bounds may break a cross-check
                valid += int_candidates(spec, before)[:1]
            for value in valid:
                result = set_one(node, spec.name, value)
                now = plain(node.get_parameter(spec.name).value)
                if not result.successful:
                    problems.append(f'{spec.name} = {value!r} refused: {result.reason}')
                elif is_float(element(spec)) and not all(
                    isinstance(x, float) for x in (now if spec.is_list else [now])
                ):
                    problems.append(f'{spec.name} = {value!r} reads back as {now!r}')
            set_one(node, spec.name, before)
    finally:
        close(node)
        del node
        collect(cls)
    assert not problems, '\n'.join(problems)
    assert name == 'camera' or settable > 0
    record_figure(
        f'parameters_live_{name}', settable=settable, bad_values_refused=bad, read_only=read_only
    )


@pytest.fixture
def graph():
    g = InProcess()
    yield g
    g.close()


def test_sim_follows_a_new_target_path_and_encoder_error_set_while_running(graph):
    sim = graph.add(
        SimNode,
        **SMALL_CAMERA,
        **{'target.mode': 'waypoints', 'target.waypoints': [0.0, 0.0, 1.0, 0.0],
           'target.speed': 0.05, 'target.loop': False},
    )
    targets = graph.collect(PointStamped, '/sim/target')
    states = graph.collect(JointState, '/prisms/joint_states')
    assert graph.spin_until(lambda: len(targets) >= 15, 5.0)

    def speed(since):
        points = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.point.x)
                  for t, m in targets if t > since]
        (t0, x0), (t1, x1) = points[0], points[-1]
        return (x1 - x0) / (t1 - t0)

    before = speed(0.0)
    result = set_one(sim, 'target.speed', 0.2)
    changed = time.monotonic()
    assert result.successful, result.reason
    graph.spin_for(0.8)
    after = speed(changed + 0.1)  # the new path starts from its first point
    assert abs(before - 0.05) < 0.005 and abs(after - 0.2) < 0.02, (before, after)
    # A new encoder error: the stages stay where they are, their readings move.
    reading = states[-1][1].position[0]
    result = set_one(sim, 'errors.encoder_offset_deg', [10.0, 0.0])
    changed = time.monotonic()
    assert result.successful, result.reason
    graph.spin_for(0.3)
    moved = states[-1][1].position[0] - reading
    assert abs(moved + math.radians(10.0)) < 1e-3, moved
    # An odd waypoint list is refused naming it; the path stays.
    result = set_one(sim, 'target.waypoints', [0.1, 0.0, 0.2])
    assert not result.successful and 'even number' in result.reason
    record_figure('parameters_live_sim_path', speed_before=before, speed_after=after,
                  encoder_shift_rad=moved)


def test_tracker_takes_mode_estimator_and_offsets_set_while_running(context):
    node = build(TrackerNode, context('tracker'), dict(SMALL_CAMERA))
    assert not isinstance(node, str), node
    try:
        old_estimator = node.tracker.estimator
        assert set_one(node, 'tracker.mode', 'one_shot').successful
        assert set_one(node, 'tracker.estimator', 'line_fit').successful
        assert node.tracker.settings.mode == 'one_shot'
        assert type(node.tracker.estimator).__name__ == 'LineFitEstimator'
        assert node.tracker.estimator is not old_estimator
        # The angle history holds true angles: a new offset moves what it holds.
        t = node.get_clock().now().nanoseconds * 1e-9
        node.on_joints(joint_state(to_stamp(t), [0.5, 1.0], [0.0, 0.0]))
        assert set_one(node, 'motor.encoder_offset_deg', [2.0, -1.0]).successful
        theta1, theta2, _, _ = node.angles.at(t)
        assert theta1 == pytest.approx(0.5 + math.radians(2.0), abs=1e-12)
        assert theta2 == pytest.approx(1.0 - math.radians(1.0), abs=1e-12)
        # Settings that do not fit together are refused, naming both.
        result = set_one(node, 'detector.min_area', 70000.0)
        assert not result.successful and 'detector.max_area' in result.reason
        assert node.detector.settings.min_area == 30.0
        result = set_one(node, 'tracker.ranging', True)
        assert not result.successful and 'read-only' in result.reason
    finally:
        close(node)


def test_motor_limits_set_while_moving_reach_the_device_inside_both(device, harness):
    h = harness(
        device.link, **{'motor.max_velocity_deg': 100.0, 'motor.max_acceleration_deg': 2000.0}
    )
    amax = math.radians(2000.0)
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    # Every SETPOINT the device took, with its time and whether the device clamped it.
    streamed = []
    taken = device.device._setpoint

    def spy(sp, now):
        error = taken(sp, now)
        streamed.append((now, max(abs(sp.velocity1), abs(sp.velocity2)), error & p.ERR_CLAMPED))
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
    slow = math.radians(20.0)
    assert set_one(h.node, 'motor.max_velocity_deg', 20.0).successful
    ramp(0.6)
    raised = time.monotonic()
    assert set_one(h.node, 'motor.max_velocity_deg', 100.0).successful
    ramp(0.6)
    braking = (v - slow) / amax
    settled = [s for t, s, _ in streamed if lowered + braking + 0.05 < t < raised]
    fast_again = [s for t, s, _ in streamed if t > raised + 0.1]
    clamped = sum(c != 0 for _, _, c in streamed)
    record_figure('parameters_live_motor_limits', setpoints=len(streamed), clamped=clamped,
                  speed_while_lowered=max(settled), speed_after_raise=max(fast_again))
    assert device.device.limits.max_velocity == pytest.approx(math.radians(100.0))
    assert settled and max(settled) <= slow * (1 + 1e-9)
    assert max(fast_again) > 1.2 * slow  # the raised limit is followed
    assert clamped == 0  # never streamed above what the device was configured for


def test_motor_limits_set_while_inactive_are_the_ones_configured(device, harness):
    h = harness(device.link, autostart=False)
    assert set_one(h.node, 'motor.max_velocity_deg', 60.0).successful
    assert set_one(h.node, 'motor.max_acceleration_deg', 1000.0).successful
    assert h.node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert device.device.limits.max_velocity == pytest.approx(math.radians(60.0))
    assert device.device.limits.max_acceleration == pytest.approx(math.radians(1000.0))
    # Feed-forward of /prisms/command is clamped at the new limit.
    assert h.node._commands.max_velocity == pytest.approx(math.radians(60.0))


def test_a_change_the_node_fails_to_apply_is_logged_not_a_crash(context):
    """A bug in a node's apply must not propagate out of the parameter service."""
    import rclpy
    from risley_core.config.specs import ParamSpec
    from risley_ros.params import declare, serve_changes

    node = rclpy.create_node('apply_fails', context=context('tracker'))
    try:
        spec = ParamSpec('x.gain', 1.0, 'a gain', '', 0.0, 10.0, read_only=False)
        values = declare(node, [spec])
        failures = []

        def apply(changes):
            failures.append(changes)
            raise RuntimeError('broken')

        serve_changes(node, [spec], values, apply)
        result = set_one(node, 'x.gain', 2)
        assert result.successful and failures == [{'x.gain': 2.0}]
        assert values['x.gain'] == 2.0
    finally:
        node.destroy_node()
