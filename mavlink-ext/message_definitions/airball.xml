<?xml version="1.0"?>
<!--
  Air-Ball MAVLink dialect: common.xml plus the messages an omnidirectional six-tilting-rotor
  vehicle needs and common.xml lacks. Message ids 52002-52009 and command ids 52100-52109 are
  reserved for Air-Ball: ids that no dialect of pymavlink's all.xml uses (tests/test_dialect.py
  checks this against the installed pymavlink), so stock tools reading with their default dialect
  (ardupilotmega) see no BAD_DATA. 52000 and 52001 are csAirLink's AIRLINK_AUTH and
  AIRLINK_AUTH_RESPONSE: the actuator and controller status moved from there to 52003 and 52004.
-->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="AIRBALL_POSE_TYPE_MASK" bitmask="true">
      <description>Fields of AIRBALL_POSE_SETPOINT to ignore (bit set = ignore), in the manner of POSITION_TARGET_TYPEMASK.</description>
      <entry value="1" name="AIRBALL_POSE_IGNORE_POSITION"><description>Ignore x, y, z.</description></entry>
      <entry value="2" name="AIRBALL_POSE_IGNORE_VELOCITY"><description>Ignore vx, vy, vz.</description></entry>
      <entry value="4" name="AIRBALL_POSE_IGNORE_ACCELERATION"><description>Ignore afx, afy, afz.</description></entry>
      <entry value="8" name="AIRBALL_POSE_IGNORE_ATTITUDE"><description>Ignore q.</description></entry>
      <entry value="16" name="AIRBALL_POSE_IGNORE_BODY_RATE"><description>Ignore body_roll_rate, body_pitch_rate, body_yaw_rate.</description></entry>
    </enum>
    <enum name="AIRBALL_SATURATION_FLAGS" bitmask="true">
      <description>Which limits the allocator hit in the last control tick.</description>
      <entry value="1" name="AIRBALL_SAT_THRUST_MAX"><description>At least one rotor is at maximum thrust.</description></entry>
      <entry value="2" name="AIRBALL_SAT_SERVO_RATE"><description>At least one shaft servo is rate limited.</description></entry>
      <entry value="4" name="AIRBALL_SAT_SERVO_TRAVEL"><description>At least one shaft angle is at its travel limit or unwinding.</description></entry>
      <entry value="8" name="AIRBALL_SAT_FORCE_REDUCED"><description>The force demand was scaled down to keep the torque (attitude priority).</description></entry>
      <entry value="16" name="AIRBALL_SAT_TORQUE_REDUCED"><description>The torque demand itself was infeasible and scaled down.</description></entry>
      <entry value="32" name="AIRBALL_SAT_ROTOR_FAILED"><description>The allocation runs reconfigured with a failed rotor removed.</description></entry>
    </enum>
    <enum name="MAV_CMD">
      <entry value="52100" name="MAV_CMD_AIRBALL_NAV_POSE" hasLocation="true" isDestination="true">
        <description>Mission item: fly to a position with a full attitude. Use in MISSION_ITEM_INT with frame MAV_FRAME_LOCAL_NED (x, y in metres times 1e4) or MAV_FRAME_GLOBAL_RELATIVE_ALT_INT. The attitude is a Hamilton quaternion rotating body FRD vectors into NED.</description>
        <param index="1" label="qw" minValue="-1" maxValue="1">Attitude quaternion w.</param>
        <param index="2" label="qx" minValue="-1" maxValue="1">Attitude quaternion x.</param>
        <param index="3" label="qy" minValue="-1" maxValue="1">Attitude quaternion y.</param>
        <param index="4" label="qz" minValue="-1" maxValue="1">Attitude quaternion z.</param>
        <param index="5" label="X">Latitude (global frames) or north position (local frames).</param>
        <param index="6" label="Y">Longitude (global frames) or east position (local frames).</param>
        <param index="7" label="Z" units="m">Altitude (global frames) or down position (local frames).</param>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="52003" name="AIRBALL_ACTUATOR_STATUS">
      <description>Per-rotor actuator state: what the autopilot commands and what it measures (rotors 1-6, DESIGN numbering).</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (vehicle clock, sim time in SITL).</field>
      <field type="float[6]" name="thrust_cmd" units="N">Commanded rotor thrust.</field>
      <field type="float[6]" name="thrust_meas" units="N">Measured (estimated from RPM) rotor thrust.</field>
      <field type="float[6]" name="rpm_cmd" units="rpm">Commanded rotor speed.</field>
      <field type="float[6]" name="rpm_meas" units="rpm">Measured rotor speed.</field>
      <field type="float[6]" name="shaft_cmd" units="rad">Commanded shaft angle (continuous, within travel).</field>
      <field type="float[6]" name="shaft_meas" units="rad">Measured shaft angle.</field>
      <field type="uint8_t" name="failed_mask">Bit i set: rotor i+1 is marked failed.</field>
    </message>
    <message id="52004" name="AIRBALL_CONTROLLER_STATUS">
      <description>Sliding mode controller internals: sliding surfaces, commanded and allocated wrench, saturation.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (vehicle clock).</field>
      <field type="float[3]" name="s_pos" units="m/s">Translational sliding surface s_p = e_v + lambda_p e_p (NED).</field>
      <field type="float[3]" name="s_att" units="rad/s">Rotational sliding surface s_R = e_Omega + lambda_R e_R (FRD).</field>
      <field type="float[3]" name="force_cmd" units="N">Commanded body force (FRD).</field>
      <field type="float[3]" name="torque_cmd" units="N.m">Commanded body torque (FRD).</field>
      <field type="float[3]" name="force_alloc" units="N">Force the allocation achieves (FRD).</field>
      <field type="float[3]" name="torque_alloc" units="N.m">Torque the allocation achieves (FRD).</field>
      <field type="float[3]" name="pos_error" units="m">Position error p - p_d (NED).</field>
      <field type="float[3]" name="att_error" units="rad">Attitude error vector (FRD).</field>
      <field type="uint16_t" name="saturation" enum="AIRBALL_SATURATION_FLAGS" display="bitmask">Saturation flags.</field>
      <field type="uint32_t" name="deadline_misses">Control ticks that overran their deadline since boot.</field>
    </message>
    <message id="52002" name="AIRBALL_POSE_SETPOINT">
      <description>Full 6-DOF pose setpoint in local NED: position, velocity, acceleration, attitude and body rates in one message. Position and attitude are independent (the vehicle is fully actuated).</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Sender timestamp.</field>
      <field type="uint8_t" name="target_system">System ID.</field>
      <field type="uint8_t" name="target_component">Component ID.</field>
      <field type="uint16_t" name="type_mask" enum="AIRBALL_POSE_TYPE_MASK" display="bitmask">Fields to ignore.</field>
      <field type="float" name="x" units="m">North position.</field>
      <field type="float" name="y" units="m">East position.</field>
      <field type="float" name="z" units="m">Down position.</field>
      <field type="float" name="vx" units="m/s">North velocity.</field>
      <field type="float" name="vy" units="m/s">East velocity.</field>
      <field type="float" name="vz" units="m/s">Down velocity.</field>
      <field type="float" name="afx" units="m/s/s">North acceleration.</field>
      <field type="float" name="afy" units="m/s/s">East acceleration.</field>
      <field type="float" name="afz" units="m/s/s">Down acceleration.</field>
      <field type="float[4]" name="q">Attitude quaternion (w, x, y, z), body FRD to NED.</field>
      <field type="float" name="body_roll_rate" units="rad/s">Body rate about FRD x.</field>
      <field type="float" name="body_pitch_rate" units="rad/s">Body rate about FRD y.</field>
      <field type="float" name="body_yaw_rate" units="rad/s">Body rate about FRD z.</field>
    </message>
  </messages>
</mavlink>
