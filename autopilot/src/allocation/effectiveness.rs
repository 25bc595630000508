//! The constant effectiveness matrix of the decomposition allocation and its pseudo-inverses.
//!
//! Kamel et al. 2018 (Voliro, DOI 10.1109/MRA.2018.2866758), as PX4's
//! `ActuatorEffectivenessTiltingMultirotor` (PR #26879): rotor i's force f_i n_i(δ_i) is split
//! into u_i = f_i (cos δ_i, sin δ_i) along (e1_i, e2_i), so the body wrench is w = A u with a
//! constant 6×12 matrix whose columns are [e; d a_i × e − s_i κ e], e ∈ {e1_i, e2_i}.
//! A⁺ = Aᵀ (A Aᵀ)⁻¹ gives the minimum Σ f_i² solution.
//!
//! Excluding rotors (failed, or being unwound) zeroes their columns; A Aᵀ stays invertible while
//! the remaining columns span R⁶, and the zero rows of Aᵀ keep the excluded rotors at zero
//! force, which is the same solution as deleting the columns. Every exclusion of up to two
//! rotors is precomputed when the allocator is built, so reconfiguration costs nothing at run
//! time.

use nalgebra::{SMatrix, SVector};

use crate::model::{VehicleModel, quarter_dir_frd, zero_dir_frd};
use crate::types::ROTORS;

/// The effectiveness matrix: wrench [F; M] (FRD) = A u.
pub type Effectiveness = SMatrix<f64, 6, { 2 * ROTORS }>;
/// A right pseudo-inverse of [`Effectiveness`].
pub type PseudoInverse = SMatrix<f64, { 2 * ROTORS }, 6>;
/// The 12 virtual inputs u = (u_1c, u_1s, …, u_6c, u_6s) [N].
pub type VirtualInputs = SVector<f64, { 2 * ROTORS }>;

/// Number of exclusion masks with at most two rotors: 1 + 6 + 15.
pub const MASKS: usize = 22;

/// Smallest accepted ratio of the extreme eigenvalues of A Aᵀ for a usable exclusion.
const MIN_CONDITION: f64 = 1e-6;

/// The effectiveness matrix of `model`.
pub fn effectiveness(model: &VehicleModel) -> Effectiveness {
    let mut a = Effectiveness::zeros();
    for i in 0..ROTORS {
        for (k, e) in [zero_dir_frd(i), quarter_dir_frd(i)].iter().enumerate() {
            let t = model.unit_torque_frd(i, e);
            let col = 2 * i + k;
            a.fixed_view_mut::<3, 1>(0, col).copy_from(e);
            a.fixed_view_mut::<3, 1>(3, col).copy_from(&t);
        }
    }
    a
}

/// A with the columns of rotors in `mask` (bit i = rotor i, 0-based) set to zero.
pub fn exclude(a: &Effectiveness, mask: u8) -> Effectiveness {
    let mut out = *a;
    for i in 0..ROTORS {
        if mask & (1 << i) != 0 {
            out.fixed_view_mut::<6, 2>(0, 2 * i).fill(0.0);
        }
    }
    out
}

/// Aᵀ (A Aᵀ)⁻¹ of A with the rotors in `mask` excluded, and the eigenvalue ratio of A Aᵀ;
/// `None` when the remaining rotors do not span the wrench space.
pub fn pseudo_inverse(a: &Effectiveness, mask: u8) -> Option<(PseudoInverse, f64)> {
    let a = exclude(a, mask);
    let aat = a * a.transpose();
    let eig = aat.symmetric_eigenvalues();
    let max = eig.max();
    let min = eig.min();
    // Written to reject NaN as well as small values.
    if max.is_nan() || max <= 0.0 || min.is_nan() || min / max <= MIN_CONDITION {
        return None;
    }
    let chol = aat.cholesky()?;
    Some((a.transpose() * chol.inverse(), min / max))
}

/// Pseudo-inverses for every exclusion of up to two rotors.
#[derive(Debug, Clone, PartialEq)]
pub struct PinvTable {
    pinv: [PseudoInverse; MASKS],
    usable: [bool; MASKS],
    slot: [u8; 64],
}

impl PinvTable {
    /// Precompute all exclusions of `a` with at most two rotors.
    pub fn new(a: &Effectiveness) -> Self {
        let mut t = Self {
            pinv: [PseudoInverse::zeros(); MASKS],
            usable: [false; MASKS],
            slot: [u8::MAX; 64],
        };
        let mut n = 0usize;
        for mask in 0u8..64 {
            if mask.count_ones() <= 2 && n < MASKS {
                t.slot[usize::from(mask)] = n as u8;
                if let Some((p, _)) = pseudo_inverse(a, mask) {
                    t.pinv[n] = p;
                    t.usable[n] = true;
                }
                n += 1;
            }
        }
        t
    }

    /// The pseudo-inverse excluding the rotors in `mask`, if precomputed and well conditioned.
    pub fn get(&self, mask: u8) -> Option<&PseudoInverse> {
        let s = usize::from(*self.slot.get(usize::from(mask))?);
        if s < MASKS && self.usable[s] {
            Some(&self.pinv[s])
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_single_and_pair_exclusion_is_usable() {
        let a = effectiveness(&VehicleModel::default());
        let t = PinvTable::new(&a);
        for mask in 0u8..64 {
            if mask.count_ones() <= 2 {
                let p = t.get(mask).unwrap_or_else(|| panic!("mask {mask:06b}"));
                let id = exclude(&a, mask) * p;
                assert!((id - SMatrix::<f64, 6, 6>::identity()).norm() < 1e-9);
            } else {
                assert!(t.get(mask).is_none());
            }
        }
    }
}
