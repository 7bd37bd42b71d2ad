<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>subgoal_bringup</name>
  <version>0.2.0</version>
  <description>Starts the whole node graph: the launch file, the shared parameters and the demo runner subgoal-demo.</description>
  <maintainer email="dev@example.com">Subgoal team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>omni_robot_driver</exec_depend>
  <exec_depend>omni_robot_sim</exec_depend>
  <exec_depend>qr_perception</exec_depend>
  <exec_depend>subgoal_bag</exec_depend>
  <exec_depend>subgoal_common</exec_depend>
  <exec_depend>subgoal_evaluation</exec_depend>
  <exec_depend>subgoal_planner</exec_depend>
  <exec_depend>subgoal_ros</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-websockets</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
