<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS profile of the graph's node processes (antislip_ros.graph.DDS_PROFILE), unless
     FASTDDS_DEFAULT_PROFILES_FILE names another. A reliable writer learns that its readers have
     a sample from their acknowledgement of its next heartbeat; at Fast DDS's default period of
     3 s, the plant's wait for its last step to be acknowledged (and the recorder's, the replay's)
     took 1 to 2 s of every run. Here a writer that has unacknowledged samples sends a heartbeat
     every 0.1 s. -->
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
