<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile: every participant talks over loopback only (UDPv4 on 127.0.0.1 and
     shared memory). Used with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST so that no DDS
     traffic ever reaches a non-loopback address. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>local_shm</transport_id>
        <type>SHM</type>
        <!-- 16 MiB: a 640x480 rgb8 image (0.9 MB) must fit, or best-effort samples are dropped -->
        <segment_size>16777216</segment_size>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="loopback_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>loopback_udp</transport_id>
          <transport_id>local_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
