//! Flight envelope: the speed, acceleration and body-rate limits every reference obeys.
//!
//! PX4 bounds every trajectory its position controller flies by `MPC_XY_VEL_MAX`,
//! `MPC_Z_VEL_MAX_UP` / `MPC_Z_VEL_MAX_DN` and `MPC_ACC_HOR_MAX` / `MPC_ACC_UP_MAX` /
//! `MPC_ACC_DOWN_MAX` (`PX4:src/modules/mc_pos_control/MulticopterPositionControl.cpp`, the
//! `PositionSmoothing` limits), and every attitude setpoint by `MC_ROLLRATE_MAX` /
//! `MC_PITCHRATE_MAX` / `MC_YAWRATE_MAX` (`mc_att_control_params.c`). Here the same limits bound
//! offboard setpoints (velocity, its feed-forward, acceleration feed-forward, body rates),
//! missions, take-off, landing, RTL and the step shaper: the [`super::smoother`] clamps its
//! velocity and acceleration commands with [`Envelope::clamp_velocity`] and
//! [`Envelope::clamp_accel`], and offboard setpoints are clamped before they are flown.
//! A setpoint beyond a limit is flown at the limit and reported once per mode episode
//! ([`Limit`], STATUSTEXT).
//!
//! Horizontal limits bound the norm of the horizontal vector, vertical ones the down
//! component (NED: up is −z). Body-rate limits bound each FRD component. Air-Ball is a
//! six-degree-of-freedom vehicle whose flips are body-rate manoeuvres (360° in 2 s needs
//! π rad/s about any body axis), so the rate limits default to 360°/s on every axis where PX4's
//! multicopter defaults are 220/220/200°/s.

use nalgebra::Vector3;

/// The envelope (Copy; SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Largest horizontal speed [m/s] (PX4 `MPC_XY_VEL_MAX`, 12).
    pub xy_vel_max_mps: f64,
    /// Largest climb rate [m/s] (PX4 `MPC_Z_VEL_MAX_UP`, 3).
    pub z_vel_max_up_mps: f64,
    /// Largest descent rate [m/s] (PX4 `MPC_Z_VEL_MAX_DN`, 1.5).
    pub z_vel_max_dn_mps: f64,
    /// Largest horizontal acceleration [m/s²] (PX4 `MPC_ACC_HOR_MAX`, 5).
    pub acc_hor_max_mps2: f64,
    /// Largest upward acceleration [m/s²] (PX4 `MPC_ACC_UP_MAX`, 4).
    pub acc_up_max_mps2: f64,
    /// Largest downward acceleration [m/s²] (PX4 `MPC_ACC_DOWN_MAX`, 3).
    pub acc_down_max_mps2: f64,
    /// Largest body rate per FRD axis [rad/s] (`MC_ROLLRATE_MAX`, `MC_PITCHRATE_MAX`,
    /// `MC_YAWRATE_MAX`; 360°/s each, see the module docs).
    pub rate_max_frd_radps: Vector3<f64>,
}

impl Default for Envelope {
    fn default() -> Self {
        let rate = 360f64.to_radians();
        Self {
            xy_vel_max_mps: 12.0,
            z_vel_max_up_mps: 3.0,
            z_vel_max_dn_mps: 1.5,
            acc_hor_max_mps2: 5.0,
            acc_up_max_mps2: 4.0,
            acc_down_max_mps2: 3.0,
            rate_max_frd_radps: Vector3::new(rate, rate, rate),
        }
    }
}

/// Which limit bound a setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// `MPC_XY_VEL_MAX`.
    XyVel,
    /// `MPC_Z_VEL_MAX_UP`.
    ZVelUp,
    /// `MPC_Z_VEL_MAX_DN`.
    ZVelDn,
    /// `MPC_ACC_HOR_MAX`.
    AccHor,
    /// `MPC_ACC_UP_MAX`.
    AccUp,
    /// `MPC_ACC_DOWN_MAX`.
    AccDown,
    /// `MC_ROLLRATE_MAX`.
    RollRate,
    /// `MC_PITCHRATE_MAX`.
    PitchRate,
    /// `MC_YAWRATE_MAX`.
    YawRate,
}

impl Limit {
    /// Number of limits.
    pub const COUNT: usize = 9;

    /// Dense index.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The parameter that sets it.
    pub fn param(self) -> &'static str {
        match self {
            Self::XyVel => "MPC_XY_VEL_MAX",
            Self::ZVelUp => "MPC_Z_VEL_MAX_UP",
            Self::ZVelDn => "MPC_Z_VEL_MAX_DN",
            Self::AccHor => "MPC_ACC_HOR_MAX",
            Self::AccUp => "MPC_ACC_UP_MAX",
            Self::AccDown => "MPC_ACC_DOWN_MAX",
            Self::RollRate => "MC_ROLLRATE_MAX",
            Self::PitchRate => "MC_PITCHRATE_MAX",
            Self::YawRate => "MC_YAWRATE_MAX",
        }
    }

    /// What is limited, for the operator (short: STATUSTEXT holds 50 characters).
    pub fn quantity(self) -> &'static str {
        match self {
            Self::XyVel | Self::ZVelUp | Self::ZVelDn => "vel",
            Self::AccHor | Self::AccUp | Self::AccDown => "acc",
            Self::RollRate | Self::PitchRate | Self::YawRate => "rate",
        }
    }

    /// The limit's value in operator units (m/s, m/s², deg/s), formatted with its unit.
    pub fn value(self, env: &Envelope) -> String {
        let deg = |r: f64| format!("{:.0} deg/s", r.to_degrees());
        match self {
            Self::XyVel => format!("{:.1} m/s", env.xy_vel_max_mps),
            Self::ZVelUp => format!("{:.1} m/s", env.z_vel_max_up_mps),
            Self::ZVelDn => format!("{:.1} m/s", env.z_vel_max_dn_mps),
            Self::AccHor => format!("{:.1} m/s2", env.acc_hor_max_mps2),
            Self::AccUp => format!("{:.1} m/s2", env.acc_up_max_mps2),
            Self::AccDown => format!("{:.1} m/s2", env.acc_down_max_mps2),
            Self::RollRate => deg(env.rate_max_frd_radps.x),
            Self::PitchRate => deg(env.rate_max_frd_radps.y),
            Self::YawRate => deg(env.rate_max_frd_radps.z),
        }
    }

    /// Operator text, e.g. "Offboard vel limited to 3.0 m/s (MPC_Z_VEL_MAX_UP)", within
    /// STATUSTEXT's 50 characters (a shorter form when the long one does not fit).
    pub fn text(self, source: &str, env: &Envelope) -> String {
        let (q, v, p) = (self.quantity(), self.value(env), self.param());
        let long = format!("{source} {q} limited to {v} ({p})");
        if long.len() <= 50 {
            long
        } else {
            format!("{source} {q} limited {v} {p}")
        }
    }
}

/// Clamp a horizontal/vertical split vector: the horizontal norm to `xy_max`, the down
/// component to [−up_max, dn_max]. Returns the first limit that bound it.
fn clamp_split(
    v: &Vector3<f64>,
    xy_max: f64,
    up_max: f64,
    dn_max: f64,
    limits: [Limit; 3],
) -> (Vector3<f64>, Option<Limit>) {
    let mut out = *v;
    let mut hit = None;
    let xy = v.x.hypot(v.y);
    let xy_max = xy_max.max(0.0);
    if xy > xy_max {
        let k = if xy > 0.0 { xy_max / xy } else { 0.0 };
        out.x *= k;
        out.y *= k;
        hit = Some(limits[0]);
    }
    if v.z < -up_max.max(0.0) {
        out.z = -up_max.max(0.0);
        hit = hit.or(Some(limits[1]));
    } else if v.z > dn_max.max(0.0) {
        out.z = dn_max.max(0.0);
        hit = hit.or(Some(limits[2]));
    }
    (out, hit)
}

impl Envelope {
    /// No limit at all (tests that isolate other stages).
    pub fn unlimited() -> Self {
        Self {
            xy_vel_max_mps: f64::INFINITY,
            z_vel_max_up_mps: f64::INFINITY,
            z_vel_max_dn_mps: f64::INFINITY,
            acc_hor_max_mps2: f64::INFINITY,
            acc_up_max_mps2: f64::INFINITY,
            acc_down_max_mps2: f64::INFINITY,
            rate_max_frd_radps: Vector3::repeat(f64::INFINITY),
        }
    }

    /// A velocity [m/s, NED] within the speed limits, and the limit that bound it.
    pub fn clamp_velocity(&self, v_ned: &Vector3<f64>) -> (Vector3<f64>, Option<Limit>) {
        clamp_split(
            v_ned,
            self.xy_vel_max_mps,
            self.z_vel_max_up_mps,
            self.z_vel_max_dn_mps,
            [Limit::XyVel, Limit::ZVelUp, Limit::ZVelDn],
        )
    }

    /// An acceleration [m/s², NED] within the acceleration limits, and the limit that bound it.
    pub fn clamp_accel(&self, a_ned: &Vector3<f64>) -> (Vector3<f64>, Option<Limit>) {
        clamp_split(
            a_ned,
            self.acc_hor_max_mps2,
            self.acc_up_max_mps2,
            self.acc_down_max_mps2,
            [Limit::AccHor, Limit::AccUp, Limit::AccDown],
        )
    }

    /// A body rate [rad/s, FRD] within the per-axis rate limits, and the limit that bound it.
    /// The vector is scaled as a whole (its direction, the rotation axis, is kept), by the
    /// tightest axis.
    pub fn clamp_rate(&self, omega_frd: &Vector3<f64>) -> (Vector3<f64>, Option<Limit>) {
        let mut k: f64 = 1.0;
        let mut hit = None;
        for (i, lim) in [Limit::RollRate, Limit::PitchRate, Limit::YawRate]
            .into_iter()
            .enumerate()
        {
            let max = self.rate_max_frd_radps[i].max(0.0);
            let w = omega_frd[i].abs();
            if w > max && max / w < k {
                k = max / w;
                hit = Some(lim);
            }
        }
        (omega_frd * k, hit)
    }
}

/// Which limits were already reported in this episode (reported once, not per message).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Reported([bool; Limit::COUNT]);

impl Reported {
    /// Forget (a new mode episode).
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// The first of `hits` not reported yet, marking it reported.
    pub fn first_new(&mut self, hits: impl IntoIterator<Item = Option<Limit>>) -> Option<Limit> {
        let mut out = None;
        for l in hits.into_iter().flatten() {
            if !self.0[l.index()] {
                self.0[l.index()] = true;
                out = out.or(Some(l));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocity_is_clamped_per_direction_and_the_limit_named() {
        let env = Envelope::default();
        let (v, l) = env.clamp_velocity(&Vector3::new(0.0, 0.0, -8.0));
        assert_eq!((v, l), (Vector3::new(0.0, 0.0, -3.0), Some(Limit::ZVelUp)));
        let (v, l) = env.clamp_velocity(&Vector3::new(0.0, 0.0, 2.0));
        assert_eq!((v, l), (Vector3::new(0.0, 0.0, 1.5), Some(Limit::ZVelDn)));
        let (v, l) = env.clamp_velocity(&Vector3::new(30.0, 40.0, 1.0));
        assert!((v - Vector3::new(7.2, 9.6, 1.0)).norm() < 1e-12);
        assert_eq!(l, Some(Limit::XyVel));
        let inside = Vector3::new(3.0, -4.0, 1.0);
        assert_eq!(env.clamp_velocity(&inside), (inside, None));
        assert_eq!(
            Limit::ZVelUp.text("Offboard", &env),
            "Offboard vel limited to 3.0 m/s (MPC_Z_VEL_MAX_UP)"
        );
        // Every text fits a STATUSTEXT at the registry's extreme values.
        let mut wide = env;
        wide.acc_down_max_mps2 = 15.0;
        wide.rate_max_frd_radps = Vector3::repeat(1800f64.to_radians());
        for l in [Limit::AccDown, Limit::PitchRate, Limit::XyVel] {
            let t = l.text("Offboard", &wide);
            assert!(t.len() <= 50 && t.contains(l.param()), "{t}");
        }
    }

    #[test]
    fn rates_keep_their_axis_and_default_limits_allow_flips() {
        let env = Envelope::default();
        // A flip at 180°/s about any body axis is inside the default envelope.
        for axis in [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::repeat(1.0),
        ] {
            let w = axis.normalize() * std::f64::consts::PI;
            assert_eq!(env.clamp_rate(&w), (w, None));
        }
        let mut tight = env;
        tight.rate_max_frd_radps = Vector3::new(1.0, 2.0, 3.0);
        let (w, l) = tight.clamp_rate(&Vector3::new(2.0, 2.0, 0.0));
        assert_eq!((w, l), (Vector3::new(1.0, 1.0, 0.0), Some(Limit::RollRate)));
    }

    #[test]
    fn each_limit_is_reported_once_per_episode() {
        let mut r = Reported::default();
        assert_eq!(r.first_new([Some(Limit::ZVelUp)]), Some(Limit::ZVelUp));
        assert_eq!(r.first_new([Some(Limit::ZVelUp), None]), None);
        assert_eq!(
            r.first_new([Some(Limit::ZVelUp), Some(Limit::XyVel)]),
            Some(Limit::XyVel)
        );
        r.clear();
        assert_eq!(r.first_new([Some(Limit::ZVelUp)]), Some(Limit::ZVelUp));
    }
}
