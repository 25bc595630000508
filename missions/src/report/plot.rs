//! SVG plots of a run in the manner of the thesis figures (ch. 6: reference vs response,
//! attitude, linear and angular velocity, motor RPM in pairs 1–3, 2–4, 5–6), one file each.
//!
//! Long logs are thinned with per-bucket min/max decimation, so spikes (the thesis's RPM
//! impulses) survive in a plot of a few thousand points.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::ReportError;

/// Buckets per series after decimation (each keeps its min and max, so ≤ 2× points).
const MAX_BUCKETS: usize = 1500;
/// Figure width [px] and height of one panel [px].
const WIDTH_PX: u32 = 1000;
const PANEL_PX: u32 = 260;

/// Colours: x/1 red, y/2 green, z/3 blue, 4th orange (the thesis plotted in MATLAB's palette).
pub(crate) const PALETTE: [RGBColor; 4] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
];

/// Segment boundaries: amber, distinct from the grey grid.
const BOUNDARY: RGBColor = RGBColor(230, 160, 40);

/// One line.
pub(crate) struct Series {
    pub label: String,
    pub color: RGBColor,
    pub dashed: bool,
    pub points: Vec<(f64, f64)>,
}

impl Series {
    pub fn new(
        label: impl Into<String>,
        color: RGBColor,
        dashed: bool,
        points: Vec<(f64, f64)>,
    ) -> Self {
        Self {
            label: label.into(),
            color,
            dashed,
            points,
        }
    }
}

/// One stacked sub-plot sharing the time axis.
pub(crate) struct Panel {
    pub y_label: String,
    pub series: Vec<Series>,
}

/// Keep the first and last point and, per time bucket, the min and max in time order.
pub(crate) fn decimate(points: &[(f64, f64)], buckets: usize) -> Vec<(f64, f64)> {
    if points.len() <= 2 * buckets || buckets == 0 {
        return points.to_vec();
    }
    let per = points.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for chunk in points.chunks(per) {
        let mut lo = chunk[0];
        let mut hi = chunk[0];
        for p in chunk {
            if p.1 < lo.1 {
                lo = *p;
            }
            if p.1 > hi.1 {
                hi = *p;
            }
        }
        if lo.0 <= hi.0 {
            out.push(lo);
            if hi != lo {
                out.push(hi);
            }
        } else {
            out.push(hi);
            out.push(lo);
        }
    }
    if let (Some(first), Some(last)) = (points.first(), points.last()) {
        if out.first() != Some(first) {
            out.insert(0, *first);
        }
        if out.last() != Some(last) {
            out.push(*last);
        }
    }
    out
}

fn range(points: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    points
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((a, b)) => Some((a.min(v), b.max(v))),
        })
}

fn padded(r: Option<(f64, f64)>) -> (f64, f64) {
    let (lo, hi) = r.unwrap_or((-1.0, 1.0));
    let span = hi - lo;
    // A flat line still gets a visible band so its value can be read.
    let pad = if span > 1e-9 {
        0.06 * span
    } else {
        (0.05 * lo.abs()).max(1e-3)
    };
    (lo - pad, hi + pad)
}

fn plot_err(file: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Plot {
        file: file.to_path_buf(),
        message: e.to_string(),
    }
}

/// Draw stacked panels over time into an SVG file, with faint lines at segment starts.
pub(crate) fn write_panels(
    path: &Path,
    title: &str,
    panels: &[Panel],
    boundaries_s: &[f64],
) -> Result<PathBuf, ReportError> {
    let n = panels.len().max(1);
    let height = 40 + PANEL_PX * n as u32;
    let root = SVGBackend::new(path, (WIDTH_PX, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| plot_err(path, e))?;
    let areas = root.split_evenly((n, 1));
    let t_data = range(
        panels
            .iter()
            .flat_map(|p| p.series.iter())
            .flat_map(|s| s.points.iter().map(|p| p.0)),
    );
    let (t0, t1) = match t_data {
        Some((a, b)) if b > a => (a, b),
        other => padded(other),
    };
    for (i, (panel, area)) in panels.iter().zip(areas.iter()).enumerate() {
        let (y0, y1) = padded(range(
            panel
                .series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1)),
        ));
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .margin_right(24)
            .x_label_area_size(if i + 1 == n { 36 } else { 22 })
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(|e| plot_err(path, e))?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(panel.y_label.as_str())
            .light_line_style(WHITE.mix(0.0));
        if i + 1 == n {
            mesh.x_desc("t [s]");
        }
        mesh.draw().map_err(|e| plot_err(path, e))?;
        for &b in boundaries_s.iter().filter(|b| **b > t0 && **b < t1) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(b, y0), (b, y1)],
                    BOUNDARY.mix(0.7).stroke_width(2),
                )))
                .map_err(|e| plot_err(path, e))?;
        }
        for s in &panel.series {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            let pts = decimate(&pts, MAX_BUCKETS);
            let color = s.color;
            let style = ShapeStyle {
                color: color.to_rgba(),
                filled: false,
                stroke_width: if s.dashed { 2 } else { 1 },
            };
            let anno = if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts, 6, 4, style))
                    .map_err(|e| plot_err(path, e))?
            } else {
                chart
                    .draw_series(LineSeries::new(pts, style))
                    .map_err(|e| plot_err(path, e))?
            };
            anno.label(s.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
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
    fn decimation_keeps_spikes_ends_and_order() {
        let mut pts: Vec<(f64, f64)> = (0..100_000).map(|i| (i as f64 * 1e-3, 0.0)).collect();
        pts[54_321].1 = 7.0;
        pts[77_777].1 = -3.0;
        let d = decimate(&pts, 500);
        assert!(d.len() <= 1002, "{}", d.len());
        assert!(d.contains(&pts[54_321]) && d.contains(&pts[77_777]));
        assert_eq!((d.first(), d.last()), (pts.first(), pts.last()));
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "time order");
        let short: Vec<(f64, f64)> = pts[..10].to_vec();
        assert_eq!(decimate(&short, 500), short);
    }
}
