//! Fuzz harness of the simulator's HIL link ingress, shared by the cargo-fuzz target
//! (`fuzz/fuzz_targets/sitl_hil_ingress.rs`, nightly) and the stable replay test
//! (`sitl/tests/fuzz_corpus.rs`), so both run exactly the same code.
//!
//! [`fuzz_hil`] plays a TCP byte stream from an autopilot into the real [`FrameParser`] and
//! [`HilIngress`], and steps a real [`Simulator`] (the shipped airframe) between chunks as the
//! session loop does: one control period per lockstep reply, or a few freewheel periods per
//! chunk before lockstep starts. Each period's frame is encoded with the server's
//! [`messages`] and parsed back. The input format is [`split_chunks`].
//!
//! The harness mirrors `Server::advance` and `Server::emit_frame` (watchdog, substeps, sensor
//! sample, frame in protocol order) without sockets or pacing; those two live with the session
//! loop, which owns waiting and writing.

use std::sync::OnceLock;

use mavlink_ext::Message;
use mavlink_ext::airball::{
    COMMAND_LONG_DATA, HIL_ACTUATOR_CONTROLS_DATA, HilActuatorControlsFlags, MavCmd, MavMessage,
    MavModeFlag, MavResult,
};
use mavlink_ext::seal::seal_crcs;

use super::HilIngress;
use crate::airframe::Airframe;
use crate::server::HIL_STATE_QUATERNION_ID;
use crate::server::codec::{Frame, FrameParser, FrameWriter, LinkStats};
use crate::server::lockstep::{CommandWatchdog, Every, LockstepState, Reply};
use crate::server::messages::{self, HeldSensors};
use crate::sim::{ActuatorCommand, SensorFrame, Simulator};

/// Physics rate of the harness's simulator [Hz] (the server's default).
pub const PHYSICS_RATE_HZ: f64 = 1000.0;
/// Exchange period [µs] (250 Hz, the server's default): 4 physics substeps.
pub const PERIOD_US: u64 = 4000;
/// Motor watchdog [µs] (the server's default).
pub const COMMAND_TIMEOUT_US: u64 = 200_000;
/// Lockstep replies served per chunk at most; the rest wait for the next chunk (bounds the
/// work per input byte; the session serves them one per loop turn).
pub const MAX_STEPS_PER_CHUNK: u32 = 32;
/// UTC of sim time 0 in the harness [µs since the Unix epoch] (2025-01-01), fixed so runs
/// repeat exactly.
const UTC_AT_ZERO_US: u64 = 1_735_689_600_000_000;
/// Zero bytes sent before the liveness probe: longer than any frame (280 bytes), so whatever
/// partial frame the input left in the parser is completed and discarded first.
const PROBE_PADDING: usize = 300;
/// Interval of the probe's SET_MESSAGE_INTERVAL [µs].
const PROBE_INTERVAL_US: f32 = 20_000.0;

/// One input chunk: the bytes of one TCP read plus what happens around it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chunk<'a> {
    /// Freewheel control periods to run after the chunk while lockstep has not started (0–3).
    pub freewheel_periods: u8,
    /// Recompute the CRCs of the frames in the chunk first ([`seal_crcs`](mavlink_ext::seal::seal_crcs)).
    pub seal: bool,
    /// A new connection starts before this chunk (parser cleared, lockstep and the ground-truth
    /// stream reset, as `Server::serve` does).
    pub reconnect: bool,
    /// The bytes.
    pub data: &'a [u8],
}

impl Chunk<'_> {
    /// The op byte that encodes this chunk's flags (inverse of [`split_chunks`]).
    pub fn op(&self) -> u8 {
        (self.freewheel_periods & 3) | u8::from(self.seal) << 2 | u8::from(self.reconnect) << 3
    }
}

/// Split a fuzz input into chunks. Format, repeated: an op byte, a little-endian u16 length,
/// that many bytes (fewer when the input ends early). Op bits: 0–1 freewheel periods, 2 seal,
/// 3 reconnect; the others are ignored.
pub fn split_chunks(mut data: &[u8]) -> Vec<Chunk<'_>> {
    let mut out = Vec::new();
    while let [op, rest @ ..] = data {
        let (len, rest) = match rest {
            [lo, hi, rest @ ..] => (usize::from(u16::from_le_bytes([*lo, *hi])), rest),
            _ => (rest.len(), &rest[rest.len()..]),
        };
        let n = len.min(rest.len());
        out.push(Chunk {
            freewheel_periods: op & 3,
            seal: op & 4 != 0,
            reconnect: op & 8 != 0,
            data: &rest[..n],
        });
        data = &rest[n..];
    }
    out
}

/// Encode chunks in the [`split_chunks`] format (corpus capture, tests); longer data is split
/// into several chunks, the flags on the first, no freewheel periods on the others.
pub fn encode_chunks(chunks: &[Chunk<'_>]) -> Vec<u8> {
    let mut out = Vec::new();
    for c in chunks {
        let mut first = true;
        for part in c.data.chunks(usize::from(u16::MAX)).chain(
            // An empty chunk still carries its flags.
            c.data.is_empty().then_some(&[][..]),
        ) {
            let op = if first { c.op() } else { u8::from(c.seal) << 2 };
            first = false;
            out.push(op);
            out.extend_from_slice(&(part.len() as u16).to_le_bytes());
            out.extend_from_slice(part);
        }
    }
    out
}

/// What [`fuzz_hil`] saw (tests, corpus statistics).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HilFuzzReport {
    /// Frames the parser delivered (the probe's included).
    pub frames: u64,
    /// Control periods stepped (lockstep and freewheel).
    pub periods: u64,
    /// Lockstep replies that asked for a step.
    pub steps: u64,
    /// Lockstep replies drained without stepping.
    pub drained: u64,
    /// COMMAND_ACKs sent.
    pub acks: u64,
    /// Parser counters at the end.
    pub link: LinkStats,
    /// Sim time at the end [µs].
    pub sim_time_us: u64,
}

/// A simulator with the shipped airframe, built once and cloned per input (parsing the
/// airframe TOML would dominate a run).
fn base_simulator() -> &'static Simulator {
    static SIM: OnceLock<Simulator> = OnceLock::new();
    SIM.get_or_init(|| {
        let airframe =
            Airframe::shipped().unwrap_or_else(|e| panic!("the shipped airframe must load: {e}"));
        Simulator::new(airframe, 1, PHYSICS_RATE_HZ)
            .unwrap_or_else(|e| panic!("the shipped airframe must simulate: {e}"))
    })
}

/// The server side of one HIL link without the socket.
struct HilRig {
    sim: Simulator,
    parser: FrameParser,
    writer: FrameWriter,
    cmd: ActuatorCommand,
    watchdog: CommandWatchdog,
    hil_state: Option<Every>,
    heartbeat: Every,
    held: HeldSensors,
    lockstep: LockstepState,
    pending_steps: u32,
    report: HilFuzzReport,
    /// Parses the frames we send, to check them.
    check: FrameParser,
    /// Message ids of the last output checked.
    sent_ids: Vec<u32>,
}

impl HilRig {
    fn new() -> Self {
        let sim = base_simulator().clone();
        let t = sim.time_us();
        Self {
            sim,
            parser: FrameParser::new(),
            writer: FrameWriter::new(super::super::SIM_SYSTEM_ID, super::super::SIM_COMPONENT_ID),
            cmd: ActuatorCommand::default(),
            watchdog: CommandWatchdog::new(COMMAND_TIMEOUT_US),
            hil_state: None,
            heartbeat: Every::new(1_000_000, t),
            held: HeldSensors::default(),
            lockstep: LockstepState::new(PERIOD_US),
            pending_steps: 0,
            report: HilFuzzReport::default(),
            check: FrameParser::new(),
            sent_ids: Vec::new(),
        }
    }

    /// A new connection, as `Server::serve` starts one.
    fn reconnect(&mut self) {
        self.parser.clear();
        self.writer.out.clear();
        self.hil_state = None;
        self.heartbeat = Every::new(1_000_000, self.sim.time_us());
        self.lockstep = LockstepState::new(PERIOD_US);
        self.pending_steps = 0;
    }

    fn dispatch(&mut self, frame: Frame) {
        self.report.frames += 1;
        let mut ingress = HilIngress {
            cmd: &mut self.cmd,
            watchdog: &mut self.watchdog,
            hil_state: &mut self.hil_state,
            out: &mut self.writer,
        };
        match ingress.handle(frame, &mut self.sim, &mut self.lockstep) {
            Some(Reply::Step) => {
                self.pending_steps += 1;
                self.report.steps += 1;
            }
            Some(Reply::Drain) => self.report.drained += 1,
            None => {}
        }
    }

    /// Everything the buffered bytes hold, as the session's pump reads it: every frame, then
    /// the stalled-resync rule when no more bytes come.
    fn drain_frames(&mut self) {
        let before = self.parser.stats().frames_ok;
        let mut delivered = 0;
        loop {
            while let Some(frame) = self.parser.next_frame() {
                delivered += 1;
                self.dispatch(frame);
            }
            if !self.parser.resync_stalled() {
                break;
            }
        }
        assert_eq!(
            self.parser.stats().frames_ok - before,
            delivered,
            "frames counted as ok = frames delivered"
        );
    }

    /// One control period: `Server::advance` then `Server::emit_frame`.
    fn period(&mut self) {
        let now = self.sim.time_us();
        if self.watchdog.expired(now) && self.cmd != ActuatorCommand::default() {
            self.cmd = ActuatorCommand::default();
            self.sim.set_command(&self.cmd);
        }
        for _ in 0..PERIOD_US / self.sim.physics_dt_us() {
            self.sim.step();
        }
        let frame = self.sim.sample_sensors();
        self.emit(&frame);
        self.lockstep.on_frame_sent(frame.time_us);
        self.report.periods += 1;
        self.check_state();
        self.check_output();
    }

    fn emit(&mut self, frame: &SensorFrame) {
        let t = frame.time_us;
        if self.heartbeat.due(t) {
            self.writer.push(&messages::heartbeat());
        }
        if let Some(gps) = &frame.gps {
            self.writer
                .push(&messages::hil_gps(UTC_AT_ZERO_US + t, gps));
        }
        if let Some(m) = &frame.mocap {
            self.writer.push(&messages::mocap_odometry(m));
        }
        if let Some(every) = &mut self.hil_state
            && every.due(t)
        {
            self.writer
                .push(&messages::hil_state_quaternion(&self.sim.truth()));
        }
        let cmd = *self.sim.command();
        let curve = self.sim.thrust_curve();
        let rpm = cmd.throttle.map(|x| x * curve.max_rpm());
        let thrust = rpm.map(|r| curve.thrust_n(r));
        self.writer.push(&messages::actuator_status(
            t,
            &cmd,
            &rpm,
            &thrust,
            &frame.actuators,
        ));
        self.writer
            .push(&messages::hil_sensor(frame, &mut self.held));
    }

    /// The physics stays finite and the latched command within its limits.
    fn check_state(&self) {
        let t = self.sim.truth();
        let finite = |v: &nalgebra::Vector3<f64>| v.iter().all(|x| x.is_finite());
        assert!(
            finite(&t.p_ned) && finite(&t.v_ned) && finite(&t.a_ned) && finite(&t.omega_frd),
            "non-finite state at {} µs: {t:?}",
            t.time_us
        );
        let q = t.q_ned_frd.quaternion();
        assert!(
            q.coords.iter().all(|x| x.is_finite()) && (q.norm() - 1.0).abs() < 1e-6,
            "attitude {q:?}"
        );
        let a = &t.actuators;
        assert!(a.rpm.iter().chain(&a.shaft_rad).all(|x| x.is_finite()));
        let c = self.sim.command();
        assert!(c.throttle.iter().all(|x| (0.0..=1.0).contains(x)), "{c:?}");
        assert!(c.shaft_rad.iter().all(|x| x.is_finite()), "{c:?}");
    }

    /// Everything we sent is well-formed MAVLink the simulator's own parser accepts; returns
    /// the acks in it and records the message ids in `sent_ids`.
    fn check_output(&mut self) -> Vec<(MavCmd, MavResult)> {
        let mut acks = Vec::new();
        self.sent_ids.clear();
        if self.writer.out.is_empty() {
            return acks;
        }
        let before = self.check.stats();
        self.check.push(&self.writer.out);
        self.writer.out.clear();
        while let Some(f) = self.check.next_frame() {
            self.sent_ids.push(f.msg.message_id());
            if let MavMessage::COMMAND_ACK(a) = f.msg {
                acks.push((a.command, a.result));
            }
        }
        let after = self.check.stats();
        assert_eq!(
            after.bad_frames(),
            before.bad_frames(),
            "output has bad frames"
        );
        assert_eq!(after.junk_bytes, before.junk_bytes, "output has junk");
        assert_eq!(self.check.buffered(), 0, "output ends in a partial frame");
        self.report.acks += acks.len() as u64;
        acks
    }

    fn feed(&mut self, c: &Chunk<'_>, buf: &mut Vec<u8>) {
        if c.reconnect {
            self.reconnect();
        }
        if c.seal {
            buf.clear();
            buf.extend_from_slice(c.data);
            seal_crcs(buf);
            self.parser.push(buf);
        } else {
            self.parser.push(c.data);
        }
        self.drain_frames();
        self.check_output();
        if self.lockstep.is_active() {
            for _ in 0..self.pending_steps.min(MAX_STEPS_PER_CHUNK) {
                self.pending_steps -= 1;
                self.period();
            }
        } else {
            for _ in 0..c.freewheel_periods {
                self.period();
            }
        }
    }

    /// After the input: padding, then SET_MESSAGE_INTERVAL(HIL_STATE_QUATERNION) and a
    /// lockstep HIL_ACTUATOR_CONTROLS. The first must be acknowledged as accepted, the second
    /// must take part in lockstep, and the next period must carry ground truth.
    fn probe(&mut self) {
        self.parser.push(&[0u8; PROBE_PADDING]);
        self.drain_frames();
        self.check_output();
        let mut w = FrameWriter::new(1, 1);
        w.push(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: HIL_STATE_QUATERNION_ID,
            param2: PROBE_INTERVAL_US,
            target_system: 1,
            target_component: 200,
            ..Default::default()
        }));
        self.parser.push(&w.out);
        self.drain_frames();
        let acks = self.check_output();
        assert_eq!(
            acks,
            vec![(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                MavResult::MAV_RESULT_ACCEPTED
            )],
            "the probe command is acknowledged once"
        );
        assert!(self.hil_state.is_some(), "ground truth switched on");
        w.out.clear();
        let mut probe = HIL_ACTUATOR_CONTROLS_DATA {
            time_usec: self.sim.time_us(),
            flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
            mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            ..Default::default()
        };
        probe.controls[0] = 0.5;
        w.push(&MavMessage::HIL_ACTUATOR_CONTROLS(probe));
        let steps = self.report.steps + self.report.drained;
        self.parser.push(&w.out);
        self.drain_frames();
        assert_eq!(
            self.report.steps + self.report.drained,
            steps + 1,
            "lockstep reply"
        );
        assert!(
            (self.sim.command().throttle[0] - 0.5).abs() < 1e-6,
            "the probe's command is latched"
        );
        // Ground truth is due at once after the request (`Every` starts now), HIL_SENSOR last.
        self.period();
        let truth = MavMessage::HIL_STATE_QUATERNION(Default::default()).message_id();
        let sensor = MavMessage::HIL_SENSOR(Default::default()).message_id();
        assert!(
            self.sent_ids.contains(&truth),
            "ground truth sent: {:?}",
            self.sent_ids
        );
        assert_eq!(
            self.sent_ids.last(),
            Some(&sensor),
            "HIL_SENSOR closes the frame"
        );
        self.report.link = self.parser.stats();
        self.report.sim_time_us = self.sim.time_us();
    }
}

/// Fuzz harness of the HIL link ingress: run `data` ([`split_chunks`]) through the server's
/// frame parser and [`HilIngress`] against a fresh simulator, stepping it as the session does,
/// then probe that the link still works.
///
/// # Panics
/// When an invariant fails: the parser's `frames_ok` disagrees with the frames it delivered,
/// the physics state or the latched command becomes non-finite or out of range, a frame the
/// simulator sends does not parse back cleanly, or after the input (and 300 padding bytes) a
/// SET_MESSAGE_INTERVAL is not acknowledged once or a lockstep HIL_ACTUATOR_CONTROLS is not
/// latched and answered. Any panic inside the parser, the ingress or the physics is a finding.
pub fn fuzz_hil(data: &[u8]) -> HilFuzzReport {
    let mut rig = HilRig::new();
    let mut buf = Vec::new();
    for c in split_chunks(data) {
        rig.feed(&c, &mut buf);
    }
    rig.probe();
    rig.report
}
