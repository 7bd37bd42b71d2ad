cmake_minimum_required(VERSION 3.16)
project(subgoal_interfaces NONE)
# the typed messages, actions and service of the subgoal graph (README.md; docs/interfaces.md)

include(cmake/wheel_include_dirs.cmake)
subgoal_venv_prefix()
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)
enable_language(C CXX)

subgoal_interface_rpath()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Task.msg"
  "msg/RecognizedObject.msg"
  "msg/RecognizedObjectArray.msg"
  "msg/ObjectError.msg"
  "msg/ExecutiveState.msg"
  "msg/ExplorationState.msg"
  "msg/RunEvent.msg"
  "msg/DriverState.msg"
  "srv/Lift.srv"
  "action/GoTo.action"
  "action/RunMission.action"
  "action/Rearrange.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)
subgoal_fix_wheel_include_dirs(builtin_interfaces std_msgs geometry_msgs action_msgs
  unique_identifier_msgs service_msgs)

# colcon test: the interface tests with pytest (test/test_interfaces.py; the repository's conftest loads the build)
if(BUILD_TESTING)
  find_package(ament_cmake_pytest REQUIRED)
  ament_add_pytest_test(test_interfaces test/test_interfaces.py TIMEOUT 300)
endif()

install(FILES cmake/wheel_include_dirs.cmake DESTINATION share/${PROJECT_NAME}/cmake)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
