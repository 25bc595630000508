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
//!
//! **Scheduled application (Air-Ball extension, ground-truth socket only).** PX4 leaves
//! param4-7 of MAV_CMD_INJECT_FAILURE unused. On the test-only truth socket
//! (`--allow-failure-injection`) param4 is the sim time [s] at which to apply the change:
//! 0 or NaN = now (PX4 behaviour), a finite positive time = before the first physics step that
//! starts at or after it ([`FaultSchedule`]), so a test can put a fault at the same point of a
//! flight on every run whatever the wall clock does. The COMMAND_ACK still comes at once:
//! ACCEPTED then means *scheduled*. A time already past is answered
//! MAV_RESULT_TEMPORARILY_REJECTED (applying it late would silently move the fault), as is a
//! full schedule ([`SCHEDULE_CAPACITY`]); a negative or infinite time MAV_RESULT_DENIED. The
//! parameter is an f32: times on a binary grid (e.g. multiples of 1/64 s) are exact. The HIL
//! link keeps PX4's semantics (param4 ignored).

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
    /// An instance that does not exist, or a non-integer / non-finite parameter, or a
    /// negative / infinite application time (MAV_RESULT_DENIED).
    Denied,
    /// A scheduled time already past, or the schedule full (MAV_RESULT_TEMPORARILY_REJECTED).
    Late,
}

impl FaultRefusal {
    /// The COMMAND_ACK result for this refusal.
    pub fn result(self) -> MavResult {
        match self {
            Self::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
            Self::Denied => MavResult::MAV_RESULT_DENIED,
            Self::Late => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        }
    }
}

/// Scheduled fault changes a simulator holds at once (a test schedules a handful).
pub const SCHEDULE_CAPACITY: usize = 16;

/// Decode the scheduled application time of the truth socket's MAV_CMD_INJECT_FAILURE
/// (param4, sim time [s]; module docs): `None` = now (0 or NaN), `Some(t_us)` = the first
/// physics step starting at or after `t_us` [µs, rounded up].
pub fn decode_apply_time(param4: f32) -> Result<Option<u64>, FaultRefusal> {
    if param4.is_nan() || param4 == 0.0 {
        return Ok(None);
    }
    // Above ~1e7 s (115 days) the f32 cannot name a physics step anyway.
    if !(param4 > 0.0 && param4 <= 1e7) {
        return Err(FaultRefusal::Denied);
    }
    // f32 → f64 is exact; ceil so that "at or after" holds for a time between two µs.
    Ok(Some((f64::from(param4) * 1e6).ceil() as u64))
}

/// Fault changes waiting for their sim time, applied by the physics step. Fixed capacity,
/// allocation-free; changes due at the same step apply in the order they were scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultSchedule {
    pending: [Option<(u64, u64, FaultChange)>; SCHEDULE_CAPACITY],
    /// Earliest pending time [µs] (`u64::MAX` when empty): one compare per physics step.
    next_us: u64,
    /// Order of scheduling, to keep same-time changes in sequence.
    seq: u64,
}

impl Default for FaultSchedule {
    fn default() -> Self {
        Self {
            pending: [None; SCHEDULE_CAPACITY],
            next_us: u64::MAX,
            seq: 0,
        }
    }
}

impl FaultSchedule {
    /// Schedule `change` at sim time `at_us`; `now_us` is the simulator's time (the start of
    /// its next physics step). A time before `now_us` or a full schedule is refused `Late`.
    pub fn schedule(
        &mut self,
        now_us: u64,
        at_us: u64,
        change: FaultChange,
    ) -> Result<(), FaultRefusal> {
        if at_us < now_us {
            return Err(FaultRefusal::Late);
        }
        let slot = self
            .pending
            .iter_mut()
            .find(|p| p.is_none())
            .ok_or(FaultRefusal::Late)?;
        *slot = Some((at_us, self.seq, change));
        self.seq += 1;
        self.next_us = self.next_us.min(at_us);
        Ok(())
    }

    /// Changes still waiting.
    pub fn len(&self) -> usize {
        self.pending.iter().filter(|p| p.is_some()).count()
    }

    /// Whether nothing is waiting.
    pub fn is_empty(&self) -> bool {
        self.next_us == u64::MAX
    }

    /// Apply to `faults` every change due at a physics step starting at `now_us`; returns
    /// whether any was applied.
    #[inline]
    pub fn apply_due(&mut self, now_us: u64, faults: &mut Faults) -> bool {
        if now_us < self.next_us {
            return false;
        }
        loop {
            // The earliest due change first (by time, then by scheduling order).
            let due = self
                .pending
                .iter_mut()
                .filter(|p| p.is_some_and(|(at, _, _)| at <= now_us))
                .min_by_key(|p| p.map(|(at, seq, _)| (at, seq)));
            let Some(slot) = due else { break };
            if let Some((_, _, change)) = slot.take() {
                change.apply_to(faults);
            }
        }
        self.next_us = self
            .pending
            .iter()
            .flatten()
            .map(|&(at, _, _)| at)
            .min()
            .unwrap_or(u64::MAX);
        true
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
    fn decodes_the_application_time() {
        assert_eq!(decode_apply_time(0.0), Ok(None));
        assert_eq!(decode_apply_time(f32::NAN), Ok(None));
        assert_eq!(decode_apply_time(12.5), Ok(Some(12_500_000)));
        // 0.1 is not exact in f32 (0.100000001490116...): rounded up to the next µs.
        assert_eq!(decode_apply_time(0.1), Ok(Some(100_001)));
        assert_eq!(decode_apply_time(-1.0), Err(FaultRefusal::Denied));
        assert_eq!(decode_apply_time(f32::INFINITY), Err(FaultRefusal::Denied));
        assert_eq!(
            FaultRefusal::Late.result(),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
    }

    #[test]
    fn the_schedule_applies_in_time_order_and_refuses_the_past_and_overflow() {
        let mut s = FaultSchedule::default();
        let mut f = Faults::none();
        assert!(s.is_empty() && !s.apply_due(0, &mut f));
        assert_eq!(
            s.schedule(1_000, 999, FaultChange::Gps(true)),
            Err(FaultRefusal::Late)
        );
        s.schedule(0, 2_000, FaultChange::Rotor(Some(0), false))
            .unwrap();
        s.schedule(0, 1_000, FaultChange::Rotor(Some(0), true))
            .unwrap();
        s.schedule(0, 2_000, FaultChange::Rotor(Some(0), true))
            .unwrap();
        assert_eq!(s.len(), 3);
        assert!(!s.apply_due(999, &mut f) && !f.any());
        assert!(s.apply_due(1_000, &mut f) && f.rotor_off[0]);
        // Same time: applied in the order scheduled (off, then on again).
        assert!(s.apply_due(2_500, &mut f) && f.rotor_off[0] && s.is_empty());
        for k in 0..SCHEDULE_CAPACITY as u64 {
            s.schedule(0, 10 + k, FaultChange::Mag(true)).unwrap();
        }
        assert_eq!(
            s.schedule(0, 50, FaultChange::Mag(true)),
            Err(FaultRefusal::Late)
        );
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
