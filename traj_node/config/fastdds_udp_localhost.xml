<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS participant profile for the traj_node process: UDP on the loopback interface only,
  no shared-memory transport.

  Fast DDS 2.14 (ROS 2 Jazzy) sleeps 333 ms while it opens a peer's shared-memory port that
  looks idle, holding locks every send of the participant needs: the setpoint stream stops
  for 333 ms. Without the shared-memory transport the node never opens such a port, and a
  peer's own wait cannot hold up the node's sends (docs/node.md, "DDS transport").

  Use it for the node's process alone, with a discovery range other than LOCALHOST (with
  LOCALHOST, rmw_fastrtps_cpp sets its transports itself, shared memory included):

    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET \
    FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix traj_node)/share/traj_node/config/fastdds_udp_localhost.xml \
    ros2 run traj_node traj_node

  Peers keep their own transports: they reach the node over loopback UDP.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>traj_node_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="traj_node_udp_loopback" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>traj_node_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
