//! Repeated same-direction flips: the demanded force direction rotates continuously in the body
//! (the body turns while holding gravity compensation). Shafts on the rotation axis accumulate
//! 360° per flip; the allocator must unwind them within ±360° travel and keep the wrench.

use autopilot::allocation::{AllocMethod, Allocator, AllocatorConfig};
use autopilot::model::VehicleModel;
use autopilot::types::{ROTORS, Wrench};
use nalgebra::{UnitQuaternion, Vector3};

const DT: f64 = 0.004;

/// The differential allocation (ALLOC_METHOD 1).
fn differential() -> AllocatorConfig {
    AllocatorConfig {
        method: AllocMethod::Differential,
        ..AllocatorConfig::default()
    }
}

#[derive(Debug, Default)]
struct FlipStats {
    max_abs_shaft_rad: f64,
    max_abs_cmd_rad: f64,
    rms_force_err: f64,
    max_force_err: f64,
    rms_torque_err: f64,
    max_torque_err: f64,
    unwinds: usize,
}

/// Rotate the body about `axis_frd` at `rate_rad_s` for `turns` turns, holding the gravity
/// wrench; the true servos follow the allocator's commands (same first-order + rate model).
/// `measured` feeds the true angles back; otherwise the allocator's own predictor is used.
/// Errors are of the wrench the commanded thrusts produce along the *true* shaft angles, as
/// fractions of the weight (force) and in N·m (torque).
fn flip(
    cfg: AllocatorConfig,
    axis_frd: Vector3<f64>,
    rate_rad_s: f64,
    turns: f64,
    measured: bool,
) -> FlipStats {
    let m = VehicleModel::default();
    let mut alloc = Allocator::new(m, cfg);
    let mut shaft = [0.0; ROTORS];
    let axis = axis_frd.normalize();
    let total = turns * std::f64::consts::TAU / rate_rad_s;
    let steps = (total / DT) as usize;
    let mut stats = FlipStats::default();
    let mut sum_f = 0.0;
    let mut sum_m = 0.0;
    let mut was_unwinding = [false; ROTORS];
    let settle = 100;
    for k in 0..steps + settle {
        // Hold still for the first ticks so the shafts start aligned.
        let angle = if k < settle {
            0.0
        } else {
            rate_rad_s * (k - settle) as f64 * DT
        };
        let q = UnitQuaternion::from_scaled_axis(axis * angle);
        let w = Wrench {
            force_frd: q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -m.weight_n())),
            torque_frd: Vector3::zeros(),
        };
        let out = alloc.allocate(&w, if measured { Some(&shaft) } else { None }, DT);
        let (f, t) = m.rotor_wrench_frd(&out.thrust_n, &shaft);
        let ef = (f - w.force_frd).norm() / m.weight_n();
        let et = (t - w.torque_frd).norm();
        if k >= settle {
            sum_f += ef * ef;
            sum_m += et * et;
            stats.max_force_err = stats.max_force_err.max(ef);
            stats.max_torque_err = stats.max_torque_err.max(et);
        }
        for i in 0..ROTORS {
            stats.max_abs_cmd_rad = stats.max_abs_cmd_rad.max(out.shaft_rad[i].abs());
            shaft[i] = m.servo.step(shaft[i], out.shaft_rad[i], DT);
            stats.max_abs_shaft_rad = stats.max_abs_shaft_rad.max(shaft[i].abs());
            let unwinding = alloc.shafts()[i].phase != autopilot::allocation::shaft::Phase::Active;
            if unwinding && !was_unwinding[i] {
                stats.unwinds += 1;
            }
            was_unwinding[i] = unwinding;
        }
    }
    stats.rms_force_err = (sum_f / steps as f64).sqrt();
    stats.rms_torque_err = (sum_m / steps as f64).sqrt();
    stats
}

struct Bounds {
    rms_force: f64,
    max_force: f64,
    rms_torque_nm: f64,
}

fn assert_within(s: &FlipStats, what: &str, b: &Bounds) {
    println!("{what}: {s:?}");
    let travel = VehicleModel::default().servo.travel_rad;
    // The hard guarantee: neither the servo nor its command ever reaches the cable-wrap limit.
    assert!(
        s.max_abs_shaft_rad < travel,
        "{what}: travel {}",
        s.max_abs_shaft_rad.to_degrees()
    );
    assert!(
        s.max_abs_cmd_rad < travel,
        "{what}: command {}",
        s.max_abs_cmd_rad.to_degrees()
    );
    assert!(
        s.rms_force_err < b.rms_force,
        "{what}: force rms {}",
        s.rms_force_err
    );
    assert!(
        s.max_force_err < b.max_force,
        "{what}: force max {}",
        s.max_force_err
    );
    assert!(
        s.rms_torque_err < b.rms_torque_nm,
        "{what}: torque rms {}",
        s.rms_torque_err
    );
}

/// 45°/s (a flip in 8 s): the wrench is kept within a few per cent through five flips.
const SLOW: Bounds = Bounds {
    rms_force: 0.04,
    max_force: 0.30,
    rms_torque_nm: 0.6,
};

#[test]
fn repeated_flips_at_45_deg_s_keep_travel_and_wrench() {
    let axes = [
        Vector3::y(),
        Vector3::x(),
        -Vector3::x(),
        Vector3::new(1.0, 1.0, 0.0),
        Vector3::new(1.0, -2.0, 0.5),
    ];
    for axis in axes {
        let s = flip(
            AllocatorConfig::default(),
            axis,
            45f64.to_radians(),
            5.0,
            true,
        );
        assert_within(&s, &format!("45 deg/s about {:?}", axis.as_slice()), &SLOW);
        assert!(s.unwinds >= 4, "five flips need unwinding: {}", s.unwinds);
    }
    // Without shaft feedback the allocator's servo model stands in for the encoders.
    let s = flip(
        AllocatorConfig::default(),
        Vector3::y(),
        45f64.to_radians(),
        5.0,
        false,
    );
    assert_within(&s, "45 deg/s pitch, predicted shafts", &SLOW);
}

#[test]
fn repeated_flips_at_90_deg_s_keep_travel() {
    // At 90°/s (a flip in 4 s) the 300°/s servos spend much of each flip swinging (180°
    // reversals, 360° unwinds), and the unwinds overlap the reversals: the travel limit still
    // holds, the wrench degrades (measured: 4–10 % RMS, peaks near 40 %). About an oblique
    // axis it is worse still (≈ 25 % RMS); see the allocation module docs.
    let fast = Bounds {
        rms_force: 0.15,
        max_force: 0.6,
        rms_torque_nm: 1.5,
    };
    for axis in [Vector3::y(), Vector3::x(), Vector3::new(1.0, 1.0, 0.0)] {
        let s = flip(
            AllocatorConfig::default(),
            axis,
            90f64.to_radians(),
            5.0,
            true,
        );
        assert_within(&s, &format!("90 deg/s about {:?}", axis.as_slice()), &fast);
    }
    let s = flip(
        AllocatorConfig::default(),
        Vector3::new(1.0, -2.0, 0.5),
        90f64.to_radians(),
        5.0,
        true,
    );
    println!("90 deg/s oblique: {s:?}");
    assert!(s.max_abs_shaft_rad < VehicleModel::default().servo.travel_rad);
}

#[test]
fn without_unwinding_the_travel_limit_loses_the_wrench() {
    // The prototype's failure (control_literature §4.4): no unwind until the limit forces a
    // 360° swing under load. Same flips about a diagonal axis with unwinding disabled: the
    // shafts still never pass the limit, but the wrench is lost completely for a while.
    let axis = Vector3::new(1.0, 1.0, 0.0);
    let cfg = AllocatorConfig {
        unwind_start_rad: 6.0,
        ..AllocatorConfig::default()
    };
    let naive = flip(cfg, axis, 45f64.to_radians(), 5.0, true);
    println!("naive: {naive:?}");
    assert!(naive.max_abs_shaft_rad < VehicleModel::default().servo.travel_rad);
    assert!(naive.max_force_err > 0.6, "{naive:?}");
    let good = flip(
        AllocatorConfig::default(),
        axis,
        45f64.to_radians(),
        5.0,
        true,
    );
    assert!(good.max_force_err < 0.5 * naive.max_force_err);
    assert!(good.rms_force_err < 0.25 * naive.rms_force_err);
}

#[test]
fn the_differential_allocation_keeps_more_of_the_wrench_at_90_deg_s_about_the_arms() {
    // Measured (this test prints both), about y / x: the differential allocation keeps the
    // force error at 4.3 / 4.6 % RMS, peaks 24 / 25 %, torque 0.55 / 0.58 N·m RMS, against the
    // baseline's 8.2 / 9.5 %, 35 / 40 %, 0.87 / 0.85 N·m. (Before h/alloc2 it was ≈ 3 %, 16 %,
    // 0.37 N·m: the paired shafts of a flip about an arm now unwind one after the other ahead
    // of the limit, 15 unwinds each instead of fewer, later, simultaneous ones; that costs
    // open-loop torque and buys closed-loop attitude, see the allocation module docs.) About
    // the horizontal diagonal it is not better.
    let bounds = Bounds {
        rms_force: 0.05,
        max_force: 0.25,
        rms_torque_nm: 0.6,
    };
    for axis in [Vector3::y(), Vector3::x()] {
        let d = flip(differential(), axis, 90f64.to_radians(), 5.0, true);
        assert_within(
            &d,
            &format!("differential 90 deg/s about {:?}", axis.as_slice()),
            &bounds,
        );
        let b = flip(
            AllocatorConfig::default(),
            axis,
            90f64.to_radians(),
            5.0,
            true,
        );
        println!("baseline: {b:?}");
        assert!(d.rms_force_err < b.rms_force_err, "{d:?} vs {b:?}");
        assert!(d.rms_torque_err < b.rms_torque_err, "{d:?} vs {b:?}");
        assert!(d.unwinds >= 4, "five flips need unwinding: {}", d.unwinds);
    }
}
