//! Land detection: the vehicle is on the ground when it sits at the ground height recorded at
//! arming, not moving, for a confirmation time (PX4's detector also uses thrust; with a
//! fully actuated vehicle the height and stillness test is the robust part).

use crate::types::Estimate;

/// Land detector thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandDetectorConfig {
    /// Height above the ground below which the vehicle may be landed [m].
    pub max_height_m: f64,
    /// Speed below which the vehicle is still [m/s].
    pub max_speed_mps: f64,
    /// Time the conditions must hold [µs].
    pub confirm_us: u64,
}

impl Default for LandDetectorConfig {
    fn default() -> Self {
        Self {
            max_height_m: 0.12,
            max_speed_mps: 0.25,
            confirm_us: 300_000,
        }
    }
}

/// Land detector state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandDetector {
    landed: bool,
    candidate_since_us: Option<u64>,
}

impl LandDetector {
    /// Starts landed (the vehicle boots on the ground).
    pub fn new() -> Self {
        Self {
            landed: true,
            candidate_since_us: None,
        }
    }

    /// Current decision.
    pub fn landed(&self) -> bool {
        self.landed
    }

    /// Update with the estimate; `ground_z_ned` is the NED z at arming.
    pub fn update(
        &mut self,
        cfg: &LandDetectorConfig,
        now_us: u64,
        est: &Estimate,
        armed: bool,
        ground_z_ned: f64,
    ) -> bool {
        if !armed {
            self.landed = true;
            self.candidate_since_us = None;
            return true;
        }
        let height_m = ground_z_ned - est.p_ned.z;
        let on_ground = height_m < cfg.max_height_m && est.v_ned.norm() < cfg.max_speed_mps;
        if !on_ground {
            // Leaving the ground is immediate once clearly above it.
            self.candidate_since_us = None;
            if height_m > 2.0 * cfg.max_height_m {
                self.landed = false;
            }
        } else if !self.landed {
            let since = *self.candidate_since_us.get_or_insert(now_us);
            self.landed = now_us - since >= cfg.confirm_us;
        }
        self.landed
    }
}

impl Default for LandDetector {
    fn default() -> Self {
        Self::new()
    }
}
