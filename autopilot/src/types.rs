//! Data that flows between the stages of the vehicle loop.
//!
//! Frames and units are in the names (DESIGN §2): NED world, FRD body, Hamilton quaternions
//! `q_ned_frd` rotating FRD vectors into NED, SI units, time in microseconds of vehicle clock
//! (sim time in SITL).

use nalgebra::{UnitQuaternion, Vector3};

/// Number of rotors (and shaft servos), the vehicle contract's.
pub use vehicle_contract::rotors::ROTORS;

/// One IMU sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Vehicle time [µs].
    pub time_us: u64,
    /// Specific force [m/s²], FRD (level at rest ≈ (0, 0, −g)).
    pub accel_frd: Vector3<f64>,
    /// Angular rate [rad/s], FRD.
    pub gyro_frd: Vector3<f64>,
}

/// A motion-capture pose (ODOMETRY from the simulator or a mocap bridge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapSample {
    /// Time the pose was measured [µs] (older than its arrival by the latency).
    pub time_us: u64,
    /// Position [m], NED.
    pub p_ned: Vector3<f64>,
    /// Attitude, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
}

/// A GPS fix converted to the local NED frame about home.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsSample {
    /// Vehicle time [µs].
    pub time_us: u64,
    /// Position [m], NED from home.
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Horizontal accuracy [m] (1σ).
    pub h_acc_m: f64,
    /// Vertical accuracy [m] (1σ).
    pub v_acc_m: f64,
}

/// A magnetometer sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagSample {
    /// Vehicle time [µs].
    pub time_us: u64,
    /// Field [gauss], FRD.
    pub field_frd: Vector3<f64>,
}

/// A barometer sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroSample {
    /// Vehicle time [µs].
    pub time_us: u64,
    /// Pressure altitude [m AMSL].
    pub alt_m: f64,
}

/// Measured actuator state (ESC telemetry, servo encoders), when the I/O provides it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorFeedback {
    /// Rotor speed [RPM].
    pub rpm: [f64; ROTORS],
    /// Shaft angle [rad], continuous.
    pub shaft_rad: [f64; ROTORS],
}

/// Everything the plant link delivered for one control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorInputs {
    /// IMU sample (every tick).
    pub imu: ImuSample,
    /// Motion capture, when one arrived this tick.
    pub mocap: Option<MocapSample>,
    /// GPS, when one arrived this tick.
    pub gps: Option<GpsSample>,
    /// Magnetometer, when it updated.
    pub mag: Option<MagSample>,
    /// Barometer, when it updated.
    pub baro: Option<BaroSample>,
    /// Actuator feedback, when the I/O provides it.
    pub actuators: Option<ActuatorFeedback>,
}

/// The estimator's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Vehicle time [µs].
    pub time_us: u64,
    /// Position [m], NED.
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Attitude, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Body rate [rad/s], FRD (bias-corrected gyro).
    pub omega_frd: Vector3<f64>,
    /// Attitude and rate are usable for control.
    pub attitude_valid: bool,
    /// Position and velocity are usable for control.
    pub position_valid: bool,
}

impl Estimate {
    /// An estimate at rest at the origin, level, not yet valid.
    pub fn initial() -> Self {
        Self {
            time_us: 0,
            p_ned: Vector3::zeros(),
            v_ned: Vector3::zeros(),
            q_ned_frd: UnitQuaternion::identity(),
            omega_frd: Vector3::zeros(),
            attitude_valid: false,
            position_valid: false,
        }
    }
}

/// A full 6-DOF reference for the controller: pose, its derivatives and feed-forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseReference {
    /// Desired position [m], NED.
    pub p_ned: Vector3<f64>,
    /// Desired velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Desired acceleration [m/s²], NED.
    pub a_ned: Vector3<f64>,
    /// Desired attitude, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Desired body rate Ω_d [rad/s], in the desired body frame.
    pub omega_frd: Vector3<f64>,
    /// Desired body angular acceleration Ω̇_d [rad/s²], in the desired body frame.
    pub omega_dot_frd: Vector3<f64>,
}

impl PoseReference {
    /// Hold a pose with zero derivatives.
    pub fn hold(p_ned: Vector3<f64>, q_ned_frd: UnitQuaternion<f64>) -> Self {
        Self {
            p_ned,
            v_ned: Vector3::zeros(),
            a_ned: Vector3::zeros(),
            q_ned_frd,
            omega_frd: Vector3::zeros(),
            omega_dot_frd: Vector3::zeros(),
        }
    }
}

/// A body wrench: force and torque in FRD about the nominal centre of mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// Force [N], FRD.
    pub force_frd: Vector3<f64>,
    /// Torque [N·m], FRD.
    pub torque_frd: Vector3<f64>,
}

impl Wrench {
    /// The zero wrench.
    pub fn zero() -> Self {
        Self {
            force_frd: Vector3::zeros(),
            torque_frd: Vector3::zeros(),
        }
    }
}

/// What the outputs stage sends to the plant (HIL_ACTUATOR_CONTROLS, DESIGN §2 channel map).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorOutputs {
    /// Rotor thrust commands [N] (for logs and status).
    pub thrust_n: [f64; ROTORS],
    /// Rotor commands as a fraction of maximum RPM in [0, 1] (channels 0-5).
    pub throttle: [f64; ROTORS],
    /// Shaft angle commands [rad], within ±2π (channels 6-11 carry angle / 2π).
    pub shaft_rad: [f64; ROTORS],
    /// Motors armed; all channels are zero when false.
    pub armed: bool,
}

impl ActuatorOutputs {
    /// The 16 HIL_ACTUATOR_CONTROLS channels: all zero when disarmed.
    pub fn to_controls(&self) -> [f32; 16] {
        vehicle_contract::channels::ActuatorChannels {
            throttle: self.throttle,
            shaft_rad: self.shaft_rad,
        }
        .encode(self.armed)
    }
}
