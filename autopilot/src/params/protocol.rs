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
//! - With a parameter file, the acknowledgement means durable. An accepted value takes effect
//!   at once (the vehicle sees it in the tick it arrived in, so a lockstep run stays
//!   deterministic in sim time) and is written by the save writer thread
//!   ([`super::writer`]); its PARAM_VALUE is queued only when a write that includes it is on
//!   disk, in the first poll after the write finished (so its sim time depends on the disk, the
//!   change's does not). A write that fails rolls the live values back to the file's, refuses
//!   every set waiting for it (PARAM_VALUE with the value on disk, to the requester) and says
//!   why in a STATUSTEXT naming the file and the OS error. A file that was corrupt at start
//!   refuses sets the same way, at once (PX4 saves asynchronously and acknowledges before: a
//!   power cut or a full disk loses acknowledged values).
//! - Integers are encoded bytewise. `_HASH_CHECK` is not sent: QGC then does a full load.

use mavlink_ext::airball::{MavMessage, MavParamType, PARAM_VALUE_DATA};

use super::encode::{decode_set, encode_bytewise, wire_type};
use super::persist::{ParamPersistence, render};
use super::store::{ParamStore, ParamValue};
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
    /// PARAM_SET refused because the parameter file could not be written (or was corrupt at
    /// start); the value on disk was kept.
    pub set_unsaved: u64,
}

/// A PARAM_VALUE acknowledgement waiting for the write of generation `generation`.
#[derive(Debug, Clone, Copy)]
struct PendingAck {
    generation: u64,
    link: LinkId,
    index: usize,
    value: ParamValue,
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
    /// What the file holds (the values at start, then each write's snapshot once durable).
    durable: ParamStore,
    /// The snapshot the write in flight is writing.
    in_flight: Option<ParamStore>,
    /// Acknowledgements waiting for a write, in arrival order.
    pending: Vec<PendingAck>,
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
            persistence,
            cfg,
            streams: Vec::new(),
            stats: ParamStats::default(),
            durable: store.clone(),
            in_flight: None,
            pending: Vec::new(),
            store,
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
        self.value_msg(index, self.store.value(index)?)
    }

    /// PARAM_VALUE saying the parameter at `index` holds `value`.
    fn value_msg(&self, index: usize, value: ParamValue) -> Option<MavMessage> {
        let def = self.store.def(index)?;
        let (value, t) = encode_bytewise(value);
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
        let result = decode_set(value, wire, kind).and_then(|v| {
            self.store.validate(index, v)?;
            Ok(v)
        });
        let new = match result {
            Ok(v) => v,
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
                return;
            }
        };
        if let Some(e) = self.persistence.refuse_blocked() {
            // Applying it would make an acknowledgement the file cannot back.
            self.stats.set_unsaved += 1;
            out.status_text(Dest::Link(link), Severity::Error, &e.to_string());
            self.push_value(Dest::Link(link), index, out);
            return;
        }
        let old = self.store.value(index);
        if self.store.set_index(index, new).is_err() {
            return;
        }
        let changed = old != Some(new);
        if changed {
            vehicle.param_changed(&self.store, name);
        }
        match self.persistence.slot_mut() {
            // No file, or an unchanged value with nothing in flight (so it is what is on
            // disk): acknowledged now. Broadcast: every client's cache must see the change
            // (PX4 does too).
            None => self.acknowledge(index, new, out),
            Some(slot) if !changed && !slot.busy() => self.acknowledge(index, new, out),
            Some(slot) => {
                let generation = slot.mark_dirty();
                self.pending.push(PendingAck {
                    generation,
                    link,
                    index,
                    value: new,
                });
            }
        }
    }

    fn acknowledge(&mut self, index: usize, value: ParamValue, out: &mut Outbox) {
        self.stats.sets_accepted += 1;
        if let Some(m) = self.value_msg(index, value) {
            out.send(Dest::All, &m);
            self.stats.values_sent += 1;
        }
    }

    /// Each poll: take the writer's answers (queue the acknowledgements they make durable, or
    /// roll back and refuse), then hand the writer the live values if they changed and no
    /// write is in flight. Never blocks. Returns true when a rollback changed the values (the
    /// vehicle has been told through [`VehicleApi::param_changed`]).
    pub fn poll_saves(&mut self, vehicle: &mut dyn VehicleApi, out: &mut Outbox) -> bool {
        let mut rolled_back = false;
        while let Some(done) = self.persistence.slot_mut().and_then(|s| s.poll()) {
            rolled_back |= self.apply_done(done, vehicle, out);
        }
        self.submit_due();
        rolled_back
    }

    /// Like [`Self::poll_saves`] until no write is in flight or due, waiting up to `timeout`
    /// for each (shutdown, tests). False when a write did not finish in time.
    pub fn settle_saves(
        &mut self,
        timeout: std::time::Duration,
        vehicle: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) -> bool {
        loop {
            self.poll_saves(vehicle, out);
            let Some(slot) = self.persistence.slot_mut() else {
                return true;
            };
            if !slot.busy() {
                return true;
            }
            match slot.wait(timeout) {
                Some(done) => {
                    self.apply_done(done, vehicle, out);
                }
                None => return false,
            }
        }
    }

    /// Acknowledgements waiting for a write.
    pub fn pending_acks(&self) -> usize {
        self.pending.len()
    }

    fn submit_due(&mut self) {
        let Some(slot) = self.persistence.slot_mut().filter(|s| s.due()) else {
            return;
        };
        // Only when a write is due: the loop copies the state twice per write, not per poll.
        let snapshot = self.store.clone();
        let for_writer = snapshot.clone();
        let submitted =
            slot.submit_if_due(move || Box::new(move || Ok(render(&for_writer).into_bytes())));
        if submitted.is_some() {
            self.in_flight = Some(snapshot);
        }
    }

    fn apply_done(
        &mut self,
        done: super::writer::Done,
        vehicle: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) -> bool {
        match done.result {
            Ok(()) => {
                if let Some(s) = self.in_flight.take() {
                    self.durable = s;
                }
                let (now, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.pending)
                    .into_iter()
                    .partition(|a| a.generation <= done.generation);
                self.pending = later;
                for a in now {
                    self.acknowledge(a.index, a.value, out);
                }
                false
            }
            Err(e) => {
                // Back to what is on disk: the failed write's changes and every later one
                // (they were made on top of it).
                self.in_flight = None;
                if let Some(slot) = self.persistence.slot_mut() {
                    slot.cancel();
                }
                let changed: Vec<&'static str> = (0..self.store.len())
                    .filter(|&i| self.store.value(i) != self.durable.value(i))
                    .filter_map(|i| self.store.def(i).map(|d| d.name))
                    .collect();
                self.store = self.durable.clone();
                for name in &changed {
                    vehicle.param_changed(&self.store, name);
                }
                let refused = std::mem::take(&mut self.pending);
                self.stats.set_unsaved += refused.len() as u64;
                out.status_text(
                    Dest::All,
                    Severity::Error,
                    &format!("Param set refused, not saved: {e}"),
                );
                for a in refused {
                    self.push_value(Dest::Link(a.link), a.index, out);
                }
                !changed.is_empty()
            }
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
