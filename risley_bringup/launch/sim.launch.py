"""ros2 launch risley_bringup sim.launch.py [params_file:=FILE]: sim + tracker."""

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
            # The whole graph runs on this machine: keep DDS discovery on loopback.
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
                package='risley_sim_node',
                executable='sim_node',
                name='sim',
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
