<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>risley_bringup</name>
  <version>0.1.0</version>
  <description>The risley node graphs: their one description (risley_bringup.graphs, which
    `risley launch` reads too), the launch files built from it (sim, sim + motor node,
    hardware) and the parameter file of the paper's system (config/risley.yaml; the
    repository's top-level config/ points here).</description>
  <maintainer email="maintainers@users.noreply.risley.example">Risley maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>risley_core</exec_depend>
  <exec_depend>risley_sim_node</exec_depend>
  <exec_depend>risley_tracker_node</exec_depend>
  <exec_depend>risley_motor_node</exec_depend>
  <exec_depend>risley_camera_node</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
