//! State estimation: attitude, body rate, position and velocity from IMU, mocap, GPS, baro
//! and magnetometer.
//!
//! Pure: no I/O and no clock reads; time comes from the samples. Allocation-free per update
//! (fixed-size nalgebra matrices and a fixed history ring).
//!
//! - [`attitude`]: multiplicative EKF on the world-frame error rotation (attitude + gyro bias),
//!   propagated with the gyro and corrected by mocap attitude, or (fallback, lower gains) by
//!   accelerometer tilt and magnetometer heading;
//! - [`position`]: a (p, v, accel-bias) Kalman filter per NED axis, driven by the specific force
//!   rotated to NED plus gravity, corrected by mocap position, or GPS position/velocity and
//!   barometric altitude without mocap;
//! - [`history`]: a ring of past states so that delayed measurements (mocap 10 ms late) are
//!   compared with the state at their measurement time;
//! - [`mocap`]: mocap gating and supervision: persistent refusals re-initialise position and
//!   velocity from the recent mocap track, refusals that do not clear declare mocap failed and
//!   the position invalid (PX4 EKF2's aiding-source timeouts and resets);
//! - [`config`]: noise figures, gates, timeouts and their `EKF_*` parameter names.
//!
//! Frames: the local NED frame is the mocap frame; GPS arrives already mapped to local NED about
//! home by the plant link ([`crate::plant::Home`]), so both share one origin when the mocap
//! origin is home (as in SITL).

pub mod attitude;
pub mod config;
mod fusion;
pub mod history;
pub mod mocap;
pub mod position;

use nalgebra::{UnitQuaternion, Vector3};

pub use config::{ConfigError, EstimatorConfig, PARAMS, ParamSpec};
pub use mocap::MOCAP_FAILED_TEXT;

use crate::types::{Estimate, SensorInputs};
use attitude::AttitudeFilter;
use history::{History, Snapshot};
use mocap::MocapMonitor;
use position::PositionFilter;

/// Longest IMU gap bridged by propagation [µs]; a longer one restarts the estimator.
const MAX_GAP_US: u64 = 1_000_000;
/// Initial position / velocity uncertainty before any fix (1σ).
const INIT_POS_SIGMA_M: f64 = 10.0;
/// Initial velocity uncertainty (1σ) [m/s].
const INIT_VEL_SIGMA_M_S: f64 = 1.0;
/// Initial tilt uncertainty with a usable accelerometer (1σ) [rad].
const INIT_TILT_SIGMA_RAD: f64 = 0.05;
/// Initial heading uncertainty with a magnetometer (1σ) [rad].
const INIT_MAG_YAW_SIGMA_RAD: f64 = 0.2;
/// Initial heading uncertainty without one (1σ) [rad]: unknown.
const INIT_NO_YAW_SIGMA_RAD: f64 = std::f64::consts::PI;
/// Longest window between GPS fixes used for the delta-velocity tilt correction [s].
const MAX_DV_WINDOW_S: f64 = 0.5;
/// Consecutive refused GPS fixes after which the filter re-aligns to GPS.
const REALIGN_AFTER_REJECTS: u32 = 10;

/// Event counters since construction (kept across [`Estimator::reset`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EstimatorCounters {
    /// Updates with a usable IMU sample.
    pub updates: u64,
    /// IMU samples ignored for non-finite values.
    pub bad_imu: u64,
    /// Mocap / GPS / mag / baro samples ignored for non-finite values.
    pub bad_samples: u64,
    /// IMU times that went backwards (the estimator restarted).
    pub time_regressions: u64,
    /// IMU gaps longer than 1 s (the estimator restarted).
    pub time_gaps: u64,
    /// Restarts (explicit, time regressions, gaps, numerical guards).
    pub resets: u64,
    /// Mocap poses fused.
    pub mocap_fused: u64,
    /// Mocap poses refused by the innovation gate.
    pub mocap_rejected: u64,
    /// Mocap poses older than the history.
    pub mocap_late: u64,
    /// Alignments to the first mocap pose.
    pub mocap_aligns: u64,
    /// Re-initialisations from the mocap track after refusals lasting EKF_MOCAP_RST_T.
    pub mocap_resets: u64,
    /// Re-initialisations not made: the track contradicted itself (or GPS had taken over from
    /// a failed mocap).
    pub mocap_reset_refused: u64,
    /// Times mocap was declared contradictory (refusals not cleared in EKF_MOCAP_FAIL_T).
    pub mocap_failures: u64,
    /// Times a mocap failure cleared (poses passed the gate without a break for
    /// EKF_MOCAP_FAIL_T and fitted one smooth track).
    pub mocap_recoveries: u64,
    /// GPS fixes fused.
    pub gps_fused: u64,
    /// GPS fixes refused by the gate.
    pub gps_rejected: u64,
    /// GPS fixes not yet used because GPS has not been received for EKF_GPS_CHK_T.
    pub gps_held: u64,
    /// Barometer samples fused.
    pub baro_fused: u64,
    /// Magnetometer headings fused.
    pub mag_fused: u64,
    /// Accelerometer tilt corrections fused (quasi-static gravity, no GPS).
    pub tilt_fused: u64,
    /// GPS delta-velocity tilt corrections fused.
    pub gps_tilt_fused: u64,
}

/// Internals for telemetry and logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorStatus {
    /// Initialised from a first IMU sample.
    pub initialized: bool,
    /// Attitude 1σ per NED axis [rad].
    pub att_sigma_rad: Vector3<f64>,
    /// Position 1σ per axis [m].
    pub pos_sigma_m: Vector3<f64>,
    /// Velocity 1σ per axis [m/s].
    pub vel_sigma_m_s: Vector3<f64>,
    /// Gyro bias estimate [rad/s], FRD.
    pub gyro_bias_frd: Vector3<f64>,
    /// Accelerometer bias estimate [m/s²], FRD.
    pub accel_bias_frd: Vector3<f64>,
    /// Mocap fused within EKF_MOCAP_TOUT.
    pub mocap_active: bool,
    /// GPS fused within EKF_POS_TOUT.
    pub gps_active: bool,
    /// Mocap declared contradictory: not a position fix (see [`mocap`]).
    pub mocap_failed: bool,
    /// Length of the current unbroken run of mocap refusals [s] (0 while fusing).
    pub mocap_rejecting_s: f64,
    /// Magnetic declination in use [rad] (learnt with mocap, else EKF_MAG_DECL).
    pub mag_declination_rad: f64,
}

/// The estimator (state; settings in [`EstimatorConfig`]).
#[derive(Debug, Clone)]
pub struct Estimator {
    cfg: EstimatorConfig,
    att: AttitudeFilter,
    pos: PositionFilter,
    accel_bias_frd: Vector3<f64>,
    history: History,
    initialized: bool,
    last_imu_us: u64,
    gyro_frd: Vector3<f64>,
    mocap_aligned: bool,
    gps_aligned: bool,
    gps_rejects: u32,
    mocap_mon: MocapMonitor,
    last_mocap_us: Option<u64>,
    last_gps_us: Option<u64>,
    /// Start and latest receipt [µs] of the current unbroken run of finite GPS fixes.
    gps_run_us: Option<(u64, u64)>,
    last_pos_fix_us: Option<u64>,
    last_att_fix_us: Option<u64>,
    last_baro_us: Option<u64>,
    last_baro_alt_m: Option<f64>,
    baro_ref_m: Option<f64>,
    mag_ref_ned: Option<Vector3<f64>>,
    dv: DeltaVelocity,
    dv_last_interval_s: Option<f64>,
    baro_gps_samples: u32,
    counters: EstimatorCounters,
    last: Estimate,
}

impl Estimator {
    /// A fresh estimator; it initialises on the first valid IMU sample.
    pub fn new(cfg: EstimatorConfig) -> Self {
        Self {
            cfg,
            att: AttitudeFilter::new(UnitQuaternion::identity(), Vector3::repeat(1.0), 0.0),
            pos: PositionFilter::new(Vector3::zeros(), Vector3::zeros(), Vector3::repeat(1.0)),
            accel_bias_frd: Vector3::zeros(),
            history: History::new(),
            initialized: false,
            last_imu_us: 0,
            gyro_frd: Vector3::zeros(),
            mocap_aligned: false,
            gps_aligned: false,
            gps_rejects: 0,
            mocap_mon: MocapMonitor::new(),
            last_mocap_us: None,
            last_gps_us: None,
            gps_run_us: None,
            last_pos_fix_us: None,
            last_att_fix_us: None,
            last_baro_us: None,
            last_baro_alt_m: None,
            baro_ref_m: None,
            mag_ref_ned: None,
            dv: DeltaVelocity::default(),
            dv_last_interval_s: None,
            baro_gps_samples: 0,
            counters: EstimatorCounters::default(),
            last: Estimate::initial(),
        }
    }

    /// Forget the state (not the settings or counters): the next IMU sample re-initialises.
    pub fn reset(&mut self) {
        let counters = self.counters;
        *self = Self::new(self.cfg);
        self.counters = counters;
        self.counters.resets += 1;
    }

    /// Change settings; the state is kept.
    pub fn set_config(&mut self, cfg: EstimatorConfig) {
        self.cfg = cfg;
    }

    /// The settings in force.
    pub fn config(&self) -> &EstimatorConfig {
        &self.cfg
    }

    /// Event counters.
    pub fn counters(&self) -> EstimatorCounters {
        self.counters
    }

    /// The latest estimate (as returned by the last [`Estimator::update`]).
    pub fn estimate(&self) -> Estimate {
        self.last
    }

    /// Internals for telemetry.
    pub fn status(&self) -> EstimatorStatus {
        let now = self.last_imu_us;
        EstimatorStatus {
            initialized: self.initialized,
            att_sigma_rad: self.att.att_sigma_rad(),
            pos_sigma_m: self.pos.pos_sigma_m(),
            vel_sigma_m_s: self.pos.vel_sigma_m_s(),
            gyro_bias_frd: self.att.gyro_bias_frd,
            accel_bias_frd: self.accel_bias_frd,
            mocap_active: self.mocap_recent(now),
            gps_active: within(self.last_gps_us, now, self.cfg.pos_timeout_s),
            mocap_failed: self.mocap_mon.failed,
            mocap_rejecting_s: self.mocap_mon.rejecting_s(now),
            mag_declination_rad: self.declination_rad(),
        }
    }

    /// Process one tick's samples and return the estimate at the IMU sample time.
    pub fn update(&mut self, inputs: &SensorInputs) -> Estimate {
        let imu = &inputs.imu;
        if !is_finite3(&imu.accel_frd) || !is_finite3(&imu.gyro_frd) {
            self.counters.bad_imu += 1;
            return self.last;
        }
        let now = imu.time_us;
        if self.initialized {
            if now < self.last_imu_us {
                self.counters.time_regressions += 1;
                self.reset();
            } else if now - self.last_imu_us > MAX_GAP_US {
                self.counters.time_gaps += 1;
                self.reset();
            }
        }
        self.counters.updates += 1;
        self.gyro_frd = imu.gyro_frd;
        if !self.initialized {
            self.initialize(inputs);
        } else if now > self.last_imu_us {
            let dt = (now - self.last_imu_us) as f64 * 1e-6;
            self.propagate(inputs, dt);
        }
        self.last_imu_us = now;
        self.history.push(self.snapshot(now));
        self.fuse(inputs, now);
        if !self.att.is_finite() || !self.pos.is_finite() || !is_finite3(&self.accel_bias_frd) {
            // Numerical guard: never hand NaN to the controller.
            self.reset();
            self.last = Estimate::initial();
            return self.last;
        }
        self.last = self.output(now);
        self.last
    }

    fn snapshot(&self, time_us: u64) -> Snapshot {
        Snapshot {
            time_us,
            q_ned_frd: self.att.q_ned_frd,
            p_ned: self.pos.p_ned,
            v_ned: self.pos.v_ned,
        }
    }

    /// Level from the accelerometer (if it reads about 1 g), heading from the magnetometer (if
    /// present), at rest at the origin with wide uncertainty until a fix arrives.
    fn initialize(&mut self, inputs: &SensorInputs) {
        let g = self.cfg.gravity_m_s2;
        let f = inputs.imu.accel_frd;
        let tilt_ok = g > 0.0 && (f.norm() - g).abs() < 0.5 * g;
        let (roll, pitch, tilt_sigma) = if tilt_ok {
            (
                (-f.y).atan2(-f.z),
                f.x.atan2((f.y * f.y + f.z * f.z).sqrt()),
                INIT_TILT_SIGMA_RAD,
            )
        } else {
            (0.0, 0.0, 1.0)
        };
        let q_rp = UnitQuaternion::from_euler_angles(roll, pitch, 0.0);
        let (yaw, yaw_sigma) = match inputs.mag.filter(|m| is_finite3(&m.field_frd)) {
            Some(m) => {
                let mw = q_rp * m.field_frd;
                if mw.xy().norm() > 1e-3 {
                    (
                        self.declination_rad() - mw.y.atan2(mw.x),
                        INIT_MAG_YAW_SIGMA_RAD,
                    )
                } else {
                    (0.0, INIT_NO_YAW_SIGMA_RAD)
                }
            }
            None => (0.0, INIT_NO_YAW_SIGMA_RAD),
        };
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw) * q_rp;
        self.att = AttitudeFilter::new(
            q,
            Vector3::new(tilt_sigma, tilt_sigma, yaw_sigma),
            self.cfg.gyro_bias_init_rad_s,
        );
        self.pos = PositionFilter::new(
            Vector3::zeros(),
            Vector3::zeros(),
            Vector3::new(
                INIT_POS_SIGMA_M,
                INIT_VEL_SIGMA_M_S,
                self.cfg.accel_bias_init_m_s2,
            ),
        );
        self.accel_bias_frd = Vector3::zeros();
        self.history.clear();
        self.initialized = true;
    }

    fn propagate(&mut self, inputs: &SensorInputs, dt: f64) {
        let c = &self.cfg;
        let vib = self.vibration_level(inputs);
        // Root sum of squares of two noise densities (small and finite: `hypot`'s overflow
        // care costs more than the rest of this line).
        let rss = |a: f64, b: f64| (a * a + b * b).sqrt();
        let gyro_n = rss(c.gyro_noise_rad_s_rthz, c.gyro_vib_noise_rad_s_rthz * vib);
        let accel_n = rss(c.accel_noise_m_s2_rthz, c.accel_vib_noise_m_s2_rthz * vib);
        let q_mid =
            self.att
                .propagate(&inputs.imu.gyro_frd, dt, gyro_n, c.gyro_bias_rw_rad_s2_rthz);
        let f = inputs.imu.accel_frd - self.accel_bias_frd;
        let sf_ned = q_mid * f;
        let a_ned = sf_ned + Vector3::new(0.0, 0.0, c.gravity_m_s2);
        self.pos
            .propagate(&a_ned, dt, accel_n, c.accel_bias_rw_m_s3_rthz);
        self.dv.sf_ned_int += sf_ned * dt;
        self.dv.window_s += dt;
    }

    /// Mean squared rotor-speed fraction from actuator feedback, else the configured level.
    fn vibration_level(&self, inputs: &SensorInputs) -> f64 {
        match &inputs.actuators {
            Some(a) if self.cfg.vib_ref_rpm > 0.0 => {
                let s: f64 = a
                    .rpm
                    .iter()
                    .map(|r| (r / self.cfg.vib_ref_rpm).powi(2))
                    .sum();
                let v = s / a.rpm.len() as f64;
                if v.is_finite() {
                    v.clamp(0.0, 1.0)
                } else {
                    self.cfg.vib_default_level
                }
            }
            _ => self.cfg.vib_default_level,
        }
    }

    fn mocap_recent(&self, now: u64) -> bool {
        within(self.last_mocap_us, now, self.cfg.mocap_timeout_s)
    }

    fn output(&self, now: u64) -> Estimate {
        let c = &self.cfg;
        let att_sigma = self.att.att_sigma_rad().max();
        let pos_sigma = self.pos.pos_sigma_m().max();
        Estimate {
            time_us: now,
            p_ned: self.pos.p_ned,
            v_ned: self.pos.v_ned,
            q_ned_frd: self.att.q_ned_frd,
            omega_frd: self.gyro_frd - self.att.gyro_bias_frd,
            attitude_valid: self.initialized
                && att_sigma < c.att_valid_sigma_rad
                && within(self.last_att_fix_us, now, c.att_timeout_s),
            position_valid: self.initialized
                && pos_sigma < c.pos_valid_sigma_m
                && within(self.last_pos_fix_us, now, c.pos_timeout_s),
        }
    }
}

/// Specific force integrated in NED between GPS fixes, for the GPS-aided tilt correction.
#[derive(Debug, Clone, Copy, Default)]
struct DeltaVelocity {
    /// ∫ R f dt since the last GPS fix [m/s], NED.
    sf_ned_int: Vector3<f64>,
    /// Length of that window [s].
    window_s: f64,
    /// Time [µs] and velocity [m/s] of the last GPS fix.
    last_fix: Option<(u64, Vector3<f64>)>,
}

/// Whether `last` happened no more than `window_s` before `now`.
fn within(last: Option<u64>, now: u64, window_s: f64) -> bool {
    last.is_some_and(|t| (now.saturating_sub(t) as f64) * 1e-6 <= window_s)
}

fn is_finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod mocap_tests;
