//! Shaft tilt servos: first-order lag, rate limit and travel limit (DESIGN §3, §7).
//!
//! δ̇ = clamp((δ_cmd − δ)/τ, ±δ̇_max), |δ| ≤ travel. The angle is continuous (no wrapping):
//! the ±360° travel is a cable-wrap limit, so 370° is not 10°. Discretised per step as the
//! exact first-order response towards the command, then limited to δ̇_max·dt, then to the
//! travel (control_literature §3.2).

use crate::airframe::ServoConfig;
use crate::geometry::ROTORS;

/// State of the six shaft servos.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ServoState {
    /// Shaft angle δ [rad] (continuous, within ±travel).
    pub angle_rad: [f64; ROTORS],
    /// Shaft rate over the last step δ̇ [rad/s].
    pub rate_rad_s: [f64; ROTORS],
}

/// Per-step servo dynamics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoDynamics {
    alpha: f64,
    max_step_rad: f64,
    travel_rad: f64,
    inv_dt: f64,
}

impl ServoDynamics {
    /// Discretisation for step `dt_s`.
    pub fn new(cfg: &ServoConfig, dt_s: f64) -> Self {
        Self {
            alpha: 1.0 - (-dt_s / cfg.time_constant_s).exp(),
            max_step_rad: cfg.max_rate_deg_s.to_radians() * dt_s,
            travel_rad: cfg.travel_deg.to_radians(),
            inv_dt: 1.0 / dt_s,
        }
    }

    /// Travel limit [rad].
    pub fn travel_rad(&self) -> f64 {
        self.travel_rad
    }

    /// Advance every shaft one step towards `cmd_rad` (clamped to the travel).
    #[inline]
    pub fn step(&self, state: &mut ServoState, cmd_rad: &[f64; ROTORS]) {
        for (i, cmd) in cmd_rad.iter().enumerate() {
            let target = cmd.clamp(-self.travel_rad, self.travel_rad);
            let d = ((target - state.angle_rad[i]) * self.alpha)
                .clamp(-self.max_step_rad, self.max_step_rad);
            let new = (state.angle_rad[i] + d).clamp(-self.travel_rad, self.travel_rad);
            state.rate_rad_s[i] = (new - state.angle_rad[i]) * self.inv_dt;
            state.angle_rad[i] = new;
        }
    }
}
