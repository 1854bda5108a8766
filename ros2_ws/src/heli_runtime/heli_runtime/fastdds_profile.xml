<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS settings a heli process takes unless its environment names a profile file of its own
  (heli_runtime.node_main.middleware_defaults).

  A reliable reader hands samples over in order: one the transport lost holds back every later sample of
  its writer until the reader learns of the gap from a heartbeat and asks for it again. Fast DDS's own
  periodic heartbeat comes every 3 s, so one lost measurement starved the controller's input long enough
  for its failsafe (input_timeout) while every process ran. A heartbeat every 10 ms repairs such a loss
  within a few ticks of a 250-500 Hz stream. The response delays stay Fast DDS's (5 ms): with none, the
  genuine `ros2 launch` of the stack stalled an input stream for 250 ms about 2 s after the start in 4 of
  5 launches (docs/timing_and_qos.md).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="heli_data_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>10000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
