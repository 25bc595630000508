//! Measurement fusion: mocap (delayed), GPS, barometer, magnetometer and accelerometer tilt.
//!
//! Delayed measurements are compared with the state at their measurement time from the history
//! ring; their models are mapped to the current state through the transition over the delay Δ:
//! mocap attitude `H = [I, R Δ]`, position `h = [1, −Δ, −Δ²/2]`, velocity `h = [0, 1, Δ]`
//! (derivation in [`super::history`], [`super::attitude`] and [`super::position`]).

use nalgebra::{Matrix3, Vector3, Vector6};

use super::attitude::{AttCorrection, skew};
use super::position::PosCorrection;
use super::{Estimator, MAX_DV_WINDOW_S, REALIGN_AFTER_REJECTS, is_finite3, within};
use crate::types::{BaroSample, GpsSample, MagSample, SensorInputs};

/// Time constant of the barometer reference while another sensor fixes height [s].
const BARO_REF_TAU_S: f64 = 5.0;
/// Low-pass gain per sample of the learnt magnetic field direction.
const MAG_REF_GAIN: f64 = 0.01;
/// Smallest horizontal field that still gives a heading [gauss].
const MIN_MAG_HORIZONTAL_GAUSS: f64 = 0.02;
/// Time constant of the barometer reference learnt against GPS height [s].
const BARO_REF_GPS_TAU_S: f64 = 20.0;
/// Without mocap only the vertical accelerometer bias is observable (see `PositionFilter::update`).
const VERTICAL_BIAS_ONLY: [bool; 3] = [false, false, true];
/// Gate for the fallback attitude sensors (accel tilt, mag heading) [σ].
const FALLBACK_GATE_SIGMA: f64 = 10.0;

pub(super) fn secs(us: u64) -> f64 {
    us as f64 * 1e-6
}

impl Estimator {
    /// Fuse everything that arrived this tick.
    pub(super) fn fuse(&mut self, inputs: &SensorInputs, now: u64) {
        if let Some(m) = &inputs.mocap {
            if is_finite3(&m.p_ned) && m.q_ned_frd.coords.iter().all(|c| c.is_finite()) {
                self.fuse_mocap(m, now);
            } else {
                self.counters.bad_samples += 1;
            }
        }
        let mocap = self.mocap_recent(now);
        if let Some(g) = &inputs.gps {
            let finite = is_finite3(&g.p_ned) && is_finite3(&g.v_ned);
            if !finite || !g.h_acc_m.is_finite() || !g.v_acc_m.is_finite() {
                self.counters.bad_samples += 1;
            } else {
                self.note_gps_receipt(now);
                if !mocap {
                    self.fuse_gps(g, now);
                }
            }
        }
        if let Some(b) = &inputs.baro {
            if b.alt_m.is_finite() {
                self.fuse_baro(b, now, mocap);
            } else {
                self.counters.bad_samples += 1;
            }
        }
        if let Some(m) = &inputs.mag {
            if is_finite3(&m.field_frd) {
                self.fuse_mag(m, now, mocap);
            } else {
                self.counters.bad_samples += 1;
            }
        }
        if !mocap && !within(self.last_gps_us, now, self.cfg.pos_timeout_s) {
            self.fuse_tilt(&inputs.imu.accel_frd, now);
        }
    }

    /// Apply an attitude correction found at `t_meas` to the state and the history since then.
    pub(super) fn correct_attitude(&mut self, c: &AttCorrection, t_meas: u64, now: u64) {
        let r_bias = self.att.q_ned_frd * c.dbias_frd;
        self.history.correct_since(t_meas, |s| {
            let back = secs(now.saturating_sub(s.time_us));
            let dphi = c.dphi_ned + r_bias * back;
            s.q_ned_frd = nalgebra::UnitQuaternion::from_scaled_axis(dphi) * s.q_ned_frd;
        });
    }

    /// Apply a position-filter correction to the bias and to the history since `t_meas`.
    pub(super) fn correct_position(&mut self, c: &PosCorrection, t_meas: u64, now: u64) {
        // The filter's bias is the NED component of a body-frame bias.
        self.accel_bias_frd += self.att.q_ned_frd.inverse_transform_vector(&c.dbias_ned);
        self.history.correct_since(t_meas, |s| {
            let back = secs(now.saturating_sub(s.time_us));
            s.p_ned += c.dp_ned - c.dv_ned * back - c.dbias_ned * (0.5 * back * back);
            s.v_ned += c.dv_ned + c.dbias_ned * back;
        });
    }

    /// Track how long GPS has been arriving without a break longer than EKF_POS_TOUT.
    fn note_gps_receipt(&mut self, now: u64) {
        let gap_us = (self.cfg.pos_timeout_s * 1e6) as u64;
        self.gps_run_us = match self.gps_run_us {
            Some((start, last)) if now.saturating_sub(last) <= gap_us => Some((start, now)),
            _ => Some((now, now)),
        };
    }

    /// GPS may first align the estimate only after it has arrived for EKF_GPS_CHK_T without a
    /// break (PX4 EKF2 likewise waits for its GPS checks to pass for a while): a receiver's
    /// first fixes are its worst, and a mocap stream starting a few ticks later must not find
    /// the vehicle already placed (and reported valid) by a 0.3 m GPS fix.
    fn gps_settled(&self, now: u64) -> bool {
        self.gps_run_us
            .is_some_and(|(start, _)| secs(now.saturating_sub(start)) >= self.cfg.gps_check_s)
    }

    fn fuse_gps(&mut self, g: &GpsSample, now: u64) {
        let cfg = self.cfg;
        if !self.gps_aligned && !self.gps_settled(now) {
            self.counters.gps_held += 1;
            return;
        }
        let t = g
            .time_us
            .min(now)
            .saturating_sub((cfg.gps_delay_s * 1e6) as u64);
        let Some(snap) = self.history.at(t) else {
            return;
        };
        let delay = secs(now - t);
        let h_noise = g.h_acc_m.max(cfg.gps_pos_noise_m);
        let v_noise = g.v_acc_m.max(cfg.gps_pos_noise_m);
        if !self.gps_aligned {
            if self.pos.pos_sigma_m().max() > h_noise {
                self.align_to_gps(g, t, snap.p_ned, snap.v_ned, h_noise, v_noise);
                return;
            }
            // Already better than GPS (e.g. mocap just dropped): fuse, do not jump.
            self.gps_aligned = true;
        }
        let z = g.p_ned - snap.p_ned;
        let h = Vector3::new(1.0, -delay, -0.5 * delay * delay);
        let r = Vector3::new(h_noise, h_noise, v_noise).map(|s| s * s);
        let pos = self.pos.update(
            &z,
            &h,
            &r,
            [true; 3],
            VERTICAL_BIAS_ONLY,
            cfg.gps_gate_sigma,
        );
        if let Some(c) = &pos {
            self.correct_position(c, t, now);
        }
        let snap = self.history.at(t).unwrap_or(snap);
        let z = g.v_ned - snap.v_ned;
        let h = Vector3::new(0.0, 1.0, delay);
        let r = Vector3::repeat(cfg.gps_vel_noise_m_s.powi(2));
        let vel = self.pos.update(
            &z,
            &h,
            &r,
            [true; 3],
            VERTICAL_BIAS_ONLY,
            cfg.gps_gate_sigma,
        );
        if let Some(c) = &vel {
            self.correct_position(c, t, now);
        }
        self.fuse_gps_tilt(g, t, now);
        if pos.is_some() {
            self.gps_rejects = 0;
            self.counters.gps_fused += 1;
            self.last_gps_us = Some(t);
            self.last_pos_fix_us = Some(t);
            // GPS sets the mean height; the barometer's reference follows it slowly.
            // A running mean over the first fixes, then a low-pass of time constant
            // BARO_REF_GPS_TAU_S (so one noisy first fix does not set the height for long).
            if let (Some(alt), Some(r)) = (self.last_baro_alt_m, self.baro_ref_m) {
                self.baro_gps_samples = self.baro_gps_samples.saturating_add(1);
                let dt = self.dv_last_interval_s.unwrap_or(0.0);
                let a = (dt / BARO_REF_GPS_TAU_S).max(1.0 / f64::from(self.baro_gps_samples));
                self.baro_ref_m = Some(r + a.min(1.0) * (alt + g.p_ned.z - r));
            }
        } else {
            self.counters.gps_rejected += 1;
            self.gps_rejects += 1;
            if self.gps_rejects >= REALIGN_AFTER_REJECTS {
                // A run of refusals: the estimate, not GPS, is wrong (or GPS jumped): follow it.
                let snap = self.history.at(t).unwrap_or(snap);
                self.align_to_gps(g, t, snap.p_ned, snap.v_ned, h_noise, v_noise);
            }
        }
    }

    /// Take a GPS fix as the position and velocity (carried over to now).
    fn align_to_gps(
        &mut self,
        g: &GpsSample,
        t: u64,
        p_then: Vector3<f64>,
        v_then: Vector3<f64>,
        h_noise: f64,
        v_noise: f64,
    ) {
        let dp = g.p_ned - p_then;
        let dv = g.v_ned - v_then;
        for i in 0..3 {
            let sigma = if i < 2 { h_noise } else { v_noise };
            let v = Some((self.pos.v_ned[i] + dv[i], self.cfg.gps_vel_noise_m_s));
            self.pos.reset_axis(i, self.pos.p_ned[i] + dp[i], sigma, v);
        }
        self.history.correct_since(t, |s| {
            s.p_ned += dp;
            s.v_ned += dv;
        });
        self.gps_aligned = true;
        self.gps_rejects = 0;
        self.last_gps_us = Some(t);
        self.last_pos_fix_us = Some(t);
        self.rebase_baro();
        self.dv.sf_ned_int = Vector3::zeros();
        self.dv.window_s = 0.0;
        self.dv.last_fix = Some((t, g.v_ned));
    }

    /// GPS-aided tilt: the specific force integrated in NED over the interval between two fixes
    /// must match the GPS velocity change minus gravity. With `S̄` the mean specific force in NED,
    /// `(Δv_imu − Δv_gps)/T ≈ S̄ × δφ`, i.e. `H = [S̄]×` (the coupling a full INS filter carries in
    /// its velocity–attitude covariance, here as a direct measurement).
    fn fuse_gps_tilt(&mut self, g: &GpsSample, t: u64, now: u64) {
        let prev = self.dv.last_fix.replace((t, g.v_ned));
        let window = self.dv.window_s;
        let sf_int = self.dv.sf_ned_int;
        self.dv.sf_ned_int = Vector3::zeros();
        self.dv.window_s = 0.0;
        let Some((t_prev, v_prev)) = prev else { return };
        let gap = secs(t.saturating_sub(t_prev));
        self.dv_last_interval_s = Some(gap);
        if !(0.02..=MAX_DV_WINDOW_S).contains(&window) || (gap - window).abs() > 0.5 * window {
            return;
        }
        let gravity = Vector3::new(0.0, 0.0, self.cfg.gravity_m_s2);
        let dv_imu = sf_int + gravity * window;
        let z = (dv_imu - (g.v_ned - v_prev)) / window;
        let h_att = skew(&(sf_int / window));
        let sv = self.cfg.gps_vel_noise_m_s;
        let r = Vector3::repeat(2.0 * sv * sv / (window * window));
        if let Some(c) = self
            .att
            .update3(&z, &h_att, &Matrix3::zeros(), &r, FALLBACK_GATE_SIGMA)
        {
            self.correct_attitude(&c, now, now);
            self.counters.gps_tilt_fused += 1;
            self.last_att_fix_us = Some(now);
        }
    }

    /// Re-reference the barometer to the current height after a position re-alignment.
    pub(super) fn rebase_baro(&mut self) {
        self.baro_gps_samples = 0;
        if let Some(alt) = self.last_baro_alt_m {
            self.baro_ref_m = Some(alt + self.pos.p_ned.z);
        }
    }

    /// The barometer learns its reference (altitude of NED z = 0) while mocap fixes height and
    /// measures height otherwise.
    fn fuse_baro(&mut self, b: &BaroSample, now: u64, mocap: bool) {
        let down = self.pos.p_ned.z;
        let dt = self
            .last_baro_us
            .map_or(0.0, |t| secs(now.saturating_sub(t)));
        self.last_baro_us = Some(now);
        self.last_baro_alt_m = Some(b.alt_m);
        let Some(reference) = self.baro_ref_m else {
            self.baro_ref_m = Some(b.alt_m + down);
            return;
        };
        if mocap {
            let a = (dt / BARO_REF_TAU_S).min(1.0);
            self.baro_ref_m = Some(reference + a * (b.alt_m + down - reference));
            return;
        }
        let z = Vector3::new(0.0, 0.0, -(b.alt_m - reference) - down);
        let h = Vector3::new(1.0, 0.0, 0.0);
        let r = Vector3::repeat(self.cfg.baro_noise_m.powi(2));
        if let Some(c) = self.pos.update(
            &z,
            &h,
            &r,
            [false, false, true],
            VERTICAL_BIAS_ONLY,
            FALLBACK_GATE_SIGMA,
        ) {
            self.correct_position(&c, now, now);
            self.counters.baro_fused += 1;
        }
    }

    /// The declination in use: learnt with mocap, else configured.
    pub(super) fn declination_rad(&self) -> f64 {
        match self.mag_ref_ned {
            Some(m) if m.xy().norm() > MIN_MAG_HORIZONTAL_GAUSS => m.y.atan2(m.x),
            _ => self.cfg.mag_declination_rad,
        }
    }

    fn fuse_mag(&mut self, m: &MagSample, now: u64, mocap: bool) {
        let mw = self.att.q_ned_frd * m.field_frd;
        if mocap {
            // Learn the field direction in NED while mocap holds the attitude.
            let r = self.mag_ref_ned.get_or_insert(mw);
            *r += (mw - *r) * MAG_REF_GAIN;
            return;
        }
        let mh2 = mw.x * mw.x + mw.y * mw.y;
        if mh2 < MIN_MAG_HORIZONTAL_GAUSS * MIN_MAG_HORIZONTAL_GAUSS {
            return;
        }
        let heading = mw.y.atan2(mw.x);
        let z = wrap_pi(self.declination_rad() - heading);
        // z = decl − ψ(R m), ∂z/∂δφ = mw × ∇ψ with ∇ψ = (−m_y, m_x, 0)/m_h².
        let grad = Vector3::new(-mw.y, mw.x, 0.0) / mh2;
        let h_att = mw.cross(&grad);
        let h = Vector6::new(h_att.x, h_att.y, h_att.z, 0.0, 0.0, 0.0);
        let r = self.cfg.mag_heading_noise_rad.powi(2);
        if let Some(c) = self.att.update1(z, &h, r, FALLBACK_GATE_SIGMA) {
            self.correct_attitude(&c, now, now);
            self.counters.mag_fused += 1;
            self.last_att_fix_us = Some(now);
        }
    }

    /// Gravity direction from the accelerometer while | |f| − g | is small: the two tilt
    /// components of the world-frame error, `R f/|f| + e3 ≈ (δφ_y, −δφ_x, 0)`.
    fn fuse_tilt(&mut self, accel_frd: &Vector3<f64>, now: u64) {
        let g = self.cfg.gravity_m_s2;
        let f = accel_frd - self.accel_bias_frd;
        let n = f.norm();
        if g <= 0.0 || (n - g).abs() > self.cfg.tilt_accel_gate_m_s2 {
            return;
        }
        let r = self.cfg.tilt_noise_rad.powi(2) + ((n - g) / g).powi(2);
        let mut fused = false;
        for (row, axis, sign) in [(0usize, 1usize, 1.0), (1, 0, -1.0)] {
            let u = self.att.q_ned_frd * (f / n) + Vector3::z();
            let mut h = Vector6::zeros();
            h[axis] = sign;
            if let Some(c) = self.att.update1(u[row], &h, r, FALLBACK_GATE_SIGMA) {
                self.correct_attitude(&c, now, now);
                fused = true;
            }
        }
        if fused {
            self.counters.tilt_fused += 1;
            // A tilt fix alone leaves heading to the gyro; validity also needs its σ bounded.
            self.last_att_fix_us = Some(now);
        }
    }
}

/// Wrap an angle to (−π, π].
fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f64::consts::PI { w + t } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_and_within() {
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
        assert!(within(Some(0), 500_000, 0.5));
        assert!(!within(Some(0), 500_001, 0.5));
        assert!(!within(None, 0, 1.0));
    }
}
