//! Airframe variations of a Monte Carlo campaign: which parameters vary, how they are drawn,
//! and the airframe of run k.
//!
//! DESIGN §7 marks inertia, motor lag, servo figures and the motor CoG as estimates, and says
//! Monte Carlo runs vary them. Each parameter is drawn independently per run from its own
//! [`SplitMix64`] stream keyed by (campaign seed, run, parameter), so enabling one parameter
//! does not change the others' draws, and run k is the same in any shard on any machine.
//!
//! | name | varies | default draw |
//! |---|---|---|
//! | `mass` | `body.mass_kg` × (1 + u) | u ~ U(−5 %, +5 %) |
//! | `inertia` | each of Ixx, Iyy, Izz × (1 + u_i), independently | u_i ~ U(−15 %, +15 %) |
//! | `cog` | `body.cog_offset_at_zero_shaft_frd_m` + d_i per axis | d_i ~ U(−3 mm, +3 mm) |
//! | `thrust` | thrust constant: the thrust table, `max_thrust_n`, quadratic a, b × (1 + u) | U(−5 %, +5 %) |
//! | `motor_tau` | both rotor-speed time constants × (1 + u) | U(−20 %, +20 %) |
//! | `servo_rate` | `servos.max_rate_deg_s` × (1 + u) | U(−10 %, +10 %) |
//! | `servo_tau` | `servos.time_constant_s` × (1 + u) | U(−20 %, +20 %) |
//!
//! The sensor-noise seed of every run is drawn too (always: runs differ in their noise).
//! The autopilot keeps its nominal model: variations are what it does not know.
//!
//! Spec syntax (`--vary`, repeatable; later specs override earlier ones):
//! `NAME=X%` uniform in ±X; `NAME=A%..B%` uniform in [A, B]; `NAME=+X%` / `NAME=-X%` the
//! same offset in every run; `NAME=0` or `NAME=off` not varied; `none` nothing varied (only
//! the noise seed). The CoG takes millimetres instead of percent (`cog=2mm`, `cog=+5mm`).
//! Relative offsets must lie in (−90 %, +400 %], CoG offsets within ±100 mm.

use serde::{Deserialize, Serialize};
use sitl::airframe::Airframe;

use super::rng::SplitMix64;

/// A varied airframe parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Param {
    /// Total mass.
    Mass,
    /// Principal moments of inertia.
    Inertia,
    /// Centre-of-gravity offset.
    Cog,
    /// Rotor thrust constant.
    Thrust,
    /// Rotor-speed time constants.
    MotorTau,
    /// Servo rate limit.
    ServoRate,
    /// Servo time constant.
    ServoTau,
}

impl Param {
    /// Every parameter, in table order.
    pub const ALL: [Param; 7] = [
        Param::Mass,
        Param::Inertia,
        Param::Cog,
        Param::Thrust,
        Param::MotorTau,
        Param::ServoRate,
        Param::ServoTau,
    ];

    /// Spec name.
    pub fn name(self) -> &'static str {
        match self {
            Param::Mass => "mass",
            Param::Inertia => "inertia",
            Param::Cog => "cog",
            Param::Thrust => "thrust",
            Param::MotorTau => "motor_tau",
            Param::ServoRate => "servo_rate",
            Param::ServoTau => "servo_tau",
        }
    }

    fn index(self) -> usize {
        self as usize
    }

    /// Stream id of the parameter's draws (fixed forever: changing it changes campaigns).
    fn stream(self) -> u64 {
        1 + self.index() as u64
    }

    fn is_length(self) -> bool {
        self == Param::Cog
    }

    /// The default draw (module table).
    pub fn default_draw(self) -> Draw {
        let pm = |x: f64| Draw::Uniform { lo: -x, hi: x };
        match self {
            Param::Mass => pm(0.05),
            Param::Inertia => pm(0.15),
            Param::Cog => pm(0.003),
            Param::Thrust => pm(0.05),
            Param::MotorTau => pm(0.20),
            Param::ServoRate => pm(0.10),
            Param::ServoTau => pm(0.20),
        }
    }

    fn parse(name: &str) -> Option<Param> {
        Param::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// Stream id of the sensor-noise seed.
const NOISE_STREAM: u64 = 0;

/// How one parameter is drawn: relative fractions (0.05 = 5 %), metres for the CoG.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Draw {
    /// Nominal in every run.
    Off,
    /// Uniform in [lo, hi).
    Uniform {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// The same offset in every run.
    Fixed(f64),
}

/// A bad `--vary` spec.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--vary `{spec}`: {message}")]
pub struct VaryError {
    /// The spec as given.
    pub spec: String,
    /// What is wrong.
    pub message: String,
}

/// The draws of every parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Variations {
    draws: [Draw; 7],
}

impl Default for Variations {
    /// The documented defaults (module table).
    fn default() -> Self {
        Self {
            draws: Param::ALL.map(Param::default_draw),
        }
    }
}

/// Relative bounds accepted (fractions).
const REL_MIN: f64 = -0.9;
const REL_MAX: f64 = 4.0;
/// CoG bound [m].
const COG_MAX_M: f64 = 0.1;

impl Variations {
    /// Nothing varied (only the noise seed).
    pub fn none() -> Self {
        Self {
            draws: [Draw::Off; 7],
        }
    }

    /// The defaults with `specs` applied in order.
    pub fn parse<S: AsRef<str>>(specs: &[S]) -> Result<Self, VaryError> {
        let mut v = Self::default();
        for spec in specs {
            v.apply_spec(spec.as_ref())?;
        }
        Ok(v)
    }

    /// The draw of `p`.
    pub fn draw(&self, p: Param) -> Draw {
        self.draws[p.index()]
    }

    /// Set the draw of `p`.
    pub fn set(&mut self, p: Param, d: Draw) {
        self.draws[p.index()] = d;
    }

    fn apply_spec(&mut self, spec: &str) -> Result<(), VaryError> {
        let err = |message: String| VaryError {
            spec: spec.to_string(),
            message,
        };
        let s = spec.trim();
        if s == "none" {
            *self = Self::none();
            return Ok(());
        }
        if s == "defaults" {
            *self = Self::default();
            return Ok(());
        }
        let (name, value) = s
            .split_once('=')
            .ok_or_else(|| err("expected NAME=VALUE, `none` or `defaults`".into()))?;
        let p = Param::parse(name.trim()).ok_or_else(|| {
            let names: Vec<&str> = Param::ALL.iter().map(|p| p.name()).collect();
            err(format!("unknown parameter (known: {})", names.join(", ")))
        })?;
        let d = parse_draw(p, value.trim()).map_err(err)?;
        self.set(p, d);
        Ok(())
    }

    /// Canonical spec strings, one per parameter (what `campaign.json` records).
    pub fn describe(&self) -> Vec<String> {
        Param::ALL
            .iter()
            .map(|&p| format!("{}={}", p.name(), fmt_draw(p, self.draw(p))))
            .collect()
    }

    /// The parameters of run `run` of a campaign seeded `seed`.
    pub fn sample(&self, seed: u64, run: u64) -> RunParams {
        let mut out = RunParams::nominal(SplitMix64::keyed(seed, run, NOISE_STREAM).next_u64());
        for p in Param::ALL {
            let mut rng = SplitMix64::keyed(seed, run, p.stream());
            let mut value = || match self.draw(p) {
                Draw::Off => 0.0,
                Draw::Fixed(x) => x,
                Draw::Uniform { lo, hi } => rng.uniform(lo, hi),
            };
            match p {
                Param::Mass => out.mass_scale = 1.0 + value(),
                Param::Inertia => {
                    for s in out.inertia_scale.iter_mut() {
                        *s = 1.0 + value();
                    }
                }
                Param::Cog => {
                    for d in out.cog_offset_m.iter_mut() {
                        *d = value();
                    }
                }
                Param::Thrust => out.thrust_scale = 1.0 + value(),
                Param::MotorTau => out.motor_tau_scale = 1.0 + value(),
                Param::ServoRate => out.servo_rate_scale = 1.0 + value(),
                Param::ServoTau => out.servo_tau_scale = 1.0 + value(),
            }
        }
        out
    }
}

fn parse_number(s: &str, unit: &str) -> Result<f64, String> {
    let body = s
        .strip_suffix(unit)
        .ok_or_else(|| format!("`{s}` needs the unit `{unit}`"))?;
    match body.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("`{s}` is not a number")),
    }
}

fn parse_draw(p: Param, v: &str) -> Result<Draw, String> {
    if v == "0" || v == "off" {
        return Ok(Draw::Off);
    }
    // Divide (not multiply by 0.01) so `15%` is the double nearest 0.15, as a literal is.
    let (unit, per, min, max) = if p.is_length() {
        ("mm", 1e3, -COG_MAX_M, COG_MAX_M)
    } else {
        ("%", 1e2, REL_MIN, REL_MAX)
    };
    let check = |x: f64| {
        if x > min && x <= max || (p.is_length() && x == min) {
            Ok(x)
        } else {
            Err(format!(
                "{} outside ({}{unit}, {}{unit}]",
                fmt_value(p, x),
                min * per,
                max * per
            ))
        }
    };
    if let Some((a, b)) = v.split_once("..") {
        let lo = check(parse_number(a.trim(), unit)? / per)?;
        let hi = check(parse_number(b.trim(), unit)? / per)?;
        if hi < lo {
            return Err(format!("empty range: {a} > {b}"));
        }
        return Ok(if hi == lo {
            Draw::Fixed(lo)
        } else {
            Draw::Uniform { lo, hi }
        });
    }
    let x = parse_number(v, unit)? / per;
    if v.starts_with('+') || v.starts_with('-') {
        return Ok(Draw::Fixed(check(x)?));
    }
    if x == 0.0 {
        return Ok(Draw::Off);
    }
    check(x)?;
    check(-x)?;
    Ok(Draw::Uniform { lo: -x, hi: x })
}

/// A signed number with at most 6 decimals and no trailing zeros (`+5`, `-0.25`).
fn trimmed(v: f64) -> String {
    let s = format!("{:+.6}", v);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "+0".to_string()
    } else {
        s.to_string()
    }
}

fn fmt_value(p: Param, x: f64) -> String {
    if p.is_length() {
        format!("{}mm", trimmed(x * 1e3))
    } else {
        format!("{}%", trimmed(x * 1e2))
    }
}

fn fmt_draw(p: Param, d: Draw) -> String {
    match d {
        Draw::Off => "off".into(),
        Draw::Fixed(x) => fmt_value(p, x),
        Draw::Uniform { lo, hi } => format!("{}..{}", fmt_value(p, lo), fmt_value(p, hi)),
    }
}

/// The drawn parameters of one run (scales are multipliers of the base airframe's values).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunParams {
    /// Sensor-noise seed of the simulator.
    pub sim_seed: u64,
    /// Mass multiplier.
    pub mass_scale: f64,
    /// Ixx, Iyy, Izz multipliers.
    pub inertia_scale: [f64; 3],
    /// CoG offset added at zero shaft angle [m], FRD.
    pub cog_offset_m: [f64; 3],
    /// Thrust-constant multiplier.
    pub thrust_scale: f64,
    /// Rotor time-constant multiplier.
    pub motor_tau_scale: f64,
    /// Servo rate-limit multiplier.
    pub servo_rate_scale: f64,
    /// Servo time-constant multiplier.
    pub servo_tau_scale: f64,
}

impl RunParams {
    /// Nothing varied, noise seed `sim_seed`.
    pub fn nominal(sim_seed: u64) -> Self {
        Self {
            sim_seed,
            mass_scale: 1.0,
            inertia_scale: [1.0; 3],
            cog_offset_m: [0.0; 3],
            thrust_scale: 1.0,
            motor_tau_scale: 1.0,
            servo_rate_scale: 1.0,
            servo_tau_scale: 1.0,
        }
    }

    /// `base` with these variations (validated by the simulator when it is built).
    pub fn apply(&self, base: &Airframe) -> Airframe {
        let mut a = base.clone();
        a.body.mass_kg *= self.mass_scale;
        for (i, s) in a.body.inertia_diag_kg_m2.iter_mut().zip(self.inertia_scale) {
            *i *= s;
        }
        for (c, d) in a
            .body
            .cog_offset_at_zero_shaft_frd_m
            .iter_mut()
            .zip(self.cog_offset_m)
        {
            *c += d;
        }
        let k = self.thrust_scale;
        a.thrust_table.force_g.iter_mut().for_each(|f| *f *= k);
        a.rotors.max_thrust_n *= k;
        a.rotors.quadratic_a_n_per_rpm2 *= k;
        a.rotors.quadratic_b_n_per_rpm *= k;
        a.rotors.time_constant_up_s *= self.motor_tau_scale;
        a.rotors.time_constant_down_s *= self.motor_tau_scale;
        a.servos.max_rate_deg_s *= self.servo_rate_scale;
        a.servos.time_constant_s *= self.servo_tau_scale;
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_to_the_stated_draws() {
        let v = Variations::parse(&["mass=10%", "cog=+5mm", "thrust=-3%..2%", "servo_tau=off"])
            .expect("valid");
        assert_eq!(v.draw(Param::Mass), Draw::Uniform { lo: -0.1, hi: 0.1 });
        assert_eq!(v.draw(Param::Cog), Draw::Fixed(0.005));
        assert_eq!(
            v.draw(Param::Thrust),
            Draw::Uniform {
                lo: -0.03,
                hi: 0.02
            }
        );
        assert_eq!(v.draw(Param::ServoTau), Draw::Off);
        assert_eq!(v.draw(Param::Inertia), Param::Inertia.default_draw());
        let n = Variations::parse(&["none", "mass=+60%"]).expect("valid");
        assert_eq!(n.draw(Param::Mass), Draw::Fixed(0.6));
        assert_eq!(n.draw(Param::Inertia), Draw::Off);
        for bad in [
            "mass",
            "mass=10",
            "wing=5%",
            "cog=5%",
            "mass=-95%",
            "mass=5%..1%",
            "mass=x%",
        ] {
            assert!(Variations::parse(&[bad]).is_err(), "{bad}");
        }
        // describe() round-trips.
        let again = Variations::parse(&v.describe()).expect("canonical specs parse");
        assert_eq!(again, v);
    }

    #[test]
    fn sampling_is_reproducible_independent_and_within_bounds() {
        let v = Variations::default();
        let a = v.sample(42, 17);
        assert_eq!(a, v.sample(42, 17));
        assert_ne!(a, v.sample(42, 18));
        assert_ne!(a.sim_seed, v.sample(43, 17).sim_seed);
        // Turning one parameter off leaves the others' draws alone.
        let mut w = v;
        w.set(Param::Mass, Draw::Off);
        let b = w.sample(42, 17);
        assert_eq!(b.mass_scale, 1.0);
        assert_eq!((b.inertia_scale, b.sim_seed), (a.inertia_scale, a.sim_seed));
        let mut lo = [f64::MAX; 4];
        let mut hi = [f64::MIN; 4];
        for run in 0..2000 {
            let p = v.sample(1, run);
            let xs = [
                p.mass_scale,
                p.inertia_scale[1],
                p.cog_offset_m[2],
                p.motor_tau_scale,
            ];
            for k in 0..4 {
                lo[k] = lo[k].min(xs[k]);
                hi[k] = hi[k].max(xs[k]);
            }
        }
        let bounds = [(0.95, 1.05), (0.85, 1.15), (-0.003, 0.003), (0.8, 1.2)];
        for k in 0..4 {
            let (a, b) = bounds[k];
            assert!(lo[k] >= a && hi[k] < b, "{k}: {} {}", lo[k], hi[k]);
            // 2000 uniform draws cover the range to within 1 %.
            assert!(
                lo[k] < a + 0.01 * (b - a) && hi[k] > b - 0.01 * (b - a),
                "{k}"
            );
        }
    }

    #[test]
    fn applied_to_the_airframe() {
        let base = Airframe::default();
        let mut p = RunParams::nominal(3);
        assert_eq!(p.apply(&base), base);
        p.mass_scale = 1.6;
        p.thrust_scale = 0.9;
        p.cog_offset_m = [0.001, 0.0, -0.002];
        let a = p.apply(&base);
        assert!((a.body.mass_kg - 1.6 * base.body.mass_kg).abs() < 1e-12);
        assert!((a.rotors.max_thrust_n - 0.9 * base.rotors.max_thrust_n).abs() < 1e-12);
        assert_eq!(a.body.cog_offset_at_zero_shaft_frd_m[2], -0.002);
        assert!(a.validate().is_ok());
    }
}
