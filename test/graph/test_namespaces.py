"""Two sim graphs side by side in two namespaces: the node-relative topic names move with them."""

import threading
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from risley_msgs.msg import TrackerObservation
from risley_tools.launcher import Graph
from suite import CONFIG

pytestmark = pytest.mark.graph


def test_two_namespaced_sim_graphs_track_side_by_side(tmp_path):
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('namespace_probe', context=context)
    got = {'/bench1': [], '/bench2': [], '': []}
    for ns, seen in got.items():
        node.create_subscription(TrackerObservation, f'{ns}/tracker/observation',
                                 lambda m, seen=seen: seen.append(m), QoSProfile(depth=100))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    graphs = []
    try:
        for ns in ('/bench1', '/bench2'):
            graphs.append(Graph('sim', [str(CONFIG)], echo=False, namespace=ns,
                                log_dir=str(tmp_path / ns.strip('/'))))
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and min(len(got['/bench1']), len(got['/bench2'])) < 60:
            assert not any(g.failed() for g in graphs), 'a node died'
            time.sleep(0.2)
        names = set(node.get_node_names_and_namespaces())
    finally:
        codes = [g.stop() for g in graphs]
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    for ns in ('/bench1', '/bench2'):
        assert len(got[ns]) >= 60, (ns, len(got[ns]))
        assert sum(m.detected for m in got[ns][-30:]) >= 25, f'{ns} does not track'
        assert {('sim', ns), ('tracker', ns)} <= names, names
    assert got[''] == [], 'something published on the root /tracker/observation'
    for c in codes:
        assert all(code in (0, -2, 130) for code in c.values()), c
