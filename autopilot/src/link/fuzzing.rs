//! Fuzz harnesses for the autopilot's ingress, shared by the cargo-fuzz targets (`fuzz/`,
//! nightly) and the stable replay tests (`autopilot/tests/fuzz_corpus.rs`), so that both run
//! exactly the same code.
//!
//! - [`gcs_ingress`]: the MAVLink ground-station/API ingress. The input is a sequence of UDP
//!   datagrams (see [`split_records`] for the record format), fed to
//!   [`GcsCore::receive_datagram`] on either link, with polls, time and telemetry as the UDP
//!   server drives them ([`super::GcsServer::poll`]).
//! - [`plant_decode`]: what the autopilot makes of the simulator's HIL stream: MAVLink framing
//!   (`mavlink_core`'s reader, as [`crate::plant::PlantLink`] uses) and the pure conversions of
//!   [`crate::plant::convert`].
//!
//! Each harness checks invariants and **panics** when one fails, because a panic is how a
//! fuzzer reports a finding; on any input that only exercises bad-input handling it returns a
//! report instead. Everything is in memory: parameters are not persisted, no socket is opened.
//!
//! CRCs: a mutated frame almost never keeps a valid CRC-16, so a record can ask for its frames
//! to be *sealed* (CRCs recomputed, [`seal_crcs`](mavlink_ext::seal::seal_crcs)) before delivery; that lets the fuzzer reach
//! the message handlers with mutated payloads, while unsealed records keep exercising the
//! bad-CRC paths.

use mavlink_ext::MavlinkReader;
use mavlink_ext::airball::{MavMessage, TIMESYNC_DATA};
use mavlink_ext::error::MessageReadError;
use mavlink_ext::seal::seal_crcs;

use super::fake::FakeVehicle;
use super::outbox::{Dest, LinkId, Outgoing};
use super::streams::LinkKind;
use super::wire::{Payload, encode_v2, encode_v2_signed, parse_datagram};
use super::{CoreConfig, GcsCore, RxStats};
use crate::params::{ParamPersistence, ParamStore};
use crate::plant::Home;
use crate::plant::convert;

/// Largest datagram the harness delivers [bytes] (a UDP payload cannot be larger).
pub const MAX_DATAGRAM: usize = 65_507;

/// The link kinds of the harness's core, in [`LinkId`] order: 0 = GCS link, 1 = API link, as
/// [`super::GcsServer`] numbers them when both are configured.
pub const LINKS: [LinkKind; 2] = [LinkKind::Gcs, LinkKind::Onboard];

/// `ts1` of the liveness TIMESYNC request sent after the fuzz input (plus the link id).
const PROBE_TS1: i64 = 0x5EED_0000_0001;

/// One input record: a datagram plus what to do around it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record<'a> {
    /// Link the datagram arrives on (0 GCS, 1 API).
    pub link: LinkId,
    /// Recompute the CRCs of the frames in the datagram before delivering it.
    pub seal: bool,
    /// Close the poll after this datagram (`finish`, drain the outbox).
    pub end_poll: bool,
    /// Vehicle time that passes before this record when it opens a new poll [µs].
    pub advance_us: u64,
    /// The datagram.
    pub data: &'a [u8],
}

impl Record<'_> {
    /// The op byte that encodes this record's flags (inverse of [`split_records`]); the time
    /// step is rounded down to the encodable steps (k² ms, k ≤ 31).
    pub fn op(&self) -> u8 {
        let k = ((self.advance_us / 1000) as f64).sqrt().floor().min(31.0) as u8;
        (self.link as u8 & 1) | (u8::from(self.seal) << 1) | (u8::from(self.end_poll) << 2) | k << 3
    }
}

/// Encode records in the [`split_records`] format (corpus capture, tests).
pub fn encode_records(records: &[Record<'_>]) -> Vec<u8> {
    let mut out = Vec::new();
    for r in records {
        let n = r.data.len().min(usize::from(u16::MAX));
        out.push(r.op());
        out.extend_from_slice(&(n as u16).to_le_bytes());
        out.extend_from_slice(&r.data[..n]);
    }
    out
}

/// Split a fuzz input into records. Format, repeated: an op byte, a little-endian u16 length,
/// that many datagram bytes (fewer when the input ends early). Op bits: 0 = link, 1 = seal,
/// 2 = end the poll after this datagram, 3–7 = k, the time step `k² ms` (0 … 961 ms) applied
/// when the record opens a poll.
pub fn split_records(mut data: &[u8]) -> Vec<Record<'_>> {
    let mut out = Vec::new();
    while let [op, rest @ ..] = data {
        let (len, rest) = match rest {
            [lo, hi, rest @ ..] => (usize::from(u16::from_le_bytes([*lo, *hi])), rest),
            _ => (rest.len(), &rest[rest.len()..]),
        };
        let n = len.min(rest.len()).min(MAX_DATAGRAM);
        let k = u64::from(op >> 3);
        out.push(Record {
            link: usize::from(op & 1),
            seal: op & 2 != 0,
            end_poll: op & 4 != 0,
            advance_us: k * k * 1000,
            data: &rest[..n],
        });
        data = &rest[n..];
    }
    out
}

/// What [`gcs_ingress`] saw (for tests and corpus statistics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GcsIngressReport {
    /// Datagrams delivered.
    pub datagrams: u64,
    /// Datagrams with at least one admitted frame.
    pub valid_datagrams: u64,
    /// Polls run (`begin` … `finish`), the final probe poll included.
    pub polls: u64,
    /// Messages the core queued (all polls).
    pub sent: u64,
    /// Receive counters of both links, summed, after the probe.
    pub rx: RxStats,
}

/// Sum of the receive counters in which every `parse_datagram` result lands exactly once: a
/// valid frame counts in `frames`, each framing error in one error counter. (The others are
/// subsets of `frames`.) A new error counter in [`RxStats`] must be added here.
fn entries(rx: &RxStats) -> u64 {
    rx.frames + rx.bad_crc + rx.malformed + rx.unknown_msg + rx.signed_dropped
}

fn add(a: &mut RxStats, b: &RxStats) {
    a.frames += b.frames;
    a.bad_crc += b.bad_crc;
    a.malformed += b.malformed;
    a.unknown_msg += b.unknown_msg;
    a.bad_enum += b.bad_enum;
    a.signed_dropped += b.signed_dropped;
    a.not_for_us += b.not_for_us;
    a.ignored += b.ignored;
}

/// The harness state: a core on both links, a fake vehicle and the vehicle clock.
struct GcsRig {
    core: GcsCore,
    veh: FakeVehicle,
    now_us: u64,
    poll_open: bool,
    report: GcsIngressReport,
    frame: Vec<u8>,
}

impl GcsRig {
    fn new() -> Self {
        Self {
            core: GcsCore::new(
                CoreConfig::default(),
                &LINKS,
                ParamStore::new(),
                ParamPersistence::disabled(),
            ),
            veh: FakeVehicle::new(),
            now_us: 0,
            poll_open: false,
            report: GcsIngressReport::default(),
            frame: Vec::with_capacity(300),
        }
    }

    fn rx(&self, link: LinkId) -> RxStats {
        self.core.link(link).map(|l| l.rx).unwrap_or_default()
    }

    fn open_poll(&mut self, advance_us: u64) {
        if !self.poll_open {
            self.now_us += advance_us;
            self.core.begin(&self.veh);
            self.poll_open = true;
        }
    }

    /// Deliver one datagram and check that every frame or error in it was counted once.
    fn deliver(&mut self, link: LinkId, dgram: &[u8]) {
        let mut results = 0u64;
        let mut valid = 0u64;
        parse_datagram(dgram, |r| {
            results += 1;
            valid += u64::from(r.is_ok());
        });
        let before = self.rx(link);
        let any = self
            .core
            .receive_datagram(self.now_us, link, dgram, &mut self.veh);
        let after = self.rx(link);
        assert_eq!(
            entries(&after) - entries(&before),
            results,
            "link {link}: {results} frames/errors in the datagram, counters {before:?} -> {after:?}"
        );
        assert_eq!(
            after.frames - before.frames,
            valid,
            "link {link}: valid frames"
        );
        // Admission (signing policy) may refuse valid frames, never invent one.
        assert!(
            !any || valid > 0,
            "receive_datagram admitted a frame it does not hold"
        );
        assert!(
            dgram.is_empty() || results > 0,
            "a non-empty datagram yields a result"
        );
        self.report.datagrams += 1;
        self.report.valid_datagrams += u64::from(any);
    }

    /// `finish` the poll and check what it queued: every message goes to a link that exists
    /// and frames into a MAVLink 2 frame the vehicle's own parser accepts.
    fn close_poll(&mut self) -> Vec<Outgoing> {
        if !self.poll_open {
            return Vec::new();
        }
        self.core.finish(self.now_us, &mut self.veh);
        self.poll_open = false;
        self.report.polls += 1;
        let out: Vec<Outgoing> = self.core.outbox().drain().collect();
        for o in &out {
            if let Dest::Link(l) = o.dest {
                assert!(l < LINKS.len(), "message for link {l}");
            }
            assert!(o.payload.len <= super::wire::MAX_PAYLOAD);
            encode_v2(&mut self.frame, 0, 1, 1, &o.payload);
            let mut ok = 0;
            parse_datagram(&self.frame, |r| match r {
                Ok(f) if f.msg_id == o.payload.msg_id => ok += 1,
                other => panic!("outgoing {:?} does not frame: {other:?}", o.payload),
            });
            assert_eq!(ok, 1, "outgoing {:?}", o.payload);
        }
        self.report.sent += out.len() as u64;
        out
    }

    /// After the input: one more poll a second later with a TIMESYNC request on each link
    /// (MAVSDK's time sync; answered like PING, and not deprecated), signed when the input set
    /// a signing key; the core must answer both, whatever the input did to it.
    fn probe(&mut self) {
        self.close_poll();
        self.open_poll(1_000_000);
        // A ground station's identity: the one the vehicle must obey if SYSID_ENFORCE is set.
        let gcs_sys = self
            .core
            .params()
            .get_i32("SYSID_MYGCS")
            .and_then(|v| u8::try_from(v).ok())
            .filter(|&v| v != self.core.config().system_id)
            .unwrap_or(255);
        for link in 0..LINKS.len() {
            let ping = MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1: PROBE_TS1 + link as i64,
                target_system: 0,
                target_component: 0,
            });
            let payload = Payload::from_message(&ping);
            let signing = self.core.signing();
            match signing.key() {
                // A key is set (SETUP_SIGNING in the input): sign the probe as the client that
                // set it would, on a link id of its own, at the vehicle's local timestamp (a
                // new stream within the window), so that MAV_SIGN_CFG cannot refuse it.
                Some(key) => {
                    let (key, ts) = (*key, signing.timestamp());
                    encode_v2_signed(&mut self.frame, 0, gcs_sys, 190, &payload, &key, 7, ts);
                }
                None => {
                    encode_v2(&mut self.frame, 0, gcs_sys, 190, &payload);
                }
            }
            let dgram = std::mem::take(&mut self.frame);
            self.deliver(link, &dgram);
            self.frame = dgram;
        }
        let out = self.close_poll();
        for link in 0..LINKS.len() {
            let answered = out.iter().any(|o| {
                o.dest.includes(link)
                    && matches!(o.payload.decode(),
                        Ok(MavMessage::TIMESYNC(t)) if t.ts1 == PROBE_TS1 + link as i64)
            });
            assert!(
                answered,
                "link {link} no longer answers TIMESYNC after the input"
            );
        }
        for link in 0..LINKS.len() {
            let rx = self.rx(link);
            add(&mut self.report.rx, &rx);
        }
    }
}

/// Fuzz harness of the GCS/API ingress: run `data` (records, [`split_records`]) through a fresh
/// [`GcsCore`] with a [`FakeVehicle`], then probe it with a TIMESYNC request on each link.
///
/// # Panics
/// When an invariant fails: a counter does not account for every frame or error of a datagram,
/// `receive_datagram`'s result disagrees with the frames in it, an outgoing message goes to a
/// missing link or cannot be framed, or the core stops answering TIMESYNC. Any panic inside the
/// core is a finding too.
pub fn gcs_ingress(data: &[u8]) -> GcsIngressReport {
    let mut rig = GcsRig::new();
    // The start-up burst (AUTOPILOT_VERSION, first telemetry) as the server's first poll.
    rig.open_poll(0);
    rig.close_poll();
    let mut buf = Vec::new();
    for r in split_records(data) {
        rig.open_poll(r.advance_us);
        let dgram = if r.seal {
            buf.clear();
            buf.extend_from_slice(r.data);
            seal_crcs(&mut buf);
            &buf[..]
        } else {
            r.data
        };
        rig.deliver(r.link, dgram);
        if r.end_poll {
            rig.close_poll();
        }
    }
    rig.probe();
    rig.report
}

/// What [`plant_decode`] saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlantDecodeReport {
    /// Messages decoded from the stream.
    pub messages: u64,
    /// Samples the conversions accepted (sensor frames, GPS, mocap, actuator feedback).
    pub accepted: u64,
    /// Samples they refused.
    pub refused: u64,
}

fn finite3(v: &nalgebra::Vector3<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Fuzz harness of the plant link's decoding: `data` is the simulator → autopilot byte stream
/// (first byte: bit 0 asks for the frames to be sealed, [`seal_crcs`](mavlink_ext::seal::seal_crcs)); every message
/// `mavlink_core`'s reader finds goes through the [`convert`] function the plant link applies to
/// it.
///
/// # Panics
/// When a conversion accepts a sample with a non-finite value or a non-unit attitude.
pub fn plant_decode(data: &[u8]) -> PlantDecodeReport {
    let mut report = PlantDecodeReport::default();
    let Some((&op, stream)) = data.split_first() else {
        return report;
    };
    let mut bytes = stream.to_vec();
    if op & 1 != 0 {
        seal_crcs(&mut bytes);
    }
    let home = Home::default();
    let mut reader = MavlinkReader::new(&bytes[..]);
    let ok = |accepted: bool, report: &mut PlantDecodeReport| {
        if accepted {
            report.accepted += 1;
        } else {
            report.refused += 1;
        }
    };
    loop {
        let msg = match reader.read_any_message::<MavMessage>() {
            Ok((_, m)) => m,
            Err(MessageReadError::Parse(_)) => continue,
            Err(MessageReadError::Io(_)) => break,
        };
        report.messages += 1;
        match msg {
            MavMessage::HIL_SENSOR(m) => {
                let s = convert::from_hil_sensor(&m);
                if let Some(s) = &s {
                    assert!(finite3(&s.imu.accel_frd) && finite3(&s.imu.gyro_frd));
                    assert!(s.mag.is_none_or(|g| finite3(&g.field_frd)));
                    assert!(s.baro.is_none_or(|b| b.alt_m.is_finite()));
                }
                ok(s.is_some(), &mut report);
            }
            MavMessage::HIL_GPS(m) => {
                let s = convert::from_hil_gps(&m, &home, m.time_usec, 5.0);
                if let Some(g) = &s {
                    assert!(finite3(&g.p_ned) && finite3(&g.v_ned), "{g:?}");
                    assert!(g.h_acc_m.is_finite() && g.v_acc_m.is_finite());
                }
                ok(s.is_some(), &mut report);
            }
            MavMessage::ODOMETRY(m) => {
                let s = convert::from_odometry(&m);
                if let Some(p) = &s {
                    assert!(finite3(&p.p_ned));
                    let n = p.q_ned_frd.quaternion().norm();
                    assert!((n - 1.0).abs() < 1e-9, "attitude norm {n}");
                }
                ok(s.is_some(), &mut report);
            }
            MavMessage::AIRBALL_ACTUATOR_STATUS(m) => {
                let s = convert::from_actuator_status(&m);
                if let Some(fb) = &s {
                    let values = fb.rpm.iter().chain(&fb.shaft_rad);
                    assert!(values.clone().all(|x| x.is_finite()), "{fb:?}");
                }
                ok(s.is_some(), &mut report);
            }
            _ => {}
        }
    }
    report
}
