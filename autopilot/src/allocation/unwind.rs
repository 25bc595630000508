//! Scheduling the null-space unwind of shafts that approach the ±360° travel limit.
//!
//! Same-direction flips add one turn per flip to the shafts whose arm is the rotation axis.
//! A shaft past the unwind angle is faded out of the allocation (its share goes to the others
//! exactly), swings one turn back toward zero and fades in as it aligns. The start is gated on
//! what the allocation would then achieve, because unwinding while the others are swinging
//! themselves loses the wrench.

use std::f64::consts::PI;

use super::allocator::{Allocator, OPPOSITE, norm2, wrench6};
use super::shaft::Phase;
use crate::types::{ROTORS, Wrench};

impl Allocator {
    /// Fade out a rotor whose shaft is past the unwind angle when the others can take
    /// their share now: at most two rotors out of the allocation (failed or unwinding), the
    /// peak thrust within the load limit, and the wrench the allocation would achieve with the
    /// candidates at minimum weight (current weights and shaft angles for the rest, one
    /// residual pass) within a tolerance that grows as the shaft nears its travel limit
    /// (5 % of |w| at the unwind angle, 100 % at the limit: unwinding late beats a forced
    /// 360° swing at the limit).
    pub(super) fn maybe_start_unwind(&mut self, commanded: &Wrench, ref_rad: &[f64; ROTORS]) {
        let mut want = 0u8;
        let mut urgency = 0.0f64;
        let soft = (self.model.servo.travel_rad - self.cfg.travel_margin_rad).max(PI);
        let start = self.cfg.unwind_start_rad;
        let mut urgency_of = [0.0f64; ROTORS];
        for (i, s) in self.shafts.iter().enumerate() {
            let u = ((ref_rad[i].abs() - start) / (soft - start).max(1e-3)).clamp(0.0, 1.0);
            if !self.is_out(i)
                && s.phase == Phase::Active
                && ref_rad[i].abs() > start
                && s.target_rad.abs() > start
            {
                want |= 1 << i;
                urgency_of[i] = u;
                urgency = urgency.max(u);
            }
        }
        if want == 0 {
            return;
        }
        let busy = self
            .shafts
            .iter()
            .enumerate()
            .filter(|(i, s)| s.phase != Phase::Active && want & (1 << i) == 0)
            .fold(self.failed_mask(), |m, (i, _)| m | (1 << i));
        let f_max = self.model.motor.max_thrust_n;
        let w6 = wrench6(commanded);
        let tolerance = (0.05 + 0.95 * urgency * urgency) * w6.norm().max(1.0);
        let dirs = ref_rad.map(|a| {
            let (sn, cs) = a.sin_cos();
            (cs, sn)
        });
        // Candidates: opposite-arm pairs together first (they turn in the same plane, so
        // removing both keeps the remaining allocation symmetric; removing one makes the
        // others push sideways and their shafts drift toward the limit), then single rotors
        // whose partner does not need unwinding or that are running out of travel, the one
        // nearest its limit first.
        let mut candidates = [0u8; ROTORS + 3];
        let mut n = 0;
        for (i, &j) in OPPOSITE.iter().enumerate() {
            if i < j && want & (1 << i) != 0 && want & (1 << j) != 0 {
                candidates[n] = (1 << i) | (1 << j);
                n += 1;
            }
        }
        let mut left = want;
        while left != 0 {
            let mut best = 0usize;
            let mut best_abs = -1.0;
            for (i, r) in ref_rad.iter().enumerate() {
                if left & (1 << i) != 0 && r.abs() > best_abs {
                    best = i;
                    best_abs = r.abs();
                }
            }
            left &= !(1 << best);
            let partner = OPPOSITE[best];
            let partner_busy = want & (1 << partner) != 0
                || self.is_out(partner)
                || self.shafts[partner].phase != Phase::Active;
            if !partner_busy || urgency_of[best] > 0.6 {
                candidates[n] = 1 << best;
                n += 1;
            }
        }
        let min_w = self.cfg.min_weight.clamp(1e-3, 1.0);
        for &set in candidates.iter().take(n) {
            let mask = busy | set;
            if mask.count_ones() > 2 || self.table.get(mask).is_none() {
                continue;
            }
            let mut c = self.shafts.map(|s| s.weight);
            for (i, ci) in c.iter_mut().enumerate() {
                if set & (1 << i) != 0 {
                    *ci = min_w;
                }
            }
            let Some(solver) = self.solver(&c) else {
                continue;
            };
            let (u, _) = solver.solve(self, &w6);
            let peak = (0..ROTORS)
                .map(|k| norm2(u[2 * k], u[2 * k + 1]))
                .fold(0.0, f64::max);
            if peak > self.cfg.unwind_max_load * f_max {
                continue;
            }
            let mut thrust = [0.0; ROTORS];
            let u_ach = self.project(&solver, &u, &w6, &dirs, 1, &mut thrust);
            let err = (w6 - self.a * u_ach).norm();
            if err <= tolerance {
                for (i, s) in self.shafts.iter_mut().enumerate() {
                    if set & (1 << i) != 0 {
                        s.enter(Phase::FadeOut);
                    }
                }
                return;
            }
        }
    }
}
