//! MAVLink messages of the PX4 simulator API, built from sensor frames and ground truth.
//!
//! Field semantics follow `common.xml` and PX4's `SimulatorMavlink.cpp` as summarised in
//! reference/mavlink_compat.md §14.1: HIL_SENSOR carries specific force and rates in body FRD,
//! magnetic field in gauss, pressure in hPa, with PX4's `fields_updated` bits; HIL_GPS carries
//! UTC time, degE7, mm and cm/s; ODOMETRY carries a local NED pose with a Hamilton (w, x, y, z)
//! quaternion rotating body FRD into NED (DESIGN §2).

use mavlink_ext::airball::{
    AIRBALL_ACTUATOR_STATUS_DATA, COMMAND_ACK_DATA, HEARTBEAT_DATA, HIL_GPS_DATA, HIL_SENSOR_DATA,
    HIL_STATE_QUATERNION_DATA, HilSensorUpdatedFlags, MavAutopilot, MavCmd, MavEstimatorType,
    MavFrame, MavMessage, MavModeFlag, MavResult, MavState, MavType, ODOMETRY_DATA,
};
use nalgebra::{UnitQuaternion, Vector3};

use crate::sim::{ActuatorCommand, ActuatorFeedback, BaroReading, GpsReading, MocapReading};
use crate::sim::{SensorFrame, TruthState};

/// Standard gravity [m/s²], for the milli-g fields of HIL_STATE_QUATERNION.
const G0_M_S2: f64 = 9.80665;

/// PX4 `SensorSource` bits (`SimulatorMavlink.hpp`): accelerometer x, y, z.
pub const FIELDS_ACCEL: u32 = 0x7;
/// Gyroscope x, y, z.
pub const FIELDS_GYRO: u32 = 0x38;
/// Magnetometer x, y, z.
pub const FIELDS_MAG: u32 = 0x1C0;
/// Barometer: absolute pressure, pressure altitude, temperature.
pub const FIELDS_BARO: u32 = 0x1A00;

/// The last magnetometer and barometer values, repeated (with their bits clear) in frames where
/// they did not update, so that no field ever carries a meaningless zero.
#[derive(Debug, Clone, Copy)]
pub struct HeldSensors {
    mag_gauss_frd: Vector3<f64>,
    baro: BaroReading,
}

impl Default for HeldSensors {
    fn default() -> Self {
        Self {
            mag_gauss_frd: Vector3::zeros(),
            // ISA sea level, until the first baro sample arrives.
            baro: BaroReading {
                abs_pressure_hpa: 1013.25,
                pressure_alt_m: 0.0,
                temperature_c: 15.0,
            },
        }
    }
}

/// HIL_SENSOR for one frame; `fields_updated` has the mag and baro bits only when they updated,
/// and the accel / gyro bits only when those are finite (a dropped IMU group is NaN, see
/// [`crate::faults`]; PX4 then ignores it, as it reads only flagged groups).
pub fn hil_sensor(frame: &SensorFrame, held: &mut HeldSensors) -> MavMessage {
    let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
    let mut fields = 0;
    if finite(&frame.imu.accel_frd) {
        fields |= FIELDS_ACCEL;
    }
    if finite(&frame.imu.gyro_frd) {
        fields |= FIELDS_GYRO;
    }
    if let Some(m) = frame.mag_gauss_frd {
        held.mag_gauss_frd = m;
        fields |= FIELDS_MAG;
    }
    if let Some(b) = frame.baro {
        held.baro = b;
        fields |= FIELDS_BARO;
    }
    let a = frame.imu.accel_frd;
    let w = frame.imu.gyro_frd;
    let m = held.mag_gauss_frd;
    MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
        time_usec: frame.time_us,
        xacc: a.x as f32,
        yacc: a.y as f32,
        zacc: a.z as f32,
        xgyro: w.x as f32,
        ygyro: w.y as f32,
        zgyro: w.z as f32,
        xmag: m.x as f32,
        ymag: m.y as f32,
        zmag: m.z as f32,
        abs_pressure: held.baro.abs_pressure_hpa as f32,
        diff_pressure: 0.0,
        pressure_alt: held.baro.pressure_alt_m as f32,
        temperature: held.baro.temperature_c as f32,
        fields_updated: HilSensorUpdatedFlags::from_bits_retain(fields),
        // Sensor instance 0: the one PX4 takes its lockstep clock from.
        id: 0,
    })
}

/// Saturating float → integer conversions for the scaled MAVLink fields.
fn to_i16(x: f64) -> i16 {
    x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}
fn to_u16(x: f64) -> u16 {
    x.round().clamp(0.0, f64::from(u16::MAX)) as u16
}
fn to_i32(x: f64) -> i32 {
    x.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// HIL_GPS for a fix; `time_utc_us` is UTC [µs since the Unix epoch].
pub fn hil_gps(time_utc_us: u64, gps: &GpsReading) -> MavMessage {
    let v = gps.v_ned;
    let ground_speed = v.x.hypot(v.y);
    // Course over ground is undefined when standing still: UINT16_MAX = unknown.
    let cog = if ground_speed > 0.05 {
        to_u16(v.y.atan2(v.x).to_degrees().rem_euclid(360.0) * 100.0) % 36_000
    } else {
        u16::MAX
    };
    MavMessage::HIL_GPS(HIL_GPS_DATA {
        time_usec: time_utc_us,
        lat: to_i32(gps.lat_deg * 1e7),
        lon: to_i32(gps.lon_deg * 1e7),
        alt: to_i32(gps.alt_m * 1000.0),
        eph: to_u16(gps.eph * 100.0),
        epv: to_u16(gps.epv * 100.0),
        vel: to_u16(ground_speed * 100.0),
        vn: to_i16(v.x * 100.0),
        ve: to_i16(v.y * 100.0),
        vd: to_i16(v.z * 100.0),
        cog,
        fix_type: 3, // GPS_FIX_TYPE_3D_FIX
        satellites_visible: gps.satellites,
        id: 0,
        yaw: 0, // 0 = no GPS yaw
    })
}

/// `q` as MAVLink's [w, x, y, z].
fn quat_wxyz(q: &UnitQuaternion<f64>) -> [f32; 4] {
    [q.w as f32, q.i as f32, q.j as f32, q.k as f32]
}

/// Covariance "unknown": NaN in the first element (common.xml ODOMETRY).
fn unknown_covariance() -> [f32; 21] {
    let mut c = [0.0; 21];
    c[0] = f32::NAN;
    c
}

/// Motion-capture ODOMETRY: pose only. Velocity and body rates are NaN (a mocap system measures
/// pose; the estimator must not take zeros for measured rest), covariances unknown (NaN).
/// `time_usec` is the measurement time, earlier than the frame by the mocap latency.
pub fn mocap_odometry(m: &MocapReading) -> MavMessage {
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: m.measured_time_us,
        x: m.p_ned.x as f32,
        y: m.p_ned.y as f32,
        z: m.p_ned.z as f32,
        q: quat_wxyz(&m.q_ned_frd),
        vx: f32::NAN,
        vy: f32::NAN,
        vz: f32::NAN,
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: unknown_covariance(),
        velocity_covariance: unknown_covariance(),
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
        quality: 100,
    })
}

/// Ground-truth ODOMETRY (PX4's own convention for this message): pose in local NED; linear
/// velocity and body rates in body FRD (`child_frame_id`); exact, so covariances are zero.
pub fn truth_odometry(t: &TruthState) -> MavMessage {
    let v_frd = t.q_ned_frd.inverse_transform_vector(&t.v_ned);
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: t.time_us,
        x: t.p_ned.x as f32,
        y: t.p_ned.y as f32,
        z: t.p_ned.z as f32,
        q: quat_wxyz(&t.q_ned_frd),
        vx: v_frd.x as f32,
        vy: v_frd.y as f32,
        vz: v_frd.z as f32,
        rollspeed: t.omega_frd.x as f32,
        pitchspeed: t.omega_frd.y as f32,
        yawspeed: t.omega_frd.z as f32,
        pose_covariance: [0.0; 21],
        velocity_covariance: [0.0; 21],
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_UNKNOWN,
        quality: 100,
    })
}

/// Ground-truth HIL_STATE_QUATERNION: attitude, body rates, position (degE7, mm AMSL), NED
/// velocity [cm/s], airspeed = ground speed (no wind) [cm/s], and the noise-free body specific
/// force an accelerometer would read, in milli-g.
pub fn hil_state_quaternion(t: &TruthState) -> MavMessage {
    let (lat, lon, alt) = t.lat_lon_alt;
    let f_frd = t
        .q_ned_frd
        .inverse_transform_vector(&(t.a_ned - Vector3::z() * G0_M_S2));
    let speed_cm_s = to_u16(t.v_ned.norm() * 100.0);
    let mg = |x: f64| to_i16(x / G0_M_S2 * 1000.0);
    MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
        time_usec: t.time_us,
        attitude_quaternion: quat_wxyz(&t.q_ned_frd),
        rollspeed: t.omega_frd.x as f32,
        pitchspeed: t.omega_frd.y as f32,
        yawspeed: t.omega_frd.z as f32,
        lat: to_i32(lat * 1e7),
        lon: to_i32(lon * 1e7),
        alt: to_i32(alt * 1000.0),
        vx: to_i16(t.v_ned.x * 100.0),
        vy: to_i16(t.v_ned.y * 100.0),
        vz: to_i16(t.v_ned.z * 100.0),
        ind_airspeed: speed_cm_s,
        true_airspeed: speed_cm_s,
        xacc: mg(f_frd.x),
        yacc: mg(f_frd.y),
        zacc: mg(f_frd.z),
    })
}

/// AIRBALL_ACTUATOR_STATUS: `cmd` is the command in force (as applied, i.e. zero when disarmed
/// or timed out), `cmd_rpm`/`cmd_thrust_n` its rotor-speed and thrust equivalents, `fb` what the
/// actuators measure.
pub fn actuator_status(
    time_us: u64,
    cmd: &ActuatorCommand,
    cmd_rpm: &[f64; 6],
    cmd_thrust_n: &[f64; 6],
    fb: &ActuatorFeedback,
) -> MavMessage {
    let f = |a: &[f64; 6]| a.map(|x| x as f32);
    MavMessage::AIRBALL_ACTUATOR_STATUS(AIRBALL_ACTUATOR_STATUS_DATA {
        time_usec: time_us,
        thrust_cmd: f(cmd_thrust_n),
        thrust_meas: f(&fb.thrust_n),
        rpm_cmd: f(cmd_rpm),
        rpm_meas: f(&fb.rpm),
        shaft_cmd: f(&cmd.shaft_rad),
        shaft_meas: f(&fb.shaft_rad),
        failed_mask: 0,
    })
}

/// The simulator's HEARTBEAT: a generic component, no autopilot, explicitly not armed (the
/// generated default of `base_mode` would claim SAFETY_ARMED).
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GENERIC,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// STATUSTEXT of severity CRITICAL, `text` cut to the 50 bytes of one chunk.
pub fn statustext_critical(text: &str) -> MavMessage {
    let mut data = [0u8; 50];
    let bytes = text.as_bytes();
    let n = bytes.len().min(data.len());
    data[..n].copy_from_slice(&bytes[..n]);
    MavMessage::STATUSTEXT(mavlink_ext::airball::STATUSTEXT_DATA {
        severity: mavlink_ext::airball::MavSeverity::MAV_SEVERITY_CRITICAL,
        text: data.into(),
        id: 0,
        chunk_seq: 0,
    })
}

/// COMMAND_ACK for `command` from the given requester.
pub fn command_ack(command: MavCmd, result: MavResult, target: (u8, u8)) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        progress: 0,
        result_param2: 0,
        target_system: target.0,
        target_component: target.1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::ImuReading;

    fn frame(mag: bool, baro: bool) -> SensorFrame {
        SensorFrame {
            time_us: 12_000,
            imu: ImuReading {
                accel_frd: Vector3::new(0.1, -0.2, -9.8),
                gyro_frd: Vector3::new(0.01, 0.02, 0.03),
            },
            mag_gauss_frd: mag.then(|| Vector3::new(0.2, 0.0, 0.4)),
            baro: baro.then_some(BaroReading {
                abs_pressure_hpa: 1000.0,
                pressure_alt_m: 110.0,
                temperature_c: 20.0,
            }),
            gps: None,
            mocap: None,
            actuators: ActuatorFeedback::default(),
        }
    }

    #[test]
    fn hil_sensor_bits_follow_updates_and_values_are_held() {
        let mut held = HeldSensors::default();
        let MavMessage::HIL_SENSOR(s) = hil_sensor(&frame(true, true), &mut held) else {
            panic!()
        };
        assert_eq!(s.fields_updated.bits(), 0x7 | 0x38 | 0x1C0 | 0x1A00);
        assert_eq!((s.time_usec, s.id), (12_000, 0));
        assert!((s.zacc + 9.8).abs() < 1e-6 && (s.zgyro - 0.03).abs() < 1e-7);
        let MavMessage::HIL_SENSOR(s) = hil_sensor(&frame(false, false), &mut held) else {
            panic!()
        };
        assert_eq!(s.fields_updated.bits(), 0x3F);
        assert_eq!(
            (s.xmag, s.abs_pressure, s.pressure_alt),
            (0.2, 1000.0, 110.0)
        );
        let MavMessage::HIL_SENSOR(s) = hil_sensor(&frame(false, true), &mut held) else {
            panic!()
        };
        assert_eq!(s.fields_updated.bits(), 0x3F | 0x1A00);
    }

    #[test]
    fn hil_gps_units() {
        let gps = GpsReading {
            lat_deg: 28.0653,
            lon_deg: -80.6236,
            alt_m: 12.5,
            v_ned: Vector3::new(0.0, 1.0, -0.5),
            eph: 0.8,
            epv: 1.2,
            satellites: 12,
        };
        let MavMessage::HIL_GPS(g) = hil_gps(1_700_000_000_000_000, &gps) else {
            panic!()
        };
        assert_eq!((g.lat, g.lon, g.alt), (280_653_000, -806_236_000, 12_500));
        assert_eq!(
            (g.eph, g.epv, g.vel, g.vn, g.ve, g.vd),
            (80, 120, 100, 0, 100, -50)
        );
        assert_eq!((g.cog, g.fix_type, g.satellites_visible), (9000, 3, 12));
        let still = GpsReading {
            v_ned: Vector3::zeros(),
            ..gps
        };
        let MavMessage::HIL_GPS(g) = hil_gps(0, &still) else {
            panic!()
        };
        assert_eq!(g.cog, u16::MAX);
    }

    fn truth() -> TruthState {
        TruthState {
            time_us: 40_000,
            p_ned: Vector3::new(1.0, 2.0, -3.0),
            v_ned: Vector3::new(1.0, 0.0, 0.0),
            a_ned: Vector3::zeros(),
            // Yawed 90° right: NED north velocity is body-left (−y FRD).
            q_ned_frd: UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            omega_frd: Vector3::new(0.1, 0.2, 0.3),
            lat_lon_alt: (28.0, -80.0, 13.0),
            actuators: ActuatorFeedback::default(),
            on_ground: false,
        }
    }

    #[test]
    fn truth_odometry_velocity_is_body_frd() {
        let MavMessage::ODOMETRY(o) = truth_odometry(&truth()) else {
            panic!()
        };
        assert_eq!((o.x, o.y, o.z), (1.0, 2.0, -3.0));
        assert!(o.vx.abs() < 1e-6 && (o.vy + 1.0).abs() < 1e-6);
        assert!((o.q[0] - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
        assert_eq!(o.child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
    }

    #[test]
    fn hil_state_quaternion_units() {
        let MavMessage::HIL_STATE_QUATERNION(h) = hil_state_quaternion(&truth()) else {
            panic!()
        };
        assert_eq!(
            (h.lat, h.lon, h.alt, h.vx, h.true_airspeed),
            (280_000_000, -800_000_000, 13_000, 100, 100)
        );
        // Hovering (no coordinate acceleration): the body reads −1 g on z.
        assert_eq!((h.xacc, h.yacc, h.zacc), (0, 0, -1000));
    }

    #[test]
    fn mocap_odometry_marks_unknowns() {
        let m = MocapReading {
            measured_time_us: 7_000,
            p_ned: Vector3::new(0.5, 0.0, -1.0),
            q_ned_frd: UnitQuaternion::identity(),
        };
        let MavMessage::ODOMETRY(o) = mocap_odometry(&m) else {
            panic!()
        };
        assert_eq!(o.time_usec, 7_000);
        assert!(o.vx.is_nan() && o.rollspeed.is_nan() && o.pose_covariance[0].is_nan());
        assert_eq!(o.estimator_type, MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP);
        assert_eq!(o.q, [1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn heartbeat_is_not_armed() {
        let MavMessage::HEARTBEAT(h) = heartbeat() else {
            panic!()
        };
        assert!(h.base_mode.is_empty());
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_INVALID);
    }
}
