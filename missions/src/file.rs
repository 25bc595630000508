//! The TOML schema of a mission file, as read (before validation). See the crate docs and
//! `missions/README.md` for the format with examples; `crate::parse` turns this into a
//! [`crate::Mission`].
//!
//! Unknown keys are errors (`deny_unknown_fields`), so a typo such as `durations_s` is reported
//! with its name and line instead of being ignored.

use serde::Deserialize;

/// The whole file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionFile {
    /// Short identifier, e.g. `translate_x`.
    pub name: String,
    /// What the mission does, in a sentence or two.
    pub description: String,
    /// What it reproduces, e.g. "seed thesis §6.2.1 (x translation)" or "beyond the thesis".
    pub reproduces: String,
    /// Thesis figures to compare the report's plots with, e.g. `["Figure 27", "Figure 28"]`.
    #[serde(default)]
    pub thesis_figures: Vec<String>,
    /// Default tolerances for every segment.
    pub tolerance: ToleranceFile,
    /// The pose the mission starts from (default: the take-off hover point, level, yaw 0).
    #[serde(default)]
    pub initial: Option<InitialFile>,
    /// The timed segments, flown in order (`[[segment]]` tables).
    #[serde(default, rename = "segment")]
    pub segments: Vec<SegmentFile>,
}

/// Tolerances; in the header the two maxima are required, in a segment every key overrides.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToleranceFile {
    /// Maximum position error [m].
    pub position_max_m: Option<f64>,
    /// Maximum attitude error [deg].
    pub attitude_max_deg: Option<f64>,
    /// RMS position error bound [m] (not checked when absent).
    pub position_rms_m: Option<f64>,
    /// RMS attitude error bound [deg] (not checked when absent).
    pub attitude_rms_deg: Option<f64>,
    /// Time at the segment start excluded from the check [s].
    pub settle_s: Option<f64>,
}

/// Initial pose.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialFile {
    /// Position [m], NED, relative to the take-off hover point.
    pub position_ned_m: Option<[f64; 3]>,
    /// Absolute attitude (relative `about`/`rotate_deg` is not allowed here).
    pub attitude: Option<AttitudeFile>,
}

/// An axis: `"x"`, `"-y"`, `"z"` … or a vector `[x, y, z]` (normalised on load).
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum AxisFile {
    /// Named axis with optional sign.
    Name(String),
    /// Vector, any non-zero length.
    Vector([f64; 3]),
}

/// An attitude target: exactly one of the four forms.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeFile {
    /// Absolute roll, pitch, yaw [deg] (aerospace Z-Y-X), reached by the shortest rotation.
    pub rpy_deg: Option<[f64; 3]>,
    /// Absolute axis-angle: axis (NED) …
    pub axis: Option<AxisFile>,
    /// … and angle [deg].
    pub angle_deg: Option<f64>,
    /// Absolute quaternion `[w, x, y, z]`, Hamilton, FRD → NED, unit within 1e-3.
    pub quaternion: Option<[f64; 4]>,
    /// Relative continuous rotation: axis …
    pub about: Option<AxisFile>,
    /// … by this many degrees, any size (1080 = three full flips), sign = direction.
    pub rotate_deg: Option<f64>,
    /// Frame of `about`: `"frd"` (start body axes, default) or `"ned"`.
    pub frame: Option<String>,
}

/// A constant rotation rate on top of the segment's attitude path, blended in and out.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpinFile {
    /// Rotation axis.
    pub axis: AxisFile,
    /// Cruise rate [deg/s], sign = direction.
    pub rate_dps: f64,
    /// Frame of `axis`: `"ned"` (fixed world axis, default) or `"frd"` (moving body axis).
    pub frame: Option<String>,
    /// Blend time at each end [s] (default 1).
    pub ramp_s: Option<f64>,
}

/// Circle path parameters.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleFile {
    /// Centre [m], NED; the segment's start position must lie on the circle.
    pub centre_ned_m: [f64; 3],
    /// Radius [m].
    pub radius_m: f64,
    /// Plane: `"ne"` (= `"horizontal"`), `"nd"`, `"ed"`; θ runs from the first axis to the second.
    pub plane: Option<String>,
    /// Number of turns (signed). Exactly one of `turns` and `period_s`.
    pub turns: Option<f64>,
    /// Cruise period of one turn [s] (signed: negative reverses).
    pub period_s: Option<f64>,
    /// Blend time at each end [s] (default 1).
    pub ramp_s: Option<f64>,
}

/// Figure-eight path parameters (lemniscate of Gerono, crossing at the start position).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Figure8File {
    /// Half length along the plane's first axis [m].
    pub half_length_m: f64,
    /// Half width along the plane's second axis [m].
    pub half_width_m: f64,
    /// Plane, as for the circle (default `"ne"`).
    pub plane: Option<String>,
    /// Number of figure-eights (signed). Exactly one of `turns` and `period_s`.
    pub turns: Option<f64>,
    /// Cruise period of one figure-eight [s].
    pub period_s: Option<f64>,
    /// Blend time at each end [s] (default 1).
    pub ramp_s: Option<f64>,
}

/// One timed segment.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentFile {
    /// Label shown in the report (default `segment N`).
    pub name: Option<String>,
    /// Duration [s], > 0.
    pub duration_s: f64,
    /// `"smooth"`, `"linear"`, `"hold"`, `"circle"` or `"figure8"`.
    pub profile: String,
    /// Target position [m], NED (smooth/linear; default: stay).
    pub position_ned_m: Option<[f64; 3]>,
    /// Target attitude (default: keep).
    pub attitude: Option<AttitudeFile>,
    /// Blend time at each end of a `linear` move [s] (default 0: a pure ramp).
    pub ramp_s: Option<f64>,
    /// Circle parameters (profile `circle`).
    pub circle: Option<CircleFile>,
    /// Figure-eight parameters (profile `figure8`).
    pub figure8: Option<Figure8File>,
    /// Constant rotation rate during the segment.
    pub spin: Option<SpinFile>,
    /// Tolerance overrides for this segment.
    pub tolerance: Option<ToleranceFile>,
}
