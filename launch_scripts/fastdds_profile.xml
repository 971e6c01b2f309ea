<?xml version="1.0" encoding="UTF-8" ?>
<!-- Faster discovery between the project's processes (all on loopback: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
     Measured on this kind of machine: late joiners matched in under 0.85 s (../shared/notes/ros2-on-pypi.md). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="chute_mapper_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>5</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
