//! `airball batch` and `airball batch-merge` through the real binary: a small hover campaign,
//! the same campaign in two shards merged (byte-identical files), and a deliberately failing
//! variation (mass +60 %) caught by the mission file's own tolerances.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Longest a CLI call may take (the campaigns here fly a few minutes of sim time).
const TIMEOUT: Duration = Duration::from_secs(120);

fn hover() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("maneuvers/hover.toml")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("airball-batch-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Run `airball ARGS`, killed after [`TIMEOUT`].
fn airball(args: &[&str]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_airball"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("airball starts");
    let t0 = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if t0.elapsed() > TIMEOUT {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "airball {args:?} took over {TIMEOUT:?}\n{}",
                String::from_utf8_lossy(&out.stdout)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn read(dir: &Path, file: &str) -> Vec<u8> {
    std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(file).display()))
}

#[test]
fn hover_campaign_sharded_and_merged_equals_unsharded() {
    let mission = hover();
    let mission = mission.to_str().expect("utf-8 path");
    let whole = scratch("whole");
    let common = ["--runs", "4", "--seed", "5", "--no-land", "--quiet"];
    let mut args = vec!["batch", mission, "--jobs", "2", "--out"];
    args.push(whole.to_str().expect("path"));
    args.extend(common);
    let o = airball(&args);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(0), "{out}");
    assert!(out.contains("4/4 runs passed"), "{out}");
    assert!(out.contains("real time per core"), "{out}");

    let table = String::from_utf8(read(&whole, "results.csv")).expect("utf-8");
    let rows: Vec<&str> = table.lines().collect();
    assert_eq!(rows.len(), 5, "header + 4 runs:\n{table}");
    assert!(rows[0].starts_with("run,sim_seed,mass_scale"));
    for (k, row) in rows[1..].iter().enumerate() {
        assert!(row.starts_with(&format!("{k},")), "run order: {row}");
        assert!(row.contains(",true,"), "run {k} passes: {row}");
    }
    let svg = String::from_utf8(read(&whole, "errors.svg")).expect("utf-8");
    assert!(svg.contains("<svg") && svg.contains("pos_max_mm"));

    // The same campaign as two shards in one directory (single-threaded, as on two nodes).
    let parts = scratch("parts");
    for k in ["0/2", "1/2"] {
        let mut args = vec!["batch", mission, "--jobs", "1", "--shard", k, "--out"];
        args.push(parts.to_str().expect("path"));
        args.extend(common);
        let o = airball(&args);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    }
    assert!(parts.join("shard-0000-of-0002.csv").exists());
    assert!(
        !parts.join("results.csv").exists(),
        "a shard writes a partial result only"
    );
    let merged = scratch("merged");
    let o = airball(&[
        "batch-merge",
        parts.to_str().expect("path"),
        "--out",
        merged.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    for file in [
        "results.csv",
        "summary.md",
        "summary.json",
        "errors.svg",
        "campaign.json",
    ] {
        assert!(
            read(&whole, file) == read(&merged, file),
            "{file} differs between the unsharded and the merged campaign"
        );
    }

    // An incomplete set of shards is refused.
    std::fs::remove_file(parts.join("shard-0001-of-0002.json")).expect("remove");
    let o = airball(&["batch-merge", parts.to_str().expect("path")]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("missing"), "{}", text(&o));
    for d in [whole, parts, merged] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn sixty_percent_heavier_fails_the_hover_tolerance() {
    let mission = hover();
    let dir = scratch("heavy");
    let o = airball(&[
        "batch",
        mission.to_str().expect("path"),
        "--runs",
        "2",
        "--vary",
        "none",
        "mass=+60%",
        "--no-land",
        "--quiet",
        "--out",
        dir.to_str().expect("path"),
    ]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(1), "below --min-pass-rate 1: {out}");
    assert!(out.contains("0/2 runs passed"), "{out}");
    let table = String::from_utf8(read(&dir, "results.csv")).expect("utf-8");
    for row in table.lines().skip(1) {
        assert!(row.contains(",1.6,"), "mass scale recorded: {row}");
        assert!(row.contains(",false,"), "fails: {row}");
        assert!(row.contains("max position error"), "reason: {row}");
    }
    // The same campaign accepted with a lower bar on the pass rate.
    let o = airball(&[
        "batch",
        mission.to_str().expect("path"),
        "--runs",
        "1",
        "--vary",
        "none",
        "mass=+60%",
        "--no-land",
        "--quiet",
        "--min-pass-rate",
        "0",
        "--out",
        dir.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_arguments_are_usage_errors() {
    for args in [
        &["batch", "x.toml", "--shard", "2/2"][..],
        &["batch", "x.toml", "--runs", "0"][..],
    ] {
        let o = airball(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
    }
    let o = airball(&[
        "batch",
        hover().to_str().expect("path"),
        "--vary",
        "wings=5%",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("unknown parameter"), "{}", text(&o));
}
