<?xml version="1.0" encoding="UTF-8" ?>
<!-- Keeps every DDS socket on 127.0.0.1: one UDPv4 transport whitelisted to the loopback
     address, no built-in transports (no shared memory, no external interface), and loopback as
     metatraffic locator and initial peer, so discovery works without multicast; frequent
     announcements, so participants started seconds apart find each other quickly. Point
     FASTRTPS_DEFAULT_PROFILES_FILE at your own profile to run across a real network. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_loopback</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>64</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="marsdeploy_loopback" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <!-- Participants of one graph start seconds apart (imports); announce often enough that
             a late starter is found within half a second, not the default 3 s. -->
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period>
              <sec>0</sec>
              <nanosec>100000000</nanosec>
            </period>
          </initialAnnouncements>
        </discovery_config>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
  <!-- Reliable writers announce what they hold every 50 ms (default 3 s), so a reader acks, or
       asks for a lost sample, within that time: a run's end (waiting until every sample is
       acknowledged) then costs milliseconds instead of up to a 3 s heartbeat period. -->
  <data_writer profile_name="marsdeploy_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
