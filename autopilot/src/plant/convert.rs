//! HIL messages ↔ autopilot samples (pure conversions, unit-tested without sockets).
//!
//! Field semantics follow PX4's `SimulatorMavlink.cpp` (reference/mavlink_compat.md §14.1):
//! HIL_SENSOR carries specific force and rate in body FRD with `fields_updated` telling which
//! groups are new; HIL_GPS `eph`/`epv` are read as accuracy in centimetres, as PX4 does
//! (`eph * 1e-2` m); ODOMETRY carries the motion-capture pose in LOCAL_NED with `time_usec` the
//! measurement time.

use mavlink_ext::airball::{
    AIRBALL_ACTUATOR_STATUS_DATA, HIL_ACTUATOR_CONTROLS_DATA, HIL_GPS_DATA, HIL_SENSOR_DATA,
    HilActuatorControlsFlags, HilSensorUpdatedFlags, MavFrame, MavModeFlag, ODOMETRY_DATA,
};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::geo::Home;
use crate::types::{
    ActuatorFeedback, ActuatorOutputs, BaroSample, GpsSample, ImuSample, MagSample, MocapSample,
    ROTORS,
};

/// PX4 `SensorSource` bits of HIL_SENSOR `fields_updated` (PX4 `SimulatorMavlink.hpp`).
const MAG_BITS: u32 = 0x1C0;
/// Barometer bits: absolute pressure, pressure altitude, temperature.
const BARO_BITS: u32 = 0x1A00;
/// Pressure altitude bit: the field the barometer sample is read from.
const PRESSURE_ALT_BIT: u32 = 0x800;

/// HIL_GPS `eph`/`epv` value meaning "unknown".
const ACC_UNKNOWN: u16 = u16::MAX;
/// Largest accepted |q|² deviation from 1 before a quaternion is refused as garbage.
const QUAT_NORM_TOL: f64 = 0.1;

/// What one HIL_SENSOR message yields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HilSensorSamples {
    /// IMU sample (always).
    pub imu: ImuSample,
    /// Magnetometer, when the mag bits are set.
    pub mag: Option<MagSample>,
    /// Barometer, when the pressure-altitude bit is set.
    pub baro: Option<BaroSample>,
}

/// Convert HIL_SENSOR; `None` when a field in use is not finite (the frame is refused).
pub fn from_hil_sensor(m: &HIL_SENSOR_DATA) -> Option<HilSensorSamples> {
    let accel_frd = vec3_f32(m.xacc, m.yacc, m.zacc)?;
    let gyro_frd = vec3_f32(m.xgyro, m.ygyro, m.zgyro)?;
    let time_us = m.time_usec;
    let bits = m.fields_updated.bits();
    let mag = if bits & MAG_BITS != 0 {
        Some(MagSample {
            time_us,
            field_frd: vec3_f32(m.xmag, m.ymag, m.zmag)?,
        })
    } else {
        None
    };
    let baro = if bits & BARO_BITS != 0 && bits & PRESSURE_ALT_BIT != 0 {
        let alt_m = f64::from(m.pressure_alt);
        if !alt_m.is_finite() {
            return None;
        }
        Some(BaroSample { time_us, alt_m })
    } else {
        None
    };
    Some(HilSensorSamples {
        imu: ImuSample {
            time_us,
            accel_frd,
            gyro_frd,
        },
        mag,
        baro,
    })
}

/// Convert HIL_GPS to local NED about `home`, stamped with the lockstep frame time `time_us`
/// (HIL_GPS `time_usec` may be UTC). `None` without a 3D fix or with garbage values.
pub fn from_hil_gps(
    m: &HIL_GPS_DATA,
    home: &Home,
    time_us: u64,
    default_acc_m: f64,
) -> Option<GpsSample> {
    if m.fix_type < 3 {
        return None;
    }
    let lat_deg = f64::from(m.lat) * 1e-7;
    let lon_deg = f64::from(m.lon) * 1e-7;
    if !(-90.0..=90.0).contains(&lat_deg) || !(-180.0..=180.0).contains(&lon_deg) {
        return None;
    }
    let alt_m = f64::from(m.alt) * 1e-3;
    let p_ned = home.to_ned(lat_deg, lon_deg, alt_m);
    let v_ned = Vector3::new(f64::from(m.vn), f64::from(m.ve), f64::from(m.vd)) * 0.01;
    let acc = |raw: u16| {
        if raw == ACC_UNKNOWN {
            default_acc_m
        } else {
            f64::from(raw) * 0.01
        }
    };
    Some(GpsSample {
        time_us,
        p_ned,
        v_ned,
        h_acc_m: acc(m.eph),
        v_acc_m: acc(m.epv),
    })
}

/// Convert a motion-capture ODOMETRY in LOCAL_NED to a pose sample.
/// `None` for another frame or non-finite / non-unit values.
pub fn from_odometry(m: &ODOMETRY_DATA) -> Option<MocapSample> {
    if m.frame_id != MavFrame::MAV_FRAME_LOCAL_NED {
        return None;
    }
    let p_ned = vec3_f32(m.x, m.y, m.z)?;
    let [w, x, y, z] = m.q.map(f64::from);
    let q = Quaternion::new(w, x, y, z);
    let n2 = q.norm_squared();
    if !n2.is_finite() || (n2 - 1.0).abs() > QUAT_NORM_TOL {
        return None;
    }
    Some(MocapSample {
        time_us: m.time_usec,
        p_ned,
        q_ned_frd: UnitQuaternion::from_quaternion(q),
    })
}

/// Convert AIRBALL_ACTUATOR_STATUS measured rpm and shaft angle; `None` if any is not finite.
pub fn from_actuator_status(m: &AIRBALL_ACTUATOR_STATUS_DATA) -> Option<ActuatorFeedback> {
    let mut fb = ActuatorFeedback::default();
    for i in 0..ROTORS {
        let rpm = f64::from(m.rpm_meas[i]);
        let shaft = f64::from(m.shaft_meas[i]);
        if !rpm.is_finite() || !shaft.is_finite() {
            return None;
        }
        fb.rpm[i] = rpm;
        fb.shaft_rad[i] = shaft;
    }
    Some(fb)
}

/// HIL_ACTUATOR_CONTROLS for the outputs: channels from [`ActuatorOutputs::to_controls`], mode
/// `CUSTOM_MODE_ENABLED | SAFETY_ARMED` when armed (else `CUSTOM_MODE_ENABLED`), lockstep flag.
pub fn actuator_controls(time_us: u64, out: &ActuatorOutputs) -> HIL_ACTUATOR_CONTROLS_DATA {
    let mut mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if out.armed {
        mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    HIL_ACTUATOR_CONTROLS_DATA {
        time_usec: time_us,
        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
        controls: out.to_controls(),
        mode,
    }
}

/// The HIL_SENSOR `fields_updated` bits that carry the IMU, magnetometer and barometer
/// (for fake simulators and tests).
pub fn sensor_bits(mag: bool, baro: bool) -> HilSensorUpdatedFlags {
    let mut bits = 0x3F;
    if mag {
        bits |= MAG_BITS;
    }
    if baro {
        bits |= BARO_BITS;
    }
    HilSensorUpdatedFlags::from_bits_retain(bits)
}

fn vec3_f32(x: f32, y: f32, z: f32) -> Option<Vector3<f64>> {
    let v = Vector3::new(f64::from(x), f64::from(y), f64::from(z));
    v.iter().all(|c| c.is_finite()).then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor() -> HIL_SENSOR_DATA {
        HIL_SENSOR_DATA {
            time_usec: 4000,
            zacc: -9.81,
            xgyro: 0.1,
            xmag: 0.2,
            pressure_alt: 12.5,
            fields_updated: sensor_bits(false, false),
            ..Default::default()
        }
    }

    #[test]
    fn hil_sensor_groups_follow_bits() {
        let s = from_hil_sensor(&sensor()).expect("finite");
        assert_eq!(s.imu.time_us, 4000);
        assert!((s.imu.accel_frd.z + 9.81).abs() < 1e-6);
        assert!(s.mag.is_none() && s.baro.is_none());
        let mut m = sensor();
        m.fields_updated = sensor_bits(true, true);
        let s = from_hil_sensor(&m).expect("finite");
        assert!((s.mag.expect("mag").field_frd.x - 0.2).abs() < 1e-6);
        assert!((s.baro.expect("baro").alt_m - 12.5).abs() < 1e-6);
    }

    #[test]
    fn non_finite_in_use_refuses_but_unused_does_not() {
        let mut m = sensor();
        m.ygyro = f32::NAN;
        assert!(from_hil_sensor(&m).is_none());
        let mut m = sensor();
        m.zmag = f32::INFINITY; // mag bits clear: not in use
        assert!(from_hil_sensor(&m).is_some());
        m.fields_updated = sensor_bits(true, false);
        assert!(from_hil_sensor(&m).is_none());
    }

    #[test]
    fn gps_needs_3d_fix_and_maps_about_home() {
        let home = Home::default();
        let mut m = HIL_GPS_DATA {
            fix_type: 3,
            lat: (home.lat_deg * 1e7).round() as i32 + 90, // ≈ 1 m north
            lon: (home.lon_deg * 1e7).round() as i32,
            alt: 8000,
            eph: 30,
            epv: ACC_UNKNOWN,
            vn: 150,
            ..Default::default()
        };
        let g = from_hil_gps(&m, &home, 7, 0.5).expect("fix");
        assert!((g.p_ned.x - 1.0).abs() < 0.01, "{}", g.p_ned.x);
        assert!(g.p_ned.y.abs() < 0.02);
        assert!((g.p_ned.z - 2.0).abs() < 1e-9);
        assert!((g.v_ned.x - 1.5).abs() < 1e-9);
        assert_eq!((g.h_acc_m, g.v_acc_m, g.time_us), (0.3, 0.5, 7));
        m.fix_type = 2;
        assert!(from_hil_gps(&m, &home, 7, 0.5).is_none());
    }

    #[test]
    fn odometry_frame_and_quaternion_checked() {
        let mut m = ODOMETRY_DATA {
            time_usec: 99,
            x: 1.0,
            q: [0.0, 0.0, 0.0, 1.0],
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        };
        let s = from_odometry(&m).expect("ok");
        assert_eq!(s.time_us, 99);
        assert!((s.q_ned_frd.angle() - std::f64::consts::PI).abs() < 1e-9);
        m.q = [0.0; 4];
        assert!(from_odometry(&m).is_none());
        m.q = [1.0, 0.0, 0.0, 0.0];
        m.frame_id = MavFrame::MAV_FRAME_BODY_FRD;
        assert!(from_odometry(&m).is_none());
    }

    #[test]
    fn controls_mode_follows_armed() {
        let mut out = ActuatorOutputs {
            throttle: [0.5; ROTORS],
            ..Default::default()
        };
        let c = actuator_controls(1, &out);
        assert!(!c.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert_eq!(c.controls[0], 0.0);
        out.armed = true;
        let c = actuator_controls(1, &out);
        assert!(c.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert!(
            c.mode
                .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        );
        assert_eq!(c.controls[0], 0.5);
        assert_eq!(c.flags.bits(), 1);
    }
}
