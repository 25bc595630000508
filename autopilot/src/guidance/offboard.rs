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
}

/// On entering offboard, hold where the vehicle is until a setpoint says otherwise.
pub fn enter(hold_p_ned: &mut Vector3<f64>, est: &Estimate) {
    *hold_p_ned = est.p_ned;
}

/// Combine the fresh inputs into targets. `hold_*` carry the last commanded pose for axes a
/// setpoint leaves free (and integrate velocity-only axes).
pub fn targets(
    now_us: u64,
    inputs: &OffboardInputs,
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
    if let (true, Some(p)) = (newest_is_pose, pose) {
        let r = p.value;
        *hold_p_ned = r.p_ned;
        *hold_q_ned_frd = r.q_ned_frd;
        return OffboardTargets {
            p_ned: r.p_ned,
            q_ned_frd: r.q_ned_frd,
            translation: Some((r.p_ned, r.v_ned, r.a_ned)),
            rotation: Some((r.q_ned_frd, r.omega_frd, r.omega_dot_frd)),
            translation_time_us: p.time_us,
            rotation_time_us: p.time_us,
            velocity_only: [false; 3],
        };
    }
    let mut translation = None;
    let translation_time_us = pos.map_or(0, |s| s.time_us);
    let mut velocity_only = [false; 3];
    if let Some(s) = pos {
        let t = s.value;
        let mut v_ff = Vector3::zeros();
        let mut a_ff = Vector3::zeros();
        let mut all_with_velocity = true;
        for i in 0..3 {
            match (t.p_ned[i], t.v_ned[i]) {
                (Some(p), v) => {
                    hold_p_ned[i] = p;
                    v_ff[i] = v.unwrap_or(0.0);
                    all_with_velocity &= v.is_some();
                }
                (None, Some(v)) => {
                    // Velocity-only axis: the position reference integrates it.
                    hold_p_ned[i] += v * dt_s;
                    v_ff[i] = v;
                }
                (None, None) => all_with_velocity = false,
            }
            a_ff[i] = t.a_ned[i].unwrap_or(0.0);
        }
        for (i, only) in velocity_only.iter_mut().enumerate() {
            *only = t.p_ned[i].is_none() && t.v_ned[i].is_some();
        }
        let any_velocity_only = velocity_only.iter().any(|&b| b);
        if all_with_velocity || any_velocity_only {
            translation = Some((*hold_p_ned, v_ff, a_ff));
        }
        if let Some(yaw) = t.yaw_rad {
            *hold_q_ned_frd = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        } else if let Some(rate) = t.yaw_rate_radps {
            *hold_q_ned_frd =
                UnitQuaternion::from_euler_angles(0.0, 0.0, rate * dt_s) * *hold_q_ned_frd;
        }
    }
    let mut rotation = None;
    let rotation_time_us = att.map_or(0, |s| s.time_us);
    if let Some(s) = att {
        match (s.value.q_ned_frd, s.value.omega_frd) {
            (Some(q), Some(w)) => {
                *hold_q_ned_frd = q;
                rotation = Some((q, w, Vector3::zeros()));
            }
            (Some(q), None) => *hold_q_ned_frd = q,
            (None, Some(w)) => {
                *hold_q_ned_frd *= UnitQuaternion::from_scaled_axis(w * dt_s);
                rotation = Some((*hold_q_ned_frd, w, Vector3::zeros()));
            }
            (None, None) => {}
        }
    }
    OffboardTargets {
        p_ned: *hold_p_ned,
        q_ned_frd: *hold_q_ned_frd,
        translation,
        rotation,
        translation_time_us,
        rotation_time_us,
        velocity_only,
    }
}
