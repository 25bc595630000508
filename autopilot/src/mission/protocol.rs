//! The MAVLink mission protocol, vehicle side (mavlink_compat.md §7; PX4
//! `src/modules/mavlink/mavlink_mission.cpp`; <https://mavlink.io/en/services/mission.html>).
//!
//! - Upload: MISSION_COUNT → MISSION_REQUEST_INT(0..n−1) → MISSION_ACK(ACCEPTED, opaque_id =
//!   plan CRC). A request without an answer is re-sent after 250 ms and the transfer abandoned
//!   after 5 s of silence (PX4's timings; QGC retries at 250 ms, MAVSDK at 0.5 s). A repeated
//!   MISSION_COUNT from the same partner restarts the transfer (its first request was lost); one
//!   from another client while busy is answered ERROR. Items out of order re-request the expected
//!   seq; an invalid item ends the transfer with the item's MISSION_ACK error. A client that
//!   speaks legacy MISSION_ITEM gets MISSION_REQUEST in kind.
//! - Download: MISSION_REQUEST_LIST → MISSION_COUNT; then every MISSION_REQUEST_INT (or legacy
//!   MISSION_REQUEST) is answered with MISSION_ITEM_INT (or MISSION_ITEM). Stateless, so
//!   re-requests and parallel downloads just work.
//! - MISSION_CLEAR_ALL, MISSION_SET_CURRENT; fence (type 1) and rally (type 2) plans are stored
//!   separately and served back, so MISSION_FENCE/RALLY can be advertised.
//!   All timing is vehicle (sim) time.
//! - With a mission file, MISSION_ACK means durable: an accepted plan goes to the vehicle at once
//!   (deterministic in sim time) and to the save writer thread; its MISSION_ACK is queued in
//!   the first poll after the write is on disk. A write that fails restores the plans on disk
//!   (and gives the vehicle its previous mission back), answers every upload waiting for it
//!   with MAV_MISSION_ERROR and says why in a STATUSTEXT naming the file and the OS error.

use mavlink_ext::airball::{
    MISSION_COUNT_DATA, MISSION_REQUEST_INT_DATA, MavMessage, MavMissionType,
};

use super::item::{ItemMsg, MissionItem, MissionType, plan_crc};
use super::persist::{MissionFile, Plans, TYPES};
use crate::link::geo::GeoPoint;
use crate::link::outbox::{Dest, LinkId, Outbox};
use crate::link::vehicle::{Severity, VehicleApi};
use crate::link::wire::Writer;

mod durable;

/// MAV_MISSION_RESULT values used here.
pub mod result {
    /// ACCEPTED.
    pub const ACCEPTED: u8 = 0;
    /// ERROR.
    pub const ERROR: u8 = 1;
    /// UNSUPPORTED.
    pub const UNSUPPORTED: u8 = 3;
    /// NO_SPACE.
    pub const NO_SPACE: u8 = 4;
    /// INVALID_SEQUENCE.
    pub const INVALID_SEQUENCE: u8 = 13;
    /// DENIED.
    pub const DENIED: u8 = 14;
    /// OPERATION_CANCELLED.
    pub const OPERATION_CANCELLED: u8 = 15;
}

/// Mission protocol settings (Copy; vehicle time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionConfig {
    /// Re-send an unanswered item request after this long [µs] (PX4: 250 ms).
    pub retry_us: u64,
    /// Abandon a transfer after this much silence [µs] (PX4: 5 s).
    pub timeout_us: u64,
    /// Most items per plan (larger counts get NO_SPACE).
    pub capacity: u16,
    /// Items farther than this from the origin are refused [m].
    pub max_range_m: f64,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            retry_us: 250_000,
            timeout_us: 5_000_000,
            capacity: 1000,
            max_range_m: 1e4,
        }
    }
}

/// Mission protocol counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MissionStats {
    /// Uploads completed and accepted.
    pub uploads_accepted: u64,
    /// Uploads ended by an error, a refusal or a timeout.
    pub uploads_failed: u64,
    /// Item requests re-sent after the retry timeout.
    pub request_retries: u64,
    /// Transfers abandoned after the silence timeout.
    pub timeouts: u64,
    /// Items served to downloads.
    pub items_served: u64,
    /// Messages that fit no transfer (wrong partner, no upload, unknown type).
    pub stray: u64,
}

#[derive(Debug, Clone)]
struct Upload {
    link: LinkId,
    partner: (u8, u8),
    mission_type: MissionType,
    count: u16,
    items: Vec<MissionItem>,
    use_int: bool,
    last_request_us: u64,
    last_activity_us: u64,
}

/// Mission protocol state: the stored plans and the upload in progress.
#[derive(Debug)]
pub struct MissionProtocol {
    cfg: MissionConfig,
    plans: [Vec<MissionItem>; 3],
    ids: [u32; 3],
    upload: Option<Upload>,
    current_due: bool,
    stats: MissionStats,
    /// Where accepted plans are stored across restarts.
    file: MissionFile,
    /// A plan changed since the last acknowledgement was queued or registered.
    changed: bool,
    /// What the file holds.
    durable: Plans,
    /// The snapshot the write in flight is writing.
    in_flight: Option<Plans>,
    /// MISSION_ACKs waiting for a write.
    pending: Vec<durable::PendingAck>,
}

fn mav_type(t: MissionType) -> MavMissionType {
    match t {
        MissionType::Mission => MavMissionType::MAV_MISSION_TYPE_MISSION,
        MissionType::Fence => MavMissionType::MAV_MISSION_TYPE_FENCE,
        MissionType::Rally => MavMissionType::MAV_MISSION_TYPE_RALLY,
    }
}

/// Queue a MISSION_ACK (hand-encoded so an unknown mission_type can be echoed).
fn ack(out: &mut Outbox, link: LinkId, to: (u8, u8), code: u8, mission_type: u8, opaque_id: u32) {
    let mut w = Writer::default();
    w.u8(to.0).u8(to.1).u8(code).u8(mission_type).u32(opaque_id);
    out.send_raw(Dest::Link(link), 47, &w.0);
}

impl MissionProtocol {
    /// Empty plans.
    pub fn new(cfg: MissionConfig) -> Self {
        Self {
            cfg,
            plans: Default::default(),
            ids: [0; 3],
            upload: None,
            current_due: false,
            stats: MissionStats::default(),
            file: MissionFile::disabled(),
            changed: false,
            durable: Default::default(),
            in_flight: None,
            pending: Vec::new(),
        }
    }

    /// Store plans in `file` from now on, and take `plans` (read from it at start) as if they
    /// had just been uploaded: the vehicle gets the mission. A plan the vehicle refuses stays
    /// empty.
    pub fn restore(
        &mut self,
        file: MissionFile,
        plans: Option<Plans>,
        vehicle: &mut dyn VehicleApi,
    ) {
        self.file = file;
        for (t, items) in TYPES.into_iter().zip(plans.into_iter().flatten()) {
            if !items.is_empty() {
                self.commit(t, items, vehicle);
            }
        }
        // What was read is what is on disk.
        self.durable = self.plans.clone();
        self.changed = false;
        self.current_due = false;
    }

    /// The mission file (path, counters).
    pub fn file(&self) -> &MissionFile {
        &self.file
    }

    /// The stored plan of a type.
    pub fn items(&self, t: MissionType) -> &[MissionItem] {
        &self.plans[t.index()]
    }

    /// The plan's CRC (MISSION_CURRENT ids, opaque_id).
    pub fn plan_id(&self, t: MissionType) -> u32 {
        self.ids[t.index()]
    }

    /// Counters.
    pub fn stats(&self) -> MissionStats {
        self.stats
    }

    /// Is an upload in progress?
    pub fn uploading(&self) -> bool {
        self.upload.is_some()
    }

    /// True once after the plan or the current item changed: MISSION_CURRENT should go out now.
    pub fn take_current_due(&mut self) -> bool {
        std::mem::take(&mut self.current_due)
    }

    /// Request the next item, in kind: the legacy MISSION_REQUEST (deprecated in the spec) only
    /// for a client that sent legacy MISSION_ITEMs.
    #[allow(deprecated)]
    fn request(&mut self, now_us: u64, out: &mut Outbox) {
        use mavlink_ext::airball::MISSION_REQUEST_DATA;
        let Some(u) = self.upload.as_mut() else {
            return;
        };
        let seq = u.items.len() as u16;
        let (ts, tc) = u.partner;
        let msg = if u.use_int {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: ts,
                target_component: tc,
                mission_type: mav_type(u.mission_type),
            })
        } else {
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: ts,
                target_component: tc,
                mission_type: mav_type(u.mission_type),
            })
        };
        out.send(Dest::Link(u.link), &msg);
        u.last_request_us = now_us;
    }

    /// MISSION_COUNT from `src`: start (or restart) an upload.
    #[allow(clippy::too_many_arguments)]
    pub fn count(
        &mut self,
        now_us: u64,
        link: LinkId,
        src: (u8, u8),
        count: u16,
        type_raw: u8,
        vehicle: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) {
        let Some(t) = MissionType::from_wire(type_raw) else {
            self.stats.stray += 1;
            ack(out, link, src, result::UNSUPPORTED, type_raw, 0);
            return;
        };
        if let Some(u) = &self.upload
            && u.partner != src
        {
            // Someone else is uploading: refuse this one, keep theirs.
            ack(out, link, src, result::ERROR, type_raw, 0);
            return;
        }
        self.upload = None;
        if count == 0 {
            let code = self.commit(t, Vec::new(), vehicle);
            self.answer(link, src, code, type_raw, out);
            return;
        }
        if count > self.cfg.capacity {
            self.stats.uploads_failed += 1;
            ack(out, link, src, result::NO_SPACE, type_raw, 0);
            return;
        }
        self.upload = Some(Upload {
            link,
            partner: src,
            mission_type: t,
            count,
            items: Vec::with_capacity(usize::from(count)),
            use_int: true,
            last_request_us: now_us,
            last_activity_us: now_us,
        });
        self.request(now_us, out);
    }

    /// Replace the plan of type `t`; the vehicle may refuse a new mission.
    fn commit(
        &mut self,
        t: MissionType,
        items: Vec<MissionItem>,
        vehicle: &mut dyn VehicleApi,
    ) -> u8 {
        if t == MissionType::Mission && !vehicle.mission_updated(&items) {
            self.stats.uploads_failed += 1;
            return result::DENIED;
        }
        self.ids[t.index()] = plan_crc(&items);
        self.plans[t.index()] = items;
        self.current_due = true;
        self.changed = true;
        result::ACCEPTED
    }

    /// MISSION_ITEM_INT (`int`) or legacy MISSION_ITEM from `src`.
    #[allow(clippy::too_many_arguments)]
    pub fn item(
        &mut self,
        now_us: u64,
        src: (u8, u8),
        msg: &ItemMsg,
        int: bool,
        origin: &GeoPoint,
        vehicle: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) {
        let Some(u) = self.upload.as_mut() else {
            self.stats.stray += 1;
            return;
        };
        if u.partner != src || msg.mission_type_raw != u.mission_type.wire() {
            self.stats.stray += 1;
            return;
        }
        u.last_activity_us = now_us;
        u.use_int = int;
        let expected = u.items.len() as u16;
        if msg.item.seq < expected {
            // A duplicate answer to a re-sent request; the next request is already out.
            return;
        }
        if msg.item.seq > expected {
            self.request(now_us, out);
            return;
        }
        let (link, t, count) = (u.link, u.mission_type, u.count);
        if let Err(e) = msg.item.validate(origin, self.cfg.max_range_m) {
            self.upload = None;
            self.stats.uploads_failed += 1;
            out.status_text(
                Dest::Link(link),
                Severity::Warning,
                &format!("Mission item {} refused ({e:?})", msg.item.seq),
            );
            ack(out, link, src, e.result_code(), t.wire(), 0);
            return;
        }
        u.items.push(MissionItem {
            mission_type: t,
            ..msg.item
        });
        if u.items.len() < usize::from(count) {
            self.request(now_us, out);
            return;
        }
        let items = self.upload.take().map(|u| u.items).unwrap_or_default();
        let code = self.commit(t, items, vehicle);
        self.answer(link, src, code, t.wire(), out);
    }

    /// MISSION_REQUEST_LIST: announce the stored plan.
    pub fn request_list(&mut self, link: LinkId, src: (u8, u8), type_raw: u8, out: &mut Outbox) {
        let Some(t) = MissionType::from_wire(type_raw) else {
            self.stats.stray += 1;
            ack(out, link, src, result::UNSUPPORTED, type_raw, 0);
            return;
        };
        let msg = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: self.plans[t.index()].len() as u16,
            target_system: src.0,
            target_component: src.1,
            mission_type: mav_type(t),
            opaque_id: self.ids[t.index()],
        });
        out.send(Dest::Link(link), &msg);
    }

    /// MISSION_REQUEST_INT (`int`) or legacy MISSION_REQUEST: serve one stored item.
    pub fn request_item(
        &mut self,
        link: LinkId,
        src: (u8, u8),
        seq: u16,
        type_raw: u8,
        int: bool,
        out: &mut Outbox,
    ) {
        let Some(t) = MissionType::from_wire(type_raw) else {
            self.stats.stray += 1;
            ack(out, link, src, result::UNSUPPORTED, type_raw, 0);
            return;
        };
        match self.plans[t.index()].get(usize::from(seq)) {
            Some(it) => {
                self.stats.items_served += 1;
                if int {
                    out.send_raw(Dest::Link(link), 73, &it.encode_int(src.0, src.1));
                } else {
                    out.send_raw(Dest::Link(link), 39, &it.encode_float(src.0, src.1));
                }
            }
            None => ack(out, link, src, result::INVALID_SEQUENCE, type_raw, 0),
        }
    }

    /// MISSION_ACK from a client: during an upload from that client it cancels the upload.
    pub fn client_ack(&mut self, src: (u8, u8), code: u8) {
        if self.upload.as_ref().is_some_and(|u| u.partner == src) && code != result::ACCEPTED {
            self.upload = None;
            self.stats.uploads_failed += 1;
        }
    }

    /// MISSION_CLEAR_ALL (type 255 clears every plan).
    pub fn clear_all(
        &mut self,
        link: LinkId,
        src: (u8, u8),
        type_raw: u8,
        vehicle: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) {
        let types: &[MissionType] = match type_raw {
            255 => &[MissionType::Mission, MissionType::Fence, MissionType::Rally],
            0 => &[MissionType::Mission],
            1 => &[MissionType::Fence],
            2 => &[MissionType::Rally],
            _ => {
                ack(out, link, src, result::UNSUPPORTED, type_raw, 0);
                return;
            }
        };
        if self
            .upload
            .as_ref()
            .is_some_and(|u| types.contains(&u.mission_type))
        {
            self.upload = None;
        }
        let mut code = result::ACCEPTED;
        for &t in types {
            if self.commit(t, Vec::new(), vehicle) != result::ACCEPTED {
                code = result::DENIED;
            }
        }
        self.answer(link, src, code, type_raw, out);
    }

    /// MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: true when the vehicle switched.
    pub fn set_current(
        &mut self,
        link: LinkId,
        seq: u16,
        vehicle: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) -> bool {
        let ok = usize::from(seq) < self.plans[0].len() && vehicle.mission_set_current(seq);
        if !ok {
            out.status_text(
                Dest::Link(link),
                Severity::Warning,
                &format!("Mission set current {seq} refused"),
            );
        }
        // Either way the client learns the current item from MISSION_CURRENT (spec).
        self.current_due = true;
        ok
    }

    /// Re-send unanswered requests and abandon silent uploads.
    pub fn tick(&mut self, now_us: u64, out: &mut Outbox) {
        let Some(u) = &self.upload else { return };
        if now_us.saturating_sub(u.last_activity_us) >= self.cfg.timeout_us {
            let (link, partner, t) = (u.link, u.partner, u.mission_type);
            self.upload = None;
            self.stats.timeouts += 1;
            self.stats.uploads_failed += 1;
            out.status_text(
                Dest::Link(link),
                Severity::Warning,
                "Mission upload: operation timeout",
            );
            ack(out, link, partner, result::OPERATION_CANCELLED, t.wire(), 0);
        } else if now_us.saturating_sub(u.last_request_us) >= self.cfg.retry_us {
            self.stats.request_retries += 1;
            self.request(now_us, out);
        }
    }
}
