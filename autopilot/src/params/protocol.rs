//! The MAVLink parameter protocol, PX4 flavour (mavlink_compat.md §6; PX4
//! `src/modules/mavlink/mavlink_parameters.cpp`).
//!
//! - PARAM_REQUEST_LIST streams every parameter with a dense, stable `param_index` and constant
//!   `param_count`, paced in bursts (PX4 sends up to 20 per loop on UDP) so a client's receive
//!   buffer is not flooded; a new request on the same link restarts that link's stream.
//! - PARAM_REQUEST_READ by index (≥ 0) or by name (index −1); the reply carries the real index.
//!   Unknown names get no reply (as PX4), counted.
//! - PARAM_SET is always answered with PARAM_VALUE (QGC and MAVProxy wait for it): the new value
//!   broadcast on every link when accepted, the unchanged old value to the requester when the
//!   value is out of range or of the wrong type (PX4 stays silent there, which hangs scripts).
//! - Integers are encoded bytewise. `_HASH_CHECK` is not sent: QGC then does a full load.

use mavlink_ext::airball::{MavMessage, MavParamType, PARAM_VALUE_DATA};

use super::encode::{decode_set, encode_bytewise, wire_type};
use super::persist::ParamPersistence;
use super::store::ParamStore;
use crate::link::outbox::{Dest, LinkId, Outbox};
use crate::link::vehicle::{Severity, VehicleApi};

/// Pacing of PARAM_REQUEST_LIST streams (Copy; sim time).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamStreamConfig {
    /// Parameters per burst (10).
    pub burst: usize,
    /// Time between bursts [µs] (5 ms: ~2000 params/s, the whole table in ~40 ms).
    pub interval_us: u64,
}

impl Default for ParamStreamConfig {
    fn default() -> Self {
        Self {
            burst: 10,
            interval_us: 5_000,
        }
    }
}

/// Counters of the parameter protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ParamStats {
    /// PARAM_VALUE messages queued.
    pub values_sent: u64,
    /// PARAM_REQUEST_LIST received.
    pub list_requests: u64,
    /// PARAM_REQUEST_READ for an unknown name or index.
    pub read_unknown: u64,
    /// PARAM_SET accepted.
    pub sets_accepted: u64,
    /// PARAM_SET refused: out of range.
    pub set_out_of_range: u64,
    /// PARAM_SET refused: wrong type.
    pub set_wrong_type: u64,
    /// PARAM_SET for an unknown name.
    pub set_unknown: u64,
}

#[derive(Debug, Clone, Copy)]
struct ListStream {
    link: LinkId,
    next_index: usize,
    next_due_us: u64,
}

/// Parameter protocol state: the store, its file, and the list streams in progress.
#[derive(Debug)]
pub struct ParamProtocol {
    store: ParamStore,
    persistence: ParamPersistence,
    cfg: ParamStreamConfig,
    streams: Vec<ListStream>,
    stats: ParamStats,
    /// Accepted changes not yet written ([`Self::save_pending`]).
    unsaved: bool,
}

/// Decode a NUL-padded 16-byte parameter name.
pub fn param_name(id: &[u8; 16]) -> String {
    let end = id.iter().position(|&b| b == 0).unwrap_or(16);
    String::from_utf8_lossy(&id[..end]).into_owned()
}

impl ParamProtocol {
    /// Serve `store`, saving accepted changes through `persistence`.
    pub fn new(store: ParamStore, persistence: ParamPersistence, cfg: ParamStreamConfig) -> Self {
        Self {
            store,
            persistence,
            cfg,
            streams: Vec::new(),
            stats: ParamStats::default(),
            unsaved: false,
        }
    }

    /// The live values.
    pub fn store(&self) -> &ParamStore {
        &self.store
    }

    /// The persistence layer (its stats, path, blocked state).
    pub fn persistence(&self) -> &ParamPersistence {
        &self.persistence
    }

    /// Counters.
    pub fn stats(&self) -> ParamStats {
        self.stats
    }

    /// Is a list stream in progress on `link`?
    pub fn streaming(&self, link: LinkId) -> bool {
        self.streams.iter().any(|s| s.link == link)
    }

    /// PARAM_VALUE for the parameter at `index`.
    pub fn param_value(&self, index: usize) -> Option<MavMessage> {
        let def = self.store.def(index)?;
        let (value, t) = encode_bytewise(self.store.value(index)?);
        Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: self.store.len() as u16,
            param_index: index as u16,
            param_id: def.name.into(),
            param_type: if t == wire_type::INT32 {
                MavParamType::MAV_PARAM_TYPE_INT32
            } else {
                MavParamType::MAV_PARAM_TYPE_REAL32
            },
        }))
    }

    fn push_value(&mut self, dest: Dest, index: usize, out: &mut Outbox) {
        if let Some(m) = self.param_value(index) {
            out.send(dest, &m);
            self.stats.values_sent += 1;
        }
    }

    /// PARAM_REQUEST_LIST on `link`: (re)start its stream; the first burst goes out now.
    pub fn request_list(&mut self, now_us: u64, link: LinkId, out: &mut Outbox) {
        self.stats.list_requests += 1;
        self.streams.retain(|s| s.link != link);
        self.streams.push(ListStream {
            link,
            next_index: 0,
            next_due_us: now_us,
        });
        self.tick(now_us, out);
    }

    /// PARAM_REQUEST_READ: by `index` when ≥ 0, else by `name`.
    pub fn request_read(&mut self, link: LinkId, index: i16, name: &str, out: &mut Outbox) {
        let found = if index >= 0 {
            (usize::from(index as u16) < self.store.len()).then_some(index as usize)
        } else {
            self.store.index_of(name)
        };
        match found {
            Some(i) => self.push_value(Dest::Link(link), i, out),
            None => self.stats.read_unknown += 1,
        }
    }

    /// PARAM_SET `name` = `value` (wire type `wire`).
    pub fn set(
        &mut self,
        link: LinkId,
        name: &str,
        value: f32,
        wire: u8,
        vehicle: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) {
        let Some(index) = self.store.index_of(name) else {
            self.stats.set_unknown += 1;
            out.status_text(
                Dest::Link(link),
                Severity::Warning,
                &format!("Param set: unknown parameter {name}"),
            );
            return;
        };
        let Some(kind) = self.store.def(index).map(|d| d.kind) else {
            return;
        };
        let result = decode_set(value, wire, kind).and_then(|v| self.store.set_index(index, v));
        match result {
            Ok(old) => {
                self.stats.sets_accepted += 1;
                // Broadcast: every client's parameter cache must see the change (PX4 does too).
                self.push_value(Dest::All, index, out);
                if self.store.value(index) != Some(old) {
                    // Written once per poll by `save_pending`, before the outbox (and this
                    // PARAM_VALUE, the client's acknowledgement) is sent: a burst of sets
                    // costs one file write, and no acknowledged value can be lost.
                    self.unsaved = true;
                    vehicle.param_changed(&self.store, name);
                }
            }
            Err(e) => {
                match e {
                    super::store::ParamError::WrongType => self.stats.set_wrong_type += 1,
                    _ => self.stats.set_out_of_range += 1,
                }
                out.status_text(
                    Dest::Link(link),
                    Severity::Warning,
                    &format!("Param set {name} refused: {e}"),
                );
                // The spec's acknowledgement: the current (unchanged) value.
                self.push_value(Dest::Link(link), index, out);
            }
        }
    }

    /// Write the accepted changes since the last call, if any, to the parameter file. The
    /// caller runs this before it sends the outbox, so that a PARAM_VALUE acknowledging a
    /// change leaves only once the change is on disk (PX4 saves asynchronously and can lose an
    /// acknowledged value to a power cut).
    pub fn save_pending(&mut self, out: &mut Outbox) {
        if std::mem::take(&mut self.unsaved)
            && let Err(e) = self.persistence.save(&self.store)
        {
            out.status_text(Dest::All, Severity::Error, &e.to_string());
        }
    }

    /// Advance list streams that are due at `now_us`.
    pub fn tick(&mut self, now_us: u64, out: &mut Outbox) {
        let n = self.store.len();
        let mut i = 0;
        while i < self.streams.len() {
            let mut s = self.streams[i];
            if s.next_due_us > now_us.saturating_add(self.cfg.interval_us) {
                // The clock went back (restarted plant): go on now, do not stall the list.
                s.next_due_us = now_us;
            }
            if now_us >= s.next_due_us {
                let end = (s.next_index + self.cfg.burst.max(1)).min(n);
                for index in s.next_index..end {
                    self.push_value(Dest::Link(s.link), index, out);
                }
                self.streams[i].next_index = end;
                self.streams[i].next_due_us = now_us + self.cfg.interval_us;
            }
            if self.streams[i].next_index >= n {
                self.streams.remove(i);
            } else {
                i += 1;
            }
        }
    }
}
