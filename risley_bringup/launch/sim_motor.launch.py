"""
ros2 launch risley_bringup sim_motor.launch.py: the serial path closed in simulation.

Motor emulator on a pty + motor node + sim (rendering only) + tracker, as
`risley_bringup.graphs` describes it; arguments params_file:=FILE (over config/risley.yaml),
namespace:=NS, use_sim_time:=true|false (`risley_bringup.launch_graph`).
"""

from risley_bringup.launch_graph import launch_description


def generate_launch_description():
    return launch_description('sim-motor')
