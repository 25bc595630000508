//! In-process closed loop: the `sitl` simulator and the `autopilot` vehicle loop in lockstep in
//! one thread, flying a mission exactly as `airball fly` flies it over MAVLink (DESIGN §1, §8:
//! "in-process batch runs for Monte Carlo near the compute limit"; GitHub issue 7).
//!
//! - [`rig`]: the simulator and the vehicle stepped together, one control tick at a time;
//! - [`flight`]: arming, take-off, the mission's pose-setpoint stream, logging, landing and the
//!   report's scoring ([`crate::report::summarize`]);
//! - [`profile`]: wall time per stage of the loop.
//!
//! ```no_run
//! use missions::inproc::{InprocConfig, fly_default};
//! let mission = missions::Mission::load("missions/maneuvers/hover.toml")?;
//! let out = fly_default(&mission, sitl::airframe::Airframe::default(), 7, &InprocConfig::default())?;
//! println!("{}: pass {} at {:.0}× real time", mission.name(), out.pass(), out.stats.real_time_factor());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod flight;
pub mod profile;
pub mod rig;

pub use flight::{InprocConfig, InprocError, InprocOutcome, InprocStats, fly, fly_default};
pub use profile::StageTimes;
pub use rig::{CONTROL_RATE_HZ, PHYSICS_RATE_HZ, Rig, to_inputs};
