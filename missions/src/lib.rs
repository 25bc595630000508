//! Air-Ball missions: the thesis maneuvers and beyond, as files; their reference trajectories;
//! and the flight report (DESIGN §1, §6, §8; GitHub issue 5).
//!
//! # Mission file format (TOML)
//!
//! One file per maneuver (`missions/maneuvers/*.toml`; `missions/README.md` has the full
//! reference). Positions are NED metres relative to the take-off hover point, attitudes
//! FRD → NED:
//!
//! ```toml
//! name = "translate_x"
//! description = "1 m along +x and back, holding in between"
//! reproduces = "seed thesis §6.2.1 (translation in x)"
//! thesis_figures = ["Figure 25", "Figure 27"]
//!
//! [tolerance]               # defaults for every segment
//! position_max_m = 0.05     # required
//! attitude_max_deg = 1.0    # required
//! position_rms_m = 0.01     # optional
//! settle_s = 1.0            # excluded at each segment start (default 0)
//!
//! [initial]                 # optional; default: origin, level
//! position_ned_m = [0.0, 0.0, 0.0]
//! attitude = { rpy_deg = [0.0, 0.0, 0.0] }
//!
//! [[segment]]
//! name = "hold"
//! duration_s = 5.0
//! profile = "hold"
//!
//! [[segment]]
//! name = "move +x"
//! duration_s = 4.0
//! profile = "smooth"              # smooth | linear | hold | circle | figure8
//! position_ned_m = [1.0, 0.0, 0.0]
//! attitude = { about = "x", rotate_deg = 1080 }   # or rpy_deg / axis + angle_deg / quaternion
//! tolerance = { settle_s = 0.5 }
//! ```
//!
//! Each segment starts where the previous one ended. Absolute attitudes are reached by the
//! shortest rotation; `about` + `rotate_deg` rotates by any angle continuously (flips). A
//! `spin = { axis = "z", rate_dps = 36, frame = "ned", ramp_s = 2 }` adds a constant rotation
//! rate blended in and out; `circle = { … }` and `figure8 = { … }` hold the parametric path
//! parameters.
//!
//! # Use
//!
//! ```no_run
//! let mission = missions::Mission::load("missions/maneuvers/flips_x.toml")?;
//! let r = mission.reference_at(3.2);
//! println!("{} s: p {:?} q {:?} Ω {:?}", mission.duration(), r.p_ned, r.q_ned_frd, r.omega_frd);
//! # Ok::<(), missions::MissionError>(())
//! ```
//!
//! The report ([`report`]) reads a run log (CSV, [`report::LogRow`]) and writes per-segment
//! error statistics (Markdown, JSON) and SVG plots in the manner of the thesis figures.

pub mod attitude;
pub mod batch;
mod error;
pub mod file;
pub mod inproc;
mod mission;
mod parse;
pub mod path;
pub mod profile;
pub mod report;
pub mod runner;

pub use error::MissionError;
pub use mission::{
    AttitudePath, AxisFrame, Mission, ProfileKind, Reference, Segment, Spin, Tolerance,
};
