"""
The tracker's ros2_control outputs and the controller stand-in, message by message.

The outputs' messages against what the controllers' Jazzy documentation asks of them; the
stand-in's refusals (as joint_trajectory_controller refuses) and its sampling.  The loop
through them is test/graph/test_graph_e2e.py::test_ros2_control_outputs_drive_...
"""

import math
import time

import pytest

rclpy = pytest.importorskip('rclpy')
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from risley_ros.topics import to_stamp  # noqa: E402
from risley_sim_node.controller_standin import _Segment, ControllerStandIn  # noqa: E402
from risley_tracker_node.command_outputs import CATCH_UP, CommandOutput  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

pytestmark = pytest.mark.graph
NAMES = ['p_one', 'p_two']


def _spin(executor, predicate, timeout=3.0):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    return predicate()


@pytest.fixture
def rig(context):
    node = rclpy.create_node('ros2_control_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    made = [node]

    def standin(kind):
        s = ControllerStandIn(context=context, parameter_overrides=[
            Parameter('controller.type', value=kind),
            Parameter('prisms.joint_names', value=NAMES)])
        executor.add_node(s)
        made.append(s)
        return s

    yield node, executor, standin
    executor.shutdown()
    for n in made:
        n.destroy_node()


def _now(node):
    return node.get_clock().now().nanoseconds * 1e-9


def test_joint_trajectory_output_is_a_trajectory_jazzys_controller_takes(rig):
    node, executor, standin = rig
    got = []
    node.create_subscription(JointTrajectory, '/prism_controller/joint_trajectory',
                             got.append, 10)
    controller = standin('joint_trajectory')
    out = CommandOutput(node, 'joint_trajectory', NAMES, 0.1, 20.0, 3.0, lambda t: None)
    assert _spin(executor, lambda: out.pub.get_subscription_count() >= 2)
    now = _now(node)
    out.publish((1.0, 2.0), (0.5, -0.25), now + 0.02, now)
    assert _spin(executor, lambda: got and controller.accepted == 1)
    msg = got[0]
    assert list(msg.joint_names) == NAMES
    assert msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 == pytest.approx(now, abs=1e-6)
    first, straight, last = msg.points
    # The command's line (1.0, 2.0 at the effect time, 0.02 s on) from CATCH_UP after now.
    back = 0.02 - CATCH_UP
    assert list(first.positions) == pytest.approx([1.0 - 0.5 * back, 2.0 + 0.25 * back])
    assert list(first.velocities) == [0.5, -0.25]
    assert _seconds(first.time_from_start) == pytest.approx(CATCH_UP, abs=1e-6)
    # On at the command's velocities for the horizon (0.1 s), as PrismCommand extrapolates ...
    assert list(straight.positions) == pytest.approx([1.05, 1.975])
    assert list(straight.velocities) == [0.5, -0.25]
    assert _seconds(straight.time_from_start) == pytest.approx(0.12, abs=1e-6)
    # ... then at rest (Jazzy refuses a last point that moves) after a linear slow-down.
    assert list(last.positions) == pytest.approx([1.075, 1.9625])
    assert list(last.velocities) == [0.0, 0.0]
    assert _seconds(last.time_from_start) == pytest.approx(0.22, abs=1e-6)
    assert controller.rejected.counts == {}


def _seconds(d):
    return d.sec + d.nanosec * 1e-9


def _trajectory(names, points, stamp=None):
    msg = JointTrajectory()
    if stamp is not None:
        msg.header.stamp = to_stamp(stamp)
    msg.joint_names = names
    for t, positions, velocities in points:
        ns = int(t * 1e9)
        point = JointTrajectoryPoint(positions=positions, velocities=velocities)
        point.time_from_start.sec, point.time_from_start.nanosec = ns // 10**9, ns % 10**9
        msg.points.append(point)
    return msg


@pytest.mark.parametrize('names, points, words', [
    (NAMES, [(0.1, [1.0, 1.0], [0.2, 0.0])], 'last point moves'),
    (['p_one'], [(0.1, [1.0], [0.0])], 'partial goal'),
    (NAMES, [(0.2, [1.0, 1.0], []), (0.1, [2.0, 2.0], [])], 'do not increase'),
    (['p_one', 'p_one'], [(0.1, [1.0, 1.0], [])], 'repeat'),
])
def test_the_standin_refuses_what_the_controller_refuses(rig, names, points, words):
    node, executor, standin = rig
    controller = standin('joint_trajectory')
    pub = node.create_publisher(JointTrajectory, '/prism_controller/joint_trajectory', 10)
    assert _spin(executor, lambda: pub.get_subscription_count() >= 1)
    pub.publish(_trajectory(names, points))
    assert _spin(executor, lambda: controller.rejected.counts.get('rejected_trajectory') == 1)
    assert words in controller.rejected.last['rejected_trajectory']
    assert controller.accepted == 0
    pub.publish(_trajectory(NAMES, []))  # empty: discarded, neither taken nor counted
    pub.publish(_trajectory(list(reversed(NAMES)), [(0.1, [2.0, 1.0], [0.0, 0.0])]))
    assert _spin(executor, lambda: controller.accepted == 1)
    assert controller.rejected.counts.get('rejected_trajectory') == 1


def test_the_standin_follows_a_trajectory_to_its_last_point_and_holds_it(rig):
    node, executor, standin = rig
    controller = standin('joint_trajectory')
    states = []
    node.create_subscription(JointState, '/joint_states', states.append, 100)
    pub = node.create_publisher(JointTrajectory, '/prism_controller/joint_trajectory', 10)
    assert _spin(executor, lambda: pub.get_subscription_count() >= 1 and states)
    # Names in the other order: prism 2 to 0.2 rad, prism 1 to 0.4 rad in 0.3 s.
    pub.publish(_trajectory(['p_two', 'p_one'], [(0.3, [0.2, 0.4], [0.0, 0.0])]))
    assert _spin(executor, lambda: controller.accepted == 1)
    start = time.monotonic()
    _spin(executor, lambda: time.monotonic() - start > 0.8, timeout=2.0)
    last = states[-1]
    assert list(last.name) == ['camera_mount', 'p_two', 'p_one']  # joint_state_broadcaster
    assert last.position[1] == pytest.approx(0.2, abs=1e-3)
    assert last.position[2] == pytest.approx(0.4, abs=1e-3)
    assert abs(last.velocity[2]) < 1e-3


def test_hermite_segment_meets_its_ends_and_their_velocities():
    seg = _Segment(1.0, 0.5, 0.2, 3.0, 1.5, -0.1)
    assert seg.at(1.0) == pytest.approx((0.5, 0.2))
    assert seg.at(3.0) == pytest.approx((1.5, -0.1))
    h = 1e-6
    pos, vel = seg.at(2.2)
    assert vel == pytest.approx((seg.at(2.2 + h)[0] - seg.at(2.2 - h)[0]) / (2 * h), rel=1e-5)
    assert seg.at(5.0) == pytest.approx((1.5, -0.1))  # clamped at its end


@pytest.mark.parametrize('kind', ['forward_position', 'forward_velocity'])
def test_forward_outputs_send_angles_or_corrected_velocities(rig, kind):
    node, executor, standin = rig
    got = []
    node.create_subscription(Float64MultiArray, '/prism_controller/commands', got.append, 10)
    measured = (0.9, 2.1)  # the joint states: 0.1 rad behind, 0.1 rad ahead
    out = CommandOutput(node, kind, NAMES, 0.1, 20.0, 3.0, lambda t: measured)
    assert _spin(executor, lambda: out.pub.get_subscription_count() >= 1)
    now = _now(node)
    out.publish((1.0, 2.0), (0.5, -0.25), now + 0.02, now)
    assert _spin(executor, lambda: got)
    data = list(got[0].data)
    if kind == 'forward_position':
        assert data == [1.0, 2.0]
    else:
        # Feed-forward plus 20 /s times the error: 0.5 + 2, -0.25 - 2; the limit 3 rad/s.
        assert data == pytest.approx([2.5, -2.25])
        out.publish((1.0, 2.0), (2.0, 0.0), now + 0.02, now)
        assert _spin(executor, lambda: len(got) == 2)
        assert got[1].data[0] == pytest.approx(3.0) and math.isfinite(got[1].data[1])
