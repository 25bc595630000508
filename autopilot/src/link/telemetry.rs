//! Telemetry messages built from a [`VehicleSnapshot`], with the field semantics of
//! mavlink_compat.md §2, §3 and §8.3 (PX4 persona).

use mavlink_ext::airball::*;
use nalgebra::Vector3;

use super::streams::id;
use super::vehicle::{LandedState, MissionRunState, SensorBits, SystemStatus, VehicleSnapshot};
use crate::params::ParamStore;
use crate::types::ROTORS;

/// PX4 1.15.0, official release (`major<<24 | minor<<16 | patch<<8 | FIRMWARE_VERSION_TYPE_OFFICIAL`).
pub const FLIGHT_SW_VERSION: u32 = 0x010F_00FF;

/// What the builders need besides the snapshot.
pub struct TelemetryContext<'a> {
    /// The vehicle state.
    pub snap: &'a VehicleSnapshot,
    /// Parameters (battery thresholds).
    pub params: &'a ParamStore,
    /// Own system id (AUTOPILOT_VERSION uid).
    pub system_id: u8,
    /// Mission item count (type 0).
    pub mission_count: u16,
    /// Plan ids (CRC) of mission, fence, rally.
    pub plan_ids: [u32; 3],
}

fn ms(t_us: u64) -> u32 {
    (t_us / 1000) as u32
}

fn sat_i16(v: f64) -> i16 {
    v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

fn sat_u16(v: f64) -> u16 {
    v.round().clamp(0.0, f64::from(u16::MAX)) as u16
}

fn arr<const N: usize>(v: [f64; N]) -> [f32; N] {
    v.map(|x| x as f32)
}

fn v3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// HEARTBEAT, PX4 persona (§2): type HEXAROTOR, autopilot PX4, CUSTOM_MODE_ENABLED always.
pub fn heartbeat(s: &VehicleSnapshot) -> MavMessage {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() | s.mode.base_mode_flags();
    if s.armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED.bits();
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: s.mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_HEXAROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::from_bits_retain(base),
        system_status: match s.status {
            SystemStatus::Uninit => MavState::MAV_STATE_UNINIT,
            SystemStatus::Boot => MavState::MAV_STATE_BOOT,
            SystemStatus::Calibrating => MavState::MAV_STATE_CALIBRATING,
            SystemStatus::Standby => MavState::MAV_STATE_STANDBY,
            SystemStatus::Active => MavState::MAV_STATE_ACTIVE,
            SystemStatus::Critical => MavState::MAV_STATE_CRITICAL,
            SystemStatus::Emergency => MavState::MAV_STATE_EMERGENCY,
            SystemStatus::Poweroff => MavState::MAV_STATE_POWEROFF,
            SystemStatus::FlightTermination => MavState::MAV_STATE_FLIGHT_TERMINATION,
        },
        mavlink_version: 3,
    })
}

/// Capabilities advertised (§3): PX4's set minus FTP (only NAKed here).
pub fn capabilities() -> MavProtocolCapability {
    use MavProtocolCapability as C;
    #[allow(deprecated)]
    let param_float = C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT;
    C::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | param_float
        | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | C::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | C::MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
        | C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
}

/// AUTOPILOT_VERSION; `uid` differs per system id so instances are told apart (§3).
pub fn autopilot_version(system_id: u8) -> MavMessage {
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: capabilities(),
        uid: 0x4149_5242_414C_4C00 | u64::from(system_id),
        flight_sw_version: FLIGHT_SW_VERSION,
        middleware_sw_version: FLIGHT_SW_VERSION,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        // PX4 puts the git hash here in reversed byte order; ours spells "airball".
        flight_custom_version: *b"llabria\0",
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    })
}

/// PROTOCOL_VERSION {200, 100, 200} (deprecated in the spec; old QGC still asks, §4.2).
#[allow(deprecated)]
pub fn protocol_version() -> MavMessage {
    MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
        version: 200,
        min_version: 100,
        max_version: 200,
        spec_version_hash: [0; 8],
        library_version_hash: [0; 8],
    })
}

fn sensor_bits(bits: &mut [u32; 3], b: SensorBits, flag: u32) {
    if b.present {
        bits[0] |= flag;
    }
    if b.enabled {
        bits[1] |= flag;
    }
    if b.healthy {
        bits[2] |= flag;
    }
}

fn sys_status(ctx: &TelemetryContext) -> MavMessage {
    let s = ctx.snap;
    let h = &s.sensors;
    let mut bits = [0u32; 3];
    use MavSysStatusSensor as S;
    sensor_bits(&mut bits, h.gyro, S::MAV_SYS_STATUS_SENSOR_3D_GYRO.bits());
    sensor_bits(&mut bits, h.accel, S::MAV_SYS_STATUS_SENSOR_3D_ACCEL.bits());
    sensor_bits(&mut bits, h.mag, S::MAV_SYS_STATUS_SENSOR_3D_MAG.bits());
    sensor_bits(
        &mut bits,
        h.baro,
        S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE.bits(),
    );
    sensor_bits(&mut bits, h.gps, S::MAV_SYS_STATUS_SENSOR_GPS.bits());
    sensor_bits(
        &mut bits,
        h.mocap,
        S::MAV_SYS_STATUS_SENSOR_VISION_POSITION.bits(),
    );
    sensor_bits(&mut bits, h.ahrs, S::MAV_SYS_STATUS_AHRS.bits());
    sensor_bits(
        &mut bits,
        h.motors,
        S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS.bits(),
    );
    sensor_bits(
        &mut bits,
        h.battery,
        S::MAV_SYS_STATUS_SENSOR_BATTERY.bits(),
    );
    // The control loops exist always and run when armed.
    let control = S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL.bits()
        | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION.bits()
        | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION.bits()
        | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL.bits()
        | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL.bits();
    sensor_bits(
        &mut bits,
        SensorBits {
            present: true,
            enabled: s.armed,
            healthy: true,
        },
        control,
    );
    // Health bit set ⇔ armable (MAVSDK `is_armable`).
    sensor_bits(
        &mut bits,
        SensorBits {
            present: true,
            enabled: true,
            healthy: s.prearm_ok,
        },
        S::MAV_SYS_STATUS_PREARM_CHECK.bits(),
    );
    let b = &s.battery;
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: S::from_bits_retain(bits[0]),
        onboard_control_sensors_enabled: S::from_bits_retain(bits[1]),
        onboard_control_sensors_health: S::from_bits_retain(bits[2]),
        load: sat_u16(s.load * 1000.0),
        voltage_battery: if b.voltage_v > 0.0 {
            sat_u16(b.voltage_v * 1000.0)
        } else {
            u16::MAX
        },
        current_battery: b.current_a.map_or(-1, |a| sat_i16(a * 100.0)),
        battery_remaining: b
            .remaining
            .map_or(-1, |r| (r.clamp(0.0, 1.0) * 100.0).round() as i8),
        drop_rate_comm: 0,
        errors_comm: 0,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
    })
}

fn battery_status(ctx: &TelemetryContext) -> MavMessage {
    let b = &ctx.snap.battery;
    let mut voltages = [u16::MAX; 10];
    // Per-cell voltages unknown: total in cell 0 (spec), split if above UINT16_MAX − 1 mV.
    let mv = (b.voltage_v * 1000.0).max(0.0);
    if mv > 65_534.0 {
        voltages[0] = 65_534;
        voltages[1] = sat_u16(mv - 65_534.0);
    } else {
        voltages[0] = sat_u16(mv);
    }
    let p = ctx.params;
    let charge_state = match b.remaining {
        None => MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_UNDEFINED,
        Some(r) if r <= f64::from(p.get_f32("BAT_EMERGEN_THR").unwrap_or(0.05)) => {
            MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_EMERGENCY
        }
        Some(r) if r <= f64::from(p.get_f32("BAT_CRIT_THR").unwrap_or(0.07)) => {
            MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_CRITICAL
        }
        Some(r) if r <= f64::from(p.get_f32("BAT_LOW_THR").unwrap_or(0.15)) => {
            MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_LOW
        }
        Some(_) => MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
    };
    MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
        current_consumed: b.consumed_mah.map_or(-1, |c| c.round() as i32),
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: b.current_a.map_or(-1, |a| sat_i16(a * 100.0)),
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: b
            .remaining
            .map_or(-1, |r| (r.clamp(0.0, 1.0) * 100.0).round() as i8),
        time_remaining: 0,
        charge_state,
        voltages_ext: [0; 4],
        mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        fault_bitmask: MavBatteryFault::empty(),
    })
}

fn home_position(s: &VehicleSnapshot) -> Option<MavMessage> {
    let home = s.home?;
    let p = s.origin.to_ned(&home);
    Some(MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: home.lat_e7(),
        longitude: home.lon_e7(),
        altitude: home.alt_mm(),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec: s.time_us,
    }))
}

fn global_position(s: &VehicleSnapshot) -> Option<MavMessage> {
    let e = &s.estimate;
    if !e.position_valid {
        return None;
    }
    let g = s.origin.from_ned(&e.p_ned);
    let home_alt = s.home.map_or(s.origin.alt_m, |h| h.alt_m);
    let hdg = if e.attitude_valid {
        let yaw = e.q_ned_frd.euler_angles().2.to_degrees().rem_euclid(360.0);
        (yaw * 100.0).round() as u16 % 36_000
    } else {
        u16::MAX
    };
    Some(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: ms(s.time_us),
        lat: g.lat_e7(),
        lon: g.lon_e7(),
        alt: g.alt_mm(),
        relative_alt: ((g.alt_m - home_alt) * 1000.0).round() as i32,
        vx: sat_i16(e.v_ned.x * 100.0),
        vy: sat_i16(e.v_ned.y * 100.0),
        vz: sat_i16(e.v_ned.z * 100.0),
        hdg,
    }))
}

fn gps_raw(s: &VehicleSnapshot) -> MavMessage {
    let Some(gps) = s.gps else {
        let m = GPS_RAW_INT_DATA {
            time_usec: s.time_us,
            fix_type: GpsFixType::GPS_FIX_TYPE_NO_GPS,
            eph: u16::MAX,
            epv: u16::MAX,
            vel: u16::MAX,
            cog: u16::MAX,
            satellites_visible: u8::MAX,
            ..Default::default()
        };
        return MavMessage::GPS_RAW_INT(m);
    };
    let g = s.origin.from_ned(&gps.sample.p_ned);
    let v = gps.sample.v_ned;
    let ground = v.x.hypot(v.y);
    let cog = if ground > 0.1 {
        (v.y.atan2(v.x).to_degrees().rem_euclid(360.0) * 100.0).round() as u16 % 36_000
    } else {
        u16::MAX
    };
    let fix_type = match gps.fix_type {
        0 => GpsFixType::GPS_FIX_TYPE_NO_GPS,
        1 => GpsFixType::GPS_FIX_TYPE_NO_FIX,
        2 => GpsFixType::GPS_FIX_TYPE_2D_FIX,
        4 => GpsFixType::GPS_FIX_TYPE_DGPS,
        5 => GpsFixType::GPS_FIX_TYPE_RTK_FLOAT,
        6 => GpsFixType::GPS_FIX_TYPE_RTK_FIXED,
        _ => GpsFixType::GPS_FIX_TYPE_3D_FIX,
    };
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec: gps.sample.time_us,
        lat: g.lat_e7(),
        lon: g.lon_e7(),
        alt: g.alt_mm(),
        eph: sat_u16(gps.sample.h_acc_m * 100.0),
        epv: sat_u16(gps.sample.v_acc_m * 100.0),
        vel: sat_u16(ground * 100.0),
        cog,
        fix_type,
        satellites_visible: gps.satellites,
        alt_ellipsoid: g.alt_mm(),
        h_acc: (gps.sample.h_acc_m * 1000.0).round() as u32,
        v_acc: (gps.sample.v_acc_m * 1000.0).round() as u32,
        vel_acc: 0,
        hdg_acc: 0,
        yaw: 0,
    })
}

fn highres_imu(s: &VehicleSnapshot) -> Option<MavMessage> {
    let imu = s.imu?;
    let mut m = HIGHRES_IMU_DATA {
        time_usec: imu.time_us,
        ..Default::default()
    };
    [m.xacc, m.yacc, m.zacc] = v3(&imu.accel_frd);
    [m.xgyro, m.ygyro, m.zgyro] = v3(&imu.gyro_frd);
    let mut fields = 0x3F_u16;
    if let Some(mag) = s.mag {
        [m.xmag, m.ymag, m.zmag] = v3(&mag.field_frd);
        fields |= 0x1C0;
    }
    if let Some(baro) = s.baro {
        m.pressure_alt = baro.alt_m as f32;
        // ISA pressure at that altitude [hPa].
        m.abs_pressure =
            (1013.25 * (1.0 - 2.255_77e-5 * baro.alt_m).max(0.0).powf(5.255_88)) as f32;
        fields |= 0x200 | 0x800;
    }
    m.fields_updated = HighresImuUpdatedFlags::from_bits_retain(fields);
    Some(MavMessage::HIGHRES_IMU(m))
}

fn servo_output(s: &VehicleSnapshot) -> MavMessage {
    // Same channel map as HIL_ACTUATOR_CONTROLS (DESIGN §2): motors 1-6 from throttle as
    // 1000-2000 µs, shaft servos 7-12 centred at 1500 µs over ±360°.
    let c = s.outputs.to_controls();
    let mut pwm = [0u16; 16];
    for i in 0..ROTORS {
        pwm[i] = sat_u16(1000.0 + 1000.0 * f64::from(c[i]));
        pwm[i + ROTORS] = sat_u16(1500.0 + 500.0 * f64::from(c[i + ROTORS]));
    }
    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        time_usec: s.time_us as u32,
        servo1_raw: pwm[0],
        servo2_raw: pwm[1],
        servo3_raw: pwm[2],
        servo4_raw: pwm[3],
        servo5_raw: pwm[4],
        servo6_raw: pwm[5],
        servo7_raw: pwm[6],
        servo8_raw: pwm[7],
        port: 0,
        servo9_raw: pwm[8],
        servo10_raw: pwm[9],
        servo11_raw: pwm[10],
        servo12_raw: pwm[11],
        servo13_raw: 0,
        servo14_raw: 0,
        servo15_raw: 0,
        servo16_raw: 0,
    })
}

fn mission_current(ctx: &TelemetryContext) -> MavMessage {
    let s = ctx.snap;
    let state = if ctx.mission_count == 0 {
        MissionState::MISSION_STATE_NO_MISSION
    } else {
        match s.mission.state {
            MissionRunState::Unknown => MissionState::MISSION_STATE_UNKNOWN,
            MissionRunState::NoMission => MissionState::MISSION_STATE_NO_MISSION,
            MissionRunState::NotStarted => MissionState::MISSION_STATE_NOT_STARTED,
            MissionRunState::Active => MissionState::MISSION_STATE_ACTIVE,
            MissionRunState::Paused => MissionState::MISSION_STATE_PAUSED,
            MissionRunState::Complete => MissionState::MISSION_STATE_COMPLETE,
        }
    };
    MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
        seq: s.mission.current_seq,
        total: if ctx.mission_count == 0 {
            u16::MAX
        } else {
            ctx.mission_count
        },
        mission_state: state,
        mission_mode: if s.mode == super::vehicle::Px4Mode::AUTO_MISSION {
            1
        } else {
            2
        },
        mission_id: ctx.plan_ids[0],
        fence_id: ctx.plan_ids[1],
        rally_points_id: ctx.plan_ids[2],
    })
}

/// Build stream message `msg_id` now; `None` when there is nothing valid to report (attitude or
/// position not valid, no home, no active reference) or the id is not one of ours.
pub fn build(msg_id: u32, ctx: &TelemetryContext) -> Option<MavMessage> {
    let s = ctx.snap;
    let e = &s.estimate;
    let t = ms(s.time_us);
    let (roll, pitch, yaw) = e.q_ned_frd.euler_angles();
    Some(match msg_id {
        id::HEARTBEAT => heartbeat(s),
        id::SYS_STATUS => sys_status(ctx),
        id::SYSTEM_TIME => MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: s.unix_time_us.unwrap_or(0),
            time_boot_ms: t,
        }),
        id::GPS_RAW_INT => gps_raw(s),
        id::ATTITUDE if e.attitude_valid => MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: t,
            roll: roll as f32,
            pitch: pitch as f32,
            yaw: yaw as f32,
            rollspeed: e.omega_frd.x as f32,
            pitchspeed: e.omega_frd.y as f32,
            yawspeed: e.omega_frd.z as f32,
        }),
        id::ATTITUDE_QUATERNION if e.attitude_valid => {
            let q = e.q_ned_frd.quaternion();
            MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                time_boot_ms: t,
                q1: q.w as f32,
                q2: q.i as f32,
                q3: q.j as f32,
                q4: q.k as f32,
                rollspeed: e.omega_frd.x as f32,
                pitchspeed: e.omega_frd.y as f32,
                yawspeed: e.omega_frd.z as f32,
                // The true attitude; no display offset (§8.3, vehicles that hover tilted).
                repr_offset_q: [1.0, 0.0, 0.0, 0.0],
            })
        }
        id::LOCAL_POSITION_NED if e.position_valid => {
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: t,
                x: e.p_ned.x as f32,
                y: e.p_ned.y as f32,
                z: e.p_ned.z as f32,
                vx: e.v_ned.x as f32,
                vy: e.v_ned.y as f32,
                vz: e.v_ned.z as f32,
            })
        }
        id::GLOBAL_POSITION_INT => global_position(s)?,
        id::SERVO_OUTPUT_RAW => servo_output(s),
        id::MISSION_CURRENT => mission_current(ctx),
        id::VFR_HUD if e.attitude_valid && e.position_valid => {
            let ground = e.v_ned.x.hypot(e.v_ned.y);
            let thr = s.outputs.throttle.iter().sum::<f64>() / ROTORS as f64;
            MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: ground as f32,
                groundspeed: ground as f32,
                alt: (s.origin.alt_m - e.p_ned.z) as f32,
                climb: (-e.v_ned.z) as f32,
                heading: yaw.to_degrees().rem_euclid(360.0).round() as i16 % 360,
                throttle: if s.armed { sat_u16(thr * 100.0) } else { 0 },
            })
        }
        id::ATTITUDE_TARGET => {
            let r = s.reference?;
            let q = r.q_ned_frd.quaternion();
            MavMessage::ATTITUDE_TARGET(ATTITUDE_TARGET_DATA {
                time_boot_ms: t,
                q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
                body_roll_rate: r.omega_frd.x as f32,
                body_pitch_rate: r.omega_frd.y as f32,
                body_yaw_rate: r.omega_frd.z as f32,
                // PX4 reports |thrust_body| (§8.3).
                thrust: s.thrust_sp_norm.clamp(0.0, 1.0) as f32,
                type_mask: AttitudeTargetTypemask::empty(),
            })
        }
        id::POSITION_TARGET_LOCAL_NED => {
            let r = s.reference?;
            MavMessage::POSITION_TARGET_LOCAL_NED(POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: t,
                x: r.p_ned.x as f32,
                y: r.p_ned.y as f32,
                z: r.p_ned.z as f32,
                vx: r.v_ned.x as f32,
                vy: r.v_ned.y as f32,
                vz: r.v_ned.z as f32,
                afx: r.a_ned.x as f32,
                afy: r.a_ned.y as f32,
                afz: r.a_ned.z as f32,
                yaw: r.q_ned_frd.euler_angles().2 as f32,
                yaw_rate: r.omega_frd.z as f32,
                type_mask: PositionTargetTypemask::empty(),
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            })
        }
        id::HIGHRES_IMU => highres_imu(s)?,
        id::BATTERY_STATUS => battery_status(ctx),
        id::HOME_POSITION => home_position(s)?,
        id::EXTENDED_SYS_STATE => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: match s.landed {
                LandedState::Undefined => MavLandedState::MAV_LANDED_STATE_UNDEFINED,
                LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
                LandedState::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
            },
        }),
        id::AUTOPILOT_VERSION => autopilot_version(ctx.system_id),
        id::PROTOCOL_VERSION => protocol_version(),
        id::AIRBALL_ACTUATOR_STATUS => {
            let a = &s.actuators;
            MavMessage::AIRBALL_ACTUATOR_STATUS(AIRBALL_ACTUATOR_STATUS_DATA {
                time_usec: s.time_us,
                thrust_cmd: arr(a.thrust_cmd_n),
                thrust_meas: arr(a.thrust_meas_n),
                rpm_cmd: arr(a.rpm_cmd),
                rpm_meas: arr(a.rpm_meas),
                shaft_cmd: arr(a.shaft_cmd_rad),
                shaft_meas: arr(a.shaft_meas_rad),
                failed_mask: a.failed_mask,
            })
        }
        id::AIRBALL_CONTROLLER_STATUS => {
            let c = &s.controller;
            MavMessage::AIRBALL_CONTROLLER_STATUS(AIRBALL_CONTROLLER_STATUS_DATA {
                time_usec: s.time_us,
                s_pos: v3(&c.s_pos_ned),
                s_att: v3(&c.s_att_frd),
                force_cmd: v3(&c.force_cmd_frd),
                torque_cmd: v3(&c.torque_cmd_frd),
                force_alloc: v3(&c.force_alloc_frd),
                torque_alloc: v3(&c.torque_alloc_frd),
                pos_error: v3(&c.pos_error_ned),
                att_error: v3(&c.att_error_frd),
                deadline_misses: c.deadline_misses,
                saturation: AirballSaturationFlags::from_bits_retain(c.saturation),
            })
        }
        _ => return None,
    })
}

/// Can `msg_id` be sent once on request (REQUEST_MESSAGE)?
pub fn requestable(msg_id: u32) -> bool {
    matches!(msg_id, id::AUTOPILOT_VERSION | id::PROTOCOL_VERSION)
        || super::streams::is_stream(msg_id)
}
