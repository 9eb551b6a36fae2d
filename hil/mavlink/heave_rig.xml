<?xml version="1.0"?>
<!--
  heave_rig: the crane rig's MAVLink 2 dialect (docs/rig-interface.md is its spec).

  Only what common.xml has no message for: the crane's joint sensors and chamber pressures,
  the Stewart platform's leg-length feedback, the deck's MRU, and the rig's own valve/watchdog status.
  Everything else (HIGHRES_IMU, LOCAL_POSITION_NED, ATTITUDE, SET_ACTUATOR_CONTROL_TARGET,
  SET_POSITION_TARGET_LOCAL_NED, COMMAND_LONG/ACK, HEARTBEAT, TIMESYNC) is common.xml.
  RIG_TRUTH is the emulator's ground truth (validation only).
  Message ids 53100-53109 are reserved for this dialect. Compiled by hil/mavlink/dialect.py
  with pymavlink's mavgen into a cache on first import.
-->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="RIG_VALVE_STATE">
      <description>The rig's own valve state machine (its watchdog lives in it).</description>
      <entry value="0" name="RIG_VALVE_STATE_DISARMED"><description>Valves neutral, load-holding valves closed; waiting for an arm command.</description></entry>
      <entry value="1" name="RIG_VALVE_STATE_ARMED"><description>Valves follow SET_ACTUATOR_CONTROL_TARGET; load-holding valves open.</description></entry>
      <entry value="2" name="RIG_VALVE_STATE_SAFE"><description>Tripped (deadman, bad command, operator): valves neutral, load-holding valves closed until an explicit arm.</description></entry>
    </enum>
    <enum name="RIG_SAFE_REASON">
      <description>Why the rig last left ARMED.</description>
      <entry value="0" name="RIG_SAFE_REASON_NONE"><description>Never tripped.</description></entry>
      <entry value="1" name="RIG_SAFE_REASON_DEADMAN"><description>No valve command within the deadman time.</description></entry>
      <entry value="2" name="RIG_SAFE_REASON_DISARM"><description>Disarmed by command.</description></entry>
      <entry value="3" name="RIG_SAFE_REASON_BAD_COMMAND"><description>A valve command with a non-finite or out-of-range value.</description></entry>
      <entry value="4" name="RIG_SAFE_REASON_ESTOP"><description>Emergency stop by command.</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="53100" name="RIG_JOINT_SENSORS">
      <description>Crane joint sensors and chamber pressures of one rig sample (sent once per 5 ms period, after the sample's HIGHRES_IMU, LOCAL_POSITION_NED, ATTITUDE and RIG_PLATFORM_LEGS: it closes the sample).</description>
      <field type="uint64_t" name="time_usec" units="us">Sample time, rig clock (microseconds since rig boot); the same value in every message of the sample.</field>
      <field type="int32_t[2]" name="encoder_counts">Raw joint encoder counts of q1 and q2 (zero at 0 rad, counts_per_rev per revolution, positive in the joint's positive sense).</field>
      <field type="float" name="telescope_m" units="m">Telescope extension q3 from the potentiometer.</field>
      <field type="float[3]" name="piston_pressure_pa" units="Pa">Piston-side chamber pressures of cylinders 1, 2, 3 (absolute).</field>
      <field type="uint32_t" name="sample_seq">Rig sample counter, from 0 at rig boot, +1 per period.</field>
    </message>
    <message id="53101" name="RIG_PLATFORM_LEGS">
      <description>Stewart platform leg-length feedback of one rig sample.</description>
      <field type="uint64_t" name="time_usec" units="us">Sample time, rig clock.</field>
      <field type="float[6]" name="leg_length_m" units="m">Leg lengths 1..6 (the platform PLC's order).</field>
    </message>
    <message id="53102" name="RIG_STATUS">
      <description>The rig's valve state and watchdog, 10 Hz and at once on every change.</description>
      <field type="uint64_t" name="time_usec" units="us">Rig clock.</field>
      <field type="uint8_t" name="valve_state" enum="RIG_VALVE_STATE">Valve state.</field>
      <field type="uint8_t" name="safe_reason" enum="RIG_SAFE_REASON">Why it last left ARMED.</field>
      <field type="uint8_t" name="load_holding_open">1 while the load-holding valves are open.</field>
      <field type="float[3]" name="valve_applied">Spool commands on the valves now, -1..1 (0 unless ARMED).</field>
      <field type="uint16_t" name="deadman_ms" units="ms">The deadman time.</field>
      <field type="uint32_t" name="commands_applied">Valve commands applied since boot.</field>
      <field type="uint32_t" name="commands_refused">Valve commands refused since boot (bad value, unsigned or wrongly signed while signing is on, not armed).</field>
      <field type="uint32_t" name="deadman_trips">Deadman trips since boot.</field>
      <field type="float" name="last_command_age_s" units="s">Age of the last applied valve command (-1 if none).</field>
    </message>
    <message id="53103" name="RIG_TRUTH">
      <description>The emulator's ground truth of one rig sample (sent before its RIG_JOINT_SENSORS). Validation only, never a control input: the adapter records it as plant/state. A real rig sends it only if an external tracker measures the same quantities; without it a session has no plant/state.</description>
      <field type="uint64_t" name="time_usec" units="us">Sample time, rig clock (the sample's time_usec).</field>
      <field type="float[4]" name="q">q1, q2 (rad), q3 (m), q4 (rad, from the gravity vertical, + toward +x1).</field>
      <field type="float[4]" name="qd">Their time derivatives (rad/s, rad/s, m/s, rad/s).</field>
      <field type="float[2]" name="tool_local_m" units="m">Tool point in the crane frame L (x1 outward, x2 up).</field>
      <field type="float[2]" name="tool_global_m" units="m">Tool point in the global frame W (horizontal, vertical).</field>
      <field type="float[2]" name="payload_global_m" units="m">Payload centre in W.</field>
      <field type="float[3]" name="spool">Actual spool positions, -1..1.</field>
      <field type="float[3]" name="piston_pressure_pa" units="Pa">Piston-side chamber pressures (true, no sensor noise).</field>
      <field type="float[3]" name="cylinder_position_m" units="m">Cylinder strokes.</field>
      <field type="float" name="heave_m" units="m">The platform's heave (up, from neutral) at the sample.</field>
      <field type="float" name="heave_rate_mps" units="m/s">Its rate.</field>
      <field type="float" name="heave_accel_mps2" units="m/s/s">The heave acceleration the plant felt.</field>
      <field type="float[3]" name="valve_applied">Spool commands on the valves at the sample time, -1..1 (0 unless ARMED).</field>
      <field type="uint8_t" name="load_holding_open">1 while the load-holding valves are open.</field>
    </message>
    <message id="53104" name="RIG_MRU">
      <description>The deck's motion reference unit (MRU) at its own point on the deck, one per rig sample when the rig has one (sent before the sample's RIG_JOINT_SENSORS). The crane's plane axes, not NED: surge forward, heave up, pitch positive bow down (the platform frame B's pitch); the controller moves it to the crane's base with the rig file's lever arm. Its time_usec is the sample's; the reading itself may be older (the MRU's latency).</description>
      <field type="uint64_t" name="time_usec" units="us">Sample time, rig clock (the sample's time_usec).</field>
      <field type="double" name="surge_m" units="m">Surge of the MRU's point from neutral, forward.</field>
      <field type="double" name="heave_m" units="m">Heave of the MRU's point from neutral, up (high-passed, as an MRU's is).</field>
      <field type="double" name="pitch_rad" units="rad">Pitch, platform frame B.</field>
      <field type="double" name="surge_rate_mps" units="m/s">Surge rate.</field>
      <field type="double" name="heave_rate_mps" units="m/s">Heave rate, up.</field>
      <field type="double" name="pitch_rate_radps" units="rad/s">Pitch rate, platform frame B.</field>
    </message>
  </messages>
</mavlink>
