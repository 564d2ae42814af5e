<?xml version="1.0" encoding="UTF-8" ?>
<!--
  vibrogyro's Fast DDS profile: DDS stays on this machine. This profile alone configures
  discovery and transports: run with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
  (scripts/ros_env.sh and the runner set it) and FASTDDS_DEFAULT_PROFILES_FILE pointing here.
  * UDPv4 bound to 127.0.0.1 only (interfaceWhiteList): every socket, input and output, is
    on loopback, so no packet leaves the machine and none from outside is read.
  * Discovery by unicast to 127.0.0.1 (initial peers: participant ports 0..31 of the
    domain), listening on 127.0.0.1 only; no multicast locator at all.
  * SHM with a 32 MiB segment: full-rate sample batches (up to ~1.3 MB each) between
    processes would overflow the 512 KiB default segment and stall reliable writers.
  * No user-data locator list: each transport announces its own (SHM, and UDPv4 on the
    whitelisted 127.0.0.1), so user data goes by SHM. A defaultUnicastLocatorList of the
    UDPv4 locator alone sent it all over UDP loopback: a 1.8 MB batch is ~30 datagrams,
    which overflowed a slow reader's socket buffer, and the lost small messages (/clock,
    mass_state, imu_truth) were repaired only at the writer's 3 s heartbeat.
  * useBuiltinTransports=false: the built-in UDP transport (all interfaces, multicast)
    is never created.
  Why not ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: rmw_fastrtps then appends its own SHM
  and UDPv4 transports (no interface list) to the profile's, and that UDPv4 transport binds
  an output socket on 0.0.0.0 and one on every external interface in each process.
-->
<dds>
  <profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>vibrogyro_udp_loopback</transport_id>
        <type>UDPv4</type>
        <!-- participants per domain reached by the unicast discovery (as rmw's LOCALHOST) -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>vibrogyro_shm</transport_id>
        <type>SHM</type>
        <segment_size>33554432</segment_size>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="vibrogyro_localhost" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- a unicast locator and no multicast one: no default multicast locator -->
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <!-- no defaultUnicastLocatorList: user data then goes by SHM between the processes
             of this machine (UDPv4 on 127.0.0.1 only where SHM cannot); see the header -->
        <userTransports>
          <transport_id>vibrogyro_shm</transport_id>
          <transport_id>vibrogyro_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
