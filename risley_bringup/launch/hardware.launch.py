"""
ros2 launch risley_bringup hardware.launch.py params_file:=FILE: camera + motors + tracker.

Set camera.source and serial.port in the parameter file (over config/risley.yaml).  The graph
as `risley_bringup.graphs` describes it; arguments params_file, namespace, use_sim_time
(`risley_bringup.launch_graph`).
"""

from risley_bringup.launch_graph import launch_description


def generate_launch_description():
    return launch_description('hardware')
