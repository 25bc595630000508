//! A mission flown over MAVLink as a ground station, in the vehicle's sim time.
//!
//! Sequence (each step waits on the vehicle clock; the wall clock only bounds waits for a stuck
//! process):
//!
//! 1. **connect**: HEARTBEAT of system 1+i, telemetry time stamps, ground truth;
//! 2. **streams**: SET_MESSAGE_INTERVAL for LOCAL_POSITION_NED, ATTITUDE_QUATERNION and
//!    AIRBALL_ACTUATOR_STATUS at the log rate (a refusal is a warning, not an error), and off
//!    for the high-rate streams the flight does not read ([`UNUSED_STREAMS`]);
//! 3. **pose**: the resting pose from LOCAL_POSITION_NED and ATTITUDE_QUATERNION;
//! 4. **prestream**: pose setpoints at the resting pose (OFFBOARD needs a stream first);
//! 5. **engage**: DO_SET_MODE OFFBOARD, then arm (retried while TEMPORARILY_REJECTED or DENIED:
//!    the estimator needs a moment to converge); if OFFBOARD is refused while disarmed, arm
//!    first and switch after;
//! 6. **take-off** ([`super::takeoff`]): climb to the hover point, hold, capture the origin;
//! 7. **mission**: every `1/setpoint_rate` of vehicle time an AIRBALL_POSE_SETPOINT from
//!    `mission.reference_at(t − t0)`, stamped `lookahead` ahead; a CSV row per truth sample;
//! 8. **land**: MAV_CMD_NAV_LAND (then DO_SET_MODE AUTO.LAND if refused), wait for the disarm
//!    (disarm command after `land_timeout`).
//!
//! A problem after arming (vehicle left OFFBOARD, missed the hover point, refused a command)
//! aborts to step 8 and is reported; a dead process, a stuck clock or Ctrl-C ends at once.

mod config;
mod landing;
mod phases;

use std::fs::File;
use std::sync::Arc;
use std::time::{Duration, Instant};

use mavlink_ext::airball::{
    HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
};
use nalgebra::Vector3;

use super::clock::{DualTimer, SetpointSchedule, VehicleClock, telemetry_time_us};
use super::command::{CommandLink, Poll};
use super::frame::{Encoder, GCS_COMPONENT_ID, GCS_SYSTEM_ID, split_frames};
use super::gate::Gate;
use super::link::{Datagram, Links, Source};
use super::progress::Progress;
use super::recorder::{RunLog, TruthSample, build_row};
use super::setpoint::{PoseSetpoint, SentSetpoints};
use super::tlog::{TlogWriter, unix_time_us};
use super::vehicle::{Actuators, VehicleState};
use crate::Mission;
use crate::report::LogRow;

pub use config::{FlightConfig, FlightError, FlightStats};
pub use phases::{Phase, STREAMED, UNUSED_STREAMS};

/// What a flight produced, whether or not it completed.
pub struct FlightOutcome {
    /// Logged rows (also in the CSV).
    pub rows: Vec<LogRow>,
    /// Counters.
    pub stats: FlightStats,
    /// Why it ended early, if it did.
    pub error: Option<FlightError>,
}

/// Where the mission is being logged.
#[derive(Debug, Clone, Copy)]
struct LogWindow {
    t0_us: u64,
    end_us: u64,
    origin_local: Vector3<f64>,
    frame_offset: Vector3<f64>,
    last_row_us: Option<u64>,
}

/// The setpoint source in force.
enum Track {
    None,
    Hold(PoseSetpoint),
    Reference {
        mission: Mission,
        t0_us: u64,
        offset: Vector3<f64>,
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
                offset,
            } => {
                let t = super::clock::mission_time_s(stamp_us, *t0_us);
                let r = mission.reference_at(t).offset(offset);
                Some(PoseSetpoint::from_reference(stamp_us, &r))
            }
        }
    }
}

/// Truth samples kept while the log window is about to open (10 s at 50 Hz).
const PENDING_TRUTH_MAX: usize = 500;
/// How often logs are flushed [wall].
const FLUSH_EVERY: Duration = Duration::from_millis(200);
/// How often the caller's check runs [wall].
const CHECK_EVERY: Duration = Duration::from_millis(50);
/// Longest wall time between setpoints while a track is active (slow sim, lost telemetry).
const SETPOINT_WALL_KEEPALIVE: Duration = Duration::from_millis(50);

/// A flight in progress.
pub struct Flight<'a> {
    cfg: FlightConfig,
    mission: &'a Mission,
    links: &'a Links,
    progress: &'a mut Progress,
    tlog: Option<TlogWriter<File>>,
    log: RunLog,
    gate: Option<Arc<Gate>>,
    enc: Encoder,
    clock: VehicleClock,
    vehicle: VehicleState,
    truth: Option<TruthSample>,
    truth_actuators: Option<Actuators>,
    cmd: CommandLink,
    schedule: SetpointSchedule,
    sent: SentSetpoints,
    heartbeat_timer: DualTimer,
    track: Track,
    phase: Phase,
    window: Option<LogWindow>,
    pending_truth: Vec<TruthSample>,
    stats: FlightStats,
    /// First failure after which the vehicle is landed; reported at the end.
    failure: Option<FlightError>,
    /// The arm command was accepted at some point (so an abort must land).
    armed_once: bool,
    /// Vehicle time both OFFBOARD and the arm were accepted [µs] (mode checks wait for a
    /// later heartbeat).
    engaged_at_us: u64,
    started: Instant,
    last_clock_advance: Instant,
    last_setpoint_wall: Instant,
    last_setpoint_sim_us: Option<u64>,
    mission_wall_start: Option<Instant>,
}

impl<'a> Flight<'a> {
    /// A flight of `mission` on `links`, logging frames to `tlog` and rows to `log`.
    pub fn new(
        cfg: FlightConfig,
        mission: &'a Mission,
        links: &'a Links,
        tlog: Option<TlogWriter<File>>,
        log: RunLog,
        progress: &'a mut Progress,
    ) -> Self {
        let now = Instant::now();
        Self {
            cfg,
            mission,
            links,
            progress,
            tlog,
            log,
            gate: None,
            enc: Encoder::new(GCS_SYSTEM_ID, GCS_COMPONENT_ID),
            clock: VehicleClock::default(),
            vehicle: VehicleState::default(),
            truth: None,
            truth_actuators: None,
            cmd: CommandLink::new(
                cfg.target_system,
                cfg.target_component,
                Duration::from_secs_f64(cfg.ack_timeout_wall_s.max(0.01)),
                5,
            ),
            schedule: SetpointSchedule::new(cfg.setpoint_rate_hz, cfg.lookahead_s),
            sent: SentSetpoints::default(),
            heartbeat_timer: DualTimer::new(0.5, 1.0),
            track: Track::None,
            phase: Phase::Connect { since: now },
            window: None,
            pending_truth: Vec::new(),
            stats: FlightStats::default(),
            failure: None,
            armed_once: false,
            engaged_at_us: 0,
            started: now,
            last_clock_advance: now,
            last_setpoint_wall: now,
            last_setpoint_sim_us: None,
            mission_wall_start: None,
        }
    }

    /// Hold the simulator's sensors at `gate` so the vehicle never runs more than
    /// [`FlightConfig::gate_lead_s`] past our setpoint stream ([`super::gate`]).
    pub fn with_gate(mut self, gate: Arc<Gate>) -> Self {
        self.gate = Some(gate);
        self
    }

    /// Fly until landed (or an error). `check` runs every 50 ms of wall time (child processes
    /// alive, Ctrl-C) and ends the flight at once when it fails.
    pub fn run(mut self, check: &mut dyn FnMut() -> Result<(), FlightError>) -> FlightOutcome {
        let result = self.run_loop(check);
        if let Some(g) = &self.gate {
            // Landing and shutdown must not wait for us.
            g.open();
        } else {
            let stall_sim_s = self.stats.max_tick_gap_ms * 1e-3 * self.stats.mission_speed;
            if stall_sim_s > 0.5 {
                self.warn(format!(
                    "this process stalled for {:.0} ms of wall time (~{stall_sim_s:.1} s of sim \
                     time at {:.0}×) while the vehicle flew on outside the lockstep; fly without \
                     --no-lockstep or at a lower --speed-factor",
                    self.stats.max_tick_gap_ms, self.stats.mission_speed
                ));
            }
        }
        self.stats.flight_wall_s = self.started.elapsed().as_secs_f64();
        if let Some(t) = self.clock.now_us() {
            self.stats.flight_sim_s = t as f64 * 1e-6;
        }
        let mut error = result.err().or(self.failure.take());
        if let Some(t) = self.tlog.as_mut()
            && let Err(e) = t.flush()
        {
            error.get_or_insert(FlightError::Log(e.to_string()));
        }
        let rows = match self.log.finish() {
            Ok(rows) => rows,
            Err(e) => {
                error.get_or_insert(FlightError::Log(e.to_string()));
                Vec::new()
            }
        };
        FlightOutcome {
            rows,
            stats: self.stats,
            error,
        }
    }

    fn run_loop(
        &mut self,
        check: &mut dyn FnMut() -> Result<(), FlightError>,
    ) -> Result<(), FlightError> {
        let mut last_check = Instant::now();
        let mut last_flush = Instant::now();
        let mut last_tick = Instant::now();
        loop {
            if let Some(d) = self.links.recv_timeout(Duration::from_millis(2)) {
                self.handle(&d)?;
                while let Some(d) = self.links.try_recv() {
                    self.handle(&d)?;
                }
            }
            let now = Instant::now();
            // The loop waits at most 2 ms for a datagram: a longer gap is time we were not
            // scheduled (or blocked), during which the simulator ran on without us.
            let gap_ms = now.duration_since(last_tick).as_secs_f64() * 1e3;
            self.stats.max_tick_gap_ms = self.stats.max_tick_gap_ms.max(gap_ms);
            last_tick = now;
            if now.duration_since(last_check) >= CHECK_EVERY {
                last_check = now;
                check()?;
            }
            if now.duration_since(last_flush) >= FLUSH_EVERY {
                last_flush = now;
                self.flush()?;
            }
            self.tick(now)?;
            if matches!(self.phase, Phase::Done) {
                return Ok(());
            }
        }
    }

    fn flush(&mut self) -> Result<(), FlightError> {
        if let Some(t) = self.tlog.as_mut() {
            t.flush().map_err(|e| FlightError::Log(e.to_string()))?;
        }
        self.log
            .flush()
            .map_err(|e| FlightError::Log(e.to_string()))
    }

    /// Send one message on the API link (and log it).
    fn send(&mut self, msg: &MavMessage) -> Result<(), FlightError> {
        let bytes = self.enc.encode(msg);
        if let Some(t) = self.tlog.as_mut() {
            t.write(unix_time_us(), &bytes)
                .map_err(|e| FlightError::Log(e.to_string()))?;
        }
        self.stats.api_frames_tx += 1;
        if self.links.send_api(&bytes).is_err() {
            self.stats.api_send_errors += 1;
        }
        Ok(())
    }

    fn handle(&mut self, d: &Datagram) -> Result<(), FlightError> {
        for frame in split_frames(&d.bytes) {
            match d.source {
                Source::Api => {
                    self.stats.api_frames_rx += 1;
                    if let Some(t) = self.tlog.as_mut() {
                        t.write(d.unix_us, frame.bytes)
                            .map_err(|e| FlightError::Log(e.to_string()))?;
                    }
                    if frame.system_id != self.cfg.target_system
                        || frame.component_id != self.cfg.target_component
                    {
                        continue;
                    }
                    match frame.decode() {
                        Some(msg) => self.on_api_message(&msg),
                        None => self.stats.api_frames_undecoded += 1,
                    }
                }
                Source::Truth => {
                    self.stats.truth_frames_rx += 1;
                    if let Some(msg) = frame.decode() {
                        self.on_truth_message(&msg)?;
                    }
                }
            }
        }
        Ok(())
    }

    fn on_api_message(&mut self, msg: &MavMessage) {
        if let Some(t) = telemetry_time_us(msg)
            && self.clock.observe(t)
        {
            self.last_clock_advance = Instant::now();
        }
        self.vehicle.update(msg, self.clock.now_us());
        match msg {
            MavMessage::COMMAND_ACK(ack) => self.cmd.on_ack(ack, Instant::now()),
            MavMessage::LOCAL_POSITION_NED(_) => {
                if let Some((t, p, _)) = self.vehicle.local_position {
                    self.phase.capture_local(t, &p);
                }
            }
            MavMessage::STATUSTEXT(_) => {
                if let Some(text) = self.vehicle.status_texts.last() {
                    let line = format!("autopilot: {text}");
                    self.progress.println(&line);
                }
            }
            _ => {}
        }
    }

    fn on_truth_message(&mut self, msg: &MavMessage) -> Result<(), FlightError> {
        if let Some(a) = Actuators::from_message(msg) {
            self.truth_actuators = Some(a);
            return Ok(());
        }
        let Some(sample) = TruthSample::from_message(msg) else {
            return Ok(());
        };
        self.truth = Some(sample);
        self.phase.capture_truth(sample.time_us, &sample.p_ned);
        if self.window.is_none() && self.phase.is_after_takeoff(sample.time_us) {
            // Truth past the take-off end can arrive before the telemetry that moves our clock
            // there: keep it for the log window about to open.
            if self.pending_truth.len() < PENDING_TRUTH_MAX {
                self.pending_truth.push(sample);
            }
            return Ok(());
        }
        self.log_row(&sample)
    }

    /// Log the truth samples that arrived before the window opened.
    fn replay_pending_truth(&mut self) -> Result<(), FlightError> {
        for sample in std::mem::take(&mut self.pending_truth) {
            self.log_row(&sample)?;
        }
        Ok(())
    }

    /// A CSV row for a truth sample inside the logging window.
    fn log_row(&mut self, truth: &TruthSample) -> Result<(), FlightError> {
        let Some(w) = self.window.as_mut() else {
            return Ok(());
        };
        let t = truth.time_us;
        if t < w.t0_us || t > w.end_us {
            return Ok(());
        }
        let min_interval_us = (1e6 / self.cfg.log_rate_hz.max(1e-3)) as u64;
        // 1 ms slack: samples due exactly on the interval must not be dropped by rounding.
        if w.last_row_us
            .is_some_and(|last| t + 1000 < last + min_interval_us)
        {
            return Ok(());
        }
        w.last_row_us = Some(t);
        let t_s = super::clock::mission_time_s(t, w.t0_us);
        let reference = self.mission.reference_at(t_s).offset(&w.origin_local);
        let actuators = self.truth_actuators.or(self.vehicle.actuators);
        let row = build_row(
            t_s,
            &reference,
            truth,
            &w.frame_offset,
            self.sent.tracked_at(t),
            actuators.as_ref(),
        );
        self.log
            .push(row)
            .map_err(|e| FlightError::Log(e.to_string()))?;
        self.stats.rows_logged += 1;
        Ok(())
    }

    /// Timers, commands, the phase, setpoints.
    fn tick(&mut self, now: Instant) -> Result<(), FlightError> {
        let now_us = self.clock.now_us();
        if self.heartbeat_timer.fire(now_us, now) {
            self.send(&gcs_heartbeat())?;
        }
        let finished = match self.cmd.poll(now) {
            Poll::Resend(msg) => {
                self.send(&msg)?;
                None
            }
            Poll::Finished(cmd, outcome) => Some((cmd, outcome)),
            Poll::Idle | Poll::Waiting => None,
        };
        if now_us.is_some()
            && now.duration_since(self.last_clock_advance).as_secs_f64()
                > self.cfg.stall_timeout_wall_s
        {
            return Err(FlightError::Timeout(format!(
                "vehicle clock stuck at {:.3} s for {:.0} s of wall time{}",
                now_us.unwrap_or(0) as f64 * 1e-6,
                self.cfg.stall_timeout_wall_s,
                self.vehicle.recent_texts()
            )));
        }
        self.step(now, finished)?;
        self.send_setpoint(now)
    }

    fn send_setpoint(&mut self, now: Instant) -> Result<(), FlightError> {
        let Some(now_us) = self.clock.now_us() else {
            return Ok(());
        };
        if matches!(self.track, Track::None) {
            if let Some(g) = &self.gate {
                g.open();
            }
            return Ok(());
        }
        if now.duration_since(self.last_setpoint_wall) >= SETPOINT_WALL_KEEPALIVE {
            self.schedule.reset();
        }
        let Some(stamp) = self.schedule.due(now_us) else {
            return Ok(());
        };
        let Some(sp) = self.track.setpoint_at(stamp) else {
            return Ok(());
        };
        self.send(&sp.to_message(self.cfg.target_system, self.cfg.target_component))?;
        self.sent.push(now_us, sp);
        self.stats.setpoints_sent += 1;
        if matches!(self.phase, Phase::Mission { .. })
            && let Some(last) = self.last_setpoint_sim_us
        {
            let gap = (now_us.saturating_sub(last)) as f64 * 1e-6;
            self.stats.max_setpoint_gap_s = self.stats.max_setpoint_gap_s.max(gap);
        }
        self.last_setpoint_sim_us = Some(now_us);
        self.last_setpoint_wall = now;
        if let Some(g) = &self.gate {
            g.allow_until(now_us + phases::secs_us(self.cfg.gate_lead_s));
        }
        Ok(())
    }
}

/// Our HEARTBEAT: a ground station (MAV_TYPE_GCS, no autopilot), as QGroundControl sends it.
fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}
