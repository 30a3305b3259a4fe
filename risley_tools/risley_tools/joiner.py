"""
A participant that joins a running graph and says how long its first message took.

`python -m risley_tools.joiner echo|record TOPIC [--seconds S] [--output DIR]`: a process of
its own (a new DDS participant, as `ros2 topic echo` or `ros2 bag record` started beside the
graph is) creates its node, subscribes to TOPIC (echo: a plain subscription; record: the
project's `BagRecorder` into DIR) and prints one JSON line: the seconds from its node's
creation to its first message (null if none came within S), how long creating the node (its
DDS participant) took, and how many messages came in S.  The first time is discovery, matching
and the first delivery; the interpreter's start, the participant's creation (0.3-0.6 s on a
2-core PC beside a graph, the joiner's own CPU) and the recorder's type definitions (built
before the participant, as `risley record` does) are not in it; the echo also says when it
saw the topic.  `risley soak` starts these every minute.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


def start(kind: str, topic: str, seconds: float, output=None) -> subprocess.Popen:
    """Start a joiner (`kind` echo or record, into `output`) as a process of its own."""
    cmd = [sys.executable, '-m', 'risley_tools.joiner', kind, topic, '--seconds', str(seconds)]
    if output is not None:
        cmd += ['--output', str(output)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)


def report(proc: subprocess.Popen, seconds: float) -> dict | None:
    """Wait for a joiner started for `seconds`; return its JSON report, None if it gave none."""
    out, _ = proc.communicate(timeout=seconds + 30.0)
    lines = [line for line in out.splitlines() if line.startswith('{')]
    return json.loads(lines[-1]) if lines else None


def main(argv=None) -> int:
    """Join, wait for messages for --seconds, print the JSON line; return the exit status."""
    parser = argparse.ArgumentParser(prog='python -m risley_tools.joiner', description=__doc__)
    parser.add_argument('kind', choices=('echo', 'record'))
    parser.add_argument('topic')
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--output', help='bag directory (record)')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from risley_tools.recorder import _message_class, BagRecorder, make_typestore

    # The recorder's type definitions (0.4 s) before its participant exists, as `risley
    # record` builds them: discovery starts when everything is ready to take messages.
    typestore = make_typestore() if args.kind == 'record' else None
    rclpy.init(args=[])
    start = time.monotonic()
    node = rclpy.create_node(f'risley_joiner_{args.kind}_{os.getpid()}')
    created = time.monotonic()  # the participant exists: discovery starts
    first = found = None  # [s] after the node's creation: first message, topic seen (echo)
    received = 0
    recorder = None
    if args.kind == 'echo':
        msgtype = None
        deadline = created + args.seconds
        while msgtype is None and time.monotonic() < deadline:  # as ros2 topic echo finds it
            types = dict(node.get_topic_names_and_types())
            msgtype = (types.get(args.topic) or [None])[0]
            if msgtype is None:
                time.sleep(0.01)

        def on_message(_msg):
            nonlocal first, received
            received += 1
            if first is None:
                first = time.monotonic() - created

        found = time.monotonic() - created if msgtype is not None else None
        if msgtype is not None:
            node.create_subscription(_message_class(msgtype), args.topic, on_message,
                                     QoSProfile(depth=10))
    else:
        recorder = BagRecorder(node, args.output, [args.topic], poll_period=0.01,
                               typestore=typestore)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = created + args.seconds
    try:
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
            if recorder is not None:
                written = sum(recorder.counts.values())
                if written and first is None:
                    first = time.monotonic() - created
                received = written
    finally:
        if recorder is not None:
            recorder.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps({'kind': args.kind, 'topic': args.topic, 'first_message_s': first,
                      'participant_s': created - start, 'topic_found_s': found,
                      'messages': received}), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
