"""
ros2 launch risley_bringup sim.launch.py: sim + tracker.

The graph as `risley_bringup.graphs` describes it; arguments params_file:=FILE (over
config/risley.yaml), namespace:=NS, use_sim_time:=true|false (`risley_bringup.launch_graph`).
"""

from risley_bringup.launch_graph import launch_description


def generate_launch_description():
    return launch_description('sim')
