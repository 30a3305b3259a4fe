"""
ros2 launch risley_bringup sim_ros2_control.launch.py: the ros2_control path in simulation.

A stand-in for joint_trajectory_controller and joint_state_broadcaster on simulated stages,
the sim rendering from /joint_states, the tracker sending joint trajectories; the graph as
`risley_bringup.graphs` describes it; arguments params_file:=FILE, sim_params_file:=FILE,
namespace:=NS, use_sim_time:=true|false (`risley_bringup.launch_graph`).
"""

from risley_bringup.launch_graph import launch_description


def generate_launch_description():
    return launch_description('sim-ros2-control')
