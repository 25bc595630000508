//! A validated mission and its pure reference generator.

use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};

use crate::attitude::{AttitudeState, along, compose};
use crate::error::MissionError;
use crate::path::{Kinematics, PositionPath, Timing};
use crate::profile::RampedRate;

/// Tracking tolerances of one segment (resolved: header defaults with the segment's overrides).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Tolerance {
    /// Maximum position error [m] (thesis floor 0.05 m).
    pub position_max_m: f64,
    /// Maximum attitude error [deg] (thesis floor 1°).
    pub attitude_max_deg: f64,
    /// RMS position error bound [m], when checked.
    pub position_rms_m: Option<f64>,
    /// RMS attitude error bound [deg], when checked.
    pub attitude_rms_deg: Option<f64>,
    /// Time after the segment start excluded from the check [s].
    pub settle_s: f64,
}

/// The profile a segment was written with (for reports; the path itself is in the segment).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ProfileKind {
    /// Hold the start pose.
    Hold,
    /// Quintic minimum-jerk move.
    Smooth,
    /// Constant-rate move, optionally with smooth blends.
    Linear,
    /// Circle.
    Circle,
    /// Figure-eight.
    Figure8,
}

/// Frame in which a rotation axis is fixed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisFrame {
    /// World axis (NED).
    Ned,
    /// Body axis (FRD).
    Frd,
}

/// A constant rotation rate about a fixed axis, blended in and out, on top of the attitude path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spin {
    /// Unit axis, in `frame`.
    pub axis: Vector3<f64>,
    /// Frame of the axis.
    pub frame: AxisFrame,
    /// Rotation angle [rad] against time.
    pub phase: RampedRate,
}

/// The attitude part of a segment: `q0 ⊗ exp(s(t)·φ)`, φ in the start body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudePath {
    /// Start attitude, FRD → NED.
    pub q0_ned_frd: UnitQuaternion<f64>,
    /// Total rotation vector [rad], start FRD frame (its length may exceed 2π for flips).
    pub phi_frd: Vector3<f64>,
    /// Time scaling.
    pub timing: Timing,
}

/// One validated segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Label.
    pub name: String,
    /// Profile as written.
    pub profile: ProfileKind,
    /// Mission time at the segment start [s].
    pub t_start_s: f64,
    /// Duration [s].
    pub duration_s: f64,
    /// Resolved tolerances.
    pub tolerance: Tolerance,
    /// Position path.
    pub position: PositionPath,
    /// Attitude path.
    pub attitude: AttitudePath,
    /// Optional spin on top of the attitude path.
    pub spin: Option<Spin>,
}

impl Segment {
    /// Mission time at the segment end [s].
    pub fn t_end_s(&self) -> f64 {
        self.t_start_s + self.duration_s
    }

    /// Position and attitude state at `tau_s` from the segment start (clamped to the segment).
    pub fn eval(&self, tau_s: f64) -> (Kinematics, AttitudeState) {
        let tau = tau_s.clamp(0.0, self.duration_s);
        let kin = self.position.eval(tau);
        let a = &self.attitude;
        let base = along(&a.q0_ned_frd, &a.phi_frd, a.timing.progress(tau));
        let att = match &self.spin {
            None => base,
            Some(spin) => {
                let s = along(
                    &UnitQuaternion::identity(),
                    &spin.axis,
                    spin.phase.phase(tau),
                );
                match spin.frame {
                    // Body axis: the spin follows the base attitude.
                    AxisFrame::Frd => compose(&base, &s),
                    // World axis: the whole base attitude is turned about it.
                    AxisFrame::Ned => compose(&s, &base),
                }
            }
        };
        (kin, att)
    }
}

/// The reference at one instant: what the vehicle should do, with analytic derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Mission time [s].
    pub t_s: f64,
    /// Index of the segment in force (first for t < 0, last after the end).
    pub segment: usize,
    /// Position [m], NED, relative to the mission origin (the take-off hover point).
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Acceleration [m/s²], NED.
    pub a_ned: Vector3<f64>,
    /// Attitude, Hamilton, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Desired body rate Ω_d [rad/s], FRD of the desired attitude.
    pub omega_frd: Vector3<f64>,
    /// Desired body angular acceleration Ω̇_d [rad/s²], FRD of the desired attitude.
    pub omega_dot_frd: Vector3<f64>,
}

impl Reference {
    /// The same reference with the position moved by `origin_ned` [m] (the hover point in the
    /// autopilot's local NED frame).
    pub fn offset(mut self, origin_ned: &Vector3<f64>) -> Self {
        self.p_ned += origin_ned;
        self
    }
}

/// A validated mission: header, initial pose and timed segments (at least one).
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    pub(crate) name: String,
    pub(crate) description: String,
    pub(crate) reproduces: String,
    pub(crate) thesis_figures: Vec<String>,
    pub(crate) source: PathBuf,
    pub(crate) default_tolerance: Tolerance,
    pub(crate) initial_p_ned: Vector3<f64>,
    pub(crate) initial_q_ned_frd: UnitQuaternion<f64>,
    pub(crate) segments: Vec<Segment>,
}

impl Mission {
    /// Read and validate a mission file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, MissionError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| MissionError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parse and validate mission text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: impl AsRef<Path>) -> Result<Self, MissionError> {
        let file = file.as_ref();
        let raw: crate::file::MissionFile =
            toml::from_str(text).map_err(|e| MissionError::Parse {
                file: file.to_path_buf(),
                message: e.to_string(),
            })?;
        crate::parse::build(file, raw)
    }

    /// Short identifier.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Description.
    pub fn description(&self) -> &str {
        &self.description
    }

    /// What it reproduces (thesis section or "beyond the thesis").
    pub fn reproduces(&self) -> &str {
        &self.reproduces
    }

    /// Thesis figures to compare with.
    pub fn thesis_figures(&self) -> &[String] {
        &self.thesis_figures
    }

    /// The file it was loaded from.
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// Header tolerances.
    pub fn default_tolerance(&self) -> Tolerance {
        self.default_tolerance
    }

    /// Initial position [m] (NED, relative to the hover point) and attitude (FRD → NED).
    pub fn initial_pose(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        (self.initial_p_ned, self.initial_q_ned_frd)
    }

    /// The segments in order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Total duration [s].
    pub fn duration(&self) -> f64 {
        self.segments.last().map_or(0.0, Segment::t_end_s)
    }

    /// Index of the segment in force at mission time `t_s`: segment k covers
    /// `[t_start, t_end)`, the last one also its end; before 0 the first, after the end the last.
    pub fn segment_index_at(&self, t_s: f64) -> usize {
        // partition_point: number of segments that start at or before t.
        let n = self.segments.partition_point(|s| s.t_start_s <= t_s);
        n.saturating_sub(1)
            .min(self.segments.len().saturating_sub(1))
    }

    /// Resolved tolerances of segment `index`, `None` if out of range.
    pub fn tolerance(&self, index: usize) -> Option<Tolerance> {
        self.segments.get(index).map(|s| s.tolerance)
    }

    /// The reference at mission time `t_s` (holds the initial pose before 0 and the final pose
    /// after [`Mission::duration`]).
    pub fn reference_at(&self, t_s: f64) -> Reference {
        let index = self.segment_index_at(t_s);
        let Some(seg) = self.segments.get(index) else {
            // Unreachable for a validated mission (≥ 1 segment); hold the initial pose anyway.
            return Reference {
                t_s,
                segment: 0,
                p_ned: self.initial_p_ned,
                v_ned: Vector3::zeros(),
                a_ned: Vector3::zeros(),
                q_ned_frd: self.initial_q_ned_frd,
                omega_frd: Vector3::zeros(),
                omega_dot_frd: Vector3::zeros(),
            };
        };
        let (kin, att) = seg.eval(t_s - seg.t_start_s);
        Reference {
            t_s,
            segment: index,
            p_ned: kin.p_ned,
            v_ned: kin.v_ned,
            a_ned: kin.a_ned,
            q_ned_frd: att.q_ned_frd,
            omega_frd: att.omega_frd,
            omega_dot_frd: att.omega_dot_frd,
        }
    }
}
