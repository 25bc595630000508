//! Onboard mission execution: one item at a time, each reached within the acceptance radius
//! (and attitude, for Air-Ball pose items) and then held for its hold time, as PX4's navigator.
//!
//! Items arrive already converted to the local NED frame (the mission protocol converts
//! global coordinates about home), so this module is pure geometry and timing.

use nalgebra::{UnitQuaternion, Vector3};

use super::{GuidanceConfig, level_with_heading};
use crate::types::{Estimate, PoseReference};

/// A mission item in local terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavItem {
    /// Climb to a height above the ground [m] (MAV_CMD_NAV_TAKEOFF).
    Takeoff {
        /// Height above the arming point [m].
        alt_above_ground_m: f64,
    },
    /// Fly to a position, level with an optional heading (MAV_CMD_NAV_WAYPOINT).
    Waypoint {
        /// Position [m], NED.
        p_ned: Vector3<f64>,
        /// Heading [rad], None = keep.
        yaw_rad: Option<f64>,
        /// Hold time after arrival [s].
        hold_s: f64,
    },
    /// Fly to a full pose (MAV_CMD_AIRBALL_NAV_POSE).
    Pose {
        /// Position [m], NED.
        p_ned: Vector3<f64>,
        /// Attitude FRD → NED.
        q_ned_frd: UnitQuaternion<f64>,
        /// Hold time after arrival [s].
        hold_s: f64,
    },
    /// Hold the current position for a time (MAV_CMD_NAV_LOITER_TIME).
    LoiterTime {
        /// Time [s].
        time_s: f64,
    },
    /// Change the travel speed (MAV_CMD_DO_CHANGE_SPEED).
    ChangeSpeed {
        /// Speed [m/s].
        speed_mps: f64,
    },
    /// Land here (MAV_CMD_NAV_LAND).
    Land,
    /// Return above home and land (MAV_CMD_NAV_RETURN_TO_LAUNCH).
    ReturnToLaunch,
}

/// What the executor asks of the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// Fly the smoother toward this pose.
    Pose {
        /// Position [m], NED.
        p_ned: Vector3<f64>,
        /// Attitude.
        q_ned_frd: UnitQuaternion<f64>,
        /// Speed limit [m/s] (DO_CHANGE_SPEED), None = default.
        speed_mps: Option<f64>,
    },
    /// Descend and land.
    Land,
}

/// Events of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MissionStatus {
    /// Item reached this tick.
    pub item_reached: Option<u16>,
    /// The last item finished.
    pub done: bool,
}

/// The executor's state.
#[derive(Debug, Clone, Default)]
pub struct MissionExecutor {
    items: Vec<NavItem>,
    current: usize,
    held_s: f64,
    arrived: bool,
    speed_mps: Option<f64>,
    anchor: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    finished: bool,
}

impl MissionExecutor {
    /// An empty mission.
    pub fn new() -> Self {
        Self::default()
    }

    /// Replace the items (upload); restarts at item 0.
    pub fn load(&mut self, items: Vec<NavItem>) {
        self.items = items;
        self.set_current(0);
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// No items.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The item being flown.
    pub fn current(&self) -> u16 {
        u16::try_from(self.current).unwrap_or(u16::MAX)
    }

    /// Jump to an item; false when out of range.
    pub fn set_current(&mut self, seq: usize) -> bool {
        if seq > self.items.len() {
            return false;
        }
        self.current = seq;
        self.held_s = 0.0;
        self.arrived = false;
        self.anchor = None;
        self.finished = false;
        true
    }

    /// Advance one tick.
    pub fn update(
        &mut self,
        cfg: &GuidanceConfig,
        est: &Estimate,
        reference: &PoseReference,
        ground_z_ned: f64,
        home_p_ned: &Vector3<f64>,
        dt_s: f64,
    ) -> (Target, MissionStatus) {
        let mut status = MissionStatus::default();
        // Skip instantaneous items.
        while let Some(NavItem::ChangeSpeed { speed_mps }) = self.items.get(self.current) {
            self.speed_mps = Some(*speed_mps);
            status.item_reached = Some(self.current());
            self.advance();
        }
        let anchor = *self
            .anchor
            .get_or_insert((reference.p_ned, level_with_heading(&reference.q_ned_frd)));
        let Some(item) = self.items.get(self.current).copied() else {
            if !self.finished {
                self.finished = true;
                status.done = true;
            }
            return (self.hold(anchor), status);
        };
        let (target, hold_s) = match item {
            NavItem::Takeoff { alt_above_ground_m } => {
                let p = Vector3::new(anchor.0.x, anchor.0.y, ground_z_ned - alt_above_ground_m);
                (
                    Target::Pose {
                        p_ned: p,
                        q_ned_frd: anchor.1,
                        speed_mps: self.speed_mps,
                    },
                    0.0,
                )
            }
            NavItem::Waypoint {
                p_ned,
                yaw_rad,
                hold_s,
            } => {
                let q =
                    yaw_rad.map_or(anchor.1, |y| UnitQuaternion::from_euler_angles(0.0, 0.0, y));
                (
                    Target::Pose {
                        p_ned,
                        q_ned_frd: q,
                        speed_mps: self.speed_mps,
                    },
                    hold_s,
                )
            }
            NavItem::Pose {
                p_ned,
                q_ned_frd,
                hold_s,
            } => (
                Target::Pose {
                    p_ned,
                    q_ned_frd,
                    speed_mps: self.speed_mps,
                },
                hold_s,
            ),
            NavItem::LoiterTime { time_s } => (self.hold(anchor), time_s),
            NavItem::ReturnToLaunch => {
                let p = Vector3::new(home_p_ned.x, home_p_ned.y, anchor.0.z);
                let arrived = (reference.p_ned - p).norm() < cfg.acceptance_radius_m;
                if arrived {
                    (Target::Land, f64::INFINITY)
                } else {
                    (
                        Target::Pose {
                            p_ned: p,
                            q_ned_frd: anchor.1,
                            speed_mps: self.speed_mps,
                        },
                        0.0,
                    )
                }
            }
            NavItem::Land => (Target::Land, f64::INFINITY),
            NavItem::ChangeSpeed { .. } => (self.hold(anchor), 0.0),
        };
        if !self.arrived {
            self.arrived = match target {
                Target::Pose {
                    p_ned, q_ned_frd, ..
                } => {
                    (est.p_ned - p_ned).norm() < cfg.acceptance_radius_m
                        && est.q_ned_frd.angle_to(&q_ned_frd) < cfg.acceptance_att_rad
                        && (reference.p_ned - p_ned).norm() < 1e-3
                }
                Target::Land => false,
            };
            if self.arrived {
                status.item_reached = Some(self.current());
            }
        } else {
            self.held_s += dt_s;
        }
        if self.arrived && self.held_s >= hold_s {
            self.advance();
            // The next item starts from where this one ended.
            if let Target::Pose {
                p_ned, q_ned_frd, ..
            } = target
            {
                self.anchor = Some((p_ned, q_ned_frd));
            }
        }
        (target, status)
    }

    fn hold(&self, anchor: (Vector3<f64>, UnitQuaternion<f64>)) -> Target {
        Target::Pose {
            p_ned: anchor.0,
            q_ned_frd: anchor.1,
            speed_mps: self.speed_mps,
        }
    }

    fn advance(&mut self) {
        self.current += 1;
        self.held_s = 0.0;
        self.arrived = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est_at(p: Vector3<f64>, q: UnitQuaternion<f64>) -> Estimate {
        Estimate {
            p_ned: p,
            q_ned_frd: q,
            ..Estimate::initial()
        }
    }

    #[test]
    fn items_are_flown_in_order_with_hold_times() {
        let cfg = GuidanceConfig::default();
        let mut m = MissionExecutor::new();
        let q90 = UnitQuaternion::from_euler_angles(0.0, 0.0, 1.0);
        m.load(vec![
            NavItem::Waypoint {
                p_ned: Vector3::new(1.0, 0.0, -2.0),
                yaw_rad: None,
                hold_s: 1.0,
            },
            NavItem::ChangeSpeed { speed_mps: 0.5 },
            NavItem::Pose {
                p_ned: Vector3::new(1.0, 1.0, -2.0),
                q_ned_frd: q90,
                hold_s: 0.0,
            },
        ]);
        let start = PoseReference::hold(Vector3::new(0.0, 0.0, -2.0), UnitQuaternion::identity());
        let mut reached = vec![];
        // Pretend the vehicle teleports to each target: arrival then hold.
        let mut pose = (start.p_ned, start.q_ned_frd);
        for _ in 0..2000 {
            let r = PoseReference::hold(pose.0, pose.1);
            let (t, st) = m.update(
                &cfg,
                &est_at(pose.0, pose.1),
                &r,
                0.0,
                &Vector3::zeros(),
                0.01,
            );
            if let Some(i) = st.item_reached {
                reached.push(i);
            }
            if let Target::Pose {
                p_ned,
                q_ned_frd,
                speed_mps,
            } = t
            {
                pose = (p_ned, q_ned_frd);
                if m.current() == 2 {
                    assert_eq!(speed_mps, Some(0.5));
                }
            }
            if st.done {
                break;
            }
        }
        assert_eq!(reached, vec![0, 1, 2]);
        assert_eq!(m.current(), 3);
    }
}
