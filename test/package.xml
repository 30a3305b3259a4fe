<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>risley_tests</name>
  <version>0.1.0</version>
  <description>The risley test suite across packages: physics and paper figures, nodes in process, the graph end to end over DDS, the fault-injection suite, lint. `colcon test` runs it.</description>
  <maintainer email="maintainers@users.noreply.risley.example">Risley maintainers</maintainer>
  <license>Apache-2.0</license>

  <test_depend>risley_msgs</test_depend>
  <test_depend>risley_core</test_depend>
  <test_depend>risley_ros</test_depend>
  <test_depend>risley_camera_node</test_depend>
  <test_depend>risley_tracker_node</test_depend>
  <test_depend>risley_motor_node</test_depend>
  <test_depend>risley_sim_node</test_depend>
  <test_depend>risley_tools</test_depend>
  <test_depend>risley_bringup</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-yaml</test_depend>
  <!-- No rosdep key: pip install mcap mcap-ros2-support (test_bag_independent_reader.py). -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
