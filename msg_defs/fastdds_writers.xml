<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS profile of the antislip_ros graph's own processes (msg_defs/dds_profile.py):
     every reliable writer sends a heartbeat every 0.1 s while a reader has not acknowledged a
     sample (Fast DDS's default period is 3 s). -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <data_writer profile_name="antislip_ros_writer" is_default_profile="true">
      <times>
        <heartbeat_period>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
