cmake_minimum_required(VERSION 3.8)
project(heli_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

# Explicit list (no glob) so adding a message is a visible change of this file.
set(msg_files
  "msg/AttitudeState.msg"
  "msg/AttitudeReference.msg"
  "msg/RiseControllerState.msg"
  "msg/SuperTwistingState.msg"
  "msg/ServoCommand.msg"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)

# The PyPI tool chain ships no ament lint wheels; tests of this package are the generated code itself.
if(BUILD_TESTING)
  find_package(ament_lint_auto QUIET)
  if(ament_lint_auto_FOUND)
    ament_lint_auto_find_test_dependencies()
  endif()
endif()

ament_package()
