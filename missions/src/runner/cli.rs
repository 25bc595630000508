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

/// The lockstep spin [`ProcessArgs::spin_us`] defaults to when the speed is `max` [µs].
pub const MAX_SPEED_SPIN_US: u64 = 50;

impl ProcessArgs {
    /// The lockstep spin for both processes at `speed` [µs]: as given, else
    /// [`MAX_SPEED_SPIN_US`] when unpaced and none when paced.
    pub fn spin_us_at(&self, speed: Speed) -> u64 {
        self.spin_us.unwrap_or(match speed {
            Speed::Max => MAX_SPEED_SPIN_US,
            Speed::Factor(_) => 0,
        })
    }
}

impl fmt::Display for Speed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Speed::Factor(x) => write!(f, "{x}"),
            Speed::Max => f.write_str("max"),
        }
    }
}

/// Parse `X` (within the simulator's [`sitl::server::limits::SPEED_FACTOR`]) or `max`.
pub fn parse_speed(s: &str) -> Result<Speed, String> {
    if s.eq_ignore_ascii_case("max") {
        return Ok(Speed::Max);
    }
    let range = sitl::server::limits::SPEED_FACTOR;
    match s.parse::<f64>() {
        Ok(x) if range.contains(x) => Ok(Speed::Factor(x)),
        _ => Err(format!(
            "`{s}` is neither a number within {range} nor `max`"
        )),
    }
}

/// Ranges of the numeric flags (issue 16: a number outside is refused by clap with exit 2,
/// naming the flag and the range, instead of overflowing a `Duration` mid-flight).
pub mod limits {
    use bounds::Range;

    /// `--hover-height` [m]: above the resting point, below any sensible test volume.
    pub const HOVER_HEIGHT_M: Range = Range::above(0.0, 100.0);
    /// `--hover-hold` [s of sim time].
    pub const HOVER_HOLD_S: Range = Range::above(0.0, 3600.0);
    /// `--setpoint-rate` [Hz of sim time]: at most one setpoint per autopilot tick or so.
    pub const SETPOINT_RATE_HZ: Range = Range::closed(1.0, 1000.0);
    /// `--lookahead-ms` [ms of sim time].
    pub const LOOKAHEAD_MS: Range = Range::closed(0.0, 1000.0);
    /// `--spin-us` [µs], as the simulator's `--spin-us`.
    pub const SPIN_US_MAX: u64 = sitl::server::limits::SPIN_US_MAX;
    /// `airball batch --runs`.
    pub const RUNS_MAX: u64 = 1_000_000;
    /// `airball batch --jobs`.
    pub const JOBS_MAX: u64 = 1024;
    /// `--min-pass-rate`.
    pub const FRACTION: Range = Range::closed(0.0, 1.0);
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
    /// Fly a mission many times in process on every core with varied airframes (Monte Carlo)
    /// and tabulate the tracking errors.
    Batch(BatchArgs),
    /// Combine the partial results of `airball batch --shard` runs into the whole campaign.
    BatchMerge(BatchMergeArgs),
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
    /// Spin this long [µs] in the simulator and the autopilot waiting for each other before
    /// blocking [default: 50 at `--speed-factor max`, else 0]. On a virtual machine waking an
    /// idle CPU costs tens of µs per exchange; spinning keeps the lockstep off the idle path
    /// (`missions/benches/e2e_mavlink.rs`: 51× → 155× real time on an idle 2-vCPU VM), but
    /// loses when other work competes for the cores.
    #[arg(long, value_name = "US",
          value_parser = clap::value_parser!(u64).range(0..=limits::SPIN_US_MAX))]
    pub spin_us: Option<u64>,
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
#[command(allow_negative_numbers = true)]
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
    /// Hover point height above the resting position [m], 0<..=100.
    #[arg(long, value_name = "M", default_value = "3", value_parser = limits::HOVER_HEIGHT_M.parser())]
    pub hover_height: f64,
    /// Hold at the hover point before the mission [s of sim time], 0<..=3600.
    #[arg(long, value_name = "S", default_value = "2", value_parser = limits::HOVER_HOLD_S.parser())]
    pub hover_hold: f64,
    /// Pose setpoints per second of sim time, 1..=1000.
    #[arg(long, value_name = "HZ", default_value = "50", value_parser = limits::SETPOINT_RATE_HZ.parser())]
    pub setpoint_rate: f64,
    /// Setpoint stamp ahead of the vehicle clock [ms of sim time], 0..=1000.
    #[arg(long, value_name = "MS", default_value = "10", value_parser = limits::LOOKAHEAD_MS.parser())]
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

fn parse_shard(s: &str) -> Result<crate::batch::results::Shard, String> {
    crate::batch::results::Shard::parse(s)
}

/// One `--vary` spec, checked as it is parsed (the draws are built from all of them later).
fn vary_spec(s: &str) -> Result<String, String> {
    crate::batch::vary::Variations::parse(&[s])
        .map(|_| s.to_string())
        .map_err(|e| e.to_string())
}

/// Per-run flight logs kept by `airball batch`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogsArg {
    /// None.
    None,
    /// Failed runs only.
    Failed,
    /// Every run.
    All,
}

/// `airball batch`.
#[derive(Debug, Clone, Args)]
#[command(
    after_help = "Variations (--vary, later ones override): mass=5% inertia=15% cog=3mm \
thrust=5% motor_tau=20% servo_rate=10% servo_tau=20% are the defaults, each uniform in ±X per run; \
NAME=A%..B% a range, NAME=+X% a fixed offset, NAME=off, `none` for nominal airframes (noise \
seeds still differ). See docs/batch.md."
)]
pub struct BatchArgs {
    /// Mission file (TOML), e.g. missions/maneuvers/hover.toml.
    pub mission: PathBuf,
    /// Runs in the campaign.
    #[arg(long, short = 'n', default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=limits::RUNS_MAX))]
    pub runs: u64,
    /// Campaign seed: run k draws its airframe and noise seed from (seed, k) only.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Threads [default: every core].
    #[arg(long, short = 'j', value_parser = clap::value_parser!(u64).range(1..=limits::JOBS_MAX))]
    pub jobs: Option<u64>,
    /// Campaign directory [default: runs/batch-<mission>-<UTC timestamp>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Fly only shard k of K (runs k, k+K, …; 0 ≤ k < K) and write a partial result for
    /// `airball batch-merge`.
    #[arg(long, value_name = "k/K", value_parser = parse_shard)]
    pub shard: Option<crate::batch::results::Shard>,
    /// Airframe variation(s), e.g. `--vary mass=10% cog=+2mm` (see below).
    #[arg(long, value_name = "SPEC", num_args = 1.., value_parser = vary_spec)]
    pub vary: Vec<String>,
    /// Base airframe file for the simulator [default: its shipped airball.toml].
    #[arg(long, value_name = "FILE")]
    pub airframe: Option<PathBuf>,
    /// End each run after the mission instead of landing (landing is not scored).
    #[arg(long)]
    pub no_land: bool,
    /// Keep per-run flight logs and reports under DIR/runs/.
    #[arg(long, value_enum, default_value = "none")]
    pub logs: LogsArg,
    /// Exit with status 1 when fewer than this fraction of the runs pass.
    #[arg(long, value_name = "R", default_value = "1", value_parser = limits::FRACTION.parser())]
    pub min_pass_rate: f64,
    /// Time every stage of the loop and print µs of wall time per second of sim time.
    #[arg(long)]
    pub profile: bool,
    /// No progress bar or per-run lines (the summary is still printed).
    #[arg(long, short)]
    pub quiet: bool,
}

/// `airball batch-merge`.
#[derive(Debug, Clone, Args)]
pub struct BatchMergeArgs {
    /// Directories holding the shards' shard-K-of-N.json and .csv files.
    #[arg(required = true, num_args = 1..)]
    pub dirs: Vec<PathBuf>,
    /// Where to write the campaign [default: the first directory].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Exit with status 1 when fewer than this fraction of the runs pass.
    #[arg(long, value_name = "R", default_value = "1", value_parser = limits::FRACTION.parser())]
    pub min_pass_rate: f64,
}
