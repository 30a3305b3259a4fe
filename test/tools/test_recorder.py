"""
`risley record` and BagRecorder: rosbag2 MCAP bags written with rosbags, read back.

The bag is checked three ways: read back with rosbags (counts, order, field values),
its metadata.yaml (rosbag2 version 9, storage mcap, type hashes equal to the ones the
publishers announce in the graph), and the MCAP file itself walked record by record
(header, schemas, channels, chunks, data end, summary, footer, closing magic), which
is what a reader that stops at a truncated file would trip over.
"""

from collections import Counter
import os
import re
import shutil
import signal
import struct
import subprocess
import time

import cv2
import numpy as np
import pytest

pytestmark = pytest.mark.graph

rclpy = pytest.importorskip('rclpy')
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from risley_camera_node.camera_node import CameraNode  # noqa: E402
from risley_msgs.msg import PrismCommand, TrackerObservation  # noqa: E402
from risley_tools.recorder import (  # noqa: E402
    BagRecorder,
    make_typestore,
    read_bag,
    RecorderError,
)
from sensor_msgs.msg import Image, JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from suite import CONFIG, ROOT  # noqa: E402
import yaml  # noqa: E402

N = 20
PREFIX = f'/rec_test_{os.getpid()}'
TOPICS = {
    'string': f'{PREFIX}/chatter',
    'joints': f'{PREFIX}/joint_states',
    'command': f'{PREFIX}/prism_command',
    'observation': f'{PREFIX}/observation',
}
TYPES = {
    'string': 'std_msgs/msg/String',
    'joints': 'sensor_msgs/msg/JointState',
    'command': 'risley_msgs/msg/PrismCommand',
    'observation': 'risley_msgs/msg/TrackerObservation',
}
MAGIC = b'\x89MCAP0\r\n'


def _risley():
    exe = shutil.which('risley') or str(ROOT / 'install' / 'risley_core' / 'bin' / 'risley')
    assert os.path.exists(exe), 'the risley command is not installed; source env.sh'
    return exe


# --- an independent walk through the MCAP file -----------------------------------------
def _string(buf, pos):
    (n,) = struct.unpack_from('<I', buf, pos)
    return buf[pos + 4:pos + 4 + n].decode(), pos + 4 + n


def _records(buf, pos=0, end=None):
    end = len(buf) if end is None else end
    while pos < end:
        op = buf[pos]
        (length,) = struct.unpack_from('<Q', buf, pos + 1)
        assert pos + 9 + length <= end, 'record runs past the end of the file'
        yield op, buf[pos + 9:pos + 9 + length]
        pos += 9 + length


def walk_mcap(path):
    """
    Walk the records of the MCAP file at `path` and return what they hold.

    Top-level opcodes, schemas {id: (name, encoding)}, channels {id: (topic, encoding)}, messages
    per topic counted inside the chunks, and the footer's summary start.
    """
    data = path.read_bytes()
    assert data[:8] == MAGIC and data[-8:] == MAGIC, 'MCAP magic missing at the start or end'
    ops, schemas, channels, per_channel = [], {}, {}, Counter()
    summary_start = None
    for op, body in _records(data, 8, len(data) - 8):
        ops.append(op)
        if op == 0x03:  # Schema
            (sid,) = struct.unpack_from('<H', body)
            name, p = _string(body, 2)
            schemas[sid] = (name, _string(body, p)[0])
        elif op == 0x04:  # Channel
            cid, _sid = struct.unpack_from('<HH', body)
            topic, p = _string(body, 4)
            channels[cid] = (topic, _string(body, p)[0])
        elif op == 0x06:  # Chunk
            compression, p = _string(body, 28)
            assert compression == '', 'chunks are expected uncompressed'
            (size,) = struct.unpack_from('<Q', body, p)
            inner = body[p + 8:p + 8 + size]
            for iop, ibody in _records(inner):
                if iop == 0x03:
                    (sid,) = struct.unpack_from('<H', ibody)
                    name, q = _string(ibody, 2)
                    schemas[sid] = (name, _string(ibody, q)[0])
                elif iop == 0x04:
                    cid, _sid = struct.unpack_from('<HH', ibody)
                    topic, q = _string(ibody, 4)
                    channels[cid] = (topic, _string(ibody, q)[0])
                elif iop == 0x05:
                    per_channel[struct.unpack_from('<H', ibody)[0]] += 1
        elif op == 0x02:  # Footer
            summary_start = struct.unpack_from('<Q', body)[0]
    messages = Counter({channels[cid][0]: n for cid, n in per_channel.items()})
    return ops, schemas, channels, messages, summary_start


def check_bag(path, expected_counts):
    """metadata.yaml and the MCAP file agree with `expected_counts` {topic: n}; return metadata."""
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'mcap' and meta['version'] == 9
    assert meta['ros_distro'] == 'jazzy'  # the definitions and hashes are Jazzy's
    files = meta['relative_file_paths']
    assert files == [f'{path.name}.mcap'] and (path / files[0]).is_file()
    counts = {
        t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']
    }
    for topic, n in expected_counts.items():
        assert counts.get(topic) == n, (topic, counts)
    assert meta['message_count'] == sum(counts.values())
    ops, schemas, channels, messages, summary_start = walk_mcap(path / files[0])
    assert ops[0] == 0x01 and ops[-1] == 0x02 and 0x0F in ops  # header ... data end ... footer
    assert summary_start > 0  # summary (statistics, indexes) present: the bag was closed
    assert {enc for _, enc in schemas.values()} <= {'ros2msg'}
    assert {enc for _, enc in channels.values()} <= {'cdr'}
    for topic, n in counts.items():
        assert messages[topic] == n, (topic, messages)
    return meta


# --- fixtures ---------------------------------------------------------------------------
class Talker:
    """Publishers of the four test topics on a node of `context`."""

    def __init__(self, context):
        self.node = rclpy.create_node('recorder_test_talker', context=context)
        qos = QoSProfile(depth=100)
        self.pubs = {
            key: self.node.create_publisher(cls, TOPICS[key], qos)
            for key, cls in (
                ('string', String),
                ('joints', JointState),
                ('command', PrismCommand),
                ('observation', TrackerObservation),
            )
        }

    def matched(self, keys=('string', 'joints', 'command')):
        return all(self.pubs[k].get_subscription_count() > 0 for k in keys)

    def publish(self, i, text=None):
        self.pubs['string'].publish(String(data=text or f'message {i}'))
        joints = JointState(
            name=['prism1', 'prism2'], position=[0.1 * i, -0.2 * i], velocity=[1.0, 2.0]
        )
        joints.header.stamp.sec, joints.header.frame_id = 1000 + i, 'prisms'
        self.pubs['joints'].publish(joints)
        self.pubs['command'].publish(
            PrismCommand(
                prism1_angle=0.5 * i,
                prism2_angle=7.0 + i,
                prism1_velocity=-1.0,
                prism2_velocity=float(i),
            )
        )


def _spin_until(executor, predicate, timeout):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def _check_values(bag, n, numbered_only=False):
    """Assert the String, JointState and PrismCommand messages 0..n-1 are in the bag, in order."""
    by_topic = {key: [] for key in ('string', 'joints', 'command')}
    stamps = []
    names = {v: k for k, v in TOPICS.items()}
    for topic, stamp, msg in read_bag(bag, [TOPICS[k] for k in by_topic]):
        by_topic[names[topic]].append(msg)
        stamps.append(stamp)
    assert stamps == sorted(stamps)
    strings = [m.data for m in by_topic['string']]
    if numbered_only:  # before the numbered ones: "warm-up" messages (values of message 0)
        assert all(s == 'warm-up' for s in strings[:-n])
        by_topic = {key: msgs[-n:] for key, msgs in by_topic.items()}
        strings = strings[-n:]
    assert strings == [f'message {i}' for i in range(n)]
    assert len(by_topic['joints']) == len(by_topic['command']) == n
    for i, (joints, command) in enumerate(
        zip(by_topic['joints'], by_topic['command'], strict=True)
    ):
        assert list(joints.name) == ['prism1', 'prism2']
        assert list(joints.position) == pytest.approx([0.1 * i, -0.2 * i], abs=1e-15)
        assert list(joints.velocity) == [1.0, 2.0] and len(joints.effort) == 0
        assert (joints.header.stamp.sec, joints.header.frame_id) == (1000 + i, 'prisms')
        assert (command.prism1_angle, command.prism2_angle) == (0.5 * i, 7.0 + i)
        assert (command.prism1_velocity, command.prism2_velocity) == (-1.0, float(i))


# --- in process -------------------------------------------------------------------------
def test_bag_recorder_in_process_records_all_messages_in_order(context, tmp_path):
    talker = Talker(context)
    recorder_node = rclpy.create_node('recorder_test_recorder', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(talker.node)
    executor.add_node(recorder_node)
    bag = tmp_path / 'inproc'
    before = time.time_ns()
    recorder = BagRecorder(recorder_node, bag, list(TOPICS.values()), depth=100)
    try:
        assert _spin_until(
            executor, lambda: not recorder.missing and talker.matched(TOPICS), 10.0
        ), f'not subscribed: {recorder.missing}'
        assert recorder.types == {TOPICS[k]: TYPES[k] for k in TOPICS}
        graph_hashes = {
            t: str(recorder_node.get_publishers_info_by_topic(t)[0].topic_type_hash)
            for t in TOPICS.values()
        }
        for i in range(N):
            talker.publish(i)
            executor.spin_once(timeout_sec=0.0)
        observation = TrackerObservation(
            detected=True,
            u=700.25,
            v=-3.5,
            status=TrackerObservation.STATUS_LOST,
            status_text='lost it',
            solver_iterations=7,
        )
        observation.target_point.x = 0.125
        talker.pubs['observation'].publish(observation)
        expected = {
            TOPICS['string']: N,
            TOPICS['joints']: N,
            TOPICS['command']: N,
            TOPICS['observation']: 1,
        }
        assert _spin_until(executor, lambda: recorder.counts == expected, 10.0), recorder.counts
    finally:
        recorder.close()
        recorder.close()  # idempotent
        executor.shutdown()
        recorder_node.destroy_node()
        talker.node.destroy_node()
    after = time.time_ns()
    meta = check_bag(bag, expected)
    hashes = {
        t['topic_metadata']['name']: t['topic_metadata']['type_description_hash']
        for t in meta['topics_with_message_count']
    }
    assert hashes == graph_hashes  # the definitions found here are the publishers' types
    qos = meta['topics_with_message_count'][0]['topic_metadata']['offered_qos_profiles']
    assert qos and qos[0]['reliability'] == 'reliable'
    _check_values(bag, N)
    stamps = [stamp for _, stamp, _ in read_bag(bag)]
    assert before <= min(stamps) <= max(stamps) <= after  # receive times
    ((topic, _, obs),) = list(read_bag(bag, [TOPICS['observation']]))
    assert (obs.detected, obs.u, obs.v, obs.status, obs.status_text, obs.solver_iterations) == (
        True,
        700.25,
        -3.5,
        3,
        'lost it',
        7,
    )
    assert obs.target_point.x == 0.125
    assert list(read_bag(bag, ['/not/in/the/bag'])) == []


def test_camera_images_recorded_and_read_back(tmp_path):
    frames = [
        np.random.default_rng(i).integers(0, 256, (48, 64), dtype=np.uint8) for i in range(3)
    ]
    for i, frame in enumerate(frames):
        cv2.imwrite(str(tmp_path / f'f{i}.png'), frame)
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(CONFIG)])
    executor = SingleThreadedExecutor(context=ctx)
    node = rclpy.create_node('recorder_test_camera_recorder', context=ctx)
    camera = CameraNode(
        context=ctx,
        parameter_overrides=[
            Parameter('camera.source', value=str(tmp_path)),
            Parameter('camera.loop', value=True),
            Parameter('camera.width', value=64),
            Parameter('camera.height', value=48),
            Parameter('camera.principal_point', value=[31.5, 23.5]),
        ],
    )
    executor.add_node(camera)
    executor.add_node(node)
    bag = tmp_path / 'camera_bag'
    recorder = BagRecorder(node, bag, ['/camera/image_raw', '/camera/camera_info'])
    try:
        assert _spin_until(
            executor, lambda: min(recorder.counts.values(), default=0) >= 6, 10.0
        ), recorder.counts
    finally:
        recorder.close()
        executor.shutdown()
        camera.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    meta = check_bag(bag, dict(recorder.counts))
    types = {
        t['topic_metadata']['name']: t['topic_metadata']['type']
        for t in meta['topics_with_message_count']
    }
    assert types == {
        '/camera/image_raw': 'sensor_msgs/msg/Image',
        '/camera/camera_info': 'sensor_msgs/msg/CameraInfo',
    }
    images = [m for _, _, m in read_bag(bag, ['/camera/image_raw'])]
    assert len(images) == recorder.counts['/camera/image_raw']
    for msg in images:
        assert (msg.width, msg.height, msg.encoding, msg.step) == (64, 48, 'mono8', 64)
        pixels = np.asarray(msg.data).reshape(48, 64)
        assert sum(np.array_equal(pixels, f) for f in frames) == 1
    (_, _, info), *_ = read_bag(bag, ['/camera/camera_info'])
    assert info.k[0] == pytest.approx(0.016 / 6.45e-6) and info.distortion_model == 'plumb_bob'


def test_typestore_holds_the_risley_messages():
    store = make_typestore()
    for name in ('risley_msgs/msg/PrismCommand', 'risley_msgs/msg/TrackerObservation'):
        assert name in store.fielddefs
    fields = [f for f, _ in store.fielddefs['risley_msgs/msg/PrismCommand'][1]]
    assert fields == [
        'header',
        'prism1_angle',
        'prism2_angle',
        'prism1_velocity',
        'prism2_velocity',
    ]


def test_bag_recorder_refuses_an_existing_directory(context, tmp_path):
    node = rclpy.create_node('recorder_test_exists', context=context)
    try:
        with pytest.raises(RecorderError, match='exists'):
            BagRecorder(node, tmp_path, ['/x'])
    finally:
        node.destroy_node()


# --- the risley record command ----------------------------------------------------------
def _record(*args):
    return subprocess.Popen(
        [_risley(), 'record', *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=os.environ.copy(),
    )


def _finish(proc, timeout=20.0):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f'risley record did not exit within {timeout} s:\n{out}{err}')
    return proc.returncode, out + err


@pytest.fixture
def talker():
    ctx = Context()
    rclpy.init(context=ctx)
    t = Talker(ctx)
    yield t
    t.node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _warm_up(talker, proc, timeout=15.0):
    """Publish warm-up messages until the recorder process has subscribed to all topics."""
    deadline = time.monotonic() + timeout
    while not talker.matched() and time.monotonic() < deadline and proc.poll() is None:
        talker.publish(0, text='warm-up')
        time.sleep(0.05)
    assert talker.matched(), (
        'risley record never subscribed: '
        f'{_finish(proc) if proc.poll() is not None else "still running"}'
    )


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM])
def test_risley_record_stops_on_a_signal_and_closes_the_bag(talker, tmp_path, stop):
    bag = tmp_path / 'sig'
    proc = _record(
        '-o', str(bag), '--topics', TOPICS['string'], TOPICS['joints'], TOPICS['command']
    )
    try:
        _warm_up(talker, proc)
        for i in range(N):
            talker.publish(i)
            time.sleep(0.005)
        time.sleep(0.5)  # let the last ones arrive
        proc.send_signal(stop)
        code, text = _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0, text
    assert 'Traceback' not in text
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {
        t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']
    }
    check_bag(bag, counts)
    _check_values(bag, N, numbered_only=True)
    assert f'{bag}: {meta["message_count"]} messages' in text


def test_risley_record_all_for_a_duration(talker, tmp_path):
    bag = tmp_path / 'all'
    start = time.monotonic()
    proc = _record('-o', str(bag), '--all', '--duration', '3')
    try:
        while proc.poll() is None and time.monotonic() - start < 20.0:
            talker.publish(0, text='warm-up')
            time.sleep(0.05)
        code, text = _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0, text
    assert time.monotonic() - start < 15.0
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {
        t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']
    }
    assert {TOPICS['string'], TOPICS['joints'], TOPICS['command']} <= set(counts)
    assert counts[TOPICS['string']] > 5
    assert not any('/_' in t for t in counts)  # hidden topics are left out
    assert meta['duration']['nanoseconds'] <= 3.0e9
    check_bag(bag, counts)
    assert {m.data for _, _, m in read_bag(bag, [TOPICS['string']])} == {'warm-up'}


def test_risley_record_names_a_topic_that_never_appears(tmp_path):
    bag = tmp_path / 'missing'
    start = time.monotonic()
    code, text = _finish(_record('-o', str(bag), '--topics', f'{PREFIX}/nobody', '--wait', '1'))
    assert code == 1, text
    assert f'{PREFIX}/nobody' in text and 'within 1 s' in text
    assert time.monotonic() - start < 10.0
    check_bag(bag, {})  # still a valid, empty bag


@pytest.mark.graph
def test_risley_record_counts_what_a_shallow_publisher_lost_to_it(tmp_path):
    """
    Stop the recorder (SIGSTOP) while a reliable publisher of depth 1 sends 1 MB frames.

    The publisher overwrites what the stopped recorder has not acknowledged; resumed, the
    middleware reports those lost (`BagRecorder.lost`) and `risley record` says how many.
    """
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('shallow_publisher', context=ctx)
    topic = f'{PREFIX}/frames'
    pub = node.create_publisher(Image, topic, QoSProfile(depth=1))
    frame = Image(height=1, width=1_000_000, step=1_000_000, encoding='mono8',
                  data=bytes(1_000_000))
    sent = 0

    def send(count):
        nonlocal sent
        for _ in range(count):
            sent += 1
            frame.header.stamp.sec = sent
            pub.publish(frame)
            time.sleep(1 / 30)

    bag = tmp_path / 'lost'
    proc = _record('-o', str(bag), '--topics', topic)
    try:
        deadline = time.monotonic() + 15.0
        while (pub.get_subscription_count() < 1 and time.monotonic() < deadline
               and proc.poll() is None):
            time.sleep(0.05)
        assert pub.get_subscription_count() == 1, 'risley record never subscribed'
        send(5)
        proc.send_signal(signal.SIGSTOP)
        try:
            send(30)
        finally:
            proc.send_signal(signal.SIGCONT)
        send(5)
        time.sleep(1.0)  # the last ones arrive, the losses are reported
        proc.send_signal(signal.SIGINT)
        code, text = _finish(proc)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)
            proc.kill()
            proc.wait()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert code == 0, text
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    found = re.search(rf'{re.escape(topic)}: (\d+) \((\d+) lost\)', text)
    assert found, text
    written, lost = int(found[1]), int(found[2])
    assert written == meta['message_count']
    # Measured over 8 runs (loaded machine): 14-30 lost of the 30 sent while stopped,
    # written + lost 32-40 of the 40 (the rest were replaced in the recorder's own queue of
    # 10 as it caught up, which the middleware does not report); bound half the least.
    assert lost >= 7 and written + lost <= sent, (written, lost, sent)


def test_risley_record_refuses_an_existing_output(tmp_path):
    code, text = _finish(_record('-o', str(tmp_path), '--all', '--duration', '1'))
    assert code == 2 and 'exists already' in text and str(tmp_path) in text, text


def test_risley_record_needs_topics_or_all():
    code, text = _finish(_record('-o', '/tmp/never_written_by_this_test'))
    assert code == 2 and '--topics' in text and '--all' in text, text
    assert not os.path.exists('/tmp/never_written_by_this_test')


def test_calibration_offline_from_a_recorded_bag(context, tmp_path):
    """
    Check `risley calibrate --bag` offline, from a recorded bag.

    Observations recorded as the tracker publishes them (/tracker/observation, with /sim/target
    for the known positions) through the recorder, read back, the at-rest frames selected, the
    fit recovering the bench.
    """
    from geometry_msgs.msg import PointStamped
    from risley_core import calibration as cal
    from risley_core.config import load_system
    from risley_core.optics import perturbed
    from risley_tools.calibrate import observations_from_bag

    nominal = load_system(CONFIG)
    true = perturbed(
        nominal, focal_length=0.048e-3, principal_point=(2.0, -1.5), target_distance=2e-3
    )
    offsets = (np.radians(0.05), np.radians(-0.04))
    targets = ((0.06, 0.0), (-0.055, 0.095), (-0.075, -0.13))
    plan = cal.orientations(nominal, targets, 9)
    node = rclpy.create_node('calibration_bag_writer', context=context)
    pub_obs = node.create_publisher(
        TrackerObservation, '/tracker/observation', QoSProfile(depth=1000)
    )
    pub_target = node.create_publisher(PointStamped, '/sim/target', QoSProfile(depth=1000))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    bag = tmp_path / 'calibration_bag'
    recorder = BagRecorder(node, bag, ['/tracker/observation', '/sim/target'], depth=1000)
    rng = np.random.default_rng(5)
    frames = at_rest = 0
    try:
        assert _spin_until(executor, lambda: not recorder.missing, 10.0), recorder.missing
        for q in plan:
            # Three frames at rest per orientation; the first one counts as arriving.
            seen = cal.synthesize(true, offsets, targets, [q, q, q], noise=0.1, rng=rng)
            at_rest += max(0, len(seen) - 1)
            for obs in seen:
                frames += 1
                stamp = rclpy.time.Time(nanoseconds=frames * 33_000_000).to_msg()
                m = TrackerObservation(
                    detected=True,
                    u=obs.u,
                    v=obs.v,
                    prism1_angle=obs.theta1,
                    prism2_angle=obs.theta2,
                )
                m.header.stamp = stamp
                t = PointStamped()
                t.header.stamp = stamp
                t.point.x, t.point.y = targets[obs.target]
                pub_obs.publish(m)
                pub_target.publish(t)
                executor.spin_once(timeout_sec=0.0)
        expected = {'/tracker/observation': frames, '/sim/target': frames}
        assert _spin_until(executor, lambda: recorder.counts == expected, 10.0), recorder.counts
    finally:
        recorder.close()
        executor.shutdown()
        node.destroy_node()
    observations, positions = observations_from_bag(bag, nominal, sim_targets=True)
    assert sorted(positions) == sorted(targets)
    assert len(observations) == at_rest > 80  # the first frame at each orientation is not at rest
    result = cal.fit(observations, positions, nominal)
    z = result.z_scores(cal.parameter_vector(true, offsets))
    assert np.all(np.abs(z[list(result.free)]) < 3.0), dict(zip(result.names, np.round(z, 2)))
    se = dict(zip(result.names, result.standard_error))
    assert se['principal_point_x'] < 0.05 and se['encoder_offset1'] < np.radians(0.01)


def test_topics_given_with_their_types_are_recorded_from_the_first_message(context, tmp_path):
    """Subscribe to typed topics before any publisher exists; record every message sent."""
    from std_msgs.msg import String

    node = rclpy.create_node('recorder_test_typed', context=context)
    talker = rclpy.create_node('recorder_test_typed_talker', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(talker)
    bag = tmp_path / 'typed'
    recorder = BagRecorder(node, bag, ['/typed'], depth=N, types={'/typed': 'std_msgs/msg/String'})
    try:
        assert recorder.types == {'/typed': 'std_msgs/msg/String'} and not recorder.missing
        pub = talker.create_publisher(String, '/typed', N)  # keeps the whole burst
        assert _spin_until(executor, lambda: pub.get_subscription_count() == 1, 10.0)
        for i in range(N):
            pub.publish(String(data=str(i)))
        assert _spin_until(executor, lambda: recorder.counts == {'/typed': N}, 10.0), (
            recorder.counts
        )
    finally:
        recorder.close()
        executor.shutdown()
        node.destroy_node()
        talker.destroy_node()
    assert [m.data for _, _, m in read_bag(bag)] == [str(i) for i in range(N)]
    # The channel was added at the first message: the bag names the publisher's QoS as the
    # graph tells it (discovery carries no depth), not the recorder's subscription.
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    ((offered,),) = [t['topic_metadata']['offered_qos_profiles']
                     for t in meta['topics_with_message_count']]
    assert (offered['reliability'], offered['history'], offered['depth']) == (
        'reliable', 'unknown', 0)


def test_a_typed_topic_without_messages_is_in_the_bag_with_the_recorders_profile(
    context, tmp_path
):
    """Name the subscription's profile for a typed topic that never had a publisher."""
    node = rclpy.create_node('recorder_test_typed_silent', context=context)
    bag = tmp_path / 'silent'
    recorder = BagRecorder(node, bag, ['/silent'], depth=7,
                           types={'/silent': 'std_msgs/msg/String'})
    recorder.close()
    node.destroy_node()
    meta = check_bag(bag, {'/silent': 0})
    ((offered,),) = [t['topic_metadata']['offered_qos_profiles']
                     for t in meta['topics_with_message_count']]
    assert (offered['reliability'], offered['history'], offered['depth']) == (
        'reliable', 'keep_last', 7)
