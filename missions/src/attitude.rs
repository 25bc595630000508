//! Attitude paths with analytic body rates: single-axis rotations and their composition.
//!
//! Every attitude path in a segment is a product of single-axis rotations
//! `q(t) = q0 ⊗ exp(s(t)·φ)` with a constant rotation vector φ in the start body frame (FRD).
//! Its body rate is `Ω = ṡ·φ` and `Ω̇ = s̈·φ` exactly, so a 1080° flip is just φ of length 6π:
//! the attitude is continuous through every turn and never goes through a "target quaternion"
//! (which would alias 360° to 0°). Spins are composed on top with [`compose`].
//!
//! Quaternions are Hamilton, FRD → NED (DESIGN §2); `exp(φ)` is nalgebra's
//! `UnitQuaternion::from_scaled_axis`.

use nalgebra::{UnitQuaternion, Vector3};

use crate::profile::Progress;

/// An attitude with its body rate and body angular acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeState {
    /// Attitude, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Body rate Ω [rad/s], FRD.
    pub omega_frd: Vector3<f64>,
    /// Body angular acceleration Ω̇ [rad/s²], FRD.
    pub omega_dot_frd: Vector3<f64>,
}

impl AttitudeState {
    /// A constant attitude.
    pub fn fixed(q_ned_frd: UnitQuaternion<f64>) -> Self {
        Self {
            q_ned_frd,
            omega_frd: Vector3::zeros(),
            omega_dot_frd: Vector3::zeros(),
        }
    }
}

/// `q0 ⊗ exp(s·φ)` with its rates, for progress `p` along the rotation vector `phi_frd` [rad].
pub fn along(q0: &UnitQuaternion<f64>, phi_frd: &Vector3<f64>, p: Progress) -> AttitudeState {
    AttitudeState {
        q_ned_frd: q0 * UnitQuaternion::from_scaled_axis(phi_frd * p.s),
        omega_frd: phi_frd * p.ds,
        omega_dot_frd: phi_frd * p.dds,
    }
}

/// The product path `a ⊗ b` with its body rate and acceleration.
///
/// With `q = a ⊗ b` and body rates Ω_a, Ω_b of each factor: `Ω = R_bᵀ Ω_a + Ω_b` and
/// `Ω̇ = R_bᵀ Ω̇_a − Ω_b × (R_bᵀ Ω_a) + Ω̇_b` (from `Ṙ_bᵀ = −[Ω_b]× R_bᵀ`).
pub fn compose(a: &AttitudeState, b: &AttitudeState) -> AttitudeState {
    let a_in_b = b.q_ned_frd.inverse_transform_vector(&a.omega_frd);
    AttitudeState {
        q_ned_frd: a.q_ned_frd * b.q_ned_frd,
        omega_frd: a_in_b + b.omega_frd,
        omega_dot_frd: b.q_ned_frd.inverse_transform_vector(&a.omega_dot_frd)
            - b.omega_frd.cross(&a_in_b)
            + b.omega_dot_frd,
    }
}

/// Angle [rad] of the shortest rotation between two attitudes: the angle of `q_a⁻¹ ⊗ q_b`,
/// in `[0, π]` (q and −q are the same attitude).
pub fn angle_between(q_a: &UnitQuaternion<f64>, q_b: &UnitQuaternion<f64>) -> f64 {
    let e = q_a.inverse() * q_b;
    // atan2 keeps precision at small angles where acos(w) would not.
    2.0 * e.imag().norm().atan2(e.scalar().abs())
}

/// Attitude from roll, pitch, yaw [rad] (aerospace Z-Y-X: yaw, then pitch, then roll).
pub fn from_rpy(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

/// Roll, pitch, yaw [rad] of an attitude (aerospace Z-Y-X; singular at pitch ±90°).
pub fn to_rpy(q: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    q.euler_angles()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::min_jerk;

    /// Body rate from finite differences of the quaternion: Ω ≈ 2·vec(q⁻¹ ⊗ q̇).
    fn fd_rate(f: &impl Fn(f64) -> AttitudeState, t: f64) -> Vector3<f64> {
        let h = 1e-6;
        let dq = f(t - h).q_ned_frd.inverse() * f(t + h).q_ned_frd;
        dq.scaled_axis() / (2.0 * h)
    }

    #[test]
    fn compose_rates_match_finite_differences() {
        let q0 = from_rpy(0.3, -0.4, 1.0);
        let phi = Vector3::new(0.5, -1.0, 6.0 * std::f64::consts::PI);
        let spin_axis = Vector3::new(0.0, 0.0, 1.0);
        let path = |t: f64| {
            let base = along(&q0, &phi, min_jerk(t, 5.0));
            let spin = along(
                &UnitQuaternion::identity(),
                &spin_axis,
                Progress {
                    s: 0.7 * t * t,
                    ds: 1.4 * t,
                    dds: 1.4,
                },
            );
            compose(&spin, &base)
        };
        for i in 1..50 {
            let t = i as f64 * 0.1;
            let s = path(t);
            let fd = fd_rate(&path, t);
            assert!(
                (fd - s.omega_frd).norm() < 1e-5,
                "rate at {t}: {fd} vs {}",
                s.omega_frd
            );
            let h = 1e-5;
            let fd_acc = (path(t + h).omega_frd - path(t - h).omega_frd) / (2.0 * h);
            assert!((fd_acc - s.omega_dot_frd).norm() < 1e-4, "acc at {t}");
        }
    }

    #[test]
    fn angle_between_is_shortest() {
        let a = from_rpy(0.0, 0.0, 0.0);
        let b = from_rpy(0.0, 0.0, 350f64.to_radians());
        assert!((angle_between(&a, &b).to_degrees() - 10.0).abs() < 1e-9);
        let c = UnitQuaternion::new_unchecked(-*b.quaternion());
        assert!((angle_between(&a, &c).to_degrees() - 10.0).abs() < 1e-9);
        assert!(angle_between(&b, &b) < 1e-12);
    }

    #[test]
    fn rpy_round_trip() {
        let q = from_rpy(0.1, 0.2, -0.3);
        let (r, p, y) = to_rpy(&q);
        assert!((r - 0.1).abs() < 1e-12 && (p - 0.2).abs() < 1e-12 && (y + 0.3).abs() < 1e-12);
    }
}
