<?xml version="1.0" encoding="UTF-8" ?>
<!--
  vibrogyro's Fast DDS profile: DDS stays on this machine.
  * UDPv4 bound to 127.0.0.1 only (interfaceWhiteList), so no packet leaves loopback.
  * SHM with a 32 MiB segment: full-rate sample batches (up to ~1.3 MB each) between
    processes would overflow the 512 KiB default segment and stall reliable writers.
  * useBuiltinTransports=false: the built-in UDP transport (all interfaces, multicast)
    is never created.
  Point FASTDDS_DEFAULT_PROFILES_FILE here and set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
-->
<dds>
  <profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>vibrogyro_udp_loopback</transport_id>
        <type>UDPv4</type>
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
        <userTransports>
          <transport_id>vibrogyro_shm</transport_id>
          <transport_id>vibrogyro_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
