<?xml version="1.0" encoding="UTF-8" ?>
<!-- The project's Fast DDS profile for runs on one machine (launcher, tests, bench: chute_mapper/ros/dds.py sets
     FASTRTPS_DEFAULT_PROFILES_FILE and FASTDDS_DEFAULT_PROFILES_FILE to this file, with
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and RMW_IMPLEMENTATION=rmw_fastrtps_cpp).

     * Transports: UDPv4 on 127.0.0.1 only (interfaceWhiteList) and shared memory; the built-in transports
       (UDP on every interface) are off. The participant's discovery and data ports bind 127.0.0.1, not 0.0.0.0.
     * Discovery: lease 5 s, announced every 0.25 s: late joiners matched in under 0.85 s on this kind of
       machine (../../shared/notes/ros2-on-pypi.md).

     For nodes on several machines, use a profile of your own that lists the floor network's address of each
     machine in interfaceWhiteList (docs/reliability.md, "Network"). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>chute_mapper_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>chute_mapper_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="chute_mapper_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>chute_mapper_udp_loopback</transport_id>
        <transport_id>chute_mapper_shm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>5</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
