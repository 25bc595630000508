//! Sensor-model parameters (noise figures, rates, latency) of the airframe file.
//!
//! Sources: control_literature.md §3.4 (ICM-20602 datasheet DS-000176, PX4 Gazebo IMU plugin
//! defaults, PX4 SIH vibration levels), MS5611 datasheet (barometer), typical RTK-less GNSS
//! and optical motion-capture figures. Values not taken from a datasheet are estimates.

use serde::{Deserialize, Serialize};

/// Inertial measurement unit (gyro + accelerometer), at the body origin, axes FRD.
///
/// White noise is specified as a density N; a sample averaged over 1/f_s has σ = N·√f_s.
/// Biases start at a random turn-on value and then random-walk. Vibration noise is white with
/// a density that scales with the mean squared rotor speed fraction (imbalance forces ∝ ω²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    /// Gyro noise density [rad/s/√Hz]. Default 6.98e-5 (4 mdps/√Hz, ICM-20602).
    pub gyro_noise_density_rad_s_rthz: f64,
    /// Accelerometer noise density [m/s²/√Hz]. Default 9.81e-4 (100 µg/√Hz, ICM-20602).
    pub accel_noise_density_m_s2_rthz: f64,
    /// Gyro bias random walk [rad/s²/√Hz]. Default 3.88e-5 (PX4 Gazebo IMU plugin default).
    pub gyro_bias_random_walk_rad_s2_rthz: f64,
    /// Accelerometer bias random walk [m/s³/√Hz]. Default 6.0e-3 (PX4 Gazebo IMU default).
    pub accel_bias_random_walk_m_s3_rthz: f64,
    /// σ of the gyro turn-on bias per axis [rad/s]. Default 1.75e-3 (0.1 °/s, estimate).
    pub gyro_bias_initial_rad_s: f64,
    /// σ of the accelerometer turn-on bias per axis [m/s²]. Default 0.05 (estimate).
    pub accel_bias_initial_m_s2: f64,
    /// Gyro vibration noise density at full rotor speed [rad/s/√Hz]. Default 3.2e-3
    /// (estimate: σ 0.05 rad/s per 250 Hz sample at full speed, below PX4 SIH armed levels).
    pub gyro_vibration_density_rad_s_rthz: f64,
    /// Accelerometer vibration noise density at full rotor speed [m/s²/√Hz]. Default 0.063
    /// (estimate: σ 1 m/s² per 250 Hz sample at full speed).
    pub accel_vibration_density_m_s2_rthz: f64,
    /// Gyro saturation ± [rad/s]. Default 34.9 (±2000 °/s).
    pub gyro_range_rad_s: f64,
    /// Accelerometer saturation ± [m/s²]. Default 156.9 (±16 g).
    pub accel_range_m_s2: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            gyro_noise_density_rad_s_rthz: 6.98e-5,
            accel_noise_density_m_s2_rthz: 9.81e-4,
            gyro_bias_random_walk_rad_s2_rthz: 3.88e-5,
            accel_bias_random_walk_m_s3_rthz: 6.0e-3,
            gyro_bias_initial_rad_s: 1.75e-3,
            accel_bias_initial_m_s2: 0.05,
            gyro_vibration_density_rad_s_rthz: 3.2e-3,
            accel_vibration_density_m_s2_rthz: 0.063,
            gyro_range_rad_s: 34.9,
            accel_range_m_s2: 156.9,
        }
    }
}

/// Magnetometer (body FRD, gauss).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagConfig {
    /// Output rate [Hz]. Default 100.
    pub rate_hz: f64,
    /// White noise σ per sample and axis [gauss]. Default 0.003 (estimate, HMC5883-class).
    pub noise_gauss: f64,
}

impl Default for MagConfig {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            noise_gauss: 0.003,
        }
    }
}

/// Barometer (ISA pressure of the true altitude plus noise).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaroConfig {
    /// Output rate [Hz]. Default 50.
    pub rate_hz: f64,
    /// White pressure noise σ [Pa]. Default 1.2 (MS5611 at OSR 4096: 0.012 mbar RMS ≈ 0.1 m).
    pub noise_pa: f64,
}

impl Default for BaroConfig {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            noise_pa: 1.2,
        }
    }
}

/// GNSS receiver (flat-earth lat/lon/alt from home + NED).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsConfig {
    /// Whether fixes are produced.
    pub enabled: bool,
    /// Output rate [Hz]. Default 10.
    pub rate_hz: f64,
    /// Horizontal position noise σ per axis [m]. Default 0.3 (estimate, good single-band fix).
    pub horizontal_noise_m: f64,
    /// Vertical position noise σ [m]. Default 0.5 (estimate).
    pub vertical_noise_m: f64,
    /// Velocity noise σ per axis [m/s]. Default 0.05 (estimate).
    pub velocity_noise_m_s: f64,
    /// Reported horizontal dilution of precision [-]. Default 0.8.
    pub eph: f64,
    /// Reported vertical dilution of precision [-]. Default 1.2.
    pub epv: f64,
    /// Reported satellites visible. Default 12.
    pub satellites: u8,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 10.0,
            horizontal_noise_m: 0.3,
            vertical_noise_m: 0.5,
            velocity_noise_m_s: 0.05,
            eph: 0.8,
            epv: 1.2,
            satellites: 12,
        }
    }
}

/// Optical motion capture (pose of the body origin), delivered after a latency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MocapConfig {
    /// Whether poses are produced.
    pub enabled: bool,
    /// Measurement rate [Hz]. Default 100.
    pub rate_hz: f64,
    /// Delay from measurement to delivery [s]; at most 30 measurement periods. Default 0.010.
    pub latency_s: f64,
    /// Position noise σ per axis [m]. Default 0.001 (mm-level, estimate).
    pub position_noise_m: f64,
    /// Attitude noise σ per axis (small rotation) [rad]. Default 8.7e-4 (0.05°, estimate).
    pub attitude_noise_rad: f64,
}

impl Default for MocapConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 100.0,
            latency_s: 0.010,
            position_noise_m: 0.001,
            attitude_noise_rad: 8.7e-4,
        }
    }
}

/// All sensor models.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsConfig {
    /// IMU.
    pub imu: ImuConfig,
    /// Magnetometer.
    pub mag: MagConfig,
    /// Barometer.
    pub baro: BaroConfig,
    /// GNSS.
    pub gps: GpsConfig,
    /// Motion capture.
    pub mocap: MocapConfig,
}
