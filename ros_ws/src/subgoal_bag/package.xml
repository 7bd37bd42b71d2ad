<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>subgoal_bag</name>
  <version>0.2.0</version>
  <description>rosbag2 bags without rosbag2: record (MCAP, crash tolerant), play, info, recover, and the offline analysis of a recorded run.</description>
  <maintainer email="dev@example.com">Subgoal team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>subgoal_common</exec_depend>
  <exec_depend>subgoal_evaluation</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>

  <test_depend>geometry_msgs</test_depend>
  <test_depend>mcap-ros2-support</test_depend>
  <test_depend>nav_msgs</test_depend>
  <test_depend>python3-mcap-pip</test_depend>
  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>std_msgs</test_depend>
  <test_depend>visualization_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
