//! Stable replay of the fuzz corpora (`fuzz/corpus/`, `fuzz/artifacts-regressions/`) through the
//! same harnesses the cargo-fuzz targets run (`autopilot::link::fuzzing`), plus a bounded,
//! seeded random mutation smoke test so CI exercises more than the fixed files.
//!
//! The harnesses panic on any broken invariant (counters that do not add up, output that does
//! not frame, a core that stops answering); these tests add corpus-level checks on top.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use autopilot::link::fuzzing::{
    GcsIngressReport, Record, encode_records, gcs_ingress, plant_decode, split_records,
};
use autopilot::link::wire::{Payload, encode_v2};
use mavlink_ext::airball::{COMMAND_LONG_DATA, HEARTBEAT_DATA, MavCmd, MavMessage, MavType};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

/// Every file of `target`'s corpus and regression directory, sorted, with its name.
fn inputs(target: &str) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for dir in ["corpus", "artifacts-regressions"] {
        let d = fuzz_dir().join(dir).join(target);
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries {
            let p = e.expect("directory entry").path();
            if p.is_file() {
                let name = format!(
                    "{dir}/{target}/{}",
                    p.file_name().expect("file name").to_string_lossy()
                );
                out.push((name, std::fs::read(&p).expect("readable corpus file")));
            }
        }
    }
    out.sort();
    out
}

/// Run `f` on `data`, naming the input if it panics.
fn run<R>(name: &str, data: &[u8], f: impl Fn(&[u8]) -> R) -> R {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(data))) {
        Ok(r) => r,
        Err(e) => {
            let msg = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            panic!("fuzz input {name} ({} bytes) failed: {msg}", data.len())
        }
    }
}

#[test]
fn gcs_corpus_replays_cleanly() {
    let files = inputs("autopilot_gcs_ingress");
    assert!(
        files.len() >= 10,
        "expected the committed GCS corpus (fuzz/corpus/autopilot_gcs_ingress), found {} files",
        files.len()
    );
    let mut total = GcsIngressReport::default();
    for (name, data) in &files {
        let r = run(name, data, gcs_ingress);
        if !name.contains("/capture_") {
            // Fuzz-run inputs (`cov_*`) and regressions: the harness's invariants suffice.
            continue;
        }
        total.datagrams += r.datagrams;
        total.valid_datagrams += r.valid_datagrams;
        total.sent += r.sent;
        total.rx.frames += r.rx.frames;
        total.rx.ignored += r.rx.ignored;
    }
    // The captured client traffic is mostly valid: the seeds are not a pile of garbage.
    assert!(
        total.valid_datagrams * 2 > total.datagrams,
        "corpus mostly valid datagrams: {total:?}"
    );
    assert!(
        total.sent > total.datagrams,
        "the core answered and streamed: {total:?}"
    );
    // Signed MAVLink 2 frames (pymavlink with a key) are part of the captured traffic.
    let signed = files
        .iter()
        .filter(|(name, _)| name.contains("/capture_"))
        .flat_map(|(_, d)| split_records(d))
        .filter(|r| matches!(r.data, [0xFD, _, flags, ..] if flags & 1 != 0))
        .count();
    assert!(signed >= 3, "signed datagrams in the corpus: {signed}");
}

#[test]
fn plant_corpus_replays_cleanly() {
    let files = inputs("autopilot_plant_decode");
    assert!(files.len() >= 3, "plant corpus: {} files", files.len());
    let mut accepted = 0;
    for (name, data) in &files {
        accepted += run(name, data, plant_decode).accepted;
    }
    assert!(
        accepted > 100,
        "the captured stream converts: {accepted} samples"
    );
}

fn frame(sys: u8, comp: u8, msg: &MavMessage) -> Vec<u8> {
    let mut out = Vec::new();
    encode_v2(&mut out, 0, sys, comp, &Payload::from_message(msg));
    out
}

#[test]
fn harness_counts_and_survives_garbage_and_commands() {
    let hb = frame(
        255,
        190,
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            mavlink_version: 3,
            ..Default::default()
        }),
    );
    let arm = frame(
        255,
        190,
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    );
    let mut bad = arm.clone();
    let n = bad.len();
    bad[n - 1] ^= 0x5A;
    let mut two = hb.clone();
    two.extend_from_slice(&arm);
    let garbage = [0xFDu8, 0xFF, 0x00, 0x01, 0xFE, 0x07];
    let records = [
        Record {
            link: 0,
            seal: false,
            end_poll: false,
            advance_us: 0,
            data: &hb,
        },
        Record {
            link: 1,
            seal: false,
            end_poll: true,
            advance_us: 0,
            data: &bad,
        },
        Record {
            link: 0,
            seal: false,
            end_poll: true,
            advance_us: 16_000,
            data: &garbage,
        },
        Record {
            link: 1,
            seal: false,
            end_poll: true,
            advance_us: 1_000,
            data: &two,
        },
        Record {
            link: 0,
            seal: false,
            end_poll: true,
            advance_us: 961_000,
            data: &[],
        },
    ];
    let input = encode_records(&records);
    assert_eq!(split_records(&input), records, "record format round trip");
    let r = gcs_ingress(&input);
    assert_eq!(r.datagrams, 5 + 2, "5 records + 2 probes");
    assert_eq!(r.valid_datagrams, 2 + 2);
    // hb, hb+arm, the two probes.
    assert_eq!(r.rx.frames, 5);
    assert!(r.rx.bad_crc >= 1 && r.rx.malformed >= 1, "{:?}", r.rx);
    // Sealing repairs the bad CRC: the frame is then delivered.
    let sealed = encode_records(&[Record {
        seal: true,
        ..records[1]
    }]);
    assert_eq!(gcs_ingress(&sealed).rx.frames, 1 + 2);
}

/// A seeded byte-level and record-level mutator (a small stand-in for libFuzzer's).
struct Mutator {
    rng: SmallRng,
    /// Inputs are [`split_records`] records (GCS); otherwise a seal byte and a stream (plant).
    records: bool,
}

impl Mutator {
    fn mutate(&mut self, base: &[u8], other: &[u8]) -> Vec<u8> {
        let mut v = base.to_vec();
        for _ in 0..self.rng.gen_range(1..=6) {
            let len = v.len();
            match self.rng.gen_range(0..9) {
                0 if len > 0 => {
                    let i = self.rng.gen_range(0..len);
                    v[i] ^= 1 << self.rng.gen_range(0..8);
                }
                1 if len > 0 => {
                    let i = self.rng.gen_range(0..len);
                    v[i] = [0x00, 0xFF, 0xFD, 0xFE, 0x7F, 0x80][self.rng.gen_range(0..6)];
                }
                2 => {
                    let i = self.rng.gen_range(0..=len);
                    let n = self.rng.gen_range(1..16);
                    let bytes: Vec<u8> = (0..n).map(|_| self.rng.r#gen()).collect();
                    v.splice(i..i, bytes);
                }
                3 if len > 1 => {
                    let a = self.rng.gen_range(0..len);
                    let b = (a + self.rng.gen_range(1..64)).min(len);
                    v.drain(a..b);
                }
                4 if !other.is_empty() => {
                    let a = self.rng.gen_range(0..other.len());
                    let b = (a + self.rng.gen_range(1..256)).min(other.len());
                    let i = self.rng.gen_range(0..=len);
                    v.splice(i..i, other[a..b].iter().copied());
                }
                _ if self.records => v = self.mutate_record(&v),
                _ if len > 1 => {
                    // Seal and change one stream byte, to get past the CRC check.
                    v[0] |= 1;
                    let i = self.rng.gen_range(1..len);
                    v[i] = self.rng.r#gen();
                }
                _ => {}
            }
        }
        v.truncate(16 * 1024);
        v
    }

    /// Change one record's payload bytes and seal it, so the mutation reaches the handlers
    /// behind the CRC check; sometimes change its op byte instead.
    fn mutate_record(&mut self, input: &[u8]) -> Vec<u8> {
        let recs = split_records(input);
        if recs.is_empty() {
            return input.to_vec();
        }
        let k = self.rng.gen_range(0..recs.len());
        let mut data = recs[k].data.to_vec();
        if !data.is_empty() {
            // Past the 10-byte v2 header when there is one: payload and ids.
            let i = self.rng.gen_range(0..data.len());
            data[i] = self.rng.r#gen();
        }
        let mut rec = recs[k];
        rec.data = &data;
        rec.seal = true;
        if self.rng.gen_bool(0.2) {
            rec.link ^= 1;
            rec.advance_us = [0, 4_000, 100_000, 961_000][self.rng.gen_range(0..4)];
        }
        let mut all = recs.clone();
        all[k] = rec;
        encode_records(&all)
    }
}

/// Mutate corpus inputs for a bounded time; every mutant must pass the harness.
fn smoke(target: &str, seed: u64, budget: Duration, max_runs: usize, f: impl Fn(&[u8])) {
    let files = inputs(target);
    assert!(!files.is_empty(), "{target}: no corpus");
    let mut m = Mutator {
        rng: SmallRng::seed_from_u64(seed),
        records: target == "autopilot_gcs_ingress",
    };
    let t0 = Instant::now();
    let mut runs = 0;
    while runs < max_runs && t0.elapsed() < budget {
        let a = &files[m.rng.gen_range(0..files.len())].1;
        let b = &files[m.rng.gen_range(0..files.len())].1;
        let input = m.mutate(a, b);
        run(
            &format!("{target} mutant #{runs} (seed {seed})"),
            &input,
            &f,
        );
        runs += 1;
    }
    eprintln!(
        "{target}: {runs} mutants in {:.2} s",
        t0.elapsed().as_secs_f64()
    );
    assert!(runs >= 50, "{target}: only {runs} mutants ran");
}

#[test]
fn gcs_random_mutants_keep_the_invariants() {
    smoke(
        "autopilot_gcs_ingress",
        0xA1B0,
        Duration::from_secs(5),
        20_000,
        |d| {
            gcs_ingress(d);
        },
    );
}

#[test]
fn plant_random_mutants_keep_the_invariants() {
    smoke(
        "autopilot_plant_decode",
        0xA1B1,
        Duration::from_secs(2),
        10_000,
        |d| {
            plant_decode(d);
        },
    );
}
