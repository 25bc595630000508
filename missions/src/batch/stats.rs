//! Campaign statistics: success rate and percentiles of the tracking errors over the runs.
//!
//! Percentiles interpolate linearly between order statistics (Hyndman & Fan 1996, definition
//! 7, the default of R, NumPy and Excel): p(q) = x_⌊h⌋ + (h − ⌊h⌋)(x_⌊h⌋+1 − x_⌊h⌋),
//! h = (n − 1) q on the ascending values. Runs without checked samples are counted, not
//! averaged.

use serde::Serialize;

use super::results::{CampaignMeta, RunRecord};

/// Percentiles reported, as fractions.
pub const PERCENTILES: [f64; 4] = [0.5, 0.9, 0.95, 0.99];

/// Distribution of one error metric over the runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricStats {
    /// Metric column name (`pos_max_mm`, ...).
    pub name: String,
    /// Unit.
    pub unit: String,
    /// Runs with a value.
    pub n: usize,
    /// Mean (None without values).
    pub mean: Option<f64>,
    /// Smallest value.
    pub min: Option<f64>,
    /// Values at [`PERCENTILES`], in order.
    pub percentiles: Vec<Option<f64>>,
    /// Largest value.
    pub max: Option<f64>,
}

/// Summary of a campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignSummary {
    /// The campaign.
    pub meta: CampaignMeta,
    /// Runs in the table.
    pub runs: usize,
    /// Runs within every tolerance.
    pub passed: usize,
    /// passed / runs (0 without runs).
    pub pass_rate: f64,
    /// Error distributions: position RMS and max [mm], attitude RMS and max [deg].
    pub metrics: Vec<MetricStats>,
    /// Failed runs (index, reason), in run order.
    pub failed: Vec<(u64, String)>,
}

/// Percentile `q` ∈ [0, 1] of ascending `sorted` (definition 7).
pub fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let h = (n - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

fn metric(name: &str, unit: &str, values: impl Iterator<Item = Option<f64>>) -> MetricStats {
    let mut v: Vec<f64> = values.flatten().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    MetricStats {
        name: name.to_string(),
        unit: unit.to_string(),
        n,
        mean: (n > 0).then(|| v.iter().sum::<f64>() / n as f64),
        min: v.first().copied(),
        percentiles: PERCENTILES.iter().map(|q| percentile(&v, *q)).collect(),
        max: v.last().copied(),
    }
}

/// Column accessors of the four error metrics (name, unit, getter).
pub type MetricColumn = (&'static str, &'static str, fn(&RunRecord) -> Option<f64>);

/// The error metrics, in report order.
pub const METRICS: [MetricColumn; 4] = [
    ("pos_rms_mm", "mm", |r| r.pos_rms_mm),
    ("pos_max_mm", "mm", |r| r.pos_max_mm),
    ("att_rms_deg", "deg", |r| r.att_rms_deg),
    ("att_max_deg", "deg", |r| r.att_max_deg),
];

/// Statistics of `records` (in run order) of campaign `meta`.
pub fn summarize_campaign(meta: &CampaignMeta, records: &[RunRecord]) -> CampaignSummary {
    let passed = records.iter().filter(|r| r.pass).count();
    CampaignSummary {
        meta: meta.clone(),
        runs: records.len(),
        passed,
        pass_rate: if records.is_empty() {
            0.0
        } else {
            passed as f64 / records.len() as f64
        },
        metrics: METRICS
            .iter()
            .map(|(name, unit, get)| metric(name, unit, records.iter().map(get)))
            .collect(),
        failed: records
            .iter()
            .filter(|r| !r.pass)
            .map(|r| (r.run, r.failure.clone()))
            .collect(),
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_string(), |x| format!("{x:.digits$}"))
}

/// Failed runs listed in the text summaries (all are in the table).
const FAILED_LISTED: usize = 20;

impl CampaignSummary {
    /// Percentile table, one line per metric (for the terminal and Markdown).
    fn metric_rows(&self, md: bool) -> Vec<String> {
        self.metrics
            .iter()
            .map(|m| {
                let digits = if m.unit == "mm" { 2 } else { 3 };
                let p: Vec<String> = m.percentiles.iter().map(|v| opt(*v, digits)).collect();
                let cells = [
                    format!("{} [{}]", m.name, m.unit),
                    opt(m.mean, digits),
                    p[0].clone(),
                    p[1].clone(),
                    p[2].clone(),
                    p[3].clone(),
                    opt(m.max, digits),
                ];
                if md {
                    format!("| {} |", cells.join(" | "))
                } else {
                    format!(
                        "  {:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
                        cells[0], cells[1], cells[2], cells[3], cells[4], cells[5], cells[6]
                    )
                }
            })
            .collect()
    }

    fn headline(&self) -> String {
        format!(
            "{}: {}/{} runs passed ({:.1} %), seed {}, {} runs in the campaign",
            self.meta.mission,
            self.passed,
            self.runs,
            100.0 * self.pass_rate,
            self.meta.seed,
            self.meta.runs
        )
    }

    /// Plain text for the terminal.
    pub fn to_text(&self) -> String {
        let mut s = format!("{}\n", self.headline());
        s.push_str(&format!(
            "  {:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
            "metric", "mean", "p50", "p90", "p95", "p99", "max"
        ));
        for line in self.metric_rows(false) {
            s.push_str(&line);
            s.push('\n');
        }
        for (run, why) in self.failed.iter().take(FAILED_LISTED) {
            s.push_str(&format!("  run {run} FAIL: {why}\n"));
        }
        if self.failed.len() > FAILED_LISTED {
            s.push_str(&format!(
                "  … {} more failed runs in results.csv\n",
                self.failed.len() - FAILED_LISTED
            ));
        }
        s
    }

    /// Markdown report.
    pub fn to_markdown(&self) -> String {
        let mut s = format!("# Campaign {}: {}\n\n", self.meta.mission, self.headline());
        s.push_str(&format!(
            "Airframe {}, variations: {}; landing {}.\n\n",
            self.meta.airframe,
            self.meta.vary.join(", "),
            if self.meta.land { "flown" } else { "skipped" }
        ));
        s.push_str("| metric | mean | p50 | p90 | p95 | p99 | max |\n");
        s.push_str("|---|---|---|---|---|---|---|\n");
        for line in self.metric_rows(true) {
            s.push_str(&line);
            s.push('\n');
        }
        if !self.failed.is_empty() {
            s.push_str("\n## Failed runs\n\n");
            for (run, why) in self.failed.iter().take(FAILED_LISTED) {
                s.push_str(&format!("- run {run}: {why}\n"));
            }
            if self.failed.len() > FAILED_LISTED {
                s.push_str(&format!(
                    "- … {} more in results.csv\n",
                    self.failed.len() - FAILED_LISTED
                ));
            }
        }
        s
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_follow_definition_7() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&v, 0.5), Some(3.0));
        assert_eq!(percentile(&v, 0.9), Some(4.6));
        assert_eq!(percentile(&v, 1.0), Some(5.0));
        assert_eq!(percentile(&v, 0.0), Some(1.0));
        assert_eq!(percentile(&[7.0], 0.99), Some(7.0));
        assert_eq!(percentile(&[], 0.5), None);
    }
}
