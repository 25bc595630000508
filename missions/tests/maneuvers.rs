//! Every shipped maneuver file loads, says what it reproduces, and returns to its start pose.

mod common;

use missions::attitude::angle_between;

const EXPECTED: [&str; 15] = [
    "circle_rotating",
    "figure8_45deg",
    "flips_x",
    "flips_y",
    "flips_z",
    "hover",
    "pitch_85",
    "roll_85",
    "translate_and_roll",
    "translate_x",
    "translate_y",
    "translate_z",
    "upside_down_hover",
    "yaw_360",
    "yaw_90",
];

#[test]
fn every_shipped_maneuver_loads_and_is_described() {
    let files = common::maneuver_files();
    let stems: Vec<String> = files
        .iter()
        .map(|f| f.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(stems, EXPECTED);
    for f in &files {
        let m = missions::Mission::load(f).unwrap_or_else(|e| panic!("{e}"));
        let stem = f.file_stem().unwrap().to_string_lossy();
        assert_eq!(m.name(), stem, "name matches file");
        assert!(!m.description().is_empty() && !m.reproduces().is_empty());
        let thesis = m.reproduces().starts_with("seed thesis");
        assert!(
            thesis || m.reproduces().starts_with("beyond the thesis"),
            "{stem}: {}",
            m.reproduces()
        );
        if thesis {
            assert!(
                !m.thesis_figures().is_empty(),
                "{stem} names its thesis figures"
            );
            // Thesis maneuvers are held to the thesis floor everywhere.
            for s in m.segments() {
                assert_eq!(s.tolerance.position_max_m, 0.05, "{stem}/{}", s.name);
                assert_eq!(s.tolerance.attitude_max_deg, 1.0, "{stem}/{}", s.name);
            }
        }
        assert!(m.duration() <= 40.0 + 1e-9, "{stem}: {} s", m.duration());
        assert!(m.duration() >= 20.0, "{stem}: {} s", m.duration());
    }
}

#[test]
fn every_maneuver_ends_where_it_started_at_rest() {
    for f in common::maneuver_files() {
        let m = missions::Mission::load(&f).unwrap();
        let (p0, q0) = m.initial_pose();
        let end = m.reference_at(m.duration());
        assert!(
            (end.p_ned - p0).norm() < 1e-9,
            "{}: ends at {:?}",
            m.name(),
            end.p_ned
        );
        assert!(
            angle_between(&end.q_ned_frd, &q0) < 1e-9,
            "{}: attitude",
            m.name()
        );
        assert!(
            end.v_ned.norm() < 1e-12 && end.omega_frd.norm() < 1e-12,
            "{}: at rest",
            m.name()
        );
        // First and last segments are holds, so tracking is judged on a settled vehicle.
        assert_eq!(m.segments()[0].profile, missions::ProfileKind::Hold);
        assert_eq!(
            m.segments().last().unwrap().profile,
            missions::ProfileKind::Hold
        );
    }
}

#[test]
fn targets_are_reached() {
    let m = common::maneuver("pitch_85");
    let r = m.reference_at(12.0);
    let (_, pitch, _) = missions::attitude::to_rpy(&r.q_ned_frd);
    assert!((pitch.to_degrees() - 85.0).abs() < 1e-9);
    let m = common::maneuver("translate_x");
    assert!((m.reference_at(12.0).p_ned - nalgebra::Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
    let m = common::maneuver("upside_down_hover");
    let r = m.reference_at(15.0);
    let down_in_body = r
        .q_ned_frd
        .inverse_transform_vector(&nalgebra::Vector3::z());
    assert!(
        (down_in_body + nalgebra::Vector3::z()).norm() < 1e-9,
        "body z points up"
    );
}
