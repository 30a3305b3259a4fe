"""
The node graphs, described once: `risley launch` and the launch files both start them from here.

A graph (`GRAPHS`) is its nodes, each with its package, executable, node name, the parameter
overrides it gets beside the parameter files and its remaps; its parameter files, each an
argument with a default in config/ (given files replace the default: loading a file twice
would make rcl ignore `-p` for a string it holds); and, for sim-motor and sim-firmware, the
motor emulator it starts first (the Python model, or the firmware's image in QEMU), whose
device the motor node opens.  Plain data without ROS or launch: `risley_tools.launcher` reads
it without a ROS install, `risley_bringup.launch_graph` builds each launch file's description
from it, and test/test_launch_files.py checks that the two start the same processes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any

from risley_core.config import ConfigError, load_parameters

__all__ = [
    'EMULATOR_DEVICE', 'EmulatorSpec', 'FileArgument', 'GRAPHS', 'GraphSpec', 'NodeSpec',
    'emulator_angles', 'parameter_files',
]


class _EmulatorDevice:
    """The device of the graph's motor emulator: a path known only once the emulator runs."""

    def __repr__(self) -> str:
        return 'EMULATOR_DEVICE'


EMULATOR_DEVICE = _EmulatorDevice()


@dataclass(frozen=True)
class NodeSpec:
    """
    One node of a graph.

    `name` is the node's own default name too (`ros2 run` gives the same), and its section in
    the parameter files (`/**/<name>`).  `overrides` are set beside the parameter files, over
    them (a value EMULATOR_DEVICE: the emulator's device); `remaps` are (from, to) names.
    """

    package: str
    executable: str
    name: str
    overrides: dict[str, Any] = field(default_factory=dict)
    remaps: tuple[tuple[str, str], ...] = ()

    @property
    def needs_emulator(self) -> bool:
        """Whether the node opens the emulator's device, so starts once the device exists."""
        return any(v is EMULATOR_DEVICE for v in self.overrides.values())


@dataclass(frozen=True)
class EmulatorSpec:
    """
    The motor emulator of a graph: the stage controller on a pseudo-terminal.

    It powers on with the stages where node `angles_of` has them start
    (`motor.initial_angles_deg` of its parameters, as the parameter files give them).
    """

    package: str
    executable: str
    angles_of: str


@dataclass(frozen=True)
class FileArgument:
    """
    A parameter-file argument of a graph: the launch files' `name:=FILE`.

    `risley launch` takes it as `--name-with-dashes FILE` (repeat to overlay); without it the
    graph loads `default`, a file of config/.
    """

    name: str
    default: str
    description: str


@dataclass(frozen=True)
class GraphSpec:
    """A graph: its nodes in start order, its parameter files in load order, its emulator."""

    name: str
    summary: str
    nodes: tuple[NodeSpec, ...]
    files: tuple[FileArgument, ...]
    emulator: EmulatorSpec | None = None
    launch_file: str | None = None  # in risley_bringup/launch; None: `risley launch` only


SIM = NodeSpec('risley_sim_node', 'sim_node', 'sim')
TRACKER = NodeSpec('risley_tracker_node', 'tracker_node', 'tracker')
MOTOR = NodeSpec('risley_motor_node', 'motor_node', 'motor')
CAMERA = NodeSpec('risley_camera_node', 'camera_node', 'camera')
# The bench's file and the simulated bench's extras (its section `/**/sim`); the sim's first,
# so a later file's `/**` overrides the sim's keys too (rcl applies sections in the order
# their names first appear).
BENCH = (FileArgument('params_file', 'risley.yaml', 'ROS 2 parameter file'),)
SIM_BENCH = (FileArgument('sim_params_file', 'sim.yaml',
                          "parameter file of the simulated bench, the sim's own keys"), *BENCH)

# The serial path closed in simulation: the motor node on the emulator's device (the Python
# model or the firmware in QEMU), the sim rendering from its joint states, the tracker.
SERIAL_PATH = (
    NodeSpec(MOTOR.package, MOTOR.executable, MOTOR.name, {'serial.port': EMULATOR_DEVICE}),
    NodeSpec(SIM.package, SIM.executable, SIM.name, {'sim.simulate_motors': False}),
    TRACKER,
)

# The bench under ros2_control, closed in simulation: a stand-in for the lab's controller and
# joint_state_broadcaster (/joint_states, every joint of the robot) on simulated stages, the sim
# rendering from those joint states, the tracker sending joint trajectories.
JOINT_STATES = (('prisms/joint_states', '/joint_states'),)
ROS2_CONTROL_PATH = (
    NodeSpec('risley_sim_node', 'controller_standin', 'prism_controller'),
    NodeSpec(SIM.package, SIM.executable, SIM.name, {'sim.simulate_motors': False},
             JOINT_STATES),
    NodeSpec(TRACKER.package, TRACKER.executable, TRACKER.name, remaps=JOINT_STATES),
)
# Which controller is played and what the tracker sends it: a file of its own, first, its
# sections the two nodes' own, so that any later file's `/**` overrides them.
ROS2_CONTROL_BENCH = (
    FileArgument('ros2_control_params_file', 'ros2_control.yaml',
                 "parameter file of the ros2_control stand-in and the tracker's output"),
    *SIM_BENCH,
)

GRAPHS = {
    g.name: g
    for g in (
        GraphSpec('sim', 'sim (camera + motors simulated) + tracker', (SIM, TRACKER), SIM_BENCH,
                  launch_file='sim.launch.py'),
        GraphSpec('sim-alone',
                  'the sim alone, for a tool that commands the prisms itself (calibrate)',
                  (SIM,), SIM_BENCH),
        GraphSpec(
            'sim-motor',
            'motor emulator on a pty + motor node + sim (rendering only) + tracker',
            SERIAL_PATH,
            SIM_BENCH,
            EmulatorSpec('risley_motor_node', 'motor_emulator', angles_of=SIM.name),
            launch_file='sim_motor.launch.py',
        ),
        GraphSpec(
            'sim-firmware',
            'the firmware in QEMU on a pty + motor node + sim (rendering only) + tracker',
            SERIAL_PATH,
            SIM_BENCH,
            # firmware_qemu: the emulator's contract (prints its pty, --initial-angles-deg)
            EmulatorSpec('risley_motor_node', 'firmware_qemu', angles_of=SIM.name),
            launch_file='sim_firmware.launch.py',
        ),
        GraphSpec(
            'sim-ros2-control',
            'ros2_control stand-in (joint_trajectory_controller, /joint_states) + sim '
            '(rendering only) + tracker (joint trajectories)',
            ROS2_CONTROL_PATH,
            ROS2_CONTROL_BENCH,
            launch_file='sim_ros2_control.launch.py',
        ),
        GraphSpec('hardware', 'camera + motor + tracker', (CAMERA, MOTOR, TRACKER), BENCH,
                  launch_file='hardware.launch.py'),
    )
}


def parameter_files(graph: GraphSpec, config_dir: str | os.PathLike,
                    given: Mapping[str, Sequence[str | os.PathLike]] | None = None) -> list[str]:
    """
    Return the parameter files of `graph`'s nodes, in load order.

    For each of its file arguments the files `given` under its name, else its default in
    `config_dir`.
    """
    files: list[str] = []
    for argument in graph.files:
        chosen = (given or {}).get(argument.name) or [Path(config_dir) / argument.default]
        files += [str(f) for f in chosen]
    return files


def emulator_angles(graph: GraphSpec, files: Sequence[str], namespace: str = '') -> list | None:
    """
    Return where `graph`'s emulator powers the stages on [deg], or None (its own default).

    `motor.initial_angles_deg` of node `angles_of` in `namespace`, as `files` give it.
    """
    if graph.emulator is None:
        return None
    node = f'{namespace.rstrip("/")}/{graph.emulator.angles_of}'
    try:
        return load_parameters(files, node).get('motor.initial_angles_deg')
    except ConfigError:
        return None  # the node reports the file itself
