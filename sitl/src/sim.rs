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

use crate::airframe::Airframe;

/// Error creating a simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The physics rate is not usable.
    #[error("invalid physics rate {0} Hz (need 10..=100000 and an integer number of µs per step)")]
    PhysicsRate(f64),
}

/// The simulated vehicle (placeholder physics: point mass with vertical thrust).
#[derive(Debug, Clone)]
pub struct Simulator {
    airframe: Airframe,
    dt_us: u64,
    time_us: u64,
    cmd: ActuatorCommand,
    p_ned: Vector3<f64>,
    v_ned: Vector3<f64>,
    a_ned: Vector3<f64>,
    last_mocap_us: u64,
    last_gps_us: u64,
}

impl Simulator {
    /// Create a simulator at rest on the ground.
    pub fn new(airframe: Airframe, _seed: u64, physics_rate_hz: f64) -> Result<Self, SimError> {
        if !(10.0..=100_000.0).contains(&physics_rate_hz) {
            return Err(SimError::PhysicsRate(physics_rate_hz));
        }
        let dt_us = (1e6 / physics_rate_hz).round() as u64;
        Ok(Self {
            airframe,
            dt_us,
            time_us: 0,
            cmd: ActuatorCommand::default(),
            p_ned: Vector3::new(0.0, 0.0, -0.45),
            v_ned: Vector3::zeros(),
            a_ned: Vector3::zeros(),
            last_mocap_us: 0,
            last_gps_us: 0,
        })
    }

    /// Reset to rest on the ground at time 0.
    pub fn reset(&mut self) {
        self.time_us = 0;
        self.p_ned = Vector3::new(0.0, 0.0, -0.45);
        self.v_ned = Vector3::zeros();
    }

    /// Latch an actuator command until the next call.
    pub fn set_command(&mut self, cmd: &ActuatorCommand) {
        self.cmd = *cmd;
    }

    /// One physics step.
    pub fn step(&mut self) {
        let dt = self.dt_us as f64 * 1e-6;
        let thrust: f64 = self.cmd.throttle[..4].iter().map(|t| t * 34.1).sum();
        let mut a = Vector3::new(0.0, 0.0, 9.80665 - thrust / self.airframe.mass_kg);
        if self.p_ned.z >= -0.45 && a.z > 0.0 {
            a.z = 0.0;
            self.v_ned.z = self.v_ned.z.min(0.0);
        }
        self.a_ned = a;
        self.v_ned += a * dt;
        self.p_ned += self.v_ned * dt;
        self.p_ned.z = self.p_ned.z.min(-0.45);
        self.time_us += self.dt_us;
    }

    /// Sim time [µs].
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// Physics step [µs].
    pub fn physics_dt_us(&self) -> u64 {
        self.dt_us
    }

    /// Sensor frame at the current time.
    pub fn sample_sensors(&mut self) -> SensorFrame {
        let mocap = (self.time_us >= self.last_mocap_us + 10_000).then(|| {
            self.last_mocap_us = self.time_us;
            MocapReading {
                measured_time_us: self.time_us,
                p_ned: self.p_ned,
                q_ned_frd: UnitQuaternion::identity(),
            }
        });
        let gps = (self.time_us >= self.last_gps_us + 100_000).then(|| {
            self.last_gps_us = self.time_us;
            GpsReading {
                lat_deg: 28.0653,
                lon_deg: -80.6236,
                alt_m: 10.0 - self.p_ned.z,
                v_ned: self.v_ned,
                eph: 0.8,
                epv: 1.2,
                satellites: 12,
            }
        });
        SensorFrame {
            time_us: self.time_us,
            imu: ImuReading {
                accel_frd: self.a_ned - Vector3::new(0.0, 0.0, 9.80665),
                gyro_frd: Vector3::zeros(),
            },
            mag_gauss_frd: Some(Vector3::new(0.24, -0.04, 0.40)),
            baro: Some(BaroReading {
                abs_pressure_hpa: 1012.0,
                pressure_alt_m: 10.0 - self.p_ned.z,
                temperature_c: 15.0,
            }),
            gps,
            mocap,
            actuators: ActuatorFeedback::default(),
        }
    }

    /// Ground truth.
    pub fn truth(&self) -> TruthState {
        TruthState {
            time_us: self.time_us,
            p_ned: self.p_ned,
            v_ned: self.v_ned,
            a_ned: self.a_ned,
            q_ned_frd: UnitQuaternion::identity(),
            omega_frd: Vector3::zeros(),
            lat_lon_alt: (28.0653, -80.6236, 10.0 - self.p_ned.z),
            actuators: ActuatorFeedback::default(),
            on_ground: self.p_ned.z >= -0.45,
        }
    }
}
