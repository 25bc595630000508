//! Issue 16 against the real `airball` binary and the mission parser: every numeric flag and
//! mission field outside its range is refused at start with exit status 2 and a message naming
//! it and the range (before: `duration_s = 1e300` flew 0.007 s and exited 3 with `"error":
//! null`; `--setpoint-rate 1e-300` and the like were accepted as "positive").

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const AIRBALL: &str = env!("CARGO_BIN_EXE_airball");

fn scratch() -> PathBuf {
    let d = std::env::temp_dir().join(format!("airball-input-bounds-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("scratch directory");
    d
}

/// `airball ARGS` with no binaries to start, so nothing is ever flown by these tests.
fn airball(args: &[&str]) -> Output {
    Command::new(AIRBALL)
        .args(args)
        .env("AIRBALL_BIN_DIR", scratch().join("no-binaries-here"))
        .output()
        .expect("run airball")
}

fn hover() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/maneuvers/hover.toml")
}

fn expect_usage(args: &[&str], needles: &[&str]) {
    let o = airball(args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{args:?}: stderr lacks {n:?}: {stderr}");
    }
}

#[test]
fn out_of_range_flags_exit_2_naming_flag_and_range() {
    let m = hover();
    expect_usage(
        &["fly", m, "--hover-height", "1e300"],
        &["--hover-height", "100"],
    );
    expect_usage(&["fly", m, "--hover-hold", "1e300"], &["--hover-hold"]);
    expect_usage(
        &["fly", m, "--setpoint-rate", "1e-300"],
        &["--setpoint-rate", "1..=1000"],
    );
    expect_usage(&["fly", m, "--lookahead-ms", "1e9"], &["--lookahead-ms"]);
    expect_usage(&["fly", m, "--hover-height", "-1"], &["--hover-height"]);
    expect_usage(
        &["fly", m, "--speed-factor", "1e-300"],
        &["--speed-factor", "0.001..=10000"],
    );
    expect_usage(
        &["fly", m, "--spin-us", "18446744073709551615"],
        &["--spin-us"],
    );
    expect_usage(&["sim", "--speed-factor", "1e300"], &["--speed-factor"]);
    expect_usage(&["batch", m, "--runs", "2000000"], &["--runs"]);
    expect_usage(&["batch", m, "--jobs", "5000"], &["--jobs"]);
    expect_usage(
        &["batch", m, "--min-pass-rate", "nan"],
        &["--min-pass-rate"],
    );
}

fn mission_with(dir: &Path, name: &str, segment: &str) -> PathBuf {
    let text = format!(
        "name = \"{name}\"\ndescription = \"bounds\"\nreproduces = \"issue 16\"\n[tolerance]\nposition_max_m = 0.05\nattitude_max_deg = 1.0\n\n\
         [[segment]]\n{segment}\n"
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("write the mission");
    path
}

#[test]
fn a_mission_duration_of_1e300_is_refused_at_parse_by_fly_and_batch() {
    let dir = scratch();
    let path = mission_with(&dir, "forever", "duration_s = 1e300\nprofile = \"hold\"");
    let p = path.to_str().unwrap();
    let out = dir.join("run").display().to_string();
    expect_usage(
        &["fly", p, "--out", &out],
        &["segment[0].duration_s", "0.01..=86400", "1e300"],
    );
    let bout = dir.join("batch").display().to_string();
    expect_usage(
        &["batch", p, "--runs", "1", "--out", &bout],
        &["segment[0].duration_s", "0.01..=86400"],
    );
}

#[test]
fn every_bounded_mission_field_is_named_when_out_of_range() {
    let dir = scratch();
    let cases = [
        (
            "duration_s = 1e-300\nprofile = \"hold\"",
            "segment[0].duration_s",
        ),
        (
            "duration_s = 5\nprofile = \"smooth\"\nposition_ned_m = [1e9, 0, 0]",
            "segment[0].position_ned_m[0]",
        ),
        (
            "duration_s = 5\nprofile = \"smooth\"\nspin = { axis = \"z\", rate_dps = 1e6 }",
            "segment[0].spin.rate_dps",
        ),
        (
            "duration_s = 5\nprofile = \"hold\"\ntolerance = { settle_s = 1e300 }",
            "segment[0].tolerance.settle_s",
        ),
        (
            "duration_s = 5\nprofile = \"hold\"\ntolerance = { position_max_m = 1e300 }",
            "segment[0].tolerance.position_max_m",
        ),
        (
            "duration_s = 5\nprofile = \"smooth\"\nattitude = { about = \"x\", rotate_deg = 1e300 }",
            "segment[0].attitude.rotate_deg",
        ),
        (
            "duration_s = 50000\nprofile = \"hold\"\n\n[[segment]]\nduration_s = 50000\nprofile = \"hold\"",
            "segment[1].duration_s",
        ),
    ];
    for (k, (segment, field)) in cases.iter().enumerate() {
        let path = mission_with(&dir, &format!("case{k}"), segment);
        let e = missions::Mission::load(&path).expect_err(field).to_string();
        assert!(e.contains(field), "case {k}: {e}");
        assert!(e.contains("must be within"), "case {k}: {e}");
    }
}
