<?xml version="1.0" encoding="UTF-8" ?>
<!--
  vibrogyro's Fast DDS profile for nodes on several hosts of one LAN: a TEMPLATE.
  @INTERFACE@ is replaced by the interface the hosts share, by name (eth0) or IPv4 address;
  `python -m vibrogyro_ros.runner.lan` (or scripts/lan_env.sh, from VIBROGYRO_DDS_INTERFACE)
  writes the filled-in profile. See docs/multihost.md.
  * UDPv4 on that one interface only (allowlist): DDS traffic stays on the LAN the robot's
    computers share, never on another network the host is on. Discovery is the standard
    multicast one on that interface (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET), or unicast to
    ROS_STATIC_PEERS.
  * No shared-memory transport: each host is its own machine.
  * Datagrams of at most @MAX_MESSAGE_SIZE@ bytes: below a 1500-byte Ethernet MTU, so a
    large sample travels as DDS fragments that a lost packet costs one resend each, not as
    IP fragments of which losing any one loses the whole datagram (with 2 % packet loss a
    64 kB datagram, 45 frames, would arrive 40 % of the time).
  * Reliable writers send a heartbeat every 10 ms (Fast DDS: 3 s), so a reader learns of a
    lost fragment and asks for it again within a round trip, not seconds later (docs/multihost.md:
    with 2 % loss, 3 s heartbeats slowed a run to 0.27x real time).
  * useBuiltinTransports=false: the built-in transports (all interfaces, SHM) are never made.
-->
<dds>
  <profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>vibrogyro_udp_lan</transport_id>
        <type>UDPv4</type>
        <maxMessageSize>@MAX_MESSAGE_SIZE@</maxMessageSize>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
        <interfaces>
          <allowlist>
            <interface name="@INTERFACE@"/>
          </allowlist>
        </interfaces>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="vibrogyro_lan" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>vibrogyro_udp_lan</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="vibrogyro_lan_writer" is_default_profile="true">
      <times>
        <heartbeat_period>
          <sec>0</sec>
          <nanosec>10000000</nanosec>
        </heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
