<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dacsac_drone</name>
  <version>0.1.0</version>
  <description>MAVLink bridge to a PX4 / ArduPilot autopilot: cmd_vel to velocity setpoints, telemetry to odom, with a hold/enable, geofence and stale-command safety chain.</description>
  <maintainer email="maintainers@dacsac.org">dacsac maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <exec_depend>dacsac_ros</exec_depend>
  <exec_depend>uav_sim</exec_depend>
  <exec_depend>dacsac_policy</exec_depend>
  <exec_depend>dacsac_trainer</exec_depend>
  <depend>sensor_msgs</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>nav_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rcl_interfaces</depend>
  <exec_depend>python3-pymavlink</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
