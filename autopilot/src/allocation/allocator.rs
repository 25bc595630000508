//! The allocator: decomposition pseudo-inverse (alignment-weighted when shafts are swinging),
//! attitude-priority saturation, the physical shaft logic (hold, branches, unwind, servo
//! predictor) and thrust along the actual shaft.
//!
//! Weighted decomposition: with per-rotor weights c_i ∈ [0, 1] (C = diag(c_i) over both of a
//! rotor's columns), u = C Aᵀ (A C Aᵀ)⁻¹ w is the exact solution of A u = w minimising
//! Σ f_i² / c_i: a rotor with small c_i takes a small share and the others take the rest
//! exactly. c_i follows how far rotor i's shaft is from its target (a shaft swinging through a
//! 180° reversal, or unwinding 360°, would produce its share in the wrong direction), so the
//! wrench survives the atan2 singularity and the cable unwind (control_literature §1.1 "What
//! fails" 1 and 3; the idea is the weighted least-squares step of §6, applied to the
//! decomposition). A C Aᵀ = Σ c_i G_i with G_i = A_i A_iᵀ precomputed, so a weighted solve is
//! one 6×6 Cholesky (no heap). With every c_i = 1 the precomputed A⁺ is used.

use std::f64::consts::PI;

use nalgebra::{Cholesky, Matrix6, U6, Vector6};

use super::config::AllocatorConfig;
use super::effectiveness::{Effectiveness, PinvTable, PseudoInverse, VirtualInputs, effectiveness};
use super::shaft::{Phase, ShaftState, alignment_weight_cos, choose_branch, wrap_pi};
use super::{Allocation, saturation};
use crate::model::VehicleModel;
use crate::types::{ROTORS, Wrench};

/// The control allocator for the six tilting rotors.
#[derive(Debug, Clone, PartialEq)]
pub struct Allocator {
    pub(super) model: VehicleModel,
    pub(super) cfg: AllocatorConfig,
    /// cos of `cfg.align_full_rad` and `cfg.align_zero_rad` (two `cos` per tick otherwise).
    align_cos: (f64, f64),
    pub(super) a: Effectiveness,
    gram: [Matrix6<f64>; ROTORS],
    pub(super) table: PinvTable,
    pub(super) failed: Option<usize>,
    /// A stuck servo flown with its rotor's direction fixed (see `stuck.rs`).
    pub(super) stuck: Option<super::StuckServo>,
    /// A rotor whose direction is held for a while (the failed rotor's partner, `stuck.rs`):
    /// rotor index and the time left [s].
    pub(super) direction_hold: Option<(usize, f64)>,
    /// The fixed-direction rotor during one `allocate_free` call: out of the free allocation
    /// like a failed rotor, its thrust added afterwards.
    pub(super) held: Option<usize>,
    pub(super) shafts: [ShaftState; ROTORS],
    /// State of the differential allocation (ALLOC_METHOD 1).
    pub(super) diff: super::DiffState,
}

fn finite_wrench(w: &Wrench) -> bool {
    w.force_frd
        .iter()
        .chain(w.torque_frd.iter())
        .all(|v| v.is_finite())
}

/// The rotor on the opposite arm (same arm axis, same thrust plane): 1↔3, 2↔4, 5↔6 (0-based).
pub use vehicle_contract::rotors::OPPOSITE;

/// cos of the full- and zero-weight misalignments of `cfg`.
fn align_cos(cfg: &AllocatorConfig) -> (f64, f64) {
    (cfg.align_full_rad.cos(), cfg.align_zero_rad.cos())
}

/// The wrench as the 6-vector [F; M].
pub(super) fn wrench6(w: &Wrench) -> Vector6<f64> {
    Vector6::new(
        w.force_frd.x,
        w.force_frd.y,
        w.force_frd.z,
        w.torque_frd.x,
        w.torque_frd.y,
        w.torque_frd.z,
    )
}

/// √(a² + b²) without `hypot`'s overflow care (several times slower; the inputs are forces,
/// and an overflow to ∞ is handled like any oversized demand).
#[inline]
pub(super) fn norm2(a: f64, b: f64) -> f64 {
    (a * a + b * b).sqrt()
}

/// Largest α ∈ [0, 1] with |a + α b| ≤ r, given |a| ≤ r (2-D vectors).
fn max_scale(a: (f64, f64), b: (f64, f64), r: f64) -> f64 {
    let (ac, as_) = a;
    let (bc, bs) = b;
    let sum = (ac + bc, as_ + bs);
    if sum.0 * sum.0 + sum.1 * sum.1 <= r * r {
        return 1.0;
    }
    let bb = bc * bc + bs * bs;
    if bb <= 0.0 {
        return 1.0;
    }
    let ab = ac * bc + as_ * bs;
    let aa = ac * ac + as_ * as_;
    let disc = (ab * ab - bb * (aa - r * r)).max(0.0);
    ((-ab + disc.sqrt()) / bb).clamp(0.0, 1.0)
}

/// The linear solver of one tick: the precomputed A⁺, or the weighted normal equations.
// Both variants live on the stack for one tick; boxing the larger one would allocate.
#[allow(clippy::large_enum_variant)]
pub(super) enum Solver {
    /// The precomputed A⁺ of the failure configuration ([`Allocator::pseudo_inverse`]), looked
    /// up where it is used: a copy of the 12×6 matrix is a 576-byte memcpy per move.
    Pinv,
    Weighted {
        chol: Cholesky<f64, U6>,
        c: [f64; ROTORS],
    },
}

impl Solver {
    /// u = C Aᵀ λ with (A C Aᵀ) λ = w, and the direction vector z = Aᵀ λ (u_i = c_i z_i, so z
    /// stays defined for rotors of small weight).
    pub(super) fn solve(
        &self,
        alloc: &Allocator,
        w: &Vector6<f64>,
    ) -> (VirtualInputs, VirtualInputs) {
        match self {
            Solver::Pinv => {
                let u = alloc
                    .pseudo_inverse()
                    .map_or_else(VirtualInputs::zeros, |p| p * w);
                (u, u)
            }
            Solver::Weighted { chol, c } => {
                let z = alloc.a.tr_mul(&chol.solve(w));
                let mut u = z;
                for (i, ci) in c.iter().enumerate() {
                    u[2 * i] *= ci;
                    u[2 * i + 1] *= ci;
                }
                (u, z)
            }
        }
    }
}

impl Allocator {
    /// An allocator for `model` with configuration `cfg`; the pseudo-inverses of every exclusion
    /// of up to two rotors (failure, unwind load check) are computed here, once. Shafts start
    /// at 0 rad.
    pub fn new(model: VehicleModel, cfg: AllocatorConfig) -> Self {
        let a = effectiveness(&model);
        let gram = core::array::from_fn(|i| {
            let ai = a.fixed_columns::<2>(2 * i);
            ai * ai.transpose()
        });
        Self {
            model,
            cfg,
            align_cos: align_cos(&cfg),
            a,
            gram,
            table: PinvTable::new(&a),
            failed: None,
            stuck: None,
            direction_hold: None,
            held: None,
            shafts: [ShaftState {
                weight: 1.0,
                ..ShaftState::default()
            }; ROTORS],
            diff: super::DiffState::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &AllocatorConfig {
        &self.cfg
    }

    /// Replace the configuration (state kept).
    pub fn set_config(&mut self, cfg: AllocatorConfig) {
        self.cfg = cfg;
        self.align_cos = align_cos(&cfg);
    }

    /// The nominal model.
    pub fn model(&self) -> &VehicleModel {
        &self.model
    }

    /// The constant effectiveness matrix A (all rotors).
    pub fn effectiveness(&self) -> &Effectiveness {
        &self.a
    }

    /// Rotors out of the free allocation: the failed one and, during a fixed-direction
    /// allocation, the held one.
    pub(super) fn failed_mask(&self) -> u8 {
        self.failed.map_or(0, |i| 1u8 << i) | self.held.map_or(0, |i| 1u8 << i)
    }

    /// Whether rotor `i` is out of the free allocation (failed, or held in direction).
    pub(super) fn is_out(&self, i: usize) -> bool {
        self.failed == Some(i) || self.held == Some(i)
    }

    /// The pseudo-inverse for the current failure configuration (6×12, or 6×10 with a failed
    /// rotor's columns dropped).
    pub fn pseudo_inverse(&self) -> Option<&PseudoInverse> {
        self.table.get(self.failed_mask())
    }

    /// Per-rotor shaft state (targets, commands, servo predictions, weights, unwind phases).
    pub fn shafts(&self) -> &[ShaftState; ROTORS] {
        &self.shafts
    }

    /// Mark rotor `rotor` (0-based) failed, or none; its columns leave the allocation (the
    /// 6×10 pseudo-inverse was precomputed). Unwinds in progress are abandoned. Returns false
    /// (and changes nothing) for an index ≥ 6. A stuck servo on the same rotor is forgotten (the
    /// rotor is out altogether).
    pub fn set_failed_rotor(&mut self, rotor: Option<usize>) -> bool {
        if rotor.is_some_and(|i| i >= ROTORS) {
            return false;
        }
        if rotor.is_some() && self.stuck.map(|s| s.rotor) == rotor {
            self.stuck = None;
        }
        self.failed = rotor;
        for s in &mut self.shafts {
            s.enter(Phase::Active);
        }
        true
    }

    /// The failed rotor, if any (0-based).
    pub fn failed_rotor(&self) -> Option<usize> {
        self.failed
    }

    /// Restart from known shaft angles (e.g. the measured ones at arming): targets, commands
    /// and predictions set to `shaft_rad` (non-finite entries become 0), unwinds cleared.
    pub fn reset(&mut self, shaft_rad: &[f64; ROTORS]) {
        let travel = self.model.servo.travel_rad;
        for (s, &a) in self.shafts.iter_mut().zip(shaft_rad) {
            let a = if a.is_finite() {
                a.clamp(-travel, travel)
            } else {
                0.0
            };
            *s = ShaftState {
                target_rad: a,
                cmd_rad: a,
                predicted_rad: a,
                weight: 1.0,
                ..ShaftState::default()
            };
        }
        self.diff = super::DiffState::default();
    }

    /// The bare decomposition: u = A⁺ w for the current failure configuration (zero if the
    /// wrench is non-finite). No weighting, saturation or shaft logic.
    pub fn solve(&self, wrench: &Wrench) -> VirtualInputs {
        match self.pseudo_inverse() {
            Some(p) if finite_wrench(wrench) => p * wrench6(wrench),
            _ => VirtualInputs::zeros(),
        }
    }

    /// The solver for weights `c` (zero for a failed rotor): the precomputed A⁺ when all
    /// weights are one, else a Cholesky factor of A C Aᵀ; `None` if that is not positive
    /// definite.
    pub(super) fn solver(&self, c: &[f64; ROTORS]) -> Option<Solver> {
        let unweighted = c
            .iter()
            .enumerate()
            .all(|(i, &ci)| ci == 1.0 || (self.is_out(i) && ci == 0.0));
        if unweighted {
            return self.pseudo_inverse().map(|_| Solver::Pinv);
        }
        let mut m = Matrix6::zeros();
        for (g, &ci) in self.gram.iter().zip(c) {
            if ci > 0.0 {
                m += g * ci;
            }
        }
        // Reject near-singular weightings (too many rotors swinging at once).
        let trace = m.trace();
        let chol = m.cholesky()?;
        let l = chol.l_dirty();
        if !(0..6).all(|k| l[(k, k)] * l[(k, k)] > 1e-9 * trace) {
            return None;
        }
        Some(Solver::Weighted { chol, c: *c })
    }

    /// Allocate `wrench` with every non-failed rotor free to tilt (the whole pipeline of this
    /// file); [`Allocator::allocate`] calls it, around it when a servo is stuck.
    pub(super) fn allocate_free(
        &mut self,
        wrench: &Wrench,
        measured_shaft_rad: Option<&[f64; ROTORS]>,
        dt_s: f64,
    ) -> Allocation {
        let dt = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s.min(0.1)
        } else {
            0.0
        };
        let commanded = if finite_wrench(wrench) {
            *wrench
        } else {
            Wrench::zero()
        };
        let servo = self.model.servo;
        let cfg = self.cfg;
        let f_max = self.model.motor.max_thrust_n;
        let soft = (servo.travel_rad - cfg.travel_margin_rad).max(PI);
        let min_w = cfg.min_weight.clamp(1e-3, 1.0);
        let mut flags = 0u16;
        if self.failed.is_some() {
            flags |= saturation::ROTOR_FAILED;
        }

        // 1. Where the shafts are (measured, or the servo model run on the last command).
        let mut ref_rad = [0.0; ROTORS];
        let mut out_mask = self.failed_mask();
        for (i, s) in self.shafts.iter_mut().enumerate() {
            // The servo model (an `exp` per shaft) only runs when there is no measurement.
            s.predicted_rad = match measured_shaft_rad.map(|m| m[i]).filter(|a| a.is_finite()) {
                Some(a) => a.clamp(-servo.travel_rad, servo.travel_rad),
                None => servo.step(s.predicted_rad, s.cmd_rad, dt),
            };
            ref_rad[i] = s.predicted_rad;
            s.phase_time_s += dt;
            if s.phase == Phase::FadeOut
                && (cfg.unwind_ramp_s <= 0.0 || s.phase_time_s >= cfg.unwind_ramp_s)
            {
                s.enter(Phase::Unwinding);
            }
            if s.phase != Phase::Active {
                out_mask |= 1 << i;
            }
        }

        // 2. The unweighted solution without failed or unwinding rotors: where the shafts
        //    belong. Each rotor's weight is its shaft's alignment with that direction (not with
        //    its own target, which depends on the weights: that loop oscillates).
        // By reference: a copy of the 12×6 matrix is a 576-byte memcpy per tick.
        let Some(p_nom) = self.table.get(out_mask).or_else(|| self.pseudo_inverse()) else {
            return self.zero_allocation(commanded, &ref_rad, flags);
        };
        let zn_f = p_nom.fixed_columns::<3>(0) * commanded.force_frd;
        let zn_m = p_nom.fixed_columns::<3>(3) * commanded.torque_frd;
        // Shaft directions (cos δ, sin δ), for the weights and the thrust projection.
        let dirs = ref_rad.map(|a| {
            let (sn, cs) = a.sin_cos();
            (cs, sn)
        });
        let (cos_full, cos_zero) = self.align_cos;
        let align = |cos_mis: f64| {
            if min_w < 1.0 {
                alignment_weight_cos(cos_mis, cos_full, cos_zero, min_w)
            } else {
                1.0
            }
        };
        let mut c = [1.0; ROTORS];
        for (i, s) in self.shafts.iter().enumerate() {
            let (nc, ns) = (zn_f[2 * i] + zn_m[2 * i], zn_f[2 * i + 1] + zn_m[2 * i + 1]);
            let demand = norm2(nc, ns);
            c[i] = match s.phase {
                _ if self.is_out(i) => 0.0,
                Phase::Active if demand < cfg.hold_thrust_n => 1.0,
                // cos of the angle between the shaft and the unweighted direction.
                Phase::Active => align((nc * dirs[i].0 + ns * dirs[i].1) / demand),
                Phase::FadeOut => {
                    let fade = if cfg.unwind_ramp_s > 0.0 {
                        s.phase_time_s / cfg.unwind_ramp_s
                    } else {
                        1.0
                    };
                    (1.0 - fade).clamp(min_w, 1.0)
                }
                // Continuous distance: a shaft a full turn away is not aligned.
                Phase::Unwinding => {
                    let d = s.target_rad - ref_rad[i];
                    if d.abs() > PI { min_w } else { align(d.cos()) }
                }
            };
        }

        // 2. u with attitude priority: torque first, then as much force as fits.
        let solver = match self.solver(&c) {
            Some(sv) => sv,
            None => {
                // Ill-conditioned weighting: drop the weights.
                c = [1.0; ROTORS];
                for (i, ci) in c.iter_mut().enumerate() {
                    if self.is_out(i) {
                        *ci = 0.0;
                    }
                }
                match self.pseudo_inverse() {
                    Some(_) => Solver::Pinv,
                    None => return self.zero_allocation(commanded, &ref_rad, flags),
                }
            }
        };
        let mut w_f = Vector6::zeros();
        w_f.fixed_rows_mut::<3>(0).copy_from(&commanded.force_frd);
        let mut w_m = Vector6::zeros();
        w_m.fixed_rows_mut::<3>(3).copy_from(&commanded.torque_frd);
        // Unweighted with the same rotors out (the usual tick): the solutions are the z_nom
        // halves computed above (the same products, without the zero half of w).
        let (u_f, z_f, u_m, z_m) = match &solver {
            Solver::Pinv if out_mask == self.failed_mask() => (zn_f, zn_f, zn_m, zn_m),
            _ => {
                let (u_f, z_f) = solver.solve(self, &w_f);
                let (u_m, z_m) = solver.solve(self, &w_m);
                (u_f, z_f, u_m, z_m)
            }
        };
        let mut torque_scale = 1.0f64;
        for i in 0..ROTORS {
            let n = norm2(u_m[2 * i], u_m[2 * i + 1]);
            if n > f_max {
                torque_scale = torque_scale.min(f_max / n);
            }
        }
        if torque_scale < 1.0 {
            flags |= saturation::TORQUE_REDUCED | saturation::THRUST_MAX;
        }
        let u_m = u_m * torque_scale;
        let mut force_scale = 1.0f64;
        for i in 0..ROTORS {
            let a = (u_m[2 * i], u_m[2 * i + 1]);
            let b = (u_f[2 * i], u_f[2 * i + 1]);
            force_scale = force_scale.min(max_scale(a, b, f_max));
        }
        if force_scale < 1.0 - 1e-9 {
            flags |= saturation::FORCE_REDUCED | saturation::THRUST_MAX;
        }
        let u = u_m + u_f * force_scale;
        // Shaft targets: an aligned rotor (weight near 1) aims along its weighted solution, so
        // it leans over to cover for a swinging neighbour; a swinging rotor aims along the
        // unweighted solution, where it belongs.
        let z_w = z_m * torque_scale + z_f * force_scale;
        let z_nom = zn_f * force_scale + zn_m * torque_scale;
        let mut z = z_nom;
        for (i, ci) in c.iter().enumerate() {
            for k in [2 * i, 2 * i + 1] {
                z[k] = ci * z_w[k] + (1.0 - ci) * z_nom[k];
            }
        }
        // Unwinding rotors aim where they will be needed: their share with them included.
        let z_in = if out_mask != self.failed_mask() {
            match self.pseudo_inverse() {
                Some(p) => {
                    p.fixed_columns::<3>(0) * commanded.force_frd * force_scale
                        + p.fixed_columns::<3>(3) * commanded.torque_frd * torque_scale
                }
                None => z,
            }
        } else {
            z
        };
        // The wrench the scaled solution targets (A u).
        let w_target = w_f * force_scale + w_m * torque_scale;

        // 3. Per rotor: target branch, servo command, thrust along the actual shaft.
        let mut out = Allocation {
            thrust_n: [0.0; ROTORS],
            throttle: [0.0; ROTORS],
            shaft_rad: [0.0; ROTORS],
            shaft_ref_rad: ref_rad,
            demand_n: [0.0; ROTORS],
            weight: c,
            commanded,
            achieved: Wrench::zero(),
            force_scale,
            torque_scale,
            saturation: 0,
        };
        for i in 0..ROTORS {
            let s = &mut self.shafts[i];
            s.weight = c[i];
            let old_target = s.target_rad;
            let (uc, us) = (u[2 * i], u[2 * i + 1]);
            let (zc, zs) = (z[2 * i], z[2 * i + 1]);
            // The target direction is z's; its size decides hold versus track.
            let useful = norm2(zc, zs);
            out.demand_n[i] = norm2(uc, us);
            if self.failed == Some(i) || self.held == Some(i) || s.phase == Phase::FadeOut {
                // Failed: leave the shaft. Fading out: stay on the branch until out.
            } else if s.phase == Phase::Unwinding {
                // Its direction in the allocation that includes it.
                let (nc, ns) = (z_in[2 * i], z_in[2 * i + 1]);
                if norm2(nc, ns) > cfg.hold_thrust_n {
                    let raw = ns.atan2(nc);
                    s.target_rad = if s.phase_time_s <= dt {
                        // First unwinding tick: the branch of the demand nearest zero.
                        wrap_pi(raw)
                    } else {
                        choose_branch(raw, s.target_rad, soft, 0.0).0
                    };
                } else {
                    s.target_rad = wrap_pi(s.target_rad);
                }
                let aligned = (ref_rad[i] - s.target_rad).abs() < cfg.rejoin_tol_rad;
                if aligned || s.phase_time_s > cfg.unwind_timeout_s {
                    s.enter(Phase::Active);
                }
            } else if useful < cfg.hold_thrust_n {
                // No defined direction: hold, and use the idle time to unwind whole turns.
                if s.target_rad.abs() > PI {
                    s.target_rad = wrap_pi(s.target_rad);
                }
            } else {
                let (t, forced) = choose_branch(zs.atan2(zc), s.target_rad, soft, cfg.tie_band_rad);
                if forced {
                    flags |= saturation::SERVO_TRAVEL;
                }
                s.target_rad = t;
            }
            if s.phase != Phase::Active {
                flags |= saturation::SERVO_TRAVEL;
            }
            if dt > 0.0 {
                // Low-passed target rate (20 ms), reset on branch jumps.
                let rate = (s.target_rad - old_target) / dt;
                let filtered =
                    s.target_rate_rad_s + (rate - s.target_rate_rad_s) * (dt / (dt + 0.02));
                // Flushed to zero when tiny: a decaying filter state turns subnormal in hover,
                // and subnormal arithmetic is ~100× slower.
                s.target_rate_rad_s =
                    if (s.target_rad - old_target).abs() > 0.35 || filtered.abs() < 1e-9 {
                        0.0
                    } else {
                        filtered
                    };
            }
            // Servo lead: a first-order servo commanded δ_t + τ δ̇_t follows δ_t without lag;
            // the lead is only used while tracking (not across branch jumps) and is bounded.
            let lead = if s.phase == Phase::Active && (s.target_rad - ref_rad[i]).abs() < 0.35 {
                (s.target_rate_rad_s * servo.tau_s).clamp(-0.1, 0.1)
            } else {
                0.0
            };
            let err = s.target_rad + lead - ref_rad[i];
            let step = err.clamp(-cfg.max_step_rad, cfg.max_step_rad);
            s.cmd_rad = (ref_rad[i] + step).clamp(-soft, soft);
            if (s.cmd_rad - ref_rad[i]).abs() > servo.rate_max_rad_s * servo.tau_s {
                flags |= saturation::SERVO_RATE;
            }
            out.shaft_rad[i] = s.cmd_rad;
        }

        // 4. Thrust along the actual shafts; the part a misaligned shaft cannot give (and the
        //    sideways push it gives instead) is handed to the others by residual passes with
        //    the same solver.
        let u_ach = self.project(
            &solver,
            &u,
            &w_target,
            &dirs,
            cfg.residual_passes,
            &mut out.thrust_n,
        );
        for i in 0..ROTORS {
            let f = out.thrust_n[i];
            if f >= f_max * (1.0 - 1e-9) {
                flags |= saturation::THRUST_MAX;
            }
            out.throttle[i] = self.model.thrust_to_throttle(f);
        }
        let w_ach = self.a * u_ach;
        out.achieved = Wrench {
            force_frd: w_ach.fixed_rows::<3>(0).into_owned(),
            torque_frd: w_ach.fixed_rows::<3>(3).into_owned(),
        };

        // 5. Start an unwind (takes effect next tick through the fade).
        self.maybe_start_unwind(&commanded, &ref_rad);
        out.saturation = flags;
        out
    }

    /// Thrusts f_i = clamp(u_iᵀ n_i, 0, f_max) along the shaft directions `dirs` (cos, sin),
    /// then `passes` times: solve for the wrench still missing and project again. Returns the
    /// achieved virtual inputs; thrusts go to `thrust_n`.
    pub(super) fn project(
        &self,
        solver: &Solver,
        u: &VirtualInputs,
        w_target: &Vector6<f64>,
        dirs: &[(f64, f64); ROTORS],
        passes: u8,
        thrust_n: &mut [f64; ROTORS],
    ) -> VirtualInputs {
        let f_max = self.model.motor.max_thrust_n;
        let mut u_ach = VirtualInputs::zeros();
        let mut want = *u;
        for pass in 0..=passes {
            for i in 0..ROTORS {
                let (cs, sn) = dirs[i];
                let f = if self.is_out(i) {
                    0.0
                } else {
                    (want[2 * i] * cs + want[2 * i + 1] * sn).clamp(0.0, f_max)
                };
                u_ach[2 * i] = f * cs;
                u_ach[2 * i + 1] = f * sn;
                thrust_n[i] = f;
            }
            if pass == passes {
                break;
            }
            let residual = w_target - self.a * u_ach;
            if residual.norm() < 1e-9 {
                break;
            }
            want = u_ach + solver.solve(self, &residual).0;
        }
        u_ach
    }

    pub(super) fn zero_allocation(
        &self,
        commanded: Wrench,
        ref_rad: &[f64; ROTORS],
        flags: u16,
    ) -> Allocation {
        Allocation {
            thrust_n: [0.0; ROTORS],
            throttle: [0.0; ROTORS],
            shaft_rad: self.shafts.map(|s| s.cmd_rad),
            shaft_ref_rad: *ref_rad,
            demand_n: [0.0; ROTORS],
            weight: [0.0; ROTORS],
            commanded,
            achieved: Wrench::zero(),
            force_scale: 0.0,
            torque_scale: 0.0,
            saturation: flags | saturation::TORQUE_REDUCED | saturation::FORCE_REDUCED,
        }
    }
}
