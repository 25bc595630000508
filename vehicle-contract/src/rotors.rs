//! The rotor table (DESIGN §2): numbering, arm axes, zero-angle thrust directions, spins.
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
//! Spin: s_i = +1 means the propeller spins right-handed about its thrust direction n_i, so its
//! drag reaction torque on the body is −κ f_i n_i; s_i = −1 the opposite. Counter-rotating
//! pairs (1,3), (2,4), (5,6): opposite rotors 1/3 and 2/4 share a direction and the two pairs are
//! opposed (as on a plus quadrotor), so the four hover rotors cancel in yaw at δ = 0.

/// Number of rotors.
pub const ROTORS: usize = 6;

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

/// Spin directions s_i of rotors 1..6 (see the module docs).
pub const SPIN: [f64; ROTORS] = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0];

/// The rotor on the opposite arm of each rotor (0-based): 1↔3, 2↔4, 5↔6.
pub const OPPOSITE: [usize; ROTORS] = [2, 3, 0, 1, 5, 4];

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn the_table_in_the_docs_is_the_constants() {
        let e2 = [
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        for i in 0..ROTORS {
            let a = Vector3::from(ARM_AXES_FRD[i]);
            let e1 = Vector3::from(ZERO_DIRS_FRD[i]);
            assert_eq!(a.cross(&e1), Vector3::from(e2[i]), "rotor {}", i + 1);
            assert_eq!(a.dot(&e1), 0.0);
            let o = OPPOSITE[i];
            assert_eq!(OPPOSITE[o], i);
            assert_eq!(
                Vector3::from(ARM_AXES_FRD[o]),
                -a,
                "rotor {} opposite",
                i + 1
            );
            if i < 4 {
                assert_eq!(SPIN[o], SPIN[i], "opposite horizontal arms share a spin");
            }
        }
        assert_eq!(SPIN[4], -SPIN[5], "rotors 5 and 6 counter-rotate");
    }
}
