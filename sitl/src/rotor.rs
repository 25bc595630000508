//! Rotors: thrust curve (thesis Appendix A table or quadratic law) and first-order speed lag.
//!
//! The ESC command is a fraction of maximum RPM (DESIGN §2; thesis §3.6: RPM = duty × max RPM).
//! The rotor *speed* follows the command through a first-order lag with separate spin-up and
//! spin-down time constants, discretised exactly (ω += (ω_cmd − ω)(1 − e^{−dt/τ})), and thrust
//! is the curve evaluated at the lagged speed, saturated at the configured maximum.
//! DESIGN §3 writes the lag on thrust; lagging the speed is the physical form (motor + prop
//! inertia) and is identical for the shipped linear table. It also gives ω̇ for the spin-up
//! reaction torque and ω for the gyroscopic term.

use crate::airframe::{RotorConfig, STANDARD_GRAVITY_M_S2, ThrustModel, ThrustTable};
use crate::geometry::ROTORS;

/// RPM to rad/s.
pub const RPM_TO_RAD_S: f64 = std::f64::consts::TAU / 60.0;

/// Thrust as a function of rotor speed.
#[derive(Debug, Clone, PartialEq)]
pub struct ThrustCurve {
    model: ThrustModel,
    table_rpm: Vec<f64>,
    table_thrust_n: Vec<f64>,
    /// 1 / table spacing [1/RPM] if uniform (direct indexing instead of a search).
    uniform_inv_step: Option<f64>,
    /// Each table segment as (start [RPM], thrust there [N], slope [N/RPM]): six lookups per
    /// physics step, so one bounds check and no division each.
    segments: Vec<(f64, f64, f64)>,
    quad_a: f64,
    quad_b: f64,
    max_thrust_n: f64,
    max_rpm: f64,
}

impl ThrustCurve {
    /// Build from the rotor section and the thrust table (assumed validated).
    pub fn new(cfg: &RotorConfig, table: &ThrustTable) -> Self {
        let table_rpm = table.rpm.clone();
        let table_thrust_n: Vec<f64> = table
            .force_g
            .iter()
            .map(|g| g * 1e-3 * STANDARD_GRAVITY_M_S2)
            .collect();
        let uniform_step_rpm = (table_rpm.len() >= 2 && table_rpm[0] == 0.0)
            .then(|| table_rpm[1] - table_rpm[0])
            .filter(|step| {
                table_rpm.iter().enumerate().all(|(k, r)| {
                    (r - step * k as f64).abs() <= 1e-9 * table_rpm[table_rpm.len() - 1]
                })
            });
        let segments = table_rpm
            .windows(2)
            .zip(table_thrust_n.windows(2))
            .map(|(x, y)| (x[0], y[0], (y[1] - y[0]) / (x[1] - x[0])))
            .collect();
        Self {
            model: cfg.thrust_model,
            table_rpm,
            table_thrust_n,
            uniform_inv_step: uniform_step_rpm.map(|s| 1.0 / s),
            segments,
            quad_a: cfg.quadratic_a_n_per_rpm2,
            quad_b: cfg.quadratic_b_n_per_rpm,
            max_thrust_n: cfg.max_thrust_n,
            max_rpm: cfg.max_rpm,
        }
    }

    /// Maximum thrust [N].
    pub fn max_thrust_n(&self) -> f64 {
        self.max_thrust_n
    }

    /// Rotor speed at full command [RPM].
    pub fn max_rpm(&self) -> f64 {
        self.max_rpm
    }

    /// Thrust [N] at rotor speed `rpm` (clamped to [0, max RPM]), saturated at max thrust.
    #[inline]
    pub fn thrust_n(&self, rpm: f64) -> f64 {
        let rpm = rpm.clamp(0.0, self.max_rpm);
        let t = match self.model {
            ThrustModel::Quadratic => (self.quad_a * rpm + self.quad_b) * rpm,
            ThrustModel::Table => self.table_lookup(rpm),
        };
        t.min(self.max_thrust_n)
    }

    #[inline]
    fn table_lookup(&self, rpm: f64) -> f64 {
        let xs = &self.table_rpm;
        let ys = &self.table_thrust_n;
        let n = xs.len();
        if n == 0 {
            return 0.0;
        }
        if rpm <= xs[0] {
            // Below the first point: the line through (0, 0), since a stopped prop has no thrust.
            return if xs[0] > 0.0 {
                ys[0] * rpm / xs[0]
            } else {
                ys[0]
            };
        }
        if rpm >= xs[n - 1] {
            return ys[n - 1];
        }
        let k = match self.uniform_inv_step {
            // Rounding may put a point on a segment end into the neighbour: same value.
            // Through u32: a saturating f64 → u64 conversion is ~15 instructions on x86-64
            // (no unsigned 64-bit convert), f64 → u32 two; tables are far below 2³² points.
            Some(inv) => ((rpm * inv) as u32 as usize).min(n - 2),
            None => xs
                .partition_point(|x| *x <= rpm)
                .saturating_sub(1)
                .min(n - 2),
        };
        match self.segments.get(k) {
            Some(&(x0, y0, slope)) => y0 + slope * (rpm - x0),
            None => ys[n - 1],
        }
    }

    /// Smallest rotor speed [RPM] giving `thrust_n` (inverse curve; clamps to [0, max]).
    pub fn rpm_for_thrust(&self, thrust_n: f64) -> f64 {
        if !thrust_n.is_finite() || thrust_n <= 0.0 {
            return 0.0;
        }
        if thrust_n >= self.thrust_n(self.max_rpm) {
            return self.max_rpm;
        }
        match self.model {
            ThrustModel::Quadratic => {
                let (a, b) = (self.quad_a, self.quad_b);
                if a > 0.0 {
                    (-b + (b * b + 4.0 * a * thrust_n).sqrt()) / (2.0 * a)
                } else {
                    thrust_n / b
                }
            }
            ThrustModel::Table => {
                let xs = &self.table_rpm;
                let ys = &self.table_thrust_n;
                if thrust_n <= ys[0] {
                    return if ys[0] > 0.0 {
                        xs[0] * thrust_n / ys[0]
                    } else {
                        xs[0]
                    };
                }
                let k = ys.partition_point(|y| *y < thrust_n).clamp(1, ys.len() - 1);
                let (x0, x1, y0, y1) = (xs[k - 1], xs[k], ys[k - 1], ys[k]);
                if y1 > y0 {
                    x0 + (x1 - x0) * (thrust_n - y0) / (y1 - y0)
                } else {
                    x0
                }
            }
        }
    }

    /// Command (fraction of max RPM) that settles at `thrust_n`.
    pub fn command_for_thrust(&self, thrust_n: f64) -> f64 {
        self.rpm_for_thrust(thrust_n) / self.max_rpm
    }
}

/// State of the six rotors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RotorState {
    /// Rotor speed [RPM].
    pub rpm: [f64; ROTORS],
    /// Thrust [N] at that speed.
    pub thrust_n: [f64; ROTORS],
    /// Rotor acceleration over the last step [RPM/s].
    pub rpm_dot: [f64; ROTORS],
}

/// Per-step lag factors of the rotor speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorLag {
    alpha_up: f64,
    alpha_down: f64,
    inv_dt: f64,
}

impl RotorLag {
    /// Exact first-order discretisation for step `dt_s`.
    pub fn new(cfg: &RotorConfig, dt_s: f64) -> Self {
        Self {
            alpha_up: 1.0 - (-dt_s / cfg.time_constant_up_s).exp(),
            alpha_down: 1.0 - (-dt_s / cfg.time_constant_down_s).exp(),
            inv_dt: 1.0 / dt_s,
        }
    }

    /// Advance the rotor speeds one step towards `cmd_rpm` and refresh the thrusts.
    #[inline]
    pub fn step(&self, state: &mut RotorState, cmd_rpm: &[f64; ROTORS], curve: &ThrustCurve) {
        for (i, cmd) in cmd_rpm.iter().enumerate() {
            let err = cmd - state.rpm[i];
            let alpha = if err > 0.0 {
                self.alpha_up
            } else {
                self.alpha_down
            };
            let d = err * alpha;
            state.rpm[i] += d;
            state.rpm_dot[i] = d * self.inv_dt;
            state.thrust_n[i] = curve.thrust_n(state.rpm[i]);
        }
    }
}
