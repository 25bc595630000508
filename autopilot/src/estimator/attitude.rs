//! Attitude and gyro bias: a multiplicative EKF on the world-frame error rotation.
//!
//! Nominal state: the quaternion `q_ned_frd` and the gyro bias `b_frd`. Error state (6):
//! δφ, a small rotation in NED such that `q_true = exp(δφ) ⊗ q`, and δb = b_true − b. This is
//! the multiplicative (error-quaternion) formulation of Markley, *Attitude error
//! representations for Kalman filtering*, JGCD 26(2), 2003, and Solà, *Quaternion kinematics for
//! the error-state Kalman filter*, arXiv:1711.02508, §7 (global error). With the error taken in
//! the world frame the transition does not involve the rate:
//!
//! ```text
//! q ← q ⊗ exp((ω_m − b) Δt)
//! δφ̇ = −R δb − R n_g,   δḃ = n_b          ⇒  Φ = [I  −RΔt; 0  I],  Q = diag(N_g² Δt I, N_b² Δt I)
//! ```
//!
//! and a correction found at a past time carries over to now unchanged (to first order in the
//! bias error), which is what makes delayed mocap attitude cheap to fuse: see [`super::history`].

use nalgebra::{Matrix3, Matrix6, SMatrix, UnitQuaternion, Vector3, Vector6};

/// A correction of the attitude filter's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttCorrection {
    /// Rotation applied on the left [rad], NED.
    pub dphi_ned: Vector3<f64>,
    /// Change of the gyro bias estimate [rad/s], FRD.
    pub dbias_frd: Vector3<f64>,
}

/// The attitude filter.
#[derive(Debug, Clone)]
pub struct AttitudeFilter {
    /// Attitude, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Gyro bias [rad/s], FRD.
    pub gyro_bias_frd: Vector3<f64>,
    /// Error covariance over (δφ, δb).
    cov: Matrix6<f64>,
}

impl AttitudeFilter {
    /// Start at `q` with per-axis (NED) attitude uncertainty and isotropic bias uncertainty.
    pub fn new(q: UnitQuaternion<f64>, att_sigma_rad: Vector3<f64>, bias_sigma_rad_s: f64) -> Self {
        let mut cov = Matrix6::zeros();
        for i in 0..3 {
            cov[(i, i)] = att_sigma_rad[i] * att_sigma_rad[i];
            cov[(i + 3, i + 3)] = bias_sigma_rad_s * bias_sigma_rad_s;
        }
        Self {
            q_ned_frd: q,
            gyro_bias_frd: Vector3::zeros(),
            cov,
        }
    }

    /// Replace the attitude (e.g. on the first mocap pose), keeping the bias and its
    /// uncertainty; the attitude uncertainty becomes `att_sigma_rad` and its cross terms 0.
    pub fn reset_attitude(&mut self, q: UnitQuaternion<f64>, att_sigma_rad: f64) {
        self.q_ned_frd = q;
        let s2 = att_sigma_rad * att_sigma_rad;
        for i in 0..3 {
            for j in 0..6 {
                self.cov[(i, j)] = 0.0;
                self.cov[(j, i)] = 0.0;
            }
            self.cov[(i, i)] = s2;
        }
    }

    /// Integrate the mean rate over `dt_s` and grow the covariance. Returns the attitude at the
    /// middle of the interval (to rotate the mean specific force of the same interval).
    pub fn propagate(
        &mut self,
        gyro_frd: &Vector3<f64>,
        dt_s: f64,
        gyro_density: f64,
        bias_rw_density: f64,
    ) -> UnitQuaternion<f64> {
        let w = gyro_frd - self.gyro_bias_frd;
        let half = UnitQuaternion::from_scaled_axis(w * (0.5 * dt_s));
        let q_mid = self.q_ned_frd * half;
        // The whole step is the half step twice (constant rate): one sin_cos per tick, not two.
        self.q_ned_frd = UnitQuaternion::new_normalize((q_mid * half).into_inner());
        // Φ P Φᵀ in blocks, with A = −R Δt the only off-diagonal block of Φ.
        let a = q_mid.to_rotation_matrix().into_inner() * (-dt_s);
        let paa: Matrix3<f64> = self.cov.fixed_view::<3, 3>(0, 0).into_owned();
        let pab: Matrix3<f64> = self.cov.fixed_view::<3, 3>(0, 3).into_owned();
        let pbb: Matrix3<f64> = self.cov.fixed_view::<3, 3>(3, 3).into_owned();
        let a_pbb = a * pbb;
        let a_pab_t = a * pab.transpose();
        let mut paa_new = paa + a_pab_t + a_pab_t.transpose() + a_pbb * a.transpose();
        let pab_new = pab + a_pbb;
        let mut pbb_new = pbb;
        let qa = gyro_density * gyro_density * dt_s;
        let qb = bias_rw_density * bias_rw_density * dt_s;
        for i in 0..3 {
            paa_new[(i, i)] += qa;
            pbb_new[(i, i)] += qb;
        }
        self.cov.fixed_view_mut::<3, 3>(0, 0).copy_from(&paa_new);
        self.cov.fixed_view_mut::<3, 3>(0, 3).copy_from(&pab_new);
        self.cov
            .fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&pab_new.transpose());
        self.cov.fixed_view_mut::<3, 3>(3, 3).copy_from(&pbb_new);
        q_mid
    }

    /// Fuse a 3-D measurement `z ≈ H δx + v`, `H = [h_att h_bias]`, `v ~ N(0, diag(r))`.
    /// Refused (None) when the normalised innovation exceeds `gate_sigma`².
    pub fn update3(
        &mut self,
        z: &Vector3<f64>,
        h_att: &Matrix3<f64>,
        h_bias: &Matrix3<f64>,
        r: &Vector3<f64>,
        gate_sigma: f64,
    ) -> Option<AttCorrection> {
        let mut h = SMatrix::<f64, 3, 6>::zeros();
        h.fixed_view_mut::<3, 3>(0, 0).copy_from(h_att);
        h.fixed_view_mut::<3, 3>(0, 3).copy_from(h_bias);
        let hp = h * self.cov; // 3×6
        let mut s = hp * h.transpose();
        for i in 0..3 {
            s[(i, i)] += r[i];
        }
        let s_inv = s.try_inverse()?;
        let nis = (z.transpose() * s_inv * z)[0];
        if !nis.is_finite() || nis > gate_sigma * gate_sigma {
            return None;
        }
        let k = hp.transpose() * s_inv; // 6×3
        let dx: Vector6<f64> = k * z;
        self.cov -= k * hp;
        self.symmetrise();
        Some(self.apply(&dx))
    }

    /// Fuse a scalar measurement `z ≈ hᵀ δx + v`, `v ~ N(0, r)`; gated like [`Self::update3`].
    pub fn update1(
        &mut self,
        z: f64,
        h: &Vector6<f64>,
        r: f64,
        gate_sigma: f64,
    ) -> Option<AttCorrection> {
        let ph = self.cov * h;
        let s = h.dot(&ph) + r;
        // `s > 0` is false for NaN too.
        if s.is_nan() || s <= 0.0 || !z.is_finite() || z * z > gate_sigma * gate_sigma * s {
            return None;
        }
        let k = ph / s;
        self.cov -= k * ph.transpose();
        self.symmetrise();
        Some(self.apply(&(k * z)))
    }

    fn apply(&mut self, dx: &Vector6<f64>) -> AttCorrection {
        let c = AttCorrection {
            dphi_ned: dx.fixed_rows::<3>(0).into_owned(),
            dbias_frd: dx.fixed_rows::<3>(3).into_owned(),
        };
        self.q_ned_frd = UnitQuaternion::from_scaled_axis(c.dphi_ned) * self.q_ned_frd;
        self.gyro_bias_frd += c.dbias_frd;
        c
    }

    fn symmetrise(&mut self) {
        let t = self.cov.transpose();
        self.cov = (self.cov + t) * 0.5;
    }

    /// Attitude 1σ per NED axis [rad].
    pub fn att_sigma_rad(&self) -> Vector3<f64> {
        Vector3::new(self.cov[(0, 0)], self.cov[(1, 1)], self.cov[(2, 2)])
            .map(|v| v.max(0.0).sqrt())
    }

    /// Gyro bias 1σ per axis [rad/s].
    pub fn bias_sigma_rad_s(&self) -> Vector3<f64> {
        Vector3::new(self.cov[(3, 3)], self.cov[(4, 4)], self.cov[(5, 5)])
            .map(|v| v.max(0.0).sqrt())
    }

    /// Whether the covariance is still finite (a numerical guard).
    pub fn is_finite(&self) -> bool {
        self.cov.iter().all(|v| v.is_finite())
            && self.q_ned_frd.coords.iter().all(|v| v.is_finite())
            && self.gyro_bias_frd.iter().all(|v| v.is_finite())
    }
}

/// Skew-symmetric cross-product matrix: `skew(a) b = a × b`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// The rotation vector of a relative rotation, shortest way round [rad].
pub fn rotation_vector(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = if q.w < 0.0 {
        UnitQuaternion::new_unchecked(-q.into_inner())
    } else {
        *q
    };
    q.scaled_axis()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gyro_integration_and_covariance_growth() {
        let mut f = AttitudeFilter::new(UnitQuaternion::identity(), Vector3::repeat(0.01), 0.001);
        let w = Vector3::new(0.0, 0.0, 1.0);
        for _ in 0..250 {
            f.propagate(&w, 0.004, 1e-3, 0.0);
        }
        assert!((f.q_ned_frd.angle() - 1.0).abs() < 1e-9);
        // Bias uncertainty feeds the attitude uncertainty: 0.001 rad/s over 1 s.
        let s = f.att_sigma_rad();
        let expect = (0.01f64.powi(2) + 1e-6 + 0.001f64.powi(2)).sqrt();
        assert!((s.x - expect).abs() < 2e-4, "{s} vs {expect}");
    }

    #[test]
    fn update_pulls_towards_measurement_and_is_gated() {
        let mut f = AttitudeFilter::new(UnitQuaternion::identity(), Vector3::repeat(0.1), 0.01);
        let z = Vector3::new(0.05, 0.0, 0.0);
        let c = f
            .update3(
                &z,
                &Matrix3::identity(),
                &Matrix3::zeros(),
                &Vector3::repeat(1e-4),
                5.0,
            )
            .expect("accepted");
        assert!((c.dphi_ned.x - 0.05 * 0.01 / (0.01 + 1e-4)).abs() < 1e-9);
        assert!(f.att_sigma_rad().x < 0.011);
        let far = Vector3::new(1.0, 0.0, 0.0);
        assert!(
            f.update3(
                &far,
                &Matrix3::identity(),
                &Matrix3::zeros(),
                &Vector3::repeat(1e-4),
                5.0
            )
            .is_none()
        );
    }

    #[test]
    fn rotation_vector_takes_short_way() {
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 3.0));
        let neg = UnitQuaternion::new_unchecked(-q.into_inner());
        assert!((rotation_vector(&neg) - Vector3::new(0.0, 0.0, 3.0)).norm() < 1e-12);
        assert!((skew(&Vector3::x()) * Vector3::y() - Vector3::z()).norm() < 1e-15);
    }
}
