# The sim-ros2-control graph: which controller the stand-in plays and what the tracker sends
# it (docs/actuators/ros2_control.md).  Node sections, so that a later file's `/**` wins.
/**/prism_controller:
  ros__parameters:
    controller:
      type: joint_trajectory         # joint_trajectory | forward_position | forward_velocity
/**/tracker:
  ros__parameters:
    tracker:
      command_output: joint_trajectory   # the same kind as controller.type
