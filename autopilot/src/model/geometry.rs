//! Rotor geometry (DESIGN §2): arm axes, zero-angle thrust directions and spin directions, from
//! the vehicle contract's rotor table ([`vehicle_contract::rotors`], where the table and its
//! conventions are documented), as the vectors the model and the allocation use:
//! n_i(δ) = cos δ e1_i + sin δ e2_i with e2_i = a_i × e1_i.

use nalgebra::Vector3;

use crate::types::ROTORS;

/// The rotor table (arm axes, zero-angle directions, spins) is the vehicle contract's, shared
/// with the simulator.
pub use vehicle_contract::rotors::{ARM_AXES_FRD, SPIN, ZERO_DIRS_FRD};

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
    fn thrust_is_a_unit_vector_perpendicular_to_the_arm_at_every_angle() {
        // The table itself is checked where it is written (vehicle_contract::rotors).
        for i in 0..ROTORS {
            for k in 0..8 {
                let n = thrust_dir_frd(i, f64::from(k) * 0.9);
                assert!(n.dot(&arm_axis_frd(i)).abs() < 1e-15, "rotor {}", i + 1);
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
