<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_msgs</name>
  <version>0.1.0</version>
  <description>Interfaces of the heli project: messages for the helicopter attitude state and reference, the servo command and the RISE attitude controller internal state, and the heli_common Python package (topic names, QoS, time helpers).</description>
  <maintainer email="heli@example.com">heli developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>
  <depend>builtin_interfaces</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <!-- heli_common (installed by this package) uses rclpy. -->
  <exec_depend>rclpy</exec_depend>

  <test_depend>ament_lint_auto</test_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
