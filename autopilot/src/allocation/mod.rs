//! Control allocation: body wrench → rotor thrusts and shaft angles (DESIGN §5).
//!
//! Stage 1, the decomposition of Kamel et al. 2018 (Voliro; PX4
//! `ActuatorEffectivenessTiltingMultirotor`): a constant 6×12 effectiveness matrix computed from
//! the geometry ([`effectiveness`]), u = A⁺ w, f_i = ‖u_i‖, δ_i = atan2(u_i,s, u_i,c).
//!
//! Stage 2, the physical part ([`Allocator::allocate`]), for the failure modes of
//! control_literature §1.1 "What fails" and §4.4:
//! - **alignment weighting**: each rotor's share is weighted by how well its shaft points along
//!   its unweighted direction, u = C Aᵀ(A C Aᵀ)⁻¹ w (exact, precomputed per-rotor Gram
//!   matrices, one 6×6 Cholesky). A shaft swinging through a 180° reversal (its demand passed
//!   through zero, the atan2 singularity) or unwinding hands its share to the others instead
//!   of pushing the wrong way. With all shafts aligned the precomputed A⁺ is used as is;
//! - **attitude-priority saturation**: the torque part of u is kept (scaled only if it alone
//!   exceeds a rotor's maximum), then the force part is scaled by the exact largest factor
//!   that keeps every rotor within f_max;
//! - **hold** the shaft angle when a rotor's demand is near zero;
//! - **branches**: the target angle is the branch nearest the previous one within the travel
//!   limit, with ties on 180° reversals going to the smaller |δ|;
//! - **null-space unwind**: a rotor past the unwind angle (same-direction flips add 360° each)
//!   is faded out of the allocation when the others can take its share. The start is checked
//!   by predicting the achieved wrench, and the opposite-arm partner must be in. Its shaft then
//!   swings one turn back toward zero and it fades in as it aligns. Opposite-arm pairs unwind
//!   together, which keeps the remaining allocation symmetric. The ±360° cable wrap is never
//!   reached;
//! - **servo awareness**: a servo model (first order + rate limit, exact step) predicts the
//!   shaft angles when no measurement is given, the command step is limited, and a rate lead
//!   τ·δ̇ removes the steady tracking lag;
//! - **thrust along the actual shaft**, f_cmd = max(0, u_iᵀ n_i(δ_meas)), followed by residual
//!   passes that hand the part a misaligned shaft cannot give to the others; the achieved
//!   wrench and the saturation flags go back to the controller (anti-windup);
//! - **one failed rotor**: its columns are dropped (6×10 pseudo-inverse, precomputed);
//! - **one stuck servo** ([`StuckServo`]): its rotor keeps one column along the measured
//!   shaft direction with the minimum-effort thrust, the rest is allocated as with that rotor
//!   failed (`stuck.rs`); the same holds a failed rotor's partner in direction for a moment,
//!   so that it lifts instead of flipping while the others swing into their new positions.
//!
//! Limits (measured in `tests/allocation_flips.rs` and `tests/smc_closed_loop.rs`, 300°/s
//! servos): continuous flips at 45°/s about any axis keep the wrench within 1–2 % RMS and fly
//! within millimetres and tenths of a degree. At 90°/s the unwinds overlap the 180° reversals:
//! about body axes tracking degrades to centimetres and several degrees but stays controlled;
//! about oblique axes the wrench error (≈ 25 % RMS, peaks near 100 %) is beyond what the
//! controller can absorb. The travel limit holds in every case. Faster flips need the
//! rate-aware differential/QP allocation of control_literature §6 (Cuniato 2024, MOMAV 2025)
//! or faster servos.
//!
//! **Two methods, one interface** (`ALLOC_METHOD`, [`AllocMethod`]): 0 = the pipeline above
//! (the default), 1 = the differential allocation of `differential.rs` (Cuniato 2024,
//! Allenspach 2020, the rate bound of MOMAV 2025 as a hard box): thrust r_i along the measured
//! shaft and a shaft increment Δδ_i per rotor, one 12-variable box QP per tick (wrench error
//! with torque priority ALLOC_W_TRQ, null-space pull toward the pseudo-inverse shares
//! ALLOC_W_PULL), |Δδ_i| ≤ δ̇_max dt inside the ±360° travel, f_min ≤ r_i ≤ f_max (ALLOC_F_MIN:
//! no rotor passes through zero, so no direction jumps), the servo lag inverted in the command,
//! a far target waiting ALLOC_SWING_T before it swings, at most one unwind at a time. With a
//! failed rotor, a stuck servo or a held direction it falls back to method 0 (that
//! reconfiguration is the baseline's).
//!
//! Measured (h/alloc, issue 12; 2-vCPU shared VM): open loop at 90°/s about x and y the
//! differential method keeps 3 % RMS force error (baseline 8–10 %), peaks 16 % (35–40 %), and
//! 0.37 N·m RMS torque (0.85); a force that reverses costs it ≤ 1 N·m of torque (baseline
//! 8.4 N·m, all four planar rotors at 0 N while their shafts swing). In closed loop it is
//! **not yet better**: `airball batch`, 40 runs, default variations, with ALLOC_W_TRQ 100 it
//! flew 90°/s x/y 2/40 and 4/40 (baseline 2/100, 4/100), the diagonal 0/40 (10/100), and lost
//! the 45°/s x/y flips the baseline flies 100/100; `tests/closed_loop.rs` seed 11 with
//! ALLOC_W_TRQ 10 (the default now): flips_x 10.5 / 67.5 mm, 2.3 / 24.7° (baseline 9.67 /
//! 90.9 mm, 0.21 / 1.35°), flips_y 12.1 / 108 mm (baseline 3.22 / 11.1 mm). Its tick costs
//! 2.0–2.2 µs (criterion, baseline 1.1–1.6 µs), in process ≈ 33 % slower.
//!
//! h/alloc2 (in process, `airball batch`'s default variations, campaign seed 1, no landing):
//! two changes. The achieved wrench it reports to the controller's anti-windup now includes
//! the shaft increments it plans (it was the thrust along last tick's shafts, so every
//! turning shaft looked like an unachieved torque). And when two or more shafts are past the
//! unwind angle with none moving, the farthest unwinds at once, loaded or not, instead of both
//! at the limit together (the opposite pair of a flip about an arm; the 13–37° attitude spikes
//! at the end of the 90°/s flips were two unwinds at once). Pass rates before → after: 90°/s
//! x 3/20 → 2/40, y 10/20 → 0/40, diagonal 0/20 → 25/40, 180°/s z 20/20 → 40/40, oblique
//! tumble 17/20 → 39/40; mean position RMS x 38 → 16 mm, y 28 → 17 mm, diagonal 678 → 22 mm,
//! tumble 13 → 4 mm. The baseline at 20 runs: x 0/20, y 2/20, diagonal 1/20, z 20/20, tumble
//! 9/20. The y flips now fail on 3.4–7° attitude peaks (tolerance 3°), and the 45°/s
//! `flips_x.toml` / `flips_y.toml` fly 17/20 and 19/20 (every other maneuver file 20/20). Open
//! loop at 90°/s about y / x it now gives 4.3 / 4.6 % RMS force, 0.55 / 0.58 N·m RMS torque
//! (more unwinds, each earlier; baseline 8.2 / 9.5 %, 0.87 / 0.85 N·m). So
//! the baseline stays the default; see `tests/allocation_differential.rs`,
//! `tests/allocation_flips.rs` and `tests/allocation_force_reversal.rs`.
//!
//! Pure: no I/O, no clock reads, no heap allocation in [`Allocator::allocate`].

mod allocator;
pub mod config;
mod differential;
pub mod effectiveness;
pub mod shaft;
mod stuck;
mod unwind;

pub use allocator::{Allocator, OPPOSITE};
pub use config::{ALLOCATOR_PARAMS, AllocMethod, AllocatorConfig};
pub use differential::DiffState;
pub use stuck::StuckServo;

use crate::types::{ActuatorOutputs, ROTORS, Wrench};

/// Saturation flag bits, the layout of AIRBALL_SATURATION_FLAGS (mavlink-ext airball.xml).
pub mod saturation {
    /// At least one rotor is at maximum thrust.
    pub const THRUST_MAX: u16 = 1;
    /// At least one shaft servo is rate limited.
    pub const SERVO_RATE: u16 = 2;
    /// At least one shaft angle is at its travel limit or unwinding.
    pub const SERVO_TRAVEL: u16 = 4;
    /// The force demand was scaled down to keep the torque (attitude priority).
    pub const FORCE_REDUCED: u16 = 8;
    /// The torque demand itself was infeasible and scaled down.
    pub const TORQUE_REDUCED: u16 = 16;
    /// The allocation runs reconfigured for an actuator fault: a failed rotor removed, or a
    /// stuck servo's rotor flown along its fixed direction.
    pub const ROTOR_FAILED: u16 = 32;
}

/// What the allocator tells the controller after each tick (anti-windup).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllocationFeedback {
    /// Wrench the controller asked for, FRD.
    pub commanded: Wrench,
    /// Wrench the commanded thrusts produce along the actual shaft directions, FRD.
    pub achieved: Wrench,
    /// [`saturation`] flags.
    pub saturation: u16,
}

/// One tick's allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    /// Commanded rotor thrust [N] (along the actual shaft direction).
    pub thrust_n: [f64; ROTORS],
    /// Rotor command, fraction of maximum RPM in [0, 1].
    pub throttle: [f64; ROTORS],
    /// Shaft angle commands [rad], continuous, within the travel limit.
    pub shaft_rad: [f64; ROTORS],
    /// Shaft angles used for the thrust projection [rad] (measured, or predicted).
    pub shaft_ref_rad: [f64; ROTORS],
    /// Demanded rotor force ‖u_i‖ [N] before the projection onto the actual shaft.
    pub demand_n: [f64; ROTORS],
    /// Rotor weights c_i in the allocation (1 = full share; low while a shaft swings).
    pub weight: [f64; ROTORS],
    /// The wrench asked for (zero if it was not finite), FRD.
    pub commanded: Wrench,
    /// The wrench the commanded thrusts produce along the actual shaft directions, FRD.
    pub achieved: Wrench,
    /// Factor applied to the force demand (1 = all of it).
    pub force_scale: f64,
    /// Factor applied to the torque demand (1 = all of it).
    pub torque_scale: f64,
    /// [`saturation`] flags.
    pub saturation: u16,
}

impl Allocation {
    /// The outputs stage's actuator commands (all zero on the wire when not armed).
    pub fn to_outputs(&self, armed: bool) -> ActuatorOutputs {
        ActuatorOutputs {
            thrust_n: self.thrust_n,
            throttle: self.throttle,
            shaft_rad: self.shaft_rad,
            armed,
        }
    }

    /// The anti-windup feedback for [`crate::control::SmcController::note_allocation`].
    pub fn feedback(&self) -> AllocationFeedback {
        AllocationFeedback {
            commanded: self.commanded,
            achieved: self.achieved,
            saturation: self.saturation,
        }
    }
}
