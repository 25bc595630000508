//! Rotor geometry (DESIGN §2), precomputed once so the physics step only multiplies.
//!
//! Rotors as numbered in the thesis (index 0..5 = rotor 1..6): 1 on +x, 2 on −y, 3 on −x,
//! 4 on +y, 5 on the top arm (−z), 6 on the bottom arm (+z). At shaft angle δ = 0 rotors 1–4
//! thrust up (−z) and rotors 5–6 thrust forward (+x). Positive δ is right-handed about the
//! outward arm axis a_i, so the thrust direction is n_i(δ) = cos δ e1_i + sin δ e2_i with
//! e2_i = a_i × e1_i:
//!
//! | rotor | a_i | e1_i | e2_i | s_i |
//! |---|---|---|---|---|
//! | 1 | +x | −z | +y | +1 |
//! | 2 | −y | −z | +x | −1 |
//! | 3 | −x | −z | −y | +1 |
//! | 4 | +y | −z | −x | −1 |
//! | 5 | −z | +x | −y | +1 |
//! | 6 | +z | +x | +y | −1 |
//!
//! Spin convention (the same as `autopilot::model::geometry::SPIN`): s_i = +1 means the
//! propeller spins right-handed about its thrust direction n_i, so its angular velocity is
//! +ω_i n_i and its drag reaction torque on the body is −κ f_i n_i; s_i = −1 the opposite.
//! Opposite rotors 1/3 and 2/4 share a direction and the two pairs are opposed (as on a plus
//! quadrotor), so the four hover rotors cancel in yaw at δ = 0; rotors 5 and 6 (both thrusting
//! +x at δ = 0) counter-rotate.

use nalgebra::Vector3;

/// Number of rotors.
pub const ROTORS: usize = 6;

/// Spin directions s_i of rotors 1..6 (see the module docs).
pub const SPIN: [f64; ROTORS] = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0];

/// Outward arm axes a_i (unit, FRD) of rotors 1..6.
pub const ARM_AXES_FRD: [[f64; 3]; ROTORS] = [
    [1.0, 0.0, 0.0],
    [0.0, -1.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, -1.0],
    [0.0, 0.0, 1.0],
];

/// Zero-angle thrust directions e1_i (unit, FRD) of rotors 1..6.
pub const ZERO_DIRS_FRD: [[f64; 3]; ROTORS] = [
    [0.0, 0.0, -1.0],
    [0.0, 0.0, -1.0],
    [0.0, 0.0, -1.0],
    [0.0, 0.0, -1.0],
    [1.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
];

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
