<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>qr_perception</name>
  <version>0.2.0</version>
  <description>Finds objects by their laser reflectors and identifies them by the QR codes on their faces (decoding, pose estimation, tracking, the perception node).</description>
  <maintainer email="dev@example.com">Subgoal team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>subgoal_common</exec_depend>
  <exec_depend>subgoal_ros</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-segno</exec_depend>
  <exec_depend>python3-zxing-cpp</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>

  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
