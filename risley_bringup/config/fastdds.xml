<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile risley runs with (rmw_fastrtps_cpp): env.sh, `risley launch` and the
  launch files set FASTRTPS_DEFAULT_PROFILES_FILE to this file unless it is set already.

  Shared memory with a segment large enough for camera frames.  Fast DDS's built-in
  shared-memory transport has a 512 KB segment, so a 1360 x 1024 mono8 frame (1.4 MB) went
  over UDP in fragments.  Measured with `risley bench` on 2 cores (camera-sized frames at
  30 Hz between two processes): the tracker's reader (reliable, keep last 2) got them in
  25 ms median without this profile, 5 ms with it; a best-effort reader (sensor-data QoS, as
  `ros2 topic hz` uses) got 1-7 of 90 frames without it, 90 of 90 with it.  The quick
  dynamic-50mm-perfect run of `risley experiment`: latency p95 33-35 ms -> 18-19 ms, RMSE
  0.71-0.85 px -> 0.58-0.62 px.

  UDP stays for discovery and for whatever shared memory cannot carry, bound to loopback
  (127.0.0.1) only: nothing leaves this machine.

  Participants announce themselves every 0.2 s instead of Fast DDS's 3 s.  A process that
  joins a running graph (ros2 topic echo, ros2 lifecycle, the experiment's recorder) often
  missed the graph's answer to its first announcements and found the nodes only at the
  next periodic one: a new node saw the sim graph's /tracker/observation publisher after
  0.0-2.6 s (median 2.6 s, 8 tries) with 3 s, after 0.1-0.7 s (median 0.12 s, 16 tries)
  with 0.2 s.  The cost, measured beside the running sim graph (docs/results.md, "Joining a
  running graph"): 0.73 MB/s on loopback against 0.04 MB/s with 3 s; a joiner then hears the
  graph within 0.5 s 85-95 % of the time, the rest within 1.1 s.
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
  </profiles>
</dds>
