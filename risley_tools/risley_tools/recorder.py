"""
`risley record`: record topics into a rosbag2 bag with MCAP storage, without rosbag2.

    risley record -o OUTPUT_DIR [--duration S] (--topics T [T ...] | --all) [--wait S]

rosbag2 (`ros2 bag`) is not on PyPI; this writes the same format with the `rosbags`
library, so `ros2 bag info OUTPUT_DIR`, `ros2 bag play` and Foxglove open the result:
``OUTPUT_DIR/metadata.yaml`` (rosbag2 version 9, storage ``mcap``) and
``OUTPUT_DIR/OUTPUT_DIR.mcap`` with a ``ros2msg`` schema per type, the RIHS01 type hash
and the publishers' QoS profiles, as ``ros2 bag record`` writes them.

How it records (as rosbag2 does):

* Each topic's type comes from the ROS graph; a topic is recorded once it has a
  publisher.  ``--topics`` waits up to ``--wait`` s (default 10) for each, then stops
  with an error naming the missing ones; ``--all`` records every non-hidden topic,
  also those that appear later.
* Subscriptions are raw (serialized): the CDR bytes are written as received, nothing is
  deserialized.  The subscription is reliable if every publisher is, and transient-local
  if every publisher is, so it matches all of them.
* The timestamp of a message is its receive time [ns]: the middleware's reception time
  (system clock), or the node clock when ``use_sim_time`` is active.
* Type definitions come from the rosbags Jazzy typestore; types it does not know (the
  ``risley_msgs`` ones, or any other installed package's) are read from the installed
  ``share/<package>/msg/<Name>.msg`` (ament index).
* SIGINT, SIGTERM or the end of ``--duration`` stop it; the bag is always closed, so
  the MCAP file has its summary and index and ``metadata.yaml`` is written.

In-process use (an experiment runner), with a node that the caller spins:

    recorder = BagRecorder(node, "out/run1", ["/camera/camera_info", "/prism/joint_states"])
    ...  # spin the node's executor; recorder.missing lists topics not seen yet
    recorder.close()
    for topic, stamp_ns, msg in read_bag("out/run1"):
        ...

rclpy and rosbags are imported inside the functions: the `risley` command loads this
module to list its subcommands, and `risley solve` should not pay for importing ROS.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Iterator
import importlib
import math
import os
from pathlib import Path
import sys
import threading
import time
from typing import Any, TYPE_CHECKING

from risley_tools.arguments import number

if TYPE_CHECKING:
    from rclpy.node import Node

__all__ = [
    'BagRecorder', 'RecorderError', 'make_typestore', 'ensure_type', 'read_bag', 'add_arguments',
    'main',
]

# Packages whose .msg definitions are registered up front (others on demand).
RISLEY_PACKAGES = ('risley_msgs',)
BAG_VERSION = 9  # rosbag2 metadata version of Jazzy
ROS_DISTRO = 'jazzy'  # the distro whose message definitions and type hashes the bag holds
DEFAULT_DEPTH = 10


class RecorderError(RuntimeError):
    """A bag cannot be created, or a topic cannot be recorded; the message says why."""


# --- types ---------------------------------------------------------------------------
def _referenced_types(fields) -> Iterator[str]:
    """Yield the names of the message types used by a rosbags field list."""
    from rosbags.typesys.base import Nodetype

    def walk(desc):
        kind, rest = desc
        if kind == Nodetype.NAME:
            yield rest
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            yield from walk(rest[0])

    for _, desc in fields:
        yield from walk(desc)


def _msg_file(msgtype: str) -> Path:
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError

    try:
        package, kind, name = msgtype.split('/')
    except ValueError:
        raise RecorderError(f'type name {msgtype!r} is not of the form package/msg/Name') from None
    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise RecorderError(
            f'no definition of {msgtype}: package {package} is not installed'
        ) from None
    path = share / kind / f'{name}.msg'
    if not path.is_file():
        raise RecorderError(f'no definition of {msgtype}: {path} does not exist')
    return path


def ensure_type(typestore, msgtype: str) -> None:
    """
    Register `msgtype` and the types it uses in `typestore`, from the installed .msg files.

    Types the store knows already are left as they are.
    """
    from rosbags.typesys import get_types_from_msg

    pending, found = [msgtype], {}
    while pending:
        name = pending.pop()
        if name in typestore.fielddefs or name in found:
            continue
        types = get_types_from_msg(_msg_file(name).read_text(), name)
        found.update(types)
        for _, fields in types.values():
            pending.extend(_referenced_types(fields))
    if found:
        typestore.register(found)


def make_typestore(packages: Iterable[str] = RISLEY_PACKAGES):
    """Return the rosbags Jazzy typestore plus every .msg of `packages` (installed share dirs)."""
    from ament_index_python.packages import get_package_share_directory
    from rosbags.typesys import get_typestore, Stores

    typestore = get_typestore(Stores.ROS2_JAZZY)
    for package in packages:
        for path in sorted((Path(get_package_share_directory(package)) / 'msg').glob('*.msg')):
            ensure_type(typestore, f'{package}/msg/{path.stem}')
    return typestore


def _message_class(msgtype: str):
    package, kind, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError) as exc:
        raise RecorderError(f'cannot import the Python type of {msgtype}: {exc}') from None


# --- QoS -------------------------------------------------------------------------------
def _bag_qos(profile):
    """Return the rosbags Qos (bag metadata) of an rclpy QoSProfile from the graph."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def enum(cls, value):
        return cls[value.name] if value.name in cls.__members__ else cls.UNKNOWN

    def duration(d):
        return QosTime(d.nanoseconds // 1_000_000_000, d.nanoseconds % 1_000_000_000)

    return Qos(
        enum(QosHistory, profile.history),
        profile.depth,
        enum(QosReliability, profile.reliability),
        enum(QosDurability, profile.durability),
        duration(profile.deadline),
        duration(profile.lifespan),
        enum(QosLiveliness, profile.liveliness),
        duration(profile.liveliness_lease_duration),
        profile.avoid_ros_namespace_conventions,
    )


def _subscription_qos(profiles, depth: int):
    """Return a profile matching every publisher: reliable / transient-local only if all are."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    # No publisher known yet: volatile, which matches volatile and latched publishers alike.
    latched = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


# --- the recorder ----------------------------------------------------------------------
class BagRecorder:
    """
    Record topics of the running graph into a new rosbag2 MCAP bag at `path`.

    `node` is any rclpy node; the caller spins it (any executor; callbacks may run on
    several threads).  `topics` lists the topics to record (names are resolved against
    the node's namespace and remappings); ``None`` records every non-hidden topic, also
    those that appear later.  A topic is subscribed as soon as the graph shows a
    publisher of it (checked every `poll_period` s).  `close()` stops recording and
    finalises the bag; it is idempotent, and the recorder is also a context manager.

    `counts` (topic -> messages written), `lost` (topic -> messages the middleware reports
    lost to the subscription: a publisher's history overwrote them before this one received
    them; Fast DDS does not report those its own queue of `depth` replaced when the
    executor falls that far behind), `types` (topic -> type), `missing` (requested topics
    not seen yet) and `failed` (topic -> reason it cannot be recorded) report the state.
    Messages stamped after `end_ns` (if given; same clock as the stamps) are not
    written, so a recording of a fixed length is exact however late the executor runs.
    Raises RecorderError if the bag cannot be created (e.g. `path` exists).
    """

    def __init__(
        self,
        node: Node,
        path: str | os.PathLike,
        topics: Iterable[str] | None = None,
        *,
        typestore=None,
        depth: int = DEFAULT_DEPTH,
        poll_period: float = 0.1,
        end_ns: int | None = None,
        types: dict[str, str] | None = None,
    ):
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.node = node
        self.path = Path(path)
        self._requested = None if topics is None else [node.resolve_topic_name(t) for t in topics]
        self._typestore = typestore if typestore is not None else make_typestore()
        self._depth = depth
        self.end_ns = end_ns
        self._lock = threading.Lock()  # the writer and the counts
        self._discover_lock = threading.Lock()  # the timer may run on another thread than __init__
        self._closed = False
        self.counts: dict[str, int] = {}
        self.lost: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self.failed: dict[str, str] = {}
        self._connections: dict[str, Any] = {}
        self._qos: dict[str, Any] = {}  # topic -> the subscription's profile
        self._digests: dict[str, str] = {}  # topic -> RIHS01 hash of the definition found here
        self._subscriptions: list[Any] = []
        try:
            self._writer = Writer(
                self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP
            )
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise RecorderError(f'cannot create bag {self.path}: {exc}') from None
        _as_rosbag2_writes(self._writer.storage)
        self._use_sim_time = bool(
            node.has_parameter('use_sim_time') and node.get_parameter('use_sim_time').value
        )
        # Topics whose type the caller knows are subscribed at once (reliable, keep last
        # `depth`), before any publisher exists: nothing published after this is missed
        # while discovery catches up (a busy machine can take seconds).  Their channel is
        # added at the first message, when the publishers' QoS is known.
        for topic, msgtype in (types or {}).items():
            self._add(node.resolve_topic_name(topic), [msgtype], [])
        self._timer = node.create_timer(poll_period, self.discover)
        self.discover()

    @property
    def missing(self) -> list[str]:
        """Return the requested topics neither recorded nor failed yet (empty with topics=None)."""
        return [t for t in self._requested or () if t not in self.types and t not in self.failed]

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def discover(self) -> None:
        """Subscribe to the wanted topics that now have a publisher (the timer calls this)."""
        with self._discover_lock:
            if not self._closed:
                self._discover()

    def _discover(self) -> None:
        graph = dict(self.node.get_topic_names_and_types())
        wanted = (
            self._requested
            if self._requested is not None
            else [t for t in graph if not _hidden(t)]
        )
        for topic in wanted:
            if topic in self.types or topic in self.failed or topic not in graph:
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            try:
                self._add(topic, graph[topic], publishers)
            except RecorderError as exc:
                self.failed[topic] = str(exc)
                self.node.get_logger().error(f'not recording {topic}: {exc}')
        if self._requested is not None and not self.missing:
            self._timer.cancel()

    def _add(self, topic: str, msgtypes: list[str], publishers) -> None:
        if len(set(msgtypes)) != 1:
            raise RecorderError(
                f'published with several types ({", ".join(sorted(set(msgtypes)))})'
            )
        msgtype = msgtypes[0]
        msg_class = _message_class(msgtype)
        try:
            ensure_type(self._typestore, msgtype)
            digest = self._typestore.hash_rihs01(msgtype)
        except RecorderError:
            raise
        except Exception as exc:  # noqa: BLE001 - a .msg rosbags cannot parse
            raise RecorderError(f'cannot use the definition of {msgtype}: {exc}') from None
        # Without publishers yet (a topic given with its type): reliable, as every risley
        # publisher is.
        qos = _subscription_qos([p.qos_profile for p in publishers], self._depth)
        with self._lock:
            if self._closed:
                return
            self.counts[topic] = 0
            self.lost[topic] = 0
            self.types[topic] = msgtype
            self._qos[topic] = qos
            self._digests[topic] = digest
            if publishers:
                self._connect(topic, publishers)

        def on_message(data: bytes, info: dict, topic: str = topic) -> None:
            self._write(topic, data, info)

        def on_lost(info, topic: str = topic) -> None:
            with self._lock:
                self.lost[topic] += info.total_count_change

        from rclpy.event_handler import SubscriptionEventCallbacks

        self._subscriptions.append(
            self.node.create_subscription(
                msg_class, topic, on_message, qos, raw=True,
                event_callbacks=SubscriptionEventCallbacks(message_lost=on_lost),
            )
        )
        self.node.get_logger().info(f'recording {topic} [{msgtype}]')

    def _connect(self, topic: str, publishers) -> None:
        """
        Add the bag's channel of `topic`, naming the QoS its `publishers` offer.

        Called with the lock held.  With no publisher known (a typed topic that never got a
        message) the offered profile named is the subscription's.
        """
        msgtype, digest = self.types[topic], self._digests[topic]
        graph_digests = {str(p.topic_type_hash) for p in publishers} - {'', 'INVALID'}
        graph_digests = {d for d in graph_digests if d.startswith('RIHS01_')}
        if graph_digests and graph_digests != {digest}:
            self.node.get_logger().warning(
                f"{topic}: the publishers' type hash {', '.join(sorted(graph_digests))} differs "
                f'from {digest} of the {msgtype} definition found here; the bag may not decode'
            )
        offered = [p.qos_profile for p in publishers] or [self._qos[topic]]
        self._connections[topic] = self._writer.add_connection(
            topic,
            msgtype,
            typestore=self._typestore,
            offered_qos_profiles=[_bag_qos(p) for p in offered],
        )

    def _publishers(self, topic: str) -> list:
        try:
            return list(self.node.get_publishers_info_by_topic(topic))
        except Exception:  # noqa: BLE001 - the context may be shut down already (SIGINT)
            return []

    def _write(self, topic: str, data: bytes, info: dict) -> None:
        stamp = info.get('received_timestamp') or 0
        if self._use_sim_time or stamp <= 0:
            stamp = self.node.get_clock().now().nanoseconds
        with self._lock:
            if self._closed or (self.end_ns is not None and stamp > self.end_ns):
                return
            if topic not in self._connections:  # a typed topic's first message
                self._connect(topic, self._publishers(topic))
            self._writer.write(self._connections[topic], stamp, data)
            self.counts[topic] += 1

    def close(self) -> None:
        """Stop recording and finalise the bag (MCAP summary, metadata.yaml)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        try:
            self._timer.cancel()
            self.node.destroy_timer(self._timer)
            for subscription in self._subscriptions:
                self.node.destroy_subscription(subscription)
        except Exception:  # noqa: BLE001, S110 - the context may be shut down already (SIGINT)
            pass
        finally:
            with self._lock:
                for topic in self.types:  # typed topics without a message: in the bag too
                    if topic not in self._connections:
                        self._connect(topic, self._publishers(topic))
                self._writer.close()
            _name_the_distro(self.path / 'metadata.yaml')

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _as_rosbag2_writes(storage) -> None:
    """
    Make the rosbags MCAP storage write two things as rosbag2 (Jazzy) writes them.

    Each channel's metadata holds ``topic_type_hash`` beside ``offered_qos_profiles``
    (rosbag2's MCAP plugin writes both and reads the type hash of a topic from there), and the
    bag's metadata copied into the MCAP file (the ``rosbag2`` metadata record) names the
    distro, as metadata.yaml does, instead of ``rosbags``.  Both were found by reading the
    bags with the `mcap` library (test_bag_independent_reader.py).  This uses the internals
    of rosbags 0.11.9 (pinned), which that test checks.
    """
    from io import BytesIO

    from rosbags.rosbag2 import storage_mcap

    close = storage.close

    def add_connection(connection, offered_qos_profiles: str) -> None:
        metadata = BytesIO()
        for key, value in (
            ('offered_qos_profiles', offered_qos_profiles),
            ('topic_type_hash', connection.digest),
        ):
            storage_mcap.write_string(metadata, key)
            storage_mcap.write_string(metadata, value)
        channel = storage_mcap.Channel(
            connection.id,
            connection.msgtype,
            connection.topic,
            connection.ext.serialization_format,
            metadata.getvalue(),
        )
        storage.channels.append(channel)
        storage.channel_stats[connection.id] = 0
        storage_mcap.write_channel(storage.chunk.bio, channel, storage.schemas)

    def close_naming_the_distro(version: int, metadata: str) -> None:
        close(version, metadata.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}', 1))

    storage.add_connection = add_connection
    storage.close = close_naming_the_distro


def _name_the_distro(metadata: Path) -> None:
    """Say `ros_distro: jazzy` in the bag's metadata.yaml (rosbags writes its own name)."""
    try:
        text = metadata.read_text()
    except OSError:
        return  # no bag was written; the writer said why
    metadata.write_text(text.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}', 1))


# --- reading -----------------------------------------------------------------------------
def read_bag(
    path: str | os.PathLike, topics: Iterable[str] | None = None, typestore=None
) -> Iterator[tuple[str, int, Any]]:
    """
    Yield (topic, timestamp [ns], message) of a rosbag2 bag (MCAP or sqlite3) in time order.

    Messages are rosbags objects (fields as in the .msg, arrays as numpy).  `topics`
    restricts to those names (unknown names yield nothing).  The bag's own type definitions
    are used; `typestore` (default: Jazzy + risley_msgs) only for bags without them.
    """
    from rosbags.highlevel import AnyReader

    wanted = None if topics is None else set(topics)
    with AnyReader([Path(path)], default_typestore=typestore or make_typestore()) as reader:
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if not connections:
            return
        for connection, stamp, raw in reader.messages(connections=connections):
            yield connection.topic, stamp, reader.deserialize(raw, connection.msgtype)


# --- the `risley record` command ---------------------------------------------------------
HELP = 'record topics into a rosbag2 bag (MCAP storage) that ros2 bag and Foxglove open'
DESCRIPTION = HELP + '. Stop with Ctrl-C or --duration.'


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the flags of `risley record` to the parser `p`."""
    p.add_argument(
        '-o',
        '--output',
        metavar='OUTPUT_DIR',
        help='bag directory to create; must not exist (default: rosbag2_YYYY_MM_DD-HH_MM_SS)',
    )
    p.add_argument(
        '--duration', type=number(1e-3, 1e9, 's'), metavar='S', help='stop after S seconds'
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument('--topics', nargs='+', metavar='T', help='topics to record')
    which.add_argument(
        '--all',
        action='store_true',
        help='record every topic except hidden ones, also those that appear later',
    )
    p.add_argument(
        '--wait',
        type=number(1e-3, 1e9, 's'),
        default=10.0,
        metavar='S',
        help='stop with an error if a --topics topic has no publisher after S seconds '
        '(default 10)',
    )


def main(args: argparse.Namespace) -> int:
    """
    Run `risley record`; return the exit status.

    0 on a clean stop, 1 if topics could not be recorded, 2 on bad input.
    """
    output = Path(args.output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S'))
    if output.exists():
        print(f'risley record: {output} exists already; give a new OUTPUT_DIR', file=sys.stderr)
        return 2
    # Loopback only unless the environment says otherwise (the project's network rule).
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    # The type definitions (0.4 s) before the participant: once it exists, discovery runs and
    # the recorder is ready to subscribe to what it finds.
    typestore = make_typestore()
    rclpy.init(args=[])
    node = rclpy.create_node('risley_recorder')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    recorder = None
    status = 0
    try:
        recorder = BagRecorder(
            node,
            output,
            None if args.all else args.topics,
            typestore=typestore,
            end_ns=time.time_ns() + int(args.duration * 1e9) if args.duration else None,
        )
        start = time.monotonic()
        end = start + args.duration if args.duration else math.inf
        print(
            f'risley record: recording to {output}'
            + (f' for {args.duration:g} s' if args.duration else ' until Ctrl-C'),
            file=sys.stderr,
        )
        while rclpy.ok():
            now = time.monotonic()
            if now >= end:
                break
            executor.spin_once(timeout_sec=min(0.1, end - now))
            if args.topics and recorder.failed:
                print(
                    'risley record: cannot record '
                    + '; '.join(f'{t}: {why}' for t, why in recorder.failed.items()),
                    file=sys.stderr,
                )
                status = 1
                break
            if args.topics and recorder.missing and time.monotonic() - start > args.wait:
                print(
                    f'risley record: no publisher of {", ".join(recorder.missing)} within '
                    f'{args.wait:g} s; stopping',
                    file=sys.stderr,
                )
                status = 1
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RecorderError as exc:
        print(f'risley record: {exc}', file=sys.stderr)
        status = 2
    finally:
        if recorder is not None:
            recorder.close()
            counts = ', '.join(
                f'{t}: {n}' + (f' ({recorder.lost[t]} lost)' if recorder.lost.get(t) else '')
                for t, n in recorder.counts.items()
            ) or 'no topics'
            print(f'{output}: {recorder.message_count} messages ({counts})')
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return status
