<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile for the gp3_ros stack (set FASTRTPS_DEFAULT_PROFILES_FILE to this file;
     `gp3 stack` and launch/gp3_stack.launch.py do). The default 512 KiB shared-memory segment is
     smaller than one layer image (15 x 192 x 192 = 553 KB): reliable delivery then falls back to
     fragment repair (12-17 ms). A 16 MiB segment carries it in one piece (p99 about 3 ms);
     UDPv4 stays for everything that is not on this machine. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>gp3_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>gp3_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="gp3_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>gp3_shm</transport_id>
        <transport_id>gp3_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
