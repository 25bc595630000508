//! The three commands: `sim`, `fly`, `report`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context as _, bail};

use super::cli::{FlyArgs, ProcessArgs, SimArgs, Speed};
use super::flight::{Flight, FlightConfig, FlightError, FlightStats};
use super::gate::Gate;
use super::link::Links;
use super::ports::Ports;
use super::procs::{AUTOPILOT_BIN, ChildProcess, ProcessGroup, SITL_BIN, locate_binary};
use super::progress::Progress;
use super::recorder::RunLog;
use super::tlog::TlogWriter;
use crate::Mission;
use crate::report::{Summary, read_log, write_report};

/// What the simulator prints when it listens.
const SITL_READY: &str = "listening";
/// What the autopilot prints when it started.
const AUTOPILOT_READY: &str = "airball-autopilot";
/// Wall time for each process to come up.
const READY_TIMEOUT: Duration = Duration::from_secs(20);

/// Days since 1970-01-01 → (year, month, day), proleptic Gregorian (H. Hinnant,
/// "chrono-Compatible Low-Level Date Algorithms", `civil_from_days`).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// `YYYYMMDD-HHMMSS` (UTC) of a UNIX time [s].
pub fn utc_timestamp(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let secs = unix_s % 86_400;
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

/// Default run directory name: `<mission>-<UTC timestamp>`.
pub fn run_dir_name(mission: &str, unix_s: u64) -> String {
    let safe: String = mission
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{safe}-{}", utc_timestamp(unix_s))
}

fn unix_s() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Arguments of `airball-sitl`; `gate` is the ground station's end of the sim-time gate.
fn sitl_args(procs: &ProcessArgs, speed: Speed, gate: Option<std::net::SocketAddr>) -> Vec<String> {
    let mut a = vec![
        "--instance".into(),
        procs.instance.to_string(),
        "--speed-factor".into(),
        speed.to_string(),
        // Stop with us even if we are killed with SIGKILL (no Drop runs then).
        "--parent-pid".into(),
        std::process::id().to_string(),
    ];
    if let Some(seed) = procs.seed {
        a.extend(["--seed".into(), seed.to_string()]);
    }
    if let Some(f) = &procs.airframe {
        a.extend(["--airframe".into(), f.display().to_string()]);
    }
    if let Some(g) = gate {
        a.extend(["--gate".into(), g.to_string()]);
    }
    a.extend(["--spin-us".into(), procs.spin_us_at(speed).to_string()]);
    a.extend(procs.sitl_args.iter().cloned());
    a
}

/// Arguments of `airball-autopilot`.
fn autopilot_args(
    procs: &ProcessArgs,
    speed: Speed,
    params: &Path,
    gcs_remote: Option<String>,
) -> Vec<String> {
    let mut a = vec![
        "--instance".into(),
        procs.instance.to_string(),
        "--params".into(),
        params.display().to_string(),
        "--parent-pid".into(),
        std::process::id().to_string(),
    ];
    if let Some(g) = gcs_remote {
        a.extend(["--gcs-remote".into(), g]);
    }
    a.extend([
        "--plant-spin-us".into(),
        procs.spin_us_at(speed).to_string(),
    ]);
    a.extend(procs.autopilot_args.iter().cloned());
    a
}

/// Start the simulator, then the autopilot, each waited for until it says it is ready;
/// children go into `group`.
fn start_stack(
    group: &mut ProcessGroup,
    dir: &Path,
    sitl: Vec<String>,
    autopilot: Vec<String>,
    interrupted: &AtomicBool,
) -> anyhow::Result<()> {
    let sitl_exe = locate_binary(SITL_BIN).map_err(anyhow::Error::msg)?;
    let ap_exe = locate_binary(AUTOPILOT_BIN).map_err(anyhow::Error::msg)?;
    let stop = || interrupted.load(Ordering::Relaxed);
    let p = ChildProcess::spawn(SITL_BIN, &sitl_exe, &sitl, &dir.join("airball-sitl.log"))
        .with_context(|| format!("starting {}", sitl_exe.display()))?;
    group
        .push(p)
        .wait_ready(SITL_READY, READY_TIMEOUT, &stop)
        .map_err(anyhow::Error::msg)?;
    let log = dir.join("airball-autopilot.log");
    let p = ChildProcess::spawn(AUTOPILOT_BIN, &ap_exe, &autopilot, &log)
        .with_context(|| format!("starting {}", ap_exe.display()))?;
    group
        .push(p)
        .wait_ready(AUTOPILOT_READY, READY_TIMEOUT, &stop)
        .map_err(anyhow::Error::msg)?;
    Ok(())
}

/// `airball sim`: both processes for a ground station until Ctrl-C (`interrupted`).
pub fn sim(args: &SimArgs, interrupted: &AtomicBool) -> anyhow::Result<()> {
    let ports = Ports::new(args.procs.instance);
    let dir = args
        .dir
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/sim-{}", ports.instance)));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let params = args
        .procs
        .params
        .clone()
        .unwrap_or_else(|| dir.join("params.toml"));
    // No --gcs-remote: the GCS link goes to 14550 as PX4's does, where QGroundControl listens.
    let mut group = ProcessGroup::new();
    start_stack(
        &mut group,
        &dir,
        sitl_args(&args.procs, args.speed_factor, None),
        autopilot_args(&args.procs, args.speed_factor, &params, None),
        interrupted,
    )?;
    let i = ports.instance;
    println!(
        "Air-Ball SITL instance {i} running at speed factor {} (system id {}).\n\
         \x20 QGroundControl:  listens on UDP {} by default (autopilot GCS link from 127.0.0.1:{})\n\
         \x20 MAVProxy:        mavproxy.py --master=udpin:127.0.0.1:{}\n\
         \x20 MAVSDK:          udpin://0.0.0.0:{}   (API link, from 127.0.0.1:{})\n\
         \x20 pymavlink:       mavutil.mavlink_connection(\"udpin:127.0.0.1:{}\")\n\
         \x20 ground truth:    UDP 127.0.0.1:{} (HIL_STATE_QUATERNION, ODOMETRY)\n\
         \x20 logs, params:    {}\n\
         Ctrl-C stops both.",
        args.speed_factor,
        ports.system_id(),
        ports.gcs_default(),
        ports.gcs_local(),
        ports.gcs_default(),
        ports.api_remote(),
        ports.api_local(),
        ports.api_remote(),
        ports.truth_udp(),
        dir.display(),
    );
    while !interrupted.load(Ordering::Relaxed) {
        if let Some((p, status)) = group.first_exited() {
            // A Ctrl-C reaches the children too; give our handler the moment it needs.
            std::thread::sleep(Duration::from_millis(200));
            if interrupted.load(Ordering::Relaxed) {
                break;
            }
            bail!("{} exited ({status}):\n{}", p.name(), p.log_tail(20));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    for (name, status) in group.stop_all() {
        match status {
            Some(s) => println!("{name} stopped ({s})"),
            None => println!("{name} could not be reaped"),
        }
    }
    Ok(())
}

/// What `airball fly` produced.
#[derive(Debug)]
pub struct FlyResult {
    /// Run directory.
    pub dir: PathBuf,
    /// Report statistics (None when nothing was logged).
    pub summary: Option<Summary>,
    /// Why the flight ended early, if it did.
    pub error: Option<FlightError>,
    /// Counters and pacing.
    pub stats: FlightStats,
}

impl FlyResult {
    /// Exit status: error (or interrupted) first, then pass/fail.
    pub fn exit_code(&self) -> u8 {
        use super::exit;
        match (&self.error, &self.summary) {
            (Some(FlightError::Interrupted), _) => exit::INTERRUPTED,
            (Some(_), _) | (None, None) => exit::ERROR,
            (None, Some(s)) if s.pass => exit::PASS,
            (None, Some(_)) => exit::FAIL,
        }
    }
}

/// The flight configuration `args` ask for.
pub fn flight_config(args: &FlyArgs) -> anyhow::Result<FlightConfig> {
    let ports = Ports::new(args.procs.instance);
    let mut cfg = FlightConfig::new(ports.system_id());
    cfg.takeoff.hover_height_m = args.hover_height;
    cfg.takeoff.hold_s = args.hover_hold;
    cfg.takeoff.capture_s = cfg.takeoff.capture_s.min(args.hover_hold);
    cfg.setpoint_rate_hz = args.setpoint_rate;
    cfg.lookahead_s = args.lookahead_ms * 1e-3;
    cfg.takeoff.validate().map_err(anyhow::Error::msg)?;
    Ok(cfg)
}

/// `airball fly`: start both processes, fly, land, stop them, write the run directory.
pub fn fly(args: &FlyArgs, interrupted: &AtomicBool) -> anyhow::Result<FlyResult> {
    let mission = Mission::load(&args.mission)?;
    let cfg = flight_config(args)?;
    let ports = Ports::new(args.procs.instance);
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(run_dir_name(mission.name(), unix_s())));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    std::fs::copy(&args.mission, dir.join("mission.toml"))
        .with_context(|| format!("copying {} into {}", args.mission.display(), dir.display()))?;
    let mut progress = if args.quiet {
        Progress::silent()
    } else {
        Progress::new()
    };
    progress.phase(&format!(
        "flying {} ({:.1} s) on instance {} at speed factor {}; run directory {}",
        mission.name(),
        mission.duration(),
        ports.instance,
        args.speed_factor,
        dir.display()
    ));
    // Listen before the processes start: no datagram is missed and a busy port fails early.
    let links = Links::open(
        ports.api_listen_addr(),
        ports.api_vehicle_addr(),
        ports.truth_listen_addr(),
    )?;
    let params = args
        .procs
        .params
        .clone()
        .unwrap_or_else(|| dir.join("params.toml"));
    let gcs = args.gcs_remote.map(|a| a.to_string());
    let tlog = TlogWriter::create(dir.join("api.tlog"))
        .with_context(|| format!("creating {}", dir.join("api.tlog").display()))?;
    let log = RunLog::create(dir.join("log.csv"))?;
    let gate = if args.no_lockstep {
        None
    } else {
        Some(Gate::bind().context("binding the lockstep gate socket")?)
    };
    let gate_addr = match &gate {
        Some(g) => Some(g.local_addr()?),
        None => None,
    };
    let started = Instant::now();
    let mut group = ProcessGroup::new();
    if let Err(e) = start_stack(
        &mut group,
        &dir,
        sitl_args(&args.procs, args.speed_factor, gate_addr),
        autopilot_args(&args.procs, args.speed_factor, &params, gcs),
        interrupted,
    ) {
        // A run that never flew still says why in its directory.
        let error = if interrupted.load(Ordering::Relaxed) {
            "interrupted".to_string()
        } else {
            format!("{e:#}")
        };
        let run = serde_json::json!({
            "mission": mission.name(),
            "instance": ports.instance,
            "speed_factor": args.speed_factor.to_string(),
            "error": error,
        });
        let _ = std::fs::write(dir.join("run.json"), serde_json::to_string_pretty(&run)?);
        return Err(e);
    }
    let outcome = {
        let mut check = || -> Result<(), FlightError> {
            if interrupted.load(Ordering::Relaxed) {
                return Err(FlightError::Interrupted);
            }
            if let Some((p, status)) = group.first_exited() {
                return Err(FlightError::External(format!(
                    "{} exited ({status}):\n{}",
                    p.name(),
                    p.log_tail(20)
                )));
            }
            Ok(())
        };
        let flight = Flight::new(cfg, &mission, &links, Some(tlog), log, &mut progress);
        let flight = match &gate {
            Some(g) => flight.with_gate(g.clone()),
            None => flight,
        };
        flight.run(&mut check)
    };
    let mut error = outcome.error;
    // Interrupts reach the children too: report the interrupt, not their exit.
    if matches!(error, Some(FlightError::External(_))) && interrupted.load(Ordering::Relaxed) {
        error = Some(FlightError::Interrupted);
    }
    // A run that ends in error always says why (it used to exit 3 with "error": null).
    if error.is_none() && outcome.rows.is_empty() {
        error = Some(FlightError::External(
            "the flight ended without a single logged sample: nothing to report".into(),
        ));
    }
    progress.phase("stopping the processes");
    group.stop_all();
    drop(links);
    let summary = if outcome.rows.is_empty() {
        None
    } else {
        progress.phase("writing the report");
        Some(write_report(&dir, &outcome.rows, &mission)?.summary)
    };
    let run = serde_json::json!({
        "mission": mission.name(),
        "mission_file": args.mission.display().to_string(),
        "instance": ports.instance,
        "speed_factor": args.speed_factor.to_string(),
        "seed": args.procs.seed,
        "hover_height_m": cfg.takeoff.hover_height_m,
        "setpoint_rate_hz": cfg.setpoint_rate_hz,
        "lookahead_s": cfg.lookahead_s,
        "lockstep_gate": !args.no_lockstep,
        "gate_lead_s": cfg.gate_lead_s,
        "gate_held_wall_s": gate.as_ref().map(|g| g.held_us() as f64 * 1e-6),
        "gate_escapes": gate.as_ref().map(|g| g.escapes()),
        "wall_s": started.elapsed().as_secs_f64(),
        "error": error.as_ref().map(ToString::to_string),
        "pass": summary.as_ref().map(|s| s.pass),
        "stats": &outcome.stats,
    });
    std::fs::write(dir.join("run.json"), serde_json::to_string_pretty(&run)?)
        .with_context(|| format!("writing {}", dir.join("run.json").display()))?;
    progress.finish();
    Ok(FlyResult {
        dir,
        summary,
        error,
        stats: outcome.stats,
    })
}

/// `airball report DIR`: the report again from `DIR/log.csv` and `DIR/mission.toml`.
pub fn report_dir(dir: &Path) -> anyhow::Result<Summary> {
    let mission = Mission::load(dir.join("mission.toml"))?;
    let rows = read_log(dir.join("log.csv"))?;
    Ok(write_report(dir, &rows, &mission)?.summary)
}
