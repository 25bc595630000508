//! Flying without a position: PX4's Descend.
//!
//! When the position estimate is lost (no mocap, no GPS) the commander lands, but a landing
//! flown on the dead-reckoned horizontal estimate chases its drift (it grows with the square
//! of time), and the controller without a valid position holds no height at all. PX4 then
//! flies *Descend*: level, no horizontal position or velocity feedback, height and vertical
//! speed from the estimator (barometer-aided), at the landing speed. The same here: the
//! controller and the land detector are given the estimate with its horizontal position and
//! velocity replaced by the reference's (so they contribute no error) and marked valid; the
//! vertical channel is the estimator's own. Telemetry keeps the true estimate (invalid).

use crate::types::{Estimate, PoseReference};

/// How far below the ground the landing reference must be to count as bottomed out [m]
/// (guidance stops it 0.3 m below, so that the vehicle settles with weight on the ground).
const BOTTOMED_BELOW_GROUND_M: f64 = 0.1;
/// How long the reference must stay bottomed out [µs].
const BOTTOMED_CONFIRM_US: u64 = 1_500_000;
/// Largest estimated vertical speed of a vehicle at rest [m/s] (barometric: noisy).
const MAX_REST_VZ_MPS: f64 = 0.5;

/// Touchdown without a position. The land detector judges height above the arming point,
/// which without mocap or GPS rests on the barometer (0.2 m, 1σ) and can miss the ground by
/// more than its 0.12 m window; what is certain is the landing reference: once it has bottomed
/// out below the ground for 1.5 s with the vehicle not moving vertically, the vehicle is down
/// (it tracks the reference within centimetres; an estimate too high by more than the 0.3 m
/// the reference goes below ground leaves it hovering that little above the ground, and the
/// disarm drops it from there).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BlindTouchdown {
    since_us: Option<u64>,
}

impl BlindTouchdown {
    /// Not down.
    pub fn new() -> Self {
        Self::default()
    }

    /// One tick of a landing without a position; returns whether the vehicle is down.
    pub fn update(
        &mut self,
        now_us: u64,
        reference: &PoseReference,
        ground_z_ned: f64,
        est: &Estimate,
    ) -> bool {
        let bottomed = reference.p_ned.z > ground_z_ned + BOTTOMED_BELOW_GROUND_M
            && reference.v_ned.z.abs() < 1e-6
            && est.v_ned.z.abs() < MAX_REST_VZ_MPS;
        if !bottomed {
            self.since_us = None;
            return false;
        }
        let since = *self.since_us.get_or_insert(now_us);
        now_us.saturating_sub(since) >= BOTTOMED_CONFIRM_US
    }

    /// Forget (position back, or disarmed).
    pub fn reset(&mut self) {
        self.since_us = None;
    }
}

/// The estimate the controller flies while the position is invalid (see the module docs).
pub fn altitude_only(est: &Estimate, reference: &PoseReference) -> Estimate {
    let mut e = *est;
    e.p_ned.x = reference.p_ned.x;
    e.p_ned.y = reference.p_ned.y;
    e.v_ned.x = reference.v_ned.x;
    e.v_ned.y = reference.v_ned.y;
    e.position_valid = est.attitude_valid;
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn keeps_the_vertical_channel_and_hides_the_horizontal_drift() {
        let mut est = Estimate::initial();
        est.p_ned = Vector3::new(3.0, -2.0, -1.5);
        est.v_ned = Vector3::new(0.4, 0.3, 0.7);
        est.attitude_valid = true;
        let r = PoseReference::hold(Vector3::new(1.0, 1.0, -1.0), UnitQuaternion::identity());
        let e = altitude_only(&est, &r);
        assert_eq!(e.p_ned, Vector3::new(1.0, 1.0, -1.5));
        assert_eq!(e.v_ned, Vector3::new(0.0, 0.0, 0.7));
        assert!(e.position_valid);
        est.attitude_valid = false;
        assert!(!altitude_only(&est, &r).position_valid);
    }

    #[test]
    fn touchdown_needs_the_reference_bottomed_out_for_a_while() {
        let mut t = BlindTouchdown::new();
        let ground = -0.45;
        let mut est = Estimate::initial();
        let mut r = PoseReference::hold(Vector3::new(0.0, 0.0, -1.0), UnitQuaternion::identity());
        r.v_ned.z = 0.7;
        assert!(!t.update(0, &r, ground, &est), "still descending");
        r.p_ned.z = ground + 0.3;
        r.v_ned.z = 0.0;
        assert!(!t.update(1_000_000, &r, ground, &est));
        assert!(!t.update(2_400_000, &r, ground, &est));
        assert!(t.update(2_500_000, &r, ground, &est));
        est.v_ned.z = 0.8;
        assert!(!t.update(2_600_000, &r, ground, &est), "moving: not down");
        est.v_ned.z = 0.0;
        assert!(!t.update(2_700_000, &r, ground, &est), "timer restarted");
        t.reset();
        assert!(!t.update(9_000_000, &r, ground, &est));
    }
}
