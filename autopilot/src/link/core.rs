//! The protocol core: pure, synchronous MAVLink logic for all links, driven by the vehicle
//! loop's clock. No sockets: datagrams in, an [`Outbox`] (or signed frames, [`GcsCore::drain_frames`])
//! out. [`super::GcsServer`] wraps it with UDP; tests drive it directly with a fake clock and
//! [`super::FakeVehicle`]. The ingress path ([`GcsCore::receive_datagram`]) and admission
//! (signing, system-id enforcement) are in [`super::ingress`].

use std::collections::VecDeque;

use mavlink_ext::airball::{MavMessage, TIMESYNC_DATA};

pub use super::ingress::RxStats;
use super::ingress::{Guard, SETUP_SIGNING, SetupLink};
use super::outbox::{Dest, LinkId, Outbox};
use super::setpoint::{
    self, OffboardSetpoint, OffboardStats, PositionTargetMsg, Refusal, SetpointLimits,
};
use super::streams::{IntervalError, LinkKind, StreamTable};
use super::telemetry::{self, TelemetryContext};
use super::vehicle::{Px4Mode, Severity, SystemStatus, VehicleApi, VehicleSnapshot};
use super::wire::{FrameError, Reader, RxFrame};
use crate::link::geo::GeoPoint;
use crate::mission::{MissionConfig, MissionItem, MissionProtocol, MissionType};
use crate::params::{ParamPersistence, ParamProtocol, ParamStore, ParamStreamConfig, param_name};

/// Protocol settings (Copy; vehicle time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreConfig {
    /// Own system id (1 + instance in SITL).
    pub system_id: u8,
    /// Own component id (1, MAV_COMP_ID_AUTOPILOT1: QGC and MAVSDK require it).
    pub component_id: u8,
    /// Setpoint plausibility limits.
    pub limits: SetpointLimits,
    /// Mission protocol timings.
    pub mission: MissionConfig,
    /// Parameter list pacing.
    pub param_stream: ParamStreamConfig,
    /// Identical commands from the same sender within this window are retries [µs] (1 s).
    pub dedupe_window_us: u64,
    /// Minimum time between two STATUSTEXTs for the same setpoint refusal reason [µs] (5 s),
    /// so a 20 Hz stream of bad setpoints does not flood the operator.
    pub refusal_text_holdoff_us: u64,
    /// The trusted link for SETUP_SIGNING and, under MAV_SIGN_CFG 1, unsigned frames (none:
    /// the binary chooses one, see `--signing-setup-link`).
    pub signing_setup_link: SetupLink,
    /// Most frames dispatched from one datagram (128); the rest are dropped and counted. Clients
    /// send one frame per datagram, and a 1,500-byte MTU holds at most 71 MAVLink frames, so only
    /// a flood packs more; the cap bounds what one datagram can cost the loop.
    pub max_frames_per_datagram: usize,
    /// Interval of the loop-health NAMED_VALUE_INTs on every link [µs] (1 s; 0 = off).
    pub health_interval_us: u64,
}

impl Default for CoreConfig {
    fn default() -> Self {
        Self {
            system_id: 1,
            component_id: 1,
            limits: SetpointLimits::default(),
            mission: MissionConfig::default(),
            param_stream: ParamStreamConfig::default(),
            dedupe_window_us: 1_000_000,
            refusal_text_holdoff_us: 5_000_000,
            signing_setup_link: SetupLink::None,
            max_frames_per_datagram: 128,
            health_interval_us: 1_000_000,
        }
    }
}

/// Command counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CommandStats {
    /// COMMAND_LONG/COMMAND_INT/SET_MODE handled.
    pub received: u64,
    /// Answered UNSUPPORTED.
    pub unsupported: u64,
    /// Retries answered from the cache.
    pub duplicates: u64,
}

/// Per-link protocol state.
#[derive(Debug, Clone)]
pub struct LinkState {
    /// Rate profile.
    pub kind: LinkKind,
    /// Telemetry streams.
    pub streams: StreamTable,
    /// Receive counters.
    pub rx: RxStats,
    /// Sequence number of the next frame sent on this link.
    pub(super) tx_seq: u8,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct CachedAck {
    pub(super) key: (u8, u8, u16, [u64; 7]),
    pub(super) at_us: u64,
    pub(super) result: u8,
}

/// The MAVLink protocol logic of the vehicle.
#[derive(Debug)]
pub struct GcsCore {
    pub(super) cfg: CoreConfig,
    pub(super) links: Vec<LinkState>,
    pub(super) params: ParamProtocol,
    pub(super) mission: MissionProtocol,
    pub(super) out: Outbox,
    pub(super) offboard: OffboardStats,
    pub(super) commands: CommandStats,
    pub(super) cmd_cache: VecDeque<CachedAck>,
    pub(super) snap: VehicleSnapshot,
    /// A command reached the vehicle: re-read the snapshot before the heartbeat check.
    pub(super) vehicle_touched: bool,
    last_hb: Option<(bool, Px4Mode, SystemStatus)>,
    version_sent: bool,
    last_reached: u32,
    refusal_text_at: [Option<u64>; Refusal::COUNT],
    due: Vec<u32>,
    /// Signing, system-id enforcement and their state.
    pub(super) guard: Guard,
    /// Vehicle time the next loop-health report is due [µs].
    pub(super) health_due_us: u64,
    /// Longest poll (read, handle, send) since the last loop-health report [µs of wall time].
    pub(super) poll_max_us: u64,
    /// Frame encoding buffer.
    pub(super) tx_buf: Vec<u8>,
    /// Commands passed to the simulator, waiting for its COMMAND_ACK (`failure`).
    pub(super) pending_plant: super::failure::PendingPlant,
}

impl GcsCore {
    /// A core serving one link per entry of `kinds` (index = [`LinkId`]).
    pub fn new(
        cfg: CoreConfig,
        kinds: &[LinkKind],
        params: ParamStore,
        persistence: ParamPersistence,
    ) -> Self {
        Self {
            cfg,
            links: kinds
                .iter()
                .map(|&kind| LinkState {
                    kind,
                    streams: StreamTable::new(kind),
                    rx: RxStats::default(),
                    tx_seq: 0,
                })
                .collect(),
            guard: Guard::new(&params),
            params: ParamProtocol::new(params, persistence, cfg.param_stream),
            mission: MissionProtocol::new(cfg.mission),
            out: Outbox::default(),
            offboard: OffboardStats::default(),
            commands: CommandStats::default(),
            cmd_cache: VecDeque::new(),
            snap: VehicleSnapshot::initial(GeoPoint::FLORIDA_TECH),
            vehicle_touched: false,
            last_hb: None,
            version_sent: false,
            last_reached: 0,
            refusal_text_at: [None; Refusal::COUNT],
            due: Vec::new(),
            health_due_us: 0,
            poll_max_us: 0,
            tx_buf: Vec::with_capacity(300),
            pending_plant: Default::default(),
        }
    }

    /// Settings.
    pub fn config(&self) -> &CoreConfig {
        &self.cfg
    }

    /// Parameter values.
    pub fn params(&self) -> &ParamStore {
        self.params.store()
    }

    /// The parameter protocol (stats, persistence).
    pub fn param_protocol(&self) -> &ParamProtocol {
        &self.params
    }

    /// The mission protocol (stored plans, stats).
    pub fn mission(&self) -> &MissionProtocol {
        &self.mission
    }

    /// Stored mission (type 0).
    pub fn mission_items(&self) -> &[MissionItem] {
        self.mission.items(MissionType::Mission)
    }

    /// Setpoint counters.
    pub fn offboard_stats(&self) -> OffboardStats {
        self.offboard
    }

    /// Command counters.
    pub fn command_stats(&self) -> CommandStats {
        self.commands
    }

    /// Link state (streams, receive counters).
    pub fn link(&self, link: LinkId) -> Option<&LinkState> {
        self.links.get(link)
    }

    /// Number of links.
    pub fn link_count(&self) -> usize {
        self.links.len()
    }

    /// Messages waiting to be sent.
    pub fn outbox(&mut self) -> &mut Outbox {
        &mut self.out
    }

    /// Start a poll: read the vehicle state the handlers will use.
    pub fn begin(&mut self, vehicle: &dyn VehicleApi) {
        self.snap = vehicle.snapshot();
        self.vehicle_touched = false;
        self.guard.observe_clock(self.snap.unix_time_us);
    }

    /// Take a new snapshot of the vehicle for the telemetry (it has ticked since [`Self::begin`]).
    pub fn refresh(&mut self, vehicle: &dyn VehicleApi) {
        self.snap = vehicle.snapshot();
        self.vehicle_touched = false;
    }

    /// Hand accepted parameter and mission changes to the save writer and queue the
    /// acknowledgements (PARAM_VALUE, MISSION_ACK) of those now on disk, or their refusals when
    /// a write failed. Never blocks: the writes run on the writer thread.
    pub(super) fn poll_saves(&mut self, vehicle: &mut dyn VehicleApi) {
        let rolled_back = self.params.poll_saves(vehicle, &mut self.out)
            | self.mission.poll_saves(vehicle, &mut self.out);
        self.vehicle_touched |= rolled_back;
    }

    /// Wait (up to `timeout` per write) until every accepted change is on disk and its
    /// acknowledgement queued (shutdown, tests). False when a write did not finish in time.
    pub fn settle_saves(
        &mut self,
        timeout: std::time::Duration,
        vehicle: &mut dyn VehicleApi,
    ) -> bool {
        let p = self.params.settle_saves(timeout, vehicle, &mut self.out);
        let m = self.mission.settle_saves(timeout, vehicle, &mut self.out);
        self.vehicle_touched = true;
        p && m
    }

    /// Store plans in `file` from now on and fly `plans` (read from it at start) as if just
    /// uploaded ([`MissionProtocol::restore`]).
    pub fn install_mission_file(
        &mut self,
        file: crate::mission::MissionFile,
        plans: Option<crate::mission::Plans>,
        vehicle: &mut dyn VehicleApi,
    ) {
        self.mission.restore(file, plans, vehicle);
    }

    /// Count a framing error on `link`.
    pub fn frame_error(&mut self, link: LinkId, e: FrameError) {
        let Some(l) = self.links.get_mut(link) else {
            return;
        };
        match e {
            FrameError::BadCrc => l.rx.bad_crc += 1,
            FrameError::Malformed => l.rx.malformed += 1,
            FrameError::UnknownMessage(_) => l.rx.unknown_msg += 1,
            FrameError::Signed => l.rx.signed_dropped += 1,
        }
    }

    pub(super) fn for_us(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.cfg.system_id)
            && (target_component == 0 || target_component == self.cfg.component_id)
    }

    pub(super) fn not_for_us(&mut self, link: LinkId) {
        if let Some(l) = self.links.get_mut(link) {
            l.rx.not_for_us += 1;
        }
    }

    pub(super) fn ignored(&mut self, link: LinkId) {
        if let Some(l) = self.links.get_mut(link) {
            l.rx.ignored += 1;
        }
    }

    pub(super) fn bad_enum(&mut self, link: LinkId) {
        if let Some(l) = self.links.get_mut(link) {
            l.rx.bad_enum += 1;
        }
    }

    /// Handle one received frame from `link`, already admitted (tests call this directly; it
    /// skips the signing check but not system-id enforcement).
    pub fn handle_frame(
        &mut self,
        now_us: u64,
        link: LinkId,
        f: &RxFrame,
        vehicle: &mut dyn VehicleApi,
    ) {
        if link >= self.links.len() {
            return;
        }
        self.links[link].rx.frames += 1;
        // Most handlers can change vehicle state; re-read the snapshot before telemetry.
        self.vehicle_touched = true;
        if f.sys_id == self.cfg.system_id && f.comp_id == self.cfg.component_id {
            // Our own traffic looped back (PX4 ignores only sys *and* comp equal, §1.3).
            self.not_for_us(link);
            return;
        }
        if self.write_refused(now_us, link, f) {
            return;
        }
        let src = (f.sys_id, f.comp_id);
        let r = Reader(&f.payload);
        match f.msg_id {
            0 => {
                // HEARTBEAT, by hand: a GCS may report a MAV_TYPE newer than the dialect.
                if r.u8(4) == 6 && self.heartbeat_counts(f.sys_id) {
                    vehicle.gcs_heartbeat(now_us);
                }
            }
            4 => self.handle_ping(link, f),
            11 => {
                // SET_MODE (QGC's PX4 plugin): custom_mode u32, target_system, base_mode.
                if r.u8(4) == 0 || r.u8(4) == self.cfg.system_id {
                    self.handle_set_mode_msg(now_us, link, src, r.u8(5), r.u32(0), vehicle);
                } else {
                    self.not_for_us(link);
                }
            }
            20 => {
                let (index, ts, tc) = (r.i16(0), r.u8(2), r.u8(3));
                if !self.for_us(ts, tc) {
                    return self.not_for_us(link);
                }
                let mut id = [0u8; 16];
                id.copy_from_slice(&f.payload[4..20]);
                self.params
                    .request_read(link, index, &param_name(&id), &mut self.out);
            }
            21 => {
                if !self.for_us(r.u8(0), r.u8(1)) {
                    return self.not_for_us(link);
                }
                self.params.request_list(now_us, link, &mut self.out);
            }
            23 => {
                // PARAM_SET by hand: pymavlink and others send param_type values the dialect
                // enum may not hold (0), and they must still get an answer.
                if !self.for_us(r.u8(4), r.u8(5)) {
                    return self.not_for_us(link);
                }
                let mut id = [0u8; 16];
                id.copy_from_slice(&f.payload[6..22]);
                let name = param_name(&id);
                self.params
                    .set(link, &name, r.f32(0), r.u8(22), vehicle, &mut self.out);
            }
            39 | 73 => {
                let msg = if f.msg_id == 73 {
                    MissionItem::decode_int(f)
                } else {
                    MissionItem::decode_float(f)
                };
                if !self.for_us(msg.target_system, msg.target_component) {
                    return self.not_for_us(link);
                }
                let origin = self.snap.origin;
                self.mission.item(
                    now_us,
                    src,
                    &msg,
                    f.msg_id == 73,
                    &origin,
                    vehicle,
                    &mut self.out,
                );
            }
            40 | 51 => {
                if !self.for_us(r.u8(2), r.u8(3)) {
                    return self.not_for_us(link);
                }
                self.mission.request_item(
                    link,
                    src,
                    r.u16(0),
                    r.u8(4),
                    f.msg_id == 51,
                    &mut self.out,
                );
            }
            41 => {
                if !self.for_us(r.u8(2), r.u8(3)) {
                    return self.not_for_us(link);
                }
                self.mission
                    .set_current(link, r.u16(0), vehicle, &mut self.out);
            }
            43 | 45 => {
                if !self.for_us(r.u8(0), r.u8(1)) {
                    return self.not_for_us(link);
                }
                if f.msg_id == 43 {
                    self.mission.request_list(link, src, r.u8(2), &mut self.out);
                } else {
                    self.mission
                        .clear_all(link, src, r.u8(2), vehicle, &mut self.out);
                }
            }
            44 => {
                if !self.for_us(r.u8(2), r.u8(3)) {
                    return self.not_for_us(link);
                }
                self.mission
                    .count(now_us, link, src, r.u16(0), r.u8(4), vehicle, &mut self.out);
            }
            47 => {
                if self.for_us(r.u8(0), r.u8(1)) {
                    self.mission.client_ack(src, r.u8(2));
                }
            }
            75 | 76 => self.handle_command_frame(now_us, link, f, vehicle),
            SETUP_SIGNING => self.handle_setup_signing(now_us, link, f),
            82 => match f.decode() {
                Ok(MavMessage::SET_ATTITUDE_TARGET(m)) => {
                    if !self.for_us(m.target_system, m.target_component) {
                        self.offboard.not_for_us += 1;
                        return;
                    }
                    let sp = setpoint::attitude_from_msg(&m, &self.cfg.limits)
                        .map(OffboardSetpoint::Attitude);
                    self.deliver(now_us, link, sp, vehicle);
                }
                _ => self.bad_enum(link),
            },
            84 => {
                let m = PositionTargetMsg::decode(f);
                if !self.for_us(m.target_system, m.target_component) {
                    self.offboard.not_for_us += 1;
                    return;
                }
                let sp = setpoint::trajectory_from_msg(&m, &self.snap.estimate, &self.cfg.limits)
                    .map(OffboardSetpoint::Trajectory);
                self.deliver(now_us, link, sp, vehicle);
            }
            110 => match f.decode() {
                Ok(MavMessage::FILE_TRANSFER_PROTOCOL(m)) => self.handle_ftp(link, src, &m),
                _ => self.bad_enum(link),
            },
            111 => match f.decode() {
                Ok(MavMessage::TIMESYNC(t)) if t.tc1 == 0 => {
                    // A request: answer with our clock [ns] and the echoed ts1 (MAVSDK timesync).
                    let reply = TIMESYNC_DATA {
                        tc1: (now_us as i64).saturating_mul(1000),
                        ts1: t.ts1,
                        target_system: f.sys_id,
                        target_component: f.comp_id,
                    };
                    self.out
                        .send(Dest::Link(link), &MavMessage::TIMESYNC(reply));
                }
                Ok(_) => self.ignored(link),
                Err(_) => self.bad_enum(link),
            },
            super::streams::id::AIRBALL_POSE_SETPOINT => match f.decode() {
                Ok(MavMessage::AIRBALL_POSE_SETPOINT(m)) => {
                    if !self.for_us(m.target_system, m.target_component) {
                        self.offboard.not_for_us += 1;
                        return;
                    }
                    let sp =
                        setpoint::pose_from_msg(&m, &self.cfg.limits).map(OffboardSetpoint::Pose);
                    self.deliver(now_us, link, sp, vehicle);
                }
                _ => self.bad_enum(link),
            },
            _ => match f.decode() {
                // REQUEST_DATA_STREAM (PX4 ignores it), GCS telemetry, RADIO_STATUS, ...
                Ok(_) => self.ignored(link),
                Err(_) => self.bad_enum(link),
            },
        }
    }

    fn deliver(
        &mut self,
        now_us: u64,
        link: LinkId,
        sp: Result<OffboardSetpoint, Refusal>,
        vehicle: &mut dyn VehicleApi,
    ) {
        match sp {
            Ok(sp) => {
                self.offboard.accepted += 1;
                vehicle.offboard_setpoint(now_us, sp);
            }
            Err(r) => {
                self.offboard.refused[r.index()] += 1;
                let last = &mut self.refusal_text_at[r.index()];
                if last.is_none_or(|t| now_us.saturating_sub(t) >= self.cfg.refusal_text_holdoff_us)
                {
                    *last = Some(now_us);
                    self.out
                        .status_text(Dest::Link(link), Severity::Warning, r.text());
                }
            }
        }
    }

    /// Finish a poll: operator texts, HEARTBEAT on any arming/mode/status change, due
    /// telemetry, parameter streams, mission retries and MISSION_ITEM_REACHED.
    pub fn finish(&mut self, now_us: u64, vehicle: &mut dyn VehicleApi) {
        // This poll's accepted changes go to the writer thread; acknowledgements of earlier
        // ones that are now on disk are queued (coalesced: one write for all changes made
        // while the previous write was in flight).
        self.poll_saves(vehicle);
        self.relay_plant_acks(now_us, vehicle);
        if self.vehicle_touched {
            self.snap = vehicle.snapshot();
            self.vehicle_touched = false;
        }
        while let Some(t) = vehicle.next_status_text() {
            self.out.status_text(Dest::All, t.severity, &t.text);
        }
        let hb_state = (self.snap.armed, self.snap.mode, self.snap.status);
        if self.last_hb.is_some_and(|s| s != hb_state) {
            // QGC's PX4 plugin and MAVSDK learn mode/arming only from the heartbeat (§2).
            self.out.send(Dest::All, &telemetry::heartbeat(&self.snap));
        }
        self.last_hb = Some(hb_state);
        if self.snap.mission.reached_count != self.last_reached {
            if let Some(seq) = self.snap.mission.reached_seq {
                self.out.send(
                    Dest::All,
                    &MavMessage::MISSION_ITEM_REACHED(
                        mavlink_ext::airball::MISSION_ITEM_REACHED_DATA { seq },
                    ),
                );
            }
            self.last_reached = self.snap.mission.reached_count;
        }
        let mission_current_now = self.mission.take_current_due();
        let ctx = TelemetryContext {
            snap: &self.snap,
            params: self.params.store(),
            system_id: self.cfg.system_id,
            mission_count: self.mission.items(MissionType::Mission).len() as u16,
            plan_ids: [MissionType::Mission, MissionType::Fence, MissionType::Rally]
                .map(|t| self.mission.plan_id(t)),
        };
        if mission_current_now
            && let Some(m) = telemetry::build(super::streams::id::MISSION_CURRENT, &ctx)
        {
            self.out.send(Dest::All, &m);
        }
        for (i, l) in self.links.iter_mut().enumerate() {
            l.streams.take_due(now_us, &mut self.due);
            for &id in &self.due {
                if let Some(m) = telemetry::build(id, &ctx) {
                    self.out.send(Dest::Link(i), &m);
                }
            }
        }
        if !self.version_sent {
            // PX4 sends AUTOPILOT_VERSION once, unsolicited, at start (§3).
            self.out
                .send(Dest::All, &telemetry::autopilot_version(self.cfg.system_id));
            self.version_sent = true;
        }
        self.params.tick(now_us, &mut self.out);
        self.mission.tick(now_us, &mut self.out);
        self.health_tick(now_us);
        self.signing_tick(now_us);
    }

    /// Change a stream's rate on `link` as SET_MESSAGE_INTERVAL would: `interval_us` −1 off,
    /// 0 default, positive = interval [µs]. For the vehicle loop, e.g. to thin telemetry when
    /// sim time runs much faster than wall time and sim-time rates would flood the clients.
    pub fn set_message_interval(
        &mut self,
        now_us: u64,
        link: LinkId,
        msg_id: u32,
        interval_us: f64,
    ) -> Result<(), IntervalError> {
        let l = self
            .links
            .get_mut(link)
            .ok_or(IntervalError::UnknownMessage)?;
        l.streams.set_interval(now_us, msg_id, interval_us)
    }

    /// One whole poll without sockets: `begin`, every `(link, frame)`, `finish` (tests).
    pub fn step(
        &mut self,
        now_us: u64,
        frames: &[(LinkId, RxFrame)],
        vehicle: &mut dyn VehicleApi,
    ) {
        self.begin(vehicle);
        for (link, f) in frames {
            self.handle_frame(now_us, *link, f, vehicle);
        }
        self.finish(now_us, vehicle);
    }
}
