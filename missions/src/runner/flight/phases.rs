//! The flight's phases and their transitions (sequence in the parent module's docs).

use std::time::{Duration, Instant};

use mavlink_ext::MessageData;
use mavlink_ext::airball::{
    AIRBALL_ACTUATOR_STATUS_DATA, AIRBALL_CONTROLLER_STATUS_DATA, MavCmd, MavResult,
};
use nalgebra::{UnitQuaternion, Vector3};

use super::{Flight, FlightError, LogWindow, Track};
use crate::runner::command::{Command, Outcome};
use crate::runner::setpoint::PoseSetpoint;
use crate::runner::takeoff::takeoff_mission;
use crate::runner::vehicle::px4;

/// Messages whose rate is set at connect: LOCAL_POSITION_NED (32), ATTITUDE_QUATERNION (31),
/// AIRBALL_ACTUATOR_STATUS.
pub const STREAMED: [(u32, &str); 3] = [
    (32, "LOCAL_POSITION_NED"),
    (31, "ATTITUDE_QUATERNION"),
    (AIRBALL_ACTUATOR_STATUS_DATA::ID, "AIRBALL_ACTUATOR_STATUS"),
];

/// Streams of PX4's onboard (API link) profile the flight does not read, switched off at connect
/// (SET_MESSAGE_INTERVAL −1), as MAVSDK asks only for what it subscribes to: together about 340
/// of the ~490 messages per second of sim time the link sends by default. At
/// `--speed-factor max` each is a datagram that the autopilot sends and this process wakes up
/// for, about a third of the CPU time of an exchange (measured, `benches/e2e_mavlink.rs`). The
/// tlog keeps the streams above, HEARTBEAT and the 1-5 Hz status messages. A refusal is ignored.
pub const UNUSED_STREAMS: [(u32, &str); 9] = [
    (30, "ATTITUDE"),
    (33, "GLOBAL_POSITION_INT"),
    (105, "HIGHRES_IMU"),
    (
        AIRBALL_CONTROLLER_STATUS_DATA::ID,
        "AIRBALL_CONTROLLER_STATUS",
    ),
    (83, "ATTITUDE_TARGET"),
    (85, "POSITION_TARGET_LOCAL_NED"),
    (36, "SERVO_OUTPUT_RAW"),
    (24, "GPS_RAW_INT"),
    (74, "VFR_HUD"),
];

/// SET_MESSAGE_INTERVAL `msg_id` off (interval −1, common.xml MAV_CMD_SET_MESSAGE_INTERVAL).
fn stream_off(msg_id: u32) -> Command {
    Command {
        cmd: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        params: [msg_id as f32, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    }
}

/// Retry spacing after a temporary refusal (sim time, and at least this much wall time).
const RETRY_SIM_US: u64 = 500_000;
const RETRY_WALL: Duration = Duration::from_millis(50);
/// A heartbeat this long after arming and the mode switch reflects both (PX4 sends HEARTBEAT at 1 Hz).
pub(super) const MODE_SETTLE_US: u64 = 1_500_000;

/// Running mean of positions.
#[derive(Debug, Clone, Copy, Default)]
pub struct MeanAcc {
    sum: Vector3<f64>,
    n: usize,
}

impl MeanAcc {
    fn add(&mut self, p: &Vector3<f64>) {
        if p.iter().all(|x| x.is_finite()) {
            self.sum += p;
            self.n += 1;
        }
    }
    fn mean(&self) -> Option<Vector3<f64>> {
        (self.n > 0).then(|| self.sum / self.n as f64)
    }
}

/// One step of arming.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngageStep {
    /// DO_SET_MODE OFFBOARD.
    Offboard,
    /// Arm.
    Arm,
}

/// Getting into OFFBOARD and armed.
#[derive(Debug, Clone)]
pub struct Engage {
    steps: Vec<EngageStep>,
    fallback: bool,
    deadline_us: u64,
    retry_at: Option<(u64, Instant)>,
    last_refusal: Option<MavResult>,
    start_p: Vector3<f64>,
    start_q: UnitQuaternion<f64>,
}

/// The take-off climb and hold.
#[derive(Debug, Clone, Copy)]
pub struct Climb {
    end_us: u64,
    capture_from_us: u64,
    target_local: Vector3<f64>,
    local: MeanAcc,
    truth: MeanAcc,
}

/// Where the flight is.
#[derive(Debug, Clone)]
pub enum Phase {
    /// Waiting for heartbeat, telemetry time and truth.
    Connect {
        /// Wall time the phase began.
        since: Instant,
    },
    /// Setting message intervals; the index of the next.
    Streams(usize),
    /// Waiting for the resting pose.
    WaitPose {
        /// Wall time the phase began.
        since: Instant,
    },
    /// Streaming the resting pose before OFFBOARD.
    Prestream {
        /// Vehicle time to go on [µs].
        until_us: u64,
        /// Resting position [m], local NED.
        start_p: Vector3<f64>,
        /// Resting attitude.
        start_q: UnitQuaternion<f64>,
    },
    /// OFFBOARD and arm.
    Engage(Box<Engage>),
    /// Take-off.
    Climb(Box<Climb>),
    /// Flying the mission until `end_us` [µs].
    Mission {
        /// End of logging [µs].
        end_us: u64,
    },
    /// Commanding the landing; `mode_fallback` once NAV_LAND was refused.
    Land {
        /// DO_SET_MODE AUTO.LAND instead of NAV_LAND.
        mode_fallback: bool,
        /// Command started.
        sent: bool,
    },
    /// Waiting for the disarm after landing.
    WaitDisarm {
        /// Vehicle time the landing was accepted [µs].
        since_us: u64,
        /// 0: waiting; 1: disarm sent; 2: forced disarm sent.
        stage: u8,
    },
    /// Landed and disarmed.
    Done,
}

impl Phase {
    /// A local position sample (for the origin capture).
    pub(super) fn capture_local(&mut self, t_us: u64, p: &Vector3<f64>) {
        if let Phase::Climb(c) = self
            && (c.capture_from_us..=c.end_us).contains(&t_us)
        {
            c.local.add(p);
        }
    }

    /// Whether vehicle time `t_us` lies past the end of the take-off (mission data).
    pub(super) fn is_after_takeoff(&self, t_us: u64) -> bool {
        matches!(self, Phase::Climb(c) if t_us >= c.end_us)
    }

    /// A truth position sample (for the origin capture).
    pub(super) fn capture_truth(&mut self, t_us: u64, p: &Vector3<f64>) {
        if let Phase::Climb(c) = self
            && (c.capture_from_us..=c.end_us).contains(&t_us)
        {
            c.truth.add(p);
        }
    }
}

impl Flight<'_> {
    /// Advance the phase; `finished` is the command that ended in this tick, if any.
    pub(super) fn step(
        &mut self,
        now: Instant,
        finished: Option<(Command, Outcome)>,
    ) -> Result<(), FlightError> {
        let phase = std::mem::replace(&mut self.phase, Phase::Done);
        self.phase = self.next_phase(phase, now, finished)?;
        Ok(())
    }

    fn next_phase(
        &mut self,
        phase: Phase,
        now: Instant,
        finished: Option<(Command, Outcome)>,
    ) -> Result<Phase, FlightError> {
        let now_us = self.clock.now_us();
        match phase {
            Phase::Connect { since } => self.connect(since, now),
            Phase::Streams(k) => self.streams(k, now, finished),
            Phase::WaitPose { since } => self.wait_pose(since, now),
            Phase::Prestream {
                until_us,
                start_p,
                start_q,
            } => Ok(match now_us {
                Some(t) if t >= until_us => {
                    self.progress.phase("switching to OFFBOARD and arming");
                    Phase::Engage(Box::new(Engage {
                        steps: vec![EngageStep::Offboard, EngageStep::Arm],
                        fallback: false,
                        deadline_us: t + secs_us(self.cfg.engage_timeout_s),
                        retry_at: None,
                        last_refusal: None,
                        start_p,
                        start_q,
                    }))
                }
                _ => Phase::Prestream {
                    until_us,
                    start_p,
                    start_q,
                },
            }),
            Phase::Engage(e) => self.engage(*e, now, finished),
            Phase::Climb(c) => self.climb(*c),
            Phase::Mission { end_us } => self.fly_mission(end_us),
            Phase::Land {
                mode_fallback,
                sent,
            } => self.land(mode_fallback, sent, now, finished),
            Phase::WaitDisarm { since_us, stage } => {
                self.wait_disarm(since_us, stage, now, finished)
            }
            Phase::Done => Ok(Phase::Done),
        }
    }

    fn connect(&mut self, since: Instant, now: Instant) -> Result<Phase, FlightError> {
        let have_hb = self.vehicle.heartbeat.is_some();
        let have_clock = self.clock.now_us().is_some();
        let have_truth = self.truth.is_some();
        if have_hb && have_clock && have_truth {
            self.progress.phase("connected; requesting telemetry");
            return Ok(Phase::Streams(0));
        }
        if now.duration_since(since).as_secs_f64() > self.cfg.connect_timeout_wall_s {
            let mut missing = Vec::new();
            if !have_hb {
                missing.push(format!(
                    "no HEARTBEAT from system {} on the API link",
                    self.cfg.target_system
                ));
            }
            if !have_clock {
                missing.push("no time-stamped telemetry from the autopilot".to_string());
            }
            if !have_truth {
                missing.push("no ground truth from the simulator".to_string());
            }
            return Err(FlightError::Timeout(format!(
                "after {:.0} s: {}",
                self.cfg.connect_timeout_wall_s,
                missing.join("; ")
            )));
        }
        Ok(Phase::Connect { since })
    }

    fn streams(
        &mut self,
        k: usize,
        now: Instant,
        finished: Option<(Command, Outcome)>,
    ) -> Result<Phase, FlightError> {
        let mut k = k;
        if let Some((_, outcome)) = finished {
            if outcome != Outcome::Ack(MavResult::MAV_RESULT_ACCEPTED)
                && let Some((_, name)) = STREAMED.get(k)
            {
                self.warn(format!("SET_MESSAGE_INTERVAL {name}: {outcome:?}"));
            }
            k += 1;
        }
        if k >= STREAMED.len() + UNUSED_STREAMS.len() {
            self.progress.phase("waiting for the vehicle's position");
            return Ok(Phase::WaitPose { since: now });
        }
        if !self.cmd.busy() {
            let command = match STREAMED.get(k) {
                Some(&(id, _)) => Command::message_interval(id, self.cfg.telemetry_rate_hz),
                None => stream_off(UNUSED_STREAMS[k - STREAMED.len()].0),
            };
            let msg = self.cmd.start(command, now);
            self.send(&msg)?;
        }
        Ok(Phase::Streams(k))
    }

    fn wait_pose(&mut self, since: Instant, now: Instant) -> Result<Phase, FlightError> {
        let q = self
            .vehicle
            .attitude
            .map(|(_, q)| q)
            .or(self.truth.map(|t| t.q_ned_frd));
        if let (Some((_, p, _)), Some(q), Some(t)) =
            (self.vehicle.local_position, q, self.clock.now_us())
        {
            self.track = Track::Hold(PoseSetpoint::hold(t, p, q));
            self.schedule.reset();
            self.progress
                .phase("streaming setpoints at the resting pose");
            return Ok(Phase::Prestream {
                until_us: t + secs_us(self.cfg.prestream_s),
                start_p: p,
                start_q: q,
            });
        }
        if now.duration_since(since).as_secs_f64() > self.cfg.connect_timeout_wall_s {
            return Err(FlightError::Timeout(format!(
                "no LOCAL_POSITION_NED from the autopilot within {:.0} s{}",
                self.cfg.connect_timeout_wall_s,
                self.vehicle.recent_texts()
            )));
        }
        Ok(Phase::WaitPose { since })
    }

    fn engage(
        &mut self,
        mut e: Engage,
        now: Instant,
        finished: Option<(Command, Outcome)>,
    ) -> Result<Phase, FlightError> {
        let now_us = self.clock.now_us().unwrap_or(0);
        if let (Some((_, outcome)), Some(&step)) = (finished, e.steps.first()) {
            match outcome {
                Outcome::Ack(MavResult::MAV_RESULT_ACCEPTED) => {
                    e.steps.remove(0);
                    e.last_refusal = None;
                    if step == EngageStep::Arm {
                        self.armed_once = true;
                    }
                    if e.steps.is_empty() {
                        self.engaged_at_us = now_us;
                        return self.start_climb(now_us, e.start_p, e.start_q);
                    }
                }
                Outcome::Ack(_) if step == EngageStep::Offboard && !e.fallback => {
                    // PX4 accepts OFFBOARD while disarmed; an autopilot that does not gets
                    // armed first (still on the ground, streaming the resting pose).
                    e.fallback = true;
                    e.steps = vec![EngageStep::Arm, EngageStep::Offboard];
                    self.warn(format!(
                        "OFFBOARD refused while disarmed ({outcome:?}); arming first"
                    ));
                }
                Outcome::Ack(
                    r @ (MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                    | MavResult::MAV_RESULT_DENIED
                    | MavResult::MAV_RESULT_FAILED),
                ) => {
                    e.last_refusal = Some(r);
                    e.retry_at = Some((now_us + RETRY_SIM_US, now + RETRY_WALL));
                }
                other => {
                    return self.abort(format!(
                        "{} not accepted: {other:?}{}",
                        step_name(step),
                        self.vehicle.recent_texts()
                    ));
                }
            }
        }
        if now_us >= e.deadline_us {
            let step = e.steps.first().map_or("engage", |s| step_name(*s));
            return self.abort(format!(
                "{step} still refused after {:.0} s of sim time (last: {:?}){}",
                self.cfg.engage_timeout_s,
                e.last_refusal,
                self.vehicle.recent_texts()
            ));
        }
        let retry_due = e
            .retry_at
            .is_none_or(|(sim, wall)| now_us >= sim && now >= wall);
        if let (false, true, Some(&step)) = (self.cmd.busy(), retry_due, e.steps.first()) {
            e.retry_at = None;
            let cmd = match step {
                EngageStep::Offboard => Command::set_mode(px4::MAIN_OFFBOARD, 0),
                EngageStep::Arm => Command::arm(),
            };
            let msg = self.cmd.start(cmd, now);
            self.send(&msg)?;
        }
        Ok(Phase::Engage(Box::new(e)))
    }

    fn start_climb(
        &mut self,
        now_us: u64,
        start_p: Vector3<f64>,
        start_q: UnitQuaternion<f64>,
    ) -> Result<Phase, FlightError> {
        let cfg = self.cfg.takeoff;
        let (initial_p, initial_q) = self.mission.initial_pose();
        let hover_rel = Vector3::new(0.0, 0.0, -cfg.hover_height_m) + initial_p;
        let takeoff = match takeoff_mission(&cfg, &start_q, &hover_rel, &initial_q) {
            Ok(m) => m,
            Err(e) => return self.abort(format!("take-off profile: {e}")),
        };
        let end_us = now_us + secs_us(takeoff.duration());
        self.progress.phase(&format!(
            "taking off to {:.1} m ({:.1} s climb + {:.1} s hold)",
            cfg.hover_height_m,
            takeoff.duration() - cfg.hold_s,
            cfg.hold_s
        ));
        self.track = Track::Reference {
            mission: takeoff,
            t0_us: now_us,
            offset: start_p,
        };
        self.schedule.reset();
        Ok(Phase::Climb(Box::new(Climb {
            end_us,
            capture_from_us: end_us.saturating_sub(secs_us(cfg.capture_s)),
            target_local: start_p + hover_rel,
            local: MeanAcc::default(),
            truth: MeanAcc::default(),
        })))
    }

    fn climb(&mut self, c: Climb) -> Result<Phase, FlightError> {
        if let Some(reason) = self.offboard_lost() {
            return self.abort(format!("during the take-off: {reason}"));
        }
        let now_us = self.clock.now_us().unwrap_or(0);
        if now_us < c.end_us {
            return Ok(Phase::Climb(Box::new(c)));
        }
        let Some(truth_mean) = c.truth.mean() else {
            return self.abort("no ground truth during the hover-point capture".to_string());
        };
        let local_mean = match c.local.mean() {
            Some(p) => p,
            None => {
                self.warn(
                    "no LOCAL_POSITION_NED during the capture: origin from ground truth".into(),
                );
                truth_mean
            }
        };
        let miss = (local_mean - c.target_local).norm();
        if miss > self.cfg.hover_reach_m {
            return self.abort(format!(
                "the vehicle is {miss:.2} m from the hover point after the take-off (limit {} m)",
                self.cfg.hover_reach_m
            ));
        }
        let (initial_p, _) = self.mission.initial_pose();
        let origin = local_mean - initial_p;
        let offset = local_mean - truth_mean;
        let t0_us = c.end_us;
        let end_us = t0_us + secs_us(self.mission.duration() + self.cfg.tail_s);
        self.window = Some(LogWindow {
            t0_us,
            end_us,
            origin_local: origin,
            frame_offset: offset,
            last_row_us: None,
        });
        self.track = Track::Reference {
            mission: self.mission.clone(),
            t0_us,
            offset: origin,
        };
        self.stats.t0_us = Some(t0_us);
        self.stats.origin_local_ned_m = Some([origin.x, origin.y, origin.z]);
        self.stats.frame_offset_ned_m = Some([offset.x, offset.y, offset.z]);
        self.mission_wall_start = Some(Instant::now());
        self.last_setpoint_sim_us = None;
        let duration = self.mission.duration();
        self.progress.start_mission(self.mission.name(), duration);
        self.replay_pending_truth()?;
        Ok(Phase::Mission { end_us })
    }

    fn fly_mission(&mut self, end_us: u64) -> Result<Phase, FlightError> {
        if let Some(reason) = self.offboard_lost() {
            self.finish_mission_stats();
            return self.abort(format!("during the mission: {reason}"));
        }
        let now_us = self.clock.now_us().unwrap_or(0);
        let duration = self.mission.duration();
        if let Some(w) = self.window {
            let t = crate::runner::clock::mission_time_s(now_us, w.t0_us).min(duration);
            self.progress.mission_time(t, duration);
        }
        if now_us < end_us {
            return Ok(Phase::Mission { end_us });
        }
        self.finish_mission_stats();
        self.progress.end_mission();
        self.progress.phase("landing");
        Ok(Phase::Land {
            mode_fallback: false,
            sent: false,
        })
    }

    fn finish_mission_stats(&mut self) {
        if let (Some(start), Some(w), Some(now_us)) = (
            self.mission_wall_start.take(),
            self.window,
            self.clock.now_us(),
        ) {
            let sim = crate::runner::clock::mission_time_s(now_us, w.t0_us).max(0.0);
            let wall = start.elapsed().as_secs_f64();
            self.stats.mission_sim_s = sim;
            self.stats.mission_wall_s = wall;
            self.stats.mission_speed = if wall > 0.0 { sim / wall } else { 0.0 };
        }
    }

    pub(super) fn warn(&mut self, text: String) {
        self.progress.println(&format!("warning: {text}"));
        self.stats.warnings.push(text);
    }
}

fn step_name(s: EngageStep) -> &'static str {
    match s {
        EngageStep::Offboard => "OFFBOARD",
        EngageStep::Arm => "ARM",
    }
}

/// Seconds to µs (negative and NaN → 0).
pub(super) fn secs_us(s: f64) -> u64 {
    if s.is_finite() && s > 0.0 {
        (s * 1e6).round() as u64
    } else {
        0
    }
}
