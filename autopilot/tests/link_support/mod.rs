//! Shared helpers for the link, params and mission tests: a protocol core with a fake clock
//! and a fake vehicle, client-side frame builders, and decoders for what the core sends.
#![allow(dead_code)]

use autopilot::link::wire::{Reader, Writer};
use autopilot::link::{CoreConfig, Dest, FakeVehicle, GcsCore, LinkKind, Outgoing, RxFrame};
use autopilot::params::{ParamPersistence, ParamStore};
use mavlink_ext::airball::MavMessage;

/// Client identity used by the tests (MAVSDK as GCS: 245/190).
pub const CLIENT: (u8, u8) = (245, 190);

/// Core + fake vehicle + fake clock. Link 0 is a GCS link, link 1 an onboard (API) link.
pub struct Harness {
    pub core: GcsCore,
    pub veh: FakeVehicle,
    pub now_us: u64,
}

impl Harness {
    pub fn new() -> Self {
        Self::with(
            CoreConfig::default(),
            ParamStore::new(),
            ParamPersistence::disabled(),
        )
    }

    pub fn with(cfg: CoreConfig, params: ParamStore, persistence: ParamPersistence) -> Self {
        let core = GcsCore::new(
            cfg,
            &[LinkKind::Gcs, LinkKind::Onboard],
            params,
            persistence,
        );
        let mut h = Self {
            core,
            veh: FakeVehicle::new(),
            now_us: 0,
        };
        // Let the initial burst of telemetry go out so tests see only their own traffic.
        h.poll();
        h
    }

    /// One poll with `frames` arriving on link 0; returns what was sent.
    pub fn send_on(&mut self, link: usize, frames: &[RxFrame]) -> Vec<Outgoing> {
        let fs: Vec<(usize, RxFrame)> = frames.iter().cloned().map(|f| (link, f)).collect();
        self.core.step(self.now_us, &fs, &mut self.veh);
        self.core.outbox().drain().collect()
    }

    pub fn send(&mut self, frame: RxFrame) -> Vec<Outgoing> {
        self.send_on(0, &[frame])
    }

    pub fn poll(&mut self) -> Vec<Outgoing> {
        self.send_on(0, &[])
    }

    /// Advance the clock in `step_us` polls until `dt_us` has passed; returns all output.
    pub fn advance(&mut self, dt_us: u64, step_us: u64) -> Vec<Outgoing> {
        let end = self.now_us + dt_us;
        let mut out = Vec::new();
        while self.now_us < end {
            self.now_us = (self.now_us + step_us).min(end);
            out.extend(self.poll());
        }
        out
    }
}

/// A dialect message from the test client.
pub fn frame(msg: &MavMessage) -> RxFrame {
    RxFrame::from_message(CLIENT.0, CLIENT.1, msg)
}

/// COMMAND_LONG by hand (any command id), to 1/1.
pub fn cmd_long(command: u16, p: [f32; 7]) -> RxFrame {
    let mut w = Writer::default();
    for v in p {
        w.f32(v);
    }
    w.u16(command).u8(1).u8(1).u8(0);
    RxFrame::from_raw(CLIENT.0, CLIENT.1, 76, &w.0)
}

/// COMMAND_INT by hand.
pub fn cmd_int(command: u16, frame: u8, p: [f32; 4], x: i32, y: i32, z: f32) -> RxFrame {
    let mut w = Writer::default();
    for v in p {
        w.f32(v);
    }
    w.i32(x)
        .i32(y)
        .f32(z)
        .u16(command)
        .u8(1)
        .u8(1)
        .u8(frame)
        .u8(0)
        .u8(0);
    RxFrame::from_raw(CLIENT.0, CLIENT.1, 75, &w.0)
}

pub const NAN: f32 = f32::NAN;

/// A COMMAND_ACK read by hand: (command, result, target_system, target_component, dest).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ack {
    pub command: u16,
    pub result: u8,
    pub target: (u8, u8),
    pub dest: Dest,
}

pub fn acks(out: &[Outgoing]) -> Vec<Ack> {
    out.iter()
        .filter(|o| o.payload.msg_id == 77)
        .map(|o| {
            let r = Reader(&o.payload.bytes);
            Ack {
                command: r.u16(0),
                result: r.u8(2),
                target: (r.u8(8), r.u8(9)),
                dest: o.dest,
            }
        })
        .collect()
}

/// Every outgoing message the dialect can decode, with its destination.
pub fn decoded(out: &[Outgoing]) -> Vec<(Dest, MavMessage)> {
    out.iter()
        .filter_map(|o| o.payload.decode().ok().map(|m| (o.dest, m)))
        .collect()
}

/// Outgoing messages with id `id`.
pub fn with_id(out: &[Outgoing], id: u32) -> Vec<&Outgoing> {
    out.iter().filter(|o| o.payload.msg_id == id).collect()
}

/// STATUSTEXT strings sent.
pub fn texts(out: &[Outgoing]) -> Vec<String> {
    decoded(out)
        .into_iter()
        .filter_map(|(_, m)| match m {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_owned()),
            _ => None,
        })
        .collect()
}
