# The PyPI ROS 2 wheels install their CMake configs, typesupports and ament index into the virtual
# environment; rosidl looks its typesupports up in the ament index of AMENT_PREFIX_PATH at configure
# time. subgoal_venv_prefix() adds $VIRTUAL_ENV to it when it is not there (a plain `colcon build`
# in the venv): a no-op on a ROS install, where sourcing its setup already set it.
macro(subgoal_venv_prefix)
  if(DEFINED ENV{VIRTUAL_ENV} AND EXISTS "$ENV{VIRTUAL_ENV}/share/ament_index")
    set(_venv "$ENV{VIRTUAL_ENV}")
    if(NOT ":$ENV{AMENT_PREFIX_PATH}:" MATCHES ":${_venv}:")
      if("$ENV{AMENT_PREFIX_PATH}" STREQUAL "")
        set(ENV{AMENT_PREFIX_PATH} "${_venv}")
      else()
        set(ENV{AMENT_PREFIX_PATH} "$ENV{AMENT_PREFIX_PATH}:${_venv}")
      endif()
    endif()
    list(APPEND CMAKE_PREFIX_PATH "${_venv}")
  endif()
endmacro()

# The PyPI ROS 2 wheels were built in a manylinux image: the imported targets of their message
# packages (e.g. geometry_msgs::geometry_msgs__rosidl_generator_py) list that image's Python and
# numpy include directories (/opt/python/cp311-cp311/...) in INTERFACE_INCLUDE_DIRECTORIES, and
# CMake's generate step fails on the missing paths. subgoal_fix_wheel_include_dirs(<pkg>...) maps
# them onto this interpreter's include directory and this environment's numpy: a no-op on a ROS
# install, whose targets carry no such paths. Shared by our interface packages (included by path).
function(subgoal_fix_wheel_include_dirs)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development)
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c "import numpy; print(numpy.get_include())"
    OUTPUT_VARIABLE _numpy_include OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc)
  if(NOT _rc EQUAL 0)
    message(FATAL_ERROR "numpy is not importable by ${Python3_EXECUTABLE}")
  endif()
  foreach(_pkg IN LISTS ARGN)
    foreach(_suffix rosidl_generator_py rosidl_generator_c rosidl_typesupport_c
                    rosidl_typesupport_fastrtps_c rosidl_typesupport_introspection_c
                    rosidl_typesupport_cpp rosidl_typesupport_fastrtps_cpp
                    rosidl_typesupport_introspection_cpp rosidl_generator_cpp)
      set(_target "${_pkg}::${_pkg}__${_suffix}")
      if(NOT TARGET ${_target})
        continue()
      endif()
      get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
      if(NOT _dirs)
        continue()
      endif()
      set(_fixed "")
      foreach(_dir IN LISTS _dirs)
        if(_dir MATCHES "^/opt/python/[^/]+/include/python")
          list(APPEND _fixed "${Python3_INCLUDE_DIRS}")
        elseif(_dir MATCHES "^/opt/python/.*/numpy/.*include")
          list(APPEND _fixed "${_numpy_include}")
        else()
          list(APPEND _fixed "${_dir}")
        endif()
      endforeach()
      list(REMOVE_DUPLICATES _fixed)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
    endforeach()
  endforeach()
endfunction()

# Installed libraries find each other and the wheels' libraries without LD_LIBRARY_PATH: the
# Python extensions in lib/python3.X/site-packages/<pkg>/ look three levels up (lib/), the
# libraries in lib/ beside themselves, and both in the directories they were linked from.
macro(subgoal_interface_rpath)
  set(CMAKE_INSTALL_RPATH "$ORIGIN;$ORIGIN/../../..")
  set(CMAKE_INSTALL_RPATH_USE_LINK_PATH ON)
endmacro()
