<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_offline</name>
  <version>0.1.0</version>
  <description>Offline simulation of the heli project, with no ROS: scenario files and their schema, the closed loop in plain Python and its compiled (numba) core, metrics, trajectories, figures and run outputs.</description>
  <maintainer email="heli@example.com">heli developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>heli_runtime</exec_depend>
  <exec_depend>heli_sim</exec_depend>
  <exec_depend>heli_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-jinja2</exec_depend>
  <exec_depend>python3-plotly</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
