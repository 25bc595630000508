//! `airball fly` at `--speed-factor max` through the simulator's sim-time gate (on a leased instance):
//! the short version of `benches/e2e_mavlink.rs`. It asserts the flight and the bookkeeping
//! the benchmark reads, nothing about speed (that depends on the machine).
//!
//! The binaries are looked up next to the `airball` binary under test (`target/<profile>/`):
//! `cargo test --workspace` builds them; for this crate alone run
//! `cargo build -p sitl -p autopilot` first.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use missions::runner::ports::{Ports, lease_pool};

const AIRBALL: &str = env!("CARGO_BIN_EXE_airball");

fn binaries() -> PathBuf {
    let dir = Path::new(AIRBALL).parent().unwrap().to_path_buf();
    for name in ["airball-sitl", "airball-autopilot"] {
        assert!(
            dir.join(name).is_file(),
            "{} is missing: run `cargo build -p sitl -p autopilot` (same profile) first",
            dir.join(name).display()
        );
    }
    dir
}

#[test]
fn a_maneuver_at_max_speed_passes_through_the_gate_and_reports_the_exchange() {
    let bin = binaries();
    // An instance leased with all its ports free, held for the test.
    let lease = Ports::lease(lease_pool(), &[]).expect("an instance with all its ports free");
    let instance = lease.ports.instance.to_string();
    let gcs = format!("127.0.0.1:{}", lease.ports.gcs_isolated());
    let out = std::env::temp_dir().join(format!("airball-e2e-max-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mission = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/maneuvers/translate_and_roll.toml"
    );
    let o = Command::new(AIRBALL)
        .args([
            "fly",
            mission,
            "--instance",
            &instance,
            "--speed-factor",
            "max",
        ])
        .args(["--seed", "2", "--quiet", "--gcs-remote", &gcs, "--out"])
        .arg(&out)
        .env("AIRBALL_BIN_DIR", &bin)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let sitl_log = std::fs::read_to_string(out.join("airball-sitl.log")).unwrap_or_default();
    let ap_log = std::fs::read_to_string(out.join("airball-autopilot.log")).unwrap_or_default();
    assert_eq!(o.status.code(), Some(0), "{stdout}\n{sitl_log}\n{ap_log}");
    assert!(stdout.contains("translate_and_roll: PASS"), "{stdout}");
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["lockstep_gate"], true);
    // The gate was in force: the simulator was started with it and reported.
    assert!(run["gate_held_wall_s"].as_f64().is_some(), "{run}");
    // The gate keeps the vehicle within its 30 ms lead of the setpoint stream, except after
    // an escape (the station held it past GATE_ESCAPE of wall time: a stalled machine), which
    // is counted.
    assert!(
        run["stats"]["max_setpoint_gap_s"].as_f64().unwrap() < 0.1
            || run["gate_escapes"].as_u64().unwrap() > 0,
        "{run}"
    );
    let speed = run["stats"]["mission_speed"].as_f64().unwrap();
    assert!(speed.is_finite() && speed > 0.0, "{run}");
    // The simulator's summary carries the round-trip split the benchmark prints.
    let summary = sitl_log
        .lines()
        .find(|l| l.contains("summary:"))
        .unwrap_or_else(|| panic!("no summary in\n{sitl_log}"));
    assert!(
        summary.contains("autopilot turn p50/p90/p99/max"),
        "{summary}"
    );
    assert!(summary.contains("gate holds"), "{summary}");
    assert!(summary.contains("stalls 0,"), "{summary}");
    let _ = std::fs::remove_dir_all(&out);
}
