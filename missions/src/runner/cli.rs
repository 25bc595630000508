//! The `airball` command line (clap), in the library so that tests parse it as the binary does.

use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Sim time pace of `airball-sitl`: X × wall time, or unpaced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// X × real time (X > 0).
    Factor(f64),
    /// As fast as the processes go.
    Max,
}

impl fmt::Display for Speed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Speed::Factor(x) => write!(f, "{x}"),
            Speed::Max => f.write_str("max"),
        }
    }
}

/// Parse `X` (positive, finite) or `max`.
pub fn parse_speed(s: &str) -> Result<Speed, String> {
    if s.eq_ignore_ascii_case("max") {
        return Ok(Speed::Max);
    }
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(Speed::Factor(x)),
        _ => Err(format!("`{s}` is neither a positive number nor `max`")),
    }
}

fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("`{s}` is not a positive number")),
    }
}

fn non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(x),
        _ => Err(format!("`{s}` is not a number ≥ 0")),
    }
}

/// `airball`: run the Air-Ball SITL for a ground station, fly missions, rebuild reports.
#[derive(Debug, Parser)]
#[command(
    name = "airball",
    version,
    about = "Air-Ball SITL: start it for a ground station, fly mission files, write flight reports",
    after_help = "Exit status: 0 pass, 1 a tolerance was missed, 2 bad arguments, 3 error, 130 interrupted."
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: CliCommand,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum CliCommand {
    /// Start airball-sitl and airball-autopilot for a ground station; Ctrl-C stops both.
    Sim(SimArgs),
    /// Fly a mission file as a ground station over MAVLink and write its report.
    Fly(FlyArgs),
    /// Rebuild the report of a run directory from its log.csv and mission.toml.
    Report(ReportArgs),
}

/// Options of both processes.
#[derive(Debug, Clone, Args)]
pub struct ProcessArgs {
    /// Instance i: ports 4560+i (sim), 14540+i / 14580+i (API link), 19410+i (truth), system id 1+i.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=99))]
    pub instance: u16,
    /// Sensor noise seed of the simulator (same seed, same flight).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Airframe file for the simulator [default: its shipped airball.toml].
    #[arg(long, value_name = "FILE")]
    pub airframe: Option<PathBuf>,
    /// Autopilot parameter file [default: params.toml in the run directory].
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// Extra argument for airball-sitl (repeatable), e.g. `--sitl-arg=--rate --sitl-arg=2000`.
    #[arg(long = "sitl-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub sitl_args: Vec<String>,
    /// Extra argument for airball-autopilot (repeatable).
    #[arg(long = "autopilot-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub autopilot_args: Vec<String>,
}

/// `airball sim`.
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    /// Process options.
    #[command(flatten)]
    pub procs: ProcessArgs,
    /// Sim time pace: X × real time, or `max`.
    #[arg(long, value_name = "X|max", default_value = "1", value_parser = parse_speed)]
    pub speed_factor: Speed,
    /// Directory for the process logs and parameters [default: runs/sim-<instance>].
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
}

/// `airball fly`.
#[derive(Debug, Clone, Args)]
pub struct FlyArgs {
    /// Mission file (TOML), e.g. missions/maneuvers/hover.toml.
    pub mission: PathBuf,
    /// Sim time pace: X × real time, or `max` (unpaced; the ground station may not keep up).
    #[arg(long, value_name = "X|max", default_value = "max", value_parser = parse_speed)]
    pub speed_factor: Speed,
    /// Run directory [default: runs/<mission>-<UTC timestamp>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Process options.
    #[command(flatten)]
    pub procs: ProcessArgs,
    /// Send the autopilot's GCS link here instead of its default 127.0.0.1:14550.
    #[arg(long, value_name = "HOST:PORT")]
    pub gcs_remote: Option<SocketAddr>,
    /// Hover point height above the resting position [m].
    #[arg(long, value_name = "M", default_value = "3", value_parser = positive)]
    pub hover_height: f64,
    /// Hold at the hover point before the mission [s of sim time].
    #[arg(long, value_name = "S", default_value = "2", value_parser = positive)]
    pub hover_hold: f64,
    /// Pose setpoints per second of sim time.
    #[arg(long, value_name = "HZ", default_value = "50", value_parser = positive)]
    pub setpoint_rate: f64,
    /// Setpoint stamp ahead of the vehicle clock [ms of sim time].
    #[arg(long, value_name = "MS", default_value = "10", value_parser = non_negative)]
    pub lookahead_ms: f64,
    /// Fly as a plain ground station, outside the lockstep: without this the autopilot's
    /// simulator link runs through a gate that keeps the vehicle within 0.03 s of sim time of
    /// our setpoint stream (`runner::gate`), which makes `max` and stalls of this process
    /// harmless.
    #[arg(long)]
    pub no_lockstep: bool,
    /// No progress bar or status lines (the summary is still printed).
    #[arg(long, short)]
    pub quiet: bool,
}

/// `airball report`.
#[derive(Debug, Clone, Args)]
pub struct ReportArgs {
    /// Run directory written by `airball fly` (with log.csv and mission.toml).
    pub dir: PathBuf,
}
