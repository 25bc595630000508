//! Position, velocity and accelerometer bias: a linear Kalman filter per NED axis.
//!
//! Per axis the state is (p, v, b) with the accelerometer as input,
//! `v̇ = a_ned − b`, `a_ned = R f_frd + g e3` (the specific force rotated to NED plus gravity),
//! and the classic discretisation of a white-acceleration model (Bar-Shalom, Li, Kirubarajan,
//! *Estimation with Applications to Tracking and Navigation*, §6.2):
//!
//! ```text
//! Φ = [1 Δt −Δt²/2; 0 1 −Δt; 0 0 1],   Q = N_a² [Δt³/3 Δt²/2 0; Δt²/2 Δt 0; 0 0 0] + N_b² Δt e3e3ᵀ
//! ```
//!
//! The axes decouple because the accelerometer noise is isotropic and the position sensors
//! (mocap, GPS horizontal/vertical, baro) measure NED axes. The bias is physically a body-frame
//! quantity; the estimator stores it in FRD and hands each axis its NED component, so the bias
//! follows the vehicle through rotations (the per-axis bias covariances are equal whenever the
//! axes see equal measurements, which makes that rotation consistent).

use nalgebra::{Matrix3, Vector3};

/// A correction of the position filter's state (NED).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosCorrection {
    /// Position change [m].
    pub dp_ned: Vector3<f64>,
    /// Velocity change [m/s].
    pub dv_ned: Vector3<f64>,
    /// Accelerometer bias change [m/s²], NED components.
    pub dbias_ned: Vector3<f64>,
}

impl PosCorrection {
    /// No change.
    pub fn zero() -> Self {
        Self {
            dp_ned: Vector3::zeros(),
            dv_ned: Vector3::zeros(),
            dbias_ned: Vector3::zeros(),
        }
    }
}

/// The outcome of an innovation gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InnovationTest {
    /// Normalised innovation `zᵢ²/sᵢ` per axis (0 on axes not measured).
    pub ratio: Vector3<f64>,
    /// The summed ratio is within gate² × (axes measured).
    pub passed: bool,
}

/// Per-axis (p, v, b) covariances.
#[derive(Debug, Clone)]
pub struct PositionFilter {
    /// Position [m], NED.
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    cov: [Matrix3<f64>; 3],
}

impl PositionFilter {
    /// Start at `p_ned`, `v_ned` with the given 1σ (position, velocity, bias).
    pub fn new(p_ned: Vector3<f64>, v_ned: Vector3<f64>, sigma: Vector3<f64>) -> Self {
        let c = Matrix3::from_diagonal(&sigma.component_mul(&sigma));
        Self {
            p_ned,
            v_ned,
            cov: [c; 3],
        }
    }

    /// Set position (and optionally velocity) on axis `axis` with new 1σ; cross terms cleared.
    pub fn reset_axis(&mut self, axis: usize, p: f64, p_sigma: f64, v: Option<(f64, f64)>) {
        let c = &mut self.cov[axis];
        self.p_ned[axis] = p;
        for j in 0..3 {
            c[(0, j)] = 0.0;
            c[(j, 0)] = 0.0;
        }
        c[(0, 0)] = p_sigma * p_sigma;
        if let Some((v, v_sigma)) = v {
            self.v_ned[axis] = v;
            for j in 0..3 {
                c[(1, j)] = 0.0;
                c[(j, 1)] = 0.0;
            }
            c[(1, 1)] = v_sigma * v_sigma;
        }
    }

    /// Integrate the NED acceleration `a_ned` (bias already removed) over `dt_s`.
    pub fn propagate(&mut self, a_ned: &Vector3<f64>, dt_s: f64, accel_density: f64, bias_rw: f64) {
        let dt = dt_s;
        self.p_ned += self.v_ned * dt + a_ned * (0.5 * dt * dt);
        self.v_ned += a_ned * dt;
        let phi = Matrix3::new(1.0, dt, -0.5 * dt * dt, 0.0, 1.0, -dt, 0.0, 0.0, 1.0);
        let qa = accel_density * accel_density;
        let q = Matrix3::new(
            qa * dt * dt * dt / 3.0,
            qa * dt * dt / 2.0,
            0.0,
            qa * dt * dt / 2.0,
            qa * dt,
            0.0,
            0.0,
            0.0,
            bias_rw * bias_rw * dt,
        );
        for c in &mut self.cov {
            *c = phi * *c * phi.transpose() + q;
        }
    }

    /// Fuse a measurement of every axis, `z_i ≈ hᵀ (δp_i, δv_i, δb_i) + v_i`, `v_i ~ N(0, r_i)`
    /// (the same row `h` on each axis, e.g. a delayed position `[1, −Δ, −Δ²/2]`). `axes` masks
    /// the axes measured. Refused (None) when the summed normalised innovation exceeds
    /// `gate_sigma`² × (axes measured).
    ///
    /// Axes whose `learn_bias` is false do not move their bias (a Schmidt "consider" update:
    /// its gain is zeroed and the covariance updated in Joseph form so it stays consistent).
    /// Without an attitude reference a horizontal accelerometer bias cannot be told from a tilt,
    /// and two filters correcting the same unobservable direction would random-walk.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        z: &Vector3<f64>,
        h: &Vector3<f64>,
        r: &Vector3<f64>,
        axes: [bool; 3],
        learn_bias: [bool; 3],
        gate_sigma: f64,
    ) -> Option<PosCorrection> {
        if !self.innovation_test(z, h, r, axes, gate_sigma)?.passed {
            return None;
        }
        let mut ph = [Vector3::zeros(); 3];
        let mut s = [0.0; 3];
        for i in (0..3).filter(|&i| axes[i]) {
            ph[i] = self.cov[i] * h;
            s[i] = h.dot(&ph[i]) + r[i];
        }
        let mut c = PosCorrection::zero();
        for i in (0..3).filter(|&i| axes[i]) {
            let mut k = ph[i] / s[i];
            if learn_bias[i] {
                self.cov[i] -= k * ph[i].transpose();
            } else {
                k.z = 0.0;
                let a = Matrix3::identity() - k * h.transpose();
                self.cov[i] = a * self.cov[i] * a.transpose() + k * k.transpose() * r[i];
            }
            let t = self.cov[i].transpose();
            self.cov[i] = (self.cov[i] + t) * 0.5;
            let dx = k * z[i];
            c.dp_ned[i] = dx.x;
            c.dv_ned[i] = dx.y;
            c.dbias_ned[i] = dx.z;
        }
        self.p_ned += c.dp_ned;
        self.v_ned += c.dv_ned;
        Some(c)
    }

    /// The innovation test of [`PositionFilter::update`] without the update: per-axis normalised
    /// innovations `zᵢ²/sᵢ` (0 on axes not measured) and whether their sum passes the gate.
    /// None for a degenerate measurement (non-finite, or a non-positive innovation variance).
    pub fn innovation_test(
        &self,
        z: &Vector3<f64>,
        h: &Vector3<f64>,
        r: &Vector3<f64>,
        axes: [bool; 3],
        gate_sigma: f64,
    ) -> Option<InnovationTest> {
        let mut ratio = Vector3::zeros();
        let mut n = 0.0;
        for i in (0..3).filter(|&i| axes[i]) {
            let s = h.dot(&(self.cov[i] * h)) + r[i];
            if s.is_nan() || s <= 0.0 || !z[i].is_finite() {
                return None;
            }
            ratio[i] = z[i] * z[i] / s;
            n += 1.0;
        }
        let nis = ratio.sum();
        if n == 0.0 || !nis.is_finite() {
            return None;
        }
        Some(InnovationTest {
            ratio,
            passed: nis <= gate_sigma * gate_sigma * n,
        })
    }

    /// Position 1σ per axis [m].
    pub fn pos_sigma_m(&self) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.cov[i][(0, 0)].max(0.0).sqrt())
    }

    /// Velocity 1σ per axis [m/s].
    pub fn vel_sigma_m_s(&self) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.cov[i][(1, 1)].max(0.0).sqrt())
    }

    /// Accelerometer bias 1σ per NED axis [m/s²].
    pub fn bias_sigma_m_s2(&self) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.cov[i][(2, 2)].max(0.0).sqrt())
    }

    /// Whether the state and covariance are finite (a numerical guard).
    pub fn is_finite(&self) -> bool {
        self.p_ned
            .iter()
            .chain(self.v_ned.iter())
            .all(|v| v.is_finite())
            && self.cov.iter().all(|c| c.iter().all(|v| v.is_finite()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_on_a_constant_bias() {
        // True: at rest with an unmodelled 0.2 m/s² bias on every axis; measured p = 0.
        let mut f = PositionFilter::new(
            Vector3::zeros(),
            Vector3::zeros(),
            Vector3::new(0.1, 0.1, 0.5),
        );
        let mut bias = Vector3::zeros();
        let dt = 0.004;
        for k in 0..5000 {
            let a = Vector3::repeat(0.2) - bias;
            f.propagate(&a, dt, 0.01, 1e-3);
            if k % 3 == 0 {
                let h = Vector3::new(1.0, 0.0, 0.0);
                let c = f
                    .update(
                        &-f.p_ned,
                        &h,
                        &Vector3::repeat(1e-6),
                        [true; 3],
                        [true; 3],
                        5.0,
                    )
                    .expect("accepted");
                bias += c.dbias_ned;
            }
        }
        assert!((bias - Vector3::repeat(0.2)).norm() < 0.01, "{bias}");
        assert!(f.p_ned.norm() < 1e-3 && f.v_ned.norm() < 1e-2);
    }

    #[test]
    fn gate_refuses_outliers() {
        let mut f = PositionFilter::new(
            Vector3::zeros(),
            Vector3::zeros(),
            Vector3::new(0.01, 0.1, 0.1),
        );
        let h = Vector3::new(1.0, 0.0, 0.0);
        assert!(
            f.update(
                &Vector3::new(1.0, 0.0, 0.0),
                &h,
                &Vector3::repeat(1e-6),
                [true; 3],
                [true; 3],
                5.0
            )
            .is_none()
        );
        assert!(
            f.update(
                &Vector3::new(0.01, 0.0, 0.0),
                &h,
                &Vector3::repeat(1e-6),
                [true; 3],
                [true; 3],
                5.0
            )
            .is_some()
        );
    }
}
