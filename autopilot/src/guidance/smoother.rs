//! Reference shaping: moves a pose reference toward a target within velocity, acceleration
//! and angular-rate limits, producing consistent feed-forward (v, a, Ω_d, Ω̇_d).
//!
//! Translation is a saturated second-order tracker per vector (critically damped, bandwidth
//! `omega_n`), so a step target becomes a smooth move that the controller can follow without
//! saturating the rotors. Rotation follows the geodesic: the body-frame rotation vector to the
//! target sets a rate command limited in magnitude and in change per tick, and the reference
//! quaternion integrates that rate (exponential map), so flips of any size stay continuous.

use nalgebra::{UnitQuaternion, Vector3};

use super::envelope::{Envelope, Limit};
use crate::types::PoseReference;

/// Limits of the reference shaper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmootherConfig {
    /// Maximum reference speed [m/s] (PX4 `MPC_XY_VEL_MAX`-like, kept gentle for tracking).
    pub max_speed_mps: f64,
    /// Maximum reference acceleration [m/s²] (PX4 `MPC_ACC_HOR`).
    pub max_accel_mps2: f64,
    /// Bandwidth of the translational tracker [rad/s].
    pub omega_n_radps: f64,
    /// Maximum reference body rate [rad/s].
    pub max_rate_radps: f64,
    /// Maximum reference body angular acceleration [rad/s²].
    pub max_ang_accel_radps2: f64,
    /// Gain from rotation error to rate command [1/s].
    pub att_gain_per_s: f64,
    /// The flight envelope (`MPC_*_VEL_MAX`, `MPC_ACC_*`, `MC_*RATE_MAX`), which bounds the
    /// commands above whatever speed a mode asks for ([`super::envelope`]).
    pub envelope: Envelope,
}

impl Default for SmootherConfig {
    fn default() -> Self {
        Self {
            max_speed_mps: 1.0,
            max_accel_mps2: 1.5,
            omega_n_radps: 2.0,
            max_rate_radps: 1.5,
            max_ang_accel_radps2: 3.0,
            att_gain_per_s: 2.0,
            envelope: Envelope::default(),
        }
    }
}

/// The shaped reference state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoother {
    reference: PoseReference,
    /// The envelope limit that bound the last translation's velocity command, if any.
    velocity_limit: Option<Limit>,
}

impl Smoother {
    /// Start at rest at a pose.
    pub fn new(p_ned: Vector3<f64>, q_ned_frd: UnitQuaternion<f64>) -> Self {
        Self {
            reference: PoseReference::hold(p_ned, q_ned_frd),
            velocity_limit: None,
        }
    }

    /// Restart at a pose, at rest (mode change with a jump in the source).
    pub fn reset(&mut self, p_ned: Vector3<f64>, q_ned_frd: UnitQuaternion<f64>) {
        self.reference = PoseReference::hold(p_ned, q_ned_frd);
    }

    /// The envelope limit that bound a velocity command since the last call (the target
    /// asked for more than the envelope allows).
    pub fn take_velocity_limit(&mut self) -> Option<Limit> {
        self.velocity_limit.take()
    }

    /// The current shaped reference.
    pub fn reference(&self) -> &PoseReference {
        &self.reference
    }

    /// Advance by `dt_s` toward the target pose, with the given speed limit [m/s]
    /// (None: the configured one).
    pub fn update(
        &mut self,
        cfg: &SmootherConfig,
        target_p_ned: &Vector3<f64>,
        target_q_ned_frd: &UnitQuaternion<f64>,
        speed_limit_mps: Option<f64>,
        dt_s: f64,
    ) -> &PoseReference {
        let vmax = speed_limit_mps.unwrap_or(cfg.max_speed_mps);
        self.translate(cfg, target_p_ned, &Vector3::zeros(), vmax, dt_s);
        self.rotate(cfg, target_q_ned_frd, &Vector3::zeros(), dt_s);
        &self.reference
    }

    /// Translation toward a moving target (position and velocity): the same tracker with the
    /// target's velocity as feed-forward, so that the limits bound the motion *relative* to
    /// the target (speed of approach, change of that speed) and the reference joins a moving
    /// stream instead of lagging it. With a target at rest this is [`update`](Self::update)'s
    /// translation at the configured speed, bit for bit.
    pub fn translate_ff(
        &mut self,
        cfg: &SmootherConfig,
        target_p_ned: &Vector3<f64>,
        target_v_ned: &Vector3<f64>,
        dt_s: f64,
    ) {
        self.translate(cfg, target_p_ned, target_v_ned, cfg.max_speed_mps, dt_s);
    }

    /// Rotation toward a target attitude turning at `target_omega_frd` (target body frame),
    /// the limits bounding the rate of approach (as [`translate_ff`](Self::translate_ff)).
    pub fn rotate_ff(
        &mut self,
        cfg: &SmootherConfig,
        target_q_ned_frd: &UnitQuaternion<f64>,
        target_omega_frd: &Vector3<f64>,
        dt_s: f64,
    ) {
        self.rotate(cfg, target_q_ned_frd, target_omega_frd, dt_s);
    }

    fn translate(
        &mut self,
        cfg: &SmootherConfig,
        target_p_ned: &Vector3<f64>,
        target_v_ned: &Vector3<f64>,
        vmax: f64,
        dt_s: f64,
    ) {
        let r = &mut self.reference;
        let vmax = vmax.max(0.01);
        // Velocity command from the position error, limited, then acceleration toward it.
        let wn = cfg.omega_n_radps;
        let v_cmd = target_v_ned + clamp_norm((target_p_ned - r.p_ned) * (wn / 2.0), vmax);
        // The envelope bounds both whatever the mode's speed: the velocity command (a convex
        // set, so the reference approaching it stays inside) and the acceleration.
        let (v_cmd, limit) = cfg.envelope.clamp_velocity(&v_cmd);
        self.velocity_limit = self.velocity_limit.or(limit);
        let a = clamp_norm((v_cmd - r.v_ned) * (2.0 * wn), cfg.max_accel_mps2);
        let (a, _) = cfg.envelope.clamp_accel(&a);
        r.p_ned += r.v_ned * dt_s + a * (0.5 * dt_s * dt_s);
        r.v_ned += a * dt_s;
        r.a_ned = a;
    }

    fn rotate(
        &mut self,
        cfg: &SmootherConfig,
        target_q_ned_frd: &UnitQuaternion<f64>,
        target_omega_frd: &Vector3<f64>,
        dt_s: f64,
    ) {
        let r = &mut self.reference;
        // Rotation: geodesic rate command in the reference body frame, plus the target's own
        // rate seen from the reference frame.
        let q_err = r.q_ned_frd.inverse() * target_q_ned_frd;
        let e_frd = q_err.scaled_axis();
        let w_cmd = q_err.transform_vector(target_omega_frd)
            + clamp_norm(e_frd * cfg.att_gain_per_s, cfg.max_rate_radps);
        let (w_cmd, _) = cfg.envelope.clamp_rate(&w_cmd);
        let dw = clamp_norm(w_cmd - r.omega_frd, cfg.max_ang_accel_radps2 * dt_s);
        let w_new = r.omega_frd + dw;
        r.omega_dot_frd = dw / dt_s.max(1e-9);
        // Integrate with the mid-point rate so the quaternion and Ω_d stay consistent.
        let w_mid = (r.omega_frd + w_new) * 0.5;
        r.q_ned_frd *= UnitQuaternion::from_scaled_axis(w_mid * dt_s);
        r.omega_frd = w_new;
    }

    /// Overwrite the reference (offboard full-pose input is already shaped by the sender).
    pub fn set(&mut self, reference: PoseReference) {
        self.reference = reference;
    }

    /// Whether the reference has arrived at the target within the tolerances.
    pub fn arrived(&self, target_p_ned: &Vector3<f64>, tol_m: f64) -> bool {
        (self.reference.p_ned - target_p_ned).norm() < tol_m && self.reference.v_ned.norm() < 0.05
    }
}

/// Scale a vector down to at most `max` in norm.
pub fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max && n > 0.0 { v * (max / n) } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_becomes_a_limited_smooth_move() {
        let cfg = SmootherConfig::default();
        let mut s = Smoother::new(Vector3::zeros(), UnitQuaternion::identity());
        let target = Vector3::new(5.0, 0.0, 0.0);
        let dt = 0.004;
        let mut vmax: f64 = 0.0;
        let mut prev_v = 0.0;
        for _ in 0..5000 {
            let r = *s.update(&cfg, &target, &UnitQuaternion::identity(), None, dt);
            vmax = vmax.max(r.v_ned.norm());
            assert!((r.v_ned.x - prev_v).abs() <= cfg.max_accel_mps2 * dt + 1e-12);
            prev_v = r.v_ned.x;
        }
        assert!(vmax <= cfg.max_speed_mps + 1e-9);
        assert!(s.arrived(&target, 0.01), "{:?}", s.reference().p_ned);
    }

    #[test]
    fn attitude_follows_the_geodesic_with_consistent_rates() {
        let cfg = SmootherConfig::default();
        let mut s = Smoother::new(Vector3::zeros(), UnitQuaternion::identity());
        let target = UnitQuaternion::from_euler_angles(0.0, 85f64.to_radians(), 0.0);
        let dt = 0.004;
        for _ in 0..3000 {
            let before = s.reference().q_ned_frd;
            let r = *s.update(&cfg, &Vector3::zeros(), &target, None, dt);
            assert!(r.omega_frd.norm() <= cfg.max_rate_radps + 1e-9);
            // The rate reported is the one that moved the quaternion (to integration order).
            let moved = (before.inverse() * r.q_ned_frd).scaled_axis() / dt;
            assert!((moved - r.omega_frd).norm() < cfg.max_ang_accel_radps2 * dt);
            // Pure pitch: no roll or yaw rate appears.
            assert!(r.omega_frd.x.abs() < 1e-9 && r.omega_frd.z.abs() < 1e-9);
        }
        assert!(s.reference().q_ned_frd.angle_to(&target) < 1e-3);
    }
}
