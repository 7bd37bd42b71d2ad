#!/bin/bash
# Source ROS 2 Jazzy and the workspace, put our command-line tools on PATH, then run the command
# (subgoal-demo ..., subgoal-bag ..., subgoal-foxglove ..., ros2 run / ros2 launch ...).
set -e
source /opt/ros/jazzy/setup.bash
source /subgoal/ros_ws/install/setup.bash
for pkg in subgoal_bringup subgoal_bag subgoal_planner; do
    PATH="/subgoal/ros_ws/install/$pkg/lib/$pkg:$PATH"
done
export PATH
exec "$@"
