//! `airball fly` end to end with the real `airball-sitl` and `airball-autopilot`, each test on
//! an instance leased with all its ports free (`missions::runner::ports::PortLease`).
//!
//! The binaries are looked up next to the `airball` binary under test (`target/<profile>/`):
//! `cargo test --workspace` builds them; for this crate alone run
//! `cargo build -p sitl -p autopilot` first.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use missions::report::read_log;
use missions::runner::ports::{PortLease, Ports, lease_pool};
use missions::runner::tlog::parse_tlog;

const AIRBALL: &str = env!("CARGO_BIN_EXE_airball");

/// A leased instance (ports no other test run holds and nothing else has bound), held until
/// the returned lease drops.
fn lease() -> PortLease {
    Ports::lease(lease_pool(), &[]).expect("an instance with all its ports free")
}

/// The lease's own GCS port (14450+i), so no ground station on 14550 hears the test.
fn gcs_remote(lease: &PortLease) -> String {
    format!("127.0.0.1:{}", lease.ports.gcs_isolated())
}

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
    let lease = lease();
    let (instance, gcs) = (lease.ports.instance.to_string(), gcs_remote(&lease));
    let out = std::env::temp_dir().join(format!("airball-e2e-hover-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mission = concat!(env!("CARGO_MANIFEST_DIR"), "/maneuvers/hover.toml");
    let o = Command::new(AIRBALL)
        .args([
            "fly",
            mission,
            "--instance",
            &instance,
            "--speed-factor",
            "10",
            "--seed",
            "1",
            "--quiet",
        ])
        // The GCS link to a port of its own, so no ground station on 14550 hears the test.
        .args(["--gcs-remote", &gcs, "--out"])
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

/// PIDs of the processes whose parent is `parent` (from /proc).
fn children_of(parent: u32) -> Vec<(i32, String)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // "pid (comm) state ppid ...": comm may hold spaces, so split after the last ')'.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let mut rest = stat[close + 1..].split_whitespace();
        let (state, ppid) = (rest.next(), rest.next().and_then(|p| p.parse::<u32>().ok()));
        if ppid == Some(parent) && state != Some("Z") {
            out.push((pid, stat[open + 1..close].to_string()));
        }
    }
    out
}

fn alive(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            s.rfind(')')
                .is_some_and(|i| !s[i + 1..].trim_start().starts_with('Z'))
        })
        .unwrap_or(false)
}

#[test]
fn a_runner_killed_with_sigkill_takes_its_simulator_and_autopilot_with_it() {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;
    let bin = binaries();
    let lease = lease();
    let (instance, gcs) = (lease.ports.instance.to_string(), gcs_remote(&lease));
    let out = std::env::temp_dir().join(format!("airball-e2e-sigkill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mission = concat!(env!("CARGO_MANIFEST_DIR"), "/maneuvers/hover.toml");
    let mut runner = Command::new(AIRBALL)
        .args([
            "fly",
            mission,
            "--instance",
            &instance,
            "--speed-factor",
            "1",
        ])
        .args(["--quiet", "--gcs-remote", &gcs, "--out"])
        .arg(&out)
        .env("AIRBALL_BIN_DIR", &bin)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Both children up (the autopilot is started once the simulator listens).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let kids = loop {
        let kids = children_of(runner.id());
        if kids.len() >= 2 || std::time::Instant::now() > deadline {
            break kids;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert_eq!(kids.len(), 2, "{kids:?}");
    std::thread::sleep(std::time::Duration::from_millis(500));
    kill(Pid::from_raw(runner.id() as i32), Signal::SIGKILL).unwrap();
    runner.wait().unwrap();
    // SIGINT from the kernel (PR_SET_PDEATHSIG): each shuts down cleanly within its grace.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while kids.iter().any(|&(pid, _)| alive(pid)) && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let left: Vec<_> = kids
        .iter()
        .filter(|&&(pid, _)| alive(pid))
        .cloned()
        .collect();
    for &(pid, _) in &left {
        // Ours (children of the runner we started): do not leave them behind on failure.
        let _ = kill(Pid::from_raw(pid), Signal::SIGKILL);
    }
    assert!(
        left.is_empty(),
        "still running after the runner died: {left:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}
