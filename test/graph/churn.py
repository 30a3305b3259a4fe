"""
Participant churn: contexts created and destroyed in one process while reliable traffic flows.

Two roles, each a process of its own (`python churn.py peer|churn`):

* `peer`: one node that answers every /churn/ping with a /churn/pong and publishes
  /churn/stream at 200 Hz, all reliable, until it is killed.
* `churn CYCLES`: per cycle a new context and node that publishes /churn/ping (reliable, so
  its writer takes the peer's acknacks, where the Fast DDS deadlock sat: destroy_participant
  busy-waiting in set_listener while the event thread blocks in process_acknack), subscribes
  to /churn/pong and /churn/stream, waits for both, keeps pinging for a moment and then
  destroys the node and shuts the context down, while the traffic still flows.  Prints one
  JSON line per cycle (how long it took, how long until the first message) and `done`.

A cycle that hangs is caught by faulthandler: every thread's stack is printed and the
process exits non-zero (`HANG_TIMEOUT`), so a deadlock is named, not waited out.
"""

import faulthandler
import json
import sys
import time

HANG_TIMEOUT = 30.0  # [s] one cycle takes about 0.4 s on 2 cores


def peer() -> None:
    import rclpy
    from rclpy.qos import QoSProfile
    from std_msgs.msg import UInt64

    rclpy.init()
    node = rclpy.create_node('churn_peer')
    q = QoSProfile(depth=50)
    pong = node.create_publisher(UInt64, '/churn/pong', q)
    stream = node.create_publisher(UInt64, '/churn/stream', q)
    node.create_subscription(UInt64, '/churn/ping', pong.publish, q)
    count = [0]

    def tick():
        count[0] += 1
        stream.publish(UInt64(data=count[0]))

    node.create_timer(0.005, tick)
    print('ready', flush=True)
    rclpy.spin(node)


def churn(cycles: int) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from std_msgs.msg import UInt64

    for k in range(cycles):
        faulthandler.dump_traceback_later(HANG_TIMEOUT, exit=True)
        began = time.monotonic()
        context = Context()
        rclpy.init(context=context)
        node = rclpy.create_node(f'churn_{k}', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        q = QoSProfile(depth=50)
        ping = node.create_publisher(UInt64, '/churn/ping', q)
        got = {'pong': None, 'stream': None}

        def on(name, got=got, began=began):
            def take(_msg):
                if got[name] is None:
                    got[name] = time.monotonic() - began
            return take

        node.create_subscription(UInt64, '/churn/pong', on('pong'), q)
        node.create_subscription(UInt64, '/churn/stream', on('stream'), q)
        deadline = began + 10.0
        n = 0
        while None in got.values() and time.monotonic() < deadline:
            n += 1
            ping.publish(UInt64(data=n))
            executor.spin_once(timeout_sec=0.005)
        for _ in range(20):  # traffic both ways while the participant goes
            n += 1
            ping.publish(UInt64(data=n))
            executor.spin_once(timeout_sec=0.001)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        faulthandler.cancel_dump_traceback_later()
        print(json.dumps({'cycle': k, 'seconds': time.monotonic() - began, **got}), flush=True)
    print('done', flush=True)


if __name__ == '__main__':
    if sys.argv[1] == 'peer':
        peer()
    else:
        churn(int(sys.argv[2]))
