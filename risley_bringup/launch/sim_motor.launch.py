"""
ros2 launch risley_bringup sim_motor.launch.py: the serial path closed in simulation.

Motor emulator on a pty + motor node + sim (rendering only) + tracker.
"""

import os

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    ExecuteProcess,
    SetEnvironmentVariable,
    TimerAction,
)
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    # A link of this launch's own: two launches on one machine do not share a device.
    link = f'/tmp/risley-motor-emulator-{os.getpid()}'
    config = os.path.join(get_package_share_directory('risley_bringup'), 'config')
    default = os.path.join(config, 'risley.yaml')
    transport = os.path.join(config, 'fastdds.xml')
    params = LaunchConfiguration('params_file')
    emulator = os.path.join(
        get_package_prefix('risley_motor_node'), 'lib', 'risley_motor_node', 'motor_emulator'
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'params_file', default_value=default, description='ROS 2 parameter file'
            ),
            # Loopback only unless the user chose otherwise (a viewer on another machine).
            SetEnvironmentVariable(
                'ROS_AUTOMATIC_DISCOVERY_RANGE',
                EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST'),
            ),
            # Shared memory large enough for camera frames, UDP on loopback; a profile the
            # user set wins.
            SetEnvironmentVariable(
                'FASTRTPS_DEFAULT_PROFILES_FILE',
                EnvironmentVariable('FASTRTPS_DEFAULT_PROFILES_FILE', default_value=transport),
            ),
            ExecuteProcess(cmd=[emulator, '--link', link], output='screen'),
            # Give the emulator a moment to create its pty before the motor node opens it.
            TimerAction(
                period=1.0,
                actions=[
                    Node(
                        package='risley_motor_node',
                        executable='motor_node',
                        name='motor_node',
                        parameters=[params, {'serial.port': link}],
                        output='screen',
                    )
                ],
            ),
            Node(
                package='risley_sim_node',
                executable='sim_node',
                name='sim',
                parameters=[params, {'sim.simulate_motors': False}],
                output='screen',
            ),
            Node(
                package='risley_tracker_node',
                executable='tracker_node',
                name='tracker',
                parameters=[params],
                output='screen',
            ),
        ]
    )
