//! MAV_CMD_INJECT_FAILURE from a ground station, passed to the simulator as PX4's SITL does.
//!
//! PX4's commander accepts the command only with `SYS_FAILURE_EN` = 1 (else DENIED and
//! "Failure injection disabled", PX4 `Commander::handle_command`) and hands it to the module
//! that owns the unit: in SITL the simulator bridge for sensors, the failure injector for
//! motors. MAVSDK's Failure plugin waits for that module's COMMAND_ACK. Here the simulator
//! models every fault (`sitl::faults`), so the autopilot forwards the command over the
//! simulator link and relays the simulator's COMMAND_ACK to the client that asked; nothing in
//! the vehicle is told which fault was set (its health monitors must find it from what they
//! measure). Without a simulator (hardware I/O on the vehicle) the command is UNSUPPORTED; an
//! answer that does not come within [`PLANT_ACK_TIMEOUT_US`] of vehicle time is FAILED.

use std::collections::VecDeque;

use super::commands::mav_result::{DENIED, FAILED, UNSUPPORTED};
use super::core::GcsCore;
use super::outbox::{Dest, LinkId};
use super::vehicle::{PlantCommand, Severity, VehicleApi};

/// MAV_CMD_INJECT_FAILURE (common.xml).
pub const INJECT_FAILURE: u16 = 420;
/// How long a forwarded command waits for the simulator's answer [µs of vehicle time].
pub const PLANT_ACK_TIMEOUT_US: u64 = 1_000_000;
/// Most forwarded commands waiting at once; older ones are answered FAILED beyond it.
const MAX_PENDING: usize = 8;

/// A forwarded command waiting for the simulator's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Pending {
    link: LinkId,
    src: (u8, u8),
    command: u16,
    deadline_us: u64,
}

/// Commands forwarded to the simulator, oldest first.
pub(super) type PendingPlant = VecDeque<Pending>;

/// The result of handing a command over: answered now, or later by the simulator.
pub(super) enum Handover {
    /// Acknowledge now with this MAV_RESULT.
    Now(u8),
    /// The simulator's COMMAND_ACK will be relayed.
    Deferred,
}

impl GcsCore {
    /// MAV_CMD_INJECT_FAILURE from `src` on `link`, params as received.
    pub(super) fn inject_failure(
        &mut self,
        now_us: u64,
        link: LinkId,
        src: (u8, u8),
        params: [f64; 7],
        vehicle: &mut dyn VehicleApi,
    ) -> Handover {
        if self.params.store().get_i32("SYS_FAILURE_EN") != Some(1) {
            self.out.status_text(
                Dest::Link(link),
                Severity::Critical,
                "Failure injection disabled",
            );
            return Handover::Now(DENIED);
        }
        let cmd = PlantCommand {
            command: INJECT_FAILURE,
            params: params.map(|p| p as f32),
        };
        if !vehicle.forward_to_plant(cmd) {
            return Handover::Now(UNSUPPORTED);
        }
        if self.pending_plant.len() >= MAX_PENDING
            && let Some(old) = self.pending_plant.pop_front()
        {
            self.ack(old.link, old.src, old.command, FAILED);
        }
        self.pending_plant.push_back(Pending {
            link,
            src,
            command: INJECT_FAILURE,
            deadline_us: now_us.saturating_add(PLANT_ACK_TIMEOUT_US),
        });
        Handover::Deferred
    }

    /// Relay the simulator's answers to the clients waiting for them (in order: the simulator
    /// answers each command as it reads it), and fail those that waited too long.
    pub(super) fn relay_plant_acks(&mut self, now_us: u64, vehicle: &mut dyn VehicleApi) {
        while let Some(ack) = vehicle.next_plant_ack() {
            let Some(i) = self
                .pending_plant
                .iter()
                .position(|p| p.command == ack.command)
            else {
                continue;
            };
            if let Some(p) = self.pending_plant.remove(i) {
                self.ack(p.link, p.src, p.command, ack.result);
            }
        }
        while let Some(p) = self.pending_plant.front().copied() {
            // A clock that went back (a new plant session) also ends the wait.
            if now_us < p.deadline_us && p.deadline_us - now_us <= PLANT_ACK_TIMEOUT_US {
                break;
            }
            self.pending_plant.pop_front();
            self.out.status_text(
                Dest::Link(p.link),
                Severity::Warning,
                "Failure injection: no answer from the simulator",
            );
            self.ack(p.link, p.src, p.command, FAILED);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::CoreConfig;
    use crate::link::commands::mav_result::ACCEPTED;
    use crate::link::fake::FakeVehicle;
    use crate::link::streams::LinkKind;
    use crate::link::vehicle::PlantAck;
    use crate::link::wire::{RxFrame, Writer};
    use crate::params::{ParamPersistence, ParamStore, ParamValue};

    const GCS: (u8, u8) = (255, 190);

    fn inject(unit: f32, kind: f32, instance: f32) -> (LinkId, RxFrame) {
        let mut w = Writer::default();
        for v in [unit, kind, instance, 0.0, 0.0, 0.0, 0.0] {
            w.f32(v);
        }
        w.u16(INJECT_FAILURE).u8(1).u8(1).u8(0);
        (0, RxFrame::from_raw(GCS.0, GCS.1, 76, &w.0))
    }

    /// (command, result, target) of every COMMAND_ACK queued, drained.
    fn acks(core: &mut GcsCore) -> Vec<(u16, u8, (u8, u8))> {
        core.outbox()
            .drain()
            .filter(|o| o.payload.msg_id == 77)
            .map(|o| {
                let b = &o.payload.bytes;
                let at = |i: usize| b.get(i).copied().unwrap_or(0);
                (u16::from_le_bytes([at(0), at(1)]), at(2), (at(8), at(9)))
            })
            .collect()
    }

    fn core(enabled: bool) -> GcsCore {
        let mut params = ParamStore::new();
        if enabled {
            params
                .set("SYS_FAILURE_EN", ParamValue::Int32(1))
                .expect("SYS_FAILURE_EN");
        }
        GcsCore::new(
            CoreConfig::default(),
            &[LinkKind::Gcs],
            params,
            ParamPersistence::disabled(),
        )
    }

    #[test]
    fn refused_unless_enabled_and_unsupported_without_a_simulator() {
        let mut v = FakeVehicle::new();
        v.simulator = true;
        let mut c = core(false);
        c.step(0, &[inject(101.0, 1.0, 4.0)], &mut v);
        assert_eq!(acks(&mut c), vec![(INJECT_FAILURE, DENIED, GCS)]);
        assert!(v.plant_commands.is_empty(), "nothing reaches the simulator");
        let mut c = core(true);
        let mut hardware = FakeVehicle::new();
        c.step(0, &[inject(101.0, 1.0, 4.0)], &mut hardware);
        assert_eq!(acks(&mut c), vec![(INJECT_FAILURE, UNSUPPORTED, GCS)]);
    }

    #[test]
    fn the_simulators_answer_is_relayed_and_a_missing_one_fails_after_the_timeout() {
        let mut v = FakeVehicle::new();
        v.simulator = true;
        let mut c = core(true);
        c.step(1_000, &[inject(101.0, 1.0, 4.0)], &mut v);
        assert!(acks(&mut c).is_empty(), "waits for the simulator");
        assert_eq!(v.plant_commands.len(), 1);
        assert_eq!(v.plant_commands[0].params[..3], [101.0, 1.0, 4.0]);
        v.plant_acks.push_back(PlantAck {
            command: INJECT_FAILURE,
            result: ACCEPTED,
        });
        c.step(5_000, &[], &mut v);
        assert_eq!(acks(&mut c), vec![(INJECT_FAILURE, ACCEPTED, GCS)]);
        // An answer nobody waits for is dropped; a command the simulator never answers is
        // FAILED once PLANT_ACK_TIMEOUT_US has passed, not before.
        v.plant_acks.push_back(PlantAck {
            command: INJECT_FAILURE,
            result: ACCEPTED,
        });
        c.step(5_500, &[], &mut v);
        assert!(acks(&mut c).is_empty() && v.plant_acks.is_empty());
        c.step(6_000, &[inject(4.0, 1.0, 0.0)], &mut v);
        c.step(7_000, &[], &mut v);
        assert!(acks(&mut c).is_empty());
        c.step(6_000 + PLANT_ACK_TIMEOUT_US - 1, &[], &mut v);
        assert!(acks(&mut c).is_empty());
        c.step(6_000 + PLANT_ACK_TIMEOUT_US, &[], &mut v);
        assert_eq!(acks(&mut c), vec![(INJECT_FAILURE, FAILED, GCS)]);
    }
}
