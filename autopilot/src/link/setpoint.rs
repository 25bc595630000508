//! Offboard setpoints: MAVLink setpoint messages converted to typed, validated setpoints with
//! PX4's semantics (mavlink_compat.md §10.2, §10.3; `PX4:src/modules/mavlink/mavlink_receiver.cpp`
//! `handle_message_set_position_target_local_ned`, `handle_message_set_attitude_target`).
//!
//! - SET_POSITION_TARGET_LOCAL_NED: `MAV_FRAME_LOCAL_NED` per axis (ignored axes are `None`);
//!   `MAV_FRAME_BODY_NED` rotates velocity by the heading only and acceleration by the full
//!   attitude, and never carries a position; every other frame (LOCAL_OFFSET_NED 7,
//!   BODY_OFFSET_NED 9, BODY_FRD 12, …) is refused, as PX4 refuses it. FORCE with a used
//!   acceleration is refused; the PX4-private bits 12-15 are ignored. A setpoint must carry
//!   position, velocity or acceleration.
//! - SET_ATTITUDE_TARGET: attitude unless ATTITUDE_IGNORE; body rates per axis (PX4 counts a
//!   rate setpoint only with roll and pitch rate, [`AttitudeSetpoint::has_body_rates`]); thrust
//!   from `thrust_body` with THRUST_BODY_SET, else `[0, 0, −thrust]` unless THROTTLE_IGNORE.
//! - AIRBALL_POSE_SETPOINT: a full pose in local NED.
//!
//! Beyond PX4, every used field must be finite and within [`SetpointLimits`], and quaternions
//! must be unit within a tolerance; refusals are counted per [`Refusal`] reason and never reach
//! the vehicle.

use mavlink_ext::airball::{AIRBALL_POSE_SETPOINT_DATA, SET_ATTITUDE_TARGET_DATA};
use nalgebra::{Quaternion, Rotation3, UnitQuaternion, Vector3};

use super::wire::{Reader, RxFrame};
use crate::types::Estimate;

/// Per-axis values; `None` = the axis is not set.
pub type Axes = [Option<f64>; 3];

/// Frame a trajectory setpoint arrived in (it is always delivered converted to local NED).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointFrame {
    /// MAV_FRAME_LOCAL_NED.
    LocalNed,
    /// MAV_FRAME_BODY_NED (converted with the attitude at receive time).
    BodyNed,
}

/// A position/velocity/acceleration setpoint in local NED (SET_POSITION_TARGET_LOCAL_NED).
/// Combination semantics are PX4's: position + velocity makes velocity a feed-forward, and so on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectorySetpoint {
    /// Position [m], NED.
    pub position_ned: Axes,
    /// Velocity [m/s], NED.
    pub velocity_ned: Axes,
    /// Acceleration [m/s²], NED.
    pub accel_ned: Axes,
    /// Heading [rad].
    pub yaw_rad: Option<f64>,
    /// Heading rate [rad/s].
    pub yaw_rate_rad_s: Option<f64>,
    /// Frame the message used.
    pub frame: SetpointFrame,
    /// The sender's `time_boot_ms` (None when 0): the time base guidance estimates missing
    /// derivatives on (`guidance::ff_estimate`).
    pub time_boot_ms: Option<u32>,
}

/// An attitude/rate/thrust setpoint (SET_ATTITUDE_TARGET). For Air-Ball, an attitude received
/// alongside trajectory setpoints sets the attitude independently of the translation
/// (DESIGN §6); the vehicle loop combines the two.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSetpoint {
    /// Attitude, FRD → NED.
    pub q_ned_frd: Option<UnitQuaternion<f64>>,
    /// Body rates [rad/s], FRD (roll, pitch, yaw), per axis.
    pub body_rate_frd: Axes,
    /// Normalised thrust vector in [−1, 1]³, FRD.
    pub thrust_frd: Option<Vector3<f64>>,
    /// The sender's `time_boot_ms` (None when 0).
    pub time_boot_ms: Option<u32>,
}

impl AttitudeSetpoint {
    /// PX4 counts a body-rate setpoint only when roll and pitch rates are both set.
    pub fn has_body_rates(&self) -> bool {
        self.body_rate_frd[0].is_some() && self.body_rate_frd[1].is_some()
    }
}

/// A full 6-DOF pose setpoint (AIRBALL_POSE_SETPOINT).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSetpoint {
    /// Position [m], NED.
    pub position_ned: Option<Vector3<f64>>,
    /// Velocity [m/s], NED.
    pub velocity_ned: Option<Vector3<f64>>,
    /// Acceleration [m/s²], NED.
    pub accel_ned: Option<Vector3<f64>>,
    /// Attitude, FRD → NED.
    pub q_ned_frd: Option<UnitQuaternion<f64>>,
    /// Body rate [rad/s], FRD.
    pub omega_frd: Option<Vector3<f64>>,
    /// Vehicle time the reference is for [ms] (`time_boot_ms`; 0 = unstamped, fly as now).
    pub time_boot_ms: Option<u32>,
}

/// A validated offboard setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OffboardSetpoint {
    /// From SET_POSITION_TARGET_LOCAL_NED.
    Trajectory(TrajectorySetpoint),
    /// From SET_ATTITUDE_TARGET.
    Attitude(AttitudeSetpoint),
    /// From AIRBALL_POSE_SETPOINT.
    Pose(PoseSetpoint),
}

/// Why a setpoint was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// A used field is NaN or infinite.
    NonFinite,
    /// |position| component above the limit.
    PositionRange,
    /// |velocity| component above the limit.
    VelocityRange,
    /// |acceleration| component above the limit.
    AccelRange,
    /// |rate| above the limit.
    RateRange,
    /// Thrust outside [−1, 1].
    ThrustRange,
    /// Quaternion far from unit norm.
    BadQuaternion,
    /// Coordinate frame PX4 does not accept.
    UnsupportedFrame,
    /// FORCE bit with a used acceleration.
    ForceUnsupported,
    /// Nothing usable in the message.
    Empty,
    /// BODY_NED needs the attitude, and the estimate has none.
    NoAttitude,
}

impl Refusal {
    /// Number of reasons.
    pub const COUNT: usize = 11;

    /// Dense index for counters.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Operator text.
    pub fn text(self) -> &'static str {
        match self {
            Self::NonFinite => "setpoint refused: NaN/inf field",
            Self::PositionRange => "setpoint refused: position out of range",
            Self::VelocityRange => "setpoint refused: velocity out of range",
            Self::AccelRange => "setpoint refused: acceleration out of range",
            Self::RateRange => "setpoint refused: rate out of range",
            Self::ThrustRange => "setpoint refused: thrust out of range",
            Self::BadQuaternion => "setpoint refused: quaternion not unit",
            Self::UnsupportedFrame => "setpoint refused: coordinate frame unsupported",
            Self::ForceUnsupported => "setpoint refused: force not supported",
            Self::Empty => "setpoint refused: no position, velocity or acceleration",
            Self::NoAttitude => "setpoint refused: BODY_NED needs an attitude estimate",
        }
    }
}

/// Plausibility limits for setpoints (Copy; SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointLimits {
    /// Largest |position| component [m] (1e4: a lab vehicle never flies 10 km away).
    pub max_position_m: f64,
    /// Largest |velocity| component [m/s] (50).
    pub max_velocity_m_s: f64,
    /// Largest |acceleration| component [m/s²] (100, about 10 g).
    pub max_accel_m_s2: f64,
    /// Largest |rate| [rad/s] (50; a 360° flip in 1 s needs 6.3).
    pub max_rate_rad_s: f64,
    /// Largest | |q| − 1 | accepted before renormalising (0.02; float32 Euler→q is ~1e-7).
    pub quat_norm_tol: f64,
}

impl Default for SetpointLimits {
    fn default() -> Self {
        Self {
            max_position_m: 1e4,
            max_velocity_m_s: 50.0,
            max_accel_m_s2: 100.0,
            max_rate_rad_s: 50.0,
            quat_norm_tol: 0.02,
        }
    }
}

/// SET_POSITION_TARGET_LOCAL_NED fields, decoded by hand so that an unknown frame value
/// (which makes the dialect refuse the whole message) can still be answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionTargetMsg {
    /// time_boot_ms of the sender [ms].
    pub time_boot_ms: u32,
    /// Target system.
    pub target_system: u8,
    /// Target component.
    pub target_component: u8,
    /// MAV_FRAME value.
    pub frame: u8,
    /// POSITION_TARGET_TYPEMASK bits (set = ignore).
    pub type_mask: u16,
    /// x, y, z [m].
    pub pos: [f32; 3],
    /// vx, vy, vz [m/s].
    pub vel: [f32; 3],
    /// afx, afy, afz [m/s²].
    pub acc: [f32; 3],
    /// yaw [rad].
    pub yaw: f32,
    /// yaw rate [rad/s].
    pub yaw_rate: f32,
}

impl PositionTargetMsg {
    /// Decode message 84 from a frame.
    pub fn decode(f: &RxFrame) -> Self {
        let r = Reader(&f.payload);
        let v = |o: usize| [r.f32(o), r.f32(o + 4), r.f32(o + 8)];
        Self {
            time_boot_ms: r.u32(0),
            pos: v(4),
            vel: v(16),
            acc: v(28),
            yaw: r.f32(40),
            yaw_rate: r.f32(44),
            type_mask: r.u16(48),
            target_system: r.u8(50),
            target_component: r.u8(51),
            frame: r.u8(52),
        }
    }
}

const MASK_FORCE: u16 = 512;
const MASK_YAW: u16 = 1024;
const MASK_YAW_RATE: u16 = 2048;
const FRAME_LOCAL_NED: u8 = 1;
const FRAME_BODY_NED: u8 = 8;

fn axes(v: [f32; 3], mask: u16, first_bit: u16) -> Axes {
    let mut out = [None; 3];
    for (i, o) in out.iter_mut().enumerate() {
        if mask & (first_bit << i) == 0 {
            *o = Some(f64::from(v[i]));
        }
    }
    out
}

fn check_axes(a: &Axes, max: f64, range: Refusal) -> Result<(), Refusal> {
    for v in a.iter().flatten() {
        if !v.is_finite() {
            return Err(Refusal::NonFinite);
        }
        if v.abs() > max {
            return Err(range);
        }
    }
    Ok(())
}

fn opt_scalar(v: f32, ignored: bool, max: f64, range: Refusal) -> Result<Option<f64>, Refusal> {
    if ignored {
        return Ok(None);
    }
    let v = f64::from(v);
    if !v.is_finite() {
        return Err(Refusal::NonFinite);
    }
    if v.abs() > max {
        return Err(range);
    }
    Ok(Some(v))
}

fn quaternion(q: [f32; 4], tol: f64) -> Result<UnitQuaternion<f64>, Refusal> {
    let q = Quaternion::new(
        f64::from(q[0]),
        f64::from(q[1]),
        f64::from(q[2]),
        f64::from(q[3]),
    );
    if !q.coords.iter().all(|c| c.is_finite()) {
        return Err(Refusal::NonFinite);
    }
    if (q.norm() - 1.0).abs() > tol {
        return Err(Refusal::BadQuaternion);
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

fn vec3(v: [f32; 3], max: f64, range: Refusal) -> Result<Vector3<f64>, Refusal> {
    let a: Axes = [
        Some(f64::from(v[0])),
        Some(f64::from(v[1])),
        Some(f64::from(v[2])),
    ];
    check_axes(&a, max, range)?;
    Ok(Vector3::new(
        f64::from(v[0]),
        f64::from(v[1]),
        f64::from(v[2]),
    ))
}

/// Convert SET_POSITION_TARGET_LOCAL_NED. `est` supplies the attitude for BODY_NED.
pub fn trajectory_from_msg(
    m: &PositionTargetMsg,
    est: &Estimate,
    lim: &SetpointLimits,
) -> Result<TrajectorySetpoint, Refusal> {
    let mask = m.type_mask;
    let (position_ned, velocity_ned, accel_ned, frame) = match m.frame {
        FRAME_LOCAL_NED => {
            let p = axes(m.pos, mask, 1);
            let v = axes(m.vel, mask, 8);
            let a = axes(m.acc, mask, 64);
            (p, v, a, SetpointFrame::LocalNed)
        }
        FRAME_BODY_NED => {
            // PX4: any ignored velocity (acceleration) axis drops the whole vector.
            let v_body = (mask & 0x38 == 0).then(|| {
                Vector3::new(
                    f64::from(m.vel[0]),
                    f64::from(m.vel[1]),
                    f64::from(m.vel[2]),
                )
            });
            let a_body = (mask & 0x1C0 == 0).then(|| {
                Vector3::new(
                    f64::from(m.acc[0]),
                    f64::from(m.acc[1]),
                    f64::from(m.acc[2]),
                )
            });
            if (v_body.is_some() || a_body.is_some()) && !est.attitude_valid {
                return Err(Refusal::NoAttitude);
            }
            let yaw = est.q_ned_frd.euler_angles().2;
            let v = v_body.map(|v| Rotation3::from_axis_angle(&Vector3::z_axis(), yaw) * v);
            let a = a_body.map(|a| est.q_ned_frd * a);
            let to_axes = |o: Option<Vector3<f64>>| {
                o.map_or([None; 3], |v| [Some(v.x), Some(v.y), Some(v.z)])
            };
            ([None; 3], to_axes(v), to_axes(a), SetpointFrame::BodyNed)
        }
        _ => return Err(Refusal::UnsupportedFrame),
    };
    check_axes(&position_ned, lim.max_position_m, Refusal::PositionRange)?;
    check_axes(&velocity_ned, lim.max_velocity_m_s, Refusal::VelocityRange)?;
    check_axes(&accel_ned, lim.max_accel_m_s2, Refusal::AccelRange)?;
    let has = |a: &Axes| a.iter().any(Option::is_some);
    if has(&accel_ned) && mask & MASK_FORCE != 0 {
        return Err(Refusal::ForceUnsupported);
    }
    if !has(&position_ned) && !has(&velocity_ned) && !has(&accel_ned) {
        return Err(Refusal::Empty);
    }
    // Heading may be any finite angle (it wraps); only the rate has a range.
    let yaw_rad = opt_scalar(
        m.yaw,
        mask & MASK_YAW != 0,
        f64::INFINITY,
        Refusal::NonFinite,
    )?;
    let yaw_rate_rad_s = opt_scalar(
        m.yaw_rate,
        mask & MASK_YAW_RATE != 0,
        lim.max_rate_rad_s,
        Refusal::RateRange,
    )?;
    Ok(TrajectorySetpoint {
        position_ned,
        velocity_ned,
        accel_ned,
        yaw_rad,
        yaw_rate_rad_s,
        frame,
        time_boot_ms: (m.time_boot_ms != 0).then_some(m.time_boot_ms),
    })
}

/// Convert SET_ATTITUDE_TARGET.
pub fn attitude_from_msg(
    m: &SET_ATTITUDE_TARGET_DATA,
    lim: &SetpointLimits,
) -> Result<AttitudeSetpoint, Refusal> {
    let mask = m.type_mask.bits();
    let q_ned_frd = if mask & 128 == 0 {
        Some(quaternion(m.q, lim.quat_norm_tol)?)
    } else {
        None
    };
    let rates = [m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate];
    let mut body_rate_frd = [None; 3];
    for (i, r) in body_rate_frd.iter_mut().enumerate() {
        *r = opt_scalar(
            rates[i],
            mask & (1 << i) != 0,
            lim.max_rate_rad_s,
            Refusal::RateRange,
        )?;
    }
    let thrust_frd = if mask & 32 != 0 {
        Some(vec3(m.thrust_body, 1.0, Refusal::ThrustRange)?)
    } else if mask & 64 == 0 {
        let t = opt_scalar(m.thrust, false, 1.0, Refusal::ThrustRange)?.unwrap_or(0.0);
        // Multirotor types (HEXAROTOR): thrust along body −z (PX4 `fill_thrust`).
        Some(Vector3::new(0.0, 0.0, -t))
    } else {
        None
    };
    if q_ned_frd.is_none() && body_rate_frd.iter().all(Option::is_none) && thrust_frd.is_none() {
        return Err(Refusal::Empty);
    }
    Ok(AttitudeSetpoint {
        q_ned_frd,
        body_rate_frd,
        thrust_frd,
        time_boot_ms: (m.time_boot_ms != 0).then_some(m.time_boot_ms),
    })
}

/// Convert AIRBALL_POSE_SETPOINT.
pub fn pose_from_msg(
    m: &AIRBALL_POSE_SETPOINT_DATA,
    lim: &SetpointLimits,
) -> Result<PoseSetpoint, Refusal> {
    let mask = m.type_mask.bits();
    let used = |bit: u16| mask & bit == 0;
    let position_ned = used(1)
        .then(|| vec3([m.x, m.y, m.z], lim.max_position_m, Refusal::PositionRange))
        .transpose()?;
    let velocity_ned = used(2)
        .then(|| {
            vec3(
                [m.vx, m.vy, m.vz],
                lim.max_velocity_m_s,
                Refusal::VelocityRange,
            )
        })
        .transpose()?;
    let accel_ned = used(4)
        .then(|| {
            vec3(
                [m.afx, m.afy, m.afz],
                lim.max_accel_m_s2,
                Refusal::AccelRange,
            )
        })
        .transpose()?;
    let q_ned_frd = used(8)
        .then(|| quaternion(m.q, lim.quat_norm_tol))
        .transpose()?;
    let omega_frd = used(16)
        .then(|| {
            vec3(
                [m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate],
                lim.max_rate_rad_s,
                Refusal::RateRange,
            )
        })
        .transpose()?;
    if position_ned.is_none()
        && velocity_ned.is_none()
        && accel_ned.is_none()
        && q_ned_frd.is_none()
        && omega_frd.is_none()
    {
        return Err(Refusal::Empty);
    }
    Ok(PoseSetpoint {
        position_ned,
        velocity_ned,
        accel_ned,
        q_ned_frd,
        omega_frd,
        time_boot_ms: (m.time_boot_ms != 0).then_some(m.time_boot_ms),
    })
}

/// Accepted/refused setpoint counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OffboardStats {
    /// Setpoints delivered to the vehicle.
    pub accepted: u64,
    /// Refusals per [`Refusal::index`].
    pub refused: [u64; Refusal::COUNT],
    /// Setpoints addressed to another system or component (ignored, not refusals).
    pub not_for_us: u64,
}

impl OffboardStats {
    /// Refusals for one reason.
    pub fn refused_for(&self, r: Refusal) -> u64 {
        self.refused[r.index()]
    }

    /// All refusals.
    pub fn refused_total(&self) -> u64 {
        self.refused.iter().sum()
    }
}
