<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dacsac_policy</name>
  <version>0.1.0</version>
  <description>DAC-SAC networks (self-attention CNN actor and critic), safe weight transport and the ROS 2 policy node that turns depth images into velocity commands.</description>
  <maintainer email="maintainers@dacsac.org">dacsac maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <exec_depend>dacsac_ros</exec_depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>dacsac_interfaces</depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
