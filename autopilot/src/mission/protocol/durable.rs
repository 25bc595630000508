//! MISSION_ACK meaning durable (see the parent module's docs): acknowledgements wait for the
//! save writer thread ([`crate::params::SaveWriter`]); a failed write rolls the plans back.

use super::{MissionFile, MissionProtocol, TYPES, ack, plan_crc, result};
use crate::link::outbox::{Dest, LinkId, Outbox};
use crate::link::vehicle::{Severity, VehicleApi};
use crate::mission::item::{MissionItem, MissionType};

/// A MISSION_ACK waiting for the write of generation `generation`.
#[derive(Debug, Clone, Copy)]
pub(super) struct PendingAck {
    generation: u64,
    link: LinkId,
    to: (u8, u8),
    code: u8,
    type_raw: u8,
    opaque_id: u32,
}

/// Bit for bit (NaN parameters, e.g. "keep yaw", compare equal to themselves).
fn same_plan(a: &[MissionItem], b: &[MissionItem]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.mission_type == y.mission_type && x.encode_int(0, 0) == y.encode_int(0, 0)
        })
}

impl MissionProtocol {
    /// Queue the MISSION_ACK for a request that committed (or tried to commit) plans: now when
    /// nothing changed or there is no file, else once the change is on disk.
    pub(super) fn answer(
        &mut self,
        link: LinkId,
        to: (u8, u8),
        code: u8,
        type_raw: u8,
        out: &mut Outbox,
    ) {
        let opaque_id = match MissionType::from_wire(type_raw) {
            Some(t) if code == result::ACCEPTED => self.plan_id(t),
            _ => 0,
        };
        let changed = std::mem::take(&mut self.changed);
        match self.file.slot_mut() {
            Some(slot) if changed => {
                let generation = slot.mark_dirty();
                self.pending.push(PendingAck {
                    generation,
                    link,
                    to,
                    code,
                    type_raw,
                    opaque_id,
                });
            }
            _ => self.release(link, to, code, type_raw, opaque_id, out),
        }
    }

    fn release(
        &mut self,
        link: LinkId,
        to: (u8, u8),
        code: u8,
        type_raw: u8,
        opaque_id: u32,
        out: &mut Outbox,
    ) {
        if code == result::ACCEPTED {
            self.stats.uploads_accepted += 1;
        }
        ack(out, link, to, code, type_raw, opaque_id);
    }

    /// Each poll: take the writer's answers (queue the MISSION_ACKs they make durable, or roll
    /// back and answer ERROR), then hand the writer the plans if they changed and no write is
    /// in flight. Never blocks. True when a rollback changed the plans.
    pub fn poll_saves(&mut self, vehicle: &mut dyn VehicleApi, out: &mut Outbox) -> bool {
        let mut rolled_back = false;
        while let Some(done) = self.file.slot_mut().and_then(|s| s.poll()) {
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
            let Some(slot) = self.file.slot_mut() else {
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

    /// MISSION_ACKs waiting for a write.
    pub fn pending_acks(&self) -> usize {
        self.pending.len()
    }

    fn submit_due(&mut self) {
        let Some(slot) = self.file.slot_mut().filter(|s| s.due()) else {
            return;
        };
        // Only when a write is due: the loop copies the state twice per write, not per poll.
        let snapshot = self.plans.clone();
        let for_writer = snapshot.clone();
        let submitted = slot.submit_if_due(move || {
            Box::new(move || MissionFile::render(&for_writer).map(String::into_bytes))
        });
        if submitted.is_some() {
            self.in_flight = Some(snapshot);
        }
    }

    fn apply_done(
        &mut self,
        done: crate::params::Done,
        vehicle: &mut dyn VehicleApi,
        out: &mut Outbox,
    ) -> bool {
        match done.result {
            Ok(()) => {
                if let Some(p) = self.in_flight.take() {
                    self.durable = p;
                }
                let (now, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.pending)
                    .into_iter()
                    .partition(|a| a.generation <= done.generation);
                self.pending = later;
                for a in now {
                    self.release(a.link, a.to, a.code, a.type_raw, a.opaque_id, out);
                }
                false
            }
            Err(e) => {
                // Back to the plans on disk: the failed write's and every later change.
                self.in_flight = None;
                if let Some(slot) = self.file.slot_mut() {
                    slot.cancel();
                }
                let mut changed = false;
                for t in TYPES {
                    let i = t.index();
                    if same_plan(&self.plans[i], &self.durable[i]) {
                        continue;
                    }
                    changed = true;
                    if t == MissionType::Mission {
                        // It was accepted before, so the vehicle takes it again.
                        vehicle.mission_updated(&self.durable[i]);
                    }
                    self.plans[i] = self.durable[i].clone();
                    self.ids[i] = plan_crc(&self.plans[i]);
                }
                self.current_due |= changed;
                let refused = std::mem::take(&mut self.pending);
                self.stats.uploads_failed += refused.len() as u64;
                out.status_text(
                    Dest::All,
                    Severity::Error,
                    &format!("Mission not saved, refused: {e}"),
                );
                for a in refused {
                    ack(out, a.link, a.to, result::ERROR, a.type_raw, 0);
                }
                changed
            }
        }
    }
}
