//! Rotor geometry (DESIGN §2), precomputed once so the physics step only multiplies.
//!
//! The rotor table (numbering, arm axes a_i, zero-angle directions e1_i, spins s_i) is the
//! vehicle contract's ([`vehicle_contract::rotors`], where the table and the spin convention are
//! documented); here it becomes per-rotor vectors: n_i(δ) = cos δ e1_i + sin δ e2_i with
//! e2_i = a_i × e1_i, hub d·a_i.

use nalgebra::Vector3;

/// The rotor table is the vehicle contract's, shared with the autopilot.
pub use vehicle_contract::rotors::{ARM_AXES_FRD, ROTORS, SPIN, ZERO_DIRS_FRD};

/// Geometry of one rotor, FRD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorGeometry {
    /// Outward arm axis a_i (unit).
    pub arm_axis_frd: Vector3<f64>,
    /// Thrust direction at δ = 0, e1_i (unit).
    pub e1_frd: Vector3<f64>,
    /// Thrust direction at δ = +90°, e2_i = a_i × e1_i (unit).
    pub e2_frd: Vector3<f64>,
    /// Hub position d·a_i [m] from the body origin.
    pub hub_frd_m: Vector3<f64>,
    /// Spin direction s_i (±1).
    pub spin: f64,
}

impl RotorGeometry {
    /// Thrust direction n_i(δ) from cos δ and sin δ.
    #[inline]
    pub fn thrust_dir_frd(&self, cos_d: f64, sin_d: f64) -> Vector3<f64> {
        self.e1_frd * cos_d + self.e2_frd * sin_d
    }

    /// a_i × n_i(δ) = cos δ e2_i − sin δ e1_i (the direction n moves as δ increases).
    #[inline]
    pub fn arm_cross_dir_frd(&self, cos_d: f64, sin_d: f64) -> Vector3<f64> {
        self.e2_frd * cos_d - self.e1_frd * sin_d
    }
}

/// The six rotors' geometry for one arm length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Per-rotor geometry, index 0..5 = rotor 1..6.
    pub rotors: [RotorGeometry; ROTORS],
    /// Arm length d [m].
    pub arm_length_m: f64,
}

impl Geometry {
    /// Geometry with arm length `arm_length_m` [m].
    pub fn new(arm_length_m: f64) -> Self {
        let rotors = std::array::from_fn(|i| {
            let a = Vector3::from(ARM_AXES_FRD[i]);
            let e1 = Vector3::from(ZERO_DIRS_FRD[i]);
            RotorGeometry {
                arm_axis_frd: a,
                e1_frd: e1,
                e2_frd: a.cross(&e1),
                hub_frd_m: a * arm_length_m,
                spin: SPIN[i],
            }
        });
        Self {
            rotors,
            arm_length_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_in_module_doc_matches_the_cross_products() {
        let g = Geometry::new(0.35);
        let e2 = [
            [0., 1., 0.],
            [1., 0., 0.],
            [0., -1., 0.],
            [-1., 0., 0.],
            [0., -1., 0.],
            [0., 1., 0.],
        ];
        for (r, e) in g.rotors.iter().zip(e2) {
            assert_eq!(r.e2_frd, Vector3::from(e));
            for k in 0..8 {
                let (s, c) = (f64::from(k) * 0.9).sin_cos();
                let n = r.thrust_dir_frd(c, s);
                assert!(n.dot(&r.arm_axis_frd).abs() < 1e-15);
                assert!((r.arm_axis_frd.cross(&n) - r.arm_cross_dir_frd(c, s)).norm() < 1e-15);
            }
        }
        // Opposite rotors share a spin, adjacent ones are opposed, 5 and 6 counter-rotate.
        assert_eq!(SPIN[0], SPIN[2]);
        assert_eq!(SPIN[1], SPIN[3]);
        assert_eq!(SPIN[0], -SPIN[1]);
        assert_eq!(SPIN[4], -SPIN[5]);
    }
}
