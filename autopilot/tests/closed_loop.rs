//! The thesis maneuvers flown in process against the real simulator, judged on ground truth.
//!
//! Each maneuver file of `missions/maneuvers/` is a timed 6-DOF reference; the test takes off
//! to a hover point 3 m up in offboard, then streams the file's reference as full pose
//! setpoints (as `airball fly` does over MAVLink) and measures the true pose against it after
//! the file's settle times. Floor (DESIGN §8): 5 cm and 1° at worst on the thesis maneuvers.

mod common;

use common::Rig;
use missions::Mission;
use nalgebra::Vector3;

use autopilot::types::PoseReference;

struct Errors {
    pos_rms_m: f64,
    pos_max_m: f64,
    att_rms_deg: f64,
    att_max_deg: f64,
    /// Samples beyond their segment's own tolerance (the file's per-segment limits).
    violations: usize,
    worst: String,
}

fn fly(file: &str, seed: u64) -> Errors {
    let path = format!(
        "{}/../missions/maneuvers/{file}",
        env!("CARGO_MANIFEST_DIR")
    );
    let mission = Mission::load(std::path::Path::new(&path)).expect("mission file");
    let mut rig = Rig::new(seed);
    rig.arm_offboard();
    let ground = rig.vehicle.status().estimate.p_ned;
    let origin = ground + Vector3::new(0.0, 0.0, -3.0);
    rig.climb_to(origin, 4.0);
    let t0 = rig.now_us();
    let (mut n, mut pos_sq, mut att_sq, mut pos_max, mut att_max) =
        (0usize, 0.0, 0.0, 0.0f64, 0.0f64);
    let (mut violations, mut worst) = (0usize, String::new());
    loop {
        let t = (rig.now_us() - t0) as f64 * 1e-6;
        if t > mission.duration() {
            break;
        }
        let r = mission.reference_at(t);
        let reference = PoseReference {
            p_ned: origin + r.p_ned,
            v_ned: r.v_ned,
            a_ned: r.a_ned,
            q_ned_frd: r.q_ned_frd,
            omega_frd: r.omega_frd,
            omega_dot_frd: r.omega_dot_frd,
        };
        let now = rig.now_us();
        rig.vehicle.set_pose_target(now, reference);
        rig.tick();
        let truth = rig.truth();
        let seg = mission.segment_index_at(t);
        let seg_start: f64 = mission.segments()[..seg].iter().map(|s| s.duration_s).sum();
        if t - seg_start < mission.tolerance(seg).map_or(0.0, |t| t.settle_s) {
            continue;
        }
        // Judge against the reference at the truth's time (same tick).
        let ep = (truth.p_ned - reference.p_ned).norm();
        let ea = truth.q_ned_frd.angle_to(&reference.q_ned_frd).to_degrees();
        if let Some(tol) = mission.tolerance(seg)
            && (ep > tol.position_max_m || ea > tol.attitude_max_deg)
        {
            violations += 1;
            if worst.is_empty() {
                worst = format!("t={t:.2}s segment {seg}: {:.1} mm, {:.2}°", ep * 1e3, ea);
            }
        }
        n += 1;
        pos_sq += ep * ep;
        att_sq += ea * ea;
        pos_max = pos_max.max(ep);
        att_max = att_max.max(ea);
    }
    let e = Errors {
        pos_rms_m: (pos_sq / n.max(1) as f64).sqrt(),
        pos_max_m: pos_max,
        att_rms_deg: (att_sq / n.max(1) as f64).sqrt(),
        att_max_deg: att_max,
        violations,
        worst,
    };
    println!(
        "{file:24} position RMS {:6.2} mm max {:6.2} mm | attitude RMS {:5.3}° max {:5.3}°",
        e.pos_rms_m * 1e3,
        e.pos_max_m * 1e3,
        e.att_rms_deg,
        e.att_max_deg
    );
    e
}

fn assert_thesis_floor(file: &str) {
    let e = fly(file, 7);
    assert!(
        e.pos_max_m < 0.05,
        "{file}: max position error {:.4} m ≥ 5 cm",
        e.pos_max_m
    );
    assert!(
        e.att_max_deg < 1.0,
        "{file}: max attitude error {:.3}° ≥ 1°",
        e.att_max_deg
    );
}

#[test]
fn hover() {
    assert_thesis_floor("hover.toml");
}

#[test]
fn translate_x() {
    assert_thesis_floor("translate_x.toml");
}

#[test]
fn translate_y() {
    assert_thesis_floor("translate_y.toml");
}

#[test]
fn translate_z() {
    assert_thesis_floor("translate_z.toml");
}

#[test]
fn pitch_85() {
    assert_thesis_floor("pitch_85.toml");
}

#[test]
fn roll_85() {
    assert_thesis_floor("roll_85.toml");
}

#[test]
fn yaw_90() {
    assert_thesis_floor("yaw_90.toml");
}

#[test]
fn translate_and_roll() {
    assert_thesis_floor("translate_and_roll.toml");
}

/// Beyond the thesis: each file's own per-segment tolerances.
fn assert_file_tolerances(file: &str) {
    let e = fly(file, 11);
    assert_eq!(
        e.violations, 0,
        "{file}: outside the file's tolerance, first at {}",
        e.worst
    );
}

#[test]
fn yaw_360() {
    assert_file_tolerances("yaw_360.toml");
}

#[test]
fn upside_down_hover() {
    assert_file_tolerances("upside_down_hover.toml");
}

#[test]
fn flips_x() {
    assert_file_tolerances("flips_x.toml");
}

#[test]
fn flips_y() {
    assert_file_tolerances("flips_y.toml");
}

#[test]
fn flips_z() {
    assert_file_tolerances("flips_z.toml");
}

#[test]
fn circle_rotating() {
    assert_file_tolerances("circle_rotating.toml");
}

#[test]
fn figure8_45deg() {
    assert_file_tolerances("figure8_45deg.toml");
}
