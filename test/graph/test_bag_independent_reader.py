"""
A bag the recorder wrote of the running sim graph, read with `mcap` + `mcap-ros2-support` only.

The recorder writes with the rosbags library; this reads with Foxglove's MCAP reader and its
ROS 2 decoder (each message decoded from the ``ros2msg`` schema stored in the file) and checks
what a rosbag2 Jazzy reader relies on: the summary (cdr channels, ros2msg schemas, message
counts), every message of every topic decodes and equals what rclpy received of it in the
same run, header stamps and receive times are plausible, and metadata.yaml agrees with the
MCAP file.  Nothing of rosbags or of the project reads the bag here.
"""

import array
import hashlib
import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from risley_msgs.msg import PrismCommand, TrackerObservation
from risley_tools.launcher import Graph
from risley_tools.recorder import BagRecorder
from sensor_msgs.msg import CameraInfo, Image, JointState
from suite import CONFIG
import yaml

pytestmark = pytest.mark.graph

NS = 1_000_000_000
# Every topic of the sim graph but /clock (off by default): topic -> (type, rclpy class).
TOPICS = {
    '/camera/image_raw': ('sensor_msgs/msg/Image', Image),
    '/camera/camera_info': ('sensor_msgs/msg/CameraInfo', CameraInfo),
    '/prisms/joint_states': ('sensor_msgs/msg/JointState', JointState),
    '/prisms/command': ('risley_msgs/msg/PrismCommand', PrismCommand),
    '/tracker/observation': ('risley_msgs/msg/TrackerObservation', TrackerObservation),
    '/sim/target': ('geometry_msgs/msg/PointStamped', PointStamped),
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', DiagnosticArray),
}
FRAMES = 60  # images to record (2 s at 30 Hz)
QOS_KEYS = {
    'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
    'liveliness_lease_duration', 'avoid_ros_namespace_conventions',
}


def _stamp_ns(msg):
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def _digest(data) -> str:
    return hashlib.sha256(bytes(data)).hexdigest()


def differences(decoded, received, path='msg'):
    """
    Return where a message decoded from the bag differs from the rclpy message received.

    Walk every field of the rclpy message by name (a field the decoded one lacks is a
    difference); floats are compared exactly (CDR keeps them bit for bit), NaN equal to NaN.
    """
    if hasattr(received, 'get_fields_and_field_types'):
        out = []
        for name in received.get_fields_and_field_types():
            if not hasattr(decoded, name):
                out.append(f'{path}.{name} missing')
                continue
            out += differences(getattr(decoded, name), getattr(received, name), f'{path}.{name}')
        return out
    if isinstance(received, (bytes, array.array)) and (
        isinstance(received, bytes) or received.typecode == 'B'
    ):
        ok = bytes(decoded if not isinstance(decoded, int) else [decoded]) == bytes(received)
        return [] if ok else [f'{path}: {decoded!r} != {received!r}']
    if isinstance(received, (list, tuple, array.array)) or hasattr(received, 'tolist'):
        received = list(received.tolist() if hasattr(received, 'tolist') else received)
        decoded = list(decoded)
        if len(decoded) != len(received):
            return [f'{path}: {len(decoded)} elements != {len(received)}']
        out = []
        for i, (d, r) in enumerate(zip(decoded, received, strict=True)):
            out += differences(d, r, f'{path}[{i}]')
        return out
    if isinstance(received, float) and math.isnan(received):
        return [] if isinstance(decoded, float) and math.isnan(decoded) else [f'{path}: not NaN']
    return [] if decoded == received and type(decoded) is type(received) else [
        f'{path}: {decoded!r} ({type(decoded).__name__}) != {received!r}'
    ]


class Probe:
    """The recorder and, beside it in one node, rclpy subscriptions keeping what arrives."""

    def __init__(self, bag):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('bag_reader_test', context=self.context)
        # As `risley experiment` records: subscribed with the types, before the graph runs.
        self.recorder = BagRecorder(
            self.node, bag, list(TOPICS), depth=300,
            types={t: msgtype for t, (msgtype, _) in TOPICS.items()},
        )
        self.received = {topic: {} for topic in TOPICS}
        self.lost = {topic: 0 for topic in TOPICS}  # what the middleware reports lost
        self.offered = {}
        for topic, (_, cls) in TOPICS.items():
            self.node.create_subscription(
                cls, topic, lambda m, topic=topic: self._keep(topic, m), QoSProfile(depth=300),
                event_callbacks=SubscriptionEventCallbacks(
                    message_lost=lambda info, topic=topic: self._lose(topic, info)),
            )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _keep(self, topic, msg):
        digest = None
        if topic == '/camera/image_raw':  # 1.4 MB each: the pixels are compared by digest
            digest, msg.data = _digest(msg.data), []
        self.received[topic].setdefault(_stamp_ns(msg), []).append((msg, digest))

    def _lose(self, topic, info):
        self.lost[topic] += info.total_count_change

    def count(self):
        """Return the messages received so far, by the recorder and by rclpy."""
        return (sum(self.recorder.counts.values()),
                sum(len(v) for stamps in self.received.values() for v in stamps.values()))

    def drain(self, quiet=0.5, limit=10.0):
        """Spin on until nothing has arrived for `quiet` s: the last messages in flight."""
        last, since, deadline = self.count(), time.monotonic(), time.monotonic() + limit
        while time.monotonic() < deadline:
            time.sleep(0.05)
            now = self.count()
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since >= quiet:
                return

    def note_publishers(self):
        """Keep the QoS each topic's publishers offer, as the graph says."""
        for topic in TOPICS:
            self.offered[topic] = [
                p.qos_profile for p in self.node.get_publishers_info_by_topic(topic)
            ]

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.recorder.close()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """Record the sim graph (sim + tracker) for FRAMES frames; return (bag, probe)."""
    out = tmp_path_factory.mktemp('independent_reader')
    bag = out / 'bag'
    probe = Probe(bag)
    try:
        graph = Graph('sim', [str(CONFIG)], echo=False, log_dir=str(out / 'logs'))
        try:
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and not (
                probe.recorder.counts.get('/camera/image_raw', 0) >= FRAMES
                and probe.recorder.counts.get('/tracker/observation', 0) >= FRAMES // 2
            ):
                assert not graph.failed(), ''.join(graph.failed()[0].lines)
                time.sleep(0.1)
            probe.note_publishers()
        finally:
            codes = graph.stop()
        # Both subscriptions are spun by one executor: stopping it with messages queued
        # would leave some taken by one and not the other.
        probe.drain()
    finally:
        probe.close()
    assert all(c in (0, -2, 130) for c in codes.values()), codes
    assert probe.recorder.counts['/camera/image_raw'] >= FRAMES, probe.recorder.counts
    return bag, probe


def read(bag):
    """Return (summary, [(schema, channel, message, decoded)] in file order) of the bag."""
    (path,) = bag.glob('*.mcap')
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        # Every message decoded; a decode failure raises and fails the test.
        messages = list(reader.iter_decoded_messages(log_time_order=False))
    return summary, messages


def metadata(bag):
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def test_the_summary_names_cdr_channels_ros2msg_schemas_and_the_counts(run):
    bag, probe = run
    summary, messages = read(bag)
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(TOPICS)
    for topic, channel in channels.items():
        assert channel.message_encoding == 'cdr', topic
        schema = summary.schemas[channel.schema_id]
        assert (schema.name, schema.encoding) == (TOPICS[topic][0], 'ros2msg'), topic
        assert schema.data.decode().strip(), topic
    stats = summary.statistics
    counted = {topic: 0 for topic in TOPICS}
    for _, channel, _, _ in messages:
        counted[channel.topic] += 1
    assert {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()} == (
        counted
    )
    assert counted == probe.recorder.counts
    assert stats.message_count == len(messages) == sum(counted.values())
    assert stats.channel_count == len(TOPICS)
    assert min(counted.values()) > 0, counted  # every topic of the graph was recorded


def test_metadata_yaml_is_what_a_rosbag2_jazzy_reader_needs_and_agrees_with_the_mcap(run):
    bag, probe = run
    summary, messages = read(bag)
    meta = metadata(bag)
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['ros_distro'] == 'jazzy'
    (name,) = meta['relative_file_paths']
    assert (bag / name).is_file() and name.endswith('.mcap')
    stats = summary.statistics
    log_times = [m.log_time for _, _, m, _ in messages]
    assert (stats.message_start_time, stats.message_end_time) == (min(log_times), max(log_times))
    assert meta['starting_time']['nanoseconds_since_epoch'] == stats.message_start_time
    assert meta['duration']['nanoseconds'] == stats.message_end_time - stats.message_start_time
    assert meta['message_count'] == stats.message_count
    (file,) = meta['files']
    assert file['path'] == name and file['message_count'] == stats.message_count
    assert file['starting_time'] == meta['starting_time'] and file['duration'] == meta['duration']
    assert meta['compression_format'] == '' and meta['compression_mode'] == ''
    # The copy of the metadata inside the MCAP file (rosbag2's `rosbag2` metadata record,
    # read when the .mcap is opened alone) is the same, distro included.
    with open(bag / name, 'rb') as f:
        (record,) = [r for r in make_reader(f).iter_metadata() if r.name == 'rosbag2']
    assert yaml.safe_load(record.metadata['serialized_metadata']) == meta
    channels = {c.topic: c for c in summary.channels.values()}
    counts = {channels[t].topic: 0 for t in channels}
    for _, channel, _, _ in messages:
        counts[channel.topic] += 1
    assert len(meta['topics_with_message_count']) == len(TOPICS)
    for entry in meta['topics_with_message_count']:
        topic = entry['topic_metadata']
        channel = channels[topic['name']]
        assert entry['message_count'] == counts[topic['name']], topic['name']
        assert topic['type'] == summary.schemas[channel.schema_id].name == TOPICS[topic['name']][0]
        assert topic['serialization_format'] == channel.message_encoding == 'cdr'
        assert topic['type_description_hash'].startswith('RIHS01_')
        # rosbag2 writes the hash into the channel too, and reads it from there.
        assert channel.metadata.get('topic_type_hash') == topic['type_description_hash']
        profiles = topic['offered_qos_profiles']
        assert profiles and all(set(p) == QOS_KEYS for p in profiles), profiles
        assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == profiles
        # The publishers' own profiles, not the recorder's subscription (the kinds: one
        # publisher of /diagnostics may have been discovered after the first message).
        offered = probe.offered[topic['name']]
        assert offered, topic['name']
        assert {(p['reliability'], p['durability'], p['history'], p['depth'])
                for p in profiles} == {
            (q.reliability.name.lower(), q.durability.name.lower(), q.history.name.lower(),
             q.depth) for q in offered}, (topic['name'], profiles)
    # Every risley publisher is reliable and volatile (sim_node.py, topics.py).  Discovery
    # does not carry the history depth: as in a `ros2 bag record` bag, the graph's
    # `unknown`, 0, never the recorder's own subscription (keep_last 300).
    for entry in meta['topics_with_message_count']:
        for p in entry['topic_metadata']['offered_qos_profiles']:
            assert (p['reliability'], p['durability']) == ('reliable', 'volatile'), entry
            assert (p['history'], p['depth']) != ('keep_last', 300), entry


def _mismatch(topic, decoded, received, digest):
    """Return how the bag's message differs from one rclpy received (empty: equal)."""
    if topic != '/camera/image_raw':
        return differences(decoded, received)
    diff = [d for d in differences(decoded, received) if not d.startswith('msg.data')]
    return diff + (['msg.data differs'] if _digest(decoded.data) != digest else [])


def test_every_message_in_the_bag_is_one_rclpy_received_and_none_is_missing(run):
    """
    Match the bag's messages one to one with what rclpy received of every topic.

    Both subscriptions are reliable, deep (300) and made before the graph starts, in one
    node spun until nothing is in flight: they see the same messages, so none is skipped.
    The middleware reports a message a publisher dropped before either acknowledged it (the
    sim's image history is 2 deep, its camera info 10, the tracker's command 1: on a starved
    machine a frame can go before it is received).  Such a loss is the graph's, reported
    alike to both subscriptions: the recorder must count the same (`BagRecorder.lost`) and
    lose nothing of its own.
    """
    bag, probe = run
    _, messages = read(bag)
    pool = {topic: {stamp: list(v) for stamp, v in probe.received[topic].items()}
            for topic in TOPICS}
    for _, channel, _message, decoded in messages:
        topic, stamp = channel.topic, _stamp_ns(decoded)
        candidates = pool[topic].get(stamp, [])
        found = [_mismatch(topic, decoded, r, digest) for r, digest in candidates]
        if [] not in found:
            pytest.fail(f'{topic} at {stamp} is in the bag but ' + (
                f'unlike what rclpy received: {found[0][:5]}' if found
                else 'rclpy received no message of that stamp'))
        del candidates[found.index([])]
    left = {topic: sorted(s for s, v in stamps.items() for _ in v)
            for topic, stamps in pool.items()}
    missing = {topic: stamps for topic, stamps in left.items() if stamps}
    assert not missing, ('received by rclpy, not in the bag', {
        topic: (len(stamps), stamps[:3], probe.recorder.counts[topic])
        for topic, stamps in missing.items()})
    # Measured: none lost in 8 of 9 runs; in one, at a load average of 8 on 2 cores, 9
    # images, 6 camera infos, 6 targets, 2 commands, the same to both.
    assert probe.recorder.lost == probe.lost, (probe.recorder.lost, probe.lost)


def test_decoded_content_is_the_graphs(run, system):
    bag, probe = run
    _, messages = read(bag)
    by_topic = {topic: [] for topic in TOPICS}
    for _, channel, message, decoded in messages:
        by_topic[channel.topic].append((message, decoded))
    camera = system.camera
    image_stamps = set()
    for _, image in by_topic['/camera/image_raw']:
        assert (image.width, image.height) == (camera.width, camera.height)
        assert (image.encoding, image.step, image.is_bigendian) == ('mono8', camera.width, 0)
        assert len(image.data) == image.step * image.height
        image_stamps.add(_stamp_ns(image))
    assert len({_digest(i.data) for _, i in by_topic['/camera/image_raw']}) > 1  # noisy frames
    for _, info in by_topic['/camera/camera_info']:
        assert (info.width, info.height) == (camera.width, camera.height)
        assert info.k[0] == pytest.approx(camera.focal_length / camera.pixel_size)
    # CameraInfo and the truth carry the stamp of their frame, whose image is in the bag
    # unless the middleware reported it lost (test above) -- or it is the last: the sim
    # stopped while its 1.4 MB went out (the truth goes before the frame is rendered, the
    # camera info after the image, in one datagram) -- or it came before the recorder's image
    # subscription was matched (a fresh-clone CI run: the first camera info, 0 images lost,
    # its image not recorded): stamps before the bag's first image are not counted.
    lost = probe.recorder.lost['/camera/image_raw']
    first_image = min(image_stamps)
    for topic in ('/camera/camera_info', '/sim/target'):
        stamps = [_stamp_ns(m) for _, m in by_topic[topic]]
        alone = [i for i, s in enumerate(stamps[:-1]) if s not in image_stamps and s > first_image]
        assert len(alone) <= lost, (topic, alone, lost, len(stamps))
    for _, joints in by_topic['/prisms/joint_states']:
        assert list(joints.name) == ['prism1', 'prism2']
        assert len(joints.position) == len(joints.velocity) == 2
        assert all(math.isfinite(x) for x in [*joints.position, *joints.velocity])
    for _, target in by_topic['/sim/target']:
        assert target.header.frame_id == 'prism'
        assert target.point.z == pytest.approx(system.target_plane_z)
    statuses = {
        TrackerObservation.STATUS_OK, TrackerObservation.STATUS_BLIND_ZONE,
        TrackerObservation.STATUS_OUT_OF_RANGE, TrackerObservation.STATUS_LOST,
        TrackerObservation.STATUS_SEARCHING,
    }
    observed = by_topic['/tracker/observation']
    for message, obs in observed:
        assert obs.status in statuses and obs.status_text
        assert 0.0 < obs.latency < 1.0
        assert math.isfinite(obs.prism1_angle) and math.isfinite(obs.prism2_angle)
        # Published `latency` after the exposure it is stamped with, received after that.
        assert message.log_time >= _stamp_ns(obs) + int(obs.latency * NS) - 1000
        assert message.log_time - _stamp_ns(obs) < NS
    detected = [o for _, o in observed if o.detected]
    assert detected and any(o.status == TrackerObservation.STATUS_OK for o in detected)
    for o in detected:
        assert 0.0 <= o.u < camera.width and 0.0 <= o.v < camera.height
        assert o.error == pytest.approx(math.hypot(o.error_u, o.error_v))
        assert o.target_point.z == pytest.approx(system.target_plane_z, abs=1e-6)
    for message, command in by_topic['/prisms/command']:
        assert command.header.frame_id == 'prism'
        values = (command.prism1_angle, command.prism2_angle,
                  command.prism1_velocity, command.prism2_velocity)
        assert all(math.isfinite(v) for v in values)
        # Stamped with when it takes effect: a few ms after it is sent.
        assert -0.1 * NS < message.log_time - _stamp_ns(command) < 0.5 * NS
    names = set()
    for _, array_ in by_topic['/diagnostics']:
        for status in array_.status:
            names.add(status.name)
            assert status.level in (0, 1, 2, 3) or status.level in (b'\x00', b'\x01', b'\x02')
    assert any('tracker' in n for n in names) and any('sim' in n for n in names), names


def test_stamps_increase_and_receive_times_are_plausible(run):
    bag, _ = run
    _, messages = read(bag)
    last_log, last_stamp = {}, {}
    for _, channel, message, decoded in messages:
        topic = channel.topic
        stamp = _stamp_ns(decoded)
        key = topic if topic != '/diagnostics' else (topic, decoded.status[0].name)
        # Per topic (per node for /diagnostics): in the order received, newer stamps.
        assert stamp > last_stamp.get(key, -1), (key, stamp, last_stamp.get(key))
        assert message.log_time >= last_log.get(topic, 0), topic
        last_stamp[key], last_log[topic] = stamp, message.log_time
        assert message.publish_time <= message.log_time
        if topic != '/prisms/command':  # stamped when taken or published, received after
            assert 0 <= message.log_time - stamp < NS // 2, (topic, message.log_time - stamp)
