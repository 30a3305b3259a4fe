"""
The launch description of a risley graph, built from its description (`risley_bringup.graphs`).

Every launch file is `launch_description('<graph>')`.  Arguments: the graph's parameter files
(`params_file`, default config/risley.yaml; what `GraphSpec.files` lists), `namespace` (every
node; the topic names are node-relative, so they move with it), `use_sim_time`.
Environment: loopback discovery unless the user chose a range; the Fast DDS profile of
config/fastdds.xml unless the user set one.  A graph one of whose processes exits is ended,
saying which: without its camera or motor node it cannot track.
"""

import os

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
    SetEnvironmentVariable,
    TimerAction,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import EnvironmentVariable
from launch_ros.actions import Node
from risley_bringup.graphs import (
    emulator_angles,
    EMULATOR_DEVICE,
    GRAPHS,
    GraphSpec,
    NodeSpec,
    parameter_files,
)

CONFIG = os.path.join(get_package_share_directory('risley_bringup'), 'config')
# Give the emulator a moment to create its pty before a node opens it.
EMULATOR_START = 1.0  # [s]


def launch_description(graph: str) -> LaunchDescription:
    """Return the launch description of the graph named `graph` (GRAPHS)."""
    spec = GRAPHS[graph]
    files = [DeclareLaunchArgument(f.name, default_value=os.path.join(CONFIG, f.default),
                                   description=f.description) for f in spec.files]
    return LaunchDescription([
        *files,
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
        # The processes once the arguments are known: the emulator's start reads the files.
        OpaqueFunction(function=_processes, args=[spec]),
    ])


def _processes(context, spec: GraphSpec) -> list:
    given = {f.name: [context.launch_configurations[f.name]] for f in spec.files}
    namespace = context.launch_configurations['namespace']
    sim_time = context.launch_configurations['use_sim_time'].lower() == 'true'
    files = parameter_files(spec, CONFIG, given)
    actions: list = []
    device = None
    if spec.emulator is not None:
        # A link of this launch's own: two launches on one machine do not share a device.
        device = f'/tmp/risley-motor-emulator-{os.getpid()}'
        emulator = spec.emulator
        cmd = [os.path.join(get_package_prefix(emulator.package), 'lib', emulator.package,
                            emulator.executable), '--link', device]
        angles = emulator_angles(spec, files, namespace)
        if angles is not None:
            cmd += ['--initial-angles-deg', *(str(float(a)) for a in angles)]
        actions.append(ExecuteProcess(cmd=cmd, output='screen'))
    for node in spec.nodes:
        action = _node(node, files, namespace, sim_time, device)
        actions.append(TimerAction(period=EMULATOR_START, actions=[action])
                       if node.needs_emulator else action)
    return actions + [_end_with(a) for a in actions]


def _node(node: NodeSpec, files: list[str], namespace: str, sim_time: bool,
          device: str | None) -> Node:
    """Return the launch_ros Node of `node`: the files, its overrides, the namespace, clock."""
    overrides = {k: (device if v is EMULATOR_DEVICE else v) for k, v in node.overrides.items()}
    return Node(package=node.package, executable=node.executable, name=node.name,
                namespace=namespace, parameters=[*files, overrides, {'use_sim_time': sim_time}],
                remappings=list(node.remaps), output='screen')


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
