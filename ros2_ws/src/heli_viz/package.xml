<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_viz</name>
  <version>0.1.0</version>
  <description>Live visualisation of the heli stack: the heli_foxglove node, a Foxglove WebSocket server (foxglove-sdk) serving the stack's streams under the names of a bag's topics, and a Foxglove layout that works live and on a bag.</description>
  <maintainer email="heli@example.com">heli developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>heli_msgs</exec_depend>
  <exec_depend>heli_runtime</exec_depend>
  <exec_depend>heli_control</exec_depend>
  <exec_depend>heli_bags</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- foxglove-sdk, from PyPI (pinned in requirements.lock); no rosdep key. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
