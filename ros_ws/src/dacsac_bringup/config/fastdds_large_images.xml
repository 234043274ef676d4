<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for full-size depth images between processes on one computer (camera driver,
  policy_node, recorder). Fast DDS's default shared-memory segment is too small for a 640x480 16UC1
  image (614 KB), so such images travel as fragments, and a best-effort reader (REP 2003 sensor QoS)
  loses every image one of whose fragments it missed: `dacsac bench drone` measured 45 % of 30 Hz
  frames answered with the defaults and 100 % with this profile (docs/real_drone.md).

  It gives every participant one shared-memory transport with a 16 MiB segment and messages up to
  4 MiB, and no network transport at all: nothing leaves this computer. Every process of the flight
  (the camera driver too) must use it:
    export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/ros_ws/src/dacsac_bringup/config/fastdds_large_images.xml
  For nodes on several computers, add a UDPv4 transport descriptor to userTransports.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dacsac_shm_large</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <maxMessageSize>4194304</maxMessageSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dacsac_large_images" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>dacsac_shm_large</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
