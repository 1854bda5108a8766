<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_bags</name>
  <version>0.1.0</version>
  <description>Bags of the heli project: a rosbag2-compatible MCAP writer and reader (format version 9), the recorder node, replay, the regression replay of a recorded flight through a fresh controller, and the report of a bag.</description>
  <maintainer email="heli@example.com">heli developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>heli_msgs</exec_depend>
  <exec_depend>heli_runtime</exec_depend>
  <exec_depend>heli_control</exec_depend>
  <exec_depend>heli_offline</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
