//! Bad mission files are rejected with an error that names the file and the field.

use missions::{Mission, MissionError};

const HEADER: &str = r#"
name = "t"
description = "test"
reproduces = "test"
[tolerance]
position_max_m = 0.05
attitude_max_deg = 1.0
"#;

fn with_segments(segments: &str) -> String {
    format!("{HEADER}\n{segments}")
}

fn invalid_field(text: &str) -> String {
    match Mission::from_toml_str(text, "bad.toml") {
        Err(e @ MissionError::Invalid { .. }) => {
            let msg = e.to_string();
            assert!(msg.starts_with("bad.toml: "), "file not named: {msg}");
            e.field().expect("Invalid has a field").to_string()
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
}

fn parse_message(text: &str) -> String {
    match Mission::from_toml_str(text, "bad.toml") {
        Err(e @ MissionError::Parse { .. }) => {
            let msg = e.to_string();
            assert!(msg.starts_with("bad.toml: "), "file not named: {msg}");
            msg
        }
        other => panic!("expected Parse, got {other:?}"),
    }
}

const HOLD: &str = "[[segment]]\nduration_s = 2.0\nprofile = \"hold\"\n";

#[test]
fn a_valid_minimal_file_loads() {
    let m = Mission::from_toml_str(&with_segments(HOLD), "ok.toml").unwrap();
    assert_eq!(m.duration(), 2.0);
    assert_eq!(m.segments().len(), 1);
}

#[test]
fn durations_must_be_positive_and_finite() {
    let f = invalid_field(&with_segments(&format!(
        "{HOLD}[[segment]]\nduration_s = -1.0\nprofile = \"hold\"\n"
    )));
    assert_eq!(f, "segment[1].duration_s");
    let f = invalid_field(&with_segments(
        "[[segment]]\nduration_s = nan\nprofile = \"hold\"\n",
    ));
    assert_eq!(f, "segment[0].duration_s");
    let f = invalid_field(&with_segments(
        "[[segment]]\nduration_s = 0\nprofile = \"hold\"\n",
    ));
    assert_eq!(f, "segment[0].duration_s");
}

#[test]
fn tolerances_must_be_positive() {
    let text = with_segments(HOLD).replace("position_max_m = 0.05", "position_max_m = 0.0");
    assert_eq!(invalid_field(&text), "tolerance.position_max_m");
    let seg = "[[segment]]\nduration_s = 2.0\nprofile = \"hold\"\ntolerance = { attitude_max_deg = -1 }\n";
    assert_eq!(
        invalid_field(&with_segments(seg)),
        "segment[0].tolerance.attitude_max_deg"
    );
    let seg =
        "[[segment]]\nduration_s = 2.0\nprofile = \"hold\"\ntolerance = { settle_s = -0.1 }\n";
    assert_eq!(
        invalid_field(&with_segments(seg)),
        "segment[0].tolerance.settle_s"
    );
    let text = with_segments(HOLD).replace("attitude_max_deg = 1.0\n", "");
    assert_eq!(invalid_field(&text), "tolerance.attitude_max_deg");
}

#[test]
fn missing_and_unknown_keys_are_named() {
    let msg = parse_message(&with_segments("[[segment]]\nprofile = \"hold\"\n"));
    assert!(msg.contains("duration_s"), "{msg}");
    let msg = parse_message(&with_segments(
        "[[segment]]\nduration_s = 1.0\nprofile = \"hold\"\ndurration = 3\n",
    ));
    assert!(msg.contains("durration"), "{msg}");
    let msg = parse_message(&with_segments(
        "[[segment]]\nduration_s = \"long\"\nprofile = \"hold\"\n",
    ));
    assert!(msg.contains("duration_s") || msg.contains("line"), "{msg}");
    let msg = parse_message("name = \"x\"\n");
    assert!(msg.contains("description"), "{msg}");
}

#[test]
fn profile_rules() {
    let seg = "[[segment]]\nduration_s = 2.0\nprofile = \"wobble\"\n";
    assert_eq!(invalid_field(&with_segments(seg)), "segment[0].profile");
    let seg = "[[segment]]\nduration_s = 2.0\nprofile = \"hold\"\nposition_ned_m = [1, 0, 0]\n";
    assert_eq!(
        invalid_field(&with_segments(seg)),
        "segment[0].position_ned_m"
    );
    let seg = "[[segment]]\nduration_s = 2.0\nprofile = \"smooth\"\nramp_s = 0.5\n";
    assert_eq!(invalid_field(&with_segments(seg)), "segment[0].ramp_s");
    let seg = "[[segment]]\nduration_s = 2.0\nprofile = \"linear\"\nramp_s = 1.5\nposition_ned_m = [1, 0, 0]\n";
    assert_eq!(invalid_field(&with_segments(seg)), "segment[0].ramp_s");
    let seg = "[[segment]]\nduration_s = 2.0\nprofile = \"smooth\"\nposition_ned_m = [1, inf, 0]\n";
    assert_eq!(
        invalid_field(&with_segments(seg)),
        "segment[0].position_ned_m[1]"
    );
    let seg = "[[segment]]\nduration_s = 10.0\nprofile = \"circle\"\n";
    assert_eq!(invalid_field(&with_segments(seg)), "segment[0].circle");
    assert_eq!(invalid_field(HEADER), "segment");
}

#[test]
fn circle_must_start_on_its_path() {
    let seg = "[[segment]]\nduration_s = 10.0\nprofile = \"circle\"\ncircle = { centre_ned_m = [0, 1.5, 0], radius_m = 1.0, turns = 1 }\n";
    assert_eq!(
        invalid_field(&with_segments(seg)),
        "segment[0].circle.centre_ned_m"
    );
    let seg = "[[segment]]\nduration_s = 10.0\nprofile = \"circle\"\ncircle = { centre_ned_m = [0, 1, 0], radius_m = 1.0, turns = 1, period_s = 4 }\n";
    assert_eq!(invalid_field(&with_segments(seg)), "segment[0].circle");
    let seg = "[[segment]]\nduration_s = 10.0\nprofile = \"circle\"\ncircle = { centre_ned_m = [0, 1, 0], radius_m = 1.0, turns = 1, plane = \"diagonal\" }\n";
    assert_eq!(
        invalid_field(&with_segments(seg)),
        "segment[0].circle.plane"
    );
    let seg = "[[segment]]\nduration_s = 10.0\nprofile = \"circle\"\ncircle = { centre_ned_m = [0, 1, 0], radius_m = 1.0, turns = 1 }\n";
    Mission::from_toml_str(&with_segments(seg), "ok.toml").unwrap();
}

#[test]
fn attitude_forms() {
    let att = |a: &str| {
        format!("[[segment]]\nduration_s = 2.0\nprofile = \"smooth\"\nattitude = {{ {a} }}\n")
    };
    assert_eq!(
        invalid_field(&with_segments(&att(
            "rpy_deg = [0, 10, 0], quaternion = [1, 0, 0, 0]"
        ))),
        "segment[0].attitude"
    );
    assert_eq!(
        invalid_field(&with_segments(&att("quaternion = [2, 0, 0, 0]"))),
        "segment[0].attitude.quaternion"
    );
    assert_eq!(
        invalid_field(&with_segments(&att("axis = [0, 0, 0], angle_deg = 30"))),
        "segment[0].attitude.axis"
    );
    assert_eq!(
        invalid_field(&with_segments(&att("axis = \"z\""))),
        "segment[0].attitude"
    );
    assert_eq!(
        invalid_field(&with_segments(&att("about = \"w\", rotate_deg = 30"))),
        "segment[0].attitude.about"
    );
    assert_eq!(
        invalid_field(&with_segments(&att(
            "about = \"x\", rotate_deg = 30, frame = \"enu\""
        ))),
        "segment[0].attitude.frame"
    );
    assert_eq!(
        invalid_field(&with_segments(&att(
            "rpy_deg = [0, 10, 0], frame = \"ned\""
        ))),
        "segment[0].attitude.frame"
    );
    for ok in [
        "rpy_deg = [0, 10, 0]",
        "axis = [0, 0, 2], angle_deg = 30",
        "quaternion = [0.7071068, 0, 0, 0.7071068]",
        "about = \"-y\", rotate_deg = 720",
        "about = [1, 1, 0], rotate_deg = -90, frame = \"ned\"",
    ] {
        Mission::from_toml_str(&with_segments(&att(ok)), "ok.toml").unwrap();
    }
    let text =
        format!("{HEADER}\n[initial]\nattitude = {{ about = \"x\", rotate_deg = 10 }}\n{HOLD}");
    assert_eq!(invalid_field(&text), "initial.attitude");
}

#[test]
fn spin_rules() {
    let seg = "[[segment]]\nduration_s = 4.0\nprofile = \"smooth\"\nspin = { axis = \"z\", rate_dps = 0 }\n";
    assert_eq!(
        invalid_field(&with_segments(seg)),
        "segment[0].spin.rate_dps"
    );
    let seg = "[[segment]]\nduration_s = 4.0\nprofile = \"smooth\"\nspin = { axis = \"z\", rate_dps = 30, ramp_s = 3 }\n";
    assert_eq!(invalid_field(&with_segments(seg)), "segment[0].spin.ramp_s");
    let seg = "[[segment]]\nduration_s = 4.0\nprofile = \"hold\"\nspin = { axis = \"z\", rate_dps = 30 }\n";
    assert_eq!(invalid_field(&with_segments(seg)), "segment[0].spin");
}

#[test]
fn unreadable_file_names_the_file() {
    let err = Mission::load("/nonexistent/dir/mission.toml").unwrap_err();
    assert!(matches!(err, MissionError::Io { .. }));
    assert!(
        err.to_string().contains("/nonexistent/dir/mission.toml"),
        "{err}"
    );
}
