//! Rotor thrust curve and shaft-servo figures.
//!
//! The thesis thrust stand (Appendix A) measured thrust linear in RPM, k = 0.00463 N/RPM up to
//! 7372 RPM / 34.1 N, and the ESC channel is a fraction of maximum RPM; so with the default
//! linear curve thrust = 34.1 N × throttle. A quadratic curve (T = T_max (RPM/RPM_max)², the
//! physical law through the same end point) is the alternative the simulator also offers.

/// Which thrust-versus-RPM law the ESC layer inverts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ThrustCurve {
    /// T = T_max · (RPM / RPM_max): the thesis Appendix A table (default).
    #[default]
    LinearRpm,
    /// T = T_max · (RPM / RPM_max)²: the physical law through the same maximum.
    QuadraticRpm,
}

/// Motor and propeller figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorSpec {
    /// Maximum thrust per rotor [N]. Default 34.1 N (thesis Appendix A).
    pub max_thrust_n: f64,
    /// Rotor speed at maximum thrust [RPM]. Default 7372 RPM (thesis Appendix A).
    pub max_rpm: f64,
    /// Thrust law used to convert thrust to the throttle channel. Default linear in RPM.
    pub curve: ThrustCurve,
    /// Spin-up time constant [s]. Default 0.040 s (estimate for 13" props).
    pub tau_up_s: f64,
    /// Spin-down time constant [s]. Default 0.060 s (estimate for 13" props).
    pub tau_down_s: f64,
}

impl Default for MotorSpec {
    fn default() -> Self {
        Self {
            max_thrust_n: 34.1,
            max_rpm: 7372.0,
            curve: ThrustCurve::LinearRpm,
            tau_up_s: 0.040,
            tau_down_s: 0.060,
        }
    }
}

impl MotorSpec {
    /// Thrust [N] for a throttle (fraction of maximum RPM), clamped to [0, 1]; NaN gives 0.
    pub fn throttle_to_thrust_n(&self, throttle: f64) -> f64 {
        let t = if throttle.is_finite() {
            throttle.clamp(0.0, 1.0)
        } else {
            0.0
        };
        match self.curve {
            ThrustCurve::LinearRpm => self.max_thrust_n * t,
            ThrustCurve::QuadraticRpm => self.max_thrust_n * t * t,
        }
    }

    /// Throttle in [0, 1] for a thrust [N]; thrust beyond the limits clamps, NaN gives 0.
    pub fn thrust_to_throttle(&self, thrust_n: f64) -> f64 {
        if !thrust_n.is_finite() || self.max_thrust_n <= 0.0 {
            return 0.0;
        }
        let x = (thrust_n / self.max_thrust_n).clamp(0.0, 1.0);
        match self.curve {
            ThrustCurve::LinearRpm => x,
            ThrustCurve::QuadraticRpm => x.sqrt(),
        }
    }

    /// Rotor speed [RPM] for a thrust [N] (inverse thrust curve, clamped to the maximum).
    pub fn thrust_to_rpm(&self, thrust_n: f64) -> f64 {
        self.thrust_to_throttle(thrust_n) * self.max_rpm
    }

    /// Thrust [N] for a rotor speed [RPM] (clamped to [0, maximum RPM]).
    pub fn rpm_to_thrust_n(&self, rpm: f64) -> f64 {
        if self.max_rpm <= 0.0 {
            return 0.0;
        }
        self.throttle_to_thrust_n(rpm / self.max_rpm)
    }

    /// Figures finite and positive.
    pub fn is_valid(&self) -> bool {
        [
            self.max_thrust_n,
            self.max_rpm,
            self.tau_up_s,
            self.tau_down_s,
        ]
        .iter()
        .all(|v| v.is_finite() && *v > 0.0)
    }
}

/// Shaft servo figures: first-order response with a rate limit and a travel limit,
/// δ̇ = clamp((δ_cmd − δ)/τ, ±δ̇_max), |δ| ≤ travel (DESIGN §3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoSpec {
    /// Time constant τ [s]. Default 0.030 s (loaded hobby servo).
    pub tau_s: f64,
    /// Rate limit [rad/s]. Default 300 °/s = 5.236 rad/s (loaded hobby servo).
    pub rate_max_rad_s: f64,
    /// Travel limit either side of zero [rad]. Default 360° = 2π (cable wrap).
    pub travel_rad: f64,
}

impl Default for ServoSpec {
    fn default() -> Self {
        Self {
            tau_s: 0.030,
            rate_max_rad_s: 300f64.to_radians(),
            travel_rad: std::f64::consts::TAU,
        }
    }
}

impl ServoSpec {
    /// Figures finite and positive.
    pub fn is_valid(&self) -> bool {
        [self.tau_s, self.rate_max_rad_s, self.travel_rad]
            .iter()
            .all(|v| v.is_finite() && *v > 0.0)
    }

    /// Shaft angle after `dt_s` seconds from `angle_rad` with the command held at `cmd_rad`:
    /// the exact solution of δ̇ = clamp((δ_cmd − δ)/τ, ±δ̇_max), clamped to the travel.
    ///
    /// The servo runs at the rate limit while |δ_cmd − δ| > δ̇_max·τ and decays exponentially
    /// after that, so the solution is a ramp followed by an exponential (one `exp`).
    pub fn step(&self, angle_rad: f64, cmd_rad: f64, dt_s: f64) -> f64 {
        self.step_with_decay(angle_rad, cmd_rad, dt_s, None)
    }

    /// [`ServoSpec::step`] with e^{−dt/τ} given (`decay`, for the same `dt_s`): callers that
    /// step six servos every tick with one dt compute the `exp` once. The ramp case still
    /// needs its own `exp` (its exponential part is shorter than dt).
    pub fn step_with_decay(
        &self,
        angle_rad: f64,
        cmd_rad: f64,
        dt_s: f64,
        decay: Option<f64>,
    ) -> f64 {
        if dt_s.is_nan() || dt_s <= 0.0 || !angle_rad.is_finite() || !cmd_rad.is_finite() {
            return angle_rad;
        }
        let e = cmd_rad - angle_rad;
        let knee = self.rate_max_rad_s * self.tau_s;
        let mut t = dt_s;
        let mut angle = angle_rad;
        let mut decay = decay;
        if e.abs() > knee {
            let t_ramp = (e.abs() - knee) / self.rate_max_rad_s;
            if t_ramp >= t {
                return (angle + e.signum() * self.rate_max_rad_s * t)
                    .clamp(-self.travel_rad, self.travel_rad);
            }
            angle += e.signum() * (e.abs() - knee);
            t -= t_ramp;
            decay = None;
        }
        let e = cmd_rad - angle;
        let decay = decay.unwrap_or_else(|| (-t / self.tau_s).exp());
        (cmd_rad - e * decay).clamp(-self.travel_rad, self.travel_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn servo_step_matches_fine_euler_integration() {
        let s = ServoSpec::default();
        for (start, cmd) in [(0.0, 3.0), (1.0, 1.05), (2.0, -4.0), (-6.0, 6.0)] {
            for dt in [0.001, 0.004, 0.02, 0.3] {
                let mut x = start;
                let n = 20_000;
                let h = dt / f64::from(n);
                for _ in 0..n {
                    x += ((cmd - x) / s.tau_s).clamp(-s.rate_max_rad_s, s.rate_max_rad_s) * h;
                }
                let exact = s.step(start, cmd, dt);
                assert!(
                    (exact - x).abs() < 1e-5,
                    "{start} {cmd} {dt}: {exact} vs {x}"
                );
            }
        }
    }

    #[test]
    fn servo_step_with_a_given_decay_is_bit_identical() {
        let s = ServoSpec::default();
        // Small moves (pure exponential) and large ones (ramp first: the given decay is unused).
        for (start, cmd) in [
            (0.0, 0.01),
            (1.0, 1.05),
            (0.3, 0.2),
            (2.0, -4.0),
            (-6.0, 6.0),
        ] {
            for dt in [0.001, 0.004, 0.02] {
                let decay = (-dt / s.tau_s).exp();
                let a = s.step(start, cmd, dt);
                let b = s.step_with_decay(start, cmd, dt, Some(decay));
                assert_eq!(a.to_bits(), b.to_bits(), "{start} {cmd} {dt}");
            }
        }
    }

    #[test]
    fn servo_step_rejects_bad_input() {
        let s = ServoSpec::default();
        assert_eq!(s.step(1.0, f64::NAN, 0.004), 1.0);
        assert_eq!(s.step(1.0, 2.0, -1.0), 1.0);
        assert_eq!(s.step(1.0, 2.0, f64::NAN), 1.0);
        assert!(s.step(6.2, 100.0, 10.0) <= s.travel_rad);
    }

    #[test]
    fn rpm_conversions() {
        let m = MotorSpec::default();
        assert!((m.rpm_to_thrust_n(7372.0) - 34.1).abs() < 1e-12);
        // Linear table constant k ≈ 0.00463 N/RPM; hover thrust 12.21 N ≈ 2637 RPM.
        assert!((m.rpm_to_thrust_n(1000.0) - 4.626).abs() < 1e-3);
        assert!((m.thrust_to_rpm(12.21) - 2639.6).abs() < 1.0);
        let q = MotorSpec {
            curve: ThrustCurve::QuadraticRpm,
            ..m
        };
        assert!((q.thrust_to_rpm(12.21) - 4411.0).abs() < 2.0);
    }
}
