//! `errors.svg`: histograms of the four error metrics over a campaign's runs, in the look of
//! the flight report's plots (`report::plot`: white, sans-serif titles, the same palette).
//! Each panel shows every run (blue) with the failed runs' share in red, and the mission's
//! default tolerance as a dashed line on the maximum-error panels.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::results::{CampaignMeta, RunRecord};
use super::stats::METRICS;
use crate::report::ReportError;

/// Figure size [px] (2 × 2 panels).
const WIDTH_PX: u32 = 1000;
const HEIGHT_PX: u32 = 700;
/// Bins per histogram.
const BINS: usize = 30;
/// The report's palette: red and blue (report::plot::PALETTE[0], [2]); amber tolerance line.
const FAIL: RGBColor = RGBColor(214, 39, 40);
const ALL: RGBColor = RGBColor(31, 119, 180);
const TOLERANCE: RGBColor = RGBColor(230, 160, 40);

fn plot_err(file: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Plot {
        file: file.to_path_buf(),
        message: e.to_string(),
    }
}

/// Bin counts (all, failed) over [0, hi) with `BINS` bins (values ≥ hi land in the last bin).
fn histogram(values: &[(f64, bool)], hi: f64) -> Vec<(f64, f64, u32, u32)> {
    let w = hi / BINS as f64;
    let mut bins: Vec<(f64, f64, u32, u32)> = (0..BINS)
        .map(|k| (k as f64 * w, (k + 1) as f64 * w, 0, 0))
        .collect();
    for &(v, pass) in values {
        let k = ((v / w) as usize).min(BINS - 1);
        bins[k].2 += 1;
        if !pass {
            bins[k].3 += 1;
        }
    }
    bins
}

/// Write the histograms of `records` to `path`.
pub fn write_error_histograms(
    path: &Path,
    meta: &CampaignMeta,
    records: &[RunRecord],
) -> Result<PathBuf, ReportError> {
    let root = SVGBackend::new(path, (WIDTH_PX, HEIGHT_PX)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let title = format!(
        "{}: tracking errors over {} runs ({} failed)",
        meta.mission,
        records.len(),
        records.iter().filter(|r| !r.pass).count()
    );
    let root = root
        .titled(&title, ("sans-serif", 22))
        .map_err(|e| plot_err(path, e))?;
    let tolerances = [
        None,
        Some(meta.position_max_tol_m * 1e3),
        None,
        Some(meta.attitude_max_tol_deg),
    ];
    for ((area, (name, unit, get)), tol) in root
        .split_evenly((2, 2))
        .iter()
        .zip(METRICS.iter())
        .zip(tolerances)
    {
        let values: Vec<(f64, bool)> = records
            .iter()
            .filter_map(|r| get(r).filter(|v| v.is_finite()).map(|v| (v, r.pass)))
            .collect();
        let data_max = values.iter().map(|v| v.0).fold(0.0, f64::max);
        let hi = (data_max.max(tol.unwrap_or(0.0)) * 1.05).max(1e-6);
        let bins = histogram(&values, hi);
        let top = bins.iter().map(|b| b.2).max().unwrap_or(0).max(1);
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .margin_right(24)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..hi, 0.0..(f64::from(top) * 1.1))
            .map_err(|e| plot_err(path, e))?;
        chart
            .configure_mesh()
            .x_desc(format!("{name} [{unit}]"))
            .y_desc("runs")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| plot_err(path, e))?;
        chart
            .draw_series(bins.iter().filter(|b| b.2 > 0).map(|&(x0, x1, n, _)| {
                Rectangle::new([(x0, 0.0), (x1, f64::from(n))], ALL.mix(0.75).filled())
            }))
            .map_err(|e| plot_err(path, e))?
            .label("all runs")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], ALL.filled()));
        if values.iter().any(|v| !v.1) {
            chart
                .draw_series(bins.iter().filter(|b| b.3 > 0).map(|&(x0, x1, _, f)| {
                    Rectangle::new([(x0, 0.0), (x1, f64::from(f))], FAIL.filled())
                }))
                .map_err(|e| plot_err(path, e))?
                .label("failed runs")
                .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], FAIL.filled()));
        }
        if let Some(t) = tol {
            let style = TOLERANCE.stroke_width(2);
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(t, 0.0), (t, f64::from(top) * 1.1)],
                    6,
                    4,
                    style,
                ))
                .map_err(|e| plot_err(path, e))?
                .label("tolerance")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()
            .map_err(|e| plot_err(path, e))?;
    }
    root.present().map_err(|e| plot_err(path, e))?;
    Ok(path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_counts_every_value_once() {
        let v = [(0.0, true), (0.5, false), (0.99, true), (5.0, false)];
        let b = histogram(&v, 1.0);
        assert_eq!(b.iter().map(|b| b.2).sum::<u32>(), 4);
        assert_eq!(b.iter().map(|b| b.3).sum::<u32>(), 2);
        assert_eq!(b[BINS - 1].2, 2, "0.99 and the out-of-range 5.0");
    }
}
