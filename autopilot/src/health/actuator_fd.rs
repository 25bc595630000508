//! Actuator failure detection from ESC and servo feedback: commanded against measured.
//!
//! Each tick compares what the outputs stage sent at the previous tick with what the I/O
//! measures now (RPM per rotor, shaft angle per servo), through the nominal actuator models, so
//! that a healthy actuator's lag never looks like a fault:
//!
//! - **rotor**: the expected speed follows the commanded speed through the motor's first-order
//!   lag (τ_up / τ_down, [`MotorSpec`]). A rotor whose measured RPM stays below the expected
//!   RPM by more than `FD_ACT_MOT_THR` × maximum RPM for `FD_ACT_MOT_TOUT` has failed (PX4's
//!   `FailureDetector` ESC check compares current against throttle in the same way, with
//!   `FD_ACT_MOT_THR`/`FD_ACT_MOT_TOUT`).
//! - **servo**: a shaft that stays more than `FD_ACT_SRV_TOL` off its command *and* does not
//!   move towards it at least half as fast as the nominal servo would ([`ServoSpec::step`]) for
//!   `FD_ACT_MOT_TOUT` is stuck. The progress test keeps a healthy servo that is legitimately
//!   far from its command (a 180° reversal at the rate limit takes 0.6 s) from being flagged;
//!   a stuck one makes no progress at all.
//!
//! A servo is only observable when it is asked to move: a shaft stuck where the allocation
//! wants it is not a fault yet (and does no harm). Detections latch until [`reset`]
//! (arming). Pure: no I/O, no clock reads.
//!
//! [`reset`]: ActuatorFailureDetector::reset

use crate::model::{MotorSpec, ServoSpec};
use crate::types::{ActuatorFeedback, ActuatorOutputs, ROTORS};

/// Detector thresholds (Copy; from the `FD_ACT_*` parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// FD_ACT_EN: detection on.
    pub enabled: bool,
    /// FD_ACT_MOT_TOUT: how long a deviation must last [s]. Default 0.1 s.
    pub timeout_s: f64,
    /// FD_ACT_MOT_THR: rotor speed deficit that counts, as a fraction of maximum RPM. Default 0.3.
    pub motor_threshold: f64,
    /// FD_ACT_SRV_TOL: shaft error that counts [rad]. Default 20°.
    pub servo_tol_rad: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            timeout_s: 0.1,
            motor_threshold: 0.3,
            servo_tol_rad: 20f64.to_radians(),
        }
    }
}

/// A detected actuator fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActuatorFault {
    /// Rotor `0`-based index does not reach its commanded speed.
    RotorFailed(usize),
    /// The servo of rotor index `.0` does not follow its command; it sits at `.1` [rad].
    ServoStuck(usize, f64),
}

/// Shaft moves shorter than this [rad] are not judged (nothing was asked of the servo).
const MIN_EXPECTED_MOVE_RAD: f64 = 1e-4;
/// A servo that covers less than this fraction of its nominal move is not following.
const MIN_PROGRESS: f64 = 0.5;

/// Detector state (configuration in [`DetectorConfig`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorFailureDetector {
    /// Expected rotor speed [RPM]: the command through the nominal lag.
    rpm_expected: [f64; ROTORS],
    /// Time each rotor has been short of its expected speed [s].
    motor_timer_s: [f64; ROTORS],
    /// Time each servo has been off its command without progress [s].
    servo_timer_s: [f64; ROTORS],
    /// Shaft angles of the previous tick [rad]; `None` until a first measurement.
    last_shaft_rad: Option<[f64; ROTORS]>,
    /// Rotors declared failed.
    rotor_failed: [bool; ROTORS],
    /// Servos declared stuck.
    servo_stuck: [bool; ROTORS],
    /// The lag factors of the last tick's dt (it is the same every tick).
    lags: Lags,
}

/// The nominal models' per-tick factors for one dt: 12 `exp` per tick otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Lags {
    /// The dt [s] they are for (0: none yet).
    dt_s: f64,
    /// 1 − e^{−dt/τ_up}, 1 − e^{−dt/τ_down} of the motor.
    motor_up: f64,
    motor_down: f64,
    /// e^{−dt/τ} of the servo.
    servo_decay: f64,
    /// The figures they were computed from (τ_up, τ_down, τ_servo).
    taus: [f64; 3],
}

impl Lags {
    fn update(&mut self, motor: &MotorSpec, servo: &ServoSpec, dt_s: f64) {
        let taus = [motor.tau_up_s, motor.tau_down_s, servo.tau_s];
        // Bit comparisons: any change of dt or of the figures recomputes.
        if self.dt_s.to_bits() == dt_s.to_bits()
            && self.taus.map(f64::to_bits) == taus.map(f64::to_bits)
        {
            return;
        }
        *self = Self {
            dt_s,
            motor_up: 1.0 - (-dt_s / motor.tau_up_s.max(1e-3)).exp(),
            motor_down: 1.0 - (-dt_s / motor.tau_down_s.max(1e-3)).exp(),
            servo_decay: (-dt_s / servo.tau_s).exp(),
            taus,
        };
    }
}

impl ActuatorFailureDetector {
    /// A detector with nothing declared.
    pub fn new() -> Self {
        Self::default()
    }

    /// Start over (arming): forget detections and timers; the expected speeds start at the
    /// measured ones.
    pub fn reset(&mut self, fb: Option<&ActuatorFeedback>) {
        *self = Self::default();
        if let Some(fb) = fb {
            self.rpm_expected = fb.rpm.map(|r| if r.is_finite() { r } else { 0.0 });
        }
    }

    /// Rotors declared failed (bit i = rotor i+1).
    pub fn rotor_failed_mask(&self) -> u8 {
        mask(&self.rotor_failed)
    }

    /// Servos declared stuck (bit i = rotor i+1's servo).
    pub fn servo_stuck_mask(&self) -> u8 {
        mask(&self.servo_stuck)
    }

    /// One tick: `sent` is what the outputs stage sent at the previous tick, `fb` what the I/O
    /// measures now, `dt_s` the time between the two. Returns a fault the first time it is
    /// declared (at most one per tick; a second is declared on a later tick).
    pub fn update(
        &mut self,
        cfg: &DetectorConfig,
        motor: &MotorSpec,
        servo: &ServoSpec,
        sent: &ActuatorOutputs,
        fb: &ActuatorFeedback,
        dt_s: f64,
    ) -> Option<ActuatorFault> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return None;
        }
        let dt = dt_s.min(0.1);
        self.lags.update(motor, servo, dt);
        let lags = self.lags;
        let mut found = None;
        for i in 0..ROTORS {
            let cmd_rpm = if sent.armed && sent.throttle[i].is_finite() {
                sent.throttle[i].clamp(0.0, 1.0) * motor.max_rpm
            } else {
                0.0
            };
            let exp = self.rpm_expected[i];
            let alpha = if cmd_rpm > exp {
                lags.motor_up
            } else {
                lags.motor_down
            };
            self.rpm_expected[i] = exp + (cmd_rpm - exp) * alpha;
            let rpm = fb.rpm[i];
            if !cfg.enabled || self.rotor_failed[i] || !rpm.is_finite() {
                self.motor_timer_s[i] = 0.0;
                continue;
            }
            if self.rpm_expected[i] - rpm > cfg.motor_threshold * motor.max_rpm {
                self.motor_timer_s[i] += dt;
            } else {
                self.motor_timer_s[i] = 0.0;
            }
            if found.is_none() && self.motor_timer_s[i] >= cfg.timeout_s {
                self.rotor_failed[i] = true;
                found = Some(ActuatorFault::RotorFailed(i));
            }
        }
        let now = fb.shaft_rad;
        if let Some(prev) = self.last_shaft_rad {
            for i in 0..ROTORS {
                let (cmd, meas, before) = (sent.shaft_rad[i], now[i], prev[i]);
                if !cfg.enabled
                    || !sent.armed
                    || self.servo_stuck[i]
                    || self.rotor_failed[i]
                    || !(cmd.is_finite() && meas.is_finite() && before.is_finite())
                {
                    self.servo_timer_s[i] = 0.0;
                    continue;
                }
                let expected_move =
                    servo.step_with_decay(before, cmd, dt, Some(lags.servo_decay)) - before;
                let progress = if expected_move.abs() < MIN_EXPECTED_MOVE_RAD {
                    1.0
                } else {
                    (meas - before) / expected_move
                };
                if (cmd - meas).abs() > cfg.servo_tol_rad && progress < MIN_PROGRESS {
                    self.servo_timer_s[i] += dt;
                } else {
                    self.servo_timer_s[i] = 0.0;
                }
                if found.is_none() && self.servo_timer_s[i] >= cfg.timeout_s {
                    self.servo_stuck[i] = true;
                    found = Some(ActuatorFault::ServoStuck(i, meas));
                }
            }
        }
        self.last_shaft_rad = Some(now);
        found
    }
}

fn mask(flags: &[bool; ROTORS]) -> u8 {
    flags
        .iter()
        .enumerate()
        .filter(|(_, f)| **f)
        .fold(0, |m, (i, _)| m | (1 << i))
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Plant {
        rpm: [f64; ROTORS],
        shaft: [f64; ROTORS],
        rotor_dead: Option<usize>,
        servo_stuck: Option<usize>,
    }

    impl Plant {
        /// The nominal actuators (the models themselves), with an optional fault.
        fn step(&mut self, m: &MotorSpec, s: &ServoSpec, out: &ActuatorOutputs, dt: f64) {
            for i in 0..ROTORS {
                let cmd = if self.rotor_dead == Some(i) {
                    0.0
                } else {
                    out.throttle[i] * m.max_rpm
                };
                let tau = if cmd > self.rpm[i] {
                    m.tau_up_s
                } else {
                    m.tau_down_s
                };
                self.rpm[i] += (cmd - self.rpm[i]) * (1.0 - (-dt / tau).exp());
                if self.servo_stuck != Some(i) {
                    self.shaft[i] = s.step(self.shaft[i], out.shaft_rad[i], dt);
                }
            }
        }
    }

    /// Run `ticks` of 4 ms with commands from `cmd(k)`; returns the first fault and its tick.
    fn run(
        rotor_dead: Option<usize>,
        servo_stuck: Option<usize>,
        ticks: usize,
        cmd: impl Fn(usize) -> ActuatorOutputs,
    ) -> Option<(ActuatorFault, usize)> {
        let (m, s) = (MotorSpec::default(), ServoSpec::default());
        let cfg = DetectorConfig::default();
        let mut plant = Plant {
            rpm: [0.0; ROTORS],
            shaft: [0.0; ROTORS],
            rotor_dead,
            servo_stuck,
        };
        let mut fd = ActuatorFailureDetector::new();
        fd.reset(Some(&ActuatorFeedback::default()));
        let mut sent = ActuatorOutputs::default();
        for k in 0..ticks {
            plant.step(&m, &s, &sent, 0.004);
            let fb = ActuatorFeedback {
                rpm: plant.rpm,
                shaft_rad: plant.shaft,
            };
            if let Some(f) = fd.update(&cfg, &m, &s, &sent, &fb, 0.004) {
                return Some((f, k));
            }
            sent = cmd(k);
        }
        None
    }

    /// Hover-like commands with steps and 180° reversals every 0.5 s (healthy worst cases:
    /// full-throttle steps and the longest servo transits).
    fn busy(k: usize) -> ActuatorOutputs {
        let phase = (k / 125) % 2 == 1;
        let mut o = ActuatorOutputs {
            armed: true,
            ..Default::default()
        };
        for i in 0..ROTORS {
            o.throttle[i] = if phase { 1.0 } else { 0.05 };
            o.shaft_rad[i] = if phase { std::f64::consts::PI } else { 0.0 };
        }
        o
    }

    #[test]
    fn healthy_actuators_are_never_flagged_through_steps_and_reversals() {
        assert_eq!(run(None, None, 2500, busy), None);
    }

    #[test]
    fn a_dead_rotor_is_found_after_the_timeout_plus_its_spin_down() {
        let hover = |_| ActuatorOutputs {
            throttle: [0.6; ROTORS],
            armed: true,
            ..Default::default()
        };
        // Dead from the start: found once the expected speed is 0.3 max above the measured
        // (≈ 26 ms of spin-up) plus the 100 ms timeout.
        let (f, k) = run(Some(2), None, 500, hover).expect("found");
        assert_eq!(f, ActuatorFault::RotorFailed(2));
        let t_ms = k as f64 * 4.0;
        assert!((100.0..=160.0).contains(&t_ms), "{t_ms} ms");
        // A rotor commanded below the threshold cannot be judged (and does not matter).
        let idle = |_| ActuatorOutputs {
            throttle: [0.2; ROTORS],
            armed: true,
            ..Default::default()
        };
        assert_eq!(run(Some(2), None, 500, idle), None);
    }

    #[test]
    fn a_stuck_servo_is_found_when_asked_to_move_and_reports_its_angle() {
        let (f, k) = run(None, Some(4), 1000, busy).expect("found");
        assert_eq!(f, ActuatorFault::ServoStuck(4, 0.0));
        // The first reversal is commanded at 0.5 s; the shaft error passes 20° within a tick.
        let t_ms = k as f64 * 4.0;
        assert!((600.0..=620.0).contains(&t_ms), "{t_ms} ms");
        // Stuck where it is wanted: not observable, not flagged.
        let still = |_| ActuatorOutputs {
            throttle: [0.5; ROTORS],
            armed: true,
            ..Default::default()
        };
        assert_eq!(run(None, Some(4), 1000, still), None);
    }

    #[test]
    fn detection_latches_is_off_when_disabled_and_ignores_garbage() {
        let (m, s) = (MotorSpec::default(), ServoSpec::default());
        let mut fd = ActuatorFailureDetector::new();
        let sent = ActuatorOutputs {
            throttle: [0.8; ROTORS],
            armed: true,
            ..Default::default()
        };
        let dead = ActuatorFeedback::default();
        let off = DetectorConfig {
            enabled: false,
            ..Default::default()
        };
        for _ in 0..100 {
            assert_eq!(fd.update(&off, &m, &s, &sent, &dead, 0.004), None);
        }
        let cfg = DetectorConfig::default();
        let mut found = vec![];
        for _ in 0..200 {
            found.extend(fd.update(&cfg, &m, &s, &sent, &dead, 0.004));
        }
        // All six, one per tick, each once.
        assert_eq!(found.len(), 6, "{found:?}");
        assert_eq!(fd.rotor_failed_mask(), 0b11_1111);
        let nan = ActuatorFeedback {
            rpm: [f64::NAN; ROTORS],
            shaft_rad: [f64::NAN; ROTORS],
        };
        fd.reset(Some(&nan));
        for _ in 0..200 {
            assert_eq!(fd.update(&cfg, &m, &s, &sent, &nan, 0.004), None);
            assert_eq!(fd.update(&cfg, &m, &s, &sent, &nan, f64::NAN), None);
        }
        assert_eq!(fd.rotor_failed_mask() | fd.servo_stuck_mask(), 0);
    }
}
