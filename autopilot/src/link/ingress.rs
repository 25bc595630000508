//! The ingress path of every link, [`GcsCore::receive_datagram`] (parse, admit, dispatch), and
//! what admits a frame between parsing and dispatch: the MAVLink 2 signing policy,
//! SETUP_SIGNING, system-id enforcement, the per-datagram frame cap, and the receive counters.
//!
//! Signing policy (mavlink_compat.md §13; PX4 `mavlink_sign_control.cpp`, ArduPilot
//! `GCS_Signing.cpp`, pymavlink `allow_unsigned_callback`):
//! - without a key, unsigned frames are accepted and signed ones dropped as unverifiable
//!   ([`super::FrameError::Signed`], counted in `signed_dropped` as before signing existed);
//! - with a key, a signed frame is accepted only if its signature verifies and its timestamp is
//!   fresh; an unsigned (or MAVLink 1) frame is judged by `MAV_SIGN_CFG`: 0 accepts it, 1 only on
//!   the trusted setup link ([`SetupLink`], the SITL stand-in for PX4's USB), 2 never;
//!   RADIO_STATUS is always accepted unsigned (PX4 and ArduPilot: radios cannot sign). Stricter
//!   than pymavlink and the C library, which hand a badly signed frame to the unsigned policy
//!   (so MAV_SIGN_CFG 0 would obey a frame signed with a wrong key): a signature that fails is
//!   evidence of a wrong key, tampering or a replay, never a reason to obey.
//! - A refused frame is dropped without an answer (no COMMAND_ACK), counted by reason in
//!   [`RxStats`] and reported by a rate-limited STATUSTEXT; its sender does not become a peer
//!   of the link.
//! - SETUP_SIGNING is obeyed only from the trusted setup link; an all-zero key turns signing off
//!   (whatever the timestamp: a key everybody knows authenticates nothing). Key and timestamp
//!   are saved at once, then at least once a minute of wall time and at shutdown.
//!
//! System-id enforcement (ArduPilot `SYSID_ENFORCE`/`SYSID_MYGCS`): when `SYSID_ENFORCE` is 1,
//! writes — commands except the read-only requests, SET_MODE, setpoints, PARAM_SET, mission
//! uploads/clears/set-current, SETUP_SIGNING — from any system but `SYSID_MYGCS` or the vehicle's
//! own system id (its companion components, as ArduPilot) are dropped and counted. Reads
//! (parameter and mission download, REQUEST_MESSAGE, PING, TIMESYNC) still work, so a second
//! ground station can watch; ArduPilot drops every message from a foreign system instead. Only
//! heartbeats of the allowed systems keep the datalink-loss failsafe from triggering (ArduPilot
//! counts only SYSID_MYGCS heartbeats), so a bystander cannot mask the loss of the real GCS.
//! Enforcement applies to both links alike: whoever commands (QGC 255, MAVProxy 255, MAVSDK 245)
//! must be the one system set in `SYSID_MYGCS`.

use std::time::Duration;

use super::core::GcsCore;
use super::outbox::{Dest, LinkId};
use super::signing::{KEY_LEN, KeyChange, Signing, Verdict};
use super::signing_store::{SigningFileError, SigningStore, StoredSigning};
use super::streams::LinkKind;
use super::vehicle::{Severity, VehicleApi};
use super::wire::{FrameError, ParsedFrame, Reader, RxFrame, parse_frames};
use crate::params::ParamStore;

/// Receive-side counters of one link. Each parse result of a datagram lands in exactly one of
/// `frames`, `bad_crc`, `malformed`, `unknown_msg`, `signed_dropped`; the other frame counters
/// are subsets of `frames`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RxStats {
    /// Datagrams received.
    pub datagrams: u64,
    /// Frames that passed the CRC check (admitted, refused or shed).
    pub frames: u64,
    /// Frames with a bad checksum.
    pub bad_crc: u64,
    /// Bytes that were not a frame (garbage, truncated, unknown incompatibility flags).
    pub malformed: u64,
    /// Frames with a message id the dialect does not know.
    pub unknown_msg: u64,
    /// Known message ids the dialect could not decode (an enum value it lacks).
    pub bad_enum: u64,
    /// Signed frames received while no key is set: unverifiable, dropped (a framing-level
    /// error, not counted in `frames`).
    pub signed_dropped: u64,
    /// Messages addressed to another system/component, or our own echo.
    pub not_for_us: u64,
    /// Well-formed messages this vehicle does not act on.
    pub ignored: u64,
    /// Frames beyond [`super::CoreConfig::max_frames_per_datagram`] in one datagram, dropped.
    pub shed: u64,
    /// Polls that stopped reading at the ingress budget with datagrams still waiting (left to
    /// the socket buffer; the kernel drops what does not fit).
    pub deferred_polls: u64,
    /// Frames whose signature verified.
    pub signed_ok: u64,
    /// Unsigned frames accepted while a key is set (policy allowed them).
    pub unsigned_accepted: u64,
    /// Refused: no signature where one is required (unsigned or MAVLink 1).
    pub refused_unsigned: u64,
    /// Refused: the signature does not verify.
    pub refused_bad_signature: u64,
    /// Refused: timestamp not after the stream's last one (replay).
    pub refused_replay: u64,
    /// Refused: a new stream more than a minute behind the local timestamp.
    pub refused_stale: u64,
    /// Refused: a new stream and no free stream slot.
    pub refused_no_stream: u64,
    /// Writes refused by SYSID_ENFORCE.
    pub refused_foreign_system: u64,
    /// SETUP_SIGNING refused because it did not come on the trusted setup link.
    pub setup_refused: u64,
}

impl RxStats {
    /// All frames refused by the signing policy.
    pub fn signing_refused(&self) -> u64 {
        self.refused_unsigned
            + self.refused_bad_signature
            + self.refused_replay
            + self.refused_stale
            + self.refused_no_stream
    }
}

/// The trusted link: the only one that may carry SETUP_SIGNING and, under `MAV_SIGN_CFG` 1,
/// unsigned frames (PX4's USB, ArduPilot's channel 0; a serial console on the real vehicle).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetupLink {
    /// No link: signing can be provisioned only by the key file.
    None,
    /// The GCS link.
    Gcs,
    /// The API/offboard link (the companion's wire on a real vehicle).
    Api,
    /// Every link (only for a vehicle whose every link is trusted).
    Any,
}

impl SetupLink {
    /// From the command line: `gcs`, `api`, `any`, `none`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "none" => Some(Self::None),
            "gcs" => Some(Self::Gcs),
            "api" => Some(Self::Api),
            "any" => Some(Self::Any),
            _ => None,
        }
    }

    /// Is a link of `kind` trusted?
    pub fn includes(self, kind: LinkKind) -> bool {
        match self {
            Self::None => false,
            Self::Any => true,
            Self::Gcs => kind == LinkKind::Gcs,
            Self::Api => kind == LinkKind::Onboard,
        }
    }
}

/// Why a frame or a write was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Refused {
    Unsigned,
    BadSignature,
    Replay,
    Stale,
    NoStreamSlot,
    ForeignSystem,
    SetupUntrusted,
}

impl Refused {
    const COUNT: usize = 7;

    fn index(self) -> usize {
        self as usize
    }

    fn text(self) -> &'static str {
        match self {
            Self::Unsigned => "unsigned message refused (signing required)",
            Self::BadSignature => "badly signed message refused",
            Self::Replay => "replayed signed message refused",
            Self::Stale => "signed message with a stale timestamp refused",
            Self::NoStreamSlot => "signed message refused: too many signing streams",
            Self::ForeignSystem => "command refused: SYSID_ENFORCE, sender is not SYSID_MYGCS",
            Self::SetupUntrusted => "SETUP_SIGNING refused: not the trusted setup link",
        }
    }
}

/// Commands that only read (answered for any sender under SYSID_ENFORCE): GET_HOME_POSITION,
/// GET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_PROTOCOL_VERSION,
/// REQUEST_AUTOPILOT_CAPABILITIES. SET_MESSAGE_INTERVAL is a write: it changes the link's rates.
const READ_ONLY_COMMANDS: [u16; 5] = [410, 510, 512, 519, 520];

/// Does `f` change vehicle state (a write under SYSID_ENFORCE)?
fn is_write(f: &RxFrame) -> bool {
    match f.msg_id {
        // COMMAND_INT / COMMAND_LONG: the command id is at byte 28 in both.
        75 | 76 => !READ_ONLY_COMMANDS.contains(&Reader(&f.payload).u16(28)),
        // SET_MODE, PARAM_SET, MISSION_ITEM, MISSION_SET_CURRENT, MISSION_COUNT,
        // MISSION_CLEAR_ALL, SET_GPS_GLOBAL_ORIGIN, MANUAL_CONTROL, RC_CHANNELS_OVERRIDE,
        // MISSION_ITEM_INT, SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT,
        // SET_HOME_POSITION, SETUP_SIGNING, AIRBALL_POSE_SETPOINT.
        11 | 23 | 39 | 41 | 44 | 45 | 48 | 69 | 70 | 73 | 82 | 84 | 86 | 243 | 256 => true,
        super::streams::id::AIRBALL_POSE_SETPOINT => true,
        _ => false,
    }
}

/// How often the signing timestamp is saved while a key is set [µs of wall time].
const SAVE_INTERVAL_US: u64 = 60_000_000;
/// RADIO_STATUS: always accepted unsigned (PX4, ArduPilot).
const RADIO_STATUS: u32 = 109;
/// SETUP_SIGNING.
pub(super) const SETUP_SIGNING: u32 = 256;

/// Admission state of the core: signing, its store, policy parameter indices, text holdoffs.
#[derive(Debug)]
pub(super) struct Guard {
    signing: Signing,
    store: SigningStore,
    /// Clock of the last save [µs; wall clock, or vehicle time without one].
    saved_at_us: Option<u64>,
    /// Wall clock of the current poll [µs since 1970], from the vehicle snapshot.
    wall_us: Option<u64>,
    sign_cfg: Option<usize>,
    enforce: Option<usize>,
    my_gcs: Option<usize>,
    text_at: [Option<u64>; Refused::COUNT],
}

impl Guard {
    pub(super) fn new(params: &ParamStore) -> Self {
        Self {
            signing: Signing::disabled(),
            store: SigningStore::disabled(),
            saved_at_us: None,
            wall_us: None,
            // Indices, not names: the lookup runs for every frame, and a name search is linear.
            sign_cfg: params.index_of("MAV_SIGN_CFG"),
            enforce: params.index_of("SYSID_ENFORCE"),
            my_gcs: params.index_of("SYSID_MYGCS"),
            text_at: [None; Refused::COUNT],
        }
    }

    /// The poll's wall clock [µs since 1970]: the local signing timestamp follows it.
    pub(super) fn observe_clock(&mut self, unix_us: Option<u64>) {
        self.wall_us = unix_us;
        if let Some(t) = unix_us {
            self.signing.observe_clock(t);
        }
    }

    pub(super) fn signing_mut(&mut self) -> &mut Signing {
        &mut self.signing
    }

    /// A key is set.
    pub(super) fn is_active(&self) -> bool {
        self.signing.is_active()
    }
}

fn int_param(params: &ParamStore, index: Option<usize>) -> Option<i32> {
    match params.value(index?)? {
        crate::params::ParamValue::Int32(v) => Some(v),
        crate::params::ParamValue::Float(v) => Some(v as i32),
    }
}

impl GcsCore {
    /// Handle one received datagram from `link`: every frame in it is parsed, checked (CRC,
    /// signing policy) and dispatched; errors and refusals are counted. Returns whether any frame
    /// was admitted (which is what makes a UDP sender a known peer, so a refused sender gets no
    /// telemetry). This is the whole ingress path of a link: the socket layer only moves bytes,
    /// and the fuzz targets drive this function.
    pub fn receive_datagram(
        &mut self,
        now_us: u64,
        link: LinkId,
        dgram: &[u8],
        vehicle: &mut dyn VehicleApi,
    ) -> bool {
        let Some(l) = self.links.get_mut(link) else {
            return false;
        };
        l.rx.datagrams += 1;
        let mut any = false;
        let mut dispatched = 0usize;
        parse_frames(dgram, |r| match r {
            // Without a key a signature cannot be checked: dropped as before signing existed.
            Ok(p) if p.trailer.is_some() && !self.guard.is_active() => {
                self.frame_error(link, FrameError::Signed);
            }
            Ok(p) => {
                if dispatched >= self.cfg.max_frames_per_datagram {
                    self.links[link].rx.frames += 1;
                    self.links[link].rx.shed += 1;
                    return;
                }
                dispatched += 1;
                if self.admit(now_us, link, &p) {
                    any = true;
                    self.handle_frame(now_us, link, &p.frame, vehicle);
                }
            }
            Err(e) => self.frame_error(link, e),
        });
        any
    }

    /// The socket layer stopped reading `link` at its budget with datagrams still waiting.
    pub fn note_deferred(&mut self, link: LinkId) {
        if let Some(l) = self.links.get_mut(link) {
            l.rx.deferred_polls += 1;
        }
    }

    /// Start from stored signing state, saving through `store` from now on. Call before the
    /// first poll; the wall clock of the first poll then lifts the timestamp if it is ahead.
    pub fn install_signing(&mut self, store: SigningStore, stored: StoredSigning) {
        self.guard.signing = Signing::with_key(stored.key, stored.timestamp);
        self.guard.store = store;
        self.guard.saved_at_us = None;
    }

    /// The signing state (key presence, local timestamp).
    pub fn signing(&self) -> &Signing {
        &self.guard.signing
    }

    /// The signing file (path, counters).
    pub fn signing_store(&self) -> &SigningStore {
        &self.guard.store
    }

    /// Save the signing key and timestamp now (at shutdown). A vehicle that never had a key
    /// writes no file.
    pub fn save_signing(&mut self) -> Result<(), SigningFileError> {
        let g = &mut self.guard;
        if g.signing.key().is_none() && !g.store.path().is_some_and(|p| p.exists()) {
            return Ok(());
        }
        g.store.save(g.signing.key(), g.signing.timestamp())
    }

    /// Once a minute of wall time while a key is set, save the timestamp, so that after a
    /// restart it starts no earlier than a minute before where it was.
    pub(super) fn signing_tick(&mut self, now_us: u64) {
        if !self.guard.signing.is_active() || self.guard.store.path().is_none() {
            return;
        }
        let clock = self.guard.wall_us.unwrap_or(now_us);
        if self
            .guard
            .saved_at_us
            .is_some_and(|t| clock.saturating_sub(t) < SAVE_INTERVAL_US)
        {
            return;
        }
        self.guard.saved_at_us = Some(clock);
        if let Err(e) = self.save_signing() {
            self.out
                .status_text(Dest::All, Severity::Error, &e.to_string());
        }
    }

    fn param_i32(&self, index: Option<usize>) -> Option<i32> {
        int_param(self.params.store(), index)
    }

    /// The signing policy for one parsed frame: true = dispatch it. Counts refusals.
    pub(super) fn admit(&mut self, now_us: u64, link: LinkId, p: &ParsedFrame<'_>) -> bool {
        if !self.guard.signing.is_active() {
            return true;
        }
        let f = &p.frame;
        let verdict = p.trailer.as_ref().map(|t| {
            self.guard
                .signing
                .verify(f.sys_id, f.comp_id, p.signed_bytes, t)
        });
        let rx = &mut self.links[link].rx;
        if verdict == Some(Verdict::Valid) {
            rx.signed_ok += 1;
            return true;
        }
        let kind = self.links[link].kind;
        let unsigned_ok = verdict.is_none()
            && (f.msg_id == RADIO_STATUS
                || match self.param_i32(self.guard.sign_cfg).unwrap_or(1) {
                    0 => true,
                    1 => self.cfg.signing_setup_link.includes(kind),
                    _ => false,
                });
        let rx = &mut self.links[link].rx;
        if unsigned_ok {
            rx.unsigned_accepted += 1;
            return true;
        }
        // A refused frame still passed its CRC: it counts in `frames` like a dispatched one.
        rx.frames += 1;
        let why = match verdict {
            None | Some(Verdict::Valid) => {
                rx.refused_unsigned += 1;
                Refused::Unsigned
            }
            Some(Verdict::BadSignature) => {
                rx.refused_bad_signature += 1;
                Refused::BadSignature
            }
            Some(Verdict::Replay) => {
                rx.refused_replay += 1;
                Refused::Replay
            }
            Some(Verdict::StaleNewStream) => {
                rx.refused_stale += 1;
                Refused::Stale
            }
            Some(Verdict::NoStreamSlot) => {
                rx.refused_no_stream += 1;
                Refused::NoStreamSlot
            }
        };
        self.refusal_text(now_us, link, why);
        false
    }

    /// SYSID_ENFORCE is on and `sys_id` may not write.
    fn foreign(&self, sys_id: u8) -> bool {
        self.param_i32(self.guard.enforce) == Some(1)
            && sys_id != self.cfg.system_id
            && Some(i32::from(sys_id)) != self.param_i32(self.guard.my_gcs)
    }

    /// SYSID_ENFORCE: refuse (count, drop) a write from a foreign system. True = refused.
    pub(super) fn write_refused(&mut self, now_us: u64, link: LinkId, f: &RxFrame) -> bool {
        if !is_write(f) || !self.foreign(f.sys_id) {
            return false;
        }
        self.links[link].rx.refused_foreign_system += 1;
        self.refusal_text(now_us, link, Refused::ForeignSystem);
        true
    }

    /// Does a GCS heartbeat from `sys_id` count for the datalink-loss failsafe?
    pub(super) fn heartbeat_counts(&self, sys_id: u8) -> bool {
        !self.foreign(sys_id)
    }

    /// SETUP_SIGNING (256): target_system at 8, target_component at 9, key at 10..42,
    /// initial_timestamp at 0..8 (wire order). Obeyed only from the trusted setup link.
    pub(super) fn handle_setup_signing(&mut self, now_us: u64, link: LinkId, f: &RxFrame) {
        let r = Reader(&f.payload);
        if !self.for_us(r.u8(8), r.u8(9)) {
            return self.not_for_us(link);
        }
        if !self.cfg.signing_setup_link.includes(self.links[link].kind) {
            self.links[link].rx.setup_refused += 1;
            self.refusal_text(now_us, link, Refused::SetupUntrusted);
            return;
        }
        let mut key = [0u8; KEY_LEN];
        key.copy_from_slice(&f.payload[10..10 + KEY_LEN]);
        let mut ts = [0u8; 8];
        ts.copy_from_slice(&f.payload[..8]);
        let change = self.guard.signing.set_key(key, u64::from_le_bytes(ts));
        self.guard.saved_at_us = self.guard.wall_us.or(Some(now_us));
        let text = match change {
            KeyChange::Set => "Signing: key set, MAVLink 2 signing active",
            KeyChange::Disabled => "Signing: disabled",
        };
        self.out.status_text(Dest::All, Severity::Notice, text);
        if let Err(e) = self.save_signing() {
            self.out
                .status_text(Dest::All, Severity::Error, &e.to_string());
        }
    }

    /// One STATUSTEXT per refusal reason per holdoff, to the link it came from.
    fn refusal_text(&mut self, now_us: u64, link: LinkId, why: Refused) {
        let last = &mut self.guard.text_at[why.index()];
        if last.is_none_or(|t| now_us.saturating_sub(t) >= self.cfg.refusal_text_holdoff_us) {
            *last = Some(now_us);
            self.out
                .status_text(Dest::Link(link), Severity::Warning, why.text());
        }
    }
}

/// Ingress budget of one link per poll, enforced by the socket layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxBudget {
    /// Most datagrams read per link per poll (256: 64,000/s per link at 250 Hz, far above any
    /// client, while a flood beyond it waits in the socket buffer).
    pub max_datagrams: usize,
    /// Most wall time spent reading one link per poll (1 ms of the 4 ms control period, so two
    /// flooded links leave half the period to the control tick and the plant exchange).
    pub max_time: Duration,
}

impl Default for RxBudget {
    fn default() -> Self {
        Self {
            max_datagrams: 256,
            max_time: Duration::from_millis(1),
        }
    }
}
