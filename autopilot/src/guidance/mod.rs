//! Setpoints stage: turns the commander's mode, offboard inputs and the onboard mission into
//! one [`PoseReference`] for the controller.
//!
//! - Hold / Position: hold the position captured on entry, level with the current heading
//!   (a multicopter's expected hold; an inverted vehicle rights itself).
//! - Takeoff: climb at the take-off speed to the take-off height above the ground, level.
//! - Land: descend level at the landing speed until the land detector fires.
//! - Rtl: climb/fly to home at the current height, then land.
//! - Offboard: PX4 semantics (mavlink_compat §10) lifted to six degrees of freedom (DESIGN §6):
//!   a position target flies level with its yaw; an attitude target received alongside sets
//!   the attitude independently; a full Air-Ball pose setpoint sets everything at once.
//! - Mission: the onboard executor ([`mission_exec`]).
//!
//! All step-like targets pass through the [`smoother`], so the controller always receives a
//! reference with consistent velocity, acceleration and rate feed-forward; so do offboard
//! setpoints that carry derivatives but jump away from the reference ([`step_shaping`]), as
//! PX4 runs every position setpoint through its trajectory generator.

pub mod envelope;
pub mod ff_estimate;
pub mod land_detector;
pub mod mission_exec;
pub mod offboard;
pub mod smoother;
pub mod step_shaping;

use nalgebra::{UnitQuaternion, Vector3};

use crate::commander::FlightMode;
use crate::types::{Estimate, PoseReference};
use envelope::{Limit, Reported};
use ff_estimate::FfConfig;
use mission_exec::MissionExecutor;
use offboard::{FfEstimators, OffboardInputs};
use smoother::{Smoother, SmootherConfig};
use step_shaping::{StepConfig, StepShaper};

/// Guidance limits (Copy; built from parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceConfig {
    /// Reference shaping limits.
    pub smoother: SmootherConfig,
    /// When an offboard setpoint with derivatives is a jump to shape ([`step_shaping`]).
    pub steps: StepConfig,
    /// Climb speed in take-off [m/s] (PX4 `MPC_TKO_SPEED`, 1.5 m/s; gentler here).
    pub takeoff_speed_mps: f64,
    /// Descent speed in Land [m/s] (PX4 `MPC_LAND_SPEED`, 0.7 m/s).
    pub land_speed_mps: f64,
    /// Take-off height above the ground [m] (PX4 `MIS_TAKEOFF_ALT`).
    pub takeoff_alt_m: f64,
    /// Waypoint acceptance radius [m] (PX4 `NAV_ACC_RAD`).
    pub acceptance_radius_m: f64,
    /// Attitude acceptance for pose items [rad].
    pub acceptance_att_rad: f64,
    /// Feed-forward estimation for plain offboard streams ([`ff_estimate`], `OFB_FF_EST`).
    pub ff: FfConfig,
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        Self {
            smoother: SmootherConfig::default(),
            steps: StepConfig::default(),
            takeoff_speed_mps: 1.0,
            land_speed_mps: 0.7,
            takeoff_alt_m: 2.5,
            acceptance_radius_m: 0.1,
            acceptance_att_rad: 2f64.to_radians(),
            ff: FfConfig::default(),
        }
    }
}

/// What guidance reports back to the commander and telemetry each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GuidanceStatus {
    /// The take-off altitude is reached.
    pub takeoff_done: bool,
    /// The mission finished.
    pub mission_done: bool,
    /// A mission item was reached this tick (MISSION_ITEM_REACHED).
    pub item_reached: Option<u16>,
    /// The mission item being flown (MISSION_CURRENT).
    pub current_item: u16,
    /// An envelope limit bound a setpoint for the first time in this mode episode, and what
    /// asked for it ("Offboard", "Mission", ...): the operator is told once
    /// ([`envelope::Limit::text`]).
    pub limited: Option<(Limit, &'static str)>,
}

/// The setpoints stage.
#[derive(Debug, Clone)]
pub struct Guidance {
    smoother: Smoother,
    steps: StepShaper,
    last_mode: Option<FlightMode>,
    hold_p_ned: Vector3<f64>,
    hold_q_ned_frd: UnitQuaternion<f64>,
    ground_z_ned: f64,
    home_p_ned: Vector3<f64>,
    takeoff_target_z: f64,
    rtl_phase_landing: bool,
    mission: MissionExecutor,
    ff: FfEstimators,
    reported: Reported,
}

impl Guidance {
    /// Guidance at rest at the origin.
    pub fn new() -> Self {
        Self {
            smoother: Smoother::new(Vector3::zeros(), UnitQuaternion::identity()),
            steps: StepShaper::new(),
            last_mode: None,
            hold_p_ned: Vector3::zeros(),
            hold_q_ned_frd: UnitQuaternion::identity(),
            ground_z_ned: 0.0,
            home_p_ned: Vector3::zeros(),
            takeoff_target_z: 0.0,
            rtl_phase_landing: false,
            mission: MissionExecutor::new(),
            ff: FfEstimators::default(),
            reported: Reported::default(),
        }
    }

    /// The mission executor (to load items and set the current one).
    pub fn mission(&mut self) -> &mut MissionExecutor {
        &mut self.mission
    }

    /// The mission executor, read-only.
    pub fn mission_ref(&self) -> &MissionExecutor {
        &self.mission
    }

    /// Record the ground height and home position (on arming).
    pub fn set_ground(&mut self, est: &Estimate) {
        self.ground_z_ned = est.p_ned.z;
        self.home_p_ned = est.p_ned;
    }

    /// The ground height in NED z [m] recorded at arming.
    pub fn ground_z_ned(&self) -> f64 {
        self.ground_z_ned
    }

    /// Restart the reference at the estimate (disarmed: the reference follows the vehicle).
    pub fn track_estimate(&mut self, est: &Estimate) {
        self.smoother
            .reset(est.p_ned, level_with_heading(&est.q_ned_frd));
        self.last_mode = None;
    }

    /// The reference for this tick.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        cfg: &GuidanceConfig,
        now_us: u64,
        mode: FlightMode,
        takeoff_alt_above_home_m: Option<f64>,
        est: &Estimate,
        offboard: &OffboardInputs,
        dt_s: f64,
    ) -> (PoseReference, GuidanceStatus) {
        let entering = self.last_mode != Some(mode);
        self.last_mode = Some(mode);
        let mut status = GuidanceStatus {
            current_item: self.mission.current(),
            ..Default::default()
        };
        if entering {
            // Continue from the current reference so a mode change never jumps it.
            let r = *self.smoother.reference();
            self.hold_p_ned = r.p_ned;
            self.hold_q_ned_frd = level_with_heading(&r.q_ned_frd);
            self.rtl_phase_landing = false;
            self.reported.clear();
            self.smoother.take_velocity_limit();
            if mode == FlightMode::Takeoff {
                let alt = takeoff_alt_above_home_m.unwrap_or(cfg.takeoff_alt_m);
                // PX4 ("Already higher than takeoff altitude"): a take-off commanded in the
                // air never descends; it climbs to the target or holds the current height.
                self.takeoff_target_z = (self.ground_z_ned - alt.max(0.5)).min(r.p_ned.z);
                self.hold_p_ned.z = self.takeoff_target_z;
            }
            if mode == FlightMode::Offboard {
                offboard::enter(&mut self.hold_p_ned, est);
                self.steps.reset();
                self.ff.reset();
            }
        }
        let sm = &cfg.smoother;
        let mut offboard_limits = [None; 3];
        let mut land_limit = None;
        match mode {
            FlightMode::Hold
            | FlightMode::Position
            | FlightMode::Termination
            | FlightMode::Unsupported => {
                self.smoother
                    .update(sm, &self.hold_p_ned, &self.hold_q_ned_frd, None, dt_s);
            }
            FlightMode::Takeoff => {
                let target = self.hold_p_ned;
                self.smoother.update(
                    sm,
                    &target,
                    &self.hold_q_ned_frd,
                    Some(cfg.takeoff_speed_mps),
                    dt_s,
                );
                status.takeoff_done = (est.p_ned.z - self.takeoff_target_z).abs() < 0.15
                    && self.smoother.arrived(&target, 0.05);
            }
            FlightMode::Land => land_limit = self.descend(cfg, dt_s),
            FlightMode::Rtl => {
                let above_home =
                    Vector3::new(self.home_p_ned.x, self.home_p_ned.y, self.hold_p_ned.z);
                if !self.rtl_phase_landing {
                    self.smoother
                        .update(sm, &above_home, &self.hold_q_ned_frd, None, dt_s);
                    self.rtl_phase_landing = self.smoother.arrived(&above_home, 0.1);
                    self.hold_p_ned.x = above_home.x;
                    self.hold_p_ned.y = above_home.y;
                } else {
                    land_limit = self.descend(cfg, dt_s);
                }
            }
            FlightMode::Offboard => {
                let t = offboard::targets(
                    now_us,
                    offboard,
                    &sm.envelope,
                    &cfg.ff,
                    &mut self.ff,
                    &mut self.hold_p_ned,
                    &mut self.hold_q_ned_frd,
                    dt_s,
                );
                offboard_limits = t.limits;
                // Channel by channel: the smoother toward the held target, or the setpoint's
                // own trajectory as given, or, when that jumped, shaped (step_shaping).
                let st = &cfg.steps;
                let tr = t.translation.map(|x| (x, t.translation_time_us));
                let rot = t.rotation.map(|x| (x, t.rotation_time_us));
                self.steps
                    .translate(st, sm, &mut self.smoother, &t.p_ned, tr, now_us, dt_s);
                self.steps
                    .rotate(st, sm, &mut self.smoother, &t.q_ned_frd, rot, now_us, dt_s);
                if self.steps.shaping_translation() {
                    // A velocity step being ramped: the integrated position starts from the
                    // reference instead of running ahead of it at the new speed (which the
                    // reference would then catch up with, overshooting the speed).
                    let p = self.smoother.reference().p_ned;
                    for i in (0..3).filter(|&i| t.velocity_only[i]) {
                        self.hold_p_ned[i] = p[i];
                    }
                }
            }
            FlightMode::Mission => {
                let (target, st) = self.mission.update(
                    cfg,
                    est,
                    self.smoother.reference(),
                    self.ground_z_ned,
                    &self.home_p_ned,
                    dt_s,
                );
                status.item_reached = st.item_reached;
                status.mission_done = st.done;
                status.current_item = self.mission.current();
                match target {
                    mission_exec::Target::Pose {
                        p_ned,
                        q_ned_frd,
                        speed_mps,
                    } => {
                        self.smoother
                            .update(sm, &p_ned, &q_ned_frd, speed_mps, dt_s);
                    }
                    mission_exec::Target::Land => land_limit = self.descend(cfg, dt_s),
                }
            }
        }
        let [v, a, w] = offboard_limits;
        let smoothed = self.smoother.take_velocity_limit();
        status.limited = self
            .reported
            .first_new([v, a, w, smoothed, land_limit])
            .map(|l| (l, source_name(mode)));
        (*self.smoother.reference(), status)
    }

    /// Descend level at the landing speed (within `MPC_Z_VEL_MAX_DN`; the limit is returned
    /// when it bound it), the reference stopping a little below the ground so the vehicle
    /// settles with weight on the ground and the land detector can fire.
    fn descend(&mut self, cfg: &GuidanceConfig, dt_s: f64) -> Option<Limit> {
        let dn_max = cfg.smoother.envelope.z_vel_max_dn_mps;
        let limit = (cfg.land_speed_mps > dn_max).then_some(Limit::ZVelDn);
        let land_speed = cfg.land_speed_mps.min(dn_max);
        let floor_z = self.ground_z_ned + 0.3;
        let before = *self.smoother.reference();
        let q_level = level_with_heading(&before.q_ned_frd);
        let target = Vector3::new(self.hold_p_ned.x, self.hold_p_ned.y, before.p_ned.z);
        self.smoother
            .update(&cfg.smoother, &target, &q_level, None, dt_s);
        // The smoother shapes the horizontal hold and the attitude; the vertical channel is
        // ours. Integrate it from the height before the smoother's step, which has already
        // moved z by the v_z set last tick (integrating from after it doubled the rate).
        let mut r = *self.smoother.reference();
        r.v_ned.z = if before.p_ned.z < floor_z {
            land_speed
        } else {
            0.0
        };
        r.a_ned.z = 0.0;
        r.p_ned.z = (before.p_ned.z + r.v_ned.z * dt_s).min(floor_z);
        self.smoother.set(r);
        limit
    }
}

impl Default for Guidance {
    fn default() -> Self {
        Self::new()
    }
}

/// What asks for the reference in `mode`, for the operator's messages.
fn source_name(mode: FlightMode) -> &'static str {
    match mode {
        FlightMode::Offboard => "Offboard",
        FlightMode::Mission => "Mission",
        FlightMode::Takeoff => "Takeoff",
        FlightMode::Land => "Land",
        FlightMode::Rtl => "RTL",
        _ => "Hold",
    }
}

/// The level attitude with the heading of `q` (yaw kept, roll and pitch zeroed).
///
/// The heading is taken from the body x axis projected on the horizontal plane, which is
/// defined at every attitude except x pointing straight up or down; there the body −z axis's
/// projection gives it instead, so no attitude is singular.
pub fn level_with_heading(q_ned_frd: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let x = q_ned_frd * Vector3::x();
    let yaw = if x.x.hypot(x.y) > 0.1 {
        x.y.atan2(x.x)
    } else {
        let up = q_ned_frd * -Vector3::z();
        (-up.y * x.z.signum()).atan2(-up.x * x.z.signum())
    };
    UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
}

pub use mission_exec::MissionStatus;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn land_descends_at_the_landing_speed_and_stops_below_the_ground() {
        let cfg = GuidanceConfig::default();
        let mut g = Guidance::new();
        let ground = Estimate {
            p_ned: Vector3::new(1.0, 2.0, 0.0),
            ..Estimate::initial()
        };
        g.set_ground(&ground);
        let air = Estimate {
            p_ned: Vector3::new(1.0, 2.0, -5.0),
            ..Estimate::initial()
        };
        g.track_estimate(&air);
        let off = OffboardInputs::default();
        let dt = 0.004;
        let z_at = |g: &mut Guidance, steps: u32| {
            let mut z = 0.0;
            for k in 0..steps {
                let (r, _) = g.update(
                    &cfg,
                    u64::from(k) * 4000,
                    FlightMode::Land,
                    None,
                    &air,
                    &off,
                    dt,
                );
                z = r.p_ned.z;
            }
            z
        };
        let z1 = z_at(&mut g, 250);
        let z2 = z_at(&mut g, 250);
        // One second apart, at steady descent: the rate is MPC_LAND_SPEED.
        assert!(
            ((z2 - z1) - cfg.land_speed_mps).abs() < 1e-6,
            "{} m/s",
            z2 - z1
        );
        let z_end = z_at(&mut g, 5000);
        assert!((z_end - 0.3).abs() < 1e-9, "{z_end}");
    }

    #[test]
    fn a_takeoff_commanded_in_the_air_below_the_current_height_holds_it() {
        let cfg = GuidanceConfig::default();
        let mut g = Guidance::new();
        g.set_ground(&Estimate::initial());
        let air = Estimate {
            p_ned: Vector3::new(0.0, 0.0, -2.9),
            ..Estimate::initial()
        };
        g.track_estimate(&air);
        let off = OffboardInputs::default();
        let mut z = 0.0;
        for k in 0..2500u64 {
            let (r, _) = g.update(
                &cfg,
                k * 4000,
                FlightMode::Takeoff,
                Some(-1e9),
                &air,
                &off,
                0.004,
            );
            z = r.p_ned.z;
        }
        assert!((z + 2.9).abs() < 1e-9, "{z}");
        // From the ground the same command climbs to the 0.5 m floor.
        let mut g = Guidance::new();
        g.set_ground(&Estimate::initial());
        g.track_estimate(&Estimate::initial());
        for k in 0..2500u64 {
            let (r, _) = g.update(
                &cfg,
                k * 4000,
                FlightMode::Takeoff,
                Some(-1e9),
                &Estimate::initial(),
                &off,
                0.004,
            );
            z = r.p_ned.z;
        }
        assert!((z + 0.5).abs() < 1e-6, "{z}");
    }
}
