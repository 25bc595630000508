//! Is the remaining control authority enough? Judged by what the allocation reports.
//!
//! After an actuator fault the allocation runs reconfigured; whether the vehicle can still
//! hold its pose is exactly whether the allocator had to cut the demand: FORCE_REDUCED (the
//! force was scaled to keep the torque) or TORQUE_REDUCED (even the torque did not fit). A
//! moment of saturation during a recovery transient is normal, so the flags are averaged with
//! a first-order filter over `window_s`; above `limit` (the fraction of recent ticks that were
//! cut) the authority is not enough and the commander lands.

use crate::allocation::saturation;

/// Authority thresholds (Copy).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuthorityConfig {
    /// Time constant of the saturation average [s]. Default 1 s.
    pub window_s: f64,
    /// Average fraction of cut ticks above which the authority is not enough. Default 0.5.
    pub limit: f64,
}

impl Default for AuthorityConfig {
    fn default() -> Self {
        Self {
            window_s: 1.0,
            limit: 0.5,
        }
    }
}

/// Low-passed fraction of ticks whose demand the allocator had to cut.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AuthorityMonitor {
    level: f64,
}

impl AuthorityMonitor {
    /// Nothing cut yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.level = 0.0;
    }

    /// One tick's allocation flags ([`saturation`]); returns the average in [0, 1].
    pub fn update(&mut self, cfg: &AuthorityConfig, flags: u16, dt_s: f64) -> f64 {
        let cut = flags & (saturation::FORCE_REDUCED | saturation::TORQUE_REDUCED) != 0;
        if dt_s.is_finite() && dt_s > 0.0 {
            let a = 1.0 - (-dt_s / cfg.window_s.max(1e-3)).exp();
            self.level += (f64::from(u8::from(cut)) - self.level) * a;
        }
        self.level
    }

    /// The average fraction of cut ticks.
    pub fn level(&self) -> f64 {
        self.level
    }

    /// Whether the authority is not enough (the average is above the limit).
    pub fn insufficient(&self, cfg: &AuthorityConfig) -> bool {
        self.level > cfg.limit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_transient_passes_and_lasting_saturation_does_not() {
        let cfg = AuthorityConfig::default();
        let mut m = AuthorityMonitor::new();
        // 0.3 s of cut demand after a fault: a transient.
        for _ in 0..75 {
            m.update(&cfg, saturation::FORCE_REDUCED, 0.004);
        }
        assert!(!m.insufficient(&cfg), "{}", m.level());
        for _ in 0..250 {
            m.update(&cfg, saturation::ROTOR_FAILED, 0.004);
        }
        assert!(m.level() < 0.1);
        // Cut for good (from a clean history): insufficient after ln 2 × window ≈ 0.69 s.
        m.reset();
        let mut ticks = 0;
        while !m.insufficient(&cfg) {
            m.update(
                &cfg,
                saturation::TORQUE_REDUCED | saturation::THRUST_MAX,
                0.004,
            );
            ticks += 1;
        }
        assert!((170..=180).contains(&ticks), "{ticks}");
        m.update(&cfg, 0, f64::NAN);
        m.reset();
        assert_eq!(m.level(), 0.0);
    }
}
