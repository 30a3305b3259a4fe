"""
`risley view`: serve the live graph to the Foxglove app over its WebSocket protocol.

    risley view [--host 127.0.0.1] [--port 8765] [--namespace NS] [--image-rate 10]

No ROS GUI and no foxglove_bridge needed: the `foxglove-sdk` package runs the WebSocket
server, this subscribes with rclpy and forwards each message on a Foxglove channel named
as the ROS topic, so `config/foxglove_layout.json` works against this, against
foxglove_bridge and against a recorded bag alike.  In Foxglove: Open connection, Foxglove
WebSocket, `ws://127.0.0.1:8765`.

* `camera/image_raw` and `tracker/debug_image` (with `tracker.debug_image: true`) as
  `foxglove.RawImage` (protobuf), at most `--image-rate` images a second each, so a viewer
  on a slow link is not flooded with 1.4 MB frames; images are converted only while a
  client subscribes.
* `tracker/observation`, `prisms/joint_states`, `prisms/command` and `/diagnostics` as JSON
  with a JSON schema derived from the message type (Plot and Raw Messages panels read
  them); a value that is not finite (the marker's u, v while not detected) is `null`.

Topics are node-relative as the nodes' are (`--namespace /bench2` views the graph of
`risley launch --namespace /bench2`); `/diagnostics` is global.  The server binds to
127.0.0.1 unless `--host` says otherwise (the project's loopback rule: another address
makes the graph readable from the network).  SIGINT or SIGTERM stops it cleanly.
Exit status: 0 on a clean stop, 2 on a bad flag or a server that cannot start.
"""

from __future__ import annotations

import argparse
import ipaddress
import math
import os
import signal
import sys
import threading
import time
from typing import Any

from risley_tools.arguments import number, ros_namespace

__all__ = ['IMAGE_TOPICS', 'JSON_TOPICS', 'json_schema', 'add_arguments', 'main', 'to_json']

IMAGE_TOPICS = ('camera/image_raw', 'tracker/debug_image')
# topic -> message type, as 'package/msg/Name'
JSON_TOPICS = {
    'tracker/observation': 'risley_msgs/msg/TrackerObservation',
    'prisms/joint_states': 'sensor_msgs/msg/JointState',
    'prisms/command': 'risley_msgs/msg/PrismCommand',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
_INTEGERS = {'byte', 'char', 'octet', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32',
             'int64', 'uint64'}
_NUMBERS = {'float', 'double', 'float32', 'float64', 'long double'}


def _message_class(msgtype: str):
    import importlib

    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def _field_schema(type_text: str) -> dict[str, Any]:
    """Return the JSON schema of one field type as rosidl writes it ('sequence<double>', ...)."""
    text = type_text
    if _element_type(text):
        return {'type': 'array', 'items': _field_schema(_element_type(text))}
    if text == 'boolean':
        return {'type': 'boolean'}
    if text in _INTEGERS:
        return {'type': 'integer'}
    if text in _NUMBERS:
        return {'type': ['number', 'null']}  # null: not finite
    if text.startswith(('string', 'wstring')):
        return {'type': 'string'}
    package, name = text.split('/')
    return json_schema(f'{package}/msg/{name}')


def json_schema(msgtype: str) -> dict[str, Any]:
    """
    Return a JSON schema of the ROS message type `msgtype` ('package/msg/Name').

    Parameters
    ----------
    msgtype : str
        the type, e.g. 'risley_msgs/msg/TrackerObservation'.

    Returns
    -------
    dict
        an object schema with one property per field.

    """
    fields = _message_class(msgtype).get_fields_and_field_types()
    return {
        'type': 'object',
        'title': msgtype,
        'properties': {name: _field_schema(t) for name, t in fields.items()},
    }


def _element_type(type_text: str) -> str:
    if type_text.startswith('sequence<'):
        return type_text[len('sequence<'):-1].split(',')[0]
    return type_text[:type_text.index('[')] if type_text.endswith(']') else ''


def to_json(value: Any, type_text: str = '') -> Any:
    """
    Return a ROS message (or a field of one) as JSON values; a non-finite float is None.

    Parameters
    ----------
    value
        a message, sequence or primitive.
    type_text : str
        the field's type as rosidl writes it ('octet', 'sequence<double>', ...); rclpy gives a
        `byte` field (DiagnosticStatus.level) as 1-byte bytes, which is then an integer.

    Returns
    -------
    Any
        dicts, lists, numbers, strings, booleans and None.

    """
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: to_json(getattr(value, name), t)
                for name, t in value.get_fields_and_field_types().items()}
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    if isinstance(value, (bytes, bytearray)):
        return value[0] if type_text in ('byte', 'octet') and len(value) == 1 else list(value)
    if hasattr(value, 'tolist'):  # numpy arrays and scalars
        return to_json(value.tolist(), type_text)
    element = _element_type(type_text)
    return [to_json(v, element) for v in value]  # lists, tuples, array.array


class Forwarder:
    """
    Forward the graph's topics from an rclpy node onto Foxglove channels.

    Parameters
    ----------
    node
        the rclpy node to subscribe with (the caller spins it); its namespace resolves the
        node-relative topics.
    image_rate : float
        images forwarded per topic and second at most [Hz].

    """

    def __init__(self, node, image_rate: float):
        from foxglove.channel import Channel
        from foxglove.channels import RawImageChannel
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image

        self.node = node
        self.period = 1.0 / image_rate  # [s]
        self.counts: dict[str, int] = {}
        self._last: dict[str, float] = {}
        self._lock = threading.Lock()  # the counts, when the executor runs on several threads
        self.channels: dict[str, Any] = {}
        for topic in IMAGE_TOPICS:
            name = node.resolve_topic_name(topic)
            channel = RawImageChannel(name)
            self.channels[name] = channel
            # Reliable as the publishers; keep last 1: the newest frame is all a viewer needs.
            node.create_subscription(
                Image, name, lambda m, n=name, c=channel: self._on_image(n, c, m),
                QoSProfile(depth=1))
        for topic, msgtype in JSON_TOPICS.items():
            name = node.resolve_topic_name(topic)
            channel = Channel(name, schema=json_schema(msgtype), message_encoding='json')
            self.channels[name] = channel
            # Best effort takes reliable and best-effort publishers alike.
            node.create_subscription(
                _message_class(msgtype), name,
                lambda m, n=name, c=channel: self._on_message(n, c, m),
                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _count(self, name: str) -> None:
        with self._lock:
            self.counts[name] = self.counts.get(name, 0) + 1

    def _on_image(self, name: str, channel, msg) -> None:
        from foxglove.messages import RawImage, Timestamp

        if not channel.has_sinks():  # nobody looks: no 1.4 MB copy
            return
        now = time.monotonic()
        if now - self._last.get(name, -math.inf) < self.period:
            return
        self._last[name] = now
        stamp = msg.header.stamp
        channel.log(RawImage(
            timestamp=Timestamp(sec=stamp.sec, nsec=stamp.nanosec),
            frame_id=msg.header.frame_id, width=msg.width, height=msg.height,
            encoding=msg.encoding, step=msg.step, data=bytes(msg.data)))
        self._count(name)

    def _on_message(self, name: str, channel, msg) -> None:
        if channel.has_sinks():
            channel.log(to_json(msg))
            self._count(name)


# --- the command ---------------------------------------------------------------------------
def _host(text: str) -> str:
    if text == 'localhost':
        return '127.0.0.1'
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'{text!r} is not an IP address (e.g. 127.0.0.1, or 0.0.0.0 for every interface)'
        ) from None


HELP = 'serve the live graph to the Foxglove app (WebSocket, no ROS GUI needed)'
DESCRIPTION = __doc__
RAW_DESCRIPTION = True  # its usage line and lists


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the flags of `risley view` to the parser `p`."""
    p.add_argument('--host', type=_host, default='127.0.0.1',
                   help='address to bind the WebSocket server to (default 127.0.0.1: this '
                   'machine only)')
    p.add_argument('--port', type=number(1, 65535, integer=True), default=8765,
                   help='TCP port (default 8765)')
    p.add_argument('--namespace', type=ros_namespace, default='', metavar='NS',
                   help='the graph namespace, as given to risley launch --namespace')
    p.add_argument('--image-rate', type=number(0.1, 60.0, 'Hz'), default=10.0, metavar='HZ',
                   help='images forwarded per image topic and second at most (default 10)')
    p.add_argument('--duration', type=number(1e-3, 1e9, 's'), default=None, metavar='S',
                   help='stop after S seconds (default: until Ctrl-C)')


def main(args: argparse.Namespace) -> int:
    """
    Run `risley view`; return the exit status.

    Parameters
    ----------
    args : argparse.Namespace
        the parsed flags.

    Returns
    -------
    int
        0 on a clean stop, 2 when the server cannot start.

    """
    # Loopback only unless the environment says otherwise (the project's network rule).
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import foxglove
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    try:
        server = foxglove.start_server(name='risley', host=args.host, port=args.port)
    except RuntimeError as exc:  # the SDK's FoxgloveError, e.g. the port is in use
        print(f'risley view: cannot serve on {args.host}:{args.port}: {exc}', file=sys.stderr)
        return 2
    stop = threading.Event()
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, lambda *_: stop.set())
                for s in (signal.SIGINT, signal.SIGTERM)}
    node = rclpy.create_node('risley_view', namespace=args.namespace or None)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    forwarder = None
    try:
        forwarder = Forwarder(node, args.image_rate)
        where = f'ws://{args.host}:{server.port}'
        print(f'risley view: serving {len(forwarder.channels)} topics on {where} '
              f'(Foxglove: Open connection, Foxglove WebSocket, {where})', file=sys.stderr,
              flush=True)
        end = time.monotonic() + args.duration if args.duration else math.inf
        while not stop.is_set() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        server.stop()
        if forwarder is not None:
            counts = ', '.join(f'{t}: {n}' for t, n in sorted(forwarder.counts.items()))
            print(f'risley view: stopped; forwarded {counts or "nothing"}', file=sys.stderr)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
