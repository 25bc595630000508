//! The sliding mode controller on SE(3) (DESIGN §4, control_literature §2.2).
//!
//! Translation (NED, e_p = p − p_d, e_v = v − v_d; plant m v̇ = R F_b + m g e3 + D):
//!
//! ```text
//! s_p = e_v + φ_p(e_p)                  φ(e) = ê min(λ|e|, √(2 a |e|), v_max)
//! F_w = m (a_d − g e3 + clamp(−Dφ_p e_v − K_p s_p − k_p sat(s_p/Φ_p), 2 a_p)) − d̂_F − D̂_drag(v)
//! F_b = R̂ᵀ F_w
//! ```
//!
//! Near the reference φ(e) = λ e, the thesis's linear surface. Far from it (a raw step sent
//! by a client, a large disturbance) the linear surface asked for an approach at λ|e| (12 m/s
//! at the 2 m error clamp, 24 rad/s at a half-turn attitude error) and then for a braking of
//! λ²|e|, several g: the rotors saturated, the allocator scaled the whole force down,
//! gravity compensation with it, and the vehicle left the reference. The square-root part
//! (see [`approach`]) asks for an approach the vehicle can stop from, and the feedback
//! acceleration is capped at what the rotors can add to gravity compensation.
//!
//! (NED: gravity is +g e3, so hover needs −m g e3; the literature's "+g e3" is for z up.)
//!
//! Rotation (see [`super::attitude`] for e_R, e_Ω, ė_R; plant J Ω̇ = M − Ω × JΩ − K_Ω Ω + D_M):
//!
//! ```text
//! s_R = e_Ω + φ_R(e_R)
//! M   = Ω×JΩ − J(Ω^ R_eᵀΩ_d − R_eᵀΩ̇_d) − J Dφ_R ė_R − J K_R s_R − J k_R sat(s_R/Φ_R)
//!       − d̂_M + K_Ω Ω
//! ```
//!
//! Both give ṡ = −K s − k sat(s/Φ) + (D − d̂)/m (or J⁻¹), the Slotine & Li reaching law with
//! the nominal model as the equivalent control. The disturbance estimates follow the adaptive
//! law d̂̇ = m k_i s_p (J k_i s_R), i.e. V = ½ m sᵀs + ½ (D − d̂)²/(m k_i) decreases; they
//! integrate only inside the boundary layer (conditional integration), are limited per axis,
//! frozen while the allocator saturates in the corresponding channel or the feedback
//! acceleration is capped, and bled by back-calculation toward the achieved wrench
//! (anti-windup).
//!
//! Failsafe modes: no valid attitude → zero wrench (the commander must not arm); no valid
//! position → attitude control plus gravity compensation with the held disturbance estimate.

use nalgebra::{UnitQuaternion, Vector3};

use super::attitude::{attitude_error, shortest_path_sign};
use super::config::SmcConfig;
use crate::allocation::{AllocationFeedback, saturation};
use crate::guidance::smoother::clamp_norm;
use crate::model::VehicleModel;
use crate::types::{Estimate, PoseReference, Wrench};

/// What the controller is doing this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ControlMode {
    /// No valid attitude (or non-finite estimate): zero wrench.
    #[default]
    Off,
    /// Attitude control with gravity compensation; no position feedback.
    AttitudeOnly,
    /// Full pose control.
    Pose,
}

/// Controller internals for AIRBALL_CONTROLLER_STATUS and logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcStatus {
    /// Mode this tick.
    pub mode: ControlMode,
    /// Translational sliding surface s_p [m/s], NED.
    pub s_pos_ned: Vector3<f64>,
    /// Rotational sliding surface s_R [rad/s], FRD.
    pub s_att_frd: Vector3<f64>,
    /// Position error p − p_d [m], NED (before the clamp).
    pub pos_error_ned: Vector3<f64>,
    /// Velocity error v − v_d [m/s], NED.
    pub vel_error_ned: Vector3<f64>,
    /// Attitude error vector e_R, FRD (|e_R| = 2 sin(θ/2)).
    pub att_error_frd: Vector3<f64>,
    /// Attitude error angle θ [rad].
    pub att_error_rad: f64,
    /// Rate error e_Ω [rad/s], FRD.
    pub rate_error_frd: Vector3<f64>,
    /// Commanded wrench, FRD.
    pub wrench_cmd: Wrench,
    /// Force disturbance estimate d̂_F [N], NED.
    pub force_dist_ned: Vector3<f64>,
    /// Torque disturbance estimate d̂_M [N·m], FRD.
    pub torque_dist_frd: Vector3<f64>,
    /// The integrators did not integrate this tick (saturation, invalid dt or mode).
    pub integrators_frozen: bool,
}

impl SmcStatus {
    /// The status of a controller that is not running (disarmed, no estimate).
    pub fn off() -> Self {
        Self {
            mode: ControlMode::Off,
            s_pos_ned: Vector3::zeros(),
            s_att_frd: Vector3::zeros(),
            pos_error_ned: Vector3::zeros(),
            vel_error_ned: Vector3::zeros(),
            att_error_frd: Vector3::zeros(),
            att_error_rad: 0.0,
            rate_error_frd: Vector3::zeros(),
            wrench_cmd: Wrench::zero(),
            force_dist_ned: Vector3::zeros(),
            torque_dist_frd: Vector3::zeros(),
            integrators_frozen: true,
        }
    }
}

/// Controller state (separate from the configuration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcState {
    /// Force disturbance estimate d̂_F [N], NED.
    pub force_dist_ned: Vector3<f64>,
    /// Torque disturbance estimate d̂_M [N·m], FRD.
    pub torque_dist_frd: Vector3<f64>,
    /// Shortest-path sign memory (0 = not yet chosen).
    pub quat_sign: f64,
    /// Last finite reference (used when a non-finite one arrives).
    pub last_reference: Option<PoseReference>,
    /// Allocation feedback of the previous tick, consumed by the next update.
    pub feedback: Option<AllocationFeedback>,
}

impl SmcState {
    /// Zero estimates, no memory.
    pub fn new() -> Self {
        Self {
            force_dist_ned: Vector3::zeros(),
            torque_dist_frd: Vector3::zeros(),
            quat_sign: 0.0,
            last_reference: None,
            feedback: None,
        }
    }
}

impl Default for SmcState {
    fn default() -> Self {
        Self::new()
    }
}

/// The sliding mode pose controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcController {
    cfg: SmcConfig,
    model: VehicleModel,
    state: SmcState,
}

/// Component-wise boundary-layer saturation sat(x/Φ) ∈ [−1, 1].
fn sat(x: &Vector3<f64>, phi: f64) -> Vector3<f64> {
    let inv = if phi > 0.0 { 1.0 / phi } else { f64::INFINITY };
    x.map(|v| {
        let r = v * inv;
        if r.is_nan() { 0.0 } else { r.clamp(-1.0, 1.0) }
    })
}

/// The components of `s` inside the boundary layer |s_k| ≤ Φ (others zero).
fn in_layer(s: &Vector3<f64>, phi: f64) -> Vector3<f64> {
    s.map(|v| if v.abs() <= phi { v } else { 0.0 })
}

/// The approach term of a sliding surface, s = ė + φ(e), and its rate Dφ·ė.
///
/// φ(e) = g(|e|) ê with g(n) = min(λ n, √(2 a n), v_max): the linear surface of the thesis
/// near zero (so small errors are controlled exactly as before), then the speed from which
/// the braking acceleration `a` stops at the reference (the square-root controller of PX4's
/// attitude and position loops, `PX4:src/lib/mathlib/math/Functions.hpp` and
/// Lupashin et al. 2010's time-optimal stopping law), at most `v_max`. On the surface the
/// error then closes at most at `v_max` and decelerates at most at `a`, which the vehicle
/// can fly; the linear surface alone asked for λ times any error. The rate term is the
/// exact derivative along e (g' = λ, a/g or 0) and g/n across it.
fn approach(
    e: &Vector3<f64>,
    e_dot: &Vector3<f64>,
    lambda: f64,
    brake: f64,
    v_max: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let n = e.norm();
    let linear = n * lambda;
    let root = (2.0 * brake.max(0.0) * n).sqrt();
    if !(linear > root || linear > v_max) {
        return (e * lambda, e_dot * lambda);
    }
    let u = e / n;
    let (g, dg) = if root <= v_max && root > 0.0 {
        (root, brake / root)
    } else {
        (v_max, 0.0)
    };
    let along = u.dot(e_dot);
    (u * g, u * (along * dg) + (e_dot - u * along) * (g / n))
}

fn finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn finite_q(q: &UnitQuaternion<f64>) -> bool {
    q.coords.iter().all(|x| x.is_finite())
}

fn reference_is_finite(r: &PoseReference) -> bool {
    finite3(&r.p_ned)
        && finite3(&r.v_ned)
        && finite3(&r.a_ned)
        && finite_q(&r.q_ned_frd)
        && finite3(&r.omega_frd)
        && finite3(&r.omega_dot_frd)
}

fn estimate_is_finite(e: &Estimate) -> bool {
    finite3(&e.p_ned) && finite3(&e.v_ned) && finite_q(&e.q_ned_frd) && finite3(&e.omega_frd)
}

/// Move `x` by `step` per component only where that brings the component toward zero (never
/// across it): back-calculation that can bleed an estimate but never wind it up.
fn bleed_toward_zero(x: &mut Vector3<f64>, step: &Vector3<f64>) {
    for k in 0..3 {
        let s = step[k];
        if s * x[k] < 0.0 {
            let mag = s.abs().min(x[k].abs());
            x[k] -= x[k].signum() * mag;
        }
    }
}

impl SmcController {
    /// A controller for `model` with gains `cfg` and zero state.
    pub fn new(cfg: SmcConfig, model: VehicleModel) -> Self {
        Self {
            cfg,
            model,
            state: SmcState::new(),
        }
    }

    /// The gains.
    pub fn config(&self) -> &SmcConfig {
        &self.cfg
    }

    /// Replace the gains (state kept; estimates re-clamped to the new limits).
    pub fn set_config(&mut self, cfg: SmcConfig) {
        self.cfg = cfg;
        let fi = cfg.pos_i_max_n.max(0.0);
        let mi = cfg.att_i_max_nm.max(0.0);
        self.state.force_dist_ned = self.state.force_dist_ned.map(|v| v.clamp(-fi, fi));
        self.state.torque_dist_frd = self.state.torque_dist_frd.map(|v| v.clamp(-mi, mi));
    }

    /// The nominal model.
    pub fn model(&self) -> &VehicleModel {
        &self.model
    }

    /// The state (disturbance estimates, sign memory).
    pub fn state(&self) -> &SmcState {
        &self.state
    }

    /// Forget all state (on arming, mode change to a new reference source, ...).
    pub fn reset(&mut self) {
        self.state = SmcState::new();
    }

    /// Report what the allocator achieved for the last commanded wrench (anti-windup input
    /// for the next [`update`](Self::update)).
    pub fn note_allocation(&mut self, feedback: &AllocationFeedback) {
        self.state.feedback = Some(*feedback);
    }

    /// One control tick: the body wrench for `reference` given the estimate `est`, with `dt_s`
    /// the time since the previous tick (integrators skip ticks with dt ∉ (0, 0.1] s).
    pub fn update(
        &mut self,
        reference: &PoseReference,
        est: &Estimate,
        dt_s: f64,
    ) -> (Wrench, SmcStatus) {
        let feedback = self.state.feedback.take();
        if !est.attitude_valid || !estimate_is_finite(est) {
            self.state.quat_sign = 0.0;
            return (Wrench::zero(), SmcStatus::off());
        }
        let reference = if reference_is_finite(reference) {
            self.state.last_reference = Some(*reference);
            *reference
        } else {
            // Hold the last good reference, or the current pose if none.
            self.state
                .last_reference
                .unwrap_or_else(|| PoseReference::hold(est.p_ned, est.q_ned_frd))
        };
        let c = &self.cfg;
        let m = self.model.mass_kg;
        let j = self.model.inertia_kg_m2;
        let e3 = Vector3::z();
        let mode = if est.position_valid {
            ControlMode::Pose
        } else {
            ControlMode::AttitudeOnly
        };

        // --- translation (NED) ---
        let pos_error = est.p_ned - reference.p_ned;
        let vel_error = est.v_ned - reference.v_ned;
        let mut f_w = (-m * self.model.gravity_m_s2) * e3
            - self.state.force_dist_ned
            - self.model.drag_force(&est.v_ned) * c.drag_ff;
        let mut s_p = Vector3::zeros();
        let mut accel_capped = false;
        if mode == ControlMode::Pose {
            let n = pos_error.norm();
            let e_p = if n > c.pos_err_max_m {
                pos_error * (c.pos_err_max_m / n)
            } else {
                pos_error
            };
            let (approach, approach_dot) = approach(
                &e_p,
                &vel_error,
                c.pos_lambda,
                c.pos_acc_max_mps2,
                c.pos_vel_max_mps,
            );
            s_p = vel_error + approach;
            let feedback_acc = -approach_dot - s_p * c.pos_k - sat(&s_p, c.pos_phi) * c.pos_ksw;
            // Ask for no more than the rotors can give: a raw error far away otherwise asks
            // for several g, the allocator scales the whole force (gravity compensation
            // with it) and the vehicle falls or climbs off the reference.
            let cap = 2.0 * c.pos_acc_max_mps2;
            accel_capped = feedback_acc.norm() > cap;
            let acc = reference.a_ned + clamp_norm(feedback_acc, cap);
            f_w += acc * m;
        }
        let force_frd = est.q_ned_frd.inverse_transform_vector(&f_w);

        // --- rotation (FRD) ---
        let q_e_w = (reference.q_ned_frd.inverse() * est.q_ned_frd).w;
        let sign = shortest_path_sign(q_e_w, self.state.quat_sign, c.quat_hysteresis);
        self.state.quat_sign = sign;
        let a = attitude_error(
            &est.q_ned_frd,
            &reference.q_ned_frd,
            &est.omega_frd,
            &reference.omega_frd,
            &reference.omega_dot_frd,
            sign,
        );
        let omega = est.omega_frd;
        let (approach_r, approach_r_dot) = approach(
            &a.e_r_frd,
            &a.e_r_dot_frd,
            c.att_lambda,
            c.att_acc_max_radps2,
            c.att_rate_max_radps,
        );
        let s_r = a.e_omega_frd + approach_r;
        let ang_acc = -(omega.cross(&a.omega_d_frd) - a.omega_dot_d_frd)
            - approach_r_dot
            - s_r * c.att_k
            - sat(&s_r, c.att_phi) * c.att_ksw;
        let torque_frd = omega.cross(&(j * omega)) + j * ang_acc - self.state.torque_dist_frd
            + omega * (self.model.angular_damping_nms * c.drag_ff);

        let wrench = Wrench {
            force_frd,
            torque_frd,
        };

        // --- disturbance estimates with anti-windup ---
        let dt_ok = dt_s.is_finite() && dt_s > 0.0 && dt_s <= 0.1;
        let sat_flags = feedback.map_or(0, |f| f.saturation);
        let force_limited = sat_flags
            & (saturation::FORCE_REDUCED | saturation::TORQUE_REDUCED | saturation::THRUST_MAX)
            != 0;
        let torque_limited = sat_flags & saturation::TORQUE_REDUCED != 0;
        let pos_frozen = !dt_ok || mode != ControlMode::Pose || force_limited || accel_capped;
        let att_frozen = !dt_ok || torque_limited;
        // Integrate only the components inside the boundary layer: during large transients
        // (reaching phase) s is far from zero for reasons the disturbance is not responsible
        // for, and integrating then only winds the estimate up.
        if !pos_frozen {
            let fi = c.pos_i_max_n.max(0.0);
            let ds = in_layer(&s_p, c.pos_phi) * (m * c.pos_ki * dt_s);
            self.state.force_dist_ned = (self.state.force_dist_ned + ds).map(|v| v.clamp(-fi, fi));
        }
        if !att_frozen {
            let mi = c.att_i_max_nm.max(0.0);
            let ds = j * in_layer(&s_r, c.att_phi) * (c.att_ki * dt_s);
            self.state.torque_dist_frd =
                (self.state.torque_dist_frd + ds).map(|v| v.clamp(-mi, mi));
        }
        if let Some(fb) = feedback
            && dt_ok
            && c.aw_tau_s > 0.0
        {
            let k = (dt_s / c.aw_tau_s).min(1.0);
            // Unachieved demand (commanded − achieved): the command contains −d̂, so moving d̂
            // along the excess reduces the demand; only ever toward zero.
            let df_ned = est
                .q_ned_frd
                .transform_vector(&(fb.commanded.force_frd - fb.achieved.force_frd));
            let dm_frd = fb.commanded.torque_frd - fb.achieved.torque_frd;
            bleed_toward_zero(&mut self.state.force_dist_ned, &(df_ned * k));
            bleed_toward_zero(&mut self.state.torque_dist_frd, &(dm_frd * k));
        }

        let status = SmcStatus {
            mode,
            s_pos_ned: s_p,
            s_att_frd: s_r,
            pos_error_ned: if mode == ControlMode::Pose {
                pos_error
            } else {
                Vector3::zeros()
            },
            vel_error_ned: if mode == ControlMode::Pose {
                vel_error
            } else {
                Vector3::zeros()
            },
            att_error_frd: a.e_r_frd,
            att_error_rad: a.angle_rad,
            rate_error_frd: a.e_omega_frd,
            wrench_cmd: wrench,
            force_dist_ned: self.state.force_dist_ned,
            torque_dist_frd: self.state.torque_dist_frd,
            integrators_frozen: pos_frozen || att_frozen,
        };
        (wrench, status)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est_at(q: UnitQuaternion<f64>) -> Estimate {
        Estimate {
            q_ned_frd: q,
            attitude_valid: true,
            position_valid: true,
            ..Estimate::initial()
        }
    }

    #[test]
    fn hover_wrench_at_rest_is_weight_up() {
        let mut c = SmcController::new(SmcConfig::default(), VehicleModel::default());
        let e = est_at(UnitQuaternion::identity());
        let (w, s) = c.update(&PoseReference::hold(e.p_ned, e.q_ned_frd), &e, 0.004);
        assert_eq!(s.mode, ControlMode::Pose);
        assert!((w.force_frd - Vector3::new(0.0, 0.0, -4.98 * 9.80665)).norm() < 1e-9);
        assert!(w.torque_frd.norm() < 1e-12);
    }

    #[test]
    fn invalid_attitude_gives_zero_wrench_and_nan_reference_is_ignored() {
        let mut c = SmcController::new(SmcConfig::default(), VehicleModel::default());
        let (w, s) = c.update(
            &PoseReference::hold(Vector3::zeros(), UnitQuaternion::identity()),
            &Estimate::initial(),
            0.004,
        );
        assert_eq!(s.mode, ControlMode::Off);
        assert_eq!(w, Wrench::zero());
        let e = est_at(UnitQuaternion::identity());
        let mut bad = PoseReference::hold(Vector3::new(f64::NAN, 0.0, 0.0), e.q_ned_frd);
        bad.omega_frd.x = f64::INFINITY;
        let (w, _) = c.update(&bad, &e, 0.004);
        assert!(
            w.force_frd
                .iter()
                .chain(w.torque_frd.iter())
                .all(|v| v.is_finite())
        );
        let mut nan_est = e;
        nan_est.omega_frd.y = f64::NAN;
        assert_eq!(c.update(&bad, &nan_est, 0.004).0, Wrench::zero());
    }

    #[test]
    fn no_position_means_gravity_compensation_only() {
        let mut c = SmcController::new(SmcConfig::default(), VehicleModel::default());
        let mut e = est_at(UnitQuaternion::identity());
        e.position_valid = false;
        e.p_ned = Vector3::new(3.0, 0.0, 0.0);
        let (w, s) = c.update(
            &PoseReference::hold(Vector3::zeros(), e.q_ned_frd),
            &e,
            0.004,
        );
        assert_eq!(s.mode, ControlMode::AttitudeOnly);
        assert!((w.force_frd.z + c.model().weight_n()).abs() < 1e-9);
        assert!(w.force_frd.xy().norm() < 1e-12);
    }

    #[test]
    fn no_integration_outside_the_boundary_layer() {
        let mut c = SmcController::new(SmcConfig::default(), VehicleModel::default());
        let mut e = est_at(UnitQuaternion::identity());
        e.p_ned = Vector3::new(0.5, 0.0, 0.0);
        let r = PoseReference::hold(Vector3::zeros(), e.q_ned_frd);
        for _ in 0..50 {
            c.update(&r, &e, 0.004);
        }
        assert_eq!(c.state().force_dist_ned, Vector3::zeros());
    }

    #[test]
    fn integrator_freezes_on_saturation_and_bleeds_by_back_calculation() {
        let mut c = SmcController::new(SmcConfig::default(), VehicleModel::default());
        let mut e = est_at(UnitQuaternion::identity());
        // Inside the boundary layer (s = λ e = 0.25 m/s < Φ), so the estimate integrates.
        e.p_ned = Vector3::new(0.05, 0.0, 0.0);
        let r = PoseReference::hold(Vector3::zeros(), e.q_ned_frd);
        for _ in 0..50 {
            c.update(&r, &e, 0.004);
        }
        let before = c.state().force_dist_ned;
        assert!(before.x > 0.01, "{before}");
        let (w, _) = c.update(&r, &e, 0.004);
        let after_free = c.state().force_dist_ned;
        assert!(after_free.x > before.x);
        // Saturated: the allocator achieved less force along −x than asked.
        let mut achieved = w;
        achieved.force_frd.x *= 0.5;
        c.note_allocation(&AllocationFeedback {
            commanded: w,
            achieved,
            saturation: saturation::FORCE_REDUCED,
        });
        c.update(&r, &e, 0.004);
        let after_sat = c.state().force_dist_ned;
        assert!(after_sat.x < after_free.x, "{after_sat} vs {after_free}");
        assert!(after_sat.x >= 0.0);
    }

    #[test]
    fn approach_is_linear_near_zero_and_limited_far_away_with_its_exact_rate() {
        let (lam, a, vmax) = (6.0, 5.0, 2.0);
        let e = Vector3::new(0.01, -0.02, 0.005);
        let ed = Vector3::new(0.3, 0.1, -0.2);
        assert_eq!(approach(&e, &ed, lam, a, vmax), (e * lam, ed * lam));
        // Root part (|e| = 0.3 m: λ|e| = 1.8 > √(2·5·0.3) = 1.73 < v_max) and the limited part.
        for e in [Vector3::new(0.3, 0.0, 0.0), Vector3::new(1.0, -2.0, 0.5)] {
            let (g, gd) = approach(&e, &ed, lam, a, vmax);
            let n = e.norm();
            let expect = (lam * n).min((2.0 * a * n).sqrt()).min(vmax);
            assert!((g.norm() - expect).abs() < 1e-12);
            assert!(g.norm() < lam * n);
            let h = 1e-7;
            let (g1, _) = approach(&(e + ed * h), &ed, lam, a, vmax);
            assert!(((g1 - g) / h - gd).norm() < 1e-5, "{gd}");
        }
    }

    #[test]
    fn a_far_raw_error_asks_for_a_bounded_force() {
        let cfg = SmcConfig::default();
        let mut c = SmcController::new(cfg, VehicleModel::default());
        let m = c.model().mass_kg;
        for p in [Vector3::new(3.0, 0.0, 0.0), Vector3::new(-6.0, 0.0, 8.0)] {
            let mut e = est_at(UnitQuaternion::identity());
            e.p_ned = p;
            let r = PoseReference::hold(Vector3::zeros(), e.q_ned_frd);
            let (w, s) = c.update(&r, &e, 0.004);
            let weight = Vector3::new(0.0, 0.0, -c.model().weight_n());
            let extra = (w.force_frd - weight).norm() / m;
            assert!(extra <= 2.0 * cfg.pos_acc_max_mps2 + 1e-9, "{extra} m/s²");
            // The surface asks for the limited approach speed, not λ·|e|.
            assert!((s.s_pos_ned.norm() - cfg.pos_vel_max_mps).abs() < 1e-9);
            assert!(s.integrators_frozen);
        }
    }
}
