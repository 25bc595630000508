//! The differential allocation (ALLOC_METHOD 1): rotor thrusts and shaft increments solved
//! inside what the servos can do this tick.
//!
//! Each rotor's force is linearised about where it is: thrust r_i along the measured shaft
//! direction n_i(δ_i) and a shaft increment Δδ_i, which turns the force by r0_i Δδ_i along
//! t_i = ∂n_i/∂δ (r0_i the thrust it has now). The wrench is then linear in the 12 unknowns,
//! w ≈ Σ b_i r_i + Σ c_i Δδ_i with b_i = A_i n_i and c_i = r0_i A_i t_i, and the tick solves the
//! box-constrained least squares
//!
//! ```text
//! min  ½ ‖B x − w‖²_Q  + ½ ρ Σ (r_i − r*_i)² + ½ ρ Σ r0_i² (Δδ_i − Δδ*_i)²
//! s.t. f_min ≤ r_i ≤ f_max,   |Δδ_i| ≤ δ̇_max dt,   |δ_i + Δδ_i| ≤ travel − margin
//! ```
//!
//! with Q = diag(1, 1, 1, q_M, q_M, q_M) (attitude priority: the torque error weighs q_M
//! times the force error) and small null-space pulls toward the pseudo-inverse solution u* =
//! A⁺ w: r*_i its component along the shaft, Δδ*_i the servo-rate step toward the angle of u*_i
//! on a chosen branch (nearest, or nearer zero once a shaft is past the unwind angle, so that
//! it unwinds while the others carry the wrench). This is the differential allocation of
//! Cuniato et al. 2024 (arXiv 2412.16107) and Allenspach et al. 2020, with the rate bound of
//! MOMAV (Ruggia 2025) as a hard box instead of a penalty (control_literature §1.2, §6).
//!
//! What it changes against the pseudo-inverse (`allocator.rs`):
//! - the thrust is one-sided and bounded in the solve itself, and a rotor never goes below
//!   f_min: its force never passes through zero, so its direction is continuous and turns at
//!   most at the servo rate (no atan2 singularity, no half-turn jump);
//! - a force the shafts cannot give now is not waited for: the rotors that can give it do,
//!   with the torque first; a target more than 120° away waits `diff_swing_s` before the shaft
//!   swings (a reversal that does not last is not chased), and at most two shafts unwind at a
//!   time;
//! - the servo lag is inverted: the command is δ + Δδ/(1 − e^{−dt/τ}), so the first-order
//!   servo makes the planned increment within the tick.
//!
//! The QP (12 variables) is solved by a primal active set on the bounds, each step one fixed
//! 12×12 Cholesky, at most [`ITERATIONS`] steps: no heap, bounded time.

use std::f64::consts::PI;

use nalgebra::{SMatrix, SVector, Vector6};

use super::allocator::{Allocator, norm2, wrench6};
use super::shaft::{Phase, choose_branch, wrap_pi};
use super::{Allocation, saturation};
use crate::types::{ROTORS, Wrench};

const N: usize = 2 * ROTORS;
type Mat = SMatrix<f64, N, N>;
type Vec12 = SVector<f64, N>;

/// Active-set steps per tick (each one Cholesky of the reduced 12×12 system).
pub const ITERATIONS: usize = 12;

/// A target farther than this from the shaft is a swing (it waits `diff_swing_s`).
const SWING_RAD: f64 = 120.0 * PI / 180.0;

/// A shaft starts a long move (unwind or swing) only while fewer than this many others move.
const MAX_MOVERS: u32 = 3;

/// Per-rotor state of the differential allocation between ticks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DiffState {
    /// Thrust commanded last tick [N] (the linearisation point of the shaft increments).
    pub thrust_n: [f64; ROTORS],
    /// Time a far target has been wanted [s].
    pub swing_s: [f64; ROTORS],
    /// Rotors unwinding (bit i): their target is the branch nearer zero.
    pub unwinding: u8,
    /// Rotors swinging toward a far target (bit i).
    pub swinging: u8,
    /// The QP's active set at the end of the last tick (warm start).
    pub bound: [i8; N],
}

/// Minimise ½ xᵀ H x + gᵀ x over lo ≤ x ≤ hi (H positive definite) by a primal active set:
/// solve with the bound set fixed, fix the worst violator, release bounds whose multiplier has
/// the wrong sign. At most `iters` solves; returns a feasible point (the last one clamped).
/// `bound` is the warm start (last tick's active set) and returns the final one: 0 free, −1 at
/// lo, +1 at hi.
fn box_qp(h: &Mat, g: &Vec12, lo: &Vec12, hi: &Vec12, bound: &mut [i8; N], iters: usize) -> Vec12 {
    let mut x = Vec12::zeros();
    for k in 0..N {
        x[k] = if bound[k] < 0 {
            lo[k]
        } else if bound[k] > 0 {
            hi[k]
        } else {
            0.5 * (lo[k] + hi[k])
        };
    }
    for _ in 0..iters {
        // Reduced system: bound rows become identity with the bound value.
        let mut m = *h;
        let mut rhs = -g;
        for k in 0..N {
            if bound[k] != 0 {
                let v = if bound[k] < 0 { lo[k] } else { hi[k] };
                x[k] = v;
            }
        }
        for k in 0..N {
            if bound[k] != 0 {
                for j in 0..N {
                    if bound[j] == 0 {
                        rhs[j] -= h[(j, k)] * x[k];
                    }
                    m[(k, j)] = 0.0;
                    m[(j, k)] = 0.0;
                }
                m[(k, k)] = 1.0;
                rhs[k] = x[k];
            }
        }
        let Some(chol) = m.cholesky() else {
            break;
        };
        let y = chol.solve(&rhs);
        // Step from x toward y as far as the bounds allow; fix the first bound hit.
        let mut alpha = 1.0f64;
        let mut hit = None;
        for k in 0..N {
            if bound[k] != 0 {
                continue;
            }
            let d = y[k] - x[k];
            if y[k] < lo[k] && d < 0.0 {
                let a = (lo[k] - x[k]) / d;
                if a < alpha {
                    alpha = a;
                    hit = Some((k, -1i8));
                }
            } else if y[k] > hi[k] && d > 0.0 {
                let a = (hi[k] - x[k]) / d;
                if a < alpha {
                    alpha = a;
                    hit = Some((k, 1i8));
                }
            }
        }
        let alpha = alpha.max(0.0);
        for k in 0..N {
            if bound[k] == 0 {
                x[k] += alpha * (y[k] - x[k]);
            }
        }
        if let Some((k, side)) = hit {
            bound[k] = side;
            continue;
        }
        // Optimal on this face: release the bound with the most wrong-signed multiplier.
        let grad = h * x + g;
        let mut worst = 0.0;
        let mut release = None;
        for k in 0..N {
            // At lo the gradient must be ≥ 0 (decreasing x would not help), at hi ≤ 0.
            let wrong = match bound[k] {
                -1 => -grad[k],
                1 => grad[k],
                _ => 0.0,
            };
            if wrong > worst + 1e-12 {
                worst = wrong;
                release = Some(k);
            }
        }
        match release {
            Some(k) => bound[k] = 0,
            None => break,
        }
    }
    for k in 0..N {
        x[k] = x[k].clamp(lo[k], hi[k]);
    }
    x
}

impl Allocator {
    /// One tick of the differential allocation (no failed rotor, no fixed direction).
    pub(super) fn allocate_differential(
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
        let commanded = if wrench
            .force_frd
            .iter()
            .chain(wrench.torque_frd.iter())
            .all(|v| v.is_finite())
        {
            *wrench
        } else {
            Wrench::zero()
        };
        let servo = self.model.servo;
        let cfg = self.cfg;
        let f_max = self.model.motor.max_thrust_n;
        let f_min = cfg.diff_f_min_n.clamp(0.0, 0.5 * f_max);
        let soft = (servo.travel_rad - cfg.travel_margin_rad).max(PI);
        let w6 = wrench6(&commanded);

        // 1. Where the shafts are.
        let mut ref_rad = [0.0; ROTORS];
        for (i, s) in self.shafts.iter_mut().enumerate() {
            s.predicted_rad = match measured_shaft_rad.map(|m| m[i]).filter(|a| a.is_finite()) {
                Some(a) => a.clamp(-servo.travel_rad, servo.travel_rad),
                None => servo.step(s.predicted_rad, s.cmd_rad, dt),
            };
            ref_rad[i] = s.predicted_rad;
            s.phase = Phase::Active;
            s.phase_time_s = 0.0;
        }

        // 2. The pseudo-inverse solution: where each rotor's force belongs (null-space pull).
        let Some(p) = self.table.get(0) else {
            return self.zero_allocation_diff(commanded, &ref_rad);
        };
        let u_star = p * w6;

        // 3. Per rotor: target angle (branch, unwind, swing delay) and the rate-bounded step.
        let step_max = servo.rate_max_rad_s * dt;
        let mut flags = 0u16;
        // Unwinds: start past the unwind angle (at most two at once), end near the target.
        // An unwind starts past the unwind angle while the rotor's share is small (it costs
        // the others little), and in any case with a quarter turn of travel left; at most two
        // shafts move a long way at once (one unwinding, a reversing pair swinging).
        let mut unwinding = self.diff.unwinding;
        let moving_before = unwinding | self.diff.swinging;
        let mean_demand = (0..ROTORS)
            .map(|i| norm2(u_star[2 * i], u_star[2 * i + 1]))
            .sum::<f64>()
            / ROTORS as f64;
        let late = soft - PI / 3.0;
        let farthest = (0..ROTORS)
            .max_by(|&a, &b| ref_rad[a].abs().total_cmp(&ref_rad[b].abs()))
            .unwrap_or(0);
        let wound = ref_rad
            .iter()
            .filter(|d| d.abs() > cfg.unwind_start_rad)
            .count();
        for (i, &d) in ref_rad.iter().enumerate() {
            let demand = norm2(u_star[2 * i], u_star[2 * i + 1]);
            let cheap = demand < 0.5 * mean_demand;
            // Ahead of the limit: when two or more shafts are past the unwind angle and none is
            // moving, the one farthest round unwinds now, loaded or not (not at `late`), so
            // that shafts winding up together (the opposite pair of a flip about an arm) are
            // unwound one after the other instead of both at the limit at once, which loses a
            // torque axis (the 13-37° attitude spikes at the end of the 90°/s flips).
            let first = moving_before == 0 && i == farthest && wound >= 2;
            if (d.abs() > late || (d.abs() > cfg.unwind_start_rad && (cheap || first)))
                && unwinding == 0
                && (moving_before | unwinding).count_ones() < MAX_MOVERS
            {
                unwinding |= 1 << i;
            }
        }
        let mut target = ref_rad;
        let mut step_want = [0.0; ROTORS];
        let mut r_pref = [f_min; ROTORS];
        // Rotors moving a long way (unwinding, or a swing that waited long enough): their
        // thrust fades to f_min (so turning them costs the wrench little) and their shaft is
        // pulled hard toward the target.
        let mut moving = 0u8;
        for i in 0..ROTORS {
            let (uc, us) = (u_star[2 * i], u_star[2 * i + 1]);
            let demand = norm2(uc, us);
            let (sn, cs) = ref_rad[i].sin_cos();
            r_pref[i] = (uc * cs + us * sn).clamp(f_min, f_max);
            let unw = unwinding & (1 << i) != 0;
            let t = if demand < cfg.hold_thrust_n {
                // No defined direction: stay, or (unwinding) go one turn back.
                if unw { wrap_pi(ref_rad[i]) } else { ref_rad[i] }
            } else if unw {
                wrap_pi(us.atan2(uc))
            } else {
                choose_branch(us.atan2(uc), ref_rad[i], soft, cfg.tie_band_rad).0
            };
            let mut e = t - ref_rad[i];
            if unw && e.abs() < cfg.rejoin_tol_rad {
                unwinding &= !(1 << i);
            }
            if unw {
                moving |= 1 << i;
                flags |= saturation::SERVO_TRAVEL;
            } else if e.abs() > SWING_RAD {
                self.diff.swing_s[i] += dt;
                let busy = (unwinding | self.diff.swinging | moving) & !(1 << i);
                if self.diff.swing_s[i] < cfg.diff_swing_s
                    || (self.diff.swinging & (1 << i) == 0 && busy.count_ones() >= MAX_MOVERS)
                {
                    e = 0.0;
                } else {
                    moving |= 1 << i;
                }
            } else {
                self.diff.swing_s[i] = 0.0;
            }
            if moving & (1 << i) != 0 {
                r_pref[i] = f_min;
                // Turn once faded (a loaded rotor turning sweeps its force across the others).
                if self.diff.thrust_n[i] > 3.0 * f_min.max(0.5) {
                    e = 0.0;
                }
            }
            self.shafts[i].phase = if unw { Phase::Unwinding } else { Phase::Active };
            target[i] = ref_rad[i] + e;
            step_want[i] = e.clamp(-step_max, step_max);
        }
        self.diff.unwinding = unwinding;
        self.diff.swinging = moving & !unwinding;

        // 4. The QP: x = (r_1..r_6, Δδ_1..Δδ_6).
        let q = Vector6::new(
            1.0,
            1.0,
            1.0,
            cfg.diff_w_torque,
            cfg.diff_w_torque,
            cfg.diff_w_torque,
        );
        let mut b = SMatrix::<f64, 6, N>::zeros();
        let mut r0 = [0.0; ROTORS];
        for i in 0..ROTORS {
            let (sn, cs) = ref_rad[i].sin_cos();
            let a1 = self.a.column(2 * i);
            let a2 = self.a.column(2 * i + 1);
            r0[i] = self.diff.thrust_n[i].clamp(f_min.max(0.1), f_max);
            b.set_column(i, &(a1 * cs + a2 * sn));
            b.set_column(ROTORS + i, &((a2 * cs - a1 * sn) * r0[i]));
        }
        let bq = SMatrix::<f64, N, 6>::from_fn(|k, j| b[(j, k)] * q[j]);
        let mut h: Mat = bq * b;
        let mut g: Vec12 = -(bq * w6);
        let rho = cfg.diff_w_pull.max(1e-6);
        let mut lo = Vec12::zeros();
        let mut hi = Vec12::zeros();
        for i in 0..ROTORS {
            h[(i, i)] += rho;
            g[i] -= rho * r_pref[i];
            let k = ROTORS + i;
            let mv = moving & (1 << i) != 0;
            let w_ang = if mv { 10.0 } else { rho } * r0[i] * r0[i];
            h[(k, k)] += w_ang;
            g[k] -= w_ang * step_want[i];
            lo[i] = f_min;
            hi[i] = if mv && cfg.unwind_ramp_s > 0.0 {
                // Fade out over the unwind ramp.
                (self.diff.thrust_n[i] - f_max * dt / cfg.unwind_ramp_s).clamp(f_min, f_max)
            } else {
                f_max
            };
            lo[k] = (-step_max).max(-soft - ref_rad[i]).min(0.0);
            hi[k] = step_max.min(soft - ref_rad[i]).max(0.0);
            if mv {
                // A rotor moving a long way turns at the servo rate, faded to f_min; the
                // others carry its share (its small force is in the wrench model).
                let d = step_want[i].clamp(lo[k], hi[k]);
                lo[k] = d;
                hi[k] = d;
            }
        }
        let mut bound = self.diff.bound;
        let x = box_qp(&h, &g, &lo, &hi, &mut bound, ITERATIONS);
        self.diff.bound = bound;

        // 5. Commands: thrust along the actual shaft, shaft increment through the servo lag.
        let alpha = if dt > 0.0 && servo.tau_s > 0.0 {
            1.0 - (-dt / servo.tau_s).exp()
        } else {
            1.0
        };
        let mut out = Allocation {
            thrust_n: [0.0; ROTORS],
            throttle: [0.0; ROTORS],
            shaft_rad: [0.0; ROTORS],
            shaft_ref_rad: ref_rad,
            demand_n: [0.0; ROTORS],
            weight: [1.0; ROTORS],
            commanded,
            achieved: Wrench::zero(),
            force_scale: 1.0,
            torque_scale: 1.0,
            saturation: 0,
        };
        let mut w_ach = Vector6::zeros();
        for i in 0..ROTORS {
            let f = x[i];
            let d = x[ROTORS + i];
            out.thrust_n[i] = f;
            out.throttle[i] = self.model.thrust_to_throttle(f);
            out.demand_n[i] = norm2(u_star[2 * i], u_star[2 * i + 1]);
            // What the tick produces: the thrust along the shaft where the planned increment
            // takes it (the servo lag is inverted below). Not along the shaft where it was:
            // while shafts turn (every flip) that wrench misses the increments' share, the
            // controller is told a torque it never lacked is unachieved, freezes its
            // integrators and bleeds its disturbance estimates toward the phantom excess.
            let (sn, cs) = (ref_rad[i] + d).sin_cos();
            w_ach += (self.a.column(2 * i) * cs + self.a.column(2 * i + 1) * sn) * f;
            if f >= f_max * (1.0 - 1e-9) {
                flags |= saturation::THRUST_MAX;
            }
            if d.abs() >= step_max * (1.0 - 1e-6) && step_max > 0.0 {
                flags |= saturation::SERVO_RATE;
            }
            let cmd = if dt > 0.0 {
                (ref_rad[i] + d / alpha).clamp(-soft, soft)
            } else {
                ref_rad[i]
            };
            out.shaft_rad[i] = cmd;
            let s = &mut self.shafts[i];
            s.target_rad = target[i];
            s.target_rate_rad_s = 0.0;
            s.cmd_rad = cmd;
            s.weight = 1.0;
            self.diff.thrust_n[i] = f;
        }
        out.achieved = Wrench {
            force_frd: w_ach.fixed_rows::<3>(0).into_owned(),
            torque_frd: w_ach.fixed_rows::<3>(3).into_owned(),
        };
        let err = w_ach - w6;
        let scale = w6.norm().max(1.0);
        if err.fixed_rows::<3>(0).norm() > 0.02 * scale {
            flags |= saturation::FORCE_REDUCED;
        }
        if err.fixed_rows::<3>(3).norm() > 0.02 * scale.min(5.0) {
            flags |= saturation::TORQUE_REDUCED;
        }
        out.saturation = flags;
        out
    }

    fn zero_allocation_diff(&self, commanded: Wrench, ref_rad: &[f64; ROTORS]) -> Allocation {
        Allocation {
            thrust_n: [0.0; ROTORS],
            throttle: [0.0; ROTORS],
            shaft_rad: *ref_rad,
            shaft_ref_rad: *ref_rad,
            demand_n: [0.0; ROTORS],
            weight: [0.0; ROTORS],
            commanded,
            achieved: Wrench::zero(),
            force_scale: 0.0,
            torque_scale: 0.0,
            saturation: saturation::TORQUE_REDUCED | saturation::FORCE_REDUCED,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_qp_matches_the_clamped_optimum_of_a_separable_problem() {
        // Diagonal H: the optimum is the clamped unconstrained one.
        let mut h = Mat::identity();
        for k in 0..N {
            h[(k, k)] = 1.0 + k as f64;
        }
        let g = Vec12::from_fn(|k, _| (k as f64 - 5.5) * 3.0);
        let lo = Vec12::repeat(-1.0);
        let hi = Vec12::repeat(2.0);
        let x = box_qp(&h, &g, &lo, &hi, &mut [0; N], 30);
        for k in 0..N {
            let want = (-g[k] / h[(k, k)]).clamp(-1.0, 2.0);
            assert!((x[k] - want).abs() < 1e-9, "{k}: {} vs {want}", x[k]);
        }
    }

    #[test]
    fn box_qp_coupled_problem_satisfies_kkt() {
        let m = Mat::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
        let h = m.transpose() * m + Mat::identity() * 0.5;
        let g = Vec12::from_fn(|k, _| ((k * 5) % 7) as f64 - 3.0);
        let lo = Vec12::repeat(-0.3);
        let hi = Vec12::repeat(0.4);
        let x = box_qp(&h, &g, &lo, &hi, &mut [0; N], 40);
        let grad = h * x + g;
        for k in 0..N {
            if x[k] > lo[k] + 1e-9 && x[k] < hi[k] - 1e-9 {
                assert!(grad[k].abs() < 1e-7, "free {k}: {}", grad[k]);
            } else if x[k] <= lo[k] + 1e-9 {
                assert!(grad[k] > -1e-7, "lo {k}: {}", grad[k]);
            } else {
                assert!(grad[k] < 1e-7, "hi {k}: {}", grad[k]);
            }
        }
    }
}
