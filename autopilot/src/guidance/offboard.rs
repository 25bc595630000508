//! Offboard setpoint combination (PX4 semantics, mavlink_compat §10, lifted to 6-DOF).
//!
//! Inputs are already validated by the link (no NaN, in range). A position target alone
//! flies level with its yaw; an attitude target fresh alongside it sets the attitude
//! independently (DESIGN §6); a full pose setpoint (AIRBALL_POSE_SETPOINT) wins over both.
//! Step-like targets (position without velocity, attitude without rates) are shaped by the
//! smoother; targets that carry their own derivatives are flown as given (the sender shaped
//! them, e.g. `airball fly`) unless they jump away from the reference, which
//! [`super::step_shaping`] then shapes as a step.

use nalgebra::{UnitQuaternion, Vector3};

use super::envelope::{Envelope, Limit};
use super::ff_estimate::{AttitudeEstimator, FfConfig, PositionEstimator};
use crate::types::{Estimate, PoseReference};

/// A setpoint with its receive time on the vehicle clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<T> {
    /// Vehicle time it was received [µs].
    pub time_us: u64,
    /// The setpoint.
    pub value: T,
}

/// SET_POSITION_TARGET_LOCAL_NED, decoded to NED; `None` = ignored by the type mask.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionTarget {
    /// Position per axis [m], NED.
    pub p_ned: [Option<f64>; 3],
    /// Velocity per axis [m/s], NED.
    pub v_ned: [Option<f64>; 3],
    /// Acceleration per axis [m/s²], NED.
    pub a_ned: [Option<f64>; 3],
    /// Heading [rad].
    pub yaw_rad: Option<f64>,
    /// Heading rate [rad/s].
    pub yaw_rate_radps: Option<f64>,
    /// The sender's stamp (`time_boot_ms`; None when 0), the time base of the
    /// feed-forward estimate ([`super::ff_estimate`]).
    pub stamp_ms: Option<u32>,
}

/// SET_ATTITUDE_TARGET, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeTarget {
    /// Attitude, FRD → NED.
    pub q_ned_frd: Option<UnitQuaternion<f64>>,
    /// Body rates [rad/s] (roll and pitch rates given; yaw alone does not count, as PX4).
    pub omega_frd: Option<Vector3<f64>>,
    /// Normalised 3-D thrust in FRD (`thrust_body`), or `[0, 0, −thrust]`.
    pub thrust_body: Option<Vector3<f64>>,
    /// The sender's stamp (`time_boot_ms`; None when 0).
    pub stamp_ms: Option<u32>,
}

/// The latest offboard inputs of each kind.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OffboardInputs {
    /// Latest position target.
    pub position: Option<Stamped<PositionTarget>>,
    /// Latest attitude target.
    pub attitude: Option<Stamped<AttitudeTarget>>,
    /// Latest full pose.
    pub pose: Option<Stamped<PoseReference>>,
    /// Freshness window [µs] (`COM_OF_LOSS_T`).
    pub timeout_us: u64,
}

impl OffboardInputs {
    /// Time of the newest input, for the commander's loss detection.
    pub fn last_us(&self) -> Option<u64> {
        [
            self.position.map(|s| s.time_us),
            self.attitude.map(|s| s.time_us),
            self.pose.map(|s| s.time_us),
        ]
        .into_iter()
        .flatten()
        .max()
    }

    fn fresh<T: Copy>(&self, now_us: u64, s: Option<Stamped<T>>) -> Option<Stamped<T>> {
        s.filter(|s| now_us.saturating_sub(s.time_us) <= self.timeout_us)
    }
}

/// What offboard asks of the reference this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffboardTargets {
    /// Target position for the smoother [m], NED.
    pub p_ned: Vector3<f64>,
    /// Target attitude for the smoother.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Translation to fly as given (p, v, a), overriding the smoother.
    pub translation: Option<(Vector3<f64>, Vector3<f64>, Vector3<f64>)>,
    /// Rotation to fly as given (q, Ω_d, Ω̇_d), overriding the smoother.
    pub rotation: Option<(UnitQuaternion<f64>, Vector3<f64>, Vector3<f64>)>,
    /// Receive time of the setpoint behind `translation` [µs] (0 without one).
    pub translation_time_us: u64,
    /// Axes whose position is integrated from a velocity-only setpoint.
    pub velocity_only: [bool; 3],
    /// Receive time of the setpoint behind `rotation` [µs] (0 without one).
    pub rotation_time_us: u64,
    /// Envelope limits that bound this tick's setpoint (velocity, acceleration, body rate).
    pub limits: [Option<Limit>; 3],
}

/// The feed-forward estimators of the plain streams and what they have seen.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FfEstimators {
    position: PositionEstimator,
    attitude: AttitudeEstimator,
    position_seen_us: Option<u64>,
    attitude_seen_us: Option<u64>,
}

impl FfEstimators {
    /// Forget both streams (entering offboard).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// On entering offboard, hold where the vehicle is until a setpoint says otherwise.
pub fn enter(hold_p_ned: &mut Vector3<f64>, est: &Estimate) {
    *hold_p_ned = est.p_ned;
}

/// Combine the fresh inputs into targets. `hold_*` carry the last commanded pose for axes a
/// setpoint leaves free (and integrate velocity-only axes). Velocities, accelerations and
/// rates beyond the envelope are flown at its limits (reported in `limits`); derivatives a
/// plain stream leaves out are estimated ([`super::ff_estimate`]) when `ff_cfg` enables it.
#[allow(clippy::too_many_arguments)]
pub fn targets(
    now_us: u64,
    inputs: &OffboardInputs,
    env: &Envelope,
    ff_cfg: &FfConfig,
    ff: &mut FfEstimators,
    hold_p_ned: &mut Vector3<f64>,
    hold_q_ned_frd: &mut UnitQuaternion<f64>,
    dt_s: f64,
) -> OffboardTargets {
    let pose = inputs.fresh(now_us, inputs.pose);
    let pos = inputs.fresh(now_us, inputs.position);
    let att = inputs.fresh(now_us, inputs.attitude);
    let newest_is_pose = match (pose, pos) {
        (Some(a), Some(b)) => a.time_us >= b.time_us,
        (Some(_), None) => true,
        _ => false,
    };
    let mut limits = [None; 3];
    if let (true, Some(p)) = (newest_is_pose, pose) {
        let r = p.value;
        let (v, lv) = env.clamp_velocity(&r.v_ned);
        let (a, la) = env.clamp_accel(&r.a_ned);
        let (w, lw) = env.clamp_rate(&r.omega_frd);
        *hold_p_ned = r.p_ned;
        *hold_q_ned_frd = r.q_ned_frd;
        return OffboardTargets {
            p_ned: r.p_ned,
            q_ned_frd: r.q_ned_frd,
            translation: Some((r.p_ned, v, a)),
            rotation: Some((r.q_ned_frd, w, r.omega_dot_frd)),
            translation_time_us: p.time_us,
            rotation_time_us: p.time_us,
            velocity_only: [false; 3],
            limits: [lv, la, lw],
        };
    }
    let mut translation = None;
    let mut translation_time_us = pos.map_or(0, |s| s.time_us);
    let mut velocity_only = [false; 3];
    if let Some(s) = pos {
        let t = s.value;
        // The velocity (feed-forward or velocity-only) and acceleration within the envelope.
        let given = |a: [Option<f64>; 3]| Vector3::from_fn(|i, _| a[i].unwrap_or(0.0));
        let (v_in, lv) = env.clamp_velocity(&given(t.v_ned));
        let (mut a_ff, la) = env.clamp_accel(&given(t.a_ned));
        limits[0] = lv;
        limits[1] = la;
        let mut v_ff = Vector3::zeros();
        let mut all_with_velocity = true;
        for i in 0..3 {
            match (t.p_ned[i], t.v_ned[i]) {
                (Some(p), v) => {
                    hold_p_ned[i] = p;
                    v_ff[i] = if v.is_some() { v_in[i] } else { 0.0 };
                    all_with_velocity &= v.is_some();
                }
                (None, Some(_)) => {
                    // Velocity-only axis: the position reference integrates it.
                    hold_p_ned[i] += v_in[i] * dt_s;
                    v_ff[i] = v_in[i];
                }
                (None, None) => all_with_velocity = false,
            }
        }
        for (i, only) in velocity_only.iter_mut().enumerate() {
            *only = t.p_ned[i].is_none() && t.v_ned[i].is_some();
        }
        let any_velocity_only = velocity_only.iter().any(|&b| b);
        // Axes with a position and nothing else: the stream's own derivatives, estimated.
        let plain = |i: usize| t.p_ned[i].is_some() && t.v_ned[i].is_none() && t.a_ned[i].is_none();
        let any_plain = (0..3).any(plain);
        let mut estimated = None;
        if ff_cfg.enabled && any_plain {
            let p_sample = Vector3::from_fn(|i, _| t.p_ned[i].unwrap_or(0.0));
            if ff.position_seen_us != Some(s.time_us) {
                ff.position_seen_us = Some(s.time_us);
                ff.position.push(ff_cfg, s.time_us, t.stamp_ms, p_sample);
            }
            estimated = ff.position.estimate(ff_cfg, now_us);
        } else {
            ff.position.reset();
            ff.position_seen_us = None;
        }
        if let Some((p_e, v_e, a_e)) = estimated {
            let (v_e, lv) = env.clamp_velocity(&v_e);
            let (a_e, la) = env.clamp_accel(&a_e);
            limits[0] = limits[0].or(lv);
            limits[1] = limits[1].or(la);
            let mut p_now = *hold_p_ned;
            for i in (0..3).filter(|&i| plain(i)) {
                p_now[i] = p_e[i];
                v_ff[i] = v_e[i];
                a_ff[i] = a_e[i];
            }
            // Carried to the present already: judged and flown at this tick's time.
            translation = Some((p_now, v_ff, a_ff));
            translation_time_us = now_us;
        } else if all_with_velocity || any_velocity_only {
            translation = Some((*hold_p_ned, v_ff, a_ff));
        }
        if let Some(yaw) = t.yaw_rad {
            *hold_q_ned_frd = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        } else if let Some(rate) = t.yaw_rate_radps {
            let (w, lw) = env.clamp_rate(&Vector3::new(0.0, 0.0, rate));
            limits[2] = lw;
            *hold_q_ned_frd =
                UnitQuaternion::from_euler_angles(0.0, 0.0, w.z * dt_s) * *hold_q_ned_frd;
        }
    } else {
        ff.position.reset();
        ff.position_seen_us = None;
    }
    let mut rotation = None;
    let mut rotation_time_us = att.map_or(0, |s| s.time_us);
    let mut plain_attitude = false;
    if let Some(s) = att {
        let clamp = |w: Vector3<f64>, limits: &mut [Option<Limit>; 3]| {
            let (w, l) = env.clamp_rate(&w);
            limits[2] = limits[2].or(l);
            w
        };
        match (s.value.q_ned_frd, s.value.omega_frd) {
            (Some(q), Some(w)) => {
                *hold_q_ned_frd = q;
                rotation = Some((q, clamp(w, &mut limits), Vector3::zeros()));
            }
            (Some(q), None) => {
                *hold_q_ned_frd = q;
                if ff_cfg.enabled {
                    plain_attitude = true;
                    if ff.attitude_seen_us != Some(s.time_us) {
                        ff.attitude_seen_us = Some(s.time_us);
                        ff.attitude.push(ff_cfg, s.time_us, s.value.stamp_ms, q);
                    }
                    if let Some((q_now, w, w_dot)) = ff.attitude.estimate(ff_cfg, now_us) {
                        rotation = Some((q_now, clamp(w, &mut limits), w_dot));
                        rotation_time_us = now_us;
                    }
                }
            }
            (None, Some(w)) => {
                let w = clamp(w, &mut limits);
                *hold_q_ned_frd *= UnitQuaternion::from_scaled_axis(w * dt_s);
                rotation = Some((*hold_q_ned_frd, w, Vector3::zeros()));
            }
            (None, None) => {}
        }
    }
    if !plain_attitude {
        ff.attitude.reset();
        ff.attitude_seen_us = None;
    }
    OffboardTargets {
        p_ned: *hold_p_ned,
        q_ned_frd: *hold_q_ned_frd,
        translation,
        rotation,
        translation_time_us,
        rotation_time_us,
        velocity_only,
        limits,
    }
}
