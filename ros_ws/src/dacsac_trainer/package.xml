<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dacsac_trainer</name>
  <version>0.1.0</version>
  <description>DAC-SAC learner (SAC, dual experience buffer pool, delayed learning, TD3 baseline), training and evaluation commands and the ROS 2 trainer node.</description>
  <maintainer email="maintainers@dacsac.org">dacsac maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <exec_depend>dacsac_ros</exec_depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>std_srvs</depend>
  <depend>dacsac_interfaces</depend>
  <depend>uav_sim</depend>
  <depend>dacsac_policy</depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
