//! Flight report from files: run-log CSV → per-segment statistics (Markdown, JSON) and SVG plots.
//!
//! [`write_report`] writes into one directory:
//! `summary.md`, `summary.json`, and the plots `position.svg`, `position_error.svg`,
//! `attitude.svg` (roll/pitch/yaw, unwrapped), `attitude_error.svg`, `quaternion.svg`,
//! `velocity.svg`, `angular_velocity.svg`, `rotor_rpm.svg`, `rotor_thrust.svg`,
//! `shaft_angles.svg` (rotor pairs 1–3, 2–4, 5–6 per panel as in thesis Figures 31–33).

pub mod log;
mod plot;
pub mod summary;

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

pub use log::{LogRow, LogSample, LogWriter, ROTORS, read_log, read_log_from};
pub use summary::{SegmentSummary, Summary, summarize};

use crate::Mission;
use crate::attitude::to_rpy;
use plot::{PALETTE, Panel, Series, write_panels};

/// Why a report or log could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// File system error.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// CSV error (the message names the line and column).
    #[error("log CSV: {0}")]
    Csv(#[from] csv::Error),
    /// JSON serialisation error.
    #[error("summary JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// Plotting error.
    #[error("{file}: plot: {message}")]
    Plot {
        /// The SVG file.
        file: PathBuf,
        /// The plotting library's message.
        message: String,
    },
}

/// What [`write_report`] produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The statistics (also in `summary.md` and `summary.json`).
    pub summary: Summary,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

fn write_file(path: PathBuf, text: &str) -> Result<PathBuf, ReportError> {
    std::fs::write(&path, text).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    Ok(path)
}

/// Write summary and plots of a run into `dir` (created if missing).
pub fn write_report(
    dir: impl AsRef<Path>,
    rows: &[LogRow],
    mission: &Mission,
) -> Result<Report, ReportError> {
    let dir = dir.as_ref();
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let summary = summarize(rows, mission);
    let mut files = vec![
        write_file(dir.join("summary.md"), &summary.to_markdown())?,
        write_file(dir.join("summary.json"), &summary.to_json()?)?,
    ];
    files.extend(write_plots(dir, rows, mission)?);
    Ok(Report { summary, files })
}

/// Add multiples of 360° so consecutive values differ by less than 180° (flips plot as ramps).
fn unwrap_deg(v: &mut [f64]) {
    let mut offset = 0.0;
    for i in 1..v.len() {
        let raw = v[i] + offset;
        let d = raw - v[i - 1];
        offset -= 360.0 * (d / 360.0).round();
        v[i] += offset;
    }
}

fn xyz(label: &str, axis: usize) -> String {
    format!("{} {}", ["x", "y", "z"][axis], label)
}

/// Reference (dashed black) against response (coloured) for each component.
fn ref_vs(
    t: &[f64],
    reference: &[Vector3<f64>],
    response: &[Vector3<f64>],
    names: [&str; 3],
    unit: &str,
) -> Vec<Panel> {
    (0..3)
        .map(|a| Panel {
            y_label: format!("{} [{unit}]", names[a]),
            series: vec![
                Series::new(
                    "reference",
                    plotters::style::BLACK,
                    true,
                    t.iter().zip(reference).map(|(t, v)| (*t, v[a])).collect(),
                ),
                Series::new(
                    "response",
                    PALETTE[a],
                    false,
                    t.iter().zip(response).map(|(t, v)| (*t, v[a])).collect(),
                ),
            ],
        })
        .collect()
}

/// Rotor pairs as the thesis plots them: (1, 3), (2, 4), (5, 6).
fn rotor_pairs(t: &[f64], data: &[[f64; ROTORS]], what: &str, scale: f64) -> Vec<Panel> {
    [(0, 2), (1, 3), (4, 5)]
        .iter()
        .map(|&(a, b)| Panel {
            y_label: what.to_string(),
            series: [a, b]
                .iter()
                .enumerate()
                .map(|(c, &i)| {
                    Series::new(
                        format!("rotor {}", i + 1),
                        PALETTE[c * 2],
                        false,
                        t.iter()
                            .zip(data)
                            .map(|(t, d)| (*t, d[i] * scale))
                            .collect(),
                    )
                })
                .collect(),
        })
        .collect()
}

/// Write the SVG plots of a run into `dir`; returns their paths.
pub fn write_plots(
    dir: impl AsRef<Path>,
    rows: &[LogRow],
    mission: &Mission,
) -> Result<Vec<PathBuf>, ReportError> {
    let dir = dir.as_ref();
    let s: Vec<LogSample> = rows
        .iter()
        .filter(|r| r.t_s.is_finite())
        .filter_map(LogRow::sample)
        .collect();
    let t: Vec<f64> = s.iter().map(|x| x.t_s).collect();
    let bounds: Vec<f64> = mission
        .segments()
        .iter()
        .map(|g| g.t_start_s)
        .chain([mission.duration()])
        .collect();
    let name = mission.name();
    let refs: Vec<crate::Reference> = t.iter().map(|t| mission.reference_at(*t)).collect();
    let mut files = Vec::new();
    let mut plot = |file: &str, title: &str, panels: Vec<Panel>| -> Result<(), ReportError> {
        files.push(write_panels(
            &dir.join(file),
            &format!("{name}: {title}"),
            &panels,
            &bounds,
        )?);
        Ok(())
    };

    let p_ref: Vec<Vector3<f64>> = s.iter().map(|x| x.p_ref_ned).collect();
    let p: Vec<Vector3<f64>> = s.iter().map(|x| x.p_ned).collect();
    plot(
        "position.svg",
        "position, reference vs response (NED)",
        ref_vs(&t, &p_ref, &p, ["north x", "east y", "down z"], "m"),
    )?;

    let err: Vec<Vector3<f64>> = s.iter().map(|x| (x.p_ned - x.p_ref_ned) * 1e3).collect();
    let mut series: Vec<Series> = (0..3)
        .map(|a| {
            Series::new(
                xyz("error", a),
                PALETTE[a],
                false,
                t.iter().zip(&err).map(|(t, e)| (*t, e[a])).collect(),
            )
        })
        .collect();
    series.push(Series::new(
        "|error|",
        plotters::style::BLACK,
        false,
        t.iter().zip(&err).map(|(t, e)| (*t, e.norm())).collect(),
    ));
    plot(
        "position_error.svg",
        "position error p − p_ref",
        vec![Panel {
            y_label: "error [mm]".into(),
            series,
        }],
    )?;

    let rpy_deg = |q: &nalgebra::UnitQuaternion<f64>| {
        let (r, p, y) = to_rpy(q);
        Vector3::new(r, p, y).map(f64::to_degrees)
    };
    let mut a_ref: Vec<Vector3<f64>> = s.iter().map(|x| rpy_deg(&x.q_ref_ned_frd)).collect();
    let mut a: Vec<Vector3<f64>> = s.iter().map(|x| rpy_deg(&x.q_ned_frd)).collect();
    for v in [&mut a_ref, &mut a] {
        for axis in 0..3 {
            let mut c: Vec<f64> = v.iter().map(|x| x[axis]).collect();
            unwrap_deg(&mut c);
            v.iter_mut().zip(c).for_each(|(x, c)| x[axis] = c);
        }
    }
    plot(
        "attitude.svg",
        "attitude (Z-Y-X Euler, unwrapped)",
        ref_vs(&t, &a_ref, &a, ["roll", "pitch", "yaw"], "deg"),
    )?;

    let att_err: Vec<(f64, f64)> = s
        .iter()
        .map(|x| {
            (
                x.t_s,
                crate::attitude::angle_between(&x.q_ref_ned_frd, &x.q_ned_frd).to_degrees(),
            )
        })
        .collect();
    plot(
        "attitude_error.svg",
        "attitude error, angle of q_ref⁻¹ ⊗ q",
        vec![Panel {
            y_label: "error [deg]".into(),
            series: vec![Series::new("attitude error", PALETTE[2], false, att_err)],
        }],
    )?;

    // Quaternions: keep the reference's sign continuous and the response on the same side as
    // the reference, so q and −q do not show as jumps.
    let mut q_ref: Vec<[f64; 4]> = Vec::with_capacity(s.len());
    let mut q: Vec<[f64; 4]> = Vec::with_capacity(s.len());
    let mut prev: Option<nalgebra::Quaternion<f64>> = None;
    for x in &s {
        let mut r = *x.q_ref_ned_frd.quaternion();
        if prev.is_some_and(|p| p.dot(&r) < 0.0) {
            r = -r;
        }
        let mut y = *x.q_ned_frd.quaternion();
        if r.dot(&y) < 0.0 {
            y = -y;
        }
        prev = Some(r);
        q_ref.push([r.w, r.i, r.j, r.k]);
        q.push([y.w, y.i, y.j, y.k]);
    }
    let q_panels = (0..4)
        .map(|c| Panel {
            y_label: format!("q{}", ["w", "x", "y", "z"][c]),
            series: vec![
                Series::new(
                    "reference",
                    plotters::style::BLACK,
                    true,
                    t.iter().zip(&q_ref).map(|(t, v)| (*t, v[c])).collect(),
                ),
                Series::new(
                    "response",
                    PALETTE[c],
                    false,
                    t.iter().zip(&q).map(|(t, v)| (*t, v[c])).collect(),
                ),
            ],
        })
        .collect();
    plot(
        "quaternion.svg",
        "attitude quaternion (FRD → NED)",
        q_panels,
    )?;

    let v_ref: Vec<Vector3<f64>> = refs.iter().map(|r| r.v_ned).collect();
    let v: Vec<Vector3<f64>> = s.iter().map(|x| x.v_ned).collect();
    plot(
        "velocity.svg",
        "linear velocity (NED)",
        ref_vs(&t, &v_ref, &v, ["v north", "v east", "v down"], "m/s"),
    )?;

    let w_ref: Vec<Vector3<f64>> = refs
        .iter()
        .map(|r| r.omega_frd.map(f64::to_degrees))
        .collect();
    let w: Vec<Vector3<f64>> = s.iter().map(|x| x.omega_frd.map(f64::to_degrees)).collect();
    plot(
        "angular_velocity.svg",
        "angular velocity (FRD)",
        ref_vs(
            &t,
            &w_ref,
            &w,
            ["p (roll rate)", "q (pitch rate)", "r (yaw rate)"],
            "deg/s",
        ),
    )?;

    let rpm: Vec<[f64; ROTORS]> = s.iter().map(|x| x.rpm).collect();
    plot(
        "rotor_rpm.svg",
        "rotor speed",
        rotor_pairs(&t, &rpm, "speed [RPM]", 1.0),
    )?;
    let thrust: Vec<[f64; ROTORS]> = s.iter().map(|x| x.thrust_n).collect();
    plot(
        "rotor_thrust.svg",
        "rotor thrust",
        rotor_pairs(&t, &thrust, "thrust [N]", 1.0),
    )?;
    let shaft: Vec<[f64; ROTORS]> = s.iter().map(|x| x.shaft_rad).collect();
    plot(
        "shaft_angles.svg",
        "shaft angles δ",
        rotor_pairs(&t, &shaft, "δ [deg]", 180.0 / std::f64::consts::PI),
    )?;
    Ok(files)
}
