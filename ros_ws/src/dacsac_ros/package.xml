<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dacsac_ros</name>
  <version>0.1.0</version>
  <description>What every dacsac ROS 2 node shares: QoS profiles, stamp helpers, the parameter table, the resilient spin loop and the stack's ROS domain.</description>
  <maintainer email="maintainers@dacsac.org">dacsac maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>rcl_interfaces</depend>
  <depend>builtin_interfaces</depend>
  <exec_depend>domain_coordinator</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
