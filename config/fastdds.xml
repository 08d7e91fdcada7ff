<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant defaults for the stack, used by the launch scripts and the tests through
     FASTRTPS_DEFAULT_PROFILES_FILE (the Fast DDS 2.x name) with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT,
     so that rmw_fastrtps takes its transports from here instead of building its own.

     Transport: UDPv4 on the loopback interface only, discovery by unicast to the local host's
     participant ports (no multicast): nothing beyond this host is discovered, as with the
     LOCALHOST range. No shared-memory transport: when a new reader appears (a restarted recorder,
     a console), the first send to its shared-memory port opens the port on the sending thread,
     which health-checks it and could block a publisher (the plant's sampling loop) for up to 1 s;
     a send over UDP never waits for a reader. See the README, "Readers never stall writers".

     Discovery: processes that start together on a busy machine miss each other's first
     announcements; announcing every 100 ms for the first 5 s and every second afterwards (instead
     of 5 x 100 ms, then every 3 s) bounds the discovery delay.

     Writers: a heartbeat every 100 ms instead of every 3 s while a reader has not acknowledged
     every sample. A reliable sample lost on the way (a reader's socket buffer overflowing, e.g.
     while a foreign 11 MB message is being resent to it) is repaired only after the writer's next
     heartbeat, and the reader delivers nothing of that topic until then: with 3 s, a recorder
     missed by one odometry datagram lagged up to 2.6 s; with 100 ms, under 0.3 s
     (tests/test_command_path.py). Once everything is acknowledged no heartbeats are sent. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="excavator_participant" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>loopback_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
      </defaultUnicastLocatorList>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>50</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
          <leaseDuration><sec>10</sec><nanosec>0</nanosec></leaseDuration>
        </discovery_config>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="excavator_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
