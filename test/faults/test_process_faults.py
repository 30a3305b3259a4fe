"""
Faults of the tools around the nodes.

An experiment whose sim hangs, diagnostics written from two threads at once.
"""

import os
import signal
import sys
import threading
import time

import pytest
import rclpy
from risley_ros.diagnostics import Diagnostics
from risley_tools import experiment
from risley_tools.launcher import Graph
from suite import CONFIG, record_figure

pytestmark = pytest.mark.graph


def test_experiment_stops_a_run_whose_sim_hangs(tmp_path, monkeypatch):
    """
    Check that the experiment stops a run whose sim hangs.

    The sim stops (SIGSTOP) without exiting: the run ends with a clear error instead of waiting
    for ever.
    """
    graphs = []

    class Watched(Graph):

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            graphs.append(self)

        def stop(self, timeout=8.0):
            for c in self.children:  # a stopped process would not hear SIGINT
                if c.process.poll() is None:
                    os.kill(c.process.pid, signal.SIGCONT)
            return super().stop(timeout)

    monkeypatch.setattr(experiment, 'Graph', Watched)
    monkeypatch.setattr(experiment, 'STALL_TIMEOUT', 2.0)
    run = next(r for r in experiment.build_runs(CONFIG, quick=True) if r.kind == 'dynamic')

    def hang_the_sim():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not graphs:
            time.sleep(0.1)
        time.sleep(5.0)  # the run is under way
        sim = next(c for c in graphs[0].children if c.name == 'sim_node')
        os.kill(sim.process.pid, signal.SIGSTOP)
        hung.append(time.monotonic())

    hung: list = []
    threading.Thread(target=hang_the_sim, daemon=True).start()
    with pytest.raises(RuntimeError, match='no /sim/target for 2 s: the sim hangs'):
        experiment.execute(run, CONFIG, tmp_path, echo=False)
    ended = time.monotonic()
    record_figure('experiment_sim_hangs', stopped_after_s=ended - hung[0], stall_timeout_s=2.0)
    # The stall limit, then stopping the graph: measured 2.83-3.03 s; bound twice the slowest.
    assert ended - hung[0] < 6.0


def test_diagnostics_take_new_values_from_another_thread_while_publishing():
    """
    Check that diagnostics take new values from another thread while publishing.

    The tracker's worker adds keys while the timer publishes: iterating a dict that grows raised
    "dictionary changed size during iteration" before the lock.
    """
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('diag_race', context=context)
    errors: list = []
    published = 0
    # Switch threads every microsecond, so that the race shows if it is there: without
    # the lock about 4 of 5 publishes failed here (some 390 of 480 in 20 rounds).
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        for _ in range(20):
            diag = Diagnostics(node, period=1000.0)

            def writer(diag=diag):
                for i in range(2000):
                    diag.set(0, 'busy', **{f'key{i}': i})

            thread = threading.Thread(target=writer)
            thread.start()
            while thread.is_alive():
                try:
                    diag.publish()
                    published += 1
                except Exception as exc:  # noqa: BLE001 - recorded for the assertion
                    errors.append(exc)
            thread.join()
    finally:
        sys.setswitchinterval(interval)
        node.destroy_node()
        context.try_shutdown()
    record_figure('diagnostics_two_threads', publishes=published, errors=len(errors))
    assert not errors and published > 20
