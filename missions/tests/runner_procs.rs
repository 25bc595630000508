//! Child processes and the `airball` binary: SIGINT-then-SIGKILL stops, readiness, and the
//! command's exit statuses and clean shutdown (Ctrl-C, a dying child, missing binaries) with
//! stand-in `airball-sitl` / `airball-autopilot` shell scripts. Instances 86–88.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use missions::Mission;
use missions::report::{LogRow, LogSample, LogWriter};
use missions::runner::ports::{Ports, lease_pool};
use missions::runner::procs::{ChildProcess, ProcessGroup};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

const AIRBALL: &str = env!("CARGO_BIN_EXE_airball");

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("airball-procs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn alive(pid: i32) -> bool {
    // Signal 0 checks existence; a zombie still counts, so also look at its state.
    kill(Pid::from_raw(pid), None).is_ok()
        && std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|s| !s.contains(") Z "))
            .unwrap_or(false)
}

fn script(dir: &Path, name: &str, body: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
    let _ = Command::new("chmod").arg("+x").arg(&path).status();
    path
}

#[test]
fn stop_sends_sigint_then_kills_a_child_that_ignores_it() {
    let dir = temp_dir("stop");
    let polite = script(&dir, "polite", "echo listening; exec sleep 30");
    let stubborn = script(
        &dir,
        "stubborn",
        "trap '' INT; echo ready; while true; do sleep 1; done",
    );
    let mut a = ChildProcess::spawn("polite", &polite, &[], &dir.join("polite.log")).unwrap();
    let mut b = ChildProcess::spawn("stubborn", &stubborn, &[], &dir.join("stubborn.log")).unwrap();
    a.wait_ready("listening", Duration::from_secs(10), &|| false)
        .unwrap();
    b.wait_ready("ready", Duration::from_secs(10), &|| false)
        .unwrap();
    assert!(a.exited().is_none() && b.exited().is_none());
    // SIGINT ended it, not the SIGKILL that follows the 5 s grace (the status says which; how
    // soon depends on the machine's load).
    let status = a.stop(Duration::from_secs(5)).unwrap();
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(status.signal(), Some(2), "{status}");
    let t = Instant::now();
    let status = b.stop(Duration::from_millis(300)).unwrap();
    assert!(t.elapsed() >= Duration::from_millis(300));
    assert_eq!(
        status.signal(),
        Some(9),
        "SIGKILL after the grace period: {status}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn readiness_fails_when_the_child_exits_and_the_group_stops_all_on_drop() {
    let dir = temp_dir("group");
    let dies = script(&dir, "dies", "echo 'bad airframe' >&2; exit 4");
    let mut p = ChildProcess::spawn("dies", &dies, &[], &dir.join("dies.log")).unwrap();
    let err = p
        .wait_ready("listening", Duration::from_secs(10), &|| false)
        .unwrap_err();
    assert!(
        err.contains("dies exited") && err.contains("bad airframe"),
        "{err}"
    );

    let sleeper = script(&dir, "sleeper", "echo $$ > \"$1\"; exec sleep 30");
    let pid_file = dir.join("sleeper.pid");
    let pid = {
        let mut group = ProcessGroup::new();
        let c = ChildProcess::spawn(
            "sleeper",
            &sleeper,
            &[pid_file.display().to_string()],
            &dir.join("s.log"),
        )
        .unwrap();
        let pid = c.pid() as i32;
        group.push(c);
        let deadline = Instant::now() + Duration::from_secs(10);
        while !pid_file.exists() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(alive(pid));
        pid
    }; // dropped here
    assert!(!alive(pid), "the group's Drop stopped its child");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Stand-in binaries that print their ready line, note their PID and wait.
fn fake_bin_dir(dir: &Path, autopilot_body: &str) -> PathBuf {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    script(
        &bin,
        "airball-sitl",
        &format!(
            "echo $$ > {}/sitl.pid\necho \"airball-sitl listening\"\nexec sleep 60",
            dir.display()
        ),
    );
    script(
        &bin,
        "airball-autopilot",
        &format!(
            "echo $$ > {}/autopilot.pid\necho \"airball-autopilot 0.1\"\n{autopilot_body}",
            dir.display()
        ),
    );
    bin
}

fn read_pid(path: &Path) -> i32 {
    std::fs::read_to_string(path)
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

#[test]
fn ctrl_c_stops_fly_and_both_children() {
    let dir = temp_dir("ctrlc");
    let bin = fake_bin_dir(&dir, "exec sleep 60");
    let mission = concat!(env!("CARGO_MANIFEST_DIR"), "/maneuvers/hover.toml");
    let out = dir.join("run");
    // `airball fly` binds the instance's API and truth ports itself: a leased instance.
    let lease = Ports::lease(lease_pool(), &[]).expect("an instance with all its ports free");
    let instance = lease.ports.instance.to_string();
    let child = Command::new(AIRBALL)
        .args(["fly", mission, "--instance", &instance, "--out"])
        .arg(&out)
        .env("AIRBALL_BIN_DIR", &bin)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !dir.join("autopilot.pid").exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let (sitl, ap) = (
        read_pid(&dir.join("sitl.pid")),
        read_pid(&dir.join("autopilot.pid")),
    );
    assert!(alive(sitl) && alive(ap));
    kill(Pid::from_raw(child.id() as i32), Signal::SIGINT).unwrap();
    let output = child.wait_with_output().unwrap();
    let status = output.status;
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(!alive(sitl) && !alive(ap), "children stopped");
    // The run directory has what a run killed early can have.
    for f in [
        "mission.toml",
        "run.json",
        "airball-sitl.log",
        "airball-autopilot.log",
        "api.tlog",
        "log.csv",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["error"], "interrupted");
    assert_eq!(run["instance"], lease.ports.instance);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_dying_autopilot_ends_fly_with_its_log_and_stops_the_simulator() {
    let dir = temp_dir("dies");
    let bin = fake_bin_dir(&dir, "sleep 1; echo 'panic: estimator diverged'; exit 101");
    let mission = concat!(env!("CARGO_MANIFEST_DIR"), "/maneuvers/hover.toml");
    let lease = Ports::lease(lease_pool(), &[]).expect("an instance with all its ports free");
    let instance = lease.ports.instance.to_string();
    let output = Command::new(AIRBALL)
        .args(["fly", mission, "--instance", &instance, "--quiet", "--out"])
        .arg(dir.join("run"))
        .env("AIRBALL_BIN_DIR", &bin)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("airball-autopilot exited") && stderr.contains("estimator diverged"),
        "{stderr}"
    );
    assert!(!alive(read_pid(&dir.join("sitl.pid"))));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fly_reports_missing_binaries_bad_missions_and_bad_arguments() {
    let dir = temp_dir("args");
    let mission = concat!(env!("CARGO_MANIFEST_DIR"), "/maneuvers/hover.toml");
    let run = |args: &[&str], bin_dir: &Path| {
        Command::new(AIRBALL)
            .args(args)
            .env("AIRBALL_BIN_DIR", bin_dir)
            .output()
            .unwrap()
    };
    let out = dir.join("run").display().to_string();
    let o = run(
        &["fly", mission, "--instance", "88", "--out", &out],
        &dir.join("nowhere"),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3));
    assert!(
        stderr.contains("airball-sitl not found")
            && stderr.contains("cargo build -p sitl -p autopilot"),
        "{stderr}"
    );

    let o = run(&["fly", "no/such/mission.toml"], &dir);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3));
    assert!(stderr.contains("no/such/mission.toml"), "{stderr}");

    for bad in [
        vec!["fly"],
        vec!["fly", mission, "--speed-factor", "-2"],
        vec!["fly", mission, "--instance", "300"],
        vec!["fly", mission, "--lookahead-ms", "-1"],
        vec!["warp"],
    ] {
        let o = run(&bad, &dir);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{bad:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run directory as `airball fly` leaves it, with a log `error_m` off the reference.
fn synthetic_run(dir: &Path, error_m: f64) {
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/maneuvers/translate_x.toml");
    std::fs::copy(src, dir.join("mission.toml")).unwrap();
    let mission = Mission::load(src).unwrap();
    let mut w = LogWriter::create(dir.join("log.csv")).unwrap();
    for k in 0..=(mission.duration() * 50.0) as usize {
        let t = k as f64 / 50.0;
        let r = mission.reference_at(t);
        let row = LogRow::from(&LogSample {
            t_s: t,
            p_ref_ned: r.p_ned,
            q_ref_ned_frd: r.q_ned_frd,
            p_ned: r.p_ned + nalgebra::Vector3::new(0.0, error_m, 0.0),
            v_ned: r.v_ned,
            q_ned_frd: r.q_ned_frd,
            omega_frd: r.omega_frd,
            p_sp_ned: r.p_ned,
            q_sp_wxyz: [r.q_ned_frd.w, r.q_ned_frd.i, r.q_ned_frd.j, r.q_ned_frd.k],
            thrust_n: [12.21; 6],
            rpm: [2637.0; 6],
            shaft_rad: [0.0; 6],
        });
        w.write(&row).unwrap();
    }
    w.flush().unwrap();
}

#[test]
fn report_rebuilds_the_report_and_exits_by_pass_or_fail() {
    let good = temp_dir("report-good");
    synthetic_run(&good, 0.002);
    let o = Command::new(AIRBALL)
        .arg("report")
        .arg(&good)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("translate_x: PASS"), "{stdout}");
    for f in [
        "summary.md",
        "summary.json",
        "position.svg",
        "shaft_angles.svg",
    ] {
        assert!(good.join(f).exists(), "{f}");
    }
    let bad = temp_dir("report-bad");
    synthetic_run(&bad, 0.08);
    let o = Command::new(AIRBALL)
        .arg("report")
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("FAIL"));
    let o = Command::new(AIRBALL)
        .arg("report")
        .arg(bad.join("missing"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3));
    let _ = std::fs::remove_dir_all(&good);
    let _ = std::fs::remove_dir_all(&bad);
}
