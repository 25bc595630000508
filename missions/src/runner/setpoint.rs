//! Pose setpoints: AIRBALL_POSE_SETPOINT built from a mission reference, and the extrapolation
//! the autopilot applies to it (so the log can show what the vehicle was tracking).

use mavlink_ext::airball::{AIRBALL_POSE_SETPOINT_DATA, AirballPoseTypeMask, MavMessage};
use nalgebra::{UnitQuaternion, Vector3};

use super::clock::time_boot_ms;
use crate::Reference;

/// Longest extrapolation the autopilot applies to a pose setpoint [s] (its `runtime` module:
/// a stamp further off is used as it is).
pub const MAX_EXTRAPOLATION_S: f64 = 0.2;

/// A full pose setpoint in the autopilot's local NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSetpoint {
    /// Vehicle time the pose is for [µs].
    pub stamp_us: u64,
    /// Position [m], local NED.
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Acceleration [m/s²], NED.
    pub a_ned: Vector3<f64>,
    /// Attitude, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Body rate [rad/s], FRD.
    pub omega_frd: Vector3<f64>,
}

impl PoseSetpoint {
    /// The reference `r` (already in the local frame) as a setpoint for vehicle time `stamp_us`.
    pub fn from_reference(stamp_us: u64, r: &Reference) -> Self {
        Self {
            stamp_us,
            p_ned: r.p_ned,
            v_ned: r.v_ned,
            a_ned: r.a_ned,
            q_ned_frd: r.q_ned_frd,
            omega_frd: r.omega_frd,
        }
    }

    /// Hold a pose at rest.
    pub fn hold(stamp_us: u64, p_ned: Vector3<f64>, q_ned_frd: UnitQuaternion<f64>) -> Self {
        Self {
            stamp_us,
            p_ned,
            v_ned: Vector3::zeros(),
            a_ned: Vector3::zeros(),
            q_ned_frd,
            omega_frd: Vector3::zeros(),
        }
    }

    /// The AIRBALL_POSE_SETPOINT message (every field used: type mask 0).
    pub fn to_message(&self, target_system: u8, target_component: u8) -> MavMessage {
        let q = self.q_ned_frd;
        let f = |x: f64| x as f32;
        MavMessage::AIRBALL_POSE_SETPOINT(AIRBALL_POSE_SETPOINT_DATA {
            time_boot_ms: time_boot_ms(self.stamp_us),
            target_system,
            target_component,
            type_mask: AirballPoseTypeMask::empty(),
            x: f(self.p_ned.x),
            y: f(self.p_ned.y),
            z: f(self.p_ned.z),
            vx: f(self.v_ned.x),
            vy: f(self.v_ned.y),
            vz: f(self.v_ned.z),
            afx: f(self.a_ned.x),
            afy: f(self.a_ned.y),
            afz: f(self.a_ned.z),
            q: [f(q.w), f(q.i), f(q.j), f(q.k)],
            body_roll_rate: f(self.omega_frd.x),
            body_pitch_rate: f(self.omega_frd.y),
            body_yaw_rate: f(self.omega_frd.z),
        })
    }

    /// Position and attitude extrapolated to vehicle time `t_us` as the autopilot does it:
    /// `p + v dt + ½ a dt²` and `q ⊗ exp(Ω dt)` (body rate constant over the step), and not at
    /// all beyond [`MAX_EXTRAPOLATION_S`] (the stamp is then taken as wrong).
    pub fn extrapolate(&self, t_us: u64) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let dt = (t_us as f64 - self.stamp_us as f64) * 1e-6;
        let dt = if dt.abs() <= MAX_EXTRAPOLATION_S {
            dt
        } else {
            0.0
        };
        let p = self.p_ned + self.v_ned * dt + self.a_ned * (0.5 * dt * dt);
        let q = self.q_ned_frd * UnitQuaternion::from_scaled_axis(self.omega_frd * dt);
        (p, q)
    }
}

/// The setpoint the vehicle is tracking at a given time: the latest one sent at or before that
/// vehicle time, extrapolated (kept for the last few hundred sends).
#[derive(Debug, Clone, Default)]
pub struct SentSetpoints {
    /// (vehicle time when sent [µs], setpoint), oldest first.
    sent: std::collections::VecDeque<(u64, PoseSetpoint)>,
}

/// How many sent setpoints are kept (several seconds at 50 Hz).
const SENT_HISTORY: usize = 256;

impl SentSetpoints {
    /// Note a setpoint sent when the vehicle clock read `sent_at_us`.
    pub fn push(&mut self, sent_at_us: u64, sp: PoseSetpoint) {
        if self.sent.len() == SENT_HISTORY {
            self.sent.pop_front();
        }
        self.sent.push_back((sent_at_us, sp));
    }

    /// Forget everything (after landing is commanded, nothing is tracked any more).
    pub fn clear(&mut self) {
        self.sent.clear();
    }

    /// Position and attitude tracked at vehicle time `t_us`, `None` if nothing was sent by then.
    pub fn tracked_at(&self, t_us: u64) -> Option<(Vector3<f64>, UnitQuaternion<f64>)> {
        let n = self.sent.partition_point(|(at, _)| *at <= t_us);
        let (_, sp) = self.sent.get(n.checked_sub(1)?)?;
        Some(sp.extrapolate(t_us))
    }
}
