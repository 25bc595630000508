//! Scalar time-scaling profiles: progress along a segment and its first two derivatives.
//!
//! Every segment path is `x(t) = x0 + s(t)·Δx` (or a phase `θ(t)` for parametric paths), so
//! the profile alone decides smoothness:
//!
//! - **smooth**: the quintic minimum-jerk polynomial `s(x) = 10x³ − 15x⁴ + 6x⁵`, `x = τ/T`
//!   (Flash & Hogan 1985, "The coordination of arm movements", J. Neurosci. 5(7)). Zero velocity
//!   and acceleration at both ends, so consecutive segments join with continuous position,
//!   velocity and acceleration. It is the smooth stand-in for the thesis's signal-generator steps
//!   (seed thesis ch. 6), whose instantaneous jumps caused the RPM spikes of Figures 31–33.
//! - **ramped** (the `linear` profile with `ramp_s`, circle, figure-eight and spin): constant
//!   rate in the middle, blended in and out over `ramp_s` with the quintic smoothstep as a *rate*
//!   profile, so the rate is C² and the rate is zero at both segment ends. With `ramp_s = 0` it
//!   is a pure linear ramp (velocity steps at the ends, as the thesis ramps).

/// Progress value and derivatives at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Progress {
    /// Value (dimensionless progress, or phase [rad] for [`RampedRate::phase`]).
    pub s: f64,
    /// First time derivative [1/s].
    pub ds: f64,
    /// Second time derivative [1/s²].
    pub dds: f64,
}

/// Quintic minimum-jerk progress from 0 to 1 over `duration_s`, clamped outside `[0, T]`.
pub fn min_jerk(tau_s: f64, duration_s: f64) -> Progress {
    if duration_s <= 0.0 || tau_s >= duration_s {
        return Progress {
            s: 1.0,
            ds: 0.0,
            dds: 0.0,
        };
    }
    if tau_s <= 0.0 {
        return Progress::default();
    }
    let x = tau_s / duration_s;
    let (x2, x3) = (x * x, x * x * x);
    Progress {
        s: 10.0 * x3 - 15.0 * x3 * x + 6.0 * x3 * x2,
        ds: (30.0 * x2 - 60.0 * x3 + 30.0 * x2 * x2) / duration_s,
        dds: (60.0 * x - 180.0 * x2 + 120.0 * x3) / (duration_s * duration_s),
    }
}

/// Quintic smoothstep σ(x), its derivative σ'(x) and its integral Σ(x) = ∫₀ˣ σ, for x ∈ [0, 1].
fn smoothstep(x: f64) -> (f64, f64, f64) {
    let x = x.clamp(0.0, 1.0);
    let (x2, x3) = (x * x, x * x * x);
    let sigma = 10.0 * x3 - 15.0 * x3 * x + 6.0 * x3 * x2;
    let dsigma = 30.0 * x2 - 60.0 * x3 + 30.0 * x2 * x2;
    let integral = 2.5 * x2 * x2 - 3.0 * x3 * x2 + x3 * x3;
    (sigma, dsigma, integral)
}

/// A rate that ramps smoothly from 0 to `rate` over `ramp_s`, stays, and ramps back to 0 over the
/// last `ramp_s` of `duration_s`. Its integral is a phase; the total is `rate·(T − ramp_s)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RampedRate {
    /// Cruise rate [unit/s] (rad/s for phases).
    pub rate: f64,
    /// Blend time at each end [s]; `0 ≤ ramp_s ≤ T/2`.
    pub ramp_s: f64,
    /// Segment duration T [s].
    pub duration_s: f64,
}

impl RampedRate {
    /// The cruise rate that makes the phase advance by `total` over the segment.
    pub fn for_total(total: f64, ramp_s: f64, duration_s: f64) -> Self {
        let cruise_s = duration_s - ramp_s;
        let rate = if cruise_s > 0.0 {
            total / cruise_s
        } else {
            0.0
        };
        Self {
            rate,
            ramp_s,
            duration_s,
        }
    }

    /// Phase advanced by the end of the segment.
    pub fn total(&self) -> f64 {
        self.rate * (self.duration_s - self.ramp_s)
    }

    /// Phase, rate and rate derivative at `tau_s` from the segment start (clamped to `[0, T]`).
    pub fn phase(&self, tau_s: f64) -> Progress {
        let t_end = self.duration_s;
        let tau = tau_s.clamp(0.0, t_end);
        let r = self.ramp_s;
        if r <= 0.0 {
            // Pure linear ramp: the rate steps at the ends (by design, see module docs).
            let inside = tau_s > 0.0 && tau_s < t_end;
            return Progress {
                s: self.rate * tau,
                ds: if inside { self.rate } else { 0.0 },
                dds: 0.0,
            };
        }
        if tau < r {
            let (sig, dsig, int) = smoothstep(tau / r);
            Progress {
                s: self.rate * r * int,
                ds: self.rate * sig,
                dds: self.rate * dsig / r,
            }
        } else if tau <= t_end - r {
            Progress {
                s: self.rate * (r * 0.5 + (tau - r)),
                ds: self.rate,
                dds: 0.0,
            }
        } else {
            // Mirror of the ramp-in: phase = total − ramp-in phase of the time left.
            let left = t_end - tau;
            let (sig, dsig, int) = smoothstep(left / r);
            Progress {
                s: self.total() - self.rate * r * int,
                ds: self.rate * sig,
                dds: -self.rate * dsig / r,
            }
        }
    }

    /// Normalised progress 0 → 1 (for straight-line moves with the `linear` profile).
    pub fn progress(&self, tau_s: f64) -> Progress {
        let total = self.total();
        let p = self.phase(tau_s);
        if total == 0.0 {
            return Progress::default();
        }
        Progress {
            s: p.s / total,
            ds: p.ds / total,
            dds: p.dds / total,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives(f: impl Fn(f64) -> Progress, t_end: f64) {
        let h = 1e-6;
        let mut t = 0.013;
        while t < t_end - 0.013 {
            let p = f(t);
            let fd_ds = (f(t + h).s - f(t - h).s) / (2.0 * h);
            let fd_dds = (f(t + h).ds - f(t - h).ds) / (2.0 * h);
            assert!(
                (fd_ds - p.ds).abs() < 1e-5,
                "ds at {t}: {fd_ds} vs {}",
                p.ds
            );
            assert!(
                (fd_dds - p.dds).abs() < 1e-4,
                "dds at {t}: {fd_dds} vs {}",
                p.dds
            );
            t += 0.0371;
        }
    }

    #[test]
    fn min_jerk_ends_and_derivatives() {
        let p0 = min_jerk(0.0, 4.0);
        let p1 = min_jerk(4.0, 4.0);
        assert_eq!((p0.s, p0.ds, p0.dds), (0.0, 0.0, 0.0));
        assert_eq!((p1.s, p1.ds, p1.dds), (1.0, 0.0, 0.0));
        assert!((min_jerk(2.0, 4.0).s - 0.5).abs() < 1e-12);
        // Peak velocity of minimum jerk is 1.875/T at mid-point.
        assert!((min_jerk(2.0, 4.0).ds - 1.875 / 4.0).abs() < 1e-12);
        check_derivatives(|t| min_jerk(t, 4.0), 4.0);
    }

    #[test]
    fn ramped_rate_total_and_derivatives() {
        let r = RampedRate::for_total(6.0 * std::f64::consts::PI, 2.0, 10.0);
        assert!((r.phase(10.0).s - 6.0 * std::f64::consts::PI).abs() < 1e-12);
        assert!((r.phase(5.0).ds - r.rate).abs() < 1e-12);
        assert_eq!(r.phase(0.0).ds, 0.0);
        assert!(r.phase(10.0).ds.abs() < 1e-12);
        check_derivatives(|t| r.phase(t), 10.0);
        // Rate continuous at the ramp joints.
        for joint in [2.0, 8.0] {
            let a = r.phase(joint - 1e-9);
            let b = r.phase(joint + 1e-9);
            assert!((a.s - b.s).abs() < 1e-8 && (a.ds - b.ds).abs() < 1e-6);
        }
    }

    #[test]
    fn linear_without_ramp() {
        let r = RampedRate::for_total(1.0, 0.0, 4.0);
        let p = r.progress(1.0);
        assert!((p.s - 0.25).abs() < 1e-12 && (p.ds - 0.25).abs() < 1e-12);
        assert_eq!(r.progress(4.0).s, 1.0);
    }
}
