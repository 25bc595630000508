//! Allocator configuration and its parameter names.

use crate::control::{GainError, GainSpec};

/// Which allocation runs in the tick (ALLOC_METHOD).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AllocMethod {
    /// 0: the decomposition pseudo-inverse with the physical heuristics of `allocator.rs`
    /// (the baseline).
    Pinv,
    /// 1: the differential allocation of `differential.rs`: thrust and shaft increments solved
    /// as a box QP inside each servo's rate and travel. Falls back to the baseline while a
    /// rotor is failed, a servo stuck or a direction held.
    Differential,
}

impl AllocMethod {
    /// The parameter value (0, 1).
    pub fn code(self) -> f64 {
        match self {
            AllocMethod::Pinv => 0.0,
            AllocMethod::Differential => 1.0,
        }
    }
}

/// Allocator configuration (the physical part after the pseudo-inverse).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllocatorConfig {
    /// Allocation method (ALLOC_METHOD). Default [`AllocMethod::Pinv`]: measured in closed
    /// loop (allocation module docs), the differential method does not yet fly the flips as
    /// well as the baseline.
    pub method: AllocMethod,
    /// Differential allocation: least thrust of a working rotor [N] (ALLOC_F_MIN). A rotor
    /// that never reaches zero thrust never meets the atan2 singularity: its direction turns
    /// continuously at the servo rate instead of jumping half a turn. Default 1 N.
    pub diff_f_min_n: f64,
    /// Differential allocation: weight of the torque error against the force error
    /// [1/m²] (ALLOC_W_TRQ): attitude priority. Default 10 (closed loop, flips_x/flips_y at
    /// 45°/s, seed 11: 100 loses the force, 0.5–1.2 m; 3 loses attitude, 44°; 10 flies
    /// 10–12 mm RMS).
    pub diff_w_torque: f64,
    /// Differential allocation: weight pulling each rotor's force toward its share of the
    /// pseudo-inverse solution (ALLOC_W_PULL; null space: efficiency, shafts toward their
    /// targets and unwound branches). Default 0.02.
    pub diff_w_pull: f64,
    /// Differential allocation: a shaft whose target is more than 120° away waits this long
    /// before it swings [s] (ALLOC_SWING_T): a reversed demand that does not last is met by the
    /// rotors that can meet it now. Default 0.2 s.
    pub diff_swing_s: f64,
    /// Below this demanded rotor force [N] the shaft angle is held (atan2 is ill-defined near
    /// zero force). Default 0.5 N (1.5% of maximum thrust).
    pub hold_thrust_n: f64,
    /// Margin inside the servo travel limit [rad] that commands never cross. Default 5°.
    pub travel_margin_rad: f64,
    /// |δ| beyond which a rotor is unwound through the null space [rad]. Default 190°.
    pub unwind_start_rad: f64,
    /// Time to fade a rotor out of the allocation before it unwinds [s]. Default 0.15 s.
    pub unwind_ramp_s: f64,
    /// Angle error below which an unwinding rotor is back on normal tracking [rad]. Default 15°.
    pub rejoin_tol_rad: f64,
    /// Shaft-to-target misalignment up to which a rotor keeps its full allocation weight [rad].
    /// Default 10°.
    pub align_full_rad: f64,
    /// Misalignment from which a rotor has the minimum weight [rad]. Default 45° (beyond it a
    /// rotor pushes sideways as much as along its target).
    pub align_zero_rad: f64,
    /// Minimum allocation weight of a misaligned rotor; 1 disables the weighting (pure
    /// decomposition with projection). Default 0.01.
    pub min_weight: f64,
    /// Give up unwinding after this long and rejoin anyway [s]. Default 3 s.
    pub unwind_timeout_s: f64,
    /// An unwind starts only if the other rotors then need at most this fraction of maximum
    /// thrust. Default 0.85.
    pub unwind_max_load: f64,
    /// Two branches whose distances differ by less than this [rad] count as equally near; the
    /// one with the smaller |δ| wins (unwinds on 180° reversals). Default 20°.
    pub tie_band_rad: f64,
    /// Largest step between the shaft's current angle and its command [rad]. Default 60°.
    pub max_step_rad: f64,
    /// Residual passes handing the projection error of misaligned shafts to the others
    /// (0 = plain projection). Default 2.
    pub residual_passes: u8,
}

impl Default for AllocatorConfig {
    fn default() -> Self {
        Self {
            method: AllocMethod::Pinv,
            diff_f_min_n: 1.0,
            diff_w_torque: 10.0,
            diff_w_pull: 0.02,
            diff_swing_s: 0.2,
            hold_thrust_n: 0.5,
            travel_margin_rad: 5f64.to_radians(),
            unwind_start_rad: 190f64.to_radians(),
            unwind_ramp_s: 0.15,
            rejoin_tol_rad: 15f64.to_radians(),
            align_full_rad: 10f64.to_radians(),
            align_zero_rad: 45f64.to_radians(),
            min_weight: 0.01,
            unwind_timeout_s: 3.0,
            unwind_max_load: 0.85,
            tie_band_rad: 20f64.to_radians(),
            max_step_rad: 60f64.to_radians(),
            residual_passes: 2,
        }
    }
}

/// The allocator's parameters (angles in radians). Defaults are `AllocatorConfig::default()`.
pub const ALLOCATOR_PARAMS: [GainSpec; 18] = [
    spec(
        "ALLOC_METHOD",
        "",
        0.0,
        1.0,
        "Allocation: 0 pseudo-inverse, 1 differential QP",
    ),
    spec(
        "ALLOC_F_MIN",
        "N",
        0.0,
        10.0,
        "Differential: least thrust of a rotor",
    ),
    spec(
        "ALLOC_W_TRQ",
        "1/m^2",
        1.0,
        10000.0,
        "Differential: torque error weight",
    ),
    spec(
        "ALLOC_W_PULL",
        "",
        0.0,
        10.0,
        "Differential: pull toward the pinv shares",
    ),
    spec(
        "ALLOC_SWING_T",
        "s",
        0.0,
        2.0,
        "Differential: wait before a >120 deg swing",
    ),
    spec(
        "CA_HOLD_THR",
        "N",
        0.0,
        10.0,
        "Hold shaft angle below this rotor force",
    ),
    spec(
        "CA_TRAV_MRG",
        "rad",
        0.0,
        1.0,
        "Margin inside the servo travel limit",
    ),
    spec(
        "CA_UNW_START",
        "rad",
        3.2,
        6.0,
        "Unwind a shaft beyond this angle",
    ),
    spec(
        "CA_UNW_RAMP",
        "s",
        0.0,
        1.0,
        "Rotor fade time for unwinding",
    ),
    spec(
        "CA_UNW_REJOIN",
        "rad",
        0.01,
        1.0,
        "Unwind done within this angle",
    ),
    spec(
        "CA_ALIGN_FULL",
        "rad",
        0.0,
        1.5,
        "Full weight up to this shaft misalignment",
    ),
    spec(
        "CA_ALIGN_ZERO",
        "rad",
        0.1,
        3.2,
        "Minimum weight from this misalignment",
    ),
    spec(
        "CA_MIN_W",
        "",
        0.001,
        1.0,
        "Minimum rotor weight (1 = no weighting)",
    ),
    spec("CA_UNW_TMO", "s", 0.5, 10.0, "Unwind timeout"),
    spec(
        "CA_UNW_LOAD",
        "",
        0.1,
        1.0,
        "Max load of other rotors to start an unwind",
    ),
    spec(
        "CA_TIE_BAND",
        "rad",
        0.0,
        1.5,
        "Branch tie band (prefer smaller angle)",
    ),
    spec(
        "CA_SRV_STEP",
        "rad",
        0.05,
        6.3,
        "Max shaft command step from current angle",
    ),
    spec(
        "CA_RESID_PASS",
        "",
        0.0,
        4.0,
        "Residual passes for misaligned shafts (integer)",
    ),
];

const fn spec(
    name: &'static str,
    unit: &'static str,
    min: f64,
    max: f64,
    description: &'static str,
) -> GainSpec {
    GainSpec {
        name,
        unit,
        min,
        max,
        description,
    }
}

impl AllocatorConfig {
    fn field_mut(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "CA_HOLD_THR" => &mut self.hold_thrust_n,
            "CA_TRAV_MRG" => &mut self.travel_margin_rad,
            "CA_UNW_START" => &mut self.unwind_start_rad,
            "CA_UNW_RAMP" => &mut self.unwind_ramp_s,
            "CA_UNW_REJOIN" => &mut self.rejoin_tol_rad,
            "CA_ALIGN_FULL" => &mut self.align_full_rad,
            "CA_ALIGN_ZERO" => &mut self.align_zero_rad,
            "CA_MIN_W" => &mut self.min_weight,
            "CA_UNW_TMO" => &mut self.unwind_timeout_s,
            "CA_UNW_LOAD" => &mut self.unwind_max_load,
            "CA_TIE_BAND" => &mut self.tie_band_rad,
            "CA_SRV_STEP" => &mut self.max_step_rad,
            "ALLOC_F_MIN" => &mut self.diff_f_min_n,
            "ALLOC_W_TRQ" => &mut self.diff_w_torque,
            "ALLOC_W_PULL" => &mut self.diff_w_pull,
            "ALLOC_SWING_T" => &mut self.diff_swing_s,
            _ => return None,
        })
    }

    /// The value of parameter `name` (one of [`ALLOCATOR_PARAMS`]).
    pub fn get(&self, name: &str) -> Option<f64> {
        if name == "CA_RESID_PASS" {
            return Some(f64::from(self.residual_passes));
        }
        if name == "ALLOC_METHOD" {
            return Some(self.method.code());
        }
        let mut c = *self;
        c.field_mut(name).map(|v| *v)
    }

    /// Set parameter `name` to `value` if it is finite and inside the parameter's range.
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), GainError> {
        let spec = ALLOCATOR_PARAMS
            .iter()
            .find(|s| s.name == name)
            .ok_or(GainError::Unknown)?;
        if !value.is_finite() || value < spec.min || value > spec.max {
            return Err(GainError::OutOfRange {
                min: spec.min,
                max: spec.max,
            });
        }
        if name == "ALLOC_METHOD" {
            // Integer parameter: 0 or 1 (range checked above).
            self.method = if value.round() >= 1.0 {
                AllocMethod::Differential
            } else {
                AllocMethod::Pinv
            };
            return Ok(());
        }
        if name == "CA_RESID_PASS" {
            // Integer parameter: round to the nearest count (range checked above).
            self.residual_passes = value.round() as u8;
            return Ok(());
        }
        let field = self.field_mut(name).ok_or(GainError::Unknown)?;
        *field = value;
        Ok(())
    }

    /// Every parameter finite and inside its range.
    pub fn is_valid(&self) -> bool {
        ALLOCATOR_PARAMS
            .iter()
            .all(|s| self.get(s.name).is_some_and(|v| v >= s.min && v <= s.max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_map_to_fields() {
        let c = AllocatorConfig::default();
        assert!(c.is_valid());
        for s in ALLOCATOR_PARAMS {
            assert!(s.name.len() <= 16);
            let mut d = c;
            let mut probe = s.min + 0.37 * (s.max - s.min);
            if s.name == "CA_RESID_PASS" {
                probe = 1.0;
            }
            if s.name == "ALLOC_METHOD" {
                probe = 1.0;
            }
            d.set(s.name, probe).expect("in range");
            assert_eq!(d.get(s.name), Some(probe));
            assert_ne!(d, c, "{}", s.name);
            assert!(d.set(s.name, f64::INFINITY).is_err());
        }
    }
}
