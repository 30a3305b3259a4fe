"""
ros2 launch risley_bringup sim_firmware.launch.py: the reference firmware in the loop.

The firmware's ARM image in QEMU on a pty (firmware_qemu: it builds the image first, so the
ARM toolchain and QEMU are needed, scripts/firmware_tools.sh) + motor node + sim (rendering
only) + tracker, as `risley_bringup.graphs` describes it; arguments params_file:=FILE (over
config/risley.yaml), namespace:=NS, use_sim_time:=true|false (`risley_bringup.launch_graph`).
The settings for QEMU on a small PC: docs/running.md#the-firmware-in-the-loop.
"""

from risley_bringup.launch_graph import launch_description


def generate_launch_description():
    return launch_description('sim-firmware')
