//! A mission flown in process as `airball fly` flies it over MAVLink (`runner::flight`), on
//! the same vehicle clock and with the same sequence, setpoint stream and scoring:
//!
//! 1. wait for a valid estimate (the runner waits for LOCAL_POSITION_NED);
//! 2. stream the resting pose for `prestream_s`, then OFFBOARD and arm, retried every 0.5 s of
//!    sim time while refused (the estimator needs a moment), within `engage_timeout_s`;
//! 3. take off with the runner's generated take-off mission (`runner::takeoff`), capture the
//!    hover point as the origin (estimate mean over the last `capture_s`; the frame offset
//!    local − truth as the runner captures it);
//! 4. stream `mission.reference_at(t)` as full pose setpoints every `1/setpoint_rate_hz`,
//!    stamped `lookahead_s` ahead and bridged to the vehicle clock exactly as the autopilot's
//!    runtime does it (`autopilot::runtime::bridge_latency`), held between setpoints;
//! 5. log a [`LogRow`] per `1/log_rate_hz` of ground truth over the mission (+ `tail_s`);
//! 6. land (NAV_LAND), disarm after `land_timeout_s` if needed (optional: batch runs may skip
//!    it, it is not scored).
//!
//! The rows are scored by [`crate::report::summarize`], the report's own per-segment check of
//! the mission file's tolerances. Everything is a function of the airframe, the seed and the
//! configs: the same inputs give bit-identical rows.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use autopilot::commander::{FlightMode, Request};
use autopilot::runtime::bridge_latency;
use autopilot::types::PoseReference;
use autopilot::vehicle::VehicleConfig;
use nalgebra::{UnitQuaternion, Vector3};
use sitl::airframe::Airframe;
use sitl::sim::SimError;

use super::profile::{Laps, StageTimes};
use super::rig::Rig;
use crate::report::{LogRow, LogSample, Summary, summarize};
use crate::runner::clock::{SetpointSchedule, mission_time_s, time_boot_ms};
use crate::runner::flight::FlightConfig;
use crate::runner::setpoint::{PoseSetpoint, SentSetpoints};
use crate::runner::takeoff::{TakeoffConfig, takeoff_mission};
use crate::{Mission, Reference};

/// Retry spacing of a refused OFFBOARD or arm request [µs of sim time] (the runner's).
const RETRY_US: u64 = 500_000;
/// GCS heartbeat period [µs of sim time] (the runner sends one every 0.5 s).
const HEARTBEAT_US: u64 = 500_000;
/// After the disarm command, how long to wait before forcing it [µs].
const FORCE_DISARM_US: u64 = 10_000_000;
/// Ticks between checks of the stop flag.
const STOP_CHECK_TICKS: u64 = 256;
/// Farther than this from home the flight has diverged [m].
const DIVERGED_M: f64 = 1000.0;

/// How the flight is flown (the `airball fly` defaults, [`FlightConfig::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InprocConfig {
    /// Take-off geometry and timing.
    pub takeoff: TakeoffConfig,
    /// Pose setpoints per second of sim time [Hz] (default 50).
    pub setpoint_rate_hz: f64,
    /// Setpoint stamp ahead of the vehicle clock [s] (default 0.01).
    pub lookahead_s: f64,
    /// Log rows per second of sim time [Hz] (default 50).
    pub log_rate_hz: f64,
    /// Resting-pose stream before OFFBOARD [s] (default 1).
    pub prestream_s: f64,
    /// Logging past the mission end [s] (default 0.5).
    pub tail_s: f64,
    /// Farthest the captured hover point may lie from the commanded one [m] (default 0.5).
    pub hover_reach_m: f64,
    /// Time to a valid estimate and then to OFFBOARD + armed [s] (default 30).
    pub engage_timeout_s: f64,
    /// Land and wait for the disarm after the mission (default true).
    pub land: bool,
    /// Time from the land command to a commanded disarm [s] (default 60).
    pub land_timeout_s: f64,
    /// Time each stage of the tick ([`InprocStats::stages`]; default false: the clock reads
    /// cost about 5 % of a tick).
    pub profile: bool,
}

impl From<&FlightConfig> for InprocConfig {
    fn from(f: &FlightConfig) -> Self {
        Self {
            takeoff: f.takeoff,
            setpoint_rate_hz: f.setpoint_rate_hz,
            lookahead_s: f.lookahead_s,
            log_rate_hz: f.log_rate_hz,
            prestream_s: f.prestream_s,
            tail_s: f.tail_s,
            hover_reach_m: f.hover_reach_m,
            engage_timeout_s: f.engage_timeout_s,
            land: true,
            land_timeout_s: f.land_timeout_s,
            profile: false,
        }
    }
}

impl Default for InprocConfig {
    fn default() -> Self {
        Self::from(&FlightConfig::new(1))
    }
}

/// Why an in-process flight could not be flown or ended early.
#[derive(Debug, thiserror::Error)]
pub enum InprocError {
    /// The simulator refused the airframe or rate.
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    /// The take-off profile could not be built.
    #[error("take-off profile: {0}")]
    Takeoff(String),
    /// The stop flag was raised.
    #[error("interrupted")]
    Interrupted,
    /// The vehicle refused, misbehaved or diverged; the flight ended (and landed if it could).
    #[error("{0}")]
    Aborted(String),
}

/// Counters and timing of one flight.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct InprocStats {
    /// Control ticks run.
    pub ticks: u64,
    /// Sim time at the end [s].
    pub sim_s: f64,
    /// Mission sim time flown [s].
    pub mission_sim_s: f64,
    /// Wall time of the whole flight [s] (the one figure not determined by the inputs).
    pub wall_s: f64,
    /// Pose setpoints given to the vehicle.
    pub setpoints: u64,
    /// Landed and disarmed at the end.
    pub landed: bool,
    /// Wall time per stage, when profiled ([`InprocConfig::profile`]).
    pub stages: Option<StageTimes>,
}

impl InprocStats {
    /// Sim time per wall time of the whole flight (0 when not measurable).
    pub fn real_time_factor(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.sim_s / self.wall_s
        } else {
            0.0
        }
    }
}

/// What a flight produced.
#[derive(Debug, Clone)]
pub struct InprocOutcome {
    /// Logged rows (the `log.csv` of `airball fly`).
    pub rows: Vec<LogRow>,
    /// Their per-segment statistics against the mission's tolerances.
    pub summary: Summary,
    /// Counters and timing.
    pub stats: InprocStats,
    /// Why it ended early, if it did (the summary then fails on coverage).
    pub error: Option<String>,
}

impl InprocOutcome {
    /// Flown to the end and within every tolerance.
    pub fn pass(&self) -> bool {
        self.error.is_none() && self.summary.pass
    }
}

/// The source of setpoints in force.
enum Track {
    None,
    Hold(PoseSetpoint),
    Reference {
        mission: Box<Mission>,
        t0_us: u64,
        origin_ned: Vector3<f64>,
    },
}

impl Track {
    fn setpoint_at(&self, stamp_us: u64) -> Option<PoseSetpoint> {
        match self {
            Track::None => None,
            Track::Hold(sp) => Some(PoseSetpoint { stamp_us, ..*sp }),
            Track::Reference {
                mission,
                t0_us,
                origin_ned,
            } => {
                let r = mission
                    .reference_at(mission_time_s(stamp_us, *t0_us))
                    .offset(origin_ned);
                Some(PoseSetpoint::from_reference(stamp_us, &r))
            }
        }
    }
}

/// Where the mission is logged.
#[derive(Debug, Clone, Copy)]
struct Window {
    t0_us: u64,
    end_us: u64,
    origin_ned: Vector3<f64>,
    frame_offset_ned: Vector3<f64>,
}

/// The flight in progress.
struct Flight<'a> {
    rig: Rig,
    cfg: InprocConfig,
    mission: &'a Mission,
    track: Track,
    schedule: SetpointSchedule,
    sent: SentSetpoints,
    next_heartbeat_us: u64,
    rows: Vec<LogRow>,
    stats: InprocStats,
    stages: StageTimes,
    stop: Option<&'a AtomicBool>,
}

fn secs_us(s: f64) -> u64 {
    if s.is_finite() && s > 0.0 {
        (s * 1e6).round() as u64
    } else {
        0
    }
}

impl<'a> Flight<'a> {
    fn new(
        rig: Rig,
        mission: &'a Mission,
        cfg: InprocConfig,
        stop: Option<&'a AtomicBool>,
    ) -> Self {
        Self {
            rig,
            cfg,
            mission,
            track: Track::None,
            schedule: SetpointSchedule::new(cfg.setpoint_rate_hz, cfg.lookahead_s),
            sent: SentSetpoints::default(),
            next_heartbeat_us: 0,
            rows: Vec::new(),
            stats: InprocStats::default(),
            stages: StageTimes::default(),
            stop,
        }
    }

    /// One tick: physics, then this tick's heartbeat and setpoint (they arrive before the
    /// autopilot steps on the frame, as over the links), then the vehicle.
    fn tick(&mut self) -> Result<(), InprocError> {
        let mut laps = Laps::start(self.cfg.profile);
        let mut st = self.stages;
        self.rig.step_physics();
        Laps::lap(&mut laps, &mut st.physics_s);
        let frame = self.rig.sim.sample_sensors();
        Laps::lap(&mut laps, &mut st.sensors_s);
        let now = frame.time_us;
        if now >= self.next_heartbeat_us {
            self.rig.vehicle.gcs_heartbeat(now);
            self.next_heartbeat_us = now + HEARTBEAT_US;
        }
        if !matches!(self.track, Track::None)
            && let Some(stamp) = self.schedule.due(now)
            && let Some(sp) = self.track.setpoint_at(stamp)
        {
            let r = PoseReference {
                p_ned: sp.p_ned,
                v_ned: sp.v_ned,
                a_ned: sp.a_ned,
                q_ned_frd: sp.q_ned_frd,
                omega_frd: sp.omega_frd,
                // AIRBALL_POSE_SETPOINT carries no angular acceleration.
                omega_dot_frd: Vector3::zeros(),
            };
            let r = bridge_latency(&r, now, time_boot_ms(stamp));
            self.rig.vehicle.set_pose_target(now, r);
            self.sent.push(now, sp);
            self.stats.setpoints += 1;
        }
        Laps::lap(&mut laps, &mut st.setpoint_s);
        self.rig.control(&frame);
        Laps::lap(&mut laps, &mut st.vehicle_s);
        self.stages = st;
        self.stats.ticks += 1;
        if self.stats.ticks.is_multiple_of(STOP_CHECK_TICKS)
            && self.stop.is_some_and(|s| s.load(Ordering::Relaxed))
        {
            return Err(InprocError::Interrupted);
        }
        Ok(())
    }

    fn set_track(&mut self, track: Track) {
        self.track = track;
        self.schedule.reset();
    }

    /// Tick until sim time `until_us`, checking `check` after each tick.
    fn run_until(
        &mut self,
        until_us: u64,
        check: &mut dyn FnMut(&mut Self) -> Result<(), InprocError>,
    ) -> Result<(), InprocError> {
        while self.rig.now_us() < until_us {
            self.tick()?;
            check(self)?;
        }
        Ok(())
    }

    fn offboard_lost(&self) -> Option<String> {
        let v = &self.rig.vehicle;
        if !v.armed() {
            Some("the vehicle disarmed".into())
        } else if v.mode() != FlightMode::Offboard {
            Some(format!("the vehicle left OFFBOARD for {:?}", v.mode()))
        } else {
            None
        }
    }

    fn check_flying(&self, phase: &str) -> Result<(), InprocError> {
        let truth = self.rig.sim.truth();
        let finite = truth
            .p_ned
            .iter()
            .chain(truth.v_ned.iter())
            .all(|x| x.is_finite());
        if !finite || truth.p_ned.norm() > DIVERGED_M {
            return Err(InprocError::Aborted(format!(
                "{phase}: the simulation diverged (position {:?} m)",
                truth.p_ned.as_slice()
            )));
        }
        match self.offboard_lost() {
            Some(reason) => Err(InprocError::Aborted(format!("{phase}: {reason}"))),
            None => Ok(()),
        }
    }

    /// Wait for a valid estimate, stream the resting pose, then OFFBOARD and arm.
    fn engage(&mut self) -> Result<(Vector3<f64>, UnitQuaternion<f64>), InprocError> {
        let deadline = self.rig.now_us() + secs_us(self.cfg.engage_timeout_s);
        loop {
            self.tick()?;
            let e = self.rig.vehicle.status().estimate;
            if e.attitude_valid && e.position_valid {
                break;
            }
            if self.rig.now_us() >= deadline {
                return Err(InprocError::Aborted(format!(
                    "no valid estimate within {:.0} s",
                    self.cfg.engage_timeout_s
                )));
            }
        }
        let e = self.rig.vehicle.status().estimate;
        let (start_p, start_q) = (e.p_ned, e.q_ned_frd);
        let now = self.rig.now_us();
        self.set_track(Track::Hold(PoseSetpoint::hold(now, start_p, start_q)));
        self.run_until(now + secs_us(self.cfg.prestream_s), &mut |_| Ok(()))?;
        let deadline = self.rig.now_us() + secs_us(self.cfg.engage_timeout_s);
        for req in [
            Request::SetMode(FlightMode::Offboard),
            Request::Arm { force: false },
        ] {
            loop {
                let now = self.rig.now_us();
                let refusal = match self.rig.vehicle.request(now, req) {
                    Ok(()) => break,
                    Err(r) => r,
                };
                if now >= deadline {
                    return Err(InprocError::Aborted(format!(
                        "{req:?} still refused after {:.0} s of sim time (last: {refusal:?})",
                        self.cfg.engage_timeout_s
                    )));
                }
                self.run_until(now + RETRY_US, &mut |_| Ok(()))?;
            }
        }
        Ok((start_p, start_q))
    }

    /// Climb to the hover point and hold; the logging window of the mission that follows.
    fn climb(
        &mut self,
        start_p: Vector3<f64>,
        start_q: UnitQuaternion<f64>,
    ) -> Result<Window, InprocError> {
        let tc = self.cfg.takeoff;
        let (initial_p, initial_q) = self.mission.initial_pose();
        let hover_rel = Vector3::new(0.0, 0.0, -tc.hover_height_m) + initial_p;
        let takeoff = takeoff_mission(&tc, &start_q, &hover_rel, &initial_q)
            .map_err(|e| InprocError::Takeoff(e.to_string()))?;
        let t0 = self.rig.now_us();
        let end = t0 + secs_us(takeoff.duration());
        let capture_from = end.saturating_sub(secs_us(tc.capture_s));
        self.set_track(Track::Reference {
            mission: Box::new(takeoff),
            t0_us: t0,
            origin_ned: start_p,
        });
        let (mut local_sum, mut truth_sum, mut n) = (Vector3::zeros(), Vector3::zeros(), 0u32);
        self.run_until(end, &mut |f| {
            f.check_flying("during the take-off")?;
            if f.rig.now_us() >= capture_from {
                local_sum += f.rig.vehicle.status().estimate.p_ned;
                truth_sum += f.rig.sim.truth().p_ned;
                n += 1;
            }
            Ok(())
        })?;
        let k = 1.0 / f64::from(n.max(1));
        let (local_mean, truth_mean) = (local_sum * k, truth_sum * k);
        let miss = (local_mean - (start_p + hover_rel)).norm();
        if miss > self.cfg.hover_reach_m {
            return Err(InprocError::Aborted(format!(
                "the vehicle is {miss:.2} m from the hover point after the take-off (limit {} m)",
                self.cfg.hover_reach_m
            )));
        }
        Ok(Window {
            t0_us: end,
            end_us: end + secs_us(self.mission.duration() + self.cfg.tail_s),
            origin_ned: local_mean - initial_p,
            frame_offset_ned: local_mean - truth_mean,
        })
    }

    /// Stream the mission and log it.
    fn fly_mission(&mut self, w: Window) -> Result<(), InprocError> {
        self.set_track(Track::Reference {
            mission: Box::new(self.mission.clone()),
            t0_us: w.t0_us,
            origin_ned: w.origin_ned,
        });
        let interval_us = (1e6 / self.cfg.log_rate_hz.max(1e-3)) as u64;
        let mut last_row: Option<u64> = None;
        let mut row_due = |f: &mut Self| -> Result<(), InprocError> {
            let t = f.rig.now_us();
            // 1 ms slack as the runner's log: a sample due on the interval is not dropped.
            if t < w.t0_us || last_row.is_some_and(|l| t + 1000 < l + interval_us) {
                return Ok(());
            }
            last_row = Some(t);
            f.log_row(&w);
            f.check_flying("during the mission")
        };
        row_due(self)?;
        let result = self.run_until(w.end_us, &mut row_due);
        self.stats.mission_sim_s = mission_time_s(self.rig.now_us(), w.t0_us).max(0.0);
        result
    }

    fn log_row(&mut self, w: &Window) {
        let truth = self.rig.sim.truth();
        let t = truth.time_us;
        let t_s = mission_time_s(t, w.t0_us);
        let reference: Reference = self.mission.reference_at(t_s).offset(&w.origin_ned);
        let (p_sp, q_sp) = match self.sent.tracked_at(t) {
            Some((p, q)) => (p, [q.w, q.i, q.j, q.k]),
            None => (Vector3::repeat(f64::NAN), [f64::NAN; 4]),
        };
        let a = truth.actuators;
        self.rows.push(LogRow::from(&LogSample {
            t_s,
            p_ref_ned: reference.p_ned,
            q_ref_ned_frd: reference.q_ned_frd,
            p_ned: truth.p_ned + w.frame_offset_ned,
            v_ned: truth.v_ned,
            q_ned_frd: truth.q_ned_frd,
            omega_frd: truth.omega_frd,
            p_sp_ned: p_sp,
            q_sp_wxyz: q_sp,
            thrust_n: a.thrust_n,
            rpm: a.rpm,
            shaft_rad: a.shaft_rad,
        }));
    }

    /// NAV_LAND, then wait for the disarm (commanded after the timeout, forced 10 s later).
    fn land(&mut self) -> Result<(), InprocError> {
        if !self.rig.vehicle.armed() {
            return Ok(());
        }
        let now = self.rig.now_us();
        self.rig
            .vehicle
            .request(now, Request::Land)
            .map_err(|r| InprocError::Aborted(format!("landing refused: {r:?}")))?;
        self.set_track(Track::None);
        self.sent.clear();
        let timeout = now + secs_us(self.cfg.land_timeout_s);
        let mut stage = 0u8;
        while self.rig.vehicle.armed() {
            self.tick()?;
            let now = self.rig.now_us();
            if stage == 0 && now >= timeout {
                stage = 1;
                let _ = self
                    .rig
                    .vehicle
                    .request(now, Request::Disarm { force: false });
            } else if stage == 1 && now >= timeout + FORCE_DISARM_US {
                stage = 2;
                let _ = self
                    .rig
                    .vehicle
                    .request(now, Request::Disarm { force: true });
            } else if stage == 2 && now >= timeout + 2 * FORCE_DISARM_US {
                return Err(InprocError::Aborted(
                    "the vehicle did not disarm after landing".into(),
                ));
            }
        }
        self.stats.landed = true;
        Ok(())
    }

    /// The whole sequence; an abort after arming still lands.
    fn run(&mut self) -> Result<(), InprocError> {
        let (p, q) = self.engage()?;
        let flown = self.climb(p, q).and_then(|w| self.fly_mission(w));
        if matches!(flown, Err(InprocError::Interrupted)) {
            return flown;
        }
        let landed = if self.cfg.land { self.land() } else { Ok(()) };
        flown.and(landed)
    }
}

/// Fly `mission` in process on `airframe` with sensor noise `seed` and the autopilot
/// configured by `vehicle`. `Err` only when nothing could be flown (bad airframe) or `stop`
/// was raised; an abort in flight is reported in [`InprocOutcome::error`] with the rows so far.
pub fn fly(
    mission: &Mission,
    airframe: Airframe,
    seed: u64,
    vehicle: VehicleConfig,
    cfg: &InprocConfig,
    stop: Option<&AtomicBool>,
) -> Result<InprocOutcome, InprocError> {
    let wall = Instant::now();
    let rig = Rig::new(airframe, seed, vehicle)?;
    let mut flight = Flight::new(rig, mission, *cfg, stop);
    let result = flight.run();
    let error = match result {
        Ok(()) => None,
        Err(InprocError::Interrupted) => return Err(InprocError::Interrupted),
        Err(e) => Some(e.to_string()),
    };
    let mut stats = flight.stats;
    stats.sim_s = flight.rig.now_us() as f64 * 1e-6;
    stats.wall_s = wall.elapsed().as_secs_f64();
    if cfg.profile {
        let mut st = flight.stages;
        let known: f64 = st.named().iter().map(|s| s.1).sum();
        st.other_s = (stats.wall_s - known).max(0.0);
        stats.stages = Some(st);
    }
    let summary = summarize(&flight.rows, mission);
    Ok(InprocOutcome {
        rows: flight.rows,
        summary,
        stats,
        error,
    })
}

/// [`fly`] with the autopilot's default configuration (its default parameters).
pub fn fly_default(
    mission: &Mission,
    airframe: Airframe,
    seed: u64,
    cfg: &InprocConfig,
) -> Result<InprocOutcome, InprocError> {
    fly(mission, airframe, seed, VehicleConfig::default(), cfg, None)
}
