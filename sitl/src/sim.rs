//! The whole simulated vehicle: plant, actuators and sensors behind one stepping API.
//!
//! INTERFACE CONTRACT (shared by the physics and the server; keep signatures stable).

use nalgebra::{UnitQuaternion, Vector3};

/// Actuator commands in the HIL_ACTUATOR_CONTROLS layout of DESIGN §2.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorCommand {
    /// Rotor 1..6 command as a fraction of maximum RPM, in [0, 1] (channels 0-5).
    pub throttle: [f64; 6],
    /// Rotor 1..6 shaft angle command [rad], within ±2π (channels 6-11 × 2π).
    pub shaft_rad: [f64; 6],
}

impl ActuatorCommand {
    /// Decode HIL_ACTUATOR_CONTROLS `controls`; non-finite values become 0, values are clamped.
    pub fn from_controls(controls: &[f32; 16]) -> Self {
        let mut cmd = Self::default();
        for i in 0..6 {
            let t = f64::from(controls[i]);
            cmd.throttle[i] = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
            let s = f64::from(controls[i + 6]);
            cmd.shaft_rad[i] =
                if s.is_finite() { s.clamp(-1.0, 1.0) * std::f64::consts::TAU } else { 0.0 };
        }
        cmd
    }
}

/// One IMU reading: specific force and angular rate in body FRD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// Specific force [m/s²], FRD (level at rest ≈ (0, 0, −9.81)).
    pub accel_frd: Vector3<f64>,
    /// Angular rate [rad/s], FRD.
    pub gyro_frd: Vector3<f64>,
}

/// Barometer reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroReading {
    /// Absolute pressure [hPa].
    pub abs_pressure_hpa: f64,
    /// Pressure altitude [m AMSL].
    pub pressure_alt_m: f64,
    /// Temperature [°C].
    pub temperature_c: f64,
}

/// GPS fix, as HIL_GPS carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsReading {
    /// Latitude [deg].
    pub lat_deg: f64,
    /// Longitude [deg].
    pub lon_deg: f64,
    /// Altitude [m AMSL].
    pub alt_m: f64,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Horizontal / vertical dilution (×1, e.g. 0.8).
    pub eph: f64,
    /// Vertical dilution.
    pub epv: f64,
    /// Satellites visible.
    pub satellites: u8,
}

/// Motion-capture pose (ODOMETRY), with latency already applied: `time_us` is when it was measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapReading {
    /// Sim time the pose was measured [µs] (earlier than the frame time by the latency).
    pub measured_time_us: u64,
    /// Position [m], NED.
    pub p_ned: Vector3<f64>,
    /// Attitude, body FRD to NED.
    pub q_ned_frd: UnitQuaternion<f64>,
}

/// Measured actuator state (ESC telemetry and servo encoders).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorFeedback {
    /// Rotor thrust [N].
    pub thrust_n: [f64; 6],
    /// Rotor speed [RPM].
    pub rpm: [f64; 6],
    /// Shaft angle [rad] (continuous).
    pub shaft_rad: [f64; 6],
}

/// Everything the sensors report at one lockstep exchange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    /// Sim time of this frame [µs].
    pub time_us: u64,
    /// IMU (every frame).
    pub imu: ImuReading,
    /// Magnetometer [gauss], FRD, when it updated.
    pub mag_gauss_frd: Option<Vector3<f64>>,
    /// Barometer, when it updated.
    pub baro: Option<BaroReading>,
    /// GPS, when a 10 Hz fix is due.
    pub gps: Option<GpsReading>,
    /// Motion capture, when a 100 Hz pose is due.
    pub mocap: Option<MocapReading>,
    /// Actuator feedback (every frame).
    pub actuators: ActuatorFeedback,
}

/// Ground truth of the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    /// Sim time [µs].
    pub time_us: u64,
    /// Position [m], NED from home.
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Acceleration [m/s²], NED (coordinate acceleration).
    pub a_ned: Vector3<f64>,
    /// Attitude, body FRD to NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Body rate [rad/s], FRD.
    pub omega_frd: Vector3<f64>,
    /// Geodetic position: latitude [deg], longitude [deg], altitude [m AMSL].
    pub lat_lon_alt: (f64, f64, f64),
    /// Actuator state.
    pub actuators: ActuatorFeedback,
    /// Whether the vehicle is in contact with the ground.
    pub on_ground: bool,
}

// The `Simulator` (physics owner) is defined below by the physics work. Its public API, which
// the server relies on:
//
//   Simulator::new(airframe: Airframe, seed: u64, physics_rate_hz: f64) -> Result<Simulator, SimError>
//   fn set_command(&mut self, cmd: &ActuatorCommand)   // latched until the next call
//   fn step(&mut self)                                 // one physics step of 1/physics_rate_hz
//   fn time_us(&self) -> u64
//   fn physics_dt_us(&self) -> u64
//   fn sample_sensors(&mut self) -> SensorFrame        // IMU averaged since the last sample;
//                                                      // mag/baro/gps/mocap when due
//   fn truth(&self) -> TruthState
//
// and `crate::airframe::Airframe::load(path) -> Result<Airframe, AirframeError>` plus
// `Airframe::default()` (the shipped airframes/airball.toml).
