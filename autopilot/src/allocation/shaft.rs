//! Shaft-angle bookkeeping: branch selection within the travel limit, the servo predictor and
//! the per-rotor unwind state.
//!
//! atan2 gives the demanded direction in (−π, π]; the shaft is continuous within ±travel
//! (±360°, cable wrap), so every direction has two or three admissible angles (branches).
//! The allocator keeps a continuous target and moves it to the branch nearest its previous
//! value; near a 180° reversal (a rotor's demand passing through zero) both ways round are
//! equally near and the one with the smaller |δ| wins, so reversals never accumulate travel.
//! Continuous same-direction rotation (flips about an arm) does accumulate; that is undone
//! by the null-space unwind of [`super::Allocator`].
//!
//! [`alignment_weight_cos`] maps the angle between a shaft and its direction to the rotor's
//! weight in the allocation: a swinging rotor hands its share to the others.

use std::f64::consts::{PI, TAU};

/// Where a rotor is in the unwind cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Phase {
    /// In the allocation, tracking its demanded direction.
    #[default]
    Active,
    /// Being faded out of the allocation before an unwind (shaft held on its branch).
    FadeOut,
    /// Shaft travelling back toward zero on the demand's branch nearest zero; its weight in
    /// the allocation follows its alignment, so it fades back in as it arrives.
    Unwinding,
}

/// One rotor's shaft state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ShaftState {
    /// Continuous target angle [rad] (the chosen branch of the demanded direction).
    pub target_rad: f64,
    /// Low-passed rate of the target [rad/s] (servo lead).
    pub target_rate_rad_s: f64,
    /// Last command sent to the servo [rad].
    pub cmd_rad: f64,
    /// Servo model's angle [rad] (the measured angle when feedback is available).
    pub predicted_rad: f64,
    /// Unwind phase.
    pub phase: Phase,
    /// Weight c_i ∈ [0, 1] of the rotor in the allocation this tick (1 = full share).
    pub weight: f64,
    /// Time spent in the current phase [s].
    pub phase_time_s: f64,
}

impl ShaftState {
    /// Enter `phase`, restarting its clock.
    pub fn enter(&mut self, phase: Phase) {
        self.phase = phase;
        self.phase_time_s = 0.0;
    }
}

/// Nearest integer (ties away from zero) for the small whole-turn counts used here: a
/// truncating cast, because `f64::round` is a library call on baseline x86-64. Saturates for
/// huge values, 0 for NaN.
#[inline]
fn round_turns(y: f64) -> f64 {
    if y >= 0.0 {
        (y + 0.5) as i64 as f64
    } else {
        (y - 0.5) as i64 as f64
    }
}

/// Allocation weight of a rotor from the cosine of the angle between its shaft and where it
/// should point (a dot product, no trigonometry): 1 for cos ≥ `cos_full`, `min_weight` for
/// cos ≤ `cos_zero`, a smoothstep in cos between.
pub fn alignment_weight_cos(cos_mis: f64, cos_full: f64, cos_zero: f64, min_weight: f64) -> f64 {
    if cos_mis.is_nan() || cos_mis >= cos_full {
        return 1.0;
    }
    if cos_mis <= cos_zero || cos_full <= cos_zero {
        return min_weight;
    }
    let x = (cos_full - cos_mis) / (cos_full - cos_zero);
    min_weight + (1.0 - min_weight) * (1.0 - x * x * (3.0 - 2.0 * x))
}

/// `x` shifted by whole turns into [−π, π].
pub fn wrap_pi(x: f64) -> f64 {
    x - TAU * round_turns(x / TAU)
}

/// The branch of direction `raw_rad` (any angle) to use, given the previous target: nearest to
/// `prev_rad` among the branches with |δ| ≤ `limit_rad`, preferring the smaller |δ| when two are
/// within `tie_band_rad` of equally near. Returns the angle and whether the nearest branch was
/// beyond the limit (a forced long way round).
pub fn choose_branch(
    raw_rad: f64,
    prev_rad: f64,
    limit_rad: f64,
    tie_band_rad: f64,
) -> (f64, bool) {
    let base = wrap_pi(raw_rad);
    // The unconstrained nearest branch.
    let nearest = base + TAU * round_turns((prev_rad - base) / TAU);
    let mut best = f64::NAN;
    let mut best_d = f64::INFINITY;
    for k in -2..=2 {
        let c = base + TAU * f64::from(k);
        if c.abs() > limit_rad {
            continue;
        }
        let d = (c - prev_rad).abs();
        let better = if best.is_nan() {
            true
        } else if (d - best_d).abs() < tie_band_rad {
            c.abs() < best.abs()
        } else {
            d < best_d
        };
        if better {
            best = c;
            best_d = d;
        }
    }
    if best.is_nan() {
        // Limit below π: no admissible branch; clamp (the caller's travel is ≥ π by validation).
        return (base.clamp(-limit_rad, limit_rad), true);
    }
    (best, (nearest - best).abs() > PI)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: f64 = TAU - 0.087;

    #[test]
    fn continuous_rotation_stays_continuous_until_the_limit() {
        let mut prev = 0.0;
        let mut t = 0.0;
        while t < 5.5 {
            let (b, forced) = choose_branch(t, prev, LIM, 0.35);
            assert!(!forced);
            assert!((b - t).abs() < 1e-12, "{t} {b}");
            prev = b;
            t += 0.05;
        }
        // Past the limit the branch 2π below is forced.
        let (b, forced) = choose_branch(6.4, 6.35, LIM, 0.35);
        assert!(forced);
        assert!((b - (6.4 - TAU)).abs() < 1e-12);
    }

    #[test]
    fn reversal_prefers_the_smaller_angle() {
        // Demand flips by 180° from a shaft at +170°: +350° and −10° are 180° ± 0 away; the
        // smaller |δ| wins. From 10°, a flip to 190° ≡ −170° picks −170°.
        let (b, _) = choose_branch(-10f64.to_radians(), 170f64.to_radians(), LIM, 0.35);
        assert!((b.to_degrees() + 10.0).abs() < 1e-9);
        let (b, _) = choose_branch(190f64.to_radians(), 10f64.to_radians(), LIM, 0.35);
        assert!((b.to_degrees() + 170.0).abs() < 1e-9, "{}", b.to_degrees());
        // Far outside the tie band the nearest branch wins even if larger.
        let (b, _) = choose_branch(200f64.to_radians(), 170f64.to_radians(), LIM, 0.35);
        assert!((b.to_degrees() - 200.0).abs() < 1e-9);
    }

    #[test]
    fn cosine_weight_matches_the_angle_weight_at_the_ends_and_is_monotone() {
        let (a0, a1, c) = (0.17f64, 0.79f64, 0.01);
        let w = |m: f64| alignment_weight_cos(m.cos(), a0.cos(), a1.cos(), c);
        assert_eq!(w(0.0), 1.0);
        assert_eq!(w(0.1), 1.0);
        assert_eq!(w(1.0), c);
        assert_eq!(w(-2.5), c);
        let mut prev = 1.0;
        for k in 0..100 {
            let v = w(a0 + (a1 - a0) * f64::from(k) / 99.0);
            assert!(v <= prev + 1e-12 && v >= c - 1e-12);
            prev = v;
        }
    }

    #[test]
    fn wrap_is_into_plus_minus_pi() {
        for x in [-20.0, -7.0, -3.0, 0.0, 3.0, 4.0, 13.0] {
            let w = wrap_pi(x);
            assert!(w.abs() <= PI + 1e-12);
            assert!(((x - w) / TAU - ((x - w) / TAU).round()).abs() < 1e-12);
        }
    }
}
