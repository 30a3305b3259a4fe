"""
Image transport between two processes, timed: what `risley bench` reports for DDS.

This process publishes camera-sized mono8 frames at the camera rate; a second process (this
module with `--subscribe`) receives them with the tracker's QoS (reliable, keep last 2) and
with a sensor-data reader (best effort, as `ros2 topic hz` uses), and times publish ->
callback from the stamp the publisher wrote just before publishing (one machine, one clock).
Prints one JSON object: per reader the frames received of those sent and the latency median,
p95 and max [s].
"""

from __future__ import annotations

import argparse
import json
import os
import select
import subprocess
import sys
import time

import numpy as np
from risley_core.studies.scoring import spread

__all__ = ['measure', 'main']

TOPIC = '/risley_bench/image'


def _subscribe(count: int, timeout: float) -> dict:
    """Receive on both readers until `count` frames or `timeout` s; return their figures."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data, QoSProfile
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node('risley_bench_subscriber')
    latencies: dict[str, list[float]] = {'reliable_depth_2': [], 'sensor_data': []}

    def receiver(name):
        def on_image(msg):
            sent = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            latencies[name].append(time.time() - sent)
        return on_image

    node.create_subscription(Image, TOPIC, receiver('reliable_depth_2'), QoSProfile(depth=2))
    node.create_subscription(Image, TOPIC, receiver('sensor_data'), qos_profile_sensor_data)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print('ready', flush=True)
    end, done_at = time.monotonic() + timeout, None
    while time.monotonic() < end and min(len(v) for v in latencies.values()) < count:
        executor.spin_once(timeout_sec=0.05)
        if done_at is None and select.select([sys.stdin], [], [], 0.0)[0]:
            sys.stdin.readline()  # the publisher is done: what is still in flight gets 0.5 s
            done_at = time.monotonic()
        if done_at is not None and time.monotonic() > done_at + 0.5:
            break
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return latencies


def _figures(latencies: list[float], sent: int) -> dict:
    if not latencies:
        return {'received': 0, 'sent': sent}
    s = spread(latencies)
    return {'received': len(latencies), 'sent': sent, 'median_s': s['p50'], 'p95_s': s['p95'],
            'max_s': s['max']}


def measure(width: int = 1360, height: int = 1024, rate: float = 30.0,
            frames: int = 90) -> dict:
    """
    Publish `frames` mono8 frames of width x height at `rate` Hz to a second process.

    Returns
    -------
    dict
        Per reader ("reliable_depth_2", "sensor_data"): received, sent, median_s, p95_s, max_s.

    """
    import rclpy
    from sensor_msgs.msg import Image

    sub = subprocess.Popen(
        [sys.executable, '-m', 'risley_tools.transport_bench', '--subscribe', str(frames),
         str(frames / rate + 10.0)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=os.environ.copy(),
    )
    rclpy.init()
    node = rclpy.create_node('risley_bench_publisher')
    try:
        pub = node.create_publisher(Image, TOPIC, 2)
        if sub.stdout.readline().strip() != 'ready':
            raise RuntimeError('the subscriber process did not start')
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)  # discovery settles both ways
        pixels = np.random.default_rng(1).integers(0, 256, (height, width), np.uint8)
        msg = Image(height=height, width=width, encoding='mono8', step=width,
                    data=pixels.tobytes())
        period, start = 1.0 / rate, time.monotonic()
        for k in range(frames):
            delay = start + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            now = time.time()
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(now), int(now % 1 * 1e9)
            pub.publish(msg)
        out, _ = sub.communicate('done\n', timeout=20.0)
    finally:
        if sub.poll() is None:
            sub.kill()
        node.destroy_node()
        rclpy.try_shutdown()
    latencies = json.loads(out.strip().splitlines()[-1])
    return {name: _figures(v, frames) for name, v in latencies.items()}


def main(argv=None) -> int:
    """Run the benchmark (or, with --subscribe, its receiving end); print JSON."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--subscribe', nargs=2, metavar=('COUNT', 'TIMEOUT'), default=None)
    parser.add_argument('--width', type=int, default=1360)
    parser.add_argument('--height', type=int, default=1024)
    parser.add_argument('--rate', type=float, default=30.0)
    parser.add_argument('--frames', type=int, default=90)
    args = parser.parse_args(argv)
    if args.subscribe:
        count, timeout = int(args.subscribe[0]), float(args.subscribe[1])
        print(json.dumps(_subscribe(count, timeout)), flush=True)
        return 0
    print(json.dumps(measure(args.width, args.height, args.rate, args.frames)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
