//! Seeded, deterministic sensor models: IMU, magnetometer, barometer, GNSS and motion capture.
//!
//! - IMU (at the body origin, FRD): the physics step accumulates the RK4-mean specific force
//!   and body rate; a sample returns their average since the previous sample plus bias plus
//!   white noise of σ = √(N² + (N_vib·ρ)²)·√f_s, f_s = 1/(sample interval), where ρ is the
//!   mean squared rotor-speed fraction (imbalance forces ∝ ω²). Biases start at a random
//!   turn-on value and random-walk with σ = N_rw·√T per sample. Saturation at the ranges.
//!   (IEEE Std 952 noise terms; control_literature §3.4.)
//! - Magnetometer: Earth field rotated into FRD plus white noise, at its own rate.
//! - Barometer: ISA static pressure of the true altitude plus white noise; the reported
//!   pressure altitude is computed from the noisy pressure.
//! - GNSS: flat-earth latitude/longitude/altitude of the true position plus white noise.
//! - Mocap: see [`mocap`].
//!
//! Each sensor draws from its own `SmallRng` stream derived from the one seed, so the same
//! seed and call sequence give bit-identical frames.

mod mocap;

use nalgebra::Vector3;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

pub use mocap::Mocap;

use crate::airframe::{Airframe, SensorsConfig};
use crate::environment::{Atmosphere, GeoProjection};
use crate::rigid_body::VehicleState;
use crate::sim::{BaroReading, GpsReading, ImuReading};

/// Period [µs] of a rate [Hz] (at least 1 µs).
pub(crate) fn period_us(rate_hz: f64) -> u64 {
    ((1e6 / rate_hz).round() as u64).max(1)
}

/// Next due time after one that fired at `now_us`, keeping phase unless it fell behind.
pub(crate) fn next_due(prev_due_us: u64, period_us: u64, now_us: u64) -> u64 {
    let next = prev_due_us.saturating_add(period_us);
    if next <= now_us {
        now_us.saturating_add(period_us)
    } else {
        next
    }
}

/// Three independent N(0, σ²) draws.
#[inline]
pub(crate) fn gauss3(rng: &mut SmallRng, sigma: f64) -> Vector3<f64> {
    if sigma == 0.0 {
        return Vector3::zeros();
    }
    let x: f64 = rng.sample(StandardNormal);
    let y: f64 = rng.sample(StandardNormal);
    let z: f64 = rng.sample(StandardNormal);
    Vector3::new(x, y, z) * sigma
}

/// Independent random streams per sensor.
#[derive(Debug, Clone)]
struct Streams {
    imu: SmallRng,
    mag: SmallRng,
    baro: SmallRng,
    gps: SmallRng,
    mocap: SmallRng,
}

impl Streams {
    fn new(seed: u64) -> Self {
        // Distinct odd multipliers (golden-ratio increments) decorrelate the streams.
        let s = |k: u64| SmallRng::seed_from_u64(seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        Self {
            imu: s(1),
            mag: s(2),
            baro: s(3),
            gps: s(4),
            mocap: s(5),
        }
    }
}

/// Readings that are due at one sample (the simulator adds mocap, time and actuators).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSample {
    /// IMU reading.
    pub imu: ImuReading,
    /// Magnetometer [gauss], FRD, when due.
    pub mag_gauss_frd: Option<Vector3<f64>>,
    /// Barometer, when due.
    pub baro: Option<BaroReading>,
    /// GNSS, when due.
    pub gps: Option<GpsReading>,
}

/// All sensor models and their state.
#[derive(Debug, Clone)]
pub struct Sensors {
    cfg: SensorsConfig,
    rng: Streams,
    atmosphere: Atmosphere,
    geo: GeoProjection,
    mag_field_ned_gauss: Vector3<f64>,
    gyro_bias_rad_s: Vector3<f64>,
    accel_bias_m_s2: Vector3<f64>,
    sum_sf: Vector3<f64>,
    sum_omega: Vector3<f64>,
    steps: u32,
    last_sf: Vector3<f64>,
    last_omega: Vector3<f64>,
    dt_s: f64,
    mag_period_us: u64,
    baro_period_us: u64,
    gps_period_us: u64,
    next_mag_us: u64,
    next_baro_us: u64,
    next_gps_us: u64,
    /// Motion capture (measured in the physics step, delivered at samples).
    pub mocap: Mocap,
}

impl Sensors {
    /// Sensor models of `airframe`, physics step `dt_s`, seeded by `seed`.
    pub fn new(airframe: &Airframe, seed: u64, dt_s: f64) -> Self {
        let cfg = airframe.sensors;
        let mut rng = Streams::new(seed);
        let gyro_bias_rad_s = gauss3(&mut rng.imu, cfg.imu.gyro_bias_initial_rad_s);
        let accel_bias_m_s2 = gauss3(&mut rng.imu, cfg.imu.accel_bias_initial_m_s2);
        Self {
            cfg,
            rng,
            atmosphere: Atmosphere::new(&airframe.environment),
            geo: GeoProjection::new(&airframe.environment),
            mag_field_ned_gauss: Vector3::from(airframe.environment.mag_field_ned_gauss),
            gyro_bias_rad_s,
            accel_bias_m_s2,
            sum_sf: Vector3::zeros(),
            sum_omega: Vector3::zeros(),
            steps: 0,
            last_sf: Vector3::zeros(),
            last_omega: Vector3::zeros(),
            dt_s,
            mag_period_us: period_us(cfg.mag.rate_hz),
            baro_period_us: period_us(cfg.baro.rate_hz),
            gps_period_us: period_us(cfg.gps.rate_hz),
            next_mag_us: 0,
            next_baro_us: 0,
            next_gps_us: 0,
            mocap: Mocap::new(&cfg.mocap),
        }
    }

    /// Add one physics step's mean specific force and body rate (FRD) to the IMU average.
    #[inline]
    pub fn accumulate(&mut self, specific_force_frd: &Vector3<f64>, omega_frd: &Vector3<f64>) {
        self.sum_sf += specific_force_frd;
        self.sum_omega += omega_frd;
        self.steps += 1;
        self.last_sf = *specific_force_frd;
        self.last_omega = *omega_frd;
    }

    /// Measure a mocap pose if one is due at `time_us` (called by the physics step).
    #[inline]
    pub fn measure_mocap(&mut self, time_us: u64, kin: &VehicleState) {
        if self.mocap.due(time_us) {
            self.mocap.measure(time_us, kin, &mut self.rng.mocap);
        }
    }

    /// Current gyro and accelerometer biases (truth, for tests and logs).
    pub fn biases(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.gyro_bias_rad_s, self.accel_bias_m_s2)
    }

    /// Sample every sensor at `time_us` for the true state `kin`; `vibration` is the mean
    /// squared rotor-speed fraction in [0, 1].
    pub fn sample(&mut self, time_us: u64, kin: &VehicleState, vibration: f64) -> SensorSample {
        let imu = self.sample_imu(vibration);
        let mag_gauss_frd = (time_us >= self.next_mag_us).then(|| {
            self.next_mag_us = next_due(self.next_mag_us, self.mag_period_us, time_us);
            kin.q_ned_frd
                .inverse_transform_vector(&self.mag_field_ned_gauss)
                + gauss3(&mut self.rng.mag, self.cfg.mag.noise_gauss)
        });
        let baro = (time_us >= self.next_baro_us).then(|| {
            self.next_baro_us = next_due(self.next_baro_us, self.baro_period_us, time_us);
            let alt = self.geo.altitude_m(kin.p_ned.z);
            let noise: f64 = self.rng.baro.sample(StandardNormal);
            let p = self.atmosphere.pressure_pa(alt) + noise * self.cfg.baro.noise_pa;
            BaroReading {
                abs_pressure_hpa: p * 0.01,
                pressure_alt_m: self.atmosphere.pressure_altitude_m(p),
                temperature_c: self.atmosphere.temperature_c(alt),
            }
        });
        let gps = (self.cfg.gps.enabled && time_us >= self.next_gps_us).then(|| {
            self.next_gps_us = next_due(self.next_gps_us, self.gps_period_us, time_us);
            let g = &self.cfg.gps;
            let unit = gauss3(&mut self.rng.gps, 1.0);
            let dp = Vector3::new(
                unit.x * g.horizontal_noise_m,
                unit.y * g.horizontal_noise_m,
                unit.z * g.vertical_noise_m,
            );
            let (lat_deg, lon_deg, alt_m) = self.geo.to_geodetic(&(kin.p_ned + dp));
            GpsReading {
                lat_deg,
                lon_deg,
                alt_m,
                v_ned: kin.v_ned + gauss3(&mut self.rng.gps, g.velocity_noise_m_s),
                eph: g.eph,
                epv: g.epv,
                satellites: g.satellites,
            }
        });
        SensorSample {
            imu,
            mag_gauss_frd,
            baro,
            gps,
        }
    }

    fn sample_imu(&mut self, vibration: f64) -> ImuReading {
        let (sf, omega, n) = if self.steps == 0 {
            (self.last_sf, self.last_omega, 1)
        } else {
            let k = 1.0 / f64::from(self.steps);
            (self.sum_sf * k, self.sum_omega * k, self.steps)
        };
        self.sum_sf = Vector3::zeros();
        self.sum_omega = Vector3::zeros();
        self.steps = 0;
        let c = &self.cfg.imu;
        let interval_s = f64::from(n) * self.dt_s;
        let sqrt_fs = 1.0 / interval_s.sqrt();
        let sqrt_t = interval_s.sqrt();
        let rng = &mut self.rng.imu;
        self.gyro_bias_rad_s += gauss3(rng, c.gyro_bias_random_walk_rad_s2_rthz * sqrt_t);
        self.accel_bias_m_s2 += gauss3(rng, c.accel_bias_random_walk_m_s3_rthz * sqrt_t);
        let vib = vibration.clamp(0.0, 1.0);
        // Root sum of squares of two noise densities (small and finite: no need for `hypot`'s
        // slower overflow care).
        let rss = |a: f64, b: f64| (a * a + b * b).sqrt();
        let sg = rss(
            c.gyro_noise_density_rad_s_rthz,
            c.gyro_vibration_density_rad_s_rthz * vib,
        );
        let sa = rss(
            c.accel_noise_density_m_s2_rthz,
            c.accel_vibration_density_m_s2_rthz * vib,
        );
        let gyro = omega + self.gyro_bias_rad_s + gauss3(rng, sg * sqrt_fs);
        let accel = sf + self.accel_bias_m_s2 + gauss3(rng, sa * sqrt_fs);
        let clamp = |v: Vector3<f64>, r: f64| v.map(|x| x.clamp(-r, r));
        ImuReading {
            accel_frd: clamp(accel, c.accel_range_m_s2),
            gyro_frd: clamp(gyro, c.gyro_range_rad_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn due_times_keep_phase_and_recover() {
        assert_eq!(next_due(0, 10_000, 0), 10_000);
        assert_eq!(next_due(10_000, 10_000, 12_000), 20_000);
        // Fell far behind (sampled rarely): restart from now, no burst.
        assert_eq!(next_due(10_000, 10_000, 55_000), 65_000);
        assert_eq!(period_us(100.0), 10_000);
        assert_eq!(period_us(1e9), 1);
    }
}
