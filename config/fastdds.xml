<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of the hsv nodes: quicker discovery, nothing else.

  By default a Fast DDS 2.14 participant re-announces itself every 3 s, and a node
  started after its peers is often found only at a peer's next announcement, so a
  multi-process run waited up to 3 s per start. With announcements every 0.25 s
  (and ten initial ones 50 ms apart) `hsv sil --engine processes` of a 10 s
  scenario takes 2.6-3.2 s instead of 5.6-8.5 s (docs/benchmarks.md).
  hsv_ros.ros points FASTRTPS_DEFAULT_PROFILES_FILE here unless it is already set.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="hsv_quick_discovery" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
            <initialAnnouncements>
              <count>10</count>
              <period><sec>0</sec><nanosec>50000000</nanosec></period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
