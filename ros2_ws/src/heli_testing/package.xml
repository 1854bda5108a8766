<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_testing</name>
  <version>0.1.0</version>
  <description>Test support of the heli project, imported by tests and benchmarks only: the host-starvation judge of real-time flights, the SCHED_FIFO guard of a test session, the bare-rclpy floors of the lockstep graph, real-time stream statistics and the pinned deterministic figures.</description>
  <maintainer email="heli@example.com">heli developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>heli_msgs</exec_depend>
  <exec_depend>heli_runtime</exec_depend>
  <exec_depend>heli_offline</exec_depend>
  <exec_depend>heli_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
