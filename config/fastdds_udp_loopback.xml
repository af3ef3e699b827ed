<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The `udp` transport of a kiro graph (the option "transport udp" of kiro run): UDPv4 on loopback,
  nothing else.

  kiro run points FASTRTPS_DEFAULT_PROFILES_FILE here with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: the
  LOCALHOST range makes rmw_fastrtps build its own transports (UDP on loopback plus shared memory) and
  ignore this profile. The interface whitelist keeps discovery and data on 127.0.0.1, so the graph is
  still invisible beyond this machine.

  Why no shared memory: when a node process is SIGKILLed, Fast DDS's port clean-up (a port whose
  listener misses the health check is removed and created anew) can leave a live node, restarted or
  not, listening on a segment nobody writes to any more: it stays alive and receives nothing. UDP
  sockets go with the process. The price is latency (docs/decisions/0017).

  Every data writer gets a 50 ms heartbeat, as on the shm transport (fastdds_shm.xml says why).

  Tools with the default transports (ros2 topic, Foxglove, rosbag2) still see the graph: they speak
  UDP on loopback too. To start nodes by hand the same way:
    FASTRTPS_DEFAULT_PROFILES_FILE=<share>/kiro_hydraulic/config/fastdds_udp_loopback.xml \
    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET ros2 run kiro_hydraulic ...
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>kiro_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="kiro_graph_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>kiro_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="kiro_graph_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
