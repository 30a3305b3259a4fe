<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS settings of the risley nodes (rmw_fastrtps_cpp).  Every node loads this
  file unless FASTRTPS_DEFAULT_PROFILES_FILE names another (risley_ros/node_main.py;
  env.sh exports it for the other tools), with RMW_FASTRTPS_USE_QOS_FROM_XML=1 so
  that rmw leaves these policies to it.

  historyMemoryPolicy DYNAMIC: a sample's buffer is freed when the sample is taken.
  rmw's default (PREALLOCATED_WITH_REALLOC) keeps each buffer at the largest sample
  seen, so one hostile 10000 x 10000 image kept 96 MB in the tracker for good.
  publishMode SYNCHRONOUS is rmw_fastrtps's own default on Jazzy, kept as it is.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="risley_writer" is_default_profile="true">
      <qos>
        <publishMode>
          <kind>SYNCHRONOUS</kind>
        </publishMode>
      </qos>
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="risley_reader" is_default_profile="true">
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_reader>
  </profiles>
</dds>
