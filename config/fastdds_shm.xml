<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The `shm` transport of a kiro graph (the default of kiro run): the writers' reliability timing.
  rmw_fastrtps's LOCALHOST discovery range builds the transports (UDP on 127.0.0.1 plus shared
  memory); this profile only sets what every data writer of the graph starts from.

  heartbeatPeriod 50 ms (Fast DDS's default: 3 s). A reliable reader acknowledges, and asks for a
  lost sample again, only when a heartbeat reaches it. With the default, a node waiting for its
  readers to acknowledge (joining the graph, its last samples before exit) waits up to 3 s, and a
  sample lost under load holds every later sample of that stream back until the next heartbeat
  (docs/decisions/0018). kiro run sets FASTRTPS_DEFAULT_PROFILES_FILE here unless it is already set:
  a profile of your own is kept, with its own heartbeat.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="kiro_graph_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
