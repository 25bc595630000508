//! Health: in-flight faults found from what the vehicle measures, and what to do about them.
//!
//! Nothing tells the autopilot that a rotor died or a servo stuck; the simulator (like the
//! real vehicle) only reports RPM and shaft angles. This stage sits between the outputs of the
//! last tick and the allocation of this one (vehicle loop, DESIGN §5):
//!
//! - [`actuator_fd`]: commanded against measured actuator state → a failed rotor or a stuck
//!   servo (`FD_ACT_*` parameters);
//! - [`authority`]: after a fault, whether the reconfigured allocation still meets the demand
//!   (its saturation flags) → hold, or land;
//! - [`imu_loss`]: frames without an IMU → bridge, blind descent, disarm.
//!
//! The reactions (allocation reconfiguration, commander failsafes, STATUSTEXT) are applied by
//! [`crate::vehicle::Vehicle`]; this module decides. Pure: no I/O, no clock reads.

pub mod actuator_fd;
pub mod authority;
pub mod imu_loss;

pub use actuator_fd::{ActuatorFailureDetector, ActuatorFault, DetectorConfig};
pub use authority::{AuthorityConfig, AuthorityMonitor};
pub use imu_loss::{ImuLoss, ImuLossAction, ImuLossConfig};

use crate::types::ROTORS;

/// Health settings (Copy; the detector's from `FD_ACT_*`, the rest fixed defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthConfig {
    /// Actuator failure detection.
    pub detector: DetectorConfig,
    /// Remaining-authority judgement after a fault.
    pub authority: AuthorityConfig,
    /// IMU-loss behaviour.
    pub imu_loss: ImuLossConfig,
    /// After a rotor failure, hold its partner's shaft direction this long [s] (see
    /// `allocation::stuck`). Default 1 s.
    pub partner_hold_s: f64,
}

impl Default for HealthConfig {
    fn default() -> Self {
        Self {
            detector: DetectorConfig::default(),
            authority: AuthorityConfig::default(),
            imu_loss: ImuLossConfig::default(),
            partner_hold_s: 1.0,
        }
    }
}

/// What the health stage knows, for telemetry and tests.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HealthStatus {
    /// Rotors found failed this flight (bit i = rotor i+1).
    pub failed_rotor_mask: u8,
    /// Servos found stuck this flight (bit i = rotor i+1's servo).
    pub stuck_servo_mask: u8,
    /// The first fault of this flight and when it was declared [µs].
    pub first_fault: Option<(ActuatorFault, u64)>,
    /// The remaining authority was judged not enough (the commander was told to land).
    pub authority_insufficient: bool,
    /// Average fraction of recent ticks whose demand the allocator cut, in [0, 1].
    pub authority_level: f64,
    /// How long the IMU has been missing [s].
    pub imu_lost_s: f64,
}

impl HealthStatus {
    /// Any actuator fault found this flight.
    pub fn actuator_fault(&self) -> bool {
        self.failed_rotor_mask | self.stuck_servo_mask != 0
    }
}

/// STATUSTEXT (critical) for a failed rotor, per rotor.
pub const ROTOR_FAILED_TEXT: [&str; ROTORS] = [
    "Rotor 1 failure detected: RPM below command",
    "Rotor 2 failure detected: RPM below command",
    "Rotor 3 failure detected: RPM below command",
    "Rotor 4 failure detected: RPM below command",
    "Rotor 5 failure detected: RPM below command",
    "Rotor 6 failure detected: RPM below command",
];

/// STATUSTEXT (critical) for a stuck servo, per rotor.
pub const SERVO_STUCK_TEXT: [&str; ROTORS] = [
    "Servo 1 stuck: shaft does not follow command",
    "Servo 2 stuck: shaft does not follow command",
    "Servo 3 stuck: shaft does not follow command",
    "Servo 4 stuck: shaft does not follow command",
    "Servo 5 stuck: shaft does not follow command",
    "Servo 6 stuck: shaft does not follow command",
];

impl ActuatorFault {
    /// The operator message for this fault.
    pub fn text(&self) -> &'static str {
        match *self {
            Self::RotorFailed(i) => ROTOR_FAILED_TEXT.get(i).copied().unwrap_or("Rotor failure"),
            Self::ServoStuck(i, _) => SERVO_STUCK_TEXT.get(i).copied().unwrap_or("Servo stuck"),
        }
    }

    /// The rotor concerned (0-based).
    pub fn rotor(&self) -> usize {
        match *self {
            Self::RotorFailed(i) | Self::ServoStuck(i, _) => i,
        }
    }
}
