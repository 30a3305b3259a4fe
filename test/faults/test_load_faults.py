"""
Floods and oversized input at node processes.

Memory stays bounded, frames are dropped (not queued), and a stream of bad input is logged at a
bounded rate.

Each case records its figures (suite.record_figure).
"""

import math
import os
import signal
import statistics
import subprocess
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from faultlib import FakeDevice, InProcess, Output, rss_mb
from motor_harness import stop
import numpy as np
import pytest
from rclpy.qos import QoSProfile
from risley_core.hardware import protocol as p
from risley_core.imaging import Renderer
from risley_msgs.msg import PrismCommand, TrackerObservation
from risley_ros.images import numpy_to_image
from risley_ros.topics import joint_state
from sensor_msgs.msg import Image, JointState
from suite import CONFIG, record_figure, ROOT

pytestmark = pytest.mark.graph

INSTALL = ROOT / 'install'
NS = 1_000_000_000


def start(package, executable, *args, env=None):
    env = dict(os.environ, PYTHONUNBUFFERED='1', **(env or {}))
    proc = subprocess.Popen(
        [
            str(INSTALL / package / 'lib' / package / executable),
            '--ros-args',
            '--params-file',
            str(CONFIG),
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    return proc, Output(proc)


def finish(proc):
    return stop(proc, signal.SIGINT)


@pytest.fixture
def graph():
    g = InProcess()
    yield g
    g.close()


def diagnostic_values(graph, name):
    """Latest /diagnostics values of node `name`, as a dict (kept up to date)."""
    latest: dict = {}

    def take(msg):
        for status in msg.status:
            if status.name == name:
                latest.clear()
                latest.update({kv.key: kv.value for kv in status.values}, message=status.message)

    graph.probe.create_subscription(DiagnosticArray, '/diagnostics', take, 50)
    return latest


FREE_BUFFERS = {
    'FASTRTPS_DEFAULT_PROFILES_FILE': str(ROOT / 'config' / 'fastdds_free_buffers.xml'),
    'RMW_FASTRTPS_USE_QOS_FROM_XML': '1',
}


@pytest.mark.parametrize('profile', ['rmw_default', 'free_buffers'])
def test_huge_images_are_rejected_and_memory_stays_bounded(graph, profile):
    """
    Three 10000 x 10000 images: rejected, the tracker lives.

    With rmw's memory policy DDS keeps a buffer of the largest sample (one, not one per image);
    with config/fastdds_free_buffers.xml it keeps none.  Both count the shared-memory segment
    pages the transfer touched.
    """
    env = FREE_BUFFERS if profile == 'free_buffers' else {}
    proc, out = start('risley_tracker_node', 'tracker_node', env=env)
    try:
        values = diagnostic_values(graph, 'tracker')
        pub = graph.publisher(Image, '/camera/image_raw', 2)
        graph.spin_for(1.0)
        rss = [rss_mb(proc.pid)]
        big = Image(
            height=10000, width=10000, encoding='mono8', step=10000, data=bytes(100_000_000)
        )
        for i in range(3):
            big.header.stamp = graph.now().to_msg()
            pub.publish(big)
            assert graph.spin_until(lambda n=i + 1: values.get('rejected_frame') == str(n), 5.0), (
                values
            )
            graph.spin_for(0.5)
            rss.append(rss_mb(proc.pid))
        alive = proc.poll() is None
    finally:
        code = finish(proc)
    record_figure(
        f'tracker_huge_images_{profile}',
        images=3,
        rejected=3,
        rss_before_mb=rss[0],
        growth_after_first_mb=rss[1] - rss[0],
        growth_after_third_mb=rss[3] - rss[0],
    )
    assert alive and code == 0, out.text()
    assert rss[3] - rss[1] < 10.0  # nothing accumulates
    # At most one 100 MB buffer, and the pages of the 16 MB shared-memory segment of
    # config/fastdds.xml that the transfer touched.
    assert rss[3] - rss[0] < (30.0 if profile == 'free_buffers' else 125.0)


def test_bad_input_streams_are_logged_at_a_bounded_rate(graph, tmp_path):
    """
    Check that streams of bad input are logged at a bounded rate.

    Before: the sim logged every rejected command (49 lines/s at 50 Hz), the tracker every
    failing frame, the camera node every corrupt file (28 lines/s).
    """
    corrupt = tmp_path / 'corrupt'
    corrupt.mkdir()
    for i in range(5):
        (corrupt / f'{i:03d}.png').write_bytes(b'not a png' * (i + 1))
    procs = {
        'sim': start('risley_sim_node', 'sim_node'),
        'tracker': start('risley_tracker_node', 'tracker_node'),
        'camera': start(
            'risley_camera_node',
            'camera_node',
            '-p',
            f'camera.source:={corrupt}',
            '-p',
            'camera.loop:=true',
            '-p',
            'camera.rate:=30.0',
            '-r',
            '__node:=camera_corrupt',
            '-r',
            'camera/image_raw:=/corrupt/image_raw',
        ),
    }
    try:
        commands = graph.publisher(PrismCommand, '/prisms/command')
        images = graph.publisher(Image, '/camera/image_raw', 2)
        graph.spin_for(1.0)
        seconds = 4.0
        t0 = time.monotonic()
        small = numpy_to_image(np.zeros((10, 10), np.uint8), 'mono8')
        bad = PrismCommand()
        bad.prism1_angle = math.nan
        sent = 0
        while time.monotonic() - t0 < seconds:
            bad.header.stamp = small.header.stamp = graph.now().to_msg()
            commands.publish(bad)
            images.publish(small)
            sent += 1
            graph.spin_for(0.02)  # 50 Hz
        graph.spin_for(0.3)
        lines = {name: out.count('skipped a', since=t0) for name, (_, out) in procs.items()}
        alive = all(proc.poll() is None for proc, _ in procs.values())
    finally:
        for proc, _ in procs.values():
            finish(proc)
    record_figure(
        'log_rate_under_bad_input',
        seconds=seconds,
        messages_per_node=sent,
        sim_lines=lines['sim'],
        tracker_lines=lines['tracker'],
        camera_lines=lines['camera'],
    )
    assert alive
    # One line at the first, then at most one per 2 s per kind.
    assert all(1 <= n <= seconds / 2.0 + 2 for n in lines.values()), lines


def test_image_flood_is_dropped_not_queued(graph, system, solver):
    """
    Check that an image flood at the tracker is dropped, not queued.

    200 Hz of full frames (with joint states) at a tracker built for 30 Hz: it takes the newest
    frame, drops the rest, and stays on time and in memory.  Measured here, apart from what the
    tracker reports: the round trip of each frame (published -> its observation received),
    first at 10 Hz, one frame at a time.  The tracker processes at least one flood frame per
    unhurried round trip (half of that as the bound: the round trip includes the transport,
    which overlaps the processing of the frame before), and the round trip's p95 under the
    flood stays within the spread measured over runs.  That the worker drops rather than
    queues is checked where it can be told apart, in
    test/nodes/test_nodes.py::test_a_worker_behind_takes_the_newest_frame_and_drops_the_rest:
    here the tracker keeps up with 200 Hz (a worker queueing every frame passed this test,
    1000 of 1000 frames answered, p95 8 ms, 2026-12-21).
    """
    proc, out = start('risley_tracker_node', 'tracker_node')
    try:
        values = diagnostic_values(graph, 'tracker')
        # When DDS took each observation in (its reception time): a probe that falls behind
        # its callbacks while it floods does not lengthen the round trip.
        received: dict[int, int] = {}  # frame stamp [ns] -> observation received [ns]
        graph.probe.create_subscription(
            TrackerObservation, '/tracker/observation',
            lambda m, info: received.setdefault(
                m.header.stamp.sec * NS + m.header.stamp.nanosec, info['received_timestamp']),
            QoSProfile(depth=1000),
        )
        images = graph.publisher(Image, '/camera/image_raw', 2)
        joints = graph.publisher(JointState, '/prisms/joint_states')
        s = solver.solve((0.1, 0.02, system.target_plane_z))
        frame = Renderer(system).render(s.theta1, s.theta2, (0.1, 0.02))
        graph.spin_for(1.0)
        sent_at: dict[int, float] = {}  # frame stamp [ns] = its publish time on the system clock

        def publish(rate, seconds):
            start, sent = time.monotonic(), 0
            while time.monotonic() - start < seconds:
                now = graph.now()
                stamp = now.to_msg()
                joints.publish(joint_state(stamp, [s.theta1, s.theta2], [0.0, 0.0]))
                images.publish(numpy_to_image(frame, 'mono8', stamp, 'camera'))
                sent_at[now.nanoseconds] = now.nanoseconds * 1e-9
                sent += 1
                graph.spin_for(max(0.0, start + sent / rate - time.monotonic()))
            return start, sent

        def round_trips(since, until):
            """Round trips [s] of the frames published between since and until [s]."""
            return sorted(
                received[ns] * 1e-9 - t
                for ns, t in sent_at.items()
                if since <= t < until and ns in received
            )

        t_slow = graph.now().nanoseconds * 1e-9
        publish(10.0, 3.0)
        graph.spin_for(0.5)
        unhurried = statistics.median(round_trips(t_slow, math.inf))
        before = rss_mb(proc.pid)
        seconds = 5.0
        t0 = graph.now().nanoseconds * 1e-9
        _, sent = publish(200.0, seconds)
        flooded = graph.now().nanoseconds * 1e-9
        graph.spin_for(1.5)
        after = rss_mb(proc.pid)
        alive = proc.poll() is None
    finally:
        code = finish(proc)
    trips = round_trips(t0, flooded)
    processed = len(trips)
    p95 = trips[int(0.95 * (processed - 1))] if trips else math.nan
    record_figure(
        'tracker_image_flood_200hz',
        sent=sent,
        processed=processed,
        dropped=values.get('dropped'),
        round_trip_10hz_ms=1e3 * unhurried,
        round_trip_p50_ms=1e3 * statistics.median(trips),
        round_trip_p95_ms=1e3 * p95,
        rss_growth_mb=after - before,
    )
    assert alive and code == 0, out.text()
    assert int(values['dropped']) > 0
    assert processed >= 0.5 * min(sent, seconds / unhurried), (processed, sent, unhurried)
    # p95 measured 21-49 ms over five runs with other work loading the 2 cores (load average 5;
    # the tracker's own latency p95 5.6 ms idle): bound their mean + 3 sd.
    assert p95 < 0.075, p95
    # Measured +22 MB idle, +34 MB with three other agents' work on the 2 cores: the shared-
    # memory pages of the frames in flight, not a queue.
    assert after - before < 50.0


def test_command_flood_leaves_the_control_cycle_on_time(tmp_path, graph):
    """
    Check that a command flood leaves the motor node's control cycle on time.

    Commands at about 2 kHz into a motor node process (commands keep-last 1, taken best effort):
    its 200 Hz cycle keeps its rate and the device watchdog never trips.
    """
    device = FakeDevice(str(tmp_path / 'stage'))
    proc, out = start('risley_motor_node', 'motor_node', '-p', f'serial.port:={device.link}')
    try:
        values = diagnostic_values(graph, 'motor')
        states = graph.collect(JointState, '/prisms/joint_states', 1000)
        pub = graph.publisher(PrismCommand, '/prisms/command', 1)
        assert graph.spin_until(lambda: len(states) > 50, 15.0), out.text()
        flood = PrismCommand()
        flood.prism1_angle, flood.prism2_angle = 0.2, -0.2
        sent, seconds = 0, 3.0
        spinner = threading.Thread(target=graph.spin_for, args=(seconds + 0.5,))
        spinner.start()  # the probe listens while this thread floods
        t0 = time.time()
        # The cycle as the device sees it: one SETPOINT a cycle (the probe's joint states may
        # lag, it shares this process with the flood).
        cycles = [device.requests.get(p.MessageType.SETPOINT, 0)]
        while time.time() - t0 < seconds:
            flood.header.stamp = graph.now().to_msg()
            pub.publish(flood)
            sent += 1
            time.sleep(0.0003)
        cycles.append(device.requests.get(p.MessageType.SETPOINT, 0))
        spinner.join()
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in states]
        during = [t for t in stamps if t0 + 0.5 <= t <= t0 + seconds]
        rate = (len(during) - 1) / (during[-1] - during[0])
        alive = proc.poll() is None
    finally:
        code = finish(proc)
        device.close()
    watchdog = int(values.get('watchdog_replies', '-1'))
    device_rate = (cycles[1] - cycles[0]) / seconds
    record_figure(
        'motor_node_command_flood',
        commands_per_s=sent / seconds,
        setpoints_per_s=device_rate,
        joint_state_rate_hz=rate,
        watchdog_trips=watchdog,
        commands_taken=values.get('commands'),
    )
    assert alive and code == 0, out.text()
    # The flood was one (measured 1170-3270 commands/s); the device got a SETPOINT each cycle
    # of 200 Hz (bound 150 Hz: 1.33x), never a watchdog trip.  The joint states the probe
    # received, in the flooding process: 142-199 Hz over six runs (mean - 3 sd: 98 Hz).
    assert sent / seconds > 500 and device_rate > 150 and watchdog == 0
    assert rate > 100
    assert states[-1][1].position == pytest.approx([0.2, -0.2], abs=1e-3)
