//! Attitude error on SO(3) from unit quaternions, with a hysteretic shortest-path sign.
//!
//! Definitions (all vectors in the current body frame FRD):
//!
//! ```text
//! q_e = q_d⁻¹ ⊗ q = (w, v)          R_e = R_dᵀ R
//! σ   = sign(w), with hysteresis     (q and −q are the same attitude: σ picks the short way)
//! e_R = 2 σ v                        |e_R| = 2 sin(θ/2), θ the error angle
//! e_Ω = Ω − R_eᵀ Ω_d                 (Ω_d, Ω̇_d given in the desired body frame)
//! ė_R = (σ w I + ½ ê_R) e_Ω          (exact, from q̇_e = ½ q_e ⊗ (0, e_Ω))
//! ```
//!
//! On the sliding surface e_Ω = −λ e_R the error angle obeys θ̇ = −2λ sin(θ/2): the error
//! shrinks monotonically from any θ < 180° and at the linear rate λ near zero. At exactly 180°
//! (w = 0) e_R still has magnitude 2, so the torque is never zero at the antipode; the
//! hysteresis band |w| < h keeps the previous sign so that noise near 180° does not make the
//! controller chatter between the two ways round (Mayhew, Sanfelice, Teel 2011, "Quaternion-based
//! hybrid control for robust global attitude tracking", IEEE TAC 56(11)).
//! The quaternion vector form is the choice of the fully actuated SMC literature (Yazdanshenas &
//! Faieghi 2024, arXiv 2403.10934); with σ it has no unwinding.

use nalgebra::{UnitQuaternion, Vector3};

/// Attitude and rate errors for one control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeError {
    /// Attitude error e_R = 2σ vec(q_d⁻¹ ⊗ q), FRD (dimensionless, |e_R| ≤ 2).
    pub e_r_frd: Vector3<f64>,
    /// Rate error e_Ω = Ω − R_eᵀ Ω_d [rad/s], FRD.
    pub e_omega_frd: Vector3<f64>,
    /// Time derivative of e_R [1/s], FRD.
    pub e_r_dot_frd: Vector3<f64>,
    /// Desired rate expressed in the current body frame, R_eᵀ Ω_d [rad/s].
    pub omega_d_frd: Vector3<f64>,
    /// Desired angular acceleration in the current body frame, R_eᵀ Ω̇_d [rad/s²].
    pub omega_dot_d_frd: Vector3<f64>,
    /// Error angle θ ∈ [0, π] [rad] (independent of σ).
    pub angle_rad: f64,
    /// The sign σ = ±1 used (the way round the controller turns).
    pub sign: f64,
}

/// The shortest-path sign of the error quaternion scalar part `w`, holding `prev_sign` while
/// |w| < `hysteresis` (0 disables the hysteresis; then w = 0 gives +1).
pub fn shortest_path_sign(w: f64, prev_sign: f64, hysteresis: f64) -> f64 {
    if w.abs() < hysteresis && (prev_sign == 1.0 || prev_sign == -1.0) {
        prev_sign
    } else if w < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// Attitude error of `q_ned_frd` against `q_d_ned_frd` with rates `omega_frd` (current body) and
/// `omega_d_frd`, `omega_dot_d_frd` (desired body frame), using the sign `sign` (±1).
pub fn attitude_error(
    q_ned_frd: &UnitQuaternion<f64>,
    q_d_ned_frd: &UnitQuaternion<f64>,
    omega_frd: &Vector3<f64>,
    omega_d_frd: &Vector3<f64>,
    omega_dot_d_frd: &Vector3<f64>,
    sign: f64,
) -> AttitudeError {
    let q_e = q_d_ned_frd.inverse() * q_ned_frd;
    let w = q_e.w;
    let v = q_e.imag();
    let sign = if sign < 0.0 { -1.0 } else { 1.0 };
    let e_r = v * (2.0 * sign);
    // R_eᵀ x: the desired-frame vector seen from the current body frame.
    let omega_d_b = q_e.inverse_transform_vector(omega_d_frd);
    let omega_dot_d_b = q_e.inverse_transform_vector(omega_dot_d_frd);
    let e_omega = omega_frd - omega_d_b;
    let e_r_dot = e_omega * (sign * w) + e_r.cross(&e_omega) * 0.5;
    AttitudeError {
        e_r_frd: e_r,
        e_omega_frd: e_omega,
        e_r_dot_frd: e_r_dot,
        omega_d_frd: omega_d_b,
        omega_dot_d_frd: omega_dot_d_b,
        angle_rad: 2.0 * v.norm().atan2(w.abs()),
        sign,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(axis: Vector3<f64>, angle: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_scaled_axis(axis.normalize() * angle)
    }

    #[test]
    fn small_error_is_the_rotation_vector() {
        let qd = q(Vector3::new(0.3, -1.0, 0.2), 1.1);
        let err = q(Vector3::new(1.0, 2.0, -0.5), 0.01);
        let a = attitude_error(
            &(qd * err),
            &qd,
            &Vector3::zeros(),
            &Vector3::zeros(),
            &Vector3::zeros(),
            1.0,
        );
        assert!((a.e_r_frd - err.scaled_axis()).norm() < 1e-6);
        assert!((a.angle_rad - 0.01).abs() < 1e-12);
    }

    #[test]
    fn sign_picks_the_short_way_and_holds_inside_the_band() {
        assert_eq!(shortest_path_sign(0.5, -1.0, 0.05), 1.0);
        assert_eq!(shortest_path_sign(-0.5, 1.0, 0.05), -1.0);
        assert_eq!(shortest_path_sign(-0.01, 1.0, 0.05), 1.0);
        assert_eq!(shortest_path_sign(0.01, -1.0, 0.05), -1.0);
        assert_eq!(shortest_path_sign(0.0, 0.0, 0.05), 1.0);
        assert_eq!(shortest_path_sign(f64::NAN, 0.0, 0.0), 1.0);
    }

    #[test]
    fn error_derivative_matches_finite_difference() {
        let qd0 = q(Vector3::new(0.1, 0.7, -0.3), 2.0);
        let q0 = q(Vector3::new(-0.4, 0.2, 1.0), 0.4) * qd0;
        let omega = Vector3::new(0.7, -1.2, 0.4);
        let omega_d = Vector3::new(-0.3, 0.9, 1.5);
        let h = 1e-6;
        let a = attitude_error(&q0, &qd0, &omega, &omega_d, &Vector3::zeros(), 1.0);
        // Propagate both attitudes by their body rates (q̇ = ½ q ⊗ (0, Ω)).
        let q1 = q0 * UnitQuaternion::from_scaled_axis(omega * h);
        let qd1 = qd0 * UnitQuaternion::from_scaled_axis(omega_d * h);
        let b = attitude_error(&q1, &qd1, &omega, &omega_d, &Vector3::zeros(), 1.0);
        let fd = (b.e_r_frd - a.e_r_frd) / h;
        assert!(
            (fd - a.e_r_dot_frd).norm() < 1e-5,
            "{fd} vs {}",
            a.e_r_dot_frd
        );
    }

    #[test]
    fn antipode_has_full_magnitude_error() {
        let qd = UnitQuaternion::identity();
        for axis in [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::new(1.0, 1.0, 1.0),
        ] {
            let a = attitude_error(
                &q(axis, std::f64::consts::PI),
                &qd,
                &Vector3::zeros(),
                &Vector3::zeros(),
                &Vector3::zeros(),
                1.0,
            );
            assert!((a.e_r_frd.norm() - 2.0).abs() < 1e-12);
            assert!((a.angle_rad - std::f64::consts::PI).abs() < 1e-9);
        }
    }
}
