<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS settings a heli process takes unless its environment names a profile file of its own
  (heli_runtime.node_main.middleware_defaults). docs/timing_and_qos.md has the measurements behind each.

  Writers: a reliable reader hands samples over in order, so one sample the transport lost holds back
  every later sample of its writer until the reader learns of the gap from a heartbeat and asks for it
  again. Fast DDS's own periodic heartbeat comes every 3 s: one lost measurement starved the controller's
  input past its failsafe timeout while every process ran. A heartbeat every 10 ms repairs such a loss
  within a few ticks of a 250-500 Hz stream. The response delays stay Fast DDS's (5 ms): with none, the
  genuine `ros2 launch` of the stack stalled an input stream for 250 ms about 2 s after the start in 4 of
  5 launches.

  Participants: the shared-memory transport with a health-check timeout of 30 ms, and UDPv4. A process
  that opens another's shared-memory port (as every peer does when a node joins or is restarted) first
  waits until that port's listener shows it is alive, which an idle listener does once per third of the
  timeout: with Fast DDS's 1000 ms a publish() waited there for up to 333 ms (`./heli bench shm_restart`),
  with 30 ms for about 10 ms.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>heli_shm</transport_id>
        <type>SHM</type>
        <healthy_check_timeout_ms>30</healthy_check_timeout_ms>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>heli_udpv4</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="heli_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>heli_shm</transport_id>
          <transport_id>heli_udpv4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="heli_data_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>10000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
