<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>risley_tools</name>
  <version>0.1.0</version>
  <description>The risley subcommands that need ROS: `risley launch` (start a node graph),
    `risley record` (a rosbag2 MCAP bag), `risley view` (the live graph in Foxglove),
    `risley experiment` (the paper's Sec. 4 tests
    through the graph), `risley calibrate` (the bench from frames).</description>
  <maintainer email="maintainers@users.noreply.risley.example">Risley maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>risley_msgs</exec_depend>
  <exec_depend>risley_core</exec_depend>
  <exec_depend>risley_ros</exec_depend>
  <exec_depend>risley_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags (risley record, risley experiment) has no rosdep key: pip install rosbags. -->
  <!-- foxglove-sdk (risley view) has none either: pip install foxglove-sdk. -->
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
