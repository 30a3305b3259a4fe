"""
ros2 launch risley_bringup hardware.launch.py params_file:=FILE: camera + motors + tracker.

Set camera.source and serial.port in the parameter file.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('risley_bringup'), 'config')
    default = os.path.join(config, 'risley.yaml')
    transport = os.path.join(config, 'fastdds.xml')
    params = LaunchConfiguration('params_file')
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
            Node(
                package='risley_camera_node',
                executable='camera_node',
                name='camera',
                parameters=[params],
                output='screen',
            ),
            Node(
                package='risley_motor_node',
                executable='motor_node',
                name='motor_node',
                parameters=[params],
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
