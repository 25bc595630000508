//! The `airball` runner: start the SITL for a ground station, fly mission files over MAVLink as
//! a ground station would, and report (DESIGN §1, §6, §8; GitHub issue 5).
//!
//! - [`sim`]: `airball sim` — both processes for QGroundControl, MAVProxy, MAVSDK, pymavlink.
//! - [`fly`]: `airball fly MISSION` — start both, fly ([`flight`]), land, write the run
//!   directory and the report.
//! - [`report_dir`]: `airball report DIR` — rebuild a report from a run's files.
//!
//! A run directory holds `mission.toml` (the mission flown), `log.csv` ([`crate::report::LogRow`]
//! at the truth rate), `api.tlog` (every MAVLink frame of the API link, both ways),
//! `airball-sitl.log` and `airball-autopilot.log` (process output), `params.toml` (the
//! autopilot's parameters), `run.json` (settings, counters, pacing) and the report
//! (`summary.md`, `summary.json`, SVG plots).

pub mod cli;
pub mod clock;
pub mod command;
pub mod flight;
pub mod frame;
pub mod gate;
pub mod link;
pub mod ports;
pub mod procs;
pub mod progress;
pub mod recorder;
mod run;
pub mod setpoint;
pub mod takeoff;
pub mod tlog;
pub mod vehicle;

pub use run::{FlyResult, fly, report_dir, run_dir_name, sim, utc_timestamp};

/// Process exit statuses of `airball`.
pub mod exit {
    /// Flown and within every tolerance (or the command succeeded).
    pub const PASS: u8 = 0;
    /// Flown, but a tolerance was missed (summary `pass` false).
    pub const FAIL: u8 = 1;
    /// Bad arguments (clap's own status).
    pub const USAGE: u8 = 2;
    /// The run failed (process, link, vehicle or file error).
    pub const ERROR: u8 = 3;
    /// Ctrl-C or SIGTERM.
    pub const INTERRUPTED: u8 = 130;
}
