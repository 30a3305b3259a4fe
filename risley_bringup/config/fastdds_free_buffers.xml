<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Opt-in Fast DDS profile (rmw_fastrtps_cpp): every sample buffer is freed once the
  sample is taken.  Use it where a publisher on the graph may send huge messages:

    export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/config/fastdds_free_buffers.xml
    export RMW_FASTRTPS_USE_QOS_FROM_XML=1

  rmw's default (PREALLOCATED_WITH_REALLOC) keeps each reader's buffers at the
  largest sample seen: after one 10000 x 10000 image the tracker holds 96 MB more,
  for good (bounded: more such images add nothing).  With this profile it holds
  0.5 MB more.  The price, measured with the quick dynamic-50mm-perfect run of
  risley experiment on 2 cores: RMSE 0.91 px (mean of 6 runs, 0.87-1.01) against
  0.76 px (8 runs, 0.66-0.94) with rmw's default, since each 1.4 MB frame is then
  allocated anew.  So it is not the default.  It carries the transports and the discovery
  announcement period of fastdds.xml (a process reads one profile file).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>risley_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <maxMessageSize>4194304</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>risley_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="risley_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>risley_shm</transport_id>
          <transport_id>risley_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>200000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="risley_writer" is_default_profile="true">
      <qos>
        <publishMode>
          <kind>SYNCHRONOUS</kind>
        </publishMode>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="risley_reader" is_default_profile="true">
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_reader>
  </profiles>
</dds>
