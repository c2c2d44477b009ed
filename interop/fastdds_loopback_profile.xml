<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS settings that discover BehAct's loopback-only Cyclone DDS participants (the bridge,
     the simulator): the same as interop::LoopbackParticipantQos. For a ROS 2 node on
     rmw_fastrtps: FASTRTPS_DEFAULT_PROFILES_FILE=<this file>, and ROS_LOCALHOST_ONLY unset
     (this profile already keeps Fast DDS on 127.0.0.1). See interop/README.md. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>behact_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <!-- Cyclone's automatic participant indices 0..32 (MaxAutoParticipantIndex). -->
      <maxInitialPeersRange>33</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="behact_loopback" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>behact_udp_loopback</transport_id>
      </userTransports>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
      </defaultUnicastLocatorList>
      <builtin>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
      </builtin>
    </rtps>
  </participant>
</profiles>
