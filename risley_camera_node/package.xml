<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>risley_camera_node</name>
  <version>0.1.0</version>
  <description>Camera node: publishes frames from a GenICam (GigE Vision, USB3 Vision) or V4L2 camera, a video file or an image folder.</description>
  <maintainer email="maintainers@users.noreply.risley.example">Risley maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>risley_core</exec_depend>
  <exec_depend>risley_ros</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- GenICam cameras (camera.source aravis:...): PyGObject, and Aravis's introspection data,
       Debian/Ubuntu gir1.2-aravis-0.8 (apt; no rosdep key): scripts/aravis_tools.sh -->
  <exec_depend>python3-gi</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
