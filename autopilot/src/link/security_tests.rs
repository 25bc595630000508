//! Core-level tests of signing, system-id enforcement and bounded ingress, with a fake clock
//! (vehicle time `now_us`, wall clock through the fake vehicle's snapshot) and no sockets:
//! datagrams go in through [`GcsCore::receive_datagram`], frames come out of
//! [`GcsCore::drain_frames`] exactly as they would go on the wire.

use mavlink_ext::airball::{MavMessage, SETUP_SIGNING_DATA};

use super::core::{CoreConfig, GcsCore};
use super::fake::FakeVehicle;
use super::ingress::SetupLink;
use super::signing::{SecretKey, Signing, Verdict, timestamp_from_unix_us};
use super::signing_store::{SigningStore, path_for_params};
use super::streams::LinkKind;
use super::wire::{Payload, Reader, Writer, encode_v2, encode_v2_signed, parse_frames};
use crate::params::{ParamPersistence, ParamStore};

const GCS: usize = 0;
const API: usize = 1;
const KEY: [u8; 32] = [0x5A; 32];
/// 2026-01-01 00:00:00 UTC [µs since 1970].
const WALL_US: u64 = 1_767_225_600_000_000;

struct Rig {
    core: GcsCore,
    veh: FakeVehicle,
    now_us: u64,
    /// Client-side signing (key, own timestamp).
    client_ts: u64,
    seq: u8,
}

/// A frame the vehicle sent: link, message id, payload and whether its signature verified.
#[derive(Debug)]
struct Sent {
    link: usize,
    msg_id: u32,
    payload: [u8; 255],
    signed: Option<Verdict>,
}

impl Rig {
    fn new() -> Self {
        Self::with_store(SigningStore::disabled(), Default::default())
    }

    fn with_store(store: SigningStore, stored: super::signing_store::StoredSigning) -> Self {
        Self::with_clock(store, stored, Some(WALL_US))
    }

    fn with_clock(
        store: SigningStore,
        stored: super::signing_store::StoredSigning,
        wall_us: Option<u64>,
    ) -> Self {
        let cfg = CoreConfig {
            signing_setup_link: SetupLink::Api,
            ..CoreConfig::default()
        };
        let mut core = GcsCore::new(
            cfg,
            &[LinkKind::Gcs, LinkKind::Onboard],
            ParamStore::new(),
            ParamPersistence::disabled(),
        );
        core.install_signing(store, stored);
        let mut veh = FakeVehicle::new();
        veh.snap.unix_time_us = wall_us;
        let mut r = Self {
            core,
            veh,
            now_us: 1_000_000,
            client_ts: timestamp_from_unix_us(WALL_US),
            seq: 0,
        };
        r.poll(&[]);
        r
    }

    /// One poll with `datagrams` (link, bytes); returns (admitted per datagram, frames sent).
    fn poll(&mut self, datagrams: &[(usize, Vec<u8>)]) -> (Vec<bool>, Vec<Sent>) {
        self.now_us += 4_000;
        self.core.begin(&self.veh);
        let admitted = datagrams
            .iter()
            .map(|(l, d)| {
                self.core
                    .receive_datagram(self.now_us, *l, d, &mut self.veh)
            })
            .collect();
        self.core.finish(self.now_us, &mut self.veh);
        let mut raw = Vec::new();
        self.core.drain_frames(|l, f| raw.push((l, f.to_vec())));
        let mut check = Signing::with_key(SecretKey::new(KEY), 0);
        let mut sent = Vec::new();
        for (link, bytes) in raw {
            parse_frames(&bytes, |r| {
                let p = r.unwrap();
                let signed = p
                    .trailer
                    .map(|t| check.verify(p.frame.sys_id, p.frame.comp_id, p.signed_bytes, &t));
                sent.push(Sent {
                    link,
                    msg_id: p.frame.msg_id,
                    payload: p.frame.payload,
                    signed,
                });
            });
        }
        (admitted, sent)
    }

    fn frame(&mut self, sys: u8, p: &Payload, signed: bool) -> Vec<u8> {
        let mut b = Vec::new();
        self.seq = self.seq.wrapping_add(1);
        if signed {
            self.client_ts += 1;
            let key = SecretKey::new(KEY).unwrap();
            encode_v2_signed(&mut b, self.seq, sys, 190, p, &key, 0, self.client_ts);
        } else {
            encode_v2(&mut b, self.seq, sys, 190, p);
        }
        b
    }

    fn rx(&self, link: usize) -> super::RxStats {
        self.core.link(link).unwrap().rx
    }

    /// SETUP_SIGNING with `key` on `link` (unsigned).
    fn setup(&mut self, link: usize, key: [u8; 32], ts: u64) -> Vec<Sent> {
        let msg = MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
            initial_timestamp: ts,
            target_system: 1,
            target_component: 1,
            secret_key: key,
        });
        let f = self.frame(255, &Payload::from_message(&msg), false);
        self.poll(&[(link, f)]).1
    }

    fn set_param(&mut self, link: usize, sys: u8, name: &str, v: i32, signed: bool) {
        let mut w = Writer::default();
        w.f32(f32::from_bits(v as u32)).u8(1).u8(1);
        let mut id = [0u8; 16];
        id[..name.len()].copy_from_slice(name.as_bytes());
        w.0.extend_from_slice(&id);
        w.u8(6);
        let f = self.frame(sys, &Payload::from_raw(23, &w.0), signed);
        self.poll(&[(link, f)]);
    }
}

fn arm() -> Payload {
    let mut w = Writer::default();
    for v in [1.0f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] {
        w.f32(v);
    }
    w.u16(400).u8(1).u8(1).u8(0);
    Payload::from_raw(76, &w.0)
}

fn gcs_heartbeat() -> Payload {
    Payload::from_raw(0, &[0, 0, 0, 0, 6, 8, 0, 4, 3])
}

fn acks(sent: &[Sent]) -> usize {
    sent.iter().filter(|s| s.msg_id == 77).count()
}

fn texts(sent: &[Sent]) -> Vec<String> {
    sent.iter()
        .filter(|s| s.msg_id == 253)
        .map(|s| {
            let t = &s.payload[1..51];
            String::from_utf8_lossy(t).trim_end_matches('\0').to_owned()
        })
        .collect()
}

fn active_rig() -> Rig {
    let mut r = Rig::new();
    r.setup(API, KEY, 0);
    assert!(r.core.signing().is_active());
    r
}

#[test]
fn without_a_key_unsigned_frames_pass_and_signed_ones_are_dropped() {
    let mut r = Rig::new();
    let unsigned = r.frame(255, &arm(), false);
    let (ok, sent) = r.poll(&[(GCS, unsigned)]);
    assert_eq!(ok, vec![true]);
    assert_eq!(acks(&sent), 1, "answered on the link it came from");
    assert!(sent.iter().all(|s| s.signed.is_none()), "nothing is signed");
    // A signature that cannot be checked is not trusted (and not obeyed).
    let n = r.veh.commands.len();
    let signed = r.frame(255, &Payload::from_raw(21, &[1, 1]), true);
    let (ok, _) = r.poll(&[(GCS, signed)]);
    assert_eq!(ok, vec![false]);
    assert_eq!(r.veh.commands.len(), n);
    let rx = r.rx(GCS);
    assert_eq!(
        (rx.signed_dropped, rx.frames),
        (1, 1),
        "a framing-level drop, as before"
    );
}

#[test]
fn setup_is_obeyed_only_on_the_trusted_link_and_then_every_frame_is_signed() {
    let mut r = Rig::new();
    let sent = r.setup(GCS, KEY, 0);
    assert!(!r.core.signing().is_active());
    assert_eq!(r.rx(GCS).setup_refused, 1);
    assert!(
        texts(&sent)
            .iter()
            .any(|t| t.contains("not the trusted setup link"))
    );
    let sent = r.setup(API, KEY, 0);
    assert!(r.core.signing().is_active());
    assert!(texts(&sent).iter().any(|t| t.contains("key set")));
    assert!(!sent.is_empty());
    assert!(
        sent.iter().all(|s| s.signed == Some(Verdict::Valid)),
        "every frame after the key is set is signed and verifies: {sent:?}"
    );
    // Timestamps: at least the wall clock, one per frame sent.
    assert!(r.core.signing().timestamp() >= timestamp_from_unix_us(WALL_US));
}

#[test]
fn signing_required_refuses_unsigned_commands_off_the_trusted_link_without_an_ack() {
    let mut r = active_rig();
    let before = r.veh.commands.len();
    let f = r.frame(255, &arm(), false);
    let (ok, sent) = r.poll(&[(GCS, f.clone())]);
    assert_eq!(ok, vec![false], "a refused sender does not become a peer");
    assert_eq!(acks(&sent), 0, "refused frames are dropped, not answered");
    assert_eq!(r.veh.commands.len(), before, "vehicle untouched");
    assert_eq!(r.rx(GCS).refused_unsigned, 1);
    assert!(texts(&sent).iter().any(|t| t.contains("unsigned")));
    // Again: counted, but the operator text is rate-limited.
    let f2 = r.frame(255, &arm(), false);
    let (_, sent) = r.poll(&[(GCS, f2)]);
    assert_eq!(r.rx(GCS).refused_unsigned, 2);
    assert!(texts(&sent).is_empty());
    // MAV_SIGN_CFG 1: the trusted link still takes unsigned frames (PX4's USB).
    let f = r.frame(255, &arm(), false);
    let (ok, sent) = r.poll(&[(API, f)]);
    assert_eq!((ok, acks(&sent)), (vec![true], 1));
    assert_eq!(r.rx(API).unsigned_accepted, 1);
}

#[test]
fn signed_commands_are_accepted_and_bad_or_replayed_ones_refused() {
    let mut r = active_rig();
    let good = r.frame(255, &arm(), true);
    let (ok, sent) = r.poll(&[(GCS, good.clone())]);
    assert_eq!((ok, acks(&sent)), (vec![true], 1));
    assert_eq!(r.rx(GCS).signed_ok, 1);
    let n = r.veh.commands.len();
    // The exact bytes again: a replay.
    let (ok, sent) = r.poll(&[(GCS, good)]);
    assert_eq!((ok, acks(&sent)), (vec![false], 0));
    assert_eq!(r.rx(GCS).refused_replay, 1);
    assert_eq!(r.veh.commands.len(), n);
    // A flipped signature bit.
    let mut bad = r.frame(255, &arm(), true);
    let last = bad.len() - 1;
    bad[last] ^= 0x01;
    let (ok, _) = r.poll(&[(GCS, bad)]);
    assert_eq!(ok, vec![false]);
    assert_eq!(r.rx(GCS).refused_bad_signature, 1);
    // A new stream from more than a minute ago.
    r.client_ts = r.core.signing().timestamp() - 6_000_002;
    let stale = r.frame(42, &arm(), true);
    let (ok, _) = r.poll(&[(GCS, stale)]);
    assert_eq!(ok, vec![false]);
    assert_eq!(r.rx(GCS).refused_stale, 1);
    assert_eq!(r.rx(GCS).signing_refused(), 3);
}

#[test]
fn policy_follows_mav_sign_cfg_at_once_and_radio_status_always_passes() {
    let mut r = active_rig();
    // 2: always required, even on the trusted link — so the change itself must be signed.
    r.set_param(API, 255, "MAV_SIGN_CFG", 2, true);
    let f = r.frame(255, &arm(), false);
    let (ok, _) = r.poll(&[(API, f)]);
    assert_eq!(ok, vec![false]);
    assert_eq!(r.rx(API).refused_unsigned, 1);
    let radio = r.frame(
        255,
        &Payload::from_raw(109, &[0, 0, 0, 0, 0, 0, 0, 0, 50]),
        false,
    );
    let (ok, _) = r.poll(&[(GCS, radio)]);
    assert_eq!(
        ok,
        vec![true],
        "RADIO_STATUS is accepted unsigned (PX4, ArduPilot)"
    );
    // 0: optional, unsigned and signed both accepted on every link.
    r.set_param(GCS, 255, "MAV_SIGN_CFG", 0, true);
    let unsigned = r.frame(255, &arm(), false);
    let signed = r.frame(255, &arm(), true);
    let (ok, sent) = r.poll(&[(GCS, unsigned), (GCS, signed)]);
    assert_eq!(
        (ok, acks(&sent)),
        (vec![true, true], 2),
        "the second is a re-ACKed retry"
    );
    // Even optional signing never obeys a signature that fails (pymavlink would).
    let mut bad = r.frame(255, &arm(), true);
    let at = bad.len() - 2;
    bad[at] ^= 0x80;
    let (ok, _) = r.poll(&[(API, bad)]);
    assert_eq!(ok, vec![false]);
    assert_eq!(r.rx(API).refused_bad_signature, 1);
}

#[test]
fn an_all_zero_key_disables_signing() {
    let mut r = active_rig();
    // Under MAV_SIGN_CFG 1 the trusted link may send it unsigned.
    let sent = r.setup(API, [0; 32], 0);
    assert!(!r.core.signing().is_active());
    assert!(texts(&sent).iter().any(|t| t.contains("disabled")));
    let f = r.frame(255, &arm(), false);
    let (ok, sent) = r.poll(&[(GCS, f)]);
    assert_eq!((ok, acks(&sent)), (vec![true], 1));
    assert!(sent.iter().all(|s| s.signed.is_none()));
}

#[test]
fn key_and_timestamp_persist_every_minute_and_never_go_back_across_restarts() {
    let dir = std::env::temp_dir().join(format!("airball-sec-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = path_for_params(&dir.join("params.toml"));
    let (store, load) = SigningStore::open(&path);
    let mut r = Rig::with_store(store, load.stored());
    r.core.save_signing().unwrap();
    assert!(!path.exists(), "no key, no file");
    r.setup(API, KEY, 0);
    let saved = |p: &std::path::Path| super::signing_store::load_file(p).unwrap();
    assert_eq!(saved(&path).key, SecretKey::new(KEY), "saved at setup");
    let t0 = saved(&path).timestamp;
    // Within the minute: no save; after a minute of wall time: saved.
    r.veh.snap.unix_time_us = Some(WALL_US + 30_000_000);
    r.poll(&[]);
    assert_eq!(saved(&path).timestamp, t0);
    r.veh.snap.unix_time_us = Some(WALL_US + 61_000_000);
    r.poll(&[]);
    let t1 = saved(&path).timestamp;
    assert!(t1 >= timestamp_from_unix_us(WALL_US + 61_000_000));
    // Frames sent since then move the clock on; shutdown saves it.
    for _ in 0..10 {
        r.poll(&[]);
    }
    r.core.save_signing().unwrap();
    let t_end = r.core.signing().timestamp();
    assert_eq!(saved(&path).timestamp, t_end);
    // Restart with the wall clock stepped back an hour: the timestamp still does not go back.
    let (store, load) = SigningStore::open(&path);
    let mut again = Rig::with_store(store, load.stored());
    again.veh.snap.unix_time_us = Some(WALL_US - 3_600_000_000);
    again.poll(&[]);
    assert!(again.core.signing().is_active(), "key survives the restart");
    assert!(again.core.signing().timestamp() >= t_end);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sysid_enforce_refuses_foreign_writes_but_not_reads() {
    let mut r = Rig::new();
    r.set_param(GCS, 255, "SYSID_ENFORCE", 1, false);
    let n = r.veh.commands.len();
    let f = r.frame(42, &arm(), false);
    let (ok, sent) = r.poll(&[(GCS, f)]);
    assert_eq!(
        ok,
        vec![true],
        "admitted (signing), then refused as a write"
    );
    assert_eq!(acks(&sent), 0);
    assert_eq!(r.veh.commands.len(), n);
    assert_eq!(r.rx(GCS).refused_foreign_system, 1);
    // Reads still work for the foreign system.
    let list = r.frame(42, &Payload::from_raw(21, &[1, 1]), false);
    let (_, mut sent) = r.poll(&[(GCS, list)]);
    sent.extend(r.poll(&[]).1);
    assert!(sent.iter().any(|s| s.msg_id == 22), "PARAM_VALUEs stream");
    // Its heartbeat does not keep the datalink-loss failsafe quiet; SYSID_MYGCS's does.
    let hb = r.frame(42, &gcs_heartbeat(), false);
    r.poll(&[(GCS, hb)]);
    assert!(r.veh.gcs_heartbeats.is_empty());
    let hb = r.frame(255, &gcs_heartbeat(), false);
    r.poll(&[(GCS, hb)]);
    assert_eq!(r.veh.gcs_heartbeats.len(), 1);
    // SYSID_MYGCS = 42 takes effect at once: 42 may command, 255 may not.
    r.set_param(API, 255, "SYSID_MYGCS", 42, false);
    let f = r.frame(42, &arm(), false);
    let (_, sent) = r.poll(&[(GCS, f)]);
    assert_eq!(acks(&sent), 1);
    let f = r.frame(255, &arm(), false);
    let (_, sent) = r.poll(&[(API, f)]);
    assert_eq!(acks(&sent), 0, "enforcement covers the API link too");
    assert_eq!(r.rx(API).refused_foreign_system, 1);
    // The vehicle's own system id (a companion component) is always allowed.
    let f = r.frame(1, &arm(), false);
    let (_, sent) = r.poll(&[(API, f)]);
    assert_eq!(acks(&sent), 1);
    // A read-only command from a foreign system is answered.
    let mut w = Writer::default();
    for v in [148.0f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] {
        w.f32(v);
    }
    w.u16(512).u8(1).u8(1).u8(0);
    let req = r.frame(7, &Payload::from_raw(76, &w.0), false);
    let (_, sent) = r.poll(&[(GCS, req)]);
    assert_eq!(acks(&sent), 1, "REQUEST_MESSAGE is a read");
}

#[test]
fn one_datagram_dispatches_at_most_the_frame_cap() {
    let mut r = Rig::new();
    let mut d = Vec::new();
    for _ in 0..200 {
        d.extend(r.frame(255, &gcs_heartbeat(), false));
    }
    let (ok, _) = r.poll(&[(GCS, d)]);
    assert_eq!(ok, vec![true]);
    let rx = r.rx(GCS);
    assert_eq!((rx.frames, rx.shed, rx.datagrams), (200, 72, 1));
    assert_eq!(r.veh.gcs_heartbeats.len(), 128);
}

/// (link, name, value) of every NAMED_VALUE_INT sent in `polls` empty polls.
fn named_values(r: &mut Rig, polls: usize) -> Vec<(usize, String, i32)> {
    let mut got = Vec::new();
    for _ in 0..polls {
        let (_, sent) = r.poll(&[]);
        for s in sent.iter().filter(|s| s.msg_id == 252) {
            let name = String::from_utf8_lossy(&s.payload[8..18])
                .trim_end_matches('\0')
                .to_owned();
            got.push((s.link, name, Reader(&s.payload).i32(4)));
        }
    }
    got
}

#[test]
fn refusals_of_parameters_and_commands_are_in_the_health_report_on_every_link() {
    let mut r = Rig::new();
    r.set_param(GCS, 255, "NO_SUCH_PARAM", 1, false);
    let mut w = Writer::default();
    for v in [0.0f32; 7] {
        w.f32(v);
    }
    // MAV_CMD 31000 (a user command) is implemented by nobody.
    w.u16(31000).u8(1).u8(1).u8(0);
    let f = r.frame(255, &Payload::from_raw(76, &w.0), false);
    r.poll(&[(API, f)]);
    let got = named_values(&mut r, 300);
    let has = |l, n: &str, v| got.iter().any(|g| g.0 == l && g.1 == n && g.2 == v);
    for link in [GCS, API] {
        assert!(
            has(link, "PRM_REFUSE", 1) && has(link, "CMD_UNSUP", 1),
            "{got:?}"
        );
        assert!(
            has(link, "SP_REFUSE", 0) && has(link, "MIS_REFUSE", 0),
            "{got:?}"
        );
    }
}

#[test]
fn loop_health_goes_out_as_named_value_ints_once_a_second() {
    let mut r = active_rig();
    r.veh.snap.controller.deadline_misses = 3;
    let f = r.frame(255, &arm(), false);
    r.poll(&[(GCS, f)]);
    let got = named_values(&mut r, 300);
    let has = |l, n: &str, v| got.iter().any(|g| g.0 == l && g.1 == n && g.2 == v);
    assert!(has(GCS, "DL_MISS", 3), "{got:?}");
    assert!(has(GCS, "SG_UNSIGN", 1) && has(GCS, "SG_REFUSE", 1));
    assert!(has(API, "SG_REFUSE", 0) && !got.iter().any(|g| g.0 == API && g.1 == "SG_UNSIGN"));
    assert!(has(GCS, "RX_DGRAM", 1));
    let per_link = got
        .iter()
        .filter(|g| g.0 == GCS && g.1 == "DL_MISS")
        .count();
    assert_eq!(per_link, 1, "300 polls × 4 ms = 1.2 s: one report");
}

#[test]
fn a_pymavlink_signed_command_is_verified_and_obeyed() {
    // COMMAND_LONG ARM from 255/190 signed by pymavlink 2.4.50 with key 0, 1, …, 31, link id 3,
    // timestamp 0x12_3456_789A.
    let hex = "fd20010001ffbe4c00000000803f000000000000000000000000000000000000000000000000900101\
               01a79a039b785634120011fb5a54df74";
    let bytes: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    let stored = super::signing_store::StoredSigning {
        key: SecretKey::new(std::array::from_fn(|i| i as u8)),
        timestamp: 0,
        loose_permissions: false,
    };
    let mut r = Rig::with_clock(SigningStore::disabled(), stored, None);
    let (ok, sent) = r.poll(&[(GCS, bytes.clone())]);
    assert_eq!(ok, vec![true], "{:?}", r.rx(GCS));
    assert_eq!(acks(&sent), 1);
    assert_eq!(r.rx(GCS).signed_ok, 1);
}

/// Signing cost per frame (run with `--ignored --nocapture`; a measurement, not a check).
#[test]
#[ignore]
fn signing_cost_per_frame() {
    let key = SecretKey::new(KEY).unwrap();
    let p = arm();
    let n = 200_000u32;
    let mut buf = Vec::with_capacity(300);
    let t = std::time::Instant::now();
    for i in 0..n {
        encode_v2(&mut buf, i as u8, 1, 1, &p);
    }
    let plain = t.elapsed().as_nanos() as f64 / f64::from(n);
    let t = std::time::Instant::now();
    for i in 0..n {
        encode_v2_signed(&mut buf, i as u8, 1, 1, &p, &key, 0, u64::from(i));
    }
    let signed = t.elapsed().as_nanos() as f64 / f64::from(n);
    let mut s = Signing::with_key(Some(key), 0);
    let frames: Vec<Vec<u8>> = (0..n)
        .map(|i| {
            let mut b = Vec::new();
            encode_v2_signed(&mut b, 0, 255, 190, &p, &key, 0, u64::from(i) + 1);
            b
        })
        .collect();
    let t = std::time::Instant::now();
    for f in &frames {
        parse_frames(f, |r| {
            let p = r.unwrap();
            let v = s.verify(255, 190, p.signed_bytes, &p.trailer.unwrap());
            assert_eq!(v, Verdict::Valid);
        });
    }
    let verify = t.elapsed().as_nanos() as f64 / f64::from(n);
    println!(
        "COMMAND_LONG frame: encode {plain:.0} ns, encode+sign {signed:.0} ns, parse+verify {verify:.0} ns"
    );
}
