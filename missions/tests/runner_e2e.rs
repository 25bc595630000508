//! `airball fly` end to end with the real `airball-sitl` and `airball-autopilot` (instance 85).
//!
//! The binaries are looked up next to the `airball` binary under test (`target/<profile>/`):
//! `cargo test --workspace` builds them; for this crate alone run
//! `cargo build -p sitl -p autopilot` first.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use missions::report::read_log;
use missions::runner::tlog::parse_tlog;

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
fn fly_hover_through_both_processes_passes_and_writes_the_run_directory() {
    let bin = binaries();
    let out = std::env::temp_dir().join(format!("airball-e2e-hover-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mission = concat!(env!("CARGO_MANIFEST_DIR"), "/maneuvers/hover.toml");
    let o = Command::new(AIRBALL)
        .args([
            "fly",
            mission,
            "--instance",
            "85",
            "--speed-factor",
            "10",
            "--seed",
            "1",
            "--quiet",
        ])
        // The GCS link to a port of its own, so no ground station on 14550 hears the test.
        .args(["--gcs-remote", "127.0.0.1:14535", "--out"])
        .arg(&out)
        .env("AIRBALL_BIN_DIR", &bin)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let logs = ["airball-sitl.log", "airball-autopilot.log"]
        .map(|f| std::fs::read_to_string(out.join(f)).unwrap_or_default())
        .join("\n----\n");
    assert_eq!(o.status.code(), Some(0), "{stdout}\n{stderr}\n{logs}");
    assert!(stdout.contains("hover: PASS"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["pass"], true);
    let rows = read_log(out.join("log.csv")).unwrap();
    assert!(rows.len() >= 30 * 45, "{} rows", rows.len());
    assert!(
        rows.iter().all(|r| r.thrust_1_n.is_finite()),
        "rotor data logged"
    );
    let tlog = parse_tlog(&std::fs::read(out.join("api.tlog")).unwrap()).unwrap();
    assert!(tlog.records.len() > 1000);
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert!(
        run["stats"]["max_setpoint_gap_s"].as_f64().unwrap() < 0.5,
        "{run}"
    );
    let _ = std::fs::remove_dir_all(&out);
}
