<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>heli_studies</name>
  <version>0.1.0</version>
  <description>Studies of the heli closed loop: Monte Carlo, sweeps, controller comparison, gain tuning and
    Sobol sensitivity over many offline runs, on Dask distributed, with tables, plots and an HTML report.</description>
  <maintainer email="heli@example.com">heli developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>heli_sim</exec_depend>
  <exec_depend>heli_control</exec_depend>
  <exec_depend>heli_offline</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pandas</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-jinja2</exec_depend>
  <exec_depend>python3-plotly</exec_depend>
  <!-- dask.distributed and SALib: pip packages (requirements.lock), no rosdep keys. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
