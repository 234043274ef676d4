<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dacsac_bringup</name>
  <version>0.1.0</version>
  <description>Launch files and YAML parameter files that start the dacsac simulator, policy and trainer nodes on an apt or Docker ROS 2 Jazzy install (ros2 launch).</description>
  <maintainer email="maintainers@dacsac.org">dacsac maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>uav_sim</exec_depend>
  <exec_depend>dacsac_policy</exec_depend>
  <exec_depend>dacsac_trainer</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
