"""
Hostile and stale messages at the nodes, in process.

Commands at the sim and the motor node, joint states and images at the tracker.  Nothing from
outside may crash a node (an exception in a callback would end the test's spin), move the stages
beyond their limits, or move them without a fresh command; each rejection is counted.

Each case records its figures (suite.record_figure).
"""

import math
import statistics
import time

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticStatus
from faultlib import FakeDevice, InProcess
import numpy as np
import pytest
from risley_core.control import MAX_EXTRAPOLATION, Observation
from risley_msgs.msg import PrismCommand, TrackerObservation
from risley_ros.images import numpy_to_image
from risley_ros.topics import joint_state, to_stamp
from risley_sim_node.sim_node import SimNode
from risley_tracker_node.tracker_node import TrackerNode
from sensor_msgs.msg import Image, JointState
from suite import IN_ONE_PROCESS, record_figure

pytestmark = pytest.mark.graph

VMAX = math.radians(150.0)  # the sim's default limits
AMAX = math.radians(3000.0)
TIMEOUT = 0.25  # motor.command_timeout default


@pytest.fixture
def graph():
    g = InProcess()
    yield g
    g.close()


def command(stamp, a1, a2, v1=0.0, v2=0.0):
    msg = PrismCommand()
    msg.header.stamp = stamp if isinstance(stamp, TimeMsg) else stamp.to_msg()
    msg.prism1_angle, msg.prism2_angle, msg.prism1_velocity, msg.prism2_velocity = a1, a2, v1, v2
    return msg


def seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def motion_after(states, t0):
    """
    Return the motion in the joint-state messages received after monotonic t0.

    (travel [rad], time the stages came to rest after t0 [s], largest |acceleration|, the last
    message) from joint-state messages received after monotonic t0.
    """
    after = [m for t, m in states if t >= t0]
    start = after[0].position
    travel = max(max(abs(m.position[i] - start[i]) for i in range(2)) for m in after)
    moving = [seconds(m.header.stamp) for m in after if max(abs(v) for v in m.velocity) > 1e-6]
    rest = (moving[-1] - seconds(after[0].header.stamp)) if moving else 0.0
    accel = 0.0
    for a, b in zip(after, after[1:]):
        dt = seconds(b.header.stamp) - seconds(a.header.stamp)
        if dt > 0:
            accel = max(accel, *(abs(b.velocity[i] - a.velocity[i]) / dt for i in range(2)))
    return travel, rest, accel, after[-1]


def device_motion_after(device, t0):
    """motion_after from the device's own samples of its stages (exact times)."""
    after = [x for x in device.trace if x[0] >= t0]
    travel = max(max(abs(x[1] - after[0][1]), abs(x[2] - after[0][2])) for x in after)
    moving = [x[0] for x in after if max(abs(x[3]), abs(x[4])) > 1e-6]
    accel = max(
        max(abs(b[3] - a[3]), abs(b[4] - a[4])) / (b[0] - a[0])
        for a, b in zip(after, after[1:])
        if b[0] > a[0]
    )
    return travel, (moving[-1] - t0 if moving else 0.0), accel, after[-1]


def runaway_bound(vmax, amax):
    """
    Return how far a stage may go on one command whose feed-forward is clamped to vmax.

    The reference runs on for MAX_EXTRAPOLATION at vmax, the stage may need its braking distance
    beyond it.
    """
    return vmax * MAX_EXTRAPOLATION + vmax**2 / (2 * amax)


BAD_COMMANDS = {
    'nan_angle': lambda now: command(now, math.nan, 0.0),
    'inf_velocity': lambda now: command(now, 0.0, 0.0, math.inf, 0.0),
    'huge_angle': lambda now: command(now, 1e7, 0.0),
    'negative_stamp': lambda now: command(TimeMsg(sec=-5, nanosec=0), 0.5, 0.5),
    'nanosec_overflow': lambda now: command(
        TimeMsg(sec=now.to_msg().sec, nanosec=2_000_000_000), 0.5, 0.5
    ),
    'future_stamp': lambda now: command(to_stamp(now.nanoseconds * 1e-9 + 1.0), 0.5, 0.5),
    'stale_stamp': lambda now: command(to_stamp(now.nanoseconds * 1e-9 - 10.0), 0.5, 0.5),
}


def test_sim_rejects_every_bad_command_and_the_stages_stay(graph):
    sim = graph.add(SimNode, **{'target.mode': 'static', 'target.waypoints': [0.1, 0.0]})
    pub = graph.publisher(PrismCommand, '/prisms/command')
    states = graph.collect(JointState, '/prisms/joint_states')
    assert graph.spin_until(lambda: len(states) > 10, 5.0)
    t0 = time.monotonic()
    for make in BAD_COMMANDS.values():
        pub.publish(make(graph.now()))
        graph.spin_for(0.05)
    graph.spin_for(0.5)
    travel, _, _, _ = motion_after(states, t0)
    rejected = sim.rejected.counts.get('rejected_command', 0)
    record_figure(
        'sim_bad_commands',
        sent=len(BAD_COMMANDS),
        rejected=rejected,
        accepted=sim.commands.accepted,
        travel_rad=travel,
    )
    assert rejected == len(BAD_COMMANDS) and sim.commands.accepted == 0
    assert travel == 0.0


def test_sim_huge_feed_forward_is_clamped_and_the_stages_stop(graph):
    """
    Check that a huge feed-forward at the sim is clamped and the stages stop.

    One command with 1e9 rad/s feed-forward and nothing after it: before, the setpoint ran away
    1e8 rad and the stages turned at full speed for ever.
    """
    sim = graph.add(SimNode, **{'target.mode': 'static', 'target.waypoints': [0.1, 0.0]})
    pub = graph.publisher(PrismCommand, '/prisms/command')
    states = graph.collect(JointState, '/prisms/joint_states')
    assert graph.spin_until(lambda: len(states) > 10, 5.0)
    here = states[-1][1].position
    t0 = time.monotonic()
    pub.publish(command(graph.now(), here[0], here[1], 1e9, -1e9))
    graph.spin_for(2.0)
    travel, rest, accel, last = motion_after(states, t0)
    record_figure(
        'sim_huge_feed_forward',
        travel_rad=travel,
        time_to_rest_s=rest,
        clamped=sim.commands.clamped,
    )
    assert sim.commands.clamped == 1
    assert travel <= runaway_bound(VMAX, AMAX)
    assert max(abs(v) for v in last.velocity) == 0.0 and rest < TIMEOUT + VMAX / AMAX + 0.1
    assert accel <= AMAX * 1.01


def test_sim_stages_decelerate_to_rest_when_commands_stop(graph):
    sim = graph.add(SimNode, **{'target.mode': 'static', 'target.waypoints': [0.1, 0.0]})
    pub = graph.publisher(PrismCommand, '/prisms/command')
    states = graph.collect(JointState, '/prisms/joint_states')
    assert graph.spin_until(lambda: len(states) > 10, 5.0)
    base = states[-1][1].position
    v = 2.0  # rad/s, near the limit
    start = time.monotonic()
    while time.monotonic() - start < 1.0:  # a moving reference, as the tracker streams it
        tau = time.monotonic() - start
        pub.publish(command(graph.now(), base[0] + v * tau, base[1] - v * tau, v, -v))
        graph.spin_for(1 / 30)
    t_last = time.monotonic()
    assert max(abs(x) for x in states[-1][1].velocity) > 1.5  # it was moving
    graph.spin_for(TIMEOUT + 1.0)
    travel, rest, accel, last = motion_after(states, t_last)
    record_figure(
        'sim_command_timeout',
        time_to_rest_s=rest,
        travel_after_last_command_rad=travel,
        max_deceleration=accel,
        timeouts=sim.commands.timeouts,
    )
    assert sim.commands.timeouts == 1 and max(abs(x) for x in last.velocity) == 0.0
    # The reference runs on for MAX_EXTRAPOLATION, then holds; the stream is stale at
    # TIMEOUT; braking from v at the acceleration limit.
    assert rest < TIMEOUT + v / AMAX + 0.15
    assert accel <= AMAX * 1.01


@pytest.fixture
def device(tmp_path):
    d = FakeDevice(
        str(tmp_path / 'stage'),
        max_velocity=math.radians(400.0),
        max_acceleration=math.radians(20000.0),
    )
    yield d
    d.close()


def test_motor_node_rejects_bad_commands_and_clamps_and_times_out(device, harness):
    h = harness(
        device.link, **{'motor.max_velocity_deg': 100.0, 'motor.max_acceleration_deg': 2000.0}
    )
    vmax, amax = math.radians(100.0), math.radians(2000.0)
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    t0 = time.monotonic()
    for make in BAD_COMMANDS.values():
        h.commands.publish(make(h.node.get_clock().now()))
        h.spin_for(0.05)
    h.spin_for(0.3)
    travel, _, _, _ = motion_after(h.states, t0)
    assert h.rejected() == len(BAD_COMMANDS) and travel == 0.0
    # One huge feed-forward, nothing after it: clamped, followed briefly, then at rest.
    here = h.last().position
    t1 = time.monotonic()
    h.command(here[0], here[1], 1e9, 1e9, stamp=h.node.get_clock().now())
    h.spin_for(TIMEOUT + 1.0)
    travel, rest, accel, last = device_motion_after(device, t1)
    streamed = max(max(abs(sp.velocity1), abs(sp.velocity2)) for sp in device.executed)
    record_figure(
        'motor_node_bad_commands',
        sent=len(BAD_COMMANDS),
        rejected=len(BAD_COMMANDS),
        huge_ff_travel_rad=travel,
        huge_ff_time_to_rest_s=rest,
        max_streamed_velocity=streamed,
        command_timeouts=h.node._commands.timeouts,
    )
    assert travel <= runaway_bound(vmax, amax) and streamed <= vmax * (1 + 1e-9)
    assert max(abs(last[3]), abs(last[4])) < 1e-9 and accel <= amax * (1 + 1e-9)


def test_motor_node_stops_the_stages_when_commands_stop(device, harness):
    h = harness(
        device.link, **{'motor.max_velocity_deg': 100.0, 'motor.max_acceleration_deg': 2000.0}
    )
    amax = math.radians(2000.0)
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    base = h.last().position
    v = 1.5
    start = time.monotonic()
    while time.monotonic() - start < 1.0:
        tau = time.monotonic() - start
        h.command(base[0] + v * tau, base[1], v, 0.0, stamp=h.node.get_clock().now())
        h.spin_for(1 / 30)
    t_last = time.monotonic()
    h.spin_for(TIMEOUT + 1.0)
    travel, rest, accel, last = device_motion_after(device, t_last)
    record_figure(
        'motor_node_command_timeout',
        time_to_rest_s=rest,
        travel_after_last_command_rad=travel,
        max_deceleration=accel,
    )
    assert h.node._commands.timeouts == 1 and max(abs(last[3]), abs(last[4])) < 1e-9
    # Stale at TIMEOUT, braking from v, a scheduling allowance: from then on at most the
    # device servo's creep onto the held setpoint (its last 1e-6 rad/s took 0.38-0.45 s).
    creep, _, _, _ = device_motion_after(device, t_last + TIMEOUT + v / amax + 0.15)
    assert creep < 1e-4 and accel <= amax * (1 + 1e-9)
    assert h.spin_until(
        lambda: any(
            'no fresh /prisms/command' in s.message for s in h.statuses(DiagnosticStatus.WARN)
        ),
        2.0,
    )


def observations_between(obs, t0, t1):
    return [m.error for t, m in obs if t0 <= t < t1 and m.detected]


def test_tracker_ignores_a_joint_state_from_the_future(graph, solver, system):
    """
    Check that the tracker ignores a joint state from the future.

    One joint state stamped 1 s ahead used to hide the real ones for a second (median error
    29.9 px instead of 0.15 px).
    """
    s = solver.solve((0.08, -0.05, system.target_plane_z))
    sim = graph.add(
        SimNode,
        **{
            'target.speed': 0.05,
            'motor.initial_angles_deg': [math.degrees(s.theta1), math.degrees(s.theta2)],
            **IN_ONE_PROCESS,
        },
    )
    tracker = graph.add(TrackerNode)
    obs = graph.collect(TrackerObservation, '/tracker/observation')
    pub = graph.publisher(JointState, '/prisms/joint_states')
    assert graph.spin_until(lambda: len(obs) > 60, 20.0), 'the loop does not track'
    graph.spin_for(0.5)
    t0 = time.monotonic()
    graph.spin_for(1.0)
    t1 = time.monotonic()
    here = [a.position for a in sim.axes]
    pub.publish(joint_state(to_stamp(graph.now().nanoseconds * 1e-9 + 1.0), here, [0.0, 0.0]))
    graph.spin_for(1.0)
    t2 = time.monotonic()
    before, after = observations_between(obs, t0, t1), observations_between(obs, t1, t2)
    rejected = tracker.rejected.counts.get('rejected_joint_state', 0)
    record_figure(
        'tracker_future_joint_state',
        median_error_before_px=statistics.median(before),
        median_error_after_px=statistics.median(after),
        rejected=rejected,
        frames_after=len(after),
    )
    assert rejected == 1
    # Measured after / before 0.12-0.14 / 0.13-0.19 px over four runs (29.9 px after, when the
    # stamp hid the real joint states); bound twice the error before.
    assert len(after) > 15 and statistics.median(after) < 2 * statistics.median(before)


BAD_JOINT_STATES = {
    'negative_stamp': lambda now: joint_state(TimeMsg(sec=-1, nanosec=0), [0.1, 0.2], [0.0, 0.0]),
    'nan': lambda now: joint_state(now.to_msg(), [math.nan, 0.0], [0.0, 0.0]),
    'huge': lambda now: joint_state(now.to_msg(), [1e300, 0.0], [0.0, 0.0]),
    'huge_velocity': lambda now: joint_state(now.to_msg(), [0.0, 0.0], [1e9, 0.0]),
    'no_names': lambda now: JointState(
        header=joint_state(now.to_msg(), [0, 0], [0, 0]).header, position=[0.1, 0.2]
    ),
    'short': lambda now: JointState(
        header=joint_state(now.to_msg(), [0, 0], [0, 0]).header,
        name=['prism1', 'prism2'],
        position=[0.1],
    ),
}


def bad_images(now, cam):
    good = numpy_to_image(np.zeros((cam.height, cam.width), np.uint8), 'mono8', now.to_msg())
    out = {}
    for name in (
        'negative_stamp',
        'future_stamp',
        'wrong_size',
        'encoding',
        'short_data',
        'zero_size',
    ):
        m = numpy_to_image(np.zeros((cam.height, cam.width), np.uint8), 'mono8', now.to_msg())
        out[name] = m
    out['negative_stamp'].header.stamp = TimeMsg(sec=-3, nanosec=0)
    out['future_stamp'].header.stamp = to_stamp(now.nanoseconds * 1e-9 + 5.0)
    out['wrong_size'] = numpy_to_image(np.zeros((10, 10), np.uint8), 'mono8', now.to_msg())
    out['encoding'].encoding = '32FC1'  # a depth image: not an intensity the tracker takes
    out['short_data'].data = bytes(good.data[:1000])
    out['zero_size'] = Image(
        header=good.header, height=cam.height, width=cam.width, encoding='mono8', step=0, data=b''
    )
    return out


def test_tracker_skips_every_bad_joint_state_and_image(graph, system):
    tracker = graph.add(TrackerNode)
    joints = graph.publisher(JointState, '/prisms/joint_states')
    images = graph.publisher(Image, '/camera/image_raw', 2)
    for make in BAD_JOINT_STATES.values():
        joints.publish(make(graph.now()))
        graph.spin_for(0.02)
    # A valid joint state, so that the frames below fail for their own reasons only.
    joints.publish(joint_state(graph.now().to_msg(), [0.1, 0.2], [0.0, 0.0]))
    assert graph.spin_until(
        lambda: tracker.rejected.counts.get('rejected_joint_state', 0) == len(BAD_JOINT_STATES),
        3.0,
    )
    frames = bad_images(graph.now(), system.camera)
    for msg in frames.values():
        images.publish(msg)
        graph.spin_for(0.1)  # one at a time: the worker takes the newest frame only
    assert graph.spin_until(lambda: tracker.skipped == len(frames), 3.0), tracker.rejected.counts
    # Frames that all fail are not silence: /diagnostics says why they are skipped.
    assert graph.spin_until(
        lambda: 'skipped; last: skipped a frame' in tracker.diag.message, 4.0
    ), tracker.diag.message
    record_figure(
        'tracker_bad_inputs',
        joint_states_sent=len(BAD_JOINT_STATES),
        joint_states_rejected=tracker.rejected.counts['rejected_joint_state'],
        frames_sent=len(frames),
        frames_rejected=tracker.skipped,
        frames_processed=tracker.frames,
    )
    assert tracker.frames == 0


def test_sim_driven_by_the_motor_node_skips_bad_joint_states(graph):
    sim = graph.add(SimNode, **{'sim.simulate_motors': False})
    joints = graph.publisher(JointState, '/prisms/joint_states')
    for make in BAD_JOINT_STATES.values():
        joints.publish(make(graph.now()))
        graph.spin_for(0.02)
    joints.publish(
        joint_state(to_stamp(graph.now().nanoseconds * 1e-9 + 2.0), [0.1, 0.2], [0.0, 0.0])
    )
    assert graph.spin_until(
        lambda: sim.rejected.counts.get('rejected_joint_state', 0) == len(BAD_JOINT_STATES) + 1,
        3.0,
    ), sim.rejected.counts
    assert sim.measured.newest is None


@pytest.mark.parametrize('render_thread', [True, False], ids=['render_thread', 'in_timer'])
def test_sim_driven_by_the_motor_node_renders_each_frame_when_its_joint_states_came(
    graph, render_thread
):
    """
    With the motor node, a frame exposed at a tick waits for joint states past its exposure.

    Joint states are published here 30 ms behind their stamps (a slow serial path), the
    angles moving linearly: every frame is published only after a joint state stamped at or
    after its exposure, shows the angles interpolated at it, and none is lost.  When they stop,
    frames are not rendered after sim.joint_state_wait, and counted.
    """
    sim = graph.add(SimNode, **{'sim.simulate_motors': False, 'sim.camera_rate': 20.0,
                                'sim.joint_state_wait': 0.2, 'sim.render_thread': render_thread})
    truths = graph.collect(JointState, '/sim/prism_angles')
    images = graph.collect(Image, '/camera/image_raw')
    joints = graph.publisher(JointState, '/prisms/joint_states')
    t0 = graph.now().nanoseconds * 1e-9
    sent = []  # (monotonic time published, stamp)

    def angles(t):
        return [0.1 + 0.5 * (t - t0), -0.2 + 0.25 * (t - t0)]

    start = time.monotonic()
    lost = None  # frames not rendered before the joint states came: not counted here
    while time.monotonic() < start + 1.8:
        stamp = graph.now().nanoseconds * 1e-9 - 0.03
        joints.publish(joint_state(to_stamp(stamp), angles(stamp), [0.5, 0.25]))
        sent.append((time.monotonic(), stamp))
        graph.spin_for(0.005)
        if lost is None and time.monotonic() > start + 0.3:
            lost, first = sim.frames_without_joint_states, len(images)
    assert sim.frames_without_joint_states == lost
    graph.spin_for(0.3)  # the frames exposed before they stopped: sim.joint_state_wait passes
    rendered = [(at, m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec) for at, m in images]
    assert len(rendered) - first >= 25, len(rendered) - first  # 1.5 s at 20 Hz: 30
    # Each frame waits for a joint state at or after its exposure, unless this process was
    # starved so long that MAX_EXPOSED exposures queued: then the oldest is read out with its
    # angles extrapolated 0.01 s at most (seen once in a fresh-clone CI run on a VM whose host
    # stole CPU: 2.7 ms), and counted.  A joint state the sim had when it rendered was sent
    # before the frame came here, so every frame uncovered here is one the sim counted.
    early = 0
    for at, stamp in rendered:
        covering = [s for when, s in sent if when <= at]
        assert covering and covering[-1] >= stamp - 0.01, (stamp, covering[-1:])
        early += covering[-1] < stamp
    assert early <= sim.frames_extrapolated, (early, sim.frames_extrapolated)
    record_figure(f'sim_motor_node_frames_before_their_joint_states_{render_thread}',
                  frames=len(rendered) - first, read_out_early=early,
                  extrapolated=sim.frames_extrapolated)
    for _, m in truths:
        t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        assert list(m.position) == pytest.approx(angles(t), abs=1e-6)  # stamps: float s
    # the joint states stop: each frame due waits 0.2 s, then is counted, not rendered
    count = len(images)
    graph.spin_for(1.0)
    assert len(images) == count
    assert sim.frames_without_joint_states >= 3, sim.frames_without_joint_states


@pytest.mark.parametrize('render_thread', [True, False], ids=['render_thread', 'in_timer'])
def test_sim_counts_each_frame_it_rendered_with_extrapolated_angles(graph, render_thread):
    """
    Frames read out before a joint state covers their exposure are counted, none else.

    Joint states come every 2 ms stamped 3 ms in the past and no frame waits for them
    (sim.joint_state_wait 0): each frame due at a tick takes the angles extrapolated from a
    joint state a few ms old, so every rendered frame is one extrapolated.  A starved moment
    can leave the newest more than 0.01 s behind: that frame is not rendered, nor counted.
    """
    sim = graph.add(SimNode, **{'sim.simulate_motors': False, 'sim.camera_rate': 20.0,
                                'sim.joint_state_wait': 0.0, 'sim.render_thread': render_thread})
    joints = graph.publisher(JointState, '/prisms/joint_states')
    start = time.monotonic()
    while time.monotonic() < start + 1.5:
        stamp = graph.now().nanoseconds * 1e-9 - 0.003
        joints.publish(joint_state(to_stamp(stamp), [0.1, -0.2], [0.0, 0.0]))
        graph.spin_for(0.002)
    graph.spin_for(0.3)  # no joint states: no frame is rendered, the counts settle
    rendered = sim.frames
    assert rendered >= 10, (rendered, sim.frames_without_joint_states)  # 30 due in 1.5 s
    assert sim.frames_extrapolated == rendered, (sim.frames_extrapolated, rendered)
    # Joint states stamped 20 ms ahead cover every exposure: rendered, none counted.
    start = time.monotonic()
    while time.monotonic() < start + 1.0:
        stamp = graph.now().nanoseconds * 1e-9 + 0.02
        joints.publish(joint_state(to_stamp(stamp), [0.1, -0.2], [0.0, 0.0]))
        graph.spin_for(0.002)
    graph.spin_for(0.3)
    assert sim.frames >= rendered + 10, (sim.frames, rendered)
    assert sim.frames_extrapolated == rendered, (sim.frames_extrapolated, rendered)


def test_tracker_diagnostics_warn_for_the_2_s_after_a_frame_that_outran_the_prisms(graph):
    """
    Check the window of the tracker's saturation and error warnings, on observations made here.

    Observations are handed to `_report` as the worker hands them, with a required speed and
    errors chosen here (the real run, on a path that needs 2.6x the motors' speed, is
    test_feed_forward_limit.py): one frame that needs more than the motors give keeps the
    status WARN for 2 s; so does an error p95 above `tracker.warn_error_px` (227 px every third
    frame: the tracker used to report OK then).
    """
    tracker = graph.add(TrackerNode)
    levels = []
    for i in range(10):
        obs = Observation(
            stamp=100.0 + i / 30,
            detected=True,
            error=0.8,
            required_velocity=math.radians(1904.0 if i == 5 else 40.0),
        )
        tracker._report(obs, obs.stamp, 0.02)
        levels.append((tracker.diag.level, tracker.diag.message))
    assert levels[4][0] == DiagnosticStatus.OK
    assert levels[5][0] == DiagnosticStatus.WARN and '1904 deg/s' in levels[5][1]
    assert levels[9][0] == DiagnosticStatus.WARN  # for the 2 s window
    later = Observation(stamp=103.0, detected=True, error=227.0)
    for i in range(30):
        later = Observation(
            stamp=103.0 + i / 30, detected=True, error=227.0 if i % 3 == 0 else 0.5
        )
        tracker._report(later, later.stamp, 0.02)
    assert tracker.diag.level == DiagnosticStatus.WARN and 'error p95' in tracker.diag.message
    record_figure(
        'tracker_diagnostics_saturation',
        level_at_1904_deg_s='WARN',
        level_at_error_p95_227px='WARN',
    )
