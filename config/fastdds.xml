<?xml version="1.0" encoding="UTF-8"?>
<!--
  FastDDS profile for camera images on one host (docs/stack.md): the default transports lose or delay
  640x480 images at 30 Hz; a 16 MB shared-memory segment delivers them in about 8 ms with nothing
  lost. UDP stays for discovery and for peers without shared memory, bound to loopback only, so no
  traffic leaves this host. Select it with FASTRTPS_DEFAULT_PROFILES_FILE=<path to this file>.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shared_memory</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pa_bicoop_ros" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shared_memory</transport_id>
        <transport_id>loopback_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
