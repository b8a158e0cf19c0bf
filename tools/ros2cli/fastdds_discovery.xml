<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile for faster discovery on one machine.

  A new participant (e.g. a `ros2` command) learns about an existing one only when that one
  next announces itself: every 3 s by default, so a fresh `ros2 node list` or a new test
  process waits 0-3 s (measured: 0.02-2.8 s, median ~2 s). Announcing every 0.5 s bounds the
  wait at ~0.5 s, for a few hundred bytes per participant per period on localhost.
  Use: export FASTRTPS_DEFAULT_PROFILES_FILE=/path/to/this/file (before any node starts).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="amph_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
