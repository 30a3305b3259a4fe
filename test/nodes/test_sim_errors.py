"""The sim node's stage and exposure error modes reach its physics (in process)."""

import math
import time

from geometry_msgs.msg import PointStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from risley_msgs.msg import PrismCommand
from risley_ros.topics import read_joint_state, stamp_seconds, to_stamp
from risley_sim_node.sim_node import SimNode
from sensor_msgs.msg import Image, JointState

pytestmark = pytest.mark.graph

COUNT = 2.0 * math.pi / 65536  # [rad] one encoder count


def spin_until(executor, condition, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        if condition():
            return True
    return False


def graph(context, **overrides):
    sim = SimNode(
        context=context,
        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
    )
    helper = rclpy.create_node('helper', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(sim)
    executor.add_node(helper)
    return sim, helper, executor


def close(executor, *nodes):
    executor.shutdown()
    for node in nodes:
        node.destroy_node()


def test_encoder_periodic_error_shows_in_joint_states_against_the_true_angles(context):
    amplitude, phase, offset = (0.5, 0.3), (30.0, -60.0), (0.05, -0.04)  # [deg]
    sim, helper, executor = graph(
        context,
        **{
            'motor.initial_angles_deg': [40.0, 100.0],
            'errors.encoder_offset_deg': list(offset),
            'errors.encoder_periodic_deg': list(amplitude),
            'errors.encoder_periodic_phase_deg': list(phase),
        },
    )
    states = []
    helper.create_subscription(JointState, '/prisms/joint_states', states.append, 10)
    try:
        assert spin_until(executor, lambda: len(states) >= 3)
        reading = read_joint_state(states[-1])[:2]
        for i in range(2):
            true = sim.prisms[i].position
            assert true == pytest.approx(math.radians((40.0, 100.0)[i]), abs=1e-12)
            expected = true - math.radians(offset[i]) + math.radians(amplitude[i]) * math.sin(
                true + math.radians(phase[i])
            )
            assert reading[i] == pytest.approx(expected, abs=COUNT)
            assert abs(reading[i] - (true - math.radians(offset[i]))) > 20 * COUNT
        # Set while running: the error goes, the reading is the offset's alone.
        sim.set_parameters([Parameter('errors.encoder_periodic_deg', value=[0.0, 0.0])])
        n = len(states)
        assert spin_until(executor, lambda: len(states) > n + 2)
        reading = read_joint_state(states[-1])[:2]
        for i in range(2):
            plain = sim.prisms[i].position - math.radians(offset[i])
            assert reading[i] == pytest.approx(plain, abs=COUNT)
    finally:
        close(executor, sim, helper)


def test_backlash_leaves_the_prism_half_the_play_behind_the_motor_it_reads(context):
    play = 0.4  # [deg]
    sim, helper, executor = graph(context, **{'errors.backlash_deg': [play, 0.0]})
    states = []
    helper.create_subscription(JointState, '/prisms/joint_states', states.append, 10)
    pub = helper.create_publisher(PrismCommand, '/prisms/command', 1)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0 and states)
        target = 0.2  # [rad], from rest at 0

        def command():
            cmd = PrismCommand()
            cmd.header.stamp = to_stamp(sim.now())
            cmd.prism1_angle, cmd.prism2_angle = target, target
            pub.publish(cmd)
            return False

        lags = []
        deadline = time.monotonic() + 2.0  # the stages reach it in about 0.2 s
        while time.monotonic() < deadline:
            command()
            spin_until(executor, lambda: False, 0.02)
            lags.append(sim.axes[0].position - sim.prisms[0].position)
        reading = read_joint_state(states[-1])[:2]
        assert reading[0] == pytest.approx(target, abs=2 * COUNT)  # the servo reads the motor
        assert reading[1] == pytest.approx(target, abs=2 * COUNT)
        half = 0.5 * math.radians(play)
        assert max(lags) == pytest.approx(half, rel=1e-9)  # dragged half the play behind
        # Settled after the servo's overshoot: the prism stays where the play left it.
        assert 0.0 <= lags[-1] <= half + 1e-12
        assert lags[-1] == pytest.approx(lags[-2], abs=1e-9)
        assert sim.axes[1].position == sim.prisms[1].position  # no play on stage 2
    finally:
        close(executor, sim, helper)


def test_blurred_frames_and_truth_share_the_stamp_at_the_exposure_start(context):
    exposure = 0.02
    sim, helper, executor = graph(
        context,
        **{
            'sim.exposure_time': exposure,
            'sim.stamp_at': 'start',
            'sim.noise_sigma': 0.0,
            'target.speed': 0.2,
        },
    )
    images, truths, published = [], [], []

    def on_image(msg):
        images.append(msg)
        published.append(sim.now())

    helper.create_subscription(Image, '/camera/image_raw', on_image, 10)
    helper.create_subscription(PointStamped, '/sim/target', truths.append, 10)
    try:
        assert spin_until(executor, lambda: len(images) >= 4 and len(truths) >= 4)
        stamps = {stamp_seconds(m.header.stamp) for m in truths}
        for msg, at in zip(images, published):
            stamp = stamp_seconds(msg.header.stamp)
            assert stamp in stamps  # the truth of the frame's own instant
            assert at - stamp >= exposure - 1e-6  # stamped at the start of a finished exposure
        # Seconds since the epoch as a float resolve ~0.24 us: at 0.2 m/s that is 5e-8 m.
        for truth in truths[1:]:
            x, y = sim._target_at(stamp_seconds(truth.header.stamp))
            assert (truth.point.x, truth.point.y) == pytest.approx((x, y), abs=0.2 * 1e-6)
    finally:
        close(executor, sim, helper)


def test_exposure_longer_than_the_frame_period_is_refused_while_running(context):
    sim, helper, executor = graph(context)
    try:
        result = sim.set_parameters([Parameter('sim.exposure_time', value=0.05)])[0]
        assert not result.successful and 'frame period' in result.reason
        assert sim.p['sim.exposure_time'] == 0.0
        result = sim.set_parameters([Parameter('sim.exposure_time', value=0.01)])[0]
        assert result.successful and sim.p['sim.exposure_time'] == 0.01
    finally:
        close(executor, sim, helper)
