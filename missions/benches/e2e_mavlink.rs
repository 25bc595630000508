//! End-to-end speed: a 300 s thesis maneuver flown through both processes over MAVLink.
//!
//! `cargo bench -p missions --bench e2e_mavlink` runs `airball fly benches/thesis_300s.toml
//! --speed-factor max` (the release `airball`, `airball-sitl` and `airball-autopilot`: build
//! the last two first with `cargo build --release -p sitl -p autopilot`) several times and
//! prints, per run and as the median: sim time, wall time and the real-time factor of the
//! mission, the lockstep exchanges, the wall time per exchange and its split into the
//! autopilot's turn (frame written → reply read, as the simulator sees it) and the simulator's
//! turn (reply read → next frame written), and the ground-station gate's holds. The target is
//! ≥ 200× real time (GitHub issue 7; DESIGN §8 puts the bound in the exchange).
//!
//! Options after `--`: `--runs N` (default 3), `--mission FILE`, `--instance I` (default 79),
//! `--keep` (keep the run directories), and anything after `--fly` is passed to `airball fly`
//! (e.g. `--fly --spin-us 0` to measure both processes blocking instead of spinning first).
//!
//! Not part of the test suite: it measures the machine as much as the code. Run it on an idle
//! machine, or with the other load `nice`d, and compare medians.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const AIRBALL: &str = env!("CARGO_BIN_EXE_airball");
/// The real-time factor the issue asks for.
const TARGET_RTF: f64 = 200.0;

/// What one run measured.
#[derive(Debug, Clone, Default)]
struct Run {
    pass: bool,
    mission_sim_s: f64,
    mission_wall_s: f64,
    rtf: f64,
    process_wall_s: f64,
    exchanges: u64,
    sitl_summary: String,
    gate_held_s: f64,
    gate_escapes: u64,
    /// CPU time of `airball fly` and its children (all three processes) [s].
    cpu_s: f64,
}

struct Options {
    runs: usize,
    mission: PathBuf,
    instance: u16,
    keep: bool,
    fly_args: Vec<String>,
}

fn options() -> Options {
    let mut o = Options {
        runs: 3,
        mission: Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/thesis_300s.toml"),
        instance: 79,
        keep: false,
        fly_args: Vec::new(),
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--runs" => o.runs = args.next().and_then(|v| v.parse().ok()).unwrap_or(3),
            "--mission" => o.mission = args.next().map(PathBuf::from).unwrap_or(o.mission),
            "--instance" => o.instance = args.next().and_then(|v| v.parse().ok()).unwrap_or(79),
            "--keep" => o.keep = true,
            // `cargo bench` appends `--bench` after our own arguments: not for `airball fly`.
            "--fly" => o.fly_args = args.by_ref().filter(|a| a != "--bench").collect(),
            // `cargo bench` passes `--bench`; filters are not used here.
            _ => {}
        }
    }
    o
}

/// The number just before `key` in `text` (`"75000"` for `"exchanges,"` in
/// `"..., 75000 exchanges, ..."`).
fn number_before(text: &str, key: &str) -> Option<f64> {
    let i = text.find(key)?;
    text[..i].split_whitespace().last()?.parse().ok()
}

/// CPU time [s] of this process's waited-for children so far: `cutime + cstime` of
/// `/proc/self/stat` (fields 16 and 17, after the parenthesised command name), in clock ticks
/// of USER_HZ = 100 (the value on every mainstream Linux configuration). 0 where unreadable.
fn children_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
        return 0.0;
    };
    // After the name: state is field 3, so cutime (16) and cstime (17) are at 13 and 14.
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(13) + ticks(14)) / 100.0
}

fn fly(o: &Options, k: usize) -> Run {
    let bin = Path::new(AIRBALL).parent().unwrap().to_path_buf();
    for name in ["airball-sitl", "airball-autopilot"] {
        assert!(
            bin.join(name).is_file(),
            "{} is missing: run `cargo build --release -p sitl -p autopilot` first",
            bin.join(name).display()
        );
    }
    let out = std::env::temp_dir().join(format!("airball-bench-e2e-{}-{k}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let gcs = format!("127.0.0.1:{}", 14450 + o.instance);
    let cpu0 = children_cpu_s();
    let t = Instant::now();
    let status = Command::new(AIRBALL)
        .arg("fly")
        .arg(&o.mission)
        .args(["--speed-factor", "max", "--seed", "1", "--quiet"])
        .args(["--instance", &o.instance.to_string(), "--gcs-remote", &gcs])
        .arg("--out")
        .arg(&out)
        .args(&o.fly_args)
        .env("AIRBALL_BIN_DIR", &bin)
        .output()
        .unwrap();
    let process_wall_s = t.elapsed().as_secs_f64();
    let cpu_s = children_cpu_s() - cpu0;
    if !status.status.success() {
        eprintln!(
            "run {k}: airball fly exited {:?}\n{}",
            status.status.code(),
            String::from_utf8_lossy(&status.stdout)
        );
    }
    let run: serde_json::Value = std::fs::read_to_string(out.join("run.json"))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default();
    let stats = &run["stats"];
    let sitl_log = std::fs::read_to_string(out.join("airball-sitl.log")).unwrap_or_default();
    let summary = sitl_log
        .lines()
        .find_map(|l| l.strip_prefix("airball-sitl: summary: "))
        .unwrap_or("")
        .to_string();
    let r = Run {
        pass: run["pass"] == true,
        mission_sim_s: stats["mission_sim_s"].as_f64().unwrap_or(0.0),
        mission_wall_s: stats["mission_wall_s"].as_f64().unwrap_or(0.0),
        rtf: stats["mission_speed"].as_f64().unwrap_or(0.0),
        process_wall_s,
        exchanges: number_before(&summary, "exchanges,").unwrap_or(0.0) as u64,
        gate_held_s: run["gate_held_wall_s"].as_f64().unwrap_or(0.0),
        gate_escapes: run["gate_escapes"].as_u64().unwrap_or(0),
        sitl_summary: summary,
        cpu_s,
    };
    if !o.keep {
        let _ = std::fs::remove_dir_all(&out);
    } else {
        println!("run {k}: kept {}", out.display());
    }
    r
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

fn main() {
    let o = options();
    println!(
        "e2e_mavlink: {} at --speed-factor max, {} run(s), instance {}, load average {}",
        o.mission.display(),
        o.runs,
        o.instance,
        std::fs::read_to_string("/proc/loadavg")
            .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
            .unwrap_or_else(|_| "?".into())
    );
    let mut runs = Vec::new();
    for k in 0..o.runs {
        let r = fly(&o, k);
        // The mission's share of the exchanges: its sim time at the default 250 Hz exchange
        // rate (the simulator's count covers the whole run, take-off and landing included).
        let per_exchange_us = r.mission_wall_s * 1e6 / (r.mission_sim_s * 250.0).max(1.0);
        println!(
            "run {k}: {} mission {:.1} s sim in {:.2} s wall = {:.0}× real time \
             ({:.1} µs wall per exchange at 250 Hz; whole run {:.1} s incl. start, take-off, \
             landing, report; {} exchanges in all, {:.2} s CPU of the three processes = \
             {:.1} µs per exchange); gate held {:.3} s, escapes {}",
            if r.pass { "PASS" } else { "FAIL" },
            r.mission_sim_s,
            r.mission_wall_s,
            r.rtf,
            per_exchange_us,
            r.process_wall_s,
            r.exchanges,
            r.cpu_s,
            r.cpu_s * 1e6 / (r.exchanges.max(1) as f64),
            r.gate_held_s,
            r.gate_escapes
        );
        println!("        simulator: {}", r.sitl_summary);
        runs.push(r);
    }
    let rtf = median(runs.iter().map(|r| r.rtf).collect());
    let wall = median(runs.iter().map(|r| r.mission_wall_s).collect());
    let sim = median(runs.iter().map(|r| r.mission_sim_s).collect());
    println!(
        "median: {sim:.1} s sim in {wall:.2} s wall = {rtf:.0}× real time (target ≥ {TARGET_RTF:.0}×: {}); \
         {}/{} runs passed the mission's tolerances",
        if rtf >= TARGET_RTF { "met" } else { "NOT met" },
        runs.iter().filter(|r| r.pass).count(),
        runs.len()
    );
}
