//! Named numeric ranges for the inputs of every Air-Ball process: command-line flags
//! (`airball-sitl`, `airball-autopilot`, `airball`) and file fields (airframe, mission).
//!
//! Why a crate of its own: the three command lines and the two file formats must refuse an
//! out-of-range number the same way — at start, naming the input and the allowed range —
//! instead of each growing ad-hoc `x > 0.0` checks that let `1e300` or `1e-300` through to a
//! `Duration` overflow panic or a spin that never ends (issue 16). A [`Range`] is the one
//! place such a bound is written; [`Range::parser`] turns it into a clap `value_parser`
//! (clap then names the flag and exits with status 2) and [`Range::check`] checks a file field.
//!
//! NaN and ±∞ are outside every range.

use std::fmt;

/// An interval of `f64`: `min..=max`, or `min<..=max` when the lower end is open.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end.
    pub min: f64,
    /// Upper end (always included).
    pub max: f64,
    /// Whether `min` itself is excluded (`x > min` rather than `x ≥ min`).
    pub min_open: bool,
}

impl Range {
    /// `min..=max`.
    pub const fn closed(min: f64, max: f64) -> Self {
        Self {
            min,
            max,
            min_open: false,
        }
    }

    /// `min<..=max` (e.g. a duration that must be positive but bounded).
    pub const fn above(min: f64, max: f64) -> Self {
        Self {
            min,
            max,
            min_open: true,
        }
    }

    /// Whether `x` is inside (never for NaN or ±∞).
    pub fn contains(&self, x: f64) -> bool {
        let low = if self.min_open {
            x > self.min
        } else {
            x >= self.min
        };
        x.is_finite() && low && x <= self.max
    }

    /// `x` when inside, else an error naming `name`, the value and this range.
    pub fn check(&self, name: &str, x: f64) -> Result<f64, OutOfRange> {
        if self.contains(x) {
            Ok(x)
        } else {
            Err(OutOfRange {
                name: name.to_string(),
                value: num(x),
                range: *self,
            })
        }
    }

    /// A clap `value_parser` for a flag of this range: parses an `f64` and checks it. Clap
    /// prefixes the message with the flag's name and exits with status 2.
    pub fn parser(self) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
        move |s: &str| match s.trim().parse::<f64>() {
            Ok(x) if self.contains(x) => Ok(x),
            Ok(_) => Err(format!("must be within {self}")),
            Err(_) => Err(format!("not a number (allowed: {self})")),
        }
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sep = if self.min_open { "<..=" } else { "..=" };
        write!(f, "{}{sep}{}", num(self.min), num(self.max))
    }
}

/// `x` as typed by a person: `1e300` rather than 301 digits, `0.001` as is.
pub fn num(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && a != 0.0 && !(1e-4..1e6).contains(&a) {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

/// A value outside its [`Range`]: "`name` must be within min..=max (got value)".
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfRange {
    /// The flag or dotted field name.
    pub name: String,
    /// The value as given.
    pub value: String,
    /// The allowed range.
    pub range: Range,
}

impl OutOfRange {
    /// The message without the name ("must be within 0<..=86400 (got 1e300)"), for callers
    /// whose error type names the field itself.
    pub fn reason(&self) -> String {
        format!("must be within {} (got {})", self.range, self.value)
    }
}

impl fmt::Display for OutOfRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.name, self.reason())
    }
}

impl std::error::Error for OutOfRange {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_nan_and_infinities() {
        let r = Range::above(0.0, 10.0);
        assert!(!r.contains(0.0) && r.contains(1e-9) && r.contains(10.0) && !r.contains(10.5));
        let c = Range::closed(0.0, 10.0);
        assert!(c.contains(0.0));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(!r.contains(bad) && !c.contains(bad));
        }
    }

    #[test]
    fn messages_name_the_input_and_the_range() {
        let e = Range::above(0.0, 86400.0)
            .check("segment[0].duration_s", 1e300)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "segment[0].duration_s must be within 0<..=86400 (got 1e300)"
        );
        let p = Range::closed(0.001, 1000.0).parser();
        assert_eq!(p("2"), Ok(2.0));
        assert_eq!(p("1e-300"), Err("must be within 0.001..=1000".to_string()));
        assert!(p("fast").unwrap_err().contains("not a number"));
    }
}
