<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>omni_robot_driver</name>
  <version>0.2.0</version>
  <description>The driver of the omnidirectional lift robot: scan-matching localisation, collision-free planning with the known objects, path following on /cmd_vel, the lift.</description>
  <maintainer email="dev@example.com">Subgoal team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>subgoal_common</exec_depend>
  <exec_depend>subgoal_ros</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>

  <test_depend>builtin_interfaces</test_depend>
  <test_depend>omni_robot_sim</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>qr_perception</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
