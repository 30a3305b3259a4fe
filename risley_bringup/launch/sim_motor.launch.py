"""
ros2 launch risley_bringup sim_motor.launch.py: the serial path closed in simulation.

Motor emulator on a pty + motor node + sim (rendering only) + tracker.  Arguments as every
risley graph's (`risley_bringup.graph`): params_file, namespace, use_sim_time.
"""

import os

from ament_index_python.packages import get_package_prefix
from launch.actions import ExecuteProcess, TimerAction
from risley_bringup.graph import description, node


def generate_launch_description():
    # A link of this launch's own: two launches on one machine do not share a device.
    link = f'/tmp/risley-motor-emulator-{os.getpid()}'
    emulator = os.path.join(
        get_package_prefix('risley_motor_node'), 'lib', 'risley_motor_node', 'motor_emulator'
    )
    return description([
        ExecuteProcess(cmd=[emulator, '--link', link], output='screen'),
        # Give the emulator a moment to create its pty before the motor node opens it.
        TimerAction(period=1.0, actions=[
            node('risley_motor_node', 'motor_node', 'motor', {'serial.port': link}),
        ]),
        node('risley_sim_node', 'sim_node', 'sim', {'sim.simulate_motors': False}),
        node('risley_tracker_node', 'tracker_node', 'tracker'),
    ])
