//! Airframe file: the shipped file loads; bad files fail with errors naming file and field.

use std::path::PathBuf;

use sitl::airframe::{Airframe, AirframeError, ThrustModel};

fn shipped_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("airframes/airball.toml")
}

fn shipped_text() -> String {
    std::fs::read_to_string(shipped_path()).expect("read shipped airframe")
}

/// Write `text` to a unique temporary file and load it.
fn load_variant(tag: &str, text: &str) -> (PathBuf, Result<Airframe, AirframeError>) {
    let dir = std::env::temp_dir().join(format!("airball-h1-airframe-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(format!("{tag}.toml"));
    std::fs::write(&path, text).expect("write variant");
    let r = Airframe::load(&path);
    (path, r)
}

fn expect_error(tag: &str, text: &str, field: &str, what: &str) {
    let (path, r) = load_variant(tag, text);
    let err = r.expect_err("variant must be rejected");
    let msg = err.to_string();
    println!("{tag}: {msg}");
    assert!(
        msg.contains(&path.display().to_string()),
        "{tag}: no file name in: {msg}"
    );
    assert!(msg.contains(field), "{tag}: no field `{field}` in: {msg}");
    assert!(msg.contains(what), "{tag}: no `{what}` in: {msg}");
}

#[test]
fn shipped_file_loads_and_equals_default() {
    let a = Airframe::load(&shipped_path()).expect("shipped airframe loads");
    assert_eq!(a, Airframe::default());
    assert_eq!(a.body.mass_kg, 4.98);
    assert_eq!(a.rotors.max_rpm, 7372.0);
    assert_eq!(a.rotors.thrust_model, ThrustModel::Table);
    assert_eq!(a.thrust_table.rpm.len(), 101);
    assert_eq!(a.environment.home_lat_deg, 28.0653);
    assert_eq!(a.environment.home_lon_deg, -80.6236);
    // Appendix A: last row 100 %, 7372 RPM, 3479.3 g.
    assert_eq!(a.thrust_table.force_g[100], 3479.3);
    assert_eq!(a.thrust_table.rpm[100], 7372.0);
}

#[test]
fn every_parameter_line_has_a_unit_or_source_comment() {
    for (k, line) in shipped_text().lines().enumerate() {
        let l = line.trim();
        let is_param = l.contains(" = ") && !l.starts_with('#') && !l.ends_with('[');
        if is_param && !l.starts_with("name") && !l.starts_with("enabled") {
            assert!(l.contains('#'), "line {} has no comment: {l}", k + 1);
        }
    }
}

#[test]
fn wrong_type_is_rejected_naming_the_field() {
    let text = shipped_text().replace("mass_kg = 4.98", "mass_kg = \"heavy\"");
    expect_error("wrong_type", &text, "mass_kg", "invalid type");
}

#[test]
fn unknown_field_is_rejected_naming_the_field() {
    let text = shipped_text().replace(
        "cage_radius_m = 0.45",
        "cage_radius_m = 0.45\ncage_colour = 3",
    );
    expect_error("unknown_field", &text, "cage_colour", "unknown field");
}

#[test]
fn missing_field_is_rejected_naming_the_field() {
    let text: String = shipped_text()
        .lines()
        .filter(|l| !l.starts_with("drag_torque_ratio_m"))
        .map(|l| format!("{l}\n"))
        .collect();
    expect_error(
        "missing_field",
        &text,
        "drag_torque_ratio_m",
        "missing field",
    );
}

#[test]
fn negative_mass_is_rejected_naming_the_field() {
    let text = shipped_text().replace("mass_kg = 4.98", "mass_kg = -4.98");
    expect_error("negative_mass", &text, "body.mass_kg", "must be > 0");
}

#[test]
fn inconsistent_thrust_table_is_rejected() {
    let text = shipped_text().replace("0.0, 73.72, 147.44,", "0.0, 73.72, 73.72,");
    expect_error(
        "table_order",
        &text,
        "thrust_table.rpm[2]",
        "strictly increasing",
    );
}

#[test]
fn missing_file_names_the_path() {
    let path = std::env::temp_dir().join("airball-h1-does-not-exist.toml");
    let err = Airframe::load(&path).expect_err("missing file");
    assert!(matches!(err, AirframeError::Io { .. }));
    assert!(err.to_string().contains("airball-h1-does-not-exist.toml"));
}

#[test]
fn quadratic_model_is_selectable() {
    let text = shipped_text().replace("thrust_model = \"table\"", "thrust_model = \"quadratic\"");
    let (_, r) = load_variant("quadratic", &text);
    let a = r.expect("quadratic variant loads");
    assert_eq!(a.rotors.thrust_model, ThrustModel::Quadratic);
    let text = shipped_text().replace("thrust_model = \"table\"", "thrust_model = \"cubic\"");
    expect_error("bad_model", &text, "thrust_model", "unknown variant");
}
