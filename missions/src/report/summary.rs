//! Per-segment tracking statistics and pass/fail against the mission's tolerances.
//!
//! Position error is `‖p − p_ref‖`; attitude error is the angle of `q_ref⁻¹ ⊗ q` on the shortest
//! path (so q and −q agree, and 359° of yaw is 1° of error). A segment's check window is
//! `[t_start + settle_s, t_end)` (the last segment includes its end); samples outside
//! `[0, duration]` are not checked. RMS = √(mean e²).

use serde::Serialize;

use super::log::{LogRow, LogSample};
use crate::attitude::angle_between;
use crate::{Mission, ProfileKind, Tolerance};

/// Largest allowed gap between consecutive log rows inside the mission [s]: more means lost
/// data, and the maxima could hide there.
pub const MAX_LOG_GAP_S: f64 = 0.25;

/// Statistics of one segment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentSummary {
    /// Segment index (0-based).
    pub index: usize,
    /// Segment name.
    pub name: String,
    /// Profile.
    pub profile: ProfileKind,
    /// Start [s].
    pub t_start_s: f64,
    /// End [s].
    pub t_end_s: f64,
    /// Start of the check window (after settling) [s].
    pub check_from_s: f64,
    /// False when the settle time covers the whole segment (nothing to check).
    pub checked: bool,
    /// Samples in the check window.
    pub samples: usize,
    /// RMS position error [m] (None without samples).
    pub position_rms_m: Option<f64>,
    /// Maximum position error [m].
    pub position_max_m: Option<f64>,
    /// Time of the maximum position error [s].
    pub position_max_at_s: Option<f64>,
    /// RMS attitude error [deg].
    pub attitude_rms_deg: Option<f64>,
    /// Maximum attitude error [deg].
    pub attitude_max_deg: Option<f64>,
    /// Time of the maximum attitude error [s].
    pub attitude_max_at_s: Option<f64>,
    /// Tolerances applied.
    pub tolerance: Tolerance,
    /// Why it failed (empty when it passed).
    pub failures: Vec<String>,
    /// Within every tolerance.
    pub pass: bool,
}

/// Statistics of a whole run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Mission name.
    pub mission: String,
    /// What the mission reproduces.
    pub reproduces: String,
    /// Thesis figures to compare with.
    pub thesis_figures: Vec<String>,
    /// Mission duration [s].
    pub duration_s: f64,
    /// Rows given.
    pub rows: usize,
    /// Rows skipped as unusable (non-finite time, invalid quaternion).
    pub skipped_rows: usize,
    /// First and last logged time [s] (None without usable rows).
    pub log_span_s: Option<(f64, f64)>,
    /// Largest gap between consecutive rows inside the mission [s].
    pub max_gap_s: f64,
    /// RMS position error over all checked samples [m].
    pub position_rms_m: Option<f64>,
    /// Maximum position error over all checked samples [m].
    pub position_max_m: Option<f64>,
    /// RMS attitude error over all checked samples [deg].
    pub attitude_rms_deg: Option<f64>,
    /// Maximum attitude error over all checked samples [deg].
    pub attitude_max_deg: Option<f64>,
    /// Per-segment statistics.
    pub segments: Vec<SegmentSummary>,
    /// Run-level failures (coverage, gaps).
    pub failures: Vec<String>,
    /// Every segment passed and the log covers the mission.
    pub pass: bool,
}

#[derive(Default)]
struct Acc {
    n: usize,
    sum_sq: f64,
    max: f64,
    max_at: f64,
}

impl Acc {
    fn add(&mut self, e: f64, t: f64) {
        self.n += 1;
        self.sum_sq += e * e;
        if self.n == 1 || e > self.max {
            self.max = e;
            self.max_at = t;
        }
    }
    fn rms(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum_sq / self.n as f64).sqrt())
    }
    fn max(&self) -> Option<(f64, f64)> {
        (self.n > 0).then_some((self.max, self.max_at))
    }
}

/// Compute the statistics of a run log against its mission.
pub fn summarize(rows: &[LogRow], mission: &Mission) -> Summary {
    let samples: Vec<LogSample> = rows
        .iter()
        .filter(|r| r.t_s.is_finite())
        .filter_map(LogRow::sample)
        .collect();
    let duration = mission.duration();
    let segs = mission.segments();
    let mut pos: Vec<Acc> = segs.iter().map(|_| Acc::default()).collect();
    let mut att: Vec<Acc> = segs.iter().map(|_| Acc::default()).collect();
    let (mut pos_all, mut att_all) = (Acc::default(), Acc::default());
    let mut max_gap_s: f64 = 0.0;
    let mut prev_t: Option<f64> = None;
    for s in &samples {
        if let Some(p) = prev_t {
            // Only gaps overlapping the mission matter.
            if s.t_s > 0.0 && p < duration {
                max_gap_s = max_gap_s.max(s.t_s - p);
            }
        }
        prev_t = Some(s.t_s);
        if !(0.0..=duration).contains(&s.t_s) {
            continue;
        }
        let k = mission.segment_index_at(s.t_s);
        let Some(seg) = segs.get(k) else { continue };
        if s.t_s < seg.t_start_s + seg.tolerance.settle_s {
            continue;
        }
        let e_p = (s.p_ned - s.p_ref_ned).norm();
        let e_q = angle_between(&s.q_ref_ned_frd, &s.q_ned_frd).to_degrees();
        if !(e_p.is_finite() && e_q.is_finite()) {
            continue;
        }
        pos[k].add(e_p, s.t_s);
        att[k].add(e_q, s.t_s);
        pos_all.add(e_p, s.t_s);
        att_all.add(e_q, s.t_s);
    }

    let segments: Vec<SegmentSummary> = segs
        .iter()
        .enumerate()
        .map(|(k, seg)| {
            let tol = seg.tolerance;
            let check_from_s = seg.t_start_s + tol.settle_s;
            let checked = check_from_s < seg.t_end_s();
            let (p, a) = (&pos[k], &att[k]);
            let mut failures = Vec::new();
            if checked && p.n == 0 {
                failures.push(format!(
                    "no samples in the check window {check_from_s:.3}–{:.3} s",
                    seg.t_end_s()
                ));
            }
            let mut bound = |what: &str, value: Option<f64>, limit: Option<f64>, unit: &str| {
                if let (Some(v), Some(l)) = (value, limit)
                    && v > l
                {
                    failures.push(format!("{what} {v:.4} {unit} > {l} {unit}"));
                }
            };
            bound(
                "max position error",
                p.max().map(|m| m.0),
                Some(tol.position_max_m),
                "m",
            );
            bound("RMS position error", p.rms(), tol.position_rms_m, "m");
            bound(
                "max attitude error",
                a.max().map(|m| m.0),
                Some(tol.attitude_max_deg),
                "deg",
            );
            bound("RMS attitude error", a.rms(), tol.attitude_rms_deg, "deg");
            SegmentSummary {
                index: k,
                name: seg.name.clone(),
                profile: seg.profile,
                t_start_s: seg.t_start_s,
                t_end_s: seg.t_end_s(),
                check_from_s,
                checked,
                samples: p.n,
                position_rms_m: p.rms(),
                position_max_m: p.max().map(|m| m.0),
                position_max_at_s: p.max().map(|m| m.1),
                attitude_rms_deg: a.rms(),
                attitude_max_deg: a.max().map(|m| m.0),
                attitude_max_at_s: a.max().map(|m| m.1),
                tolerance: tol,
                pass: failures.is_empty(),
                failures,
            }
        })
        .collect();

    let log_span_s = match (samples.first(), samples.last()) {
        (Some(a), Some(b)) => Some((a.t_s, b.t_s)),
        _ => None,
    };
    let mut failures = Vec::new();
    match log_span_s {
        None => failures.push("no usable rows".to_string()),
        Some((first, last)) => {
            if first > MAX_LOG_GAP_S {
                failures.push(format!(
                    "log starts at {first:.3} s, after the mission start"
                ));
            }
            if last < duration - MAX_LOG_GAP_S {
                failures.push(format!(
                    "log ends at {last:.3} s, before the mission end {duration:.3} s"
                ));
            }
        }
    }
    if max_gap_s > MAX_LOG_GAP_S {
        failures.push(format!(
            "gap of {max_gap_s:.3} s between log rows (> {MAX_LOG_GAP_S} s)"
        ));
    }
    let pass = failures.is_empty() && segments.iter().all(|s| s.pass);
    Summary {
        mission: mission.name().to_string(),
        reproduces: mission.reproduces().to_string(),
        thesis_figures: mission.thesis_figures().to_vec(),
        duration_s: duration,
        rows: rows.len(),
        skipped_rows: rows.len() - samples.len(),
        log_span_s,
        max_gap_s,
        position_rms_m: pos_all.rms(),
        position_max_m: pos_all.max().map(|m| m.0),
        attitude_rms_deg: att_all.rms(),
        attitude_max_deg: att_all.max().map(|m| m.0),
        segments,
        failures,
        pass,
    }
}

fn opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map_or_else(|| "–".to_string(), |x| format!("{:.*}", digits, x * scale))
}

impl Summary {
    /// Markdown: a header and one table row per segment (errors in mm and degrees).
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let verdict = if self.pass { "PASS" } else { "FAIL" };
        s.push_str(&format!("# {}: {verdict}\n\n", self.mission));
        s.push_str(&format!("Reproduces: {}\n\n", self.reproduces));
        if !self.thesis_figures.is_empty() {
            s.push_str(&format!(
                "Compare with: {}\n\n",
                self.thesis_figures.join(", ")
            ));
        }
        s.push_str(&format!(
            "Duration {:.2} s, {} rows ({} skipped), largest gap {:.3} s.\n\n",
            self.duration_s, self.rows, self.skipped_rows, self.max_gap_s
        ));
        s.push_str(&format!(
            "Overall: position RMS {} mm, max {} mm; attitude RMS {}°, max {}°.\n\n",
            opt(self.position_rms_m, 1e3, 2),
            opt(self.position_max_m, 1e3, 2),
            opt(self.attitude_rms_deg, 1.0, 3),
            opt(self.attitude_max_deg, 1.0, 3)
        ));
        s.push_str("| # | segment | profile | t [s] | checked from [s] | samples | pos RMS [mm] | pos max [mm] | tol [mm] | att RMS [°] | att max [°] | tol [°] | result |\n");
        s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for g in &self.segments {
            let result = match (g.checked, g.pass) {
                (false, _) => "not checked".to_string(),
                (true, true) => "pass".to_string(),
                (true, false) => format!("FAIL: {}", g.failures.join("; ")),
            };
            s.push_str(&format!(
                "| {} | {} | {:?} | {:.2}–{:.2} | {:.2} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                g.index,
                g.name,
                g.profile,
                g.t_start_s,
                g.t_end_s,
                g.check_from_s,
                g.samples,
                opt(g.position_rms_m, 1e3, 2),
                opt(g.position_max_m, 1e3, 2),
                opt(Some(g.tolerance.position_max_m), 1e3, 1),
                opt(g.attitude_rms_deg, 1.0, 3),
                opt(g.attitude_max_deg, 1.0, 3),
                opt(Some(g.tolerance.attitude_max_deg), 1.0, 2),
                result
            ));
        }
        if !self.failures.is_empty() {
            s.push_str("\nRun-level failures:\n\n");
            for f in &self.failures {
                s.push_str(&format!("- {f}\n"));
            }
        }
        s
    }

    /// Pretty JSON of the whole summary.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(self)
    }
}
