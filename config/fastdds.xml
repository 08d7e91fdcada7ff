<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant defaults for the stack (used by the launch scripts through
     FASTRTPS_DEFAULT_PROFILES_FILE, the Fast DDS 2.x name). Processes that start together on a busy machine miss each
     other's first discovery announcements; announcing every 100 ms for the first 5 s and every
     second afterwards (instead of 5 x 100 ms, then every 3 s) bounds the discovery delay. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="excavator_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>50</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
          <leaseDuration><sec>10</sec><nanosec>0</nanosec></leaseDuration>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
