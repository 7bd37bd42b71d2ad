cmake_minimum_required(VERSION 3.16)
project(tf2_msgs NONE)
# A fallback for the PyPI-wheel venv, which has no tf2_msgs: only TFMessage, the message /tf and
# /tf_static carry, built from its Jazzy definition so that tf_broadcaster publishes /tf live.
# `make setup` builds it only where tf2_msgs does not import (ros_ws/fallback/README.md); on a ROS
# install the real package is used and this one is never built.

include(../../src/subgoal_interfaces/cmake/wheel_include_dirs.cmake)
subgoal_venv_prefix()
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
enable_language(C CXX)

subgoal_interface_rpath()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)
subgoal_fix_wheel_include_dirs(builtin_interfaces std_msgs geometry_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
