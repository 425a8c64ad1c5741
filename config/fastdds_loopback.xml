<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the graph's processes when their DDS traffic stays on this machine
  (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the default of slungload fly, start_graph.sh and
  flight.launch.py; slungload_ros/io/dds_transport.py puts it in force). UDP on the loopback
  only, without the shared-memory transport: Fast DDS 2.14 opens a shared-memory port of a
  newly discovered participant on the first send to it, with a health check that waits in
  steps of a third of a second, holding up every publish of the sending process, when that
  participant does not answer at once (a ros2 command starting on a busy station).
  docs/design.md, "Participants that join".
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>slungload_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <!-- as rmw_fastrtps's LOCALHOST range: the participant ports probed on 127.0.0.1 -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="slungload_graph_loopback" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>slungload_loopback_udp</transport_id>
      </userTransports>
      <builtin>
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
</profiles>
