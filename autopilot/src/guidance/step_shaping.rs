//! Jumps in offboard setpoints that carry their own derivatives.
//!
//! A pose setpoint (or a position target with velocity) is flown as given: the sender shaped
//! it, and its velocity, acceleration and rates are the controller's feed-forward. A client
//! may also send such a setpoint far from where the vehicle is with every derivative zero,
//! once and then held, a step no trajectory could follow. Flown as given, that saturates
//! the rotors for seconds. PX4 runs every position setpoint through its trajectory generator
//! (`PX4:src/modules/flight_mode_manager/tasks/Utility/PositionSmoothing`, jerk-limited,
//! `MPC_XY_VEL_MAX`, `MPC_ACC_HOR`), so a step there is flown at the configured limits; here
//! a setpoint is a *jump* when it lies farther from the current reference than the reference
//! or the setpoint could have moved, at their own speeds, since the previous setpoint flown:
//!
//! ```text
//! |p_sp − p_ref| > max(|v_ref|, |v_sp|) · Δt + margin     Δt = max(dt, t_sp − t_prev)
//! |v_sp − v_ref| > max(|a_ref|, |a_sp|) · Δt + margin     (and likewise for q, Ω)
//! ```
//!
//! so a stream at any speed (the 50 Hz `airball fly` pose stream, the thesis manoeuvres,
//! 360° flips) stays as given, bit for bit, while a jump is handed to the [`Smoother`]: it
//! tracks the setpoint (extrapolated to now along its own velocity and rate, which it also
//! takes as feed-forward) within its speed, acceleration and rate limits, and hands back
//! when it has converged onto the setpoint, after which the stream is flown as given again.
//! Translation and rotation are judged separately (an attitude step does not shape the
//! position, and the other way round).

use nalgebra::{UnitQuaternion, Vector3};

use super::smoother::{Smoother, SmootherConfig};
use crate::types::PoseReference;

/// Jump detection and hand-back tolerances (Copy; SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepConfig {
    /// Position jump margin beyond the motion the speeds allow [m]. Default 0.1 m: raw steps
    /// of 0.5–1 m still fly as given without saturating, so this only hands the smoother
    /// what it shapes better, and it is far above a stream's per-message noise.
    pub jump_m: f64,
    /// Velocity jump margin [m/s]. Default 0.5 m/s.
    pub jump_mps: f64,
    /// Attitude jump margin [rad]. Default 5°.
    pub jump_rad: f64,
    /// Body-rate jump margin [rad/s]. Default 1 rad/s.
    pub jump_radps: f64,
    /// Hand back when the shaped position is this close to the setpoint [m]. Default 5 mm.
    pub handover_m: f64,
    /// ... and the velocity this close [m/s]. Default 0.02 m/s.
    pub handover_mps: f64,
    /// Hand back when the shaped attitude is this close [rad]. Default 0.2°.
    pub handover_rad: f64,
    /// ... and the rate this close [rad/s]. Default 0.02 rad/s.
    pub handover_radps: f64,
    /// Longest extrapolation of a held setpoint along its own derivatives [s] (as the link's
    /// latency bridge). Default 0.2 s.
    pub max_extrapolation_s: f64,
}

impl Default for StepConfig {
    fn default() -> Self {
        Self {
            jump_m: 0.1,
            jump_mps: 0.5,
            jump_rad: 5f64.to_radians(),
            jump_radps: 1.0,
            handover_m: 0.005,
            handover_mps: 0.02,
            handover_rad: 0.2f64.to_radians(),
            handover_radps: 0.02,
            max_extrapolation_s: 0.2,
        }
    }
}

/// One channel's memory: shaping a jump or not, and the setpoint last flown as given.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Channel {
    shaping: bool,
    last_time_us: Option<u64>,
}

impl Channel {
    /// The time the speeds had to move the reference to this setpoint [s].
    fn gap_s(&self, time_us: u64, dt_s: f64) -> f64 {
        let since = self
            .last_time_us
            .map_or(0.0, |t| time_us.saturating_sub(t) as f64 * 1e-6);
        since.max(dt_s)
    }

    /// Decide whether to fly the setpoint as given this tick (false: shape it).
    fn as_given(&mut self, time_us: u64, jumped: bool, converged: bool) -> bool {
        if self.shaping {
            self.shaping = !converged;
        } else {
            self.shaping = jumped;
        }
        if self.shaping {
            self.last_time_us = None;
        } else {
            self.last_time_us = Some(time_us);
        }
        !self.shaping
    }
}

/// Jump detection and shaping state for the two channels.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepShaper {
    translation: Channel,
    rotation: Channel,
}

/// A translation setpoint with derivatives: (p, v, a) [m, m/s, m/s²], NED, and its time [µs].
pub type TranslationSetpoint = ((Vector3<f64>, Vector3<f64>, Vector3<f64>), u64);
/// A rotation setpoint with derivatives: (q, Ω, Ω̇) [—, rad/s, rad/s²], FRD, and its time [µs].
pub type RotationSetpoint = ((UnitQuaternion<f64>, Vector3<f64>, Vector3<f64>), u64);

impl StepShaper {
    /// No memory (entering offboard: the first setpoint is judged against the reference).
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget both channels.
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// Whether translation is being shaped after a jump.
    pub fn shaping_translation(&self) -> bool {
        self.translation.shaping
    }

    /// Whether rotation is being shaped after a jump.
    pub fn shaping_rotation(&self) -> bool {
        self.rotation.shaping
    }

    /// Advance the translation of `smoother` by `dt_s`: toward `hold_p_ned` at rest when no
    /// setpoint carries derivatives (`sp` None), else the setpoint as given, or shaped when it
    /// jumped (see the module docs).
    #[allow(clippy::too_many_arguments)]
    pub fn translate(
        &mut self,
        cfg: &StepConfig,
        sm: &SmootherConfig,
        smoother: &mut Smoother,
        hold_p_ned: &Vector3<f64>,
        sp: Option<TranslationSetpoint>,
        now_us: u64,
        dt_s: f64,
    ) {
        let Some(((p, v, a), time_us)) = sp else {
            self.translation = Channel::default();
            smoother.translate_ff(sm, hold_p_ned, &Vector3::zeros(), dt_s);
            return;
        };
        let r = *smoother.reference();
        let ch = &mut self.translation;
        let gap = ch.gap_s(time_us, dt_s);
        let jumped = (p - r.p_ned).norm() > r.v_ned.norm().max(v.norm()) * gap + cfg.jump_m
            || (v - r.v_ned).norm() > r.a_ned.norm().max(a.norm()) * gap + cfg.jump_mps;
        let ahead = (now_us.saturating_sub(time_us) as f64 * 1e-6).min(cfg.max_extrapolation_s);
        let p_now = p + v * ahead;
        let converged =
            (p_now - r.p_ned).norm() < cfg.handover_m && (v - r.v_ned).norm() < cfg.handover_mps;
        if ch.as_given(time_us, jumped, converged) {
            let mut out = r;
            out.p_ned = p;
            out.v_ned = v;
            out.a_ned = a;
            smoother.set(out);
        } else {
            smoother.translate_ff(sm, &p_now, &v, dt_s);
        }
    }

    /// Advance the rotation of `smoother` by `dt_s`: toward `hold_q_ned_frd` at rest when no
    /// setpoint carries rates (`sp` None), else as given, or shaped when it jumped.
    #[allow(clippy::too_many_arguments)]
    pub fn rotate(
        &mut self,
        cfg: &StepConfig,
        sm: &SmootherConfig,
        smoother: &mut Smoother,
        hold_q_ned_frd: &UnitQuaternion<f64>,
        sp: Option<RotationSetpoint>,
        now_us: u64,
        dt_s: f64,
    ) {
        let Some(((q, w, w_dot), time_us)) = sp else {
            self.rotation = Channel::default();
            smoother.rotate_ff(sm, hold_q_ned_frd, &Vector3::zeros(), dt_s);
            return;
        };
        let r = *smoother.reference();
        let ch = &mut self.rotation;
        let gap = ch.gap_s(time_us, dt_s);
        // The setpoint's rate seen from the reference frame (the two frames differ by q_e).
        let q_e = r.q_ned_frd.inverse() * q;
        let w_in_ref = q_e.transform_vector(&w);
        let jumped = q.angle_to(&r.q_ned_frd)
            > r.omega_frd.norm().max(w.norm()) * gap + cfg.jump_rad
            || (w_in_ref - r.omega_frd).norm()
                > r.omega_dot_frd.norm().max(w_dot.norm()) * gap + cfg.jump_radps;
        let ahead = (now_us.saturating_sub(time_us) as f64 * 1e-6).min(cfg.max_extrapolation_s);
        let q_now = q * UnitQuaternion::from_scaled_axis(w * ahead);
        let converged = q_now.angle_to(&r.q_ned_frd) < cfg.handover_rad
            && (w_in_ref - r.omega_frd).norm() < cfg.handover_radps;
        if ch.as_given(time_us, jumped, converged) {
            let mut out = r;
            out.q_ned_frd = q;
            out.omega_frd = w;
            out.omega_dot_frd = w_dot;
            smoother.set(out);
        } else {
            smoother.rotate_ff(sm, &q_now, &w, dt_s);
        }
    }
}

/// Both channels of a reference, for tests and logs: the part of `r` a shaper flies as given.
pub fn split(r: &PoseReference, time_us: u64) -> (TranslationSetpoint, RotationSetpoint) {
    (
        ((r.p_ned, r.v_ned, r.a_ned), time_us),
        ((r.q_ned_frd, r.omega_frd, r.omega_dot_frd), time_us),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.004;

    fn run(
        shaper: &mut StepShaper,
        s: &mut Smoother,
        sp: &PoseReference,
        time_us: u64,
        now_us: u64,
    ) {
        let cfg = StepConfig::default();
        let sm = SmootherConfig::default();
        let (t, r) = split(sp, time_us);
        shaper.translate(&cfg, &sm, s, &sp.p_ned, Some(t), now_us, DT);
        shaper.rotate(&cfg, &sm, s, &sp.q_ned_frd, Some(r), now_us, DT);
    }

    #[test]
    fn a_smooth_stream_is_flown_as_given_bit_for_bit() {
        let mut s = Smoother::new(Vector3::zeros(), UnitQuaternion::identity());
        let mut shaper = StepShaper::new();
        // A 50 Hz stream moving at 3 m/s and turning at 2π rad/s, held between messages,
        // joined in motion (the reference was already on it).
        let w = Vector3::new(0.0, 0.0, std::f64::consts::TAU);
        let at = |t: f64| PoseReference {
            p_ned: Vector3::new(3.0 * t, 0.0, 0.0),
            v_ned: Vector3::new(3.0, 0.0, 0.0),
            a_ned: Vector3::zeros(),
            q_ned_frd: UnitQuaternion::from_scaled_axis(w * t),
            omega_frd: w,
            omega_dot_frd: Vector3::zeros(),
        };
        s.set(at(0.0));
        for k in 0..1000u64 {
            let now = k * 4000;
            let msg_t = (now / 20_000) * 20_000;
            let sp = at(msg_t as f64 * 1e-6);
            run(&mut shaper, &mut s, &sp, msg_t, now);
            assert_eq!(*s.reference(), sp, "tick {k}");
        }
    }

    #[test]
    fn a_held_jump_is_shaped_within_the_limits_then_flown_as_given() {
        let sm = SmootherConfig::default();
        let mut s = Smoother::new(Vector3::zeros(), UnitQuaternion::identity());
        let mut shaper = StepShaper::new();
        let sp = PoseReference::hold(
            Vector3::new(3.0, 0.0, -2.0),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        let mut prev = *s.reference();
        let mut handed_back_at = None;
        for k in 0..5000u64 {
            run(&mut shaper, &mut s, &sp, 0, k * 4000);
            let r = *s.reference();
            assert!(r.v_ned.norm() <= sm.max_speed_mps + 1e-9);
            assert!(r.omega_frd.norm() <= sm.max_rate_radps + 1e-9);
            // While shaped (the hand-back itself may step by the hand-over tolerance).
            if shaper.shaping_translation() {
                assert!((r.v_ned - prev.v_ned).norm() <= sm.max_accel_mps2 * DT + 1e-9);
            }
            if !shaper.shaping_translation() && !shaper.shaping_rotation() {
                handed_back_at.get_or_insert(k);
            }
            prev = r;
        }
        let k = handed_back_at.expect("handed back");
        assert!(k > 1000, "hand-back after {k} ticks");
        assert_eq!(*s.reference(), sp);
    }

    #[test]
    fn a_moving_stream_that_jumped_is_joined_and_then_flown_as_given() {
        let mut s = Smoother::new(Vector3::zeros(), UnitQuaternion::identity());
        let mut shaper = StepShaper::new();
        let mut joined = None;
        for k in 0..5000u64 {
            let now = k * 4000;
            let t = now as f64 * 1e-6;
            // 2 m away and moving at 0.5 m/s: the reference must catch up with it.
            let sp = PoseReference {
                p_ned: Vector3::new(2.0 + 0.5 * t, 0.0, 0.0),
                v_ned: Vector3::new(0.5, 0.0, 0.0),
                ..PoseReference::hold(Vector3::zeros(), UnitQuaternion::identity())
            };
            run(&mut shaper, &mut s, &sp, now, now);
            if k == 0 {
                assert!(shaper.shaping_translation());
            }
            if !shaper.shaping_translation() {
                joined.get_or_insert(k);
                assert_eq!(s.reference().p_ned, sp.p_ned);
            }
        }
        assert!(joined.is_some());
    }
}
