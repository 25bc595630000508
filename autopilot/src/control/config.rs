//! Sliding mode controller gains and their parameter names.
//!
//! Inside the boundary layer the switching term k·sat(s/Φ) is a linear gain k/Φ, so each axis
//! behaves as ṡ = −K_eff s with K_eff = K + k/Φ and ė = −λ e + s: the closed loop has poles at
//! −λ and −K_eff (natural frequency √(λ K_eff)). Outside the layer the switching term is a
//! bounded robust push of magnitude k, and an error inside the layer is bounded by Φ/λ once s
//! stays inside it (Slotine & Li 1991, §7.2). The integral terms estimate constant
//! disturbances (unmodelled CoG torque of the moving motor masses, body drag, κ mismatch).
//!
//! Tuning (defaults), from the closed-loop test `tests/smc_closed_loop.rs` (plant with the
//! 40/60 ms motor lag, 30 ms / 300°/s servos, moving-mass CoG torque, gyroscopic torque,
//! 10 % inertia and 3 % mass error, noise, one tick of estimate delay, 250 Hz):
//! - position: λ = 6, K_eff = 5 + 1/0.5 = 7 → ω_n = √(λ K_eff) ≈ 6.5 rad/s;
//! - attitude: λ = 12, K_eff = 12 + 3/0.5 = 18 → ω_n ≈ 14.7 rad/s;
//! - integral gains put the slow closed-loop pole near 2–3 rad/s (s² + K_eff s + k_i).
//!
//! These stay stable with the motor and servo lags scaled by 2 (hover, steps, 85°
//! manoeuvres, 360° flips). Attitude ω_n ≈ 18 rad/s (λ 16, K_eff 20) is slightly better at
//! nominal lag but diverges at 1.5× lag, and ω_n ≈ 21 diverges at 1.5× in hover. The lag
//! figures are estimates (DESIGN §7), so the defaults keep that margin.

/// Sliding mode controller configuration. All gains per axis (isotropic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcConfig {
    /// Position sliding-surface slope λ_p [1/s]: s_p = e_v + λ_p e_p. Default 6.
    pub pos_lambda: f64,
    /// Position linear reaching gain K_p [1/s]. Default 5.
    pub pos_k: f64,
    /// Position switching gain k_p [m/s²] (robust term magnitude). Default 1.0.
    pub pos_ksw: f64,
    /// Position boundary layer Φ_p [m/s]. Default 0.5.
    pub pos_phi: f64,
    /// Position disturbance-estimate gain [1/s²]: d̂̇_F = m k_i s_p. Default 12.
    pub pos_ki: f64,
    /// Position disturbance-estimate limit [N] (per axis). Default 15 N (≈ 0.3 m g).
    pub pos_i_max_n: f64,
    /// Position error used for control is clamped to this norm [m]. Default 2 m.
    pub pos_err_max_m: f64,
    /// Largest approach speed the position surface asks for [m/s]: far from the reference
    /// s_p = e_v + v_max ê_p instead of e_v + λ e_p (which asked for λ·2 m = 12 m/s).
    /// Default 2 m/s.
    pub pos_vel_max_mps: f64,
    /// Braking acceleration of the position approach [m/s²]: between the linear and the
    /// speed-limited part the surface asks for √(2 a |e_p|), the speed from which `a` stops
    /// the vehicle at the reference. The position feedback acceleration (everything but the
    /// reference's own a_d) is capped at twice this. Default 5 m/s².
    pub pos_acc_max_mps2: f64,
    /// Attitude sliding-surface slope λ_R [1/s]: s_R = e_Ω + λ_R e_R. Default 12.
    pub att_lambda: f64,
    /// Attitude linear reaching gain K_R [1/s]. Default 12.
    pub att_k: f64,
    /// Attitude switching gain k_R [rad/s²]. Default 3.
    pub att_ksw: f64,
    /// Attitude boundary layer Φ_R [rad/s]. Default 0.5.
    pub att_phi: f64,
    /// Largest approach rate the attitude surface asks for [rad/s] (PX4 `MC_ROLLRATE_MAX`
    /// 220°/s). Default 3 rad/s.
    pub att_rate_max_radps: f64,
    /// Braking angular acceleration of the attitude approach [rad/s²] (√(2 α |e_R|) between
    /// the linear and the rate-limited part). Default 20 rad/s².
    pub att_acc_max_radps2: f64,
    /// Attitude disturbance-estimate gain [1/s²]: d̂̇_M = J k_i s_R. Default 40.
    pub att_ki: f64,
    /// Attitude disturbance-estimate limit [N·m] (per axis). Default 2 N·m.
    pub att_i_max_nm: f64,
    /// Anti-windup back-calculation time constant [s] (bleeds the estimates while the
    /// allocator cannot deliver the wrench); 0 disables back-calculation. Default 0.2 s.
    pub aw_tau_s: f64,
    /// Quaternion sign hysteresis on |w| of the error quaternion. Default 0.05 (±5.7° about 180°).
    pub quat_hysteresis: f64,
    /// Scale of the nominal drag and angular-damping feed-forward (0 = off, 1 = model). Default 1.
    pub drag_ff: f64,
}

impl Default for SmcConfig {
    fn default() -> Self {
        Self {
            pos_lambda: 6.0,
            pos_k: 5.0,
            pos_ksw: 1.0,
            pos_phi: 0.5,
            pos_ki: 12.0,
            pos_i_max_n: 15.0,
            pos_err_max_m: 2.0,
            pos_vel_max_mps: 2.0,
            pos_acc_max_mps2: 5.0,
            att_lambda: 12.0,
            att_k: 12.0,
            att_ksw: 3.0,
            att_phi: 0.5,
            att_rate_max_radps: 3.0,
            att_acc_max_radps2: 20.0,
            att_ki: 40.0,
            att_i_max_nm: 2.0,
            aw_tau_s: 0.2,
            quat_hysteresis: 0.05,
            drag_ff: 1.0,
        }
    }
}

/// A tunable number with its parameter name, unit and range (for the MAVLink parameter table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainSpec {
    /// Parameter name (≤ 16 characters, MAVLink PARAM_VALUE param_id).
    pub name: &'static str,
    /// Unit, SI.
    pub unit: &'static str,
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// One-line description.
    pub description: &'static str,
}

/// Rejected parameter write.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GainError {
    /// No parameter of that name.
    #[error("unknown parameter")]
    Unknown,
    /// Value non-finite or outside [min, max].
    #[error("value out of range [{min}, {max}]")]
    OutOfRange {
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
    },
}

/// The controller's parameters: names, units, ranges. Defaults are `SmcConfig::default()`.
pub const SMC_PARAMS: [GainSpec; 20] = [
    spec(
        "SMC_POS_LAM",
        "1/s",
        0.1,
        30.0,
        "Position sliding surface slope lambda_p",
    ),
    spec(
        "SMC_POS_K",
        "1/s",
        0.0,
        30.0,
        "Position linear reaching gain",
    ),
    spec("SMC_POS_KSW", "m/s^2", 0.0, 20.0, "Position switching gain"),
    spec("SMC_POS_PHI", "m/s", 0.01, 10.0, "Position boundary layer"),
    spec(
        "SMC_POS_KI",
        "1/s^2",
        0.0,
        50.0,
        "Position disturbance estimate gain",
    ),
    spec(
        "SMC_POS_IMAX",
        "N",
        0.0,
        50.0,
        "Position disturbance estimate limit",
    ),
    spec("SMC_POS_EMAX", "m", 0.05, 100.0, "Position error clamp"),
    spec(
        "SMC_POS_VMAX",
        "m/s",
        0.1,
        50.0,
        "Position approach speed limit",
    ),
    spec(
        "SMC_POS_AMAX",
        "m/s^2",
        0.5,
        100.0,
        "Position approach braking acceleration",
    ),
    spec(
        "SMC_ATT_LAM",
        "1/s",
        0.1,
        60.0,
        "Attitude sliding surface slope lambda_R",
    ),
    spec(
        "SMC_ATT_K",
        "1/s",
        0.0,
        60.0,
        "Attitude linear reaching gain",
    ),
    spec(
        "SMC_ATT_KSW",
        "rad/s^2",
        0.0,
        50.0,
        "Attitude switching gain",
    ),
    spec(
        "SMC_ATT_PHI",
        "rad/s",
        0.01,
        10.0,
        "Attitude boundary layer",
    ),
    spec(
        "SMC_ATT_WMAX",
        "rad/s",
        0.1,
        50.0,
        "Attitude approach rate limit",
    ),
    spec(
        "SMC_ATT_AMAX",
        "rad/s^2",
        0.5,
        1000.0,
        "Attitude approach braking acceleration",
    ),
    spec(
        "SMC_ATT_KI",
        "1/s^2",
        0.0,
        200.0,
        "Attitude disturbance estimate gain",
    ),
    spec(
        "SMC_ATT_IMAX",
        "N.m",
        0.0,
        10.0,
        "Attitude disturbance estimate limit",
    ),
    spec(
        "SMC_AW_TAU",
        "s",
        0.0,
        10.0,
        "Anti-windup back-calculation time constant",
    ),
    spec(
        "SMC_Q_HYST",
        "",
        0.0,
        0.5,
        "Quaternion shortest-path sign hysteresis",
    ),
    spec(
        "SMC_DRAG_FF",
        "",
        0.0,
        2.0,
        "Nominal drag feed-forward scale",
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

impl SmcConfig {
    fn field_mut(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "SMC_POS_LAM" => &mut self.pos_lambda,
            "SMC_POS_K" => &mut self.pos_k,
            "SMC_POS_KSW" => &mut self.pos_ksw,
            "SMC_POS_PHI" => &mut self.pos_phi,
            "SMC_POS_KI" => &mut self.pos_ki,
            "SMC_POS_IMAX" => &mut self.pos_i_max_n,
            "SMC_POS_EMAX" => &mut self.pos_err_max_m,
            "SMC_POS_VMAX" => &mut self.pos_vel_max_mps,
            "SMC_POS_AMAX" => &mut self.pos_acc_max_mps2,
            "SMC_ATT_LAM" => &mut self.att_lambda,
            "SMC_ATT_K" => &mut self.att_k,
            "SMC_ATT_KSW" => &mut self.att_ksw,
            "SMC_ATT_PHI" => &mut self.att_phi,
            "SMC_ATT_WMAX" => &mut self.att_rate_max_radps,
            "SMC_ATT_AMAX" => &mut self.att_acc_max_radps2,
            "SMC_ATT_KI" => &mut self.att_ki,
            "SMC_ATT_IMAX" => &mut self.att_i_max_nm,
            "SMC_AW_TAU" => &mut self.aw_tau_s,
            "SMC_Q_HYST" => &mut self.quat_hysteresis,
            "SMC_DRAG_FF" => &mut self.drag_ff,
            _ => return None,
        })
    }

    /// The value of parameter `name` (one of [`SMC_PARAMS`]).
    pub fn get(&self, name: &str) -> Option<f64> {
        let mut c = *self;
        c.field_mut(name).map(|v| *v)
    }

    /// Set parameter `name` to `value` if it is finite and inside the parameter's range.
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), GainError> {
        let spec = SMC_PARAMS
            .iter()
            .find(|s| s.name == name)
            .ok_or(GainError::Unknown)?;
        if !value.is_finite() || value < spec.min || value > spec.max {
            return Err(GainError::OutOfRange {
                min: spec.min,
                max: spec.max,
            });
        }
        let field = self.field_mut(name).ok_or(GainError::Unknown)?;
        *field = value;
        Ok(())
    }

    /// Every parameter finite and inside its range.
    pub fn is_valid(&self) -> bool {
        SMC_PARAMS
            .iter()
            .all(|s| self.get(s.name).is_some_and(|v| v >= s.min && v <= s.max))
    }

    /// Effective position gain inside the boundary layer, K + k/Φ [1/s].
    pub fn pos_k_eff(&self) -> f64 {
        self.pos_k + self.pos_ksw / self.pos_phi
    }

    /// Effective attitude gain inside the boundary layer, K + k/Φ [1/s].
    pub fn att_k_eff(&self) -> f64 {
        self.att_k + self.att_ksw / self.att_phi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_parameter_maps_to_a_field_and_defaults_are_in_range() {
        let c = SmcConfig::default();
        assert!(c.is_valid());
        for s in SMC_PARAMS {
            assert!(s.name.len() <= 16, "{}", s.name);
            let v = c.get(s.name).expect("field");
            let mut d = c;
            let probe = s.min + 0.37 * (s.max - s.min);
            d.set(s.name, probe).expect("in range");
            assert_eq!(d.get(s.name), Some(probe));
            assert_ne!(d, c, "{} must change a field", s.name);
            assert!(d.set(s.name, s.max + 1.0).is_err());
            assert!(d.set(s.name, f64::NAN).is_err());
            assert!(v >= s.min && v <= s.max);
        }
        let mut names: Vec<_> = SMC_PARAMS.iter().map(|s| s.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), SMC_PARAMS.len());
        assert_eq!(c.clone().set("NOPE", 1.0), Err(GainError::Unknown));
    }
}
