//! Rotor geometry (DESIGN §2): arm axes, zero-angle thrust directions and spin directions.
//!
//! Rotors as numbered in the thesis (index 0..5 = rotor 1..6): 1 on +x, 2 on −y, 3 on −x,
//! 4 on +y, 5 on the top arm (−z), 6 on the bottom arm (+z). At δ = 0 rotors 1–4 thrust up
//! (−z) and rotors 5–6 thrust forward (+x). Positive δ is right-handed about the outward arm
//! axis a_i, so n_i(δ) = cos δ e1_i + sin δ e2_i with e2_i = a_i × e1_i:
//!
//! | rotor | a_i | e1_i | e2_i |
//! |---|---|---|---|
//! | 1 | +x | −z | +y |
//! | 2 | −y | −z | +x |
//! | 3 | −x | −z | −y |
//! | 4 | +y | −z | −x |
//! | 5 | −z | +x | −y |
//! | 6 | +z | +x | +y |

use nalgebra::Vector3;

use crate::types::ROTORS;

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

/// Spin directions s_i of rotors 1..6: counter-rotating pairs (1,3), (2,4), (5,6).
///
/// s_i = +1 means the propeller's reaction (drag) torque on the body is −κ f_i n_i, i.e. the
/// propeller spins right-handed about its thrust direction n_i; s_i = −1 the opposite.
pub const SPIN: [f64; ROTORS] = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0];

/// Arm axis a_i of rotor `i` (0-based; out-of-range indices wrap, so this never panics).
pub fn arm_axis_frd(i: usize) -> Vector3<f64> {
    Vector3::from(ARM_AXES_FRD[i % ROTORS])
}

/// Zero-angle thrust direction e1_i of rotor `i` (0-based).
pub fn zero_dir_frd(i: usize) -> Vector3<f64> {
    Vector3::from(ZERO_DIRS_FRD[i % ROTORS])
}

/// Second in-plane direction e2_i = a_i × e1_i of rotor `i` (0-based).
pub fn quarter_dir_frd(i: usize) -> Vector3<f64> {
    arm_axis_frd(i).cross(&zero_dir_frd(i))
}

/// Spin direction s_i of rotor `i` (0-based).
pub fn spin(i: usize) -> f64 {
    SPIN[i % ROTORS]
}

/// Thrust direction n_i(δ) = cos δ e1_i + sin δ e2_i of rotor `i` at shaft angle `shaft_rad`.
pub fn thrust_dir_frd(i: usize, shaft_rad: f64) -> Vector3<f64> {
    let (s, c) = shaft_rad.sin_cos();
    zero_dir_frd(i) * c + quarter_dir_frd(i) * s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_in_module_doc_matches_the_cross_products() {
        let e2 = [
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        for (i, e) in e2.iter().enumerate() {
            assert!(
                (quarter_dir_frd(i) - Vector3::from(*e)).norm() < 1e-15,
                "rotor {}",
                i + 1
            );
            // Thrust is perpendicular to the arm at every angle.
            for k in 0..8 {
                let n = thrust_dir_frd(i, f64::from(k) * 0.9);
                assert!(n.dot(&arm_axis_frd(i)).abs() < 1e-15);
                assert!((n.norm() - 1.0).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn positive_angle_is_right_handed_about_the_arm() {
        // A small positive rotation about a_i moves e1 towards a_i × e1.
        for i in 0..ROTORS {
            let d = 1e-6;
            let dn = (thrust_dir_frd(i, d) - thrust_dir_frd(i, 0.0)) / d;
            let expected = arm_axis_frd(i).cross(&zero_dir_frd(i));
            assert!((dn - expected).norm() < 1e-5);
        }
    }
}
