//! Ranges of the mission file's numbers (issue 16: `duration_s = 1e300` flew 0.007 s and
//! ended with no message). Why these ends: a mission is flown in sim time counted in µs, one
//! day of it is far beyond any flight; positions are a local NED frame around home, ten
//! kilometres is beyond any mocap or test volume; a rate or turn count beyond these is no
//! maneuver the vehicle can follow. Angles that only ever enter through sin/cos are bounded
//! loosely (100 turns) so that a typo of orders of magnitude is still caught.

use bounds::Range;

/// A segment's `duration_s` [s], and the whole mission's: at least one 10 ms setpoint
/// period or so (shorter is no segment the vehicle could fly), at most a day.
pub const DURATION_S: Range = Range::closed(0.01, 86_400.0);
/// `settle_s`, `ramp_s` [s].
pub const SETTLE_S: Range = Range::closed(0.0, 86_400.0);
/// Each coordinate of a position or centre [m].
pub const COORDINATE_M: Range = Range::closed(-10_000.0, 10_000.0);
/// A circle radius or figure-eight half length [m].
pub const LENGTH_M: Range = Range::above(0.0, 10_000.0);
/// Tolerances on position [m].
pub const TOLERANCE_M: Range = Range::above(0.0, 1_000.0);
/// Tolerances on attitude [deg].
pub const TOLERANCE_DEG: Range = Range::above(0.0, 180.0);
/// A spin rate's magnitude [deg/s].
pub const RATE_DPS: Range = Range::closed(-3_600.0, 3_600.0);
/// Turns of a periodic path.
pub const TURNS: Range = Range::closed(-10_000.0, 10_000.0);
/// A periodic path's `period_s` magnitude [s].
pub const PERIOD_S: Range = Range::closed(0.01, 86_400.0);
/// Angles [deg] (rotations, rpy).
pub const ANGLE_DEG: Range = Range::closed(-36_000.0, 36_000.0);
