//! Physical validity checks of a parsed airframe; each failure names its dotted field.
//!
//! Beyond finite and positive, the airframe must make physical sense, because a nonsense one
//! does not fail loudly: an all-zero thrust table arms and sits in Takeoff forever, a tiny
//! inertia turns the state into NaN (issue 16). So: the four rotors that can lift at level
//! attitude (the ±x and ±y arms; the ±z rotors thrust horizontally) must carry the weight with
//! [`HOVER_THRUST_MARGIN`]; the inertia tensor must be positive definite, its principal
//! moments must satisfy the triangle inequality (J1 + J2 ≥ J3 for every ordering, true of
//! every rigid body) and each must at least hold the four motors off that axis as point
//! masses on their arms; every time constant must be longer than the physics step (a first-
//! order lag faster than the step is not integrated, it jumps).

use nalgebra::Matrix3;

use super::{Airframe, ThrustModel};
use crate::rotor::ThrustCurve;

/// Thrust the lifting rotors must have beyond the weight at level attitude (×): the controller
/// needs headroom to correct attitude and position while hovering (PX4 tunes for a hover
/// throttle near 0.5; 1.5 leaves a third of the thrust for control).
pub const HOVER_THRUST_MARGIN: f64 = 1.5;
/// Rotors that can thrust along the vertical at level attitude (±x and ±y arms).
const LIFTING_ROTORS: f64 = 4.0;
/// Relative slack of the inertia triangle inequality (a thin plate meets it with equality).
const TRIANGLE_SLACK: f64 = 1e-9;

/// Result of one check: `Err((field, message))`.
type Check = Result<(), (String, String)>;

fn bad(field: &str, message: impl Into<String>) -> Check {
    Err((field.to_string(), message.into()))
}

fn finite(field: &str, v: f64) -> Check {
    if v.is_finite() {
        Ok(())
    } else {
        bad(field, format!("must be finite (got {v})"))
    }
}

fn positive(field: &str, v: f64) -> Check {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        bad(field, format!("must be > 0 (got {v})"))
    }
}

fn non_negative(field: &str, v: f64) -> Check {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        bad(field, format!("must be ≥ 0 (got {v})"))
    }
}

fn finite3(field: &str, v: &[f64; 3]) -> Check {
    for (k, x) in v.iter().enumerate() {
        finite(&format!("{field}[{k}]"), *x)?;
    }
    Ok(())
}

/// Validate the whole airframe for a physics step of `1 / physics_rate_hz`.
pub(super) fn airframe(a: &Airframe, physics_rate_hz: f64) -> Check {
    body(a)?;
    rotors(a)?;
    table(a)?;
    hover(a)?;
    let s = &a.servos;
    positive("servos.time_constant_s", s.time_constant_s)?;
    positive("servos.max_rate_deg_s", s.max_rate_deg_s)?;
    positive("servos.travel_deg", s.travel_deg)?;
    non_negative("aero.drag_cda_m2", a.aero.drag_cda_m2)?;
    non_negative("aero.angular_damping_nm_s", a.aero.angular_damping_nm_s)?;
    let g = &a.ground;
    positive("ground.normal_frequency_hz", g.normal_frequency_hz)?;
    non_negative("ground.normal_damping_ratio", g.normal_damping_ratio)?;
    positive("ground.tangential_frequency_hz", g.tangential_frequency_hz)?;
    non_negative(
        "ground.tangential_damping_ratio",
        g.tangential_damping_ratio,
    )?;
    non_negative("ground.friction_coefficient", g.friction_coefficient)?;
    non_negative(
        "ground.rolling_resistance_arm_m",
        g.rolling_resistance_arm_m,
    )?;
    environment(a)?;
    positive("physics.rate_hz", a.physics.rate_hz)?;
    time_constants(a, physics_rate_hz)?;
    sensors(a)
}

/// Weight carried by the lifting rotors at full thrust, with the margin.
fn hover(a: &Airframe) -> Check {
    let curve = ThrustCurve::new(&a.rotors, &a.thrust_table);
    let per_rotor_n = curve.thrust_n(a.rotors.max_rpm);
    let weight_n = a.body.mass_kg * a.environment.gravity_m_s2;
    let needed_n = HOVER_THRUST_MARGIN * weight_n;
    if LIFTING_ROTORS * per_rotor_n < needed_n {
        let field = match a.rotors.thrust_model {
            ThrustModel::Table => "thrust_table.force_g",
            ThrustModel::Quadratic => "rotors.quadratic_a_n_per_rpm2",
        };
        return bad(
            field,
            format!(
                "gives {per_rotor_n:.3} N per rotor at max_rpm (also capped by rotors.max_thrust_n): \
                 the four lifting rotors make {:.3} N, hover needs {needed_n:.3} N \
                 ({HOVER_THRUST_MARGIN} × the weight {weight_n:.3} N of body.mass_kg)",
                LIFTING_ROTORS * per_rotor_n
            ),
        );
    }
    Ok(())
}

/// Every first-order lag longer than the physics step.
fn time_constants(a: &Airframe, physics_rate_hz: f64) -> Check {
    let dt_s = 1.0 / physics_rate_hz;
    for (field, tau) in [
        ("rotors.time_constant_up_s", a.rotors.time_constant_up_s),
        ("rotors.time_constant_down_s", a.rotors.time_constant_down_s),
        ("servos.time_constant_s", a.servos.time_constant_s),
    ] {
        if tau <= dt_s {
            return bad(
                field,
                format!(
                    "= {tau} s must be longer than the physics step {dt_s} s \
                     ({physics_rate_hz} Hz)"
                ),
            );
        }
    }
    Ok(())
}

fn body(a: &Airframe) -> Check {
    let b = &a.body;
    positive("body.mass_kg", b.mass_kg)?;
    for (k, v) in b.inertia_diag_kg_m2.iter().enumerate() {
        positive(&format!("body.inertia_diag_kg_m2[{k}]"), *v)?;
    }
    finite3("body.inertia_products_kg_m2", &b.inertia_products_kg_m2)?;
    let [ixx, iyy, izz] = b.inertia_diag_kg_m2;
    let [ixy, ixz, iyz] = b.inertia_products_kg_m2;
    let j = Matrix3::new(ixx, -ixy, -ixz, -ixy, iyy, -iyz, -ixz, -iyz, izz);
    if j.cholesky().is_none() {
        return bad(
            "body.inertia_products_kg_m2",
            "make the inertia tensor not positive definite",
        );
    }
    let mut p: Vec<f64> = j.symmetric_eigenvalues().iter().copied().collect();
    p.sort_by(f64::total_cmp);
    if p[0] + p[1] < p[2] * (1.0 - TRIANGLE_SLACK) {
        return bad(
            "body.inertia_diag_kg_m2",
            format!(
                "principal moments {:.6}, {:.6}, {:.6} kg·m² violate the triangle inequality \
                 (J1 + J2 ≥ J3 for every rigid body)",
                p[0], p[1], p[2]
            ),
        );
    }
    // The four motors off each axis, as point masses on their arms, are part of the body.
    let r = &a.rotors;
    let motors_min = LIFTING_ROTORS * r.motor_mass_kg * r.arm_length_m * r.arm_length_m;
    if p[0] < motors_min * (1.0 - TRIANGLE_SLACK) {
        return bad(
            "body.inertia_diag_kg_m2",
            format!(
                "smallest principal moment {:.6} kg·m² is less than the four motors alone \
                 give about any axis (4 × rotors.motor_mass_kg × rotors.arm_length_m² = \
                 {motors_min:.6} kg·m²)",
                p[0]
            ),
        );
    }
    positive("body.cage_radius_m", b.cage_radius_m)?;
    finite3(
        "body.cog_offset_at_zero_shaft_frd_m",
        &b.cog_offset_at_zero_shaft_frd_m,
    )?;
    let motors = 6.0 * a.rotors.motor_mass_kg;
    if motors >= b.mass_kg {
        return bad(
            "rotors.motor_mass_kg",
            format!(
                "six motors ({motors} kg) must weigh less than body.mass_kg ({})",
                b.mass_kg
            ),
        );
    }
    Ok(())
}

fn rotors(a: &Airframe) -> Check {
    let r = &a.rotors;
    positive("rotors.arm_length_m", r.arm_length_m)?;
    positive("rotors.prop_diameter_m", r.prop_diameter_m)?;
    positive("rotors.max_rpm", r.max_rpm)?;
    positive("rotors.max_thrust_n", r.max_thrust_n)?;
    non_negative("rotors.quadratic_a_n_per_rpm2", r.quadratic_a_n_per_rpm2)?;
    non_negative("rotors.quadratic_b_n_per_rpm", r.quadratic_b_n_per_rpm)?;
    if r.thrust_model == super::ThrustModel::Quadratic
        && r.quadratic_a_n_per_rpm2 == 0.0
        && r.quadratic_b_n_per_rpm == 0.0
    {
        return bad(
            "rotors.quadratic_a_n_per_rpm2",
            "and quadratic_b are both 0 (no thrust)",
        );
    }
    positive("rotors.time_constant_up_s", r.time_constant_up_s)?;
    positive("rotors.time_constant_down_s", r.time_constant_down_s)?;
    non_negative("rotors.drag_torque_ratio_m", r.drag_torque_ratio_m)?;
    non_negative("rotors.rotor_inertia_kg_m2", r.rotor_inertia_kg_m2)?;
    non_negative("rotors.motor_mass_kg", r.motor_mass_kg)?;
    finite("rotors.motor_cog_height_m", r.motor_cog_height_m)
}

fn table(a: &Airframe) -> Check {
    let t = &a.thrust_table;
    if t.rpm.len() < 2 {
        return bad("thrust_table.rpm", "needs at least 2 points");
    }
    if t.force_g.len() != t.rpm.len() {
        return bad(
            "thrust_table.force_g",
            "must have as many entries as thrust_table.rpm",
        );
    }
    if !t.duty_pct.is_empty() && t.duty_pct.len() != t.rpm.len() {
        return bad(
            "thrust_table.duty_pct",
            "must be empty or as long as thrust_table.rpm",
        );
    }
    for (k, (rpm, f)) in t.rpm.iter().zip(&t.force_g).enumerate() {
        non_negative(&format!("thrust_table.rpm[{k}]"), *rpm)?;
        non_negative(&format!("thrust_table.force_g[{k}]"), *f)?;
        if k > 0 {
            if *rpm <= t.rpm[k - 1] {
                return bad(
                    &format!("thrust_table.rpm[{k}]"),
                    "must be strictly increasing",
                );
            }
            if *f < t.force_g[k - 1] {
                return bad(
                    &format!("thrust_table.force_g[{k}]"),
                    "must be non-decreasing",
                );
            }
        }
    }
    for (k, d) in t.duty_pct.iter().enumerate() {
        finite(&format!("thrust_table.duty_pct[{k}]"), *d)?;
    }
    Ok(())
}

fn environment(a: &Airframe) -> Check {
    let e = &a.environment;
    non_negative("environment.gravity_m_s2", e.gravity_m_s2)?;
    non_negative("environment.air_density_kg_m3", e.air_density_kg_m3)?;
    finite("environment.home_lat_deg", e.home_lat_deg)?;
    if e.home_lat_deg.abs() > 89.0 {
        return bad(
            "environment.home_lat_deg",
            "must be within ±89° (flat-earth projection)",
        );
    }
    finite("environment.home_lon_deg", e.home_lon_deg)?;
    if e.home_lon_deg.abs() > 180.0 {
        return bad("environment.home_lon_deg", "must be within ±180°");
    }
    finite("environment.home_alt_m", e.home_alt_m)?;
    finite3("environment.mag_field_ned_gauss", &e.mag_field_ned_gauss)?;
    positive("environment.sea_level_pressure_pa", e.sea_level_pressure_pa)?;
    finite(
        "environment.sea_level_temperature_c",
        e.sea_level_temperature_c,
    )?;
    if e.sea_level_temperature_c <= -273.15 {
        return bad(
            "environment.sea_level_temperature_c",
            "must be above absolute zero",
        );
    }
    Ok(())
}

fn sensors(a: &Airframe) -> Check {
    let i = &a.sensors.imu;
    non_negative(
        "sensors.imu.gyro_noise_density_rad_s_rthz",
        i.gyro_noise_density_rad_s_rthz,
    )?;
    non_negative(
        "sensors.imu.accel_noise_density_m_s2_rthz",
        i.accel_noise_density_m_s2_rthz,
    )?;
    non_negative(
        "sensors.imu.gyro_bias_random_walk_rad_s2_rthz",
        i.gyro_bias_random_walk_rad_s2_rthz,
    )?;
    non_negative(
        "sensors.imu.accel_bias_random_walk_m_s3_rthz",
        i.accel_bias_random_walk_m_s3_rthz,
    )?;
    non_negative(
        "sensors.imu.gyro_bias_initial_rad_s",
        i.gyro_bias_initial_rad_s,
    )?;
    non_negative(
        "sensors.imu.accel_bias_initial_m_s2",
        i.accel_bias_initial_m_s2,
    )?;
    non_negative(
        "sensors.imu.gyro_vibration_density_rad_s_rthz",
        i.gyro_vibration_density_rad_s_rthz,
    )?;
    non_negative(
        "sensors.imu.accel_vibration_density_m_s2_rthz",
        i.accel_vibration_density_m_s2_rthz,
    )?;
    positive("sensors.imu.gyro_range_rad_s", i.gyro_range_rad_s)?;
    positive("sensors.imu.accel_range_m_s2", i.accel_range_m_s2)?;
    let s = &a.sensors;
    positive("sensors.mag.rate_hz", s.mag.rate_hz)?;
    non_negative("sensors.mag.noise_gauss", s.mag.noise_gauss)?;
    positive("sensors.baro.rate_hz", s.baro.rate_hz)?;
    non_negative("sensors.baro.noise_pa", s.baro.noise_pa)?;
    positive("sensors.gps.rate_hz", s.gps.rate_hz)?;
    non_negative("sensors.gps.horizontal_noise_m", s.gps.horizontal_noise_m)?;
    non_negative("sensors.gps.vertical_noise_m", s.gps.vertical_noise_m)?;
    non_negative("sensors.gps.velocity_noise_m_s", s.gps.velocity_noise_m_s)?;
    non_negative("sensors.gps.eph", s.gps.eph)?;
    non_negative("sensors.gps.epv", s.gps.epv)?;
    positive("sensors.mocap.rate_hz", s.mocap.rate_hz)?;
    non_negative("sensors.mocap.latency_s", s.mocap.latency_s)?;
    if s.mocap.latency_s * s.mocap.rate_hz > 30.0 {
        return bad(
            "sensors.mocap.latency_s",
            "must be at most 30 measurement periods",
        );
    }
    non_negative("sensors.mocap.position_noise_m", s.mocap.position_noise_m)?;
    non_negative(
        "sensors.mocap.attitude_noise_rad",
        s.mocap.attitude_noise_rad,
    )
}
