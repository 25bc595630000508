//! Fault injection: sensor dropouts, failed rotors and stuck shaft servos.
//!
//! The simulator injects faults and the autopilot has to find them from what it measures: a
//! dropped sensor simply stops reporting, a failed rotor ignores its command and spins down
//! with its lag (the measured RPM says so), a stuck servo holds its shaft where it was (the
//! measured shaft angle says so). Nothing on the autopilot link announces a fault.
//!
//! Interface: PX4's `MAV_CMD_INJECT_FAILURE` (420) in a COMMAND_LONG, on the ground-truth UDP
//! socket ([`crate::truth`]) and on the HIL TCP link. Parameters (common.xml `FAILURE_UNIT`,
//! `FAILURE_TYPE`):
//!
//! | param1 unit | param2 type | param3 instance | effect |
//! |---|---|---|---|
//! | 0 SENSOR_GYRO, 1 SENSOR_ACCEL | 1 OFF / 0 OK | 0 or 1 | IMU group missing from HIL_SENSOR (fields NaN, bits clear) |
//! | 2 SENSOR_MAG, 3 SENSOR_BARO | 1 OFF / 0 OK | 0 or 1 | no magnetometer / barometer updates |
//! | 4 SENSOR_GPS | 1 OFF / 0 OK | 0 or 1 | no HIL_GPS |
//! | 6 SENSOR_VIO | 1 OFF / 0 OK | 0 or 1 | no motion-capture ODOMETRY |
//! | 101 SYSTEM_MOTOR | 1 OFF / 0 OK | 0 all, 1..6 rotor | rotor ignores its command, spins down |
//! | 102 SYSTEM_SERVO | 2 STUCK or 1 OFF / 0 OK | 0 all, 1..6 rotor | shaft frozen at its current angle |
//!
//! A servo OFF is taken as stuck: a tilt servo without power holds its geared shaft where it is.
//! Other units and types are answered MAV_RESULT_UNSUPPORTED; an instance that does not exist
//! MAV_RESULT_DENIED. PX4's SITL applies the same command in `SimulatorMavlink` (sensor units)
//! and the failure injector of `pwm_out_sim` (motors).

use mavlink_ext::airball::{FailureType, FailureUnit, MavResult};

use crate::geometry::ROTORS;

/// The `MAV_CMD_INJECT_FAILURE` command number (common.xml).
pub const MAV_CMD_INJECT_FAILURE: u16 = 420;

/// Which faults are active. `Copy`; the default is fault-free.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Faults {
    /// Gyroscope missing: HIL_SENSOR carries NaN rates with the gyro bits clear.
    pub gyro_off: bool,
    /// Accelerometer missing: HIL_SENSOR carries NaN specific force with the accel bits clear.
    pub accel_off: bool,
    /// Magnetometer missing: no updates.
    pub mag_off: bool,
    /// Barometer missing: no updates.
    pub baro_off: bool,
    /// GPS missing: no HIL_GPS.
    pub gps_off: bool,
    /// Motion capture missing: no ODOMETRY.
    pub mocap_off: bool,
    /// Rotor i+1 failed: it ignores its command and spins down.
    pub rotor_off: [bool; ROTORS],
    /// Servo of rotor i+1 stuck: its shaft holds the angle it had when it stuck.
    pub servo_stuck: [bool; ROTORS],
}

impl Faults {
    /// No fault active.
    pub fn none() -> Self {
        Self::default()
    }

    /// Whether any fault is active.
    pub fn any(&self) -> bool {
        *self != Self::default()
    }

    /// Both IMU groups missing (gyro and accelerometer).
    pub fn imu_off(&self) -> bool {
        self.gyro_off && self.accel_off
    }

    /// Set or clear both IMU groups at once.
    pub fn set_imu_off(&mut self, off: bool) {
        self.gyro_off = off;
        self.accel_off = off;
    }

    /// Whether any servo is stuck (the physics step then holds those shafts).
    pub fn any_servo_stuck(&self) -> bool {
        self.servo_stuck.iter().any(|&s| s)
    }
}

/// One fault change, decoded from `MAV_CMD_INJECT_FAILURE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultChange {
    /// Gyroscope off (true) or restored.
    Gyro(bool),
    /// Accelerometer off or restored.
    Accel(bool),
    /// Magnetometer off or restored.
    Mag(bool),
    /// Barometer off or restored.
    Baro(bool),
    /// GPS off or restored.
    Gps(bool),
    /// Motion capture off or restored.
    Mocap(bool),
    /// Rotor failed or restored: `None` = every rotor, `Some(i)` = rotor i (0-based).
    Rotor(Option<usize>, bool),
    /// Servo stuck or released: `None` = every servo, `Some(i)` = rotor i's servo (0-based).
    Servo(Option<usize>, bool),
}

impl FaultChange {
    /// Apply the change to a fault state.
    pub fn apply_to(&self, f: &mut Faults) {
        let set = |arr: &mut [bool; ROTORS], which: Option<usize>, on: bool| match which {
            None => *arr = [on; ROTORS],
            Some(i) => {
                if let Some(x) = arr.get_mut(i) {
                    *x = on;
                }
            }
        };
        match *self {
            Self::Gyro(on) => f.gyro_off = on,
            Self::Accel(on) => f.accel_off = on,
            Self::Mag(on) => f.mag_off = on,
            Self::Baro(on) => f.baro_off = on,
            Self::Gps(on) => f.gps_off = on,
            Self::Mocap(on) => f.mocap_off = on,
            Self::Rotor(which, on) => set(&mut f.rotor_off, which, on),
            Self::Servo(which, on) => set(&mut f.servo_stuck, which, on),
        }
    }
}

/// Why an injection request was refused, as the COMMAND_ACK result it gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultRefusal {
    /// A unit or failure type the simulator does not model (MAV_RESULT_UNSUPPORTED).
    Unsupported,
    /// An instance that does not exist, or a non-integer / non-finite parameter
    /// (MAV_RESULT_DENIED).
    Denied,
}

impl FaultRefusal {
    /// The COMMAND_ACK result for this refusal.
    pub fn result(self) -> MavResult {
        match self {
            Self::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
            Self::Denied => MavResult::MAV_RESULT_DENIED,
        }
    }
}

/// A COMMAND_LONG float parameter as a non-negative integer (`None` if it is not one).
fn as_index(p: f32) -> Option<u32> {
    (p.is_finite() && p >= 0.0 && p.fract() == 0.0 && p <= 1e6).then_some(p as u32)
}

/// Decode `MAV_CMD_INJECT_FAILURE` parameters 1-3 (unit, type, instance).
pub fn decode_inject_failure(
    param1: f32,
    param2: f32,
    param3: f32,
) -> Result<FaultChange, FaultRefusal> {
    let (Some(unit), Some(kind), Some(instance)) =
        (as_index(param1), as_index(param2), as_index(param3))
    else {
        return Err(FaultRefusal::Denied);
    };
    let ok = FailureType::FAILURE_TYPE_OK as u32;
    let off = FailureType::FAILURE_TYPE_OFF as u32;
    let stuck = FailureType::FAILURE_TYPE_STUCK as u32;
    let is_unit = |u: FailureUnit| unit == u as u32;
    // Sensors: one of each is fitted (instance 0 = all, 1 = the one).
    let sensor = |make: fn(bool) -> FaultChange| -> Result<FaultChange, FaultRefusal> {
        if instance > 1 {
            Err(FaultRefusal::Denied)
        } else if kind == ok {
            Ok(make(false))
        } else if kind == off {
            Ok(make(true))
        } else {
            Err(FaultRefusal::Unsupported)
        }
    };
    let actuator = || -> Result<Option<usize>, FaultRefusal> {
        match instance as usize {
            0 => Ok(None),
            n if n <= ROTORS => Ok(Some(n - 1)),
            _ => Err(FaultRefusal::Denied),
        }
    };
    if is_unit(FailureUnit::FAILURE_UNIT_SENSOR_GYRO) {
        sensor(FaultChange::Gyro)
    } else if is_unit(FailureUnit::FAILURE_UNIT_SENSOR_ACCEL) {
        sensor(FaultChange::Accel)
    } else if is_unit(FailureUnit::FAILURE_UNIT_SENSOR_MAG) {
        sensor(FaultChange::Mag)
    } else if is_unit(FailureUnit::FAILURE_UNIT_SENSOR_BARO) {
        sensor(FaultChange::Baro)
    } else if is_unit(FailureUnit::FAILURE_UNIT_SENSOR_GPS) {
        sensor(FaultChange::Gps)
    } else if is_unit(FailureUnit::FAILURE_UNIT_SENSOR_VIO) {
        // Our external vision is the motion-capture system.
        sensor(FaultChange::Mocap)
    } else if is_unit(FailureUnit::FAILURE_UNIT_SYSTEM_MOTOR) {
        let which = actuator()?;
        match kind {
            k if k == ok => Ok(FaultChange::Rotor(which, false)),
            k if k == off => Ok(FaultChange::Rotor(which, true)),
            _ => Err(FaultRefusal::Unsupported),
        }
    } else if is_unit(FailureUnit::FAILURE_UNIT_SYSTEM_SERVO) {
        let which = actuator()?;
        match kind {
            k if k == ok => Ok(FaultChange::Servo(which, false)),
            k if k == off || k == stuck => Ok(FaultChange::Servo(which, true)),
            _ => Err(FaultRefusal::Unsupported),
        }
    } else {
        Err(FaultRefusal::Unsupported)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_the_px4_units_and_types() {
        assert_eq!(
            decode_inject_failure(0.0, 1.0, 0.0),
            Ok(FaultChange::Gyro(true))
        );
        assert_eq!(
            decode_inject_failure(1.0, 0.0, 1.0),
            Ok(FaultChange::Accel(false))
        );
        assert_eq!(
            decode_inject_failure(2.0, 1.0, 0.0),
            Ok(FaultChange::Mag(true))
        );
        assert_eq!(
            decode_inject_failure(3.0, 1.0, 0.0),
            Ok(FaultChange::Baro(true))
        );
        assert_eq!(
            decode_inject_failure(4.0, 1.0, 0.0),
            Ok(FaultChange::Gps(true))
        );
        assert_eq!(
            decode_inject_failure(6.0, 1.0, 0.0),
            Ok(FaultChange::Mocap(true))
        );
        assert_eq!(
            decode_inject_failure(101.0, 1.0, 3.0),
            Ok(FaultChange::Rotor(Some(2), true))
        );
        assert_eq!(
            decode_inject_failure(101.0, 0.0, 0.0),
            Ok(FaultChange::Rotor(None, false))
        );
        assert_eq!(
            decode_inject_failure(102.0, 2.0, 6.0),
            Ok(FaultChange::Servo(Some(5), true))
        );
        assert_eq!(
            decode_inject_failure(102.0, 1.0, 1.0),
            Ok(FaultChange::Servo(Some(0), true))
        );
    }

    #[test]
    fn refuses_what_it_does_not_model_and_bad_numbers() {
        use FaultRefusal::*;
        // Optical flow, airspeed, battery: not simulated.
        for unit in [5.0, 7.0, 8.0, 100.0, 104.0] {
            assert_eq!(decode_inject_failure(unit, 1.0, 0.0), Err(Unsupported));
        }
        // Garbage / drift on a sensor, stuck motor: not modelled.
        assert_eq!(decode_inject_failure(0.0, 3.0, 0.0), Err(Unsupported));
        assert_eq!(decode_inject_failure(101.0, 2.0, 1.0), Err(Unsupported));
        // Instances that do not exist, non-integers, NaN, negatives.
        assert_eq!(decode_inject_failure(101.0, 1.0, 7.0), Err(Denied));
        assert_eq!(decode_inject_failure(4.0, 1.0, 2.0), Err(Denied));
        assert_eq!(decode_inject_failure(101.0, 1.5, 1.0), Err(Denied));
        assert_eq!(decode_inject_failure(f32::NAN, 1.0, 1.0), Err(Denied));
        assert_eq!(decode_inject_failure(101.0, 1.0, -1.0), Err(Denied));
        assert_eq!(Denied.result(), MavResult::MAV_RESULT_DENIED);
    }

    #[test]
    fn changes_apply_to_one_or_all_actuators() {
        let mut f = Faults::none();
        FaultChange::Rotor(Some(1), true).apply_to(&mut f);
        assert_eq!(f.rotor_off, [false, true, false, false, false, false]);
        FaultChange::Servo(None, true).apply_to(&mut f);
        assert!(f.servo_stuck.iter().all(|&s| s) && f.any_servo_stuck());
        FaultChange::Servo(Some(3), false).apply_to(&mut f);
        assert!(!f.servo_stuck[3] && f.servo_stuck[2]);
        FaultChange::Rotor(None, false).apply_to(&mut f);
        assert!(!f.rotor_off.iter().any(|&r| r));
        FaultChange::Gyro(true).apply_to(&mut f);
        assert!(!f.imu_off());
        FaultChange::Accel(true).apply_to(&mut f);
        assert!(f.imu_off() && f.any());
        f.set_imu_off(false);
        f.servo_stuck = [false; ROTORS];
        assert!(!f.any());
    }
}
