//! Allowed ranges of the simulator's numeric settings, shared by the `airball-sitl` command
//! line (clap value parsers: exit 2 naming the flag) and [`super::Server::bind`] (library
//! callers get an error instead of a `Duration` overflow panic or an endless spin).
//!
//! Why these ends: the pacer turns a period and the speed factor into a wall-clock `Duration`,
//! so the factor must keep that finite and non-zero (below 1e-3 a 4 ms exchange would take
//! over 4 s of wall time; above 1e4 pacing is indistinguishable from `max`). The exchange rate
//! is the autopilot's control tick: below 10 Hz no controller flies, above 10 kHz the
//! exchange is shorter than a loopback round trip. Truth and spin bounds keep their periods
//! representable and a spin from holding a core for more than a second.

use bounds::Range;

use crate::sim::{MAX_PHYSICS_RATE_HZ, MIN_PHYSICS_RATE_HZ};

/// `--speed-factor X` (X × wall time; `max` is separate).
pub const SPEED_FACTOR: Range = Range::closed(1e-3, 1e4);
/// `--rate` physics rate [Hz].
pub const PHYSICS_RATE_HZ: Range = Range::closed(MIN_PHYSICS_RATE_HZ, MAX_PHYSICS_RATE_HZ);
/// `--lockstep-rate` exchange rate [Hz].
pub const LOCKSTEP_RATE_HZ: Range = Range::closed(10.0, 10_000.0);
/// `--truth-rate` ground-truth rate [Hz of sim time].
pub const TRUTH_RATE_HZ: Range = Range::closed(0.1, 10_000.0);
/// `--spin-us` busy wait before blocking [µs].
pub const SPIN_US_MAX: u64 = 1_000_000;
