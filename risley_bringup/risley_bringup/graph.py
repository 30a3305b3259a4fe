"""
What every risley launch file shares: its arguments, its environment, node defaults, its end.

Arguments: `params_file` (default: the package's config/risley.yaml), `namespace` (every
node; the topic names are node-relative, so they move with it), `use_sim_time`.
Environment: loopback discovery unless the user chose a range; the Fast DDS profile of
config/fastdds.xml unless the user set one.  A graph one of whose processes exits is
ended, saying which: without its camera or motor node it cannot track.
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

CONFIG = os.path.join(get_package_share_directory('risley_bringup'), 'config')


def node(package: str, executable: str, name: str, overrides: dict | None = None) -> Node:
    """Return the node `name` with the graph's parameter file, namespace and clock."""
    parameters = [LaunchConfiguration('params_file'), *([overrides] if overrides else []),
                  {'use_sim_time': LaunchConfiguration('use_sim_time')}]
    return Node(package=package, executable=executable, name=name,
                namespace=LaunchConfiguration('namespace'), parameters=parameters,
                output='screen')


def description(actions: list) -> LaunchDescription:
    """Return the launch description of a graph of `actions` (nodes, processes)."""
    arguments = [
        DeclareLaunchArgument('params_file', default_value=os.path.join(CONFIG, 'risley.yaml'),
                              description='ROS 2 parameter file'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node; their topics move with it'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='run on /clock (the sim publishes it with sim.publish_clock: true)'),
        # Loopback only unless the user chose otherwise (a viewer on another machine).
        SetEnvironmentVariable(
            'ROS_AUTOMATIC_DISCOVERY_RANGE',
            EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST'),
        ),
        # Shared memory large enough for camera frames, UDP on loopback; a profile the user
        # set wins.
        SetEnvironmentVariable(
            'FASTRTPS_DEFAULT_PROFILES_FILE',
            EnvironmentVariable('FASTRTPS_DEFAULT_PROFILES_FILE',
                                default_value=os.path.join(CONFIG, 'fastdds.xml')),
        ),
    ]
    ends = [_end_with(a) for a in actions if isinstance(a, (ExecuteProcess, TimerAction))]
    return LaunchDescription(arguments + actions + ends)


def _end_with(action) -> RegisterEventHandler:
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
