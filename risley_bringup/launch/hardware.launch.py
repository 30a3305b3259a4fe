"""
ros2 launch risley_bringup hardware.launch.py params_file:=FILE: camera + motors + tracker.

Set camera.source and serial.port in the parameter file.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    LogInfo,
    RegisterEventHandler,
    SetEnvironmentVariable,
    TimerAction,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('risley_bringup'), 'config')
    default = os.path.join(config, 'risley.yaml')
    transport = os.path.join(config, 'fastdds.xml')
    params = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    sim_time = {'use_sim_time': LaunchConfiguration('use_sim_time')}
    actions = [
        DeclareLaunchArgument(
            'params_file', default_value=default, description='ROS 2 parameter file'
        ),
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='namespace of every node; their topics move with it',
        ),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='run on /clock (the sim publishes it with sim.publish_clock: true)',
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
            namespace=namespace,
            parameters=[params, sim_time],
            output='screen',
        ),
        Node(
            package='risley_motor_node',
            executable='motor_node',
            name='motor_node',
            namespace=namespace,
            parameters=[params, sim_time],
            output='screen',
        ),
        Node(
            package='risley_tracker_node',
            executable='tracker_node',
            name='tracker',
            namespace=namespace,
            parameters=[params, sim_time],
            output='screen',
        ),
    ]
    # A graph without one of its processes does not track: end the whole launch, saying which.
    processes = [a for a in actions if isinstance(a, (ExecuteProcess, TimerAction))]
    return LaunchDescription(actions + [_end_with(p) for p in processes])


def _end_with(action):
    """End the launch when `action`'s process (or that of the node it starts) exits."""
    if isinstance(action, TimerAction):
        action = action.actions[0]
    return RegisterEventHandler(OnProcessExit(
        target_action=action,
        on_exit=lambda event, context: [
            LogInfo(msg=f'{event.action.name} exited ({event.returncode}): ending the graph'),
            EmitEvent(event=Shutdown(reason=f'{event.action.name} exited')),
        ],
    ))
