<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the heli project: the launch file, the stack parameter files, the process launcher (heli_launch) and the one-process harness (heli_run).</description>
  <maintainer email="heli@example.com">heli developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>heli_msgs</exec_depend>
  <exec_depend>heli_runtime</exec_depend>
  <exec_depend>heli_offline</exec_depend>
  <exec_depend>heli_bags</exec_depend>
  <exec_depend>heli_sim</exec_depend>
  <exec_depend>heli_control</exec_depend>
  <exec_depend>heli_viz</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- launch / launch_ros: for `ros2 launch` on a full ROS 2 install (not installable from PyPI). -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
