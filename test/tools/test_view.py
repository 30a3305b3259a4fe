"""
`risley view` end to end: a WebSocket client speaking the Foxglove protocol gets the graph.

An in-test rclpy node publishes known messages; `risley view` runs as a process; the client
(the `websockets` package, not the SDK) reads serverInfo and advertise, subscribes, and decodes
the binary messageData frames: JSON for the observation, joint states and diagnostics, and
foxglove.RawImage protobuf for the camera, whose field numbers are read from the schema the
server advertises (a FileDescriptorSet), not assumed.
"""

import asyncio
import base64
import json
import math
import socket
import struct
import subprocess
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import pytest
import rclpy
from risley_msgs.msg import TrackerObservation
from risley_ros.images import numpy_to_image
from risley_ros.topics import joint_state
from sensor_msgs.msg import Image, JointState
import websockets

pytestmark = pytest.mark.graph
SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def start_view(*flags):
    return subprocess.Popen(['risley', 'view', *flags], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def stop(process, sig=2) -> tuple[int, str]:
    process.send_signal(sig)
    try:
        _, err = process.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        _, err = process.communicate()
    return process.returncode, err


# -- a protobuf wire-format reader, enough for RawImage and its descriptor ------------------
def varint(buf, i):
    value = shift = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if b < 0x80:
            return value, i


def proto_fields(buf):
    """Yield (field number, value) of a protobuf message: ints, length-delimited as bytes."""
    i = 0
    while i < len(buf):
        key, i = varint(buf, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = varint(buf, i)
        elif wire == 2:
            n, i = varint(buf, i)
            value, i = bytes(buf[i:i + n]), i + n
        elif wire == 1:  # fixed64, unsigned
            value, i = struct.unpack_from('<Q', buf, i)[0], i + 8
        elif wire == 5:  # fixed32 (RawImage's width, height, step), unsigned
            value, i = struct.unpack_from('<I', buf, i)[0], i + 4
        else:
            raise ValueError(f'wire type {wire}')
        yield number, value


def field_numbers(descriptor_set: bytes, package: str, message: str) -> dict[str, int]:
    """Return field name -> number of `package.message` in a FileDescriptorSet."""
    for n, file in proto_fields(descriptor_set):  # FileDescriptorSet.file = 1
        if n != 1:
            continue
        parts = dict(proto_fields(file))
        if parts.get(2, b'').decode() != package:  # FileDescriptorProto.package = 2
            continue
        for k, msg in proto_fields(file):
            if k != 4:  # message_type
                continue
            desc = list(proto_fields(msg))
            if dict(desc).get(1, b'').decode() != message:
                continue
            out = {}
            for j, field in desc:
                if j == 2:  # DescriptorProto.field: name = 1, number = 3
                    f = dict(proto_fields(field))
                    out[f[1].decode()] = f[3]
            return out
    raise AssertionError(f'{package}.{message} not in the advertised schema')


# -- the publisher of known messages ---------------------------------------------------------
class Publisher:
    """Publish a fixed frame, observation, joint state and diagnostics at 30 Hz in a thread."""

    def __init__(self, namespace=''):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('view_source', context=self.context)
        ns = namespace
        self.frame = (np.arange(48 * 64) % 251).astype(np.uint8).reshape(48, 64)
        self.pubs = {
            'image': self.node.create_publisher(Image, f'{ns}/camera/image_raw', 2),
            'obs': self.node.create_publisher(TrackerObservation, f'{ns}/tracker/observation',
                                              10),
            'joints': self.node.create_publisher(JointState, f'{ns}/prisms/joint_states', 10),
            'diag': self.node.create_publisher(DiagnosticArray, '/diagnostics', 10),
        }
        self.sent_images = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            stamp = self.node.get_clock().now().to_msg()
            self.pubs['image'].publish(numpy_to_image(self.frame, 'mono8', stamp, 'camera'))
            self.sent_images += 1
            obs = TrackerObservation(detected=False, u=math.nan, v=math.nan, error=2.5,
                                     status=3, status_text='lost: marker not seen')
            obs.header.stamp = stamp
            self.pubs['obs'].publish(obs)
            self.pubs['joints'].publish(joint_state(stamp, [0.25, -1.5], [0.5, 0.0]))
            status = DiagnosticStatus(level=DiagnosticStatus.WARN, name='tracker',
                                      message='testing', values=[KeyValue(key='k', value='v')])
            self.pubs['diag'].publish(DiagnosticArray(status=[status]))
            self._stop.wait(1 / 30)

    def close(self):
        self._stop.set()
        self._thread.join(2.0)
        self.node.destroy_node()
        self.context.try_shutdown()


async def session(port, topics, seconds, namespace=''):
    """Connect, subscribe to `topics`; return (subprotocol, serverInfo, channels, messages)."""
    advertised = {f'{namespace}/{t}' for t in ('camera/image_raw', 'tracker/debug_image',
                                               'tracker/observation', 'prisms/joint_states',
                                               'prisms/command')} | {'/diagnostics'}
    deadline = time.monotonic() + 20.0
    while True:  # the server needs a moment to start
        try:
            ws = await websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS,
                                          max_size=None)
            break
        except OSError:
            assert time.monotonic() < deadline, 'risley view did not listen'
            await asyncio.sleep(0.2)
    async with ws:
        info, channels = None, {}
        while info is None or not advertised <= set(channels):  # maybe several messages
            text = await asyncio.wait_for(ws.recv(), 10.0)
            op = json.loads(text)
            if op['op'] == 'serverInfo':
                info = op
            elif op['op'] == 'advertise':
                channels.update({c['topic']: c for c in op['channels']})
        subs = {i + 1: topic for i, topic in enumerate(topics)}
        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': i, 'channelId': channels[t]['id']} for i, t in subs.items()]}))
        got = {t: [] for t in topics}
        first = None
        while True:
            now = time.monotonic()
            if first is not None and now - first > seconds:
                break
            counts = {t: len(m) for t, m in got.items()}
            assert now < deadline + seconds, f'not every topic arrived: {counts}'
            try:
                data = await asyncio.wait_for(ws.recv(), 1.0)
            except TimeoutError:
                continue
            if isinstance(data, str):
                continue  # more advertisements, status
            opcode, sub, log_time = struct.unpack_from('<BIQ', data)
            assert opcode == 0x01
            got[subs[sub]].append((now, log_time, data[13:]))
            if first is None and all(got.values()):
                first = now  # every topic flows: count from here
        return ws.subprotocol, info, channels, got


def test_view_forwards_images_observations_joint_states_and_diagnostics():
    port, rate = free_port(), 5.0
    source = Publisher()
    view = start_view('--port', str(port), '--image-rate', str(rate))
    topics = ['/camera/image_raw', '/tracker/observation', '/prisms/joint_states',
              '/diagnostics']
    try:
        protocol, info, channels, got = asyncio.run(session(port, topics, 3.0))
    finally:
        code, err = stop(view)
        source.close()
    assert protocol in SUBPROTOCOLS
    assert info['op'] == 'serverInfo' and info['name'] == 'risley'
    assert {'/tracker/debug_image', '/prisms/command'} <= set(channels)
    # The camera: foxglove.RawImage, protobuf, as published.
    image = channels['/camera/image_raw']
    assert (image['encoding'], image['schemaName']) == ('protobuf', 'foxglove.RawImage')
    numbers = field_numbers(base64.b64decode(image['schema']), 'foxglove', 'RawImage')
    by_number = {v: k for k, v in numbers.items()}
    fields = {by_number[n]: v for n, v in proto_fields(got['/camera/image_raw'][-1][2])}
    assert (fields['width'], fields['height']) == (64, 48)
    assert fields['encoding'].decode() == 'mono8' and fields['step'] == 64
    assert np.array_equal(np.frombuffer(fields['data'], np.uint8).reshape(48, 64), source.frame)
    assert dict(proto_fields(fields['timestamp']))[1] > 1e9  # seconds of a real stamp
    # At most --image-rate images a second (the source sends 30), spaced by the period.
    times = [t for t, _, _ in got['/camera/image_raw']]
    span = times[-1] - times[0]
    assert len(times) - 1 <= rate * span + 1, (len(times), span)
    assert np.median(np.diff(times)) >= 0.8 / rate
    assert source.sent_images > 3 * len(times)
    # JSON channels: the values as published, NaN as null.
    for topic in topics[1:]:
        assert channels[topic]['encoding'] == 'json'
        assert json.loads(channels[topic]['schema'])['type'] == 'object'
    obs = json.loads(got['/tracker/observation'][-1][2])
    assert obs['u'] is None and obs['detected'] is False and obs['error'] == 2.5
    assert obs['status'] == 3 and obs['status_text'] == 'lost: marker not seen'
    schema = json.loads(channels['/tracker/observation']['schema'])
    assert schema['properties']['error_u']['type'] == ['number', 'null']
    joints = json.loads(got['/prisms/joint_states'][-1][2])
    assert joints['name'] == ['prism1', 'prism2'] and joints['position'] == [0.25, -1.5]
    diag = json.loads(got['/diagnostics'][-1][2])
    assert diag['status'][0]['name'] == 'tracker' and diag['status'][0]['level'] == 1
    assert diag['status'][0]['values'] == [{'key': 'k', 'value': 'v'}]
    # A clean stop on SIGINT, saying what it forwarded.
    assert code == 0, err
    assert 'forwarded' in err and '/camera/image_raw' in err


def test_view_follows_the_namespace_and_stops_on_sigterm():
    port = free_port()
    source = Publisher('/bench9')
    view = start_view('--port', str(port), '--namespace', 'bench9')
    try:
        _, _, channels, got = asyncio.run(session(port, ['/bench9/tracker/observation'], 0.5,
                                                  '/bench9'))
    finally:
        code, err = stop(view, 15)
        source.close()
    assert not any(t.startswith(('/camera', '/tracker', '/prisms')) for t in channels), channels
    assert json.loads(got['/bench9/tracker/observation'][0][2])['error'] == 2.5
    assert code == 0, err


@pytest.mark.parametrize(('flags', 'name'), [
    (['--port', '70000'], '--port'),
    (['--port', 'http'], '--port'),
    (['--host', 'example.org'], '--host'),
    (['--image-rate', '0'], '--image-rate'),
    (['--namespace', 'bad name'], '--namespace'),
])
def test_a_bad_flag_exits_2_naming_it(flags, name):
    p = subprocess.run(['risley', 'view', *flags], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert f'argument {name}' in p.stderr


def test_a_port_in_use_is_one_clear_line_and_exit_2():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        s.listen()
        port = s.getsockname()[1]
        p = subprocess.run(['risley', 'view', '--port', str(port)], capture_output=True,
                           text=True, timeout=60)
    assert p.returncode == 2
    assert f'cannot serve on 127.0.0.1:{port}' in p.stderr and 'in use' in p.stderr
    assert 'Traceback' not in p.stderr
