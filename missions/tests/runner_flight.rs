//! The flight sequence end to end over real UDP sockets, against a stand-in vehicle in a thread:
//! a PX4-like autopilot (heartbeat, commands with acknowledgements, OFFBOARD with a setpoint
//! stream and a 1 s offboard-loss failsafe, land detector) and simulator (ground truth in its
//! own frame, offset from the autopilot's) whose "vehicle" follows the pose setpoint exactly as
//! the autopilot extrapolates it, on a sim clock running at a fixed multiple of wall time.
//!
//! Perfect tracking means every error the report shows comes from the runner: wrong stamps,
//! a wrong origin or frame offset, late or missing setpoints. Instances 80–83.

// The stand-in's helpers are test code too: a failed socket call should fail the test.
#![allow(clippy::unwrap_used)]

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mavlink_ext::MessageData;
use mavlink_ext::airball::{
    AIRBALL_ACTUATOR_STATUS_DATA, ATTITUDE_QUATERNION_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA,
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavCmd, MavFrame, MavMessage,
    MavModeFlag, MavResult, MavState, MavType, ODOMETRY_DATA,
};
use missions::Mission;
use missions::report::{read_log, summarize};
use missions::runner::flight::{Flight, FlightConfig, FlightError, FlightOutcome};
use missions::runner::frame::{Encoder, split_frames};
use missions::runner::link::Links;
use missions::runner::ports::Ports;
use missions::runner::progress::Progress;
use missions::runner::recorder::RunLog;
use missions::runner::setpoint::PoseSetpoint;
use missions::runner::tlog::{TlogWriter, parse_tlog};
use missions::runner::vehicle::px4;
use nalgebra::{UnitQuaternion, Vector3};

#[derive(Clone, Copy)]
struct FakeConfig {
    instance: u16,
    /// Sim time per wall time.
    speed: f64,
    /// Arming is TEMPORARILY_REJECTED before this sim time [s] (estimator converging).
    arm_ready_s: f64,
    /// OFFBOARD is DENIED while disarmed.
    offboard_needs_armed: bool,
    /// Arming is always DENIED.
    refuse_arm: bool,
    /// Switch to AUTO.LOITER (a failsafe) at this sim time [s].
    failsafe_at_s: Option<f64>,
    /// Simulator frame minus autopilot frame [m].
    truth_offset: Vector3<f64>,
}

impl FakeConfig {
    fn new(instance: u16) -> Self {
        Self {
            instance,
            speed: 20.0,
            arm_ready_s: 2.0,
            offboard_needs_armed: false,
            refuse_arm: false,
            failsafe_at_s: None,
            truth_offset: Vector3::new(0.02, -0.01, -0.15),
        }
    }
}

#[derive(Debug, Default)]
struct FakeLog {
    commands: Vec<(MavCmd, f32, f32, MavResult)>,
    setpoints: u64,
    max_gap_in_offboard_s: f64,
    offboard_lost: bool,
    landed_and_disarmed: bool,
}

const OFFBOARD: u32 = 6 << 16;
const LOITER: u32 = 4 << 16 | 3 << 24;
const LAND: u32 = 4 << 16 | 6 << 24;
const STEP_US: u64 = 4000;
/// Farthest the stand-in's clock runs past the last setpoint received [µs].
const MAX_LEAD_US: u64 = 150_000;

struct Fake {
    cfg: FakeConfig,
    api: UdpSocket,
    truth: UdpSocket,
    gcs: SocketAddr,
    truth_dst: SocketAddr,
    enc: Encoder,
    truth_enc: Encoder,
    sim_us: u64,
    armed: bool,
    mode: u32,
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: UnitQuaternion<f64>,
    sp: Option<PoseSetpoint>,
    sp_rx_us: u64,
    landed_since: Option<u64>,
    intervals: [(u32, u64, u64); 5],
    log: FakeLog,
}

impl Fake {
    /// A fake vehicle of `cfg.instance`'s system id sending to the runner's sockets at `gcs`
    /// (API link) and `truth_dst` (ground truth).
    fn new(cfg: FakeConfig, gcs: SocketAddr, truth_dst: SocketAddr) -> Self {
        let ports = Ports::new(cfg.instance);
        let api = UdpSocket::bind("127.0.0.1:0").unwrap();
        api.set_nonblocking(true).unwrap();
        Self {
            cfg,
            api,
            truth: UdpSocket::bind("127.0.0.1:0").unwrap(),
            gcs,
            truth_dst,
            enc: Encoder::new(ports.system_id(), 1),
            truth_enc: Encoder::new(1, 200),
            sim_us: 0,
            armed: false,
            mode: LOITER,
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            sp: None,
            sp_rx_us: 0,
            landed_since: None,
            // (message id, interval µs, next due µs): PX4-like defaults until asked.
            intervals: [
                (0, 1_000_000, 0),                               // HEARTBEAT
                (2, 1_000_000, 0), // SYSTEM_TIME (sent as ATTITUDE_QUATERNION clock only)
                (32, 100_000, 0),  // LOCAL_POSITION_NED
                (31, 100_000, 0),  // ATTITUDE_QUATERNION
                (AIRBALL_ACTUATOR_STATUS_DATA::ID, u64::MAX, 0), // off until asked
            ],
            log: FakeLog::default(),
        }
    }

    fn send(&mut self, msg: &MavMessage) {
        let b = self.enc.encode(msg);
        let _ = self.api.send_to(&b, self.gcs);
    }

    fn heartbeat(&self) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode,
            mavtype: MavType::MAV_TYPE_HEXAROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: base,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn step(&mut self) {
        self.sim_us += STEP_US;
        let t_s = self.sim_us as f64 * 1e-6;
        if self.cfg.failsafe_at_s.is_some_and(|f| t_s >= f) && self.mode == OFFBOARD {
            self.mode = LOITER;
        }
        if self.mode == OFFBOARD && self.armed {
            if self.sim_us > self.sp_rx_us + 1_000_000 {
                self.mode = LOITER;
                self.log.offboard_lost = true;
            } else if let Some(sp) = self.sp {
                let (p, q) = sp.extrapolate(self.sim_us);
                let dt = (self.sim_us as f64 - sp.stamp_us as f64) * 1e-6;
                self.v = sp.v_ned + sp.a_ned * dt;
                // The ground holds the vehicle up.
                self.p = Vector3::new(p.x, p.y, p.z.min(0.0));
                self.q = q;
            }
        } else if self.mode == LAND && self.armed {
            self.v = Vector3::new(0.0, 0.0, 1.0);
            self.p.z = (self.p.z + 1.0 * STEP_US as f64 * 1e-6).min(0.0);
            if self.p.z >= 0.0 {
                let since = *self.landed_since.get_or_insert(self.sim_us);
                if self.sim_us > since + 1_000_000 {
                    self.armed = false;
                    self.log.landed_and_disarmed = true;
                }
            }
        } else {
            self.v = Vector3::zeros();
        }
        for k in 0..self.intervals.len() {
            let (id, interval, due) = self.intervals[k];
            if interval == u64::MAX || self.sim_us < due {
                continue;
            }
            self.intervals[k].2 = self.sim_us + interval;
            let ms = (self.sim_us / 1000) as u32;
            let f = |x: f64| x as f32;
            let msg = match id {
                0 => self.heartbeat(),
                32 => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: ms,
                    x: f(self.p.x),
                    y: f(self.p.y),
                    z: f(self.p.z),
                    vx: f(self.v.x),
                    vy: f(self.v.y),
                    vz: f(self.v.z),
                }),
                31 | 2 => MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: ms,
                    q1: f(self.q.w),
                    q2: f(self.q.i),
                    q3: f(self.q.j),
                    q4: f(self.q.k),
                    ..Default::default()
                }),
                _ => MavMessage::AIRBALL_ACTUATOR_STATUS(AIRBALL_ACTUATOR_STATUS_DATA {
                    time_usec: self.sim_us,
                    thrust_meas: [12.21, 12.21, 12.21, 12.21, 0.0, 0.0],
                    rpm_meas: [2637.0; 6],
                    shaft_meas: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
                    ..Default::default()
                }),
            };
            self.send(&msg);
        }
        if self.sim_us.is_multiple_of(20_000) {
            let pt = self.p + self.cfg.truth_offset;
            let vb = self.q.inverse_transform_vector(&self.v);
            let f = |x: f64| x as f32;
            let odo = MavMessage::ODOMETRY(ODOMETRY_DATA {
                time_usec: self.sim_us,
                x: f(pt.x),
                y: f(pt.y),
                z: f(pt.z),
                q: [f(self.q.w), f(self.q.i), f(self.q.j), f(self.q.k)],
                vx: f(vb.x),
                vy: f(vb.y),
                vz: f(vb.z),
                frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
                child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
                ..Default::default()
            });
            let b = self.truth_enc.encode(&odo);
            let _ = self.truth.send_to(&b, self.truth_dst);
        }
    }

    fn command(&mut self, c: &COMMAND_LONG_DATA) {
        use MavResult::*;
        let t_s = self.sim_us as f64 * 1e-6;
        let fresh_sp = self.sp.is_some() && self.sim_us < self.sp_rx_us + 1_000_000;
        let result = match (c.command, c.param1 as i32) {
            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1) => {
                if self.cfg.refuse_arm {
                    MAV_RESULT_DENIED
                } else if t_s < self.cfg.arm_ready_s {
                    MAV_RESULT_TEMPORARILY_REJECTED
                } else {
                    self.armed = true;
                    MAV_RESULT_ACCEPTED
                }
            }
            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, _) => {
                self.armed = false;
                MAV_RESULT_ACCEPTED
            }
            (MavCmd::MAV_CMD_DO_SET_MODE, _) => match (c.param2 as u8, c.param3 as u8) {
                (6, _) if !fresh_sp || (self.cfg.offboard_needs_armed && !self.armed) => {
                    MAV_RESULT_DENIED
                }
                (6, _) => {
                    self.mode = OFFBOARD;
                    MAV_RESULT_ACCEPTED
                }
                (4, 6) => {
                    self.mode = LAND;
                    MAV_RESULT_ACCEPTED
                }
                _ => MAV_RESULT_UNSUPPORTED,
            },
            (MavCmd::MAV_CMD_NAV_LAND, _) => {
                self.mode = LAND;
                MAV_RESULT_ACCEPTED
            }
            (MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, _) => {
                match self.intervals.iter_mut().find(|e| e.0 == c.param1 as u32) {
                    Some(e) => {
                        e.1 = c.param2 as u64;
                        MAV_RESULT_ACCEPTED
                    }
                    None => MAV_RESULT_UNSUPPORTED,
                }
            }
            _ => MAV_RESULT_UNSUPPORTED,
        };
        self.log
            .commands
            .push((c.command, c.param1, c.param2, result));
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: c.command,
            result,
            target_system: 255,
            target_component: 190,
            ..Default::default()
        });
        self.send(&ack);
    }

    fn receive(&mut self) {
        let mut buf = [0u8; 2048];
        while let Ok((n, _)) = self.api.recv_from(&mut buf) {
            let msgs: Vec<MavMessage> = split_frames(&buf[..n])
                .iter()
                .filter_map(|f| f.decode())
                .collect();
            for msg in msgs {
                match msg {
                    MavMessage::COMMAND_LONG(c) => self.command(&c),
                    MavMessage::AIRBALL_POSE_SETPOINT(m) => {
                        if self.mode == OFFBOARD && self.sp.is_some() {
                            let gap = (self.sim_us - self.sp_rx_us) as f64 * 1e-6;
                            self.log.max_gap_in_offboard_s =
                                self.log.max_gap_in_offboard_s.max(gap);
                        }
                        let v = |a: f32, b: f32, c: f32| Vector3::new(a.into(), b.into(), c.into());
                        let [w, x, y, z] = m.q.map(f64::from);
                        self.sp = Some(PoseSetpoint {
                            stamp_us: u64::from(m.time_boot_ms) * 1000,
                            p_ned: v(m.x, m.y, m.z),
                            v_ned: v(m.vx, m.vy, m.vz),
                            a_ned: v(m.afx, m.afy, m.afz),
                            q_ned_frd: UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                                w, x, y, z,
                            )),
                            omega_frd: v(m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate),
                        });
                        self.sp_rx_us = self.sim_us;
                        self.log.setpoints += 1;
                    }
                    _ => {}
                }
            }
        }
    }

    fn run(mut self, stop: Arc<AtomicBool>) -> FakeLog {
        // Sim time = speed × wall time, but never more than 20 ms ahead per turn (a paced
        // simulator that falls behind runs slower, it does not jump) and, while setpoints
        // stream, never more than MAX_LEAD_US past the last one received. The real simulator
        // does not wait for the ground station; this one does, so that a stall of this
        // shared, throttled test machine (100 ms of host steal time is common) cannot fail a
        // test of the runner's logic. Pacing is measured separately (`max_tick_gap_ms`).
        let mut wall0 = Instant::now();
        let mut base_us = 0u64;
        while !stop.load(Ordering::Relaxed) && self.sim_us < 600_000_000 {
            let free = base_us + (wall0.elapsed().as_secs_f64() * self.cfg.speed * 1e6) as u64;
            let mut target = free.min(self.sim_us + 20_000);
            if self.sp.is_some() && self.mode != LAND {
                target = target.min(self.sp_rx_us + MAX_LEAD_US);
            }
            if target < free {
                wall0 = Instant::now();
                base_us = target.max(self.sim_us);
            }
            while self.sim_us + STEP_US <= target {
                self.step();
                self.receive();
            }
            self.receive();
            std::thread::sleep(Duration::from_micros(200));
        }
        self.log
    }
}

fn start_fake(cfg: FakeConfig, links: &Links) -> (Arc<AtomicBool>, JoinHandle<FakeLog>) {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let fake = Fake::new(
        cfg,
        links.api_local_addr().unwrap(),
        links.truth_local_addr().unwrap(),
    );
    (stop, std::thread::spawn(move || fake.run(s)))
}

fn fly(
    cfg: FakeConfig,
    mission: &Mission,
    tune: impl FnOnce(&mut FlightConfig),
    dir: &std::path::Path,
) -> (FlightOutcome, FakeLog) {
    let ports = Ports::new(cfg.instance);
    // The runner's sockets on ephemeral ports (the instance only gives the system id): no
    // other run or vehicle on the machine can hold them. The vehicle's API address is learned
    // from the fake's first datagram, as from a real autopilot's; until then the runner sends
    // to a socket of ours rather than to 14580+i, which another vehicle may hold.
    let any = std::net::SocketAddr::from(([127, 0, 0, 1], 0));
    let before_learning = UdpSocket::bind(any).unwrap();
    let links = Links::open(any, before_learning.local_addr().unwrap(), any).unwrap();
    let (stop, fake) = start_fake(cfg, &links);
    let mut fc = FlightConfig::new(ports.system_id());
    fc.connect_timeout_wall_s = 10.0;
    tune(&mut fc);
    let mut progress = Progress::silent();
    let tlog = TlogWriter::create(dir.join("api.tlog")).unwrap();
    let log = RunLog::create(dir.join("log.csv")).unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut check = || {
        if Instant::now() > deadline {
            Err(FlightError::External("test deadline".into()))
        } else {
            Ok(())
        }
    };
    let outcome = Flight::new(fc, mission, &links, Some(tlog), log, &mut progress).run(&mut check);
    stop.store(true, Ordering::Relaxed);
    (outcome, fake.join().unwrap())
}

fn maneuver(name: &str) -> Mission {
    Mission::load(format!(
        "{}/maneuvers/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("airball-runner-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn flies_a_flip_mission_end_to_end_and_tracks_it_exactly() {
    let cfg = FakeConfig::new(80);
    let mission = maneuver("flips_x");
    let dir = temp_dir("flips");
    let (out, fake) = fly(cfg, &mission, |_| {}, &dir);
    assert!(
        out.error.is_none(),
        "{:?} {fake:?} {:?}",
        out.error,
        out.stats
    );

    // Commands in PX4's offboard order: stream rates (the three the flight reads, then the
    // unused ones off), OFFBOARD, arm (retried until the "estimator" is ready), land.
    let cmds: Vec<MavCmd> = fake.commands.iter().map(|c| c.0).collect();
    let n_streams = 3 + missions::runner::flight::UNUSED_STREAMS.len();
    assert!(
        cmds[..n_streams]
            .iter()
            .all(|&c| c == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL),
        "{cmds:?}"
    );
    let offs: Vec<(f32, f32)> = fake.commands[3..n_streams]
        .iter()
        .map(|c| (c.1, c.2))
        .collect();
    assert!(
        offs.iter().all(|&(_, interval)| interval == -1.0),
        "{offs:?}"
    );
    assert_eq!(cmds[n_streams], MavCmd::MAV_CMD_DO_SET_MODE);
    assert_eq!(
        fake.commands[n_streams].3,
        MavResult::MAV_RESULT_ACCEPTED,
        "OFFBOARD after the prestream"
    );
    let arms: Vec<_> = fake
        .commands
        .iter()
        .filter(|c| c.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
        .collect();
    assert!(
        arms.len() >= 2,
        "arm retried while TEMPORARILY_REJECTED: {arms:?}"
    );
    assert_eq!(arms.last().unwrap().3, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(*cmds.last().unwrap(), MavCmd::MAV_CMD_NAV_LAND);
    assert!(fake.landed_and_disarmed);
    assert!(!fake.offboard_lost);
    assert!(
        fake.max_gap_in_offboard_s <= 0.32,
        "setpoint gap {} s",
        fake.max_gap_in_offboard_s
    );
    assert!(
        out.stats.max_setpoint_gap_s <= 0.32,
        "{}",
        out.stats.max_setpoint_gap_s
    );

    // The frame offset and origin were captured: truth = local + (0.02, -0.01, -0.15).
    let off = out.stats.frame_offset_ned_m.unwrap();
    assert!(
        (Vector3::from(off) + cfg.truth_offset).norm() < 1e-4,
        "{off:?}"
    );
    let origin = out.stats.origin_local_ned_m.unwrap();
    assert!(
        (Vector3::from(origin) - Vector3::new(0.0, 0.0, -3.0)).norm() < 1e-3,
        "{origin:?}"
    );

    // Tracking is exact up to f32 and the extrapolation over one setpoint interval.
    let s = summarize(&out.rows, &mission);
    assert!(s.pass, "{}", s.to_markdown());
    assert!(s.position_max_m.unwrap() < 2e-3, "{:?}", s.position_max_m);
    assert!(
        s.attitude_max_deg.unwrap() < 0.2,
        "{:?}",
        s.attitude_max_deg
    );
    let first = out.rows.first().unwrap();
    assert!(
        first.t_s >= 0.0 && first.t_s < 0.021,
        "first row at {} s",
        first.t_s
    );
    assert!(out.rows.last().unwrap().t_s > mission.duration());
    // Rows carry the tracked setpoint and the rotor data from AIRBALL_ACTUATOR_STATUS.
    let mid = &out.rows[out.rows.len() / 2];
    assert!(mid.sp_qw.is_finite() && (mid.sp_z_m - mid.ref_z_m).abs() < 1e-3);
    assert_eq!(
        (
            mid.thrust_1_n as f32,
            mid.rpm_6 as f32,
            mid.shaft_3_rad as f32
        ),
        (12.21, 2637.0, 0.3)
    );
    // ~50 Hz of sim time.
    let rate = out.rows.len() as f64 / (mission.duration() + 0.5);
    assert!((45.0..=51.0).contains(&rate), "{rate} rows/s");

    // The CSV holds the same rows; the tlog holds both directions, every record a frame.
    let csv = read_log(dir.join("log.csv")).unwrap();
    assert_eq!(csv.len(), out.rows.len());
    let tlog = parse_tlog(&std::fs::read(dir.join("api.tlog")).unwrap()).unwrap();
    assert_eq!(tlog.trailing_bytes, 0);
    assert_eq!(
        tlog.records.len() as u64,
        out.stats.api_frames_rx + out.stats.api_frames_tx
    );
    let sysids: std::collections::BTreeSet<u8> = tlog.records.iter().map(|r| r.frame[5]).collect();
    assert_eq!(sysids, [81u8, 255].into_iter().collect());
    let setpoints = tlog
        .records
        .iter()
        .filter(|r| r.frame[7..10] == [0x22, 0xCB, 0x00])
        .count();
    assert_eq!(setpoints as u64, out.stats.setpoints_sent);
    assert!(
        tlog.records
            .windows(2)
            .all(|w| w[0].unix_us <= w[1].unix_us + 1000)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn arms_first_when_offboard_is_refused_on_the_ground() {
    let cfg = FakeConfig {
        offboard_needs_armed: true,
        arm_ready_s: 0.0,
        ..FakeConfig::new(81)
    };
    let dir = temp_dir("fallback");
    let (out, fake) = fly(cfg, &maneuver("hover"), |_| {}, &dir);
    assert!(
        out.error.is_none(),
        "{:?} {fake:?} {:?}",
        out.error,
        out.stats
    );
    let engage: Vec<(MavCmd, MavResult)> = fake
        .commands
        .iter()
        .filter(|c| c.0 != MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL)
        .map(|c| (c.0, c.3))
        .collect();
    assert_eq!(
        &engage[..3],
        &[
            (MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_DENIED),
            (
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                MavResult::MAV_RESULT_ACCEPTED
            ),
            (MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
        ]
    );
    assert!(
        out.stats
            .warnings
            .iter()
            .any(|w| w.contains("arming first"))
    );
    assert!(summarize(&out.rows, &maneuver("hover")).pass);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_vehicle_that_never_arms_ends_the_flight_without_flying() {
    let cfg = FakeConfig {
        refuse_arm: true,
        ..FakeConfig::new(82)
    };
    let dir = temp_dir("refuse");
    let (out, fake) = fly(cfg, &maneuver("hover"), |c| c.engage_timeout_s = 3.0, &dir);
    match &out.error {
        Some(FlightError::Aborted(m)) => assert!(m.contains("ARM") && m.contains("DENIED"), "{m}"),
        other => panic!("{other:?}"),
    }
    assert!(out.rows.is_empty());
    assert!(
        !fake
            .commands
            .iter()
            .any(|c| c.0 == MavCmd::MAV_CMD_NAV_LAND),
        "nothing to land"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn leaving_offboard_mid_mission_aborts_lands_and_keeps_the_log() {
    let cfg = FakeConfig {
        failsafe_at_s: Some(20.0),
        ..FakeConfig::new(83)
    };
    let dir = temp_dir("failsafe");
    let mission = maneuver("hover");
    let (out, fake) = fly(cfg, &mission, |_| {}, &dir);
    match &out.error {
        Some(FlightError::Aborted(m)) => assert!(m.contains(&px4::name(LOITER)), "{m}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        fake.commands.last().map(|c| c.0),
        Some(MavCmd::MAV_CMD_NAV_LAND)
    );
    assert!(fake.landed_and_disarmed);
    assert!(!out.rows.is_empty());
    let s = summarize(&out.rows, &mission);
    assert!(!s.pass, "a log that stops early cannot pass");
    assert_eq!(read_log(dir.join("log.csv")).unwrap().len(), out.rows.len());
    let _ = std::fs::remove_dir_all(&dir);
}
