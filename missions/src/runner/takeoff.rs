//! The take-off, flown in OFFBOARD from the ground as a generated two-segment mission: a
//! minimum-jerk climb from the resting pose to the hover point (and the mission's initial
//! attitude), then a hold while the hover point is captured as the mission origin.
//!
//! Why not MAV_CMD_NAV_TAKEOFF: offboard from the ground uses only what the mission itself
//! needs (the pose-setpoint stream), puts the vehicle exactly on the hover point at the
//! mission's initial attitude with feed-forward all the way, and needs no home altitude (AMSL)
//! nor a second hand-over from AUTO.TAKEOFF to OFFBOARD in the air. It is the PX4 ROS 2
//! offboard example's sequence: stream setpoints, switch to OFFBOARD, arm.

use nalgebra::{UnitQuaternion, Vector3};

use crate::{Mission, MissionError};

/// Take-off geometry and timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TakeoffConfig {
    /// Height of the hover point above the resting position [m] (default 3: `translate_z`
    /// descends 1 m from it, and the thesis flew a few metres up).
    pub hover_height_m: f64,
    /// Peak climb speed [m/s] (default 1; a minimum-jerk move peaks at 1.875 × its mean).
    pub climb_speed_mps: f64,
    /// Peak rotation rate while turning to the mission's initial attitude [deg/s] (default 45).
    pub turn_rate_dps: f64,
    /// Shortest climb [s] (default 3).
    pub min_climb_s: f64,
    /// Hold at the hover point before the mission starts [s] (default 2): lets the take-off
    /// transient settle before the origin is captured.
    pub hold_s: f64,
    /// Averaging window at the end of the hold for the origin capture [s] (default 0.5).
    pub capture_s: f64,
}

impl Default for TakeoffConfig {
    fn default() -> Self {
        Self {
            hover_height_m: 3.0,
            climb_speed_mps: 1.0,
            turn_rate_dps: 45.0,
            min_climb_s: 3.0,
            hold_s: 2.0,
            capture_s: 0.5,
        }
    }
}

/// Peak-to-mean ratio of the quintic minimum-jerk profile (its speed peaks at 15/8 of the mean).
const MIN_JERK_PEAK: f64 = 1.875;

impl TakeoffConfig {
    /// Check the values (all finite; heights, speeds and times positive; capture within hold).
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("hover height", self.hover_height_m),
            ("climb speed", self.climb_speed_mps),
            ("turn rate", self.turn_rate_dps),
            ("minimum climb time", self.min_climb_s),
            ("hold time", self.hold_s),
            ("capture window", self.capture_s),
        ];
        for (what, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("take-off {what} must be > 0 (got {v})"));
            }
        }
        if self.capture_s > self.hold_s {
            return Err(format!(
                "take-off capture window {} s must not exceed the hold {} s",
                self.capture_s, self.hold_s
            ));
        }
        Ok(())
    }

    /// Climb duration [s] for a move of `distance_m` and a rotation of `angle_rad`.
    pub fn climb_duration_s(&self, distance_m: f64, angle_rad: f64) -> f64 {
        let by_speed = MIN_JERK_PEAK * distance_m / self.climb_speed_mps;
        let by_turn = MIN_JERK_PEAK * angle_rad.to_degrees() / self.turn_rate_dps;
        by_speed.max(by_turn).max(self.min_climb_s)
    }
}

fn toml_vec(v: &Vector3<f64>) -> String {
    format!("[{:.9}, {:.9}, {:.9}]", v.x, v.y, v.z)
}

fn toml_quat(q: &UnitQuaternion<f64>) -> String {
    format!(
        "{{ quaternion = [{:.9}, {:.9}, {:.9}, {:.9}] }}",
        q.w, q.i, q.j, q.k
    )
}

/// The take-off mission, positions relative to the resting position `p_start` (so offset the
/// reference by it): from rest at attitude `q_start` to `hover_rel_ned` (the hover point plus
/// the mission's initial position) at attitude `q_target`, then the hold.
pub fn takeoff_mission(
    config: &TakeoffConfig,
    q_start: &UnitQuaternion<f64>,
    hover_rel_ned: &Vector3<f64>,
    q_target: &UnitQuaternion<f64>,
) -> Result<Mission, MissionError> {
    let climb_s = config.climb_duration_s(hover_rel_ned.norm(), q_start.angle_to(q_target));
    let text = format!(
        r#"name = "takeoff"
description = "Climb from rest to the hover point, then hold"
reproduces = "airball fly take-off"

[tolerance]
position_max_m = 1.0
attitude_max_deg = 30.0

[initial]
position_ned_m = [0.0, 0.0, 0.0]
attitude = {q0}

[[segment]]
name = "climb"
duration_s = {climb_s:.6}
profile = "smooth"
position_ned_m = {p1}
attitude = {q1}

[[segment]]
name = "hold"
duration_s = {hold_s:.6}
profile = "hold"
"#,
        q0 = toml_quat(q_start),
        p1 = toml_vec(hover_rel_ned),
        q1 = toml_quat(q_target),
        hold_s = config.hold_s,
    );
    Mission::from_toml_str(&text, "<take-off>")
}
