cmake_minimum_required(VERSION 3.16)
project(rulelang_msgs)

# Built from the ROS 2 Jazzy PyPI wheels by scripts/build_msgs.sh (no /opt/ros needed); on a
# car with a system ROS 2 it builds the usual way with colcon.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# Every .msg of the package: the car interface (a contract with the rules, see
# docs/contracts.md) and the dispatcher's own messages.
file(GLOB _msg_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
list(SORT _msg_files)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msg_files}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

# The PyPI wheels of the message packages export their Python-binding targets with the include
# paths of the machine that built them (/opt/python/cp311-cp311/...), which do not exist here and
# make the generate step fail. Point them at this interpreter's headers instead; a system ROS 2
# install has correct paths and is left alone.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
foreach(_dep builtin_interfaces std_msgs geometry_msgs service_msgs)
  set(_target "${_dep}::${_dep}__rosidl_generator_py")
  if(TARGET ${_target})
    get_target_property(_incs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    set(_fixed "")
    foreach(_inc IN LISTS _incs)
      if(EXISTS "${_inc}")
        list(APPEND _fixed "${_inc}")
      endif()
    endforeach()
    list(APPEND _fixed ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
    list(REMOVE_DUPLICATES _fixed)
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
