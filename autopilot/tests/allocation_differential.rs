//! The differential allocation (ALLOC_METHOD 1; the default is still the baseline, see the
//! allocation module docs for the closed-loop measurements): what it promises tick by tick.
//! - the wrench is delivered once the shafts have turned (hover at random attitudes);
//! - every shaft command is one the servo can follow within the tick (rate through the servo
//!   lag, ±360° travel minus margin) and every thrust is within [f_min, f_max];
//! - a commanded force that reverses is met by the rotors that can meet it now: the torque is
//!   kept (measured 0.70–0.97 N·m worst against the baseline's 8.4 N·m), no rotor's thrust
//!   drops to zero (its direction stays defined), a reversal shorter than the swing wait swings
//!   nothing; the baseline is flown through the same reversal as the comparison;
//! - bad input is harmless, and a failed rotor falls back to the baseline reconfiguration.

use autopilot::allocation::{AllocMethod, Allocation, Allocator, AllocatorConfig, saturation};
use autopilot::model::VehicleModel;
use autopilot::types::{ROTORS, Wrench};
use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

const DT: f64 = 0.004;

fn cfg(method: AllocMethod) -> AllocatorConfig {
    AllocatorConfig {
        method,
        ..AllocatorConfig::default()
    }
}

fn gravity(m: &VehicleModel, q: &UnitQuaternion<f64>) -> Wrench {
    Wrench {
        force_frd: q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -m.weight_n())),
        torque_frd: Vector3::zeros(),
    }
}

/// One tick with the true servos following the commands (the nominal servo model).
fn step(a: &mut Allocator, w: &Wrench, shafts: &mut [f64; ROTORS]) -> Allocation {
    let m = *a.model();
    let out = a.allocate(w, Some(shafts), DT);
    for (s, &cmd) in shafts.iter_mut().zip(&out.shaft_rad) {
        *s = m.servo.step(*s, cmd, DT);
    }
    out
}

#[test]
fn alloc_method_selects_the_solver() {
    let mut c = AllocatorConfig::default();
    assert_eq!(c.method, AllocMethod::Pinv);
    c.set("ALLOC_METHOD", 1.0).expect("in range");
    assert_eq!(c.method, AllocMethod::Differential);
    assert_eq!(c.get("ALLOC_METHOD"), Some(1.0));
    assert!(c.set("ALLOC_METHOD", 2.0).is_err());
    // The two methods really differ: f_min on the idle ±z rotors in level hover.
    let m = VehicleModel::default();
    let w = gravity(&m, &UnitQuaternion::identity());
    for (method, idle) in [(AllocMethod::Pinv, 0.0), (AllocMethod::Differential, 1.0)] {
        let mut a = Allocator::new(m, cfg(method));
        let mut shafts = [0.0; ROTORS];
        let mut out = step(&mut a, &w, &mut shafts);
        for _ in 0..250 {
            out = step(&mut a, &w, &mut shafts);
        }
        assert!(
            (out.thrust_n[4] - idle).abs() < 1e-6,
            "{method:?}: {:?}",
            out.thrust_n
        );
    }
}

#[test]
fn hover_at_random_attitudes_is_delivered_within_servo_and_thrust_bounds() {
    let m = VehicleModel::default();
    let c = cfg(AllocMethod::Differential);
    let mut rng = SmallRng::seed_from_u64(3);
    let soft = m.servo.travel_rad - c.travel_margin_rad;
    for _ in 0..40 {
        let axis = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        let q = UnitQuaternion::from_scaled_axis(axis.normalize() * rng.gen_range(0.0..3.1));
        let w = gravity(&m, &q);
        let mut a = Allocator::new(m, c);
        let mut shafts = [0.0; ROTORS];
        let mut out = step(&mut a, &w, &mut shafts);
        for _ in 0..750 {
            let before = shafts;
            out = step(&mut a, &w, &mut shafts);
            for i in 0..ROTORS {
                // The servo moves at most its rate per tick, and the command stays in travel.
                assert!((shafts[i] - before[i]).abs() <= m.servo.rate_max_rad_s * DT + 1e-9);
                assert!(out.shaft_rad[i].abs() <= soft + 1e-9);
                assert!(out.thrust_n[i] >= c.diff_f_min_n - 1e-9);
                assert!(out.thrust_n[i] <= m.motor.max_thrust_n + 1e-9);
            }
        }
        // Settled: the wrench along the true shafts is the demand.
        let (f, t) = m.rotor_wrench_frd(&out.thrust_n, &shafts);
        let ef = (f - w.force_frd).norm();
        let et = t.norm();
        assert!(
            ef < 0.05 && et < 0.01,
            "{q:?}: force {ef} N torque {et} N·m"
        );
        assert_eq!(out.saturation & saturation::THRUST_MAX, 0);
    }
}

/// Hover, then the force demand reverses to 1.5 g down (a climb stopped harder than gravity
/// can) for `hold_s`, then back to hover; returns (worst torque error [N·m], least thrust [N],
/// most shafts more than 90° from level at once, worst force error after the return [N]).
fn reversal(method: AllocMethod, hold_s: f64) -> (f64, f64, usize, f64) {
    let m = VehicleModel::default();
    let mut a = Allocator::new(m, cfg(method));
    let mut shafts = [0.0; ROTORS];
    let up = gravity(&m, &UnitQuaternion::identity());
    for _ in 0..250 {
        step(&mut a, &up, &mut shafts);
    }
    let down = Wrench {
        force_frd: Vector3::new(0.0, 0.0, 0.5 * m.weight_n()),
        torque_frd: Vector3::zeros(),
    };
    let (mut worst_t, mut least_f, mut swung, mut late_f) = (0.0f64, f64::INFINITY, 0, 0.0f64);
    let n_down = (hold_s / DT) as usize;
    for k in 0..n_down + 500 {
        let w = if k < n_down { down } else { up };
        let out = step(&mut a, &w, &mut shafts);
        let (f, t) = m.rotor_wrench_frd(&out.thrust_n, &shafts);
        worst_t = worst_t.max((t - w.torque_frd).norm());
        least_f = least_f.min(
            out.thrust_n[..4]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min),
        );
        swung = swung.max(shafts[..4].iter().filter(|d| d.cos() < 0.0).count());
        if k > n_down + 250 {
            late_f = late_f.max((f - w.force_frd).norm());
        }
    }
    (worst_t, least_f, swung, late_f)
}

#[test]
fn a_reversed_force_keeps_the_torque_and_is_met_by_the_rotors_that_can() {
    for hold_s in [0.15, 1.0] {
        let (t, f, swung, late) = reversal(AllocMethod::Differential, hold_s);
        let (t0, f0, swung0, late0) = reversal(AllocMethod::Pinv, hold_s);
        println!(
            "reversal {hold_s} s: differential torque {t:.3} N·m, least thrust {f:.2} N, \
             swung {swung}, late {late:.3} N; baseline {t0:.3} N·m, {f0:.2} N, {swung0}, {late0:.3} N"
        );
        // No planar rotor's thrust reaches zero: its direction stays defined.
        assert!(f >= 0.99, "a planar rotor's thrust reached zero: {f}");
        // Less torque lost than the baseline, and hover back within a second.
        assert!(t < t0, "torque {t} vs baseline {t0}");
        assert!(late < 0.5, "hover not back: {late}");
        // A short reversal (shorter than the swing wait) swings nothing; a lasting one swings
        // the shafts (faded to f_min) while the torque is kept.
        if hold_s < 0.2 {
            assert_eq!(swung, 0);
        }
    }
}

#[test]
fn bad_input_is_harmless_and_a_failed_rotor_uses_the_baseline() {
    let m = VehicleModel::default();
    let mut a = Allocator::new(m, cfg(AllocMethod::Differential));
    let nan = Wrench {
        force_frd: Vector3::new(f64::NAN, 0.0, 1.0),
        torque_frd: Vector3::new(0.0, f64::INFINITY, 0.0),
    };
    let out = a.allocate(&nan, Some(&[f64::NAN; ROTORS]), f64::NAN);
    assert!(out.thrust_n.iter().all(|t| t.is_finite()));
    assert!(out.shaft_rad.iter().all(|d| d.is_finite()));
    // Rotor 2 failed: its thrust is zero and the rest hovers (the baseline's 6×10 solve).
    assert!(a.set_failed_rotor(Some(1)));
    let w = gravity(&m, &UnitQuaternion::identity());
    let mut shafts = [0.0; ROTORS];
    let mut out = step(&mut a, &w, &mut shafts);
    for _ in 0..750 {
        out = step(&mut a, &w, &mut shafts);
    }
    assert_eq!(out.thrust_n[1], 0.0);
    assert!(out.saturation & saturation::ROTOR_FAILED != 0);
    let (f, t) = m.rotor_wrench_frd(&out.thrust_n, &shafts);
    assert!((f - w.force_frd).norm() < 0.5 && t.norm() < 0.1, "{f} {t}");
}
