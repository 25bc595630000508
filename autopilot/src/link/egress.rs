//! What leaves the core: MAVLink 2 frames with per-link sequence numbers, signed while a key is
//! set (every frame on every link, each link with its own link id, mavlink_compat.md §13), and
//! the loop-health report.
//!
//! Loop health goes out as standard NAMED_VALUE_INT messages (any ground station shows them,
//! QGC in its MAVLink inspector, pymavlink as plain messages) once per
//! [`super::CoreConfig::health_interval_us`] of vehicle time on every link, each link with its
//! own counters (names ≤ 10 characters, values saturate at i32::MAX):
//!
//! | name | value |
//! |---|---|
//! | `DL_MISS` | control ticks that overran their deadline since boot (the runtime's count) |
//! | `POLL_MAX` | longest link poll (read, handle, send) since the last report [µs, wall] |
//! | `RX_DGRAM` | datagrams received on this link |
//! | `RX_DEFER` | polls that left datagrams in the socket at the ingress budget |
//! | `RX_SHED` | frames dropped beyond the per-datagram cap |
//! | `RX_BAD` | framing errors: bad CRC, malformed bytes, unknown message ids |
//! | `SG_REFUSE` | frames refused by the signing policy (all reasons) |
//! | `ID_REFUSE` | writes refused by SYSID_ENFORCE |
//! | `SP_REFUSE`, `PRM_REFUSE`, `MIS_REFUSE`, `CMD_UNSUP` | refused setpoints, PARAM_SETs (incl. those whose file write failed), mission uploads (incl. failed writes), unsupported commands |
//! | `SAVE_OK`, `SAVE_FAIL` | parameter and mission file writes done by the save writer thread, and failed |
//!
//! and, only once non-zero: the signing refusals by reason `SG_UNSIGN`, `SG_BADSIG`,
//! `SG_REPLAY`, `SG_STALE`, `SG_NOSLOT`, `SG_SETUP` (SETUP_SIGNING from an untrusted link),
//! `SG_NOKEY` (signed frames dropped while no key is set), and `SG_OK` (frames whose signature
//! verified).

use mavlink_ext::airball::{MavMessage, NAMED_VALUE_INT_DATA};

use std::time::Duration;

use super::core::GcsCore;
use super::outbox::{Dest, LinkId};
use super::wire::{encode_v2, encode_v2_signed};

fn named(time_boot_ms: u32, name: &str, value: u64) -> MavMessage {
    let mut n = [0u8; 10];
    let b = name.as_bytes();
    let len = b.len().min(10);
    n[..len].copy_from_slice(&b[..len]);
    MavMessage::NAMED_VALUE_INT(NAMED_VALUE_INT_DATA {
        time_boot_ms,
        value: i32::try_from(value).unwrap_or(i32::MAX),
        name: n.into(),
    })
}

impl GcsCore {
    /// Frame everything queued and hand each frame to `emit` with its link: one frame per link
    /// the message goes to, with that link's sequence number, signed while a key is set.
    pub fn drain_frames(&mut self, mut emit: impl FnMut(LinkId, &[u8])) {
        let (sys, comp) = (self.cfg.system_id, self.cfg.component_id);
        let signing = self.guard.signing_mut();
        let buf = &mut self.tx_buf;
        for out in self.out.drain() {
            for (i, l) in self.links.iter_mut().enumerate() {
                if !out.dest.includes(i) {
                    continue;
                }
                match signing.next_tx() {
                    Some((key, ts)) => {
                        encode_v2_signed(buf, l.tx_seq, sys, comp, &out.payload, &key, i as u8, ts)
                    }
                    None => encode_v2(buf, l.tx_seq, sys, comp, &out.payload),
                };
                l.tx_seq = l.tx_seq.wrapping_add(1);
                emit(i, buf);
            }
        }
    }

    /// The socket layer's poll took `t` of wall time (reported as the interval's maximum).
    pub fn note_poll_time(&mut self, t: Duration) {
        let us = u64::try_from(t.as_micros()).unwrap_or(u64::MAX);
        self.poll_max_us = self.poll_max_us.max(us);
    }

    /// Queue the loop-health report when it is due.
    pub(super) fn health_tick(&mut self, now_us: u64) {
        let every = self.cfg.health_interval_us;
        // A due time more than one interval ahead means the clock went back (restarted plant).
        if every == 0 || (now_us < self.health_due_us && self.health_due_us <= now_us + every) {
            return;
        }
        self.health_due_us = now_us.saturating_add(every);
        let ms = (now_us / 1000) as u32;
        let misses = u64::from(self.snap.controller.deadline_misses);
        let poll_max = std::mem::take(&mut self.poll_max_us);
        // Vehicle-wide refusals (every link): setpoints, parameter sets, mission uploads and
        // commands the vehicle does not implement.
        let p = self.params.stats();
        let (pf, mf) = (
            self.params.persistence().stats(),
            self.mission.file().stats(),
        );
        let refusals = [
            ("SP_REFUSE", self.offboard.refused_total()),
            (
                "PRM_REFUSE",
                p.set_out_of_range + p.set_wrong_type + p.set_unknown + p.set_unsaved,
            ),
            ("MIS_REFUSE", self.mission.stats().uploads_failed),
            ("CMD_UNSUP", self.commands.unsupported),
            // Parameter and mission file writes done on the writer thread, and failed.
            ("SAVE_OK", pf.saves + mf.saves),
            ("SAVE_FAIL", pf.save_errors + mf.save_errors),
        ];
        for i in 0..self.links.len() {
            let rx = self.links[i].rx;
            let mut send = |name: &str, v: u64| self.out.send(Dest::Link(i), &named(ms, name, v));
            send("DL_MISS", misses);
            send("POLL_MAX", poll_max);
            send("RX_DGRAM", rx.datagrams);
            send("RX_DEFER", rx.deferred_polls);
            send("RX_SHED", rx.shed);
            send("RX_BAD", rx.bad_crc + rx.malformed + rx.unknown_msg);
            send("SG_REFUSE", rx.signing_refused());
            send("ID_REFUSE", rx.refused_foreign_system);
            for (name, v) in refusals {
                send(name, v);
            }
            for (name, v) in [
                ("SG_UNSIGN", rx.refused_unsigned),
                ("SG_BADSIG", rx.refused_bad_signature),
                ("SG_REPLAY", rx.refused_replay),
                ("SG_STALE", rx.refused_stale),
                ("SG_NOSLOT", rx.refused_no_stream),
                ("SG_SETUP", rx.setup_refused),
                ("SG_NOKEY", rx.signed_dropped),
                ("SG_OK", rx.signed_ok),
            ] {
                if v > 0 {
                    send(name, v);
                }
            }
        }
    }
}
