"""
`risley calibrate --sim` through ROS: the sim node alone, driven and observed over its topics.

test_calibration_pose.py runs the same command with `--inprocess` (no ROS).
"""

import pytest


@pytest.mark.parametrize('verbose', [False, True])
def test_verbose_shows_the_sim_nodes_output(monkeypatch, tmp_path, verbose):
    """`--verbose` reaches the graph running the sim node as its echo (it was always off)."""
    from risley_core.apps.cli import main
    from risley_tools import calibrate, launcher

    given = []

    class Graph:  # the sim node has exited at once: observe_ros stops at the first target

        def __init__(self, graph, params_files, echo=True, log_dir=None):
            given.append((graph, echo))

        def failed(self):
            return ['sim_node']

        def stop(self):
            return {}

    class Driver:

        joints: list = []

        def close(self):
            pass

    monkeypatch.setattr(launcher, 'Graph', Graph)
    monkeypatch.setattr(calibrate, '_Driver', Driver)
    argv = ['calibrate', '--sim', '--orientations', '1', '--output',
            str(tmp_path / 'calibrated.yaml')] + (['--verbose'] if verbose else [])
    with pytest.raises(RuntimeError, match='the sim node exited'):
        main(argv)
    assert given == [('sim-alone', verbose)]
