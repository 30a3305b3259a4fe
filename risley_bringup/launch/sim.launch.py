"""
ros2 launch risley_bringup sim.launch.py: sim + tracker.

Arguments: params_file:=FILE, namespace:=NS, use_sim_time:=true|false (`risley_bringup.graph`).
"""

from risley_bringup.graph import description, node


def generate_launch_description():
    return description([
        node('risley_sim_node', 'sim_node', 'sim'),
        node('risley_tracker_node', 'tracker_node', 'tracker'),
    ])
