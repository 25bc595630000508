//! Stable replay of the HIL ingress fuzz corpus (`fuzz/corpus/sitl_hil_ingress`, plus
//! `fuzz/artifacts-regressions/sitl_hil_ingress`) through the same harness the cargo-fuzz target
//! runs (`sitl::server::ingress::fuzz_hil`), and a bounded, seeded random mutation smoke test.
//!
//! The harness panics on any broken invariant (frame counters, non-finite physics, output that
//! does not parse back, a link that no longer answers); these tests add corpus-level checks.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mavlink_ext::airball::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, HIL_ACTUATOR_CONTROLS_DATA, HilActuatorControlsFlags,
    MavCmd, MavMessage, MavModeFlag,
};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use sitl::server::codec::FrameWriter;
use sitl::server::ingress::fuzzing::{Chunk, encode_chunks, split_chunks};
use sitl::server::ingress::{HilFuzzReport, fuzz_hil};

const TARGET: &str = "sitl_hil_ingress";

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

/// Every corpus and regression file of the target, sorted, with its name.
fn inputs() -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for dir in ["corpus", "artifacts-regressions"] {
        let Ok(entries) = std::fs::read_dir(fuzz_dir().join(dir).join(TARGET)) else {
            continue;
        };
        for e in entries {
            let p = e.expect("directory entry").path();
            if p.is_file() {
                let name = format!(
                    "{dir}/{}",
                    p.file_name().expect("file name").to_string_lossy()
                );
                out.push((name, std::fs::read(&p).expect("readable corpus file")));
            }
        }
    }
    out.sort();
    out
}

fn run(name: &str, data: &[u8]) -> HilFuzzReport {
    match std::panic::catch_unwind(|| fuzz_hil(data)) {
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
fn hil_corpus_replays_cleanly() {
    let files = inputs();
    assert!(
        files.len() >= 5,
        "expected the committed HIL corpus, found {}",
        files.len()
    );
    let (mut steps, mut frames, mut bad) = (0, 0, 0);
    for (name, data) in &files {
        let r = run(name, data);
        if name.contains("/capture_") {
            steps += r.steps;
            frames += r.frames;
            bad += r.link.bad_frames();
        }
    }
    // Captured autopilot traffic (the `capture_*` seeds): lockstep exchanges, and nothing
    // the parser rejects. (The `cov_*` inputs from fuzz runs are anything but clean.)
    assert!(steps > 100, "lockstep steps in the corpus: {steps}");
    assert!(frames > steps, "frames {frames} steps {steps}");
    assert!(bad * 10 < frames, "bad frames {bad} of {frames}");
}

fn msg_bytes(msgs: &[MavMessage]) -> Vec<u8> {
    let mut w = FrameWriter::new(1, 1);
    for m in msgs {
        w.push(m);
    }
    w.out
}

fn controls(time_usec: u64, armed: bool, throttle: f32) -> MavMessage {
    MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec,
        controls: [throttle; 16],
        mode: if armed {
            MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
        } else {
            MavModeFlag::empty()
        },
        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
    })
}

#[test]
fn harness_steps_acks_and_survives_garbage() {
    let hello = msg_bytes(&[
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavlink_version: 3,
            ..Default::default()
        }),
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            ..Default::default()
        }),
    ]);
    let step = msg_bytes(&[controls(0, true, 0.8)]);
    let mut corrupt = step.clone();
    corrupt[20] ^= 0xFF;
    let garbage = [0xFDu8, 0xF0, 0, 0, 0, 1];
    let chunks = [
        Chunk {
            freewheel_periods: 2,
            seal: false,
            reconnect: false,
            data: &hello,
        },
        Chunk {
            freewheel_periods: 0,
            seal: false,
            reconnect: false,
            data: &step,
        },
        Chunk {
            freewheel_periods: 0,
            seal: false,
            reconnect: false,
            data: &garbage,
        },
        Chunk {
            freewheel_periods: 0,
            seal: false,
            reconnect: false,
            data: &step,
        },
        Chunk {
            freewheel_periods: 0,
            seal: false,
            reconnect: false,
            data: &corrupt,
        },
        Chunk {
            freewheel_periods: 1,
            seal: false,
            reconnect: true,
            data: &[],
        },
    ];
    let input = encode_chunks(&chunks);
    assert_eq!(split_chunks(&input), chunks, "chunk format round trip");
    let r = fuzz_hil(&input);
    // hello (2), two steps, then the probe's command and controls.
    assert_eq!(r.frames, 2 + 2 + 2, "{r:?}");
    assert_eq!(r.steps, 2 + 1, "{r:?}");
    // REQUEST_MESSAGE unsupported + the probe's accepted SET_MESSAGE_INTERVAL.
    assert_eq!(r.acks, 2, "{r:?}");
    // The truncated garbage frame held the next step back until resync dropped it.
    assert_eq!(r.link.truncated, 1, "{r:?}");
    assert_eq!(r.link.crc_errors, 1, "{r:?}");
    // 2 freewheel + 2 lockstep + 1 after the reconnect + 1 probe period, 4 ms each.
    assert_eq!(r.periods, 6, "{r:?}");
    assert_eq!(r.sim_time_us, 6 * 4000);
    // Sealing repairs the corrupted frame: it then steps.
    let sealed = encode_chunks(&[Chunk {
        seal: true,
        ..chunks[4]
    }]);
    assert_eq!(fuzz_hil(&sealed).steps, 1 + 1);
}

/// Byte-level and chunk-level mutations (a small stand-in for libFuzzer's).
fn mutate(rng: &mut SmallRng, base: &[u8], other: &[u8]) -> Vec<u8> {
    let mut v = base.to_vec();
    for _ in 0..rng.gen_range(1..=6) {
        let len = v.len();
        match rng.gen_range(0..8) {
            0 if len > 0 => {
                let i = rng.gen_range(0..len);
                v[i] ^= 1 << rng.gen_range(0..8);
            }
            1 => {
                let i = rng.gen_range(0..=len);
                let n = rng.gen_range(1..16);
                let bytes: Vec<u8> = (0..n).map(|_| rng.r#gen()).collect();
                v.splice(i..i, bytes);
            }
            2 if len > 1 => {
                let a = rng.gen_range(0..len);
                let b = (a + rng.gen_range(1..64)).min(len);
                v.drain(a..b);
            }
            3 if !other.is_empty() => {
                let a = rng.gen_range(0..other.len());
                let b = (a + rng.gen_range(1..256)).min(other.len());
                let i = rng.gen_range(0..=len);
                v.splice(i..i, other[a..b].iter().copied());
            }
            _ => {
                // One chunk's bytes changed and sealed, so the change passes the CRC check
                // and reaches the ingress (e.g. extreme actuator values, odd commands).
                let chunks = split_chunks(&v);
                if chunks.is_empty() {
                    continue;
                }
                let k = rng.gen_range(0..chunks.len());
                let mut data = chunks[k].data.to_vec();
                if !data.is_empty() {
                    let i = rng.gen_range(0..data.len());
                    data[i] = rng.r#gen();
                }
                let mut all = chunks.clone();
                all[k] = Chunk {
                    seal: true,
                    data: &data,
                    ..chunks[k]
                };
                v = encode_chunks(&all);
            }
        }
    }
    v.truncate(16 * 1024);
    v
}

#[test]
fn hil_random_mutants_keep_the_invariants() {
    let files = inputs();
    assert!(!files.is_empty());
    let mut rng = SmallRng::seed_from_u64(0x51_7100);
    let t0 = Instant::now();
    let mut runs = 0;
    while runs < 5000 && t0.elapsed() < Duration::from_secs(5) {
        let a = &files[rng.gen_range(0..files.len())].1;
        let b = &files[rng.gen_range(0..files.len())].1;
        let input = mutate(&mut rng, a, b);
        run(&format!("mutant #{runs}"), &input);
        runs += 1;
    }
    eprintln!("{runs} mutants in {:.2} s", t0.elapsed().as_secs_f64());
    assert!(runs >= 50, "only {runs} mutants ran");
}
