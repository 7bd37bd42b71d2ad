"""The paper's experiment on a real ROS 2 Jazzy install (launch_ros):

    ros2 launch subgoal_bringup experiment.launch.py scenario:=field3 library:=/path/field3.npz [record:=true]

Starts sim, driver, perception, explorer and executive, each its own process, on simulated time;
with record:=true also `ros2 bag record -a -s mcap`. Build the library first with
`ros2 run subgoal_planner subgoal-library build --scenario field3 --initial-states 2000 --out FILE`.
(On our own machines there is no launch_ros: `subgoal-demo` starts the same graph.)
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    scenario = LaunchConfiguration("scenario")
    library = LaunchConfiguration("library")
    sim_time = {"use_sim_time": True}
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="field3", description="built-in scenario name or YAML path"),
        DeclareLaunchArgument("library", default_value="", description="subgoal library file (.npz)"),
        DeclareLaunchArgument("real_time_factor", default_value="0.0", description="0 = as fast as possible"),
        DeclareLaunchArgument("record", default_value="false", description="record every topic with ros2 bag"),
        DeclareLaunchArgument("bag", default_value="experiment_bag", description="bag directory when recording"),
        # DDS stays on this machine
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
        Node(package="omni_robot_sim", executable="sim", name="sim", output="screen",
             parameters=[{"scenario": scenario, "real_time_factor": LaunchConfiguration("real_time_factor")}]),
        Node(package="omni_robot_driver", executable="driver", name="driver", output="screen", parameters=[sim_time]),
        Node(package="qr_perception", executable="perception", name="perception", output="screen",
             parameters=[sim_time]),
        Node(package="subgoal_planner", executable="explorer", name="explorer", output="screen",
             parameters=[sim_time]),
        Node(package="subgoal_planner", executable="executive", name="executive", output="screen",
             parameters=[sim_time, {"scenario": scenario, "library": library}]),
        ExecuteProcess(cmd=["ros2", "bag", "record", "-a", "-s", "mcap", "--use-sim-time", "-o",
                            LaunchConfiguration("bag")],
                       output="screen", condition=IfCondition(LaunchConfiguration("record"))),
    ])
