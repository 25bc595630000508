//! The report on synthetic data with known errors: RMS, max, settle exclusion, pass/fail,
//! coverage, CSV round trip, and the written files.

mod common;

use missions::Mission;
use missions::report::{LogRow, LogSample, LogWriter, read_log, summarize, write_report};
use nalgebra::{UnitQuaternion, Vector3};

fn mission(seg1_rms_m: f64) -> Mission {
    let text = format!(
        r#"
name = "synthetic"
description = "known errors"
reproduces = "test"
thesis_figures = ["Figure 27"]
[tolerance]
position_max_m = 0.05
attitude_max_deg = 1.0
settle_s = 0.5
[[segment]]
name = "hold"
duration_s = 2.0
profile = "hold"
tolerance = {{ settle_s = 1.0 }}
[[segment]]
name = "move"
duration_s = 4.0
profile = "smooth"
position_ned_m = [1.0, 0.0, 0.0]
attitude = {{ about = "x", rotate_deg = 360 }}
tolerance = {{ position_rms_m = {seg1_rms_m} }}
[[segment]]
name = "hold end"
duration_s = 4.0
profile = "hold"
"#
    );
    Mission::from_toml_str(&text, "synthetic.toml").expect("synthetic mission is valid")
}

/// Rows at 100 Hz from −0.5 s to 10 s. Errors:
/// - before 0 and in segment 0's settle window: 0.3 m and 5° (must be ignored);
/// - segment 0 after settling: 0.01 m, 0.5°;
/// - segment 1: 0.03 m and 0.01 m alternating (RMS √0.0005), 0.5°;
/// - segment 2: 0 m, 2° (fails the 1° bound).
fn rows(m: &Mission) -> Vec<LogRow> {
    (-50..=1000)
        .map(|k| {
            let t = k as f64 / 100.0;
            let r = m.reference_at(t);
            let (e_p, e_deg) = if t < 1.0 {
                (0.3, 5.0)
            } else if t < 2.0 {
                (0.01, 0.5)
            } else if t < 6.0 {
                (if k % 2 == 0 { 0.03 } else { 0.01 }, 0.5)
            } else {
                (0.0, 2.0)
            };
            let q_err = UnitQuaternion::from_scaled_axis(
                Vector3::new(1.0, -2.0, 0.5).normalize() * f64::to_radians(e_deg),
            );
            let s = LogSample {
                t_s: t,
                p_ref_ned: r.p_ned,
                q_ref_ned_frd: r.q_ned_frd,
                p_ned: r.p_ned + Vector3::new(0.0, 0.6, -0.8) * e_p,
                v_ned: r.v_ned,
                q_ned_frd: r.q_ned_frd * q_err,
                omega_frd: r.omega_frd,
                p_sp_ned: r.p_ned,
                q_sp_wxyz: [f64::NAN; 4],
                thrust_n: [12.2, 12.2, 12.2, 12.2, 0.0, 0.0],
                rpm: [2600.0 + 100.0 * t.sin(), 2600.0, 2600.0, 2600.0, 0.0, 0.0],
                shaft_rad: [
                    0.0,
                    0.0,
                    -t.min(6.0) * std::f64::consts::PI / 2.0,
                    0.0,
                    0.0,
                    0.0,
                ],
            };
            LogRow::from(&s)
        })
        .collect()
}

fn close(a: Option<f64>, b: f64, tol: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() < tol)
}

#[test]
fn statistics_per_segment_honour_settle_times() {
    let m = mission(0.025);
    let s = summarize(&rows(&m), &m);
    assert_eq!(s.segments.len(), 3);
    let [s0, s1, s2] = [&s.segments[0], &s.segments[1], &s.segments[2]];
    // Windows: [1, 2) → 100 rows, [2.5, 6) → 350 rows, [6.5, 10] → 351 rows.
    assert_eq!((s0.samples, s1.samples, s2.samples), (100, 350, 351));
    assert!(close(s0.position_max_m, 0.01, 1e-12) && close(s0.position_rms_m, 0.01, 1e-12));
    assert!(close(s0.attitude_max_deg, 0.5, 1e-9) && close(s0.attitude_rms_deg, 0.5, 1e-9));
    assert!(
        close(s1.position_max_m, 0.03, 1e-12),
        "{:?}",
        s1.position_max_m
    );
    assert!(
        close(s1.position_rms_m, 0.0005f64.sqrt(), 1e-12),
        "{:?}",
        s1.position_rms_m
    );
    assert!(close(s2.position_max_m, 0.0, 1e-12) && close(s2.attitude_max_deg, 2.0, 1e-9));
    assert!(s0.pass && s1.pass && !s2.pass);
    assert!(
        s2.failures[0].contains("max attitude error"),
        "{:?}",
        s2.failures
    );
    assert!(
        !s.pass && s.failures.is_empty(),
        "run-level failures {:?}",
        s.failures
    );
    assert!(close(s.position_max_m, 0.03, 1e-12) && close(s.attitude_max_deg, 2.0, 1e-9));
    // The RMS bound is checked too.
    let strict = mission(0.02);
    let s = summarize(&rows(&strict), &strict);
    assert!(!s.segments[1].pass && s.segments[1].failures[0].contains("RMS position error"));
}

#[test]
fn a_perfect_run_passes_and_coverage_is_checked() {
    let m = mission(0.025);
    let mut perfect = rows(&m);
    for r in &mut perfect {
        (r.x_m, r.y_m, r.z_m) = (r.ref_x_m, r.ref_y_m, r.ref_z_m);
        (r.qw, r.qx, r.qy, r.qz) = (r.ref_qw, r.ref_qx, r.ref_qy, r.ref_qz);
    }
    let s = summarize(&perfect, &m);
    assert!(s.pass, "{}", s.to_markdown());
    // q and −q are the same attitude.
    let mut negated = perfect.clone();
    for r in &mut negated {
        (r.qw, r.qx, r.qy, r.qz) = (-r.qw, -r.qx, -r.qy, -r.qz);
    }
    assert!(summarize(&negated, &m).pass);
    // Truncated log: fails even though every sample present is perfect.
    let truncated: Vec<LogRow> = perfect.iter().copied().filter(|r| r.t_s <= 8.0).collect();
    let s = summarize(&truncated, &m);
    assert!(
        !s.pass && s.failures.iter().any(|f| f.contains("log ends")),
        "{:?}",
        s.failures
    );
    // A hole in the log fails.
    let holed: Vec<LogRow> = perfect
        .iter()
        .copied()
        .filter(|r| !(3.0..4.0).contains(&r.t_s))
        .collect();
    let s = summarize(&holed, &m);
    assert!(
        !s.pass && s.failures.iter().any(|f| f.contains("gap")),
        "{:?}",
        s.failures
    );
    // Unusable rows are skipped and counted, not fatal.
    let mut bad = perfect.clone();
    bad[600].qw = f64::NAN;
    bad[601].ref_qw = 0.0;
    bad[601].ref_qx = 0.0;
    bad[601].ref_qy = 0.0;
    bad[601].ref_qz = 0.0;
    let s = summarize(&bad, &m);
    assert_eq!(s.skipped_rows, 2);
    assert!(s.pass);
    // No rows at all.
    let s = summarize(&[], &m);
    assert!(!s.pass && s.failures.iter().any(|f| f.contains("no usable rows")));
    assert!(s.segments.iter().all(|g| !g.pass));
}

#[test]
fn csv_round_trip() {
    let m = mission(0.025);
    let rows = rows(&m);
    let dir = common::scratch_dir("csv_round_trip");
    let path = dir.join("run.csv");
    let mut w = LogWriter::create(&path).unwrap();
    for r in &rows {
        w.write(r).unwrap();
    }
    w.flush().unwrap();
    drop(w);
    let text = std::fs::read_to_string(&path).unwrap();
    let header = text.lines().next().unwrap();
    assert!(
        header.starts_with("t_s,ref_x_m,ref_y_m,ref_z_m,ref_qw"),
        "{header}"
    );
    assert!(header.ends_with("shaft_5_rad,shaft_6_rad"), "{header}");
    assert_eq!(header.split(',').count(), 46);
    let back = read_log(&path).unwrap();
    assert_eq!(back.len(), rows.len());
    for (a, b) in back.iter().zip(&rows) {
        // NaN setpoints survive as NaN; everything else exactly (ryu round-trips f64).
        assert!(a.sp_qw.is_nan() && b.sp_qw.is_nan());
        assert_eq!(
            (a.t_s, a.x_m, a.qz, a.rpm_1, a.shaft_3_rad),
            (b.t_s, b.x_m, b.qz, b.rpm_1, b.shaft_3_rad)
        );
    }
    // A corrupt file is an error, not a panic.
    std::fs::write(dir.join("bad.csv"), "t_s,x_m\n1,2\n").unwrap();
    assert!(read_log(dir.join("bad.csv")).is_err());
}

#[test]
fn report_files_are_written_and_non_empty() {
    let m = mission(0.025);
    let dir = common::scratch_dir("report_files");
    let report = write_report(dir.join("out"), &rows(&m), &m).unwrap();
    let names: Vec<String> = report
        .files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for expected in [
        "summary.md",
        "summary.json",
        "position.svg",
        "position_error.svg",
        "attitude.svg",
        "attitude_error.svg",
        "quaternion.svg",
        "velocity.svg",
        "angular_velocity.svg",
        "rotor_rpm.svg",
        "rotor_thrust.svg",
        "shaft_angles.svg",
    ] {
        assert!(
            names.iter().any(|n| n == expected),
            "{expected} missing from {names:?}"
        );
    }
    for f in &report.files {
        let text = std::fs::read_to_string(f).unwrap();
        assert!(text.len() > 200, "{} is nearly empty", f.display());
        if f.extension().is_some_and(|e| e == "svg") {
            assert!(text.starts_with("<svg"), "{}", f.display());
            assert!(text.contains("<polyline"), "{} has no line", f.display());
            // Bounded size despite 1051 rows per series (decimation keeps it readable).
            assert!(
                text.len() < 2_000_000,
                "{}: {} bytes",
                f.display(),
                text.len()
            );
        }
    }
    let pos = std::fs::read_to_string(dir.join("out/position.svg")).unwrap();
    assert!(pos.contains("reference") && pos.contains("response") && pos.contains("t [s]"));
    let md = std::fs::read_to_string(dir.join("out/summary.md")).unwrap();
    assert!(
        md.starts_with("# synthetic: FAIL") && md.contains("hold end") && md.contains("Figure 27"),
        "{md}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap())
            .unwrap();
    assert_eq!(json["segments"].as_array().unwrap().len(), 3);
    assert_eq!(json["pass"], serde_json::Value::Bool(false));
    assert_eq!(json["segments"][1]["samples"], 350);
}

#[test]
fn report_survives_an_empty_log() {
    let m = mission(0.025);
    let dir = common::scratch_dir("report_empty");
    let report = write_report(&dir, &[], &m).unwrap();
    assert!(!report.summary.pass);
    assert!(report.files.len() >= 12);
}
