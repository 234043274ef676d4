<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for a training farm on several computers: simulators (each with its policy node) on
  some hosts, the trainer on another (docs/ros.md, DDS discovery and scale-out across machines).

  Every participant gets one UDPv4 transport and nothing else: no shared memory, so every message of
  the farm, between two processes of one host too, is a UDP datagram, and no participant needs room in
  /dev/shm (64 MB in a default Docker container). The price is a copy through the loopback where a
  simulator and its policy node share a host. tests/test_multihost.py runs the farm with this profile
  between network namespaces and checks the bytes on their wires.

  The socket buffers are raised to 4 MiB so that a burst of full-size depth images (614 KB each at
  640 x 480 16UC1, sent as 64 KB UDP fragments) is not dropped by a small default receive buffer; Linux grants at most net.core.rmem_max / wmem_max, so raise those on the
  hosts too (sysctl -w net.core.rmem_max=4194304 net.core.wmem_max=4194304).

  Use it on every host of the farm, with the same ROS_DOMAIN_ID and SUBNET discovery:
    export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/ros_ws/src/dacsac_bringup/config/fastdds_multihost.xml
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET ROS_DOMAIN_ID=23
  On a network that drops multicast (many Wi-Fi access points), name the other hosts instead:
    export ROS_STATIC_PEERS="192.168.1.20;192.168.1.21"
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dacsac_udp_farm</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dacsac_multihost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>dacsac_udp_farm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
