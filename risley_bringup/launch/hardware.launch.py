"""
ros2 launch risley_bringup hardware.launch.py params_file:=FILE: camera + motors + tracker.

Set camera.source and serial.port in the parameter file.  Arguments as every risley graph's
(`risley_bringup.graph`): params_file, namespace, use_sim_time.
"""

from risley_bringup.graph import description, node


def generate_launch_description():
    return description([
        node('risley_camera_node', 'camera_node', 'camera'),
        node('risley_motor_node', 'motor_node', 'motor'),
        node('risley_tracker_node', 'tracker_node', 'tracker'),
    ])
